"""The controller contract shared by every control law (and wrapped by the controller FMUs).

A controller is a continuous-time system with an optional discrete part:

    xc' = derivative(t, xc, m, r)          (integral actions, estimator states, time-integrated regressors)
    y   = output(t, xc, m, r)              (generalized torque u and armature voltages u' = Kt^-1 u)
    xc  = on_sample(t, xc, m, r)           (discrete events at update instants: estimation termination,
                                            the parameter hold of report §6.5)

where ``m`` is the measurement (theta, theta_dot, beta, beta_dot) and ``r`` the reference (theta_r and its
first two derivatives). Written this way the same object serves the monolithic reference (the controller's
states integrated with the plant's, the report's "continuous" controller, adaptive-ch6.md §9 F6) and a
sampled FMU (``step`` advances xc over one communication interval and holds the output).

Model-based controllers hold their own :class:`plant.dynamics.Dynamics` built from the *assumed*
description (e.g. the Ch. 5 controller's 68 kg payload), never the true plant.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


@dataclass
class Measurement:
    theta: np.ndarray
    theta_dot: np.ndarray
    beta: np.ndarray
    beta_dot: np.ndarray
    # running integrals the plant integrates for a law (the Ch. 6 regression integrals of
    # controllers.regressor.IntegratedRegressor.state_integrand); None when the plant provides none
    integrals: np.ndarray | None = None

    @classmethod
    def from_state(cls, x: np.ndarray, n_theta: int, n_beta: int) -> "Measurement":
        nq = n_theta + n_beta
        return cls(x[:n_theta], x[nq:nq + n_theta], x[n_theta:nq], x[nq + n_theta:2 * nq])


@dataclass
class Reference:
    theta: np.ndarray
    theta_dot: np.ndarray
    theta_ddot: np.ndarray


@dataclass
class ControlOutput:
    u: np.ndarray  # generalized joint-side torque (N m or N) the law asks for
    voltage: np.ndarray | None = None  # armature voltages u' = Kt^-1 u (after clipping), None without motors
    info: dict[str, Any] = field(default_factory=dict)  # diagnostics (e.g. guard active, trace R)
    # The derivative hand-off (Controller.derivative_to_plant): d u / d theta_dot (nt x nt) and d u' / d theta_dot
    # (rows of clipped voltages zero) at the sample, and the theta_dot they are taken about; None: u held.
    speed_gain: np.ndarray | None = None
    voltage_speed_gain: np.ndarray | None = None
    theta_dot_sample: np.ndarray | None = None

    def input_at(self, theta_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """(u, u') the plant receives at the speed theta_dot between samples: the held command, plus the
        handed-over derivative part G (theta_dot - theta_dot_k) when the controller hands it to the plant."""
        if self.speed_gain is None:
            return self.u, self.voltage
        d = np.asarray(theta_dot, dtype=float) - self.theta_dot_sample
        v = None if self.voltage is None else self.voltage + self.voltage_speed_gain @ d
        return self.u + self.speed_gain @ d, v


@dataclass(frozen=True)
class Parameter:
    """A declared controller parameter: value, unit and a one-line description (become FMU parameters)."""

    value: Any
    unit: str = ""
    description: str = ""


class Controller:
    """Base class. Subclasses declare ``parameters`` and implement ``output`` (and the state parts if any)."""

    name = "controller"

    def __init__(self, n_theta: int, n_beta: int, Kt: np.ndarray | None = None,
                 voltage_limit: np.ndarray | float | None = None):
        self.n_theta = n_theta
        self.n_beta = n_beta
        self.Kt = None if Kt is None else np.asarray(Kt, dtype=float)
        self.voltage_limit = voltage_limit
        self.parameters: dict[str, Parameter] = {}
        self.derivative_to_plant = False  # see speed_feedback
        self.xc = self.initial_state()
        self._t_last_sample: float | None = None

    # ----------------------------------------------------------------------------- the contract
    @property
    def n_states(self) -> int:
        return 0

    def initial_state(self) -> np.ndarray:
        return np.zeros(self.n_states)

    def derivative(self, t: float, xc: np.ndarray, m: Measurement, r: Reference) -> np.ndarray:
        return np.zeros(0)

    def output(self, t: float, xc: np.ndarray, m: Measurement, r: Reference) -> ControlOutput:
        raise NotImplementedError

    def on_sample(self, t: float, xc: np.ndarray, m: Measurement, r: Reference) -> np.ndarray:
        return xc

    def speed_feedback(self, t: float, xc: np.ndarray, m: Measurement, r: Reference) -> np.ndarray | None:
        """G = d u / d theta_dot (nt x nt) of the law's linear feedback on the joint speeds at the sample, or
        None when the law has none to hand over.

        Why: sampled with a zero-order hold, a derivative gain acts on the fast hub dynamics explicitly, and
        on a flexible arm (hub inertia 8e-5 kg m^2 against Kv ~ 10 N m s/rad, Mishra 2022 Table 4) that
        is stable only for steps of tens of microseconds. With ``derivative_to_plant`` set, :meth:`step`
        attaches G to its output and the plant integrates u_k + G (theta_dot - theta_dot_k) inside its own
        step (the plant FMU's ``torque_speed_derivative`` bond, design §3.4): the derivative acts
        continuously, the rest of the law stays sampled. Laws that support it override this."""
        return None

    def prepare(self, m: Measurement | None, r: Reference | None) -> None:
        """Hook of :meth:`step`: called with the measurement and reference the step holds before its
        evaluations (on_sample, output, the four RK4 stages) and with ``(None, None)`` after them.

        Whatever a law computes from (m, r) alone (model terms at the measured state, targets) is the same in
        all of them, so it may be computed once per step, recognised by object identity (``m is ...``). The
        default does nothing. ``output``/``derivative`` must stay correct when called outside a step (the
        monolithic reference, where m changes at every stage): what is kept must be keyed on the objects
        passed in, and dropped on ``prepare(None, None)``.
        """

    # ------------------------------------------------------------------------------- helpers
    def reset(self) -> None:
        self.xc = self.initial_state()
        self._t_last_sample = None

    def to_voltage(self, u: np.ndarray) -> np.ndarray | None:
        """u' = Kt^-1 u (eq 3.59), clipped to +-voltage_limit when set (the report's +-50 V run)."""
        if self.Kt is None:
            return None
        v = u / self.Kt
        if self.voltage_limit is not None:
            lim = np.broadcast_to(np.asarray(self.voltage_limit, dtype=float), v.shape)
            v = np.clip(v, -lim, lim)
        return v

    def finish(self, u: np.ndarray, **info) -> ControlOutput:
        return ControlOutput(u=u, voltage=self.to_voltage(u), info=info)

    def step(self, t: float, h: float, m: Measurement, r: Reference) -> ControlOutput:
        """Sampled use: fire the discrete events at t, take the output at t, then advance xc to t + h
        with the measurement and reference held (RK4 on the controller states only)."""
        self.prepare(m, r)
        try:
            self.xc = self.on_sample(t, self.xc, m, r)
            out = self.output(t, self.xc, m, r)
            if self.derivative_to_plant:
                self.hand_over_derivative(out, self.speed_feedback(t, self.xc, m, r), m)
            if self.n_states:
                self.xc = self.advance_states(t, h, self.xc, m, r)
        finally:
            self.prepare(None, None)
        return out

    def hand_over_derivative(self, out: ControlOutput, G: np.ndarray | None, m: Measurement) -> None:
        """Attach G = d u / d theta_dot to ``out`` (see :meth:`speed_feedback`): in voltage, Kt^-1 G with the
        rows of clipped voltages zero (a clipped voltage does not move with the speed)."""
        if G is None:
            raise ValueError(f"derivative_to_plant: the {self.name} law has no derivative gain to hand to the plant")
        G = np.asarray(G, dtype=float)
        out.speed_gain, out.theta_dot_sample = G, np.array(m.theta_dot, dtype=float)
        if out.voltage is not None:
            Gv = G / self.Kt[:, None]
            if self.voltage_limit is not None:
                lim = np.broadcast_to(np.asarray(self.voltage_limit, dtype=float), out.voltage.shape)
                Gv[np.abs(out.voltage) >= lim] = 0.0
            out.voltage_speed_gain = Gv

    def advance_states(self, t: float, h: float, x: np.ndarray, m: Measurement, r: Reference) -> np.ndarray:
        """The states at t + h from x at t with m and r held: one classical RK4 step of ``derivative``
        (called by :meth:`step` after the output; a law may override it where it knows a stage's result)."""
        f = lambda tt, xx: self.derivative(tt, xx, m, r)  # noqa: E731
        k1 = f(t, x)
        k2 = f(t + h / 2, x + h / 2 * k1)
        k3 = f(t + h / 2, x + h / 2 * k2)
        k4 = f(t + h, x + h * k3)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    def get_state(self) -> dict:
        """Everything needed to restore this controller bitwise (FMU state save/restore)."""
        return {"xc": self.xc.copy(), "t_last_sample": self._t_last_sample}

    def set_state(self, state: dict) -> None:
        self.xc = np.array(state["xc"], dtype=float)
        self._t_last_sample = state["t_last_sample"]


def has_events(ctrl: Controller) -> bool:
    """Whether a law has discrete events (an ``on_sample`` other than the identity of :class:`Controller`)."""
    return type(ctrl).on_sample is not Controller.on_sample


def event_interval(ctrl: Controller, given: float = 0.0) -> float:
    """Seconds between the ``on_sample`` events of a continuously evaluated law (0: only the first one, at
    the start time, or none), one rule for the Model Exchange controllers (fmus/runtime_me.py) and the
    continuous reference (harness/reference/continuous.py):

    ``given`` (the ME FMU's ``event_interval`` parameter) when > 0; else, for a law with events, its own
    ``model_update_interval`` (the report's parameter hold, §6.5), else its termination rule's check interval
    (§6.6: "terminate when trace R decreases by less than 0.5 over one update step", L4790). A termination
    rule checked "at every sample" of a controller that updates continuously has no instant: ValueError
    naming ``event_interval``."""
    if given > 0:
        return float(given)
    if not has_events(ctrl):
        return 0.0
    T = float(getattr(ctrl, "model_update_interval", 0.0) or 0.0)
    if T > 0:
        return T
    rule = getattr(ctrl, "termination", None)
    if rule is not None:
        Ti = rule.check_interval(0.0)
        if Ti > 0:
            return Ti
        raise ValueError("parameter 'event_interval' = 0.0: the termination rule is checked at every sample "
                         "and the controller updates continuously (model_update_interval = 0), so the check "
                         "has no instant; give event_interval (s), e.g. the report's 10 ms update step")
    return 0.0
