"""The adaptive controller of report §6.3 for compliant arms with an uncertain payload, with the parameter hold
of §6.5 and the estimation termination of §6.6.

Source: Tesar, Tosunoglu & Lin (1990), seed ``002_28ef8c0aea08b32c.txt``, eqs 6.59-6.105 (L3924-L4209),
§6.4.1-6.4.4 (L4213-L4270), §6.5 (L4625-L4786), §6.6 (L4788-L4792), §6.7 (L4949-L4951); restated in
``docs/reference/adaptive-ch6.md`` §3 (the per-update algorithm is §3.5), §5 and §6.

Per evaluation (adaptive-ch6.md §3.5), with q = [theta; beta], beta_r = 0 and diagonal gains:

    qdd_d = qdd_r - Kp (qd - qd_r) - KI (q - q_r)                                       (6.71-6.72)
    e     = (qd - qd_r) + Kp (q - q_r) + KI int(q - q_r)                                (6.73)
    h     = (M_k + M_u(a_hat)) qdd_d + f_k + f_u(a_hat) = M_k qdd_d + f_k + Z1 a_hat,   Z1 = Y(q, qd, qdd_d)
    u1    = h_theta,  S1 = h_beta                                                       (6.79, 6.81, 6.80)
    Md_e  = (Mdot_k + Mdot_u(a_hat)) e,  S2 = Md_e_beta / 2                             (6.94-6.95)
    gamma1 = e_b'(-K beta - S1 + S2) + (alpha1/rho) e'e                                 (6.103)
    u3    = -gamma1 e_t / (e_t'e_t)  if e_t'e_t > guard, else 0                         (6.105, L4253)
    u2    = u3 - Md_e_theta / 2;   u = u1 + u2;   voltage u' = Kt^-1 u                  (6.94, 6.78, 3.59)
    a_hat' = R (rho Z2'/2 - rho Z1' e - Z0' eps),  R' = sigma R - R Z0'Z0 R              (6.98, 6.48)

f_k includes the motor damping and shaft stiffness D theta_d + Kc theta (6.66-6.69); "K beta" stands for the
known arm's spring (and, if any, structural damping) forces. With this law, whenever e_t'e_t exceeds the
guard, dV/dt = -alpha1 e'e - eps'eps/2 - sigma a_tilde'R^-1 a_tilde/2 for V = rho e'M e/2 + a_tilde'R^-1 a_tilde/2
(6.83, 6.102; claim 3 of adaptive-ch6.md §8).

Readings chosen (adaptive-ch6.md §9; each is a parameter or documented here):

* Estimator: information form (:mod:`controllers.estimation`): states R^-1 and eta = R^-1 a_hat, a_hat = (R^-1)^-1 eta;
  the same law, exactly, without integrating the stiff R Z0'Z0 term explicitly.
* Z0 and U: the acceleration-free momentum form of :class:`controllers.regressor.IntegratedRegressor`; the
  running integrals are continuous states; U uses the applied input (after any voltage clipping).
* Sampled use (``step``) and ``plant_integrals``: advanced by the controller with the measurement held over
  its sample, the integrals are a left-endpoint rule against forces the plant applies continuously; with the
  Ch. 6 motor damping D (up to 1.3e5 N m s/rad) Z0 a_true - U drifts by ~(h/2) D theta_dot per sample
  (~15 N m s after 0.2 s at 1 ms, 8 % of |U|). With ``plant_integrals=True`` the state parts of the
  integrands (``IntegratedRegressor.state_integrand``) come from the plant, which integrates them with its
  own state and substeps (``Measurement.integrals``; fmus/runtime.py): the Xi/xi states hold the offsets set
  at the first sample, Z0 and U are exact at each sample (to the plant's integration error: 6e-9 of |U|) and
  held over it, and the command's part int [u; 0] advances by the command held over the sample, which is
  what the plant is driven with. In the parameter hold the hold's Z0_o, U_o are those exact values at the
  update instants. Inside an ODE (continuous use) the controller's own integrals are already exact.
* Derivative hand-off (``derivative_to_plant``, sampled use only): the law's cancellation of the motor damping
  D theta_dot (in u1) goes to the plant, which applies u_k + D (theta_dot - theta_dot_k) inside its step; U
  takes the applied input's exact integral (``speed_feedback`` and the comment above it).
* Parameter hold (``model_update_interval`` T_c > 0; the report's scheme, design mode A, F3): at update
  instants (``on_sample`` every T_c) the controller samples the state and holds the known-arm terms
  M_k, f_k, Mdot_k, the payload basis (Jacobians, [(f)_i], [I_i* qd], the Z0 integrand), Z0_o and U_o.
  Between updates, e, qdd_d, the spring and motor-damping terms (K beta, D theta_d: diagonal products of
  measured signals, no model evaluation) and u are fresh; Z1 and Z2 are formed from the held basis with
  the fresh qdd_d and e; R^-1 and eta are integrated at the plant rate with the held Z0_o and U_o (so
  eps_o = Z0_o a_hat - U_o with the current a_hat, eq 6.136-6.138); the Z0/U integrals advance with the
  held integrands and the fresh u and passive forces (eq 6.135). a_hat uses the current R (not R_o).
* T_c = 0: every quantity fresh at every evaluation ("update effect omitted", F6: the controller inside the
  plant's right-hand side when integrated monolithically; ``on_sample`` is then only needed for the
  initial momentum of a start from motion and for termination checks).
* Termination: :class:`controllers.estimation.TerminationRule` checked in ``on_sample`` (at update instants
  by default); after a stop a_hat and R (and the Z0/U integrals) are frozen.
* u3 guard: e_t'e_t <= ``u3_guard`` gives u3 = 0 (F1, default 1e-12 (rad/s)^2); ``info["guard_active"]``.
* Non-adaptive (``adaptive=False``, §6.7, F7): the same structure with a_hat fixed at the initial estimate.
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass, field

import numpy as np

from plant.description import RobotDescription
from plant.dynamics import Dynamics
from plant.presets import preset

from .base import ControlOutput, Controller, Measurement, Parameter, Reference
from .design import diag_gains
from .estimation import InformationLS, TerminationRule, lapack_inv, lapack_solve
from .parameters import diag_vector
from .regressor import _B_MAP, N_PARAMS, ArmTerms, IntegratedRegressor, spatial_inertia  # noqa: F401

__all__ = ["CH6_INITIAL", "Evaluation", "AdaptiveController", "ch6_controller", "ch6_defaults"]

#: Initial payload estimates of Tables 6.11 (zero set) and 6.12 (overestimated set), order of eq 6.14.
CH6_INITIAL = {
    "zero": (0.0,) * 10,
    "over": (120.0, 18.0, 18.0, 18.0, 15.0, 8.0, 8.0, 15.0, 8.0, 15.0),
}


@dataclass
class Evaluation:
    """Every intermediate of one controller evaluation (diagnostics, tests, recording)."""

    t: float
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_d: np.ndarray
    e: np.ndarray
    a_hat: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    u3: np.ndarray
    u: np.ndarray
    voltage: np.ndarray | None
    u_applied: np.ndarray
    S1: np.ndarray
    S2: np.ndarray
    gamma1: float
    guard_active: bool
    Z1: np.ndarray
    passive: np.ndarray
    terms: ArmTerms
    estimating: bool
    Z0: np.ndarray | None = None
    U: np.ndarray | None = None
    Z2: np.ndarray | None = None
    extra: np.ndarray | None = None
    derivative: np.ndarray | None = field(default=None, repr=False)

    @property
    def eps(self) -> np.ndarray | None:
        return None if self.Z0 is None else self.Z0 @ self.a_hat - self.U


@dataclass
class _Hold:
    t: float
    terms: ArmTerms
    Z0: np.ndarray
    U: np.ndarray


class _Prepared:
    """What the law computes from the measurement and reference alone (``key``: their bytes) and, once
    attached (``S``), from them and the model terms in use; shared by every evaluation at the same (m, r):
    the output and the four RK4 stages of ``Controller.step``, or an output/derivative pair."""

    __slots__ = ("key", "q", "qd", "q_ref", "qd_ref", "dq", "qdd_d", "e0", "passive", "pbn", "fresh", "S",
                 "Z1", "h0", "E", "KTs", "W", "dx0", "dx0_frozen", "dx0_held", "held_for", "PXi", "Pxi", "Gq")


def _positive(value, field_name: str) -> float:
    x = float(value)
    if not math.isfinite(x) or x <= 0:
        raise ValueError(f"{field_name}: expected a finite number > 0, got {value!r}")
    return x


class AdaptiveController(Controller):
    """The §6.3 adaptive controller (or its non-adaptive variant) on a known arm plus a 10-parameter payload.

    ``known``: the arm without the uncertain payload (its payload, if any, is part of the known model and a_hat
    is then the payload added on top). ``Kp``, ``KI``: diagonal gains over q = [theta; beta] (the report's
    names: Kp multiplies the velocity error in qdd_d). ``rho`` > 0, ``alpha1`` (default rho, F2),
    ``sigma`` >= 0, ``R0`` (scalar, diagonal or matrix), ``a0`` initial estimate (10), ``adaptive``,
    ``model_update_interval`` (s, 0 = continuous), ``termination`` (a TerminationRule or None),
    ``u3_guard`` ((rad/s)^2), ``voltage_limit`` (V, None = none as in Ch. 6), ``backend``: the kernels of
    the known-arm and payload terms (:class:`controllers.regressor.IntegratedRegressor`; "auto": Pinocchio
    when installed and the arm is lumped, else "lagrange"; the same terms to round-off). ``plant_integrals``:
    in sampled use, take the state parts of Z0 and U from the plant's running integrals carried by the
    measurement (``Measurement.integrals``, the module docstring) instead of integrating them with the
    measurement held.

    Continuous states (``derivative``): the integrals int(q - q_r) (n), the estimator [eta; R^-1] (110),
    the Z0/U running integrals Xi (n x 10) and xi (n); plus discrete entries changed only by ``on_sample``
    (zero derivative): estimating flag, initialised flag, t0, and the termination rule's state.
    """

    name = "adaptive-ch6"

    def __init__(self, known: RobotDescription | Dynamics, *, Kp, KI, rho: float, alpha1: float | None = None,
                 sigma: float = 0.0, R0=1e3, a0=None, adaptive: bool = True,
                 model_update_interval: float = 0.0, termination: TerminationRule | None = None,
                 u3_guard: float = 1e-12, voltage_limit=None, backend: str = "auto",
                 plant_integrals: bool = False):
        self.ireg = IntegratedRegressor(known, backend=backend)
        self.plant_integrals = bool(plant_integrals)
        self._last_regression: tuple | None = None  # (Z0, U) of the last output
        self.reg = self.ireg.payload
        self.dynamics = self.ireg.dynamics
        model = self.ireg.model
        nt, nb, n = model.n_theta, model.n_beta, model.nq
        self.nq = n
        self.kp = diag_vector(Kp, "Kp", n)
        self.ki = diag_vector(KI, "KI", n)
        self.rho = _positive(rho, "rho")
        self.alpha1 = self.rho if alpha1 is None else _positive(alpha1, "alpha1")
        self.ls = InformationLS(N_PARAMS, sigma)
        self.sigma = self.ls.sigma
        self.R0 = R0
        self.a0 = np.zeros(N_PARAMS) if a0 is None else diag_vector(a0, "a0", N_PARAMS)
        self._est0 = self.ls.initial(self.a0, R0)  # validates R0
        self.adaptive = bool(adaptive)
        T = float(model_update_interval)
        if not math.isfinite(T) or T < 0:
            raise ValueError(f"model_update_interval: expected a number >= 0, got {model_update_interval!r}")
        self.model_update_interval = T
        if termination is not None and not isinstance(termination, TerminationRule):
            raise ValueError("termination: expected a TerminationRule or None")
        self.termination = termination
        g = float(u3_guard)
        if not math.isfinite(g) or g < 0:
            raise ValueError(f"u3_guard: expected a number >= 0, got {u3_guard!r}")
        self.u3_guard = g
        # state layout
        sizes = [("ie", n), ("est", self.ls.size), ("Xi", n * N_PARAMS), ("xi", n), ("flags", 3),
                 ("term", len(TerminationRule.STATE))]
        self._sl: dict[str, slice] = {}
        off = 0
        for key, size in sizes:
            self._sl[key] = slice(off, off + size)
            off += size
        self._n_states = off
        self._hold: _Hold | None = None
        self._terms_cache: tuple | None = None
        self._eval_cache: tuple | None = None
        self._drop_prepared()
        self._step_m = self._step_r = self._step_eval = None
        sl = self._sl
        p = N_PARAMS
        self._i_est = sl["est"].start
        self._sl_eta = slice(self._i_est, self._i_est + p)
        self._sl_lam = slice(self._i_est + p, self._i_est + p + p * p)
        self._i_flag0 = sl["flags"].start
        self._c_alpha = self.alpha1 / self.rho
        self._sl_ie, self._sl_Xi, self._sl_xi = sl["ie"], sl["Xi"], sl["xi"]
        self._sl_est = sl["est"]
        self._sl_xit = slice(sl["xi"].start, sl["xi"].start + nt)
        self._zeros_b = np.zeros(nb)
        self._last_lam = None
        # the derivative hand-off (speed_feedback): the motor damping block of the known arm's passive forces
        self._handed_gain = np.ascontiguousarray(self.ireg.passive_map[:nt, n:n + nt])
        Kt = model.Kt if model.description.has_actuators else None
        super().__init__(nt, nb, Kt=Kt, voltage_limit=voltage_limit)
        self.parameters = {
            "Kp": Parameter(tuple(self.kp), "1/s", "gain on the velocity error in qdd_d (report's K_p, eq 6.71)"),
            "KI": Parameter(tuple(self.ki), "1/s^2", "gain on the position error in qdd_d (report's K_I)"),
            "rho": Parameter(self.rho, "", "weight of the tracking part of V (eq 6.83)"),
            "alpha1": Parameter(self.alpha1, "", "decay rate in the u3 condition (eq 6.101)"),
            "sigma": Parameter(self.sigma, "1/s", "exponential forgetting rate of the least squares (6.42)"),
            "R0": Parameter(R0 if np.ndim(R0) == 0 else tuple(np.ravel(R0)), "", "initial R (6.52)"),
            "a0": Parameter(tuple(self.a0), "kg, kg m, kg m^2", "initial payload estimate (eq 6.14 order)"),
            "adaptive": Parameter(self.adaptive, "", "estimate the payload (False: fixed a0, §6.7)"),
            "model_update_interval": Parameter(T, "s", "parameter-hold interval of the model terms "
                                                       "(0: continuous; §6.5, mode A)"),
            "termination_threshold": Parameter(
                None if termination is None else float(termination.threshold),
                "" if termination is None or termination.per == "step" else "1/s",
                "trace(R) decrease per check below which estimation stops (§6.6; None: never)"),
            "u3_guard": Parameter(g, "rad^2/s^2", "e_theta'e_theta at or below which u3 = 0"),
            "plant_integrals": Parameter(self.plant_integrals, "", "Z0 and U from the plant's running "
                                         "integrals (Measurement.integrals) instead of the controller's own"),
        }

    # ------------------------------------------------------------------------------------- contract
    @property
    def n_states(self) -> int:
        return self._n_states

    def initial_state(self) -> np.ndarray:
        x = np.zeros(self._n_states)
        x[self._sl["est"]] = self._est0
        x[self._sl["flags"]] = (1.0 if self.adaptive else 0.0, 0.0, 0.0)  # estimating, initialised, t0
        x[self._sl["term"]] = TerminationRule.initial_state()
        return x

    def reset(self) -> None:
        super().reset()
        self._hold = None
        self._terms_cache = None
        self._eval_cache = None
        self._drop_prepared()

    def _drop_prepared(self) -> None:
        self._prep_last: _Prepared | None = None  # value-keyed (see _prepared)
        self._prep_step: _Prepared | None = None  # the one of the step in progress
        self._const_cache: tuple | None = None  # (terms, [Jbd; -Mdot/2], BK, KTs, Mdot qd - f, -KTs/2)
        self._hold_products: tuple | None = None  # (hold, Z0, U, Z0'Z0, Z0'U)
        self._frozen: list | None = None  # [estimator state bytes, Lam, a_hat, trace R or None]: stopped
        self._frozen_terms: tuple | None = None  # (S, frozen, M, f, Mdot) of _frozen_model

    def prepare(self, m: Measurement | None, r: Reference | None) -> None:
        """Within ``step`` the measurement and reference are held: everything computed from them (targets,
        model terms, Z1, ...) serves the output and all four RK4 stages, found by object identity."""
        self._step_m, self._step_r, self._prep_step = m, r, None
        self._step_eval = None  # (xc, t, evaluation) of the step's output: its RK4 stage k1

    def derivative(self, t: float, xc: np.ndarray, m: Measurement, r: Reference) -> np.ndarray:
        if m is self._step_m and r is self._step_r and m is not None:
            # Inside step: k1 is the output's point (same array, served by the output's evaluation); the
            # other stages are new points nothing else asks about, so no Evaluation is built or cached for
            # them (the same law from fewer intermediates, round-off apart).
            se = self._step_eval
            if se is not None and se[0] is xc and se[1] == t and se[2].derivative is not None:
                return se[2].derivative
            xc = np.asarray(xc, dtype=float)
            return self._evaluate(t, xc, self._prepared(m, r), True, full=False)
        return self.evaluate(t, xc, m, r, with_derivative=True).derivative

    def advance_states(self, t: float, h: float, x: np.ndarray, m: Measurement, r: Reference) -> np.ndarray:
        """Controller.advance_states (RK4 with m, r held), with one shortcut: once estimation has stopped the
        derivative does not depend on the state (only int(q - q_r) moves, at the held q - q_r; a_hat, R and
        the Z0/U integrals are frozen), so the four stages are the same vector and are not evaluated again;
        the combination is the same arithmetic with k1 = k2 = k3 = k4."""
        if x[self._i_flag0]:
            return super().advance_states(t, h, x, m, r)
        k = self.derivative(t, x, m, r)
        return x + h / 6 * (k + 2 * k + 2 * k + k)

    # ------------------------------------------------------------------ the derivative hand-off
    # Sampled at 1 ms, the law's u1 (6.79) cancels the motor damping D theta_dot of f_k (6.66-6.69) with the
    # speed held over the sample, against the plant's -D theta_dot acting continuously: an explicit step on the
    # motor pole (-D/J ~ -3200 1/s on ch6-6link), which bends the sampled trajectory away from the continuous
    # loop's (trace R of the §6.4.6 zero run: 15 % at 1.67 s). Handed to the plant (derivative_to_plant) the
    # cancellation acts inside the plant's step: u = u_k + D (theta_dot - theta_dot_k). The shaft stiffness
    # Kc theta is the other such term; Kc = 0 on both Ch. 6 presets, so it is not handed over.
    #
    # The integrated regression then needs the integral of that applied input (U, eq 6.41): over the samples
    # int u = sum_k h (u_k - D theta_dot_k) + D (theta(t) - theta(t0)) exactly, for a constant D. The xi
    # states accumulate the first part (step), U adds D theta at the sample (_handed_integral), and the
    # initial offsets take -D theta(t0) (on_sample). Only in sampled use (inside step): in continuous use
    # (the Model Exchange twin, the references' continuous mode) the switch changes nothing.
    @property
    def derivative_to_plant(self) -> bool:
        return self._derivative_to_plant

    @derivative_to_plant.setter
    def derivative_to_plant(self, on: bool) -> None:
        if on and self.voltage_limit is not None:
            # a clipped voltage drops its row of the handed gain at some samples: D theta would no longer
            # telescope (see above); Ch. 6 has no voltage limit
            raise ValueError("derivative_to_plant: the adaptive law hands the motor damping to the plant only "
                             "without a voltage limit (voltage_limit = 0)")
        self._derivative_to_plant = bool(on)

    def speed_feedback(self, t, xc, m: Measurement, r: Reference) -> np.ndarray:
        """d u / d theta_dot of the law's part linear in the speeds with constant coefficients: the cancelled
        motor damping, diag(D) (Controller.speed_feedback; the comment above)."""
        return self._handed_gain

    def _handed_integral(self, p: _Prepared) -> np.ndarray | None:
        """[D theta; 0] at the prepared measurement while the hand-off is in use (inside step), else None."""
        if not self._derivative_to_plant or p is not self._prep_step or p is None:
            return None
        g = p.Gq
        if g is None:
            g = p.Gq = np.concatenate((self._handed_gain @ p.q[:self.n_theta], self._zeros_b))
        return g

    def use_plant_integrals(self, on: bool) -> None:
        """Switch ``plant_integrals`` (before the first sample: the states' meaning changes with it)."""
        self.plant_integrals = bool(on)
        self._terms_cache = None
        self._eval_cache = None
        self._drop_prepared()

    def step(self, t: float, h: float, m: Measurement, r: Reference) -> ControlOutput:
        """Controller.step; with ``plant_integrals`` the command's part of U, int [u; 0], advances by the
        command held over the sample (what the plant is driven with: exact), the rest of Z0 and U comes
        from the plant's integrals at the samples (so Z0 and U are held at their sample values over it)."""
        out = super().step(t, h, m, r)
        if self.xc[self._i_flag0]:
            if self.plant_integrals:
                u = out.u if (self.Kt is None or self.voltage_limit is None) else self.Kt * out.voltage
                self.xc[self._sl_xit] += h * u
            if out.speed_gain is not None:  # the hand-off: int u = sum h (u_k - D theta_dot_k) + D theta (above)
                self.xc[self._sl_xit] -= h * (self._handed_gain @ np.asarray(m.theta_dot, dtype=float))
        return out

    def output(self, t: float, xc: np.ndarray, m: Measurement, r: Reference) -> ControlOutput:
        # with the derivative: the RK4 stage k1 of ``step`` (or a monolithic integrator's derivative call at
        # the same point) is then served by the evaluation cache
        if m is self._step_m and r is self._step_r and m is not None and not xc[self._i_flag0]:
            return self._frozen_output(t, xc, self._prepared(m, r))  # inside step, estimation stopped
        self._last_lam = None
        ev = self.evaluate(t, xc, m, r, with_derivative=True)
        self._last_regression = (ev.Z0, ev.U)
        Lam = self._last_lam  # InformationLS.unpack of this xc when evaluated just now
        frozen = self._frozen
        if Lam is not None and frozen is not None and frozen[1] is Lam:
            trace_R = self._frozen_trace(frozen)
        else:
            trace_R = self.trace_R(xc) if Lam is None else float(lapack_inv(Lam).trace())  # InformationLS.trace_R
        return ControlOutput(u=ev.u, voltage=ev.voltage, info={
            "guard_active": ev.guard_active, "estimating": ev.estimating, "a_hat": ev.a_hat,
            "trace_R": trace_R, "e": ev.e})

    # Once estimation has stopped (F4), a_hat and R are constants of the rest of the run, and in step the law
    # needs no payload regressor: with the model terms S in use (held or fresh) and a the frozen estimate,
    #     M = M_k + M_u(a) = M_k + Jb' Phi(a) Jb       (6.64)      f = f_k + Y0 a = f_k + [(f)_i] a
    #     Mdot = Mdot_k + Mdot_u(a) = Mdot_k + Jbd' Phi Jb + Jb' Phi Jbd   (6.92)
    # are formed once per (S, a), and a step is h = M qdd_d + f (+ passive on theta), Md_e = Mdot e and the
    # rest of the law as in _evaluate. The same law as _evaluate's Z1 a_hat and B(v) a_hat forms (M_u(a) qdd
    # = [I_i* qdd] a by linearity in a): the same numbers up to the order of the sums.
    def _frozen_estimate(self, xc: np.ndarray) -> list:
        """[estimator state bytes, Lam, a_hat, trace R or None] of a stopped estimation, found by value."""
        key = xc[self._sl_est].tobytes()
        frozen = self._frozen
        if frozen is None or frozen[0] != key:
            Lam = xc[self._sl_lam].reshape(N_PARAMS, N_PARAMS)
            Lam = 0.5 * (Lam + Lam.T)  # InformationLS.unpack
            frozen = self._frozen = [key, Lam, lapack_solve(Lam, xc[self._sl_eta]), None]
        return frozen

    @staticmethod
    def _frozen_trace(frozen: list) -> float:
        if frozen[3] is None:
            frozen[3] = float(lapack_inv(frozen[1]).trace())  # InformationLS.trace_R
        return frozen[3]

    def _frozen_model(self, S: ArmTerms, frozen: list) -> tuple:
        """(M, f, Mdot) of the known arm plus the payload at the frozen estimate, for the model terms S."""
        c = self._frozen_terms
        if c is None or c[0] is not S or c[1] is not frozen:
            kin, a = S.kin, frozen[2]
            Phi = spatial_inertia(a)
            PJ = Phi @ kin.Jb
            X = kin.Jbd.T @ PJ
            c = self._frozen_terms = (S, frozen, S.M + kin.Jb.T @ PJ, S.f + S.Y0 @ a, S.Mdot + (X + X.T))
        return c[2:]

    def _frozen_output(self, t: float, xc: np.ndarray, p: _Prepared) -> ControlOutput:
        """output() inside step once estimation has stopped: the law from _frozen_model's terms."""
        nt = self.n_theta
        e = p.e0 + self.ki * xc[self._sl_ie]  # 6.73
        S = self._terms_in_use(t, xc, p)
        frozen = self._frozen_estimate(xc)
        M, f, Mdot = self._frozen_model(S, frozen)
        h = M @ p.qdd_d + f  # (M_k + M_u) qdd_d + f_k + f_u: u1 and S1 (6.79-6.81)
        h[:nt] += p.passive[:nt]
        Md_e = Mdot @ e
        e_t, e_b = e[:nt], e[nt:]
        ee = float(e_t @ e_t)
        guard = ee <= self.u3_guard
        S2 = 0.5 * Md_e[nt:]
        gamma1 = float(e_b @ (p.pbn - h[nt:] + S2)) + self._c_alpha * float(e @ e)  # 6.103
        u3 = np.zeros(nt) if guard else (-gamma1 / ee) * e_t  # 6.105
        u = h[:nt] + (u3 - 0.5 * Md_e[:nt])  # u1 + u2 (6.94, 6.78)
        return ControlOutput(u=u, voltage=self.to_voltage(u), info={
            "guard_active": guard, "estimating": False, "a_hat": frozen[2].copy(),
            "trace_R": self._frozen_trace(frozen), "e": e})

    def on_sample(self, t: float, xc: np.ndarray, m: Measurement, r: Reference) -> np.ndarray:
        """Discrete events at a sample: initial momentum (first sample), parameter-hold refresh (every
        ``model_update_interval``), termination check."""
        xc = np.array(xc, dtype=float)
        sl = self._sl
        flags = xc[sl["flags"]]
        p = self._prepared(m, r)
        q, qd = p.q, p.qd
        if not flags[1]:
            # Z0(t0) = U(t0) = 0: subtract the initial momenta (zero for the report's start from rest).
            terms = self._fresh_terms(q, qd)
            Xi0, xi0 = self.ireg.initial_integrals(terms)
            if self.plant_integrals:  # the states are offsets on the plant's integrals (zero at its start)
                Xi0, xi0 = Xi0 - p.PXi, xi0 - p.Pxi
            g = self._handed_integral(p)
            if g is not None:  # U adds D theta at each sample: start it from zero (the hand-off, above)
                xi0 = xi0 - g
            xc[sl["Xi"]] = Xi0.ravel()
            xc[sl["xi"]] = xi0
            flags[1], flags[2] = 1.0, t
        T = self.model_update_interval
        if T > 0 and (self._hold is None or t - self._hold.t >= T * (1.0 - 1e-9)):
            self._refresh_hold(t, xc, p)
        rule = self.termination
        if rule is not None and flags[0]:
            term = xc[sl["term"]]
            if rule.due(term, t, T):
                Lam, _ = self.ls.unpack(xc[sl["est"]])
                term = rule.update(term, t, self.ls.trace_R(Lam), t0=flags[2])
                xc[sl["term"]] = term
                if rule.stopped(term):
                    flags[0] = 0.0  # freeze a_hat and R (F4)
        xc[sl["flags"]] = flags
        self._t_last_sample = t
        self._eval_cache = None
        return xc

    # ---------------------------------------------------------------------------------- evaluation
    def _q(self, m: Measurement) -> tuple[np.ndarray, np.ndarray]:
        return (np.concatenate([np.asarray(m.theta, float), np.asarray(m.beta, float)]),
                np.concatenate([np.asarray(m.theta_dot, float), np.asarray(m.beta_dot, float)]))

    def _fresh_terms(self, q: np.ndarray, qd: np.ndarray) -> ArmTerms:
        key = (q.tobytes(), qd.tobytes())  # bytes: equal bytes give the same terms (cheaper than array_equal)
        c = self._terms_cache
        if c is not None and c[0] == key:
            return c[1]
        terms = self.ireg.terms(q, qd)
        self._terms_cache = (key, terms)
        return terms

    def _refresh_hold(self, t: float, xc: np.ndarray, p: _Prepared) -> None:
        terms = self._fresh_terms(p.q, p.qd)
        Xi, xi = self._integrals(xc, p)
        Z0, U = self.ireg.outputs(terms, Xi, xi)
        self._hold = _Hold(t, terms, Z0, U)
        self._eval_cache = None

    def _integrals(self, xc: np.ndarray, p: _Prepared) -> tuple[np.ndarray, np.ndarray]:
        """The running integrals (Xi, xi) at the state xc and the prepared measurement: the states, plus the
        plant's integrals when they are used (the states are then their offsets, set at the first sample)."""
        Xi = xc[self._sl_Xi].reshape(self.nq, N_PARAMS)
        xi = xc[self._sl_xi]
        if self.plant_integrals:
            Xi, xi = Xi + p.PXi, xi + p.Pxi
        g = self._handed_integral(p)
        if g is not None:  # the handed-over damping's part of int [u; 0] (the hand-off, above)
            xi = xi + g
        return Xi, xi

    def evaluate(self, t: float, xc: np.ndarray, m: Measurement, r: Reference,
                 with_derivative: bool = False) -> Evaluation:
        """All intermediates of the law at (t, xc, m, r); cached for the output/derivative pair."""
        xc = np.asarray(xc, dtype=float)
        p = self._prepared(m, r)
        key = (t, xc.tobytes(), p.key)
        c = self._eval_cache
        if c is not None and c[0] == key and (c[1].derivative is not None or not with_derivative):
            ev = c[1]
        else:
            ev = self._evaluate(t, xc, p, with_derivative)
            self._eval_cache = (key, ev)
        if m is self._step_m and r is self._step_r:
            self._step_eval = (xc, t, ev)
        return ev

    # The evaluation is split by what it depends on. From (m, r) alone (:meth:`_prepared`): q, qd, the
    # targets qdd_d, e minus its integral part, the passive forces. From (m, r) and the model terms S in use
    # (:meth:`_attach`): Z1 = Y0 + [I_i* qdd_d], M_k qdd_d + f_k (+ passive on theta), the stacked matrices of
    # the products with e and a_hat. Per evaluation only what depends on the controller state remains.
    def _prepared(self, m: Measurement, r: Reference) -> _Prepared:
        if m is self._step_m and r is self._step_r and self._prep_step is not None:
            return self._prep_step  # the step in progress holds m and r
        qq = np.concatenate((np.asarray(m.theta, float), np.asarray(m.beta, float),
                             np.asarray(m.theta_dot, float), np.asarray(m.beta_dot, float)))
        thr = np.asarray(r.theta, float)
        thdr = np.asarray(r.theta_dot, float)
        thddr = np.asarray(r.theta_ddot, float)
        key = (qq.tobytes(), thr.tobytes(), thdr.tobytes(), thddr.tobytes())
        if self.plant_integrals:
            if m.integrals is None:
                raise ValueError("plant_integrals: the measurement carries no plant integrals "
                                 "(Measurement.integrals; IntegratedRegressor.state_integrand)")
            PI = np.asarray(m.integrals, dtype=float)
            key += (PI.tobytes(),)
        p = self._prep_last
        if p is None or p.key != key:
            n, nt = self.nq, self.n_theta
            if qq.shape != (2 * n,):
                raise ValueError(f"measurement: expected {nt} theta and {n - nt} beta values and their rates")
            p = _Prepared()
            p.key, p.q, p.qd = key, qq[:n], qq[n:]
            zb = self._zeros_b
            if thr.shape != (nt,) or thdr.shape != (nt,) or thddr.shape != (nt,):  # scalars: broadcast
                thr, thdr, thddr = (np.broadcast_to(x, (nt,)) for x in (thr, thdr, thddr))
            ref = np.concatenate((thr, zb, thdr, zb, thddr, zb))  # [q_r; qd_r; qdd_r], beta_r = 0
            q_ref, qd_ref, qdd_ref = ref[:n], ref[n:2 * n], ref[2 * n:]
            dqq = qq - ref[:2 * n]
            dq, dqd = dqq[:n], dqq[n:]
            p.q_ref, p.qd_ref, p.dq = q_ref, qd_ref, dq
            p.qdd_d = qdd_ref - self.kp * dqd - self.ki * dq  # 6.71-6.72
            p.e0 = dqd + self.kp * dq  # 6.73 without KI int(q - q_r)
            p.passive = np.dot(self.ireg.passive_map, qq)  # D theta_d + Kc theta, K beta (+ D_s beta_d)
            p.pbn = -p.passive[nt:]
            p.fresh = p.S = p.dx0_frozen = p.held_for = None
            p.PXi = p.Pxi = p.Gq = None
            if self.plant_integrals:
                k = n * N_PARAMS
                if PI.shape != (self.ireg.state_integrand_size,):
                    raise ValueError(f"measurement: expected {self.ireg.state_integrand_size} plant integrals, "
                                     f"got shape {PI.shape}")
                p.PXi, p.Pxi = PI[:k].reshape(n, N_PARAMS), PI[k:k + n]
            self._prep_last = p
        if m is self._step_m and r is self._step_r:
            self._prep_step = p
        return p

    def _terms_in_use(self, t: float, xc: np.ndarray, p: _Prepared) -> ArmTerms:
        """The model terms the law uses at (m, r): the hold's (parameter hold, §6.5) or fresh ones at m."""
        if self.model_update_interval > 0:
            if self._hold is None:  # output before any on_sample: hold the present state
                self._refresh_hold(t, xc, p)
            return self._hold.terms
        S = p.fresh
        if S is None:
            S = p.fresh = self._fresh_terms(p.q, p.qd)
        return S

    def _terms_constants(self, S: ArmTerms) -> tuple:
        c = self._const_cache
        if c is None or c[0] is not S:
            kin = S.kin
            n = self.nq
            K = np.concatenate((kin.Jb, kin.Jbd))  # (12, n): [Jb e; Jbd e] = K e
            # [B(Jb e); B(Jbd e)] (12 x 10) = reshape(BK e), B(v) = [PHI_i v]: Phi(a) v = B(v) a
            BK = (_B_MAP @ K.reshape(2, 6, n)).reshape(12 * N_PARAMS, n)
            KTs = np.ascontiguousarray(np.concatenate((kin.Jbd, kin.Jb)).T)  # [Jbd' Jb']
            c = self._const_cache = (S, np.concatenate((kin.Jbd, -0.5 * S.Mdot)), BK, KTs, S.Mdot_qd - S.f,
                                     -0.5 * KTs)
        return c

    def _attach(self, p: _Prepared, S: ArmTerms) -> None:
        nt = self.n_theta
        _, KM, BK, KTs, _, KTs_half = self._terms_constants(S)
        Z1 = S.Y0 + self.reg.acceleration_matrix(S.kin, p.qdd_d)  # 6.80: Y(q, qd, qdd_d)
        h0 = S.M @ p.qdd_d + S.f
        h0[:nt] += p.passive[:nt]
        p.E = np.concatenate((KM, Z1.T, BK))  # E e = [Jbd e; -Mdot_k e/2; Z1' e; vec B(Jb e); vec B(Jbd e)]
        p.W = np.concatenate((Z1, KTs_half), axis=1)  # W [a; Phi Jb e; Phi Jbd e] = Z1 a - Mdot_u e / 2
        p.Z1, p.h0, p.KTs, p.S = Z1, h0, KTs, S
        p.dx0 = p.held_for = None  # the derivative templates, made when an estimating derivative needs them

    def _template(self, p: _Prepared) -> np.ndarray:
        """The estimating derivative's template at (m, r) and the model terms attached: [ie' = q - q_r;
        eta' (per stage); Lam' (per stage); Xi' (the integrand, possibly held); xi' = [u; 0] + c0 (6.135),
        u per stage; flags and termination: 0]."""
        dx0 = p.dx0
        if dx0 is None:
            S = p.S
            dx0 = p.dx0 = np.zeros(self._n_states)
            dx0[self._sl_ie] = p.dq
            if not self.plant_integrals:  # else: the plant integrates them (Xi, xi: offsets, see step)
                dx0[self._sl_Xi] = S.integrand.ravel()
                dx0[self._sl_xi] = self._terms_constants(S)[4] - p.passive
        return dx0

    def _evaluate(self, t, xc, p: _Prepared, with_derivative, full: bool = True):
        """The law at (t, xc) on the prepared (m, r): an Evaluation, or (``full=False``, only together with
        ``with_derivative``) just the state derivative, from fewer intermediates (the same law, round-off
        apart). Arrays that depend on (m, r) only (q, qdd_d, Z1, passive...) are shared by the evaluations at
        the same (m, r), as the model terms always were: treat them as read-only.

        Cost is counted in numpy calls (~0.3-1 us each at these sizes, far above their arithmetic): the
        derivative alone skips everything it does not use (after the estimation stopped only the error
        integral moves; the voltage only matters when it is clipped), and the solve goes to LAPACK directly.
        """
        estimating = bool(xc[self._i_flag0])
        if not full and not estimating:
            # not estimating: the derivative is the frozen template (only int(q - q_r) moves), whatever u is
            dx = p.dx0_frozen
            if dx is None:
                dx = p.dx0_frozen = np.zeros(self._n_states)
                dx[self._sl_ie] = p.dq
            return dx.copy()
        n, nt = self.nq, self.n_theta
        e = p.e0 + self.ki * xc[self._sl_ie]  # 6.73
        held = self.model_update_interval > 0
        S = self._terms_in_use(t, xc, p)
        if p.S is not S:
            self._attach(p, S)
        eta = xc[self._sl_eta]
        if estimating:
            Lam = xc[self._sl_lam].reshape(N_PARAMS, N_PARAMS)
            Lam = 0.5 * (Lam + Lam.T)  # InformationLS.unpack
            a_hat = lapack_solve(Lam, eta)  # InformationLS.estimate (np.linalg.solve's dgesv)
        else:  # a_hat and R are frozen after a stop (F4): the same numbers for the rest of the run
            frozen = self._frozen_estimate(xc)
            Lam, a_hat = frozen[1], frozen[2].copy()  # a fresh a_hat per evaluation, as before
        self._last_lam = Lam
        le = p.E @ e  # [Jbd e; -Mdot_k e/2; Z1' e; vec B(Jb e); vec B(Jbd e)]
        o = 16 + n
        BB = le[o:].reshape(12, N_PARAMS)
        pv = BB @ a_hat  # [Phi Jb e; Phi Jbd e]: Phi(a) v = B(v) a
        e_t, e_b = e[:nt], e[nt:]
        ee = float(e_t @ e_t)
        guard = ee <= self.u3_guard
        if full:
            h = p.h0 + p.Z1 @ a_hat  # M_k qdd_d + f_k + Z1 a_hat (+ passive on theta)
            # (Mdot_k + Mdot_u(a_hat)) e with Mdot_u = Jbd' Phi Jb + Jb' Phi Jbd (6.92)
            Md_e = -2.0 * le[6:6 + n] + p.KTs @ pv
            u1, S1 = h[:nt], h[nt:]
            S2 = 0.5 * Md_e[nt:]
            gamma1 = float(e_b @ (p.pbn - S1 + S2)) + self._c_alpha * float(e @ e)  # 6.103
            u3 = np.zeros(nt) if guard else (-gamma1 / ee) * e_t  # 6.105 with the divide-by-zero guard
            u2 = u3 - 0.5 * Md_e[:nt]  # 6.94
            u = u1 + u2
            voltage = self.to_voltage(u)
            u_applied = u if (voltage is None or self.voltage_limit is None) else self.Kt * voltage
        else:  # u1 + u2 = q1_theta + u3, S1 - S2 = q1_beta with q1 = h - Md_e / 2
            q1 = p.h0 + le[6:6 + n] + p.W @ np.concatenate((a_hat, pv))
            gamma1 = float(e_b @ (p.pbn - q1[nt:])) + self._c_alpha * float(e @ e)
            u = q1[:nt] if guard else q1[:nt] + (-gamma1 / ee) * e_t
            # the voltage only changes what is applied when it is clipped (the output reports it)
            u_applied = u if (self.Kt is None or self.voltage_limit is None) else self.Kt * self.to_voltage(u)
        if held:
            hold = self._hold
            Z0, U = hold.Z0, hold.U
        elif self.plant_integrals or self._derivative_to_plant:
            Xi, xi = self._integrals(xc, p)
            Z0, U = S.momentum + Xi, xi - S.Mqd  # IntegratedRegressor.outputs
        else:
            Z0 = S.momentum + xc[self._sl_Xi].reshape(n, N_PARAMS)  # IntegratedRegressor.outputs
            U = xc[self._sl_xi] - S.Mqd
        dx = None
        if with_derivative:
            if estimating:
                hZ2 = le[:6] @ BB[:6]  # Z2 / 2 = (Jbd e)' [PHI_i Jb e] (6.89)
                extra = self.rho * (hZ2 - le[6 + n:o])  # the rho terms of 6.98
                if held:
                    # Lam' = Z0'Z0 is constant over a hold: it sits in the step's template (per hold)
                    hp = self._hold_products
                    if hp is None or hp[0] is not hold or hp[1] is not Z0 or hp[2] is not U:
                        hp = self._hold_products = (hold, Z0, U, Z0.T @ Z0, Z0.T @ U)
                    if p.held_for is not hp:
                        p.dx0_held = self._template(p).copy()
                        p.dx0_held[self._sl_lam] = hp[3].ravel()
                        p.held_for = hp
                    dx = p.dx0_held.copy()
                    deta = dx[self._sl_eta]
                    np.add(hp[4], extra, out=deta)
                    if self.sigma:
                        dx[self._sl_lam] -= self.sigma * Lam.ravel()
                        deta -= self.sigma * eta
                else:
                    dx = self._template(p).copy()
                    deta = dx[self._sl_eta]
                    dLam = dx[self._sl_lam].reshape(N_PARAMS, N_PARAMS)
                    np.matmul(Z0.T, Z0, out=dLam)  # Lam' = Z0'Z0 - sigma Lam (InformationLS.rates)
                    np.matmul(Z0.T, U, out=deta)
                    deta += extra
                    if self.sigma:
                        dLam -= self.sigma * Lam
                        deta -= self.sigma * eta
                if not self.plant_integrals:  # else int [u; 0] advances by the held command (step)
                    dxi = dx[self._sl_xit]
                    dxi += u_applied  # xi' = [u; 0] + c0
            else:
                if p.dx0_frozen is None:
                    p.dx0_frozen = np.zeros(self._n_states)
                    p.dx0_frozen[self._sl_ie] = p.dq
                dx = p.dx0_frozen.copy()
            if not full:
                return dx
        ev = Evaluation(t, p.q, p.qd, p.q_ref, p.qd_ref, p.qdd_d, e, a_hat, u1, u2, u3, u, voltage, u_applied,
                        S1, S2, gamma1, guard, p.Z1, p.passive, S, estimating, Z0, U)
        if dx is not None:
            if estimating:
                ev.Z2, ev.extra = 2.0 * hZ2, extra
            ev.derivative = dx
        return ev

    # ----------------------------------------------------------------------------------- accessors
    def estimate(self, xc: np.ndarray | None = None) -> np.ndarray:
        xc = self.xc if xc is None else xc
        Lam, eta = self.ls.unpack(xc[self._sl["est"]])
        return self.ls.estimate(Lam, eta)

    def covariance(self, xc: np.ndarray | None = None) -> np.ndarray:
        xc = self.xc if xc is None else xc
        return self.ls.covariance(self.ls.unpack(xc[self._sl["est"]])[0])

    def information(self, xc: np.ndarray | None = None) -> np.ndarray:
        xc = self.xc if xc is None else xc
        return self.ls.unpack(xc[self._sl["est"]])[0]

    def trace_R(self, xc: np.ndarray | None = None) -> float:
        xc = self.xc if xc is None else xc
        return self.ls.trace_R(self.ls.unpack(xc[self._sl["est"]])[0])

    def estimate_rate(self, xc: np.ndarray, dxc: np.ndarray) -> np.ndarray:
        """da_hat/dt from the state and its derivative."""
        sl = self._sl["est"]
        return self.ls.estimate_derivative(xc[sl], dxc[sl])

    def estimating(self, xc: np.ndarray | None = None) -> bool:
        xc = self.xc if xc is None else xc
        return bool(xc[self._sl["flags"]][0])

    def state_part(self, xc: np.ndarray, key: str) -> np.ndarray:
        """A named part of the state: "ie", "est", "Xi", "xi", "flags", "term"."""
        return xc[self._sl[key]]

    def estimation_summary(self, xc: np.ndarray | None = None, a_true=None) -> dict:
        """The adaptive keys of summary.json (design §3.6)."""
        xc = self.xc if xc is None else xc
        term = xc[self._sl["term"]]
        a = self.estimate(xc)
        stopped = TerminationRule.stopped(term)
        out = {
            "estimation_stop_time_s": float(term[5]) if stopped else None,
            "trace_R_at_stop": float(term[6]) if stopped else None,
            "trace_R": self.trace_R(xc),
            "final_estimate": [float(x) for x in a],
        }
        if a_true is not None:
            out["final_estimate_error"] = [float(x) for x in a - np.asarray(a_true, dtype=float)]
        return out

    # --------------------------------------------------------------------------- save / restore
    def get_state(self) -> dict:
        s = super().get_state()
        s["hold"] = copy.deepcopy(self._hold)
        return s

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self._hold = copy.deepcopy(state.get("hold"))
        self._terms_cache = None
        self._eval_cache = None
        self._drop_prepared()


# ------------------------------------------------------------------------------------------ factory
def ch6_defaults(model_update_interval: float = 0.0) -> dict:
    """The appendix defaults of adaptive-ch6.md: §6.4.6 baseline (continuous) or §6.6 (held, 100 Hz)."""
    if model_update_interval == 0:
        return {"rho": 1e-3, "R0": 1e3, "terminate": False}  # L4265, L4270; no termination in §6.4
    return {"rho": 1e-6, "R0": 1e4, "terminate": True}  # L4790


def _termination(terminate) -> TerminationRule | None:
    if terminate is None or terminate is False:
        return None
    if terminate is True:
        return TerminationRule.report_6_6()
    if isinstance(terminate, TerminationRule):
        return terminate
    if isinstance(terminate, (int, float)) and not isinstance(terminate, bool):
        return TerminationRule(threshold=float(terminate))
    raise ValueError(f"terminate: expected None, a bool, a threshold or a TerminationRule, got {terminate!r}")


def ch6_controller(preset_name: str = "ch6-6link", initial=None, adaptive: bool = True,
                   model_update_interval: float = 0.0, rho: float | None = None, R0=None, terminate=None,
                   alpha1: float | None = None, sigma: float = 0.0, u3_guard: float = 1e-12,
                   poles_nominal=(-3.0, -4.0), poles_vibratory=(-1.0, -2.0), voltage_limit=None,
                   backend: str = "auto", plant_integrals: bool = False, **preset_options) -> AdaptiveController:
    """The Ch. 6 controller on a preset's known arm (the preset with ``payload="none"``).

    Defaults (``None``) follow the appendix of adaptive-ch6.md: with ``model_update_interval == 0`` the
    §6.4.6 baseline (rho = 1e-3, R0 = 1e3 I, no termination), otherwise §6.6 (rho = 1e-6, R0 = 1e4 I,
    termination at a trace(R) decrease below 0.5 per update step). alpha1 = rho (L4253; F2), sigma = 0,
    poles (-3, -4) nominal and (-1, -2) vibratory (L4239: K_p = 7, K_I = 12 and 3, 2).
    ``initial``: "zero" (Table 6.11), "over" (Table 6.12) or 10 values; None: "zero" when adaptive, "over"
    when not (the §6.7 non-adaptive run). ``terminate``: None (default), False, True (the §6.6 rule), a
    per-step threshold or a TerminationRule. ``backend``: kernels of the model terms, ``plant_integrals``:
    Z0 and U from the plant's running integrals (AdaptiveController). Further keyword options go to the preset.
    """
    if "payload" in preset_options:
        raise ValueError("preset option 'payload' is fixed: the controller's known model has no payload")
    defaults = ch6_defaults(model_update_interval)
    rho = defaults["rho"] if rho is None else rho
    R0 = defaults["R0"] if R0 is None else R0
    terminate = defaults["terminate"] if terminate is None else terminate
    if initial is None:
        initial = "zero" if adaptive else "over"
    if isinstance(initial, str):
        try:
            a0 = np.asarray(CH6_INITIAL[initial], dtype=float)
        except KeyError:
            raise ValueError(f"initial: expected 'zero', 'over' or 10 values, got {initial!r}") from None
    else:
        a0 = np.asarray(initial, dtype=float)
    known = preset(preset_name, payload="none", **preset_options)
    gains = diag_gains(poles_nominal, known.n_theta, poles_vibratory, known.n_beta)
    return AdaptiveController(known, Kp=gains.Kp, KI=gains.KI, rho=rho, alpha1=alpha1, sigma=sigma, R0=R0,
                              a0=a0, adaptive=adaptive, model_update_interval=model_update_interval,
                              termination=_termination(terminate), u3_guard=u3_guard,
                              voltage_limit=voltage_limit, backend=backend, plant_integrals=plant_integrals)


