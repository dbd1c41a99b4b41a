"""The converged continuous reference: plant, folded DC motors and controller in ONE ODE, integrated by
scipy's adaptive implicit solvers at stated tolerances (issue "Fidelity I", What to build 1).

Both sources simulate continuous-time control: the controller acts at every instant of the integration
(report Ch. 5: "the numerical integration step is selected as 0.1 msec", L2635, with no sample-and-hold;
Ch. 6 §6.4.6: the "update effect omitted" baseline, adaptive-ch6.md §9 F6; Mishra's continuous PD/PID).
This module is the oracle for those runs. The state is z = [q; qd; xc] (and optional quadratures w):

    q'' = I*(q)^-1 ([Kt u'; 0] + tau_ext - f(q, qd) - [D theta' + Kc theta; K beta + Ds beta'])   (eq 3.59)
    u'  = controller.output(t, xc, m(q, qd), r(t)).voltage      (evaluated at every right-hand-side call)
    xc' = controller.derivative(t, xc, m, r)                    (integral actions, estimator, Z0 and U)

(``plant.dynamics.Dynamics.state_derivative(x, voltage=...)``; a robot without motors takes the joint-side
torque u instead.) Nothing is held: the controller's integrals of plant quantities (the Ch. 6 Z0 and U, the
Ch. 5 e3) are integrated to the same order and error control as the plant's states, which is what the
sampled co-simulation does not do.

Discrete events (``Controller.on_sample``: the first-sample initialisation, the report's parameter hold of
§6.5, the estimation termination of §6.6) happen at update instants in the report ("the last computed
values", held between updates; "terminate when trace R decreases by less than 0.5 over one update step",
L4790). They are treated as what they are, state jumps at stated instants: the run is integrated piecewise
between event instants t0 + k T_s and ``on_sample`` fires at each, on the state the solver reached, before
the solver restarts from the new state (so no solver ever integrates across a jump). T_s is the controller's
own update interval (``model_update_interval``; a termination rule's check interval), or ``event_interval``
when > 0 (controllers.base.event_interval: the one rule this reference and the Model Exchange controllers,
fmus/runtime_me.py, share); a controller whose ``on_sample`` is the identity has no events, and one with
events but no interval (the Ch. 6 T_c = 0 baseline) fires only its first sample at t0, where it takes the
initial momenta (Z0(t0) = U(t0) = 0). This differs on purpose from harness.reference.monolithic
``mode="continuous"``, which fires ``on_sample`` at every base step of a fixed-step integrator: there the
event rate is tied to the step, here it is a property of the controller. A termination rule that would be
checked "at every sample" of a continuous controller has no defined instant, and is refused unless
``event_interval`` says when.

The step load of the paper (a constant joint torque from a time on) is a :class:`StepLoad`; its switch time
is a breakpoint of the piecewise integration too. The run ends with status ``"diverged"`` when the plant
state leaves ``bound`` (or a :class:`Limits` bound: tracking error, deflection) -- solver events, so the
crossing time is located to the solver's accuracy -- and with status ``"failed"`` when the solver gives up
(step size collapse: e.g. eq 5.60 at eta = 0) or the right-hand side raises; the message says when and why.

:func:`converged` re-runs a case at tightened tolerances and reports the largest difference, so every
result can be shown converged. :func:`scenario_run` builds the same run from a prepared scenario run
(harness.runs.assembly ``Prepared``, passed in: the plant and controller of harness.reference.monolithic,
``reference_plant`` and ``reference_controller``, so the numbers are the FMUs'). The drivers over the seeds'
runs are in harness.studies.continuous_study. Imports: numpy, scipy, plant, controllers, this room.
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from controllers.base import Controller, ControlOutput, Measurement, Reference, has_events
from controllers.base import event_interval as _event_interval
from plant.dynamics import Dynamics
from plant.kinematics import tip_position

from .monolithic import reference_controller, reference_plant

__all__ = [
    "METHODS", "StepLoad", "Limits", "ClosedLoop", "ContinuousResult", "Convergence", "simulate_continuous",
    "power_quadrature", "compare", "converged", "scenario_run", "scenario_converged", "scenario_event_interval",
    "tip_path_error",
]

METHODS = ("LSODA", "BDF", "Radau")
"""scipy's stiff-capable solvers (the folded motors put poles near -D/J, up to -6143 1/s on the T3-776)."""


# ----------------------------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class StepLoad:
    """A constant joint-side load ``torque[j]`` (N m or N) from ``time`` on (paper Fig. 5: a unit step)."""

    time: float
    torque: tuple[float, ...]

    def __call__(self, t: float) -> np.ndarray:
        return np.asarray(self.torque, dtype=float) * (1.0 if t >= self.time else 0.0)

    @property
    def breakpoints(self) -> tuple[float, ...]:
        return (float(self.time),)


@dataclass(frozen=True)
class Limits:
    """Divergence bounds besides ``bound`` (None: not checked): max |theta - theta_r| (rad), max |beta|
    (the coordinate's unit). Checked continuously, as solver events."""

    tracking_error: float | None = None
    deflection: float | None = None


# ----------------------------------------------------------------------------------------------- result
@dataclass
class ContinuousResult:
    """A continuous-reference run recorded every ``record_interval`` (and at the stop when it ended early).

    ``xc``: the controller states; ``w``: the quadratures; ``torque``: the generalized torque u the law asks
    for; ``voltage``: the armature voltages it applies (None without motors); ``info``: the law's diagnostics
    per record. ``nfev``: right-hand-side calls; ``wall``: seconds of wall time (diagnostic only)."""

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    xc: np.ndarray
    w: np.ndarray  # the quadratures (running integrals), if any
    voltage: np.ndarray | None
    torque: np.ndarray
    reference: np.ndarray
    tip: np.ndarray
    info: list[dict] = field(default_factory=list)
    status: str = "ok"
    message: str = ""
    t_stop: float = math.nan
    method: str = "LSODA"
    rtol: float = 1e-6
    atol: float = 1e-9
    nfev: int = 0
    njev: int = 0
    segments: int = 1
    wall: float = 0.0
    n_theta: int = 0

    @property
    def theta(self) -> np.ndarray:
        return self.q[:, :self.n_theta]

    @property
    def beta(self) -> np.ndarray:
        return self.q[:, self.n_theta:]

    @property
    def tracking_error(self) -> np.ndarray:
        """theta - theta_r at every record (rad)."""
        return self.theta - self.reference

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def speed(self) -> float:
        """Wall seconds per simulated second."""
        span = float(self.time[-1] - self.time[0]) if len(self.time) > 1 else 0.0
        return self.wall / span if span > 0 else math.nan


# ------------------------------------------------------------------------------------------- the events
def _grid(t0: float, t_end: float, dt: float) -> np.ndarray:
    """t0 + k dt (integer counting) up to t_end, with t_end appended when it is off the grid."""
    n = int(math.floor((t_end - t0) / dt + 1e-9))
    g = t0 + dt * np.arange(n + 1)
    if t_end - g[-1] > 1e-9 * dt:
        g = np.append(g, t_end)
    return g


# ------------------------------------------------------------------------------------------ the ODE
class ClosedLoop:
    """z' = F(t, z) of plant + folded motors + controller, z = [q; qd; xc; w] (``w``: the quadratures).

    ``quadrature(t, x, xc, m, r, cmd) -> array`` (optional, ``n_quadrature`` entries): integrands integrated
    with the loop (exact running integrals to the solver's tolerance, e.g. int e'Qe dt or an input power),
    which feed nothing back. ``rhs`` counts its calls in ``nfev`` and raises past ``max_nfev``.
    """

    def __init__(self, dyn: Dynamics, controller: Controller, trajectory,
                 disturbance: StepLoad | Callable | None = None, quadrature: Callable | None = None,
                 n_quadrature: int = 0, max_nfev: int | None = None):
        self.dyn, self.controller, self.trajectory = dyn, controller, trajectory
        self.disturbance = disturbance
        self.quadrature, self.n_quadrature = quadrature, int(n_quadrature) if quadrature is not None else 0
        self.nt, self.nb, self.nq = dyn.nt, dyn.nb, dyn.nq
        self.folded = dyn.model.description.has_actuators
        self.max_nfev = max_nfev
        self.nfev = 0
        self.t_max = -math.inf  # the latest time the right-hand side was asked about
        self._ref_t: float | None = None
        self._ref: Reference | None = None

    @property
    def n_plant(self) -> int:
        return 2 * self.nq

    @property
    def n_controller(self) -> int:
        return self.controller.n_states

    def ref(self, t: float) -> Reference:
        """The reference at t (the solver asks for the same t many times: the last one is kept)."""
        if self._ref_t != t:
            p, v, a = self.trajectory.evaluate(t)
            self._ref_t = t
            self._ref = Reference(np.asarray(p, float), np.asarray(v, float), np.asarray(a, float))
        return self._ref

    def measure(self, z: np.ndarray) -> Measurement:
        return Measurement.from_state(z[:2 * self.nq], self.nt, self.nb)

    def xc(self, z: np.ndarray) -> np.ndarray:
        n = 2 * self.nq
        return z[n:n + self.controller.n_states]

    def plant_rhs(self, t: float, x: np.ndarray, cmd: ControlOutput) -> np.ndarray:
        ext = None
        if self.disturbance is not None:
            ext = np.zeros(self.nq)
            ext[:self.nt] = self.disturbance(t)
        if self.folded:
            return self.dyn.state_derivative(x, voltage=cmd.voltage, tau_ext=ext)
        return self.dyn.state_derivative(x, tau=cmd.u, tau_ext=ext)

    def rhs(self, t: float, z: np.ndarray) -> np.ndarray:
        self.nfev += 1
        if self.max_nfev is not None and self.nfev > self.max_nfev:
            raise _TooManyCalls
        if t > self.t_max:
            self.t_max = t
        n = 2 * self.nq
        x, xc = z[:n], z[n:n + self.controller.n_states]
        m, r = Measurement.from_state(x, self.nt, self.nb), self.ref(t)
        cmd = self.controller.output(t, xc, m, r)  # the controller acts at every evaluation
        parts = [self.plant_rhs(t, x, cmd)]
        if xc.size:
            parts.append(self.controller.derivative(t, xc, m, r))
        if self.n_quadrature:
            parts.append(np.asarray(self.quadrature(t, x, xc, m, r, cmd), dtype=float).reshape(self.n_quadrature))
        return np.concatenate(parts)


class _TooManyCalls(RuntimeError):
    """Raised by the right-hand side past ``max_nfev`` calls (caught by the run loop)."""


# ------------------------------------------------------------------------------------------- simulate
def simulate_continuous(dyn: Dynamics, controller: Controller, trajectory, x0, t_end: float, *,
                        t0: float = 0.0, method: str = "LSODA", rtol: float = 1e-6, atol: float | np.ndarray = 1e-9,
                        record_interval: float = 1e-3, disturbance: StepLoad | Callable | None = None,
                        breakpoints: Sequence[float] = (), event_interval: float = 0.0,
                        bound: float = 1e6, limits: Limits | None = None, max_step: float = math.inf,
                        max_nfev: int | None = None, record_info: bool = True,
                        quadrature: Callable | None = None, n_quadrature: int = 0) -> ContinuousResult:
    """Integrate plant + folded motors + controller from ``x0`` = [q; qd] (the controller from its
    ``initial_state``) to ``t_end`` with ``solve_ivp(method, rtol, atol)``; see the module docstring.

    ``disturbance(t)``: joint-side torque (a :class:`StepLoad`, or any callable with its switch times in
    ``breakpoints``). ``event_interval``: seconds between ``on_sample`` events when > 0 (0: the law's own,
    controllers.base.event_interval). ``bound``: |plant state| limit; ``limits``: tracking/deflection limits
    (solver events).
    ``max_nfev``: stop with status ``"failed"`` after this many right-hand-side calls (a solver grinding at
    tiny steps). ``record_info``: keep the controller's diagnostics per record. ``quadrature``,
    ``n_quadrature``: running integrals recorded in ``result.w`` (see :class:`ClosedLoop`).
    """
    if method not in METHODS:
        raise ValueError(f"method: expected one of {METHODS}, got {method!r}")
    if not (rtol > 0 and np.all(np.asarray(atol) > 0)):
        raise ValueError(f"rtol and atol must be > 0, got rtol={rtol!r}, atol={atol!r}")
    if not (record_interval > 0):
        raise ValueError(f"record_interval: expected a number > 0, got {record_interval!r}")
    if not (t_end > t0):
        raise ValueError(f"t_end ({t_end!r}) must be after t0 ({t0!r})")
    loop = ClosedLoop(dyn, controller, trajectory, disturbance, quadrature, n_quadrature, max_nfev)
    nt, nb, nq = loop.nt, loop.nb, loop.nq
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (2 * nq,):
        raise ValueError(f"x0: expected {2 * nq} values [q; qd], got shape {x0.shape}")
    if isinstance(disturbance, StepLoad):
        breakpoints = tuple(breakpoints) + disturbance.breakpoints
    if not (math.isfinite(event_interval) and event_interval >= 0):
        raise ValueError(f"event_interval: expected a number >= 0 (0: the law's own), got {event_interval!r}")
    T_s = _event_interval(controller, event_interval)
    events_on = has_events(controller) or event_interval > 0
    ref_at, rhs = loop.ref, loop.rhs
    # solver events: terminal, on a sign change from + (inside) to - (outside)
    events = []

    def _plant_bound(t, z):
        return bound - float(np.max(np.abs(z[:2 * nq])))
    events.append(_plant_bound)
    names = [f"the plant state left the bound {bound:g}"]
    if limits is not None and limits.tracking_error is not None:
        lim_e = float(limits.tracking_error)

        def _tracking(t, z):
            return lim_e - float(np.max(np.abs(z[:nt] - ref_at(t).theta)))
        events.append(_tracking)
        names.append(f"a tracking error exceeded {math.degrees(lim_e):g} deg")
    if limits is not None and limits.deflection is not None and nb:
        lim_b = float(limits.deflection)

        def _deflection(t, z):
            return lim_b - float(np.max(np.abs(z[nt:nq])))
        events.append(_deflection)
        names.append(f"a deflection exceeded {lim_b:g}")
    for ev in events:
        ev.terminal = True
        ev.direction = -1

    # instants: events (samples) and breakpoints cut the run into segments; records on their own grid
    cuts = {float(t0), float(t_end)}
    if T_s > 0:
        cuts.update(float(t) for t in _grid(t0, t_end, T_s))
    cuts.update(float(b) for b in breakpoints if t0 < b < t_end)
    cuts = np.array(sorted(cuts))
    rec_grid = _grid(t0, t_end, record_interval)

    controller.reset()
    z = np.concatenate([x0, controller.xc, np.zeros(loop.n_quadrature)])
    t_rec: list[float] = []
    z_rec: list[np.ndarray] = []
    status, message, t_stop = "ok", "", float(t_end)
    njev = 0
    wall0 = _time.perf_counter()
    for i in range(len(cuts) - 1):
        ta, tb = float(cuts[i]), float(cuts[i + 1])
        last = i == len(cuts) - 2
        # the discrete event at ta: the first sample at t0, then every sample instant t0 + k T_s
        if events_on and (i == 0 or (T_s > 0 and _on_grid(ta, t0, T_s))):
            nc = 2 * nq + controller.n_states
            z[2 * nq:nc] = controller.on_sample(ta, z[2 * nq:nc].copy(), loop.measure(z), ref_at(ta))
        # records in [ta, tb) (and tb itself on the last segment); tb is always evaluated (the next start)
        lo = int(np.searchsorted(rec_grid, ta - 1e-12 * max(1.0, abs(ta)), side="left"))
        hi = len(rec_grid) if last else int(np.searchsorted(rec_grid, tb - 1e-12 * max(1.0, abs(tb)), side="left"))
        t_keep = np.clip(rec_grid[lo:hi], ta, tb)
        t_eval = t_keep if (t_keep.size and t_keep[-1] >= tb) else np.append(t_keep, tb)
        try:
            sol = solve_ivp(rhs, (ta, tb), z, method=method, t_eval=t_eval, rtol=rtol, atol=atol,
                            events=events, max_step=max_step)
        except _TooManyCalls:  # solve_ivp keeps nothing of a segment it did not finish: the stop time is
            status, t_stop = "failed", float(max(ta, loop.t_max))  # the latest evaluated, records end at ta
            message = (f"the solver needed more than {max_nfev} right-hand-side calls (a step-size collapse) "
                       f"and had reached t = {t_stop:.6g} s")
            break
        except Exception as exc:  # the right-hand side raised (e.g. a singular I*): this run failed
            status, message, t_stop = "failed", f"the right-hand side raised in [{ta:.6g}, {tb:.6g}] s: {exc}", ta
            break
        njev += int(getattr(sol, "njev", 0) or 0)
        n_keep = min(sol.t.size, t_keep.size)
        t_rec.extend(sol.t[:n_keep].tolist())
        z_rec.extend(sol.y.T[:n_keep])
        if sol.status == 1:  # a terminal event: the plant left a bound
            k = next(j for j, te in enumerate(sol.t_events) if len(te))
            t_stop = float(sol.t_events[k][0])
            status, message = "diverged", f"{names[k]} at t = {t_stop:.6g} s"
            t_rec.append(t_stop)
            z_rec.append(sol.y_events[k][0])
            break
        if sol.status < 0 or sol.t.size < t_eval.size:
            t_stop = float(sol.t[-1]) if sol.t.size else ta
            status, message = "failed", f"the solver stopped after t = {t_stop:.6g} s: {sol.message}"
            break
        z = sol.y[:, -1].copy()
        if not np.all(np.isfinite(z)):
            status, message, t_stop = "diverged", f"a state became non-finite by t = {tb:.6g} s", tb
            break
    wall = _time.perf_counter() - wall0
    return _assemble(loop, t_rec, z_rec, status, message, t_stop, method, rtol, atol, njev, len(cuts) - 1, wall,
                     record_info)


def _on_grid(t: float, t0: float, dt: float) -> bool:
    k = round((t - t0) / dt)
    return abs(t0 + k * dt - t) <= 1e-9 * max(1.0, dt)


def _assemble(loop: ClosedLoop, t_rec, z_rec, status, message, t_stop, method, rtol, atol, njev, segments,
              wall, record_info) -> ContinuousResult:
    """The records as arrays, with the law's output (u, u', diagnostics) evaluated at each recorded state."""
    nt, nq, ctrl = loop.nt, loop.nq, loop.controller
    nc = ctrl.n_states
    Z = np.array(z_rec) if z_rec else np.zeros((0, 2 * nq + nc + loop.n_quadrature))
    T = np.array(t_rec)
    volts, torques, refs, tips, infos = [], [], [], [], []
    for t, z in zip(T, Z):
        m, r = loop.measure(z), loop.ref(t)
        try:
            out = ctrl.output(t, loop.xc(z), m, r)
            u, v, info = np.asarray(out.u, float), out.voltage, out.info
        except Exception as exc:  # the law cannot be evaluated at the last (failed) point
            u, v, info = np.full(nt, np.nan), (np.full(nt, np.nan) if loop.folded else None), {"error": str(exc)}
        torques.append(u)
        volts.append(None if v is None else np.asarray(v, float))
        refs.append(r.theta)
        tips.append(tip_position(loop.dyn.model, z[:nq]))
        infos.append(info if record_info else {})
    has_v = bool(volts) and all(v is not None for v in volts)
    return ContinuousResult(
        time=T, q=Z[:, :nq], qd=Z[:, nq:2 * nq], xc=Z[:, 2 * nq:2 * nq + nc], w=Z[:, 2 * nq + nc:],
        voltage=np.array(volts) if has_v else None, torque=np.array(torques).reshape(len(T), nt),
        reference=np.array(refs).reshape(len(T), nt), tip=np.array(tips), info=infos, status=status,
        message=message, t_stop=t_stop, method=method, rtol=rtol, atol=float(np.max(atol)), nfev=loop.nfev,
        njev=njev, segments=segments, wall=wall, n_theta=nt)


def power_quadrature(dyn: Dynamics, disturbance: StepLoad | Callable | None = None):
    """(quadrature, 1) for :func:`simulate_continuous`: w' = theta_dot . (Kt u' or u) + theta_dot . tau_ext
    - dissipation (motor damping D theta_dot^2 when folded, structural damping), so the energy balance
    E(t) - E(0) = w(t) holds with E = ``dyn.energy(q, qd, motors=True)`` (kinetic with rotor inertia, gravity,
    springs, motor shaft springs)."""
    nt = dyn.nt
    folded = dyn.model.description.has_actuators
    Kt = np.asarray(dyn.model.Kt, dtype=float) if folded else None

    def quad(t, x, xc, m, r, cmd):
        thd = np.asarray(m.theta_dot, dtype=float)
        tau = Kt * np.asarray(cmd.voltage, dtype=float) if folded else np.asarray(cmd.u, dtype=float)
        p = float(thd @ tau) - dyn.dissipation(x[dyn.nq:], motors=folded)
        if disturbance is not None:
            p += float(thd @ np.asarray(disturbance(t), dtype=float)[:nt])
        return np.array([p])

    return quad, 1


# ------------------------------------------------------------------------------------------- convergence
@dataclass
class Convergence:
    """A run and its re-run at tolerances divided by ``factor``: the largest differences on the common
    records (``max_dq``: generalized coordinates, in their units; ``max_dtheta``: joint angles, rad;
    ``max_dxc_rel``: controller states relative to their own range), and whether both ended alike."""

    base: ContinuousResult
    tight: ContinuousResult
    factor: float
    max_dq: float
    max_dtheta: float
    max_dxc_rel: float
    same_status: bool

    @property
    def max_dtheta_deg(self) -> float:
        return math.degrees(self.max_dtheta)

    def within(self, tol: float) -> bool:
        """Both runs ended alike and the joint angles agree to ``tol`` rad."""
        return self.same_status and self.max_dtheta <= tol

    def summary(self) -> dict:
        return {"rtol": self.base.rtol, "atol": self.base.atol, "factor": self.factor,
                "status": self.base.status, "status_tight": self.tight.status, "same_status": self.same_status,
                "max_dq": self.max_dq, "max_dtheta_deg": self.max_dtheta_deg, "max_dxc_rel": self.max_dxc_rel,
                "t_stop": self.base.t_stop, "t_stop_tight": self.tight.t_stop}


def compare(a: ContinuousResult, b: ContinuousResult) -> tuple[float, float, float]:
    """(max |q_a - q_b|, max |theta_a - theta_b|, max |xc_a - xc_b| / range of xc_b) over the records both
    have at the same times (a run that stopped early is compared up to its stop)."""
    n = min(len(a.time), len(b.time))
    while n and abs(a.time[n - 1] - b.time[n - 1]) > 1e-9 * max(1.0, abs(a.time[n - 1])):
        n -= 1  # a stop record (off the grid) is not compared
    if n == 0:
        return math.inf, math.inf, math.inf
    dq = np.abs(a.q[:n] - b.q[:n])
    dxc = 0.0
    if a.xc.shape[1]:
        scale = np.maximum(np.max(np.abs(b.xc[:n]), axis=0), 1e-300)
        dxc = float(np.max(np.abs(a.xc[:n] - b.xc[:n]) / scale))
    return float(np.max(dq)), float(np.max(dq[:, :a.n_theta])), dxc


def converged(run: Callable[..., ContinuousResult], rtol: float = 1e-6, atol: float = 1e-9,
              factor: float = 10.0, **kwargs) -> Convergence:
    """``run(rtol=..., atol=..., **kwargs)`` at the given tolerances and at both divided by ``factor``
    (rtol/10 by default; 2 halves them), with the largest differences between the two."""
    if not factor > 1:
        raise ValueError(f"factor: expected a number > 1, got {factor!r}")
    base = run(rtol=rtol, atol=atol, **kwargs)
    tight = run(rtol=rtol / factor, atol=atol / factor, **kwargs)
    dq, dth, dxc = compare(base, tight)
    return Convergence(base, tight, float(factor), dq, dth, dxc, base.status == tight.status)


# ------------------------------------------------------------------------------------------- scenarios
def scenario_limits(scenario) -> Limits:
    """The scenario's divergence bounds ([bounds]: tracking_error_deg, deflection) as :class:`Limits`."""
    b = scenario.bounds
    return Limits(tracking_error=None if b.tracking_error_deg is None else math.radians(b.tracking_error_deg),
                  deflection=b.deflection)


def scenario_disturbance(prepared) -> StepLoad | None:
    """The scenario's step load ([disturbance]: time, torque per joint or one for all) as a :class:`StepLoad`."""
    d = prepared.scenario.disturbance
    if d is None:
        return None
    torque = tuple(float(x) for x in d.torque)
    if len(torque) == 1:
        torque = torque * prepared.n_theta
    return StepLoad(float(d.time), torque)


def scenario_event_interval(prepared) -> float:
    """The run's ``event_interval`` (the ME controller FMU's parameter; 0 on the co-simulation path, whose
    controller has none: the law's own update instants)."""
    if "event_interval" in prepared.info("controller").variables:
        return float(prepared.value("controller", "event_interval"))
    return 0.0


def scenario_run(prepared, *, method: str = "LSODA", rtol: float = 1e-6, atol: float = 1e-9,
                 duration: float | None = None, record_interval: float | None = None,
                 event_interval: float | None = None, bound: float = 1e6, limits: Limits | None | str = "scenario",
                 max_nfev: int | None = None, controller: Controller | None = None) -> ContinuousResult:
    """The continuous reference of a prepared scenario run (harness.runs.assembly ``build_system``): the true
    arm, the trajectory and the start state of :func:`harness.reference.monolithic.reference_plant`, the
    controller of ``reference_controller`` (or ``controller``), the run's ``event_interval`` (or the one
    given), the scenario's step load and bounds (``limits="scenario"``; None: only ``bound``), integrated by
    :func:`simulate_continuous`. The scenario's update mode and communication step are not used: the loop is
    continuous (only the controller's own events remain)."""
    sc = prepared.scenario
    dyn, traj, x0 = reference_plant(prepared)
    ctrl = reference_controller(prepared) if controller is None else controller
    lim = scenario_limits(sc) if limits == "scenario" else limits
    return simulate_continuous(dyn, ctrl, traj, x0, sc.duration if duration is None else duration,
                               method=method, rtol=rtol, atol=atol,
                               record_interval=sc.record_interval if record_interval is None else record_interval,
                               disturbance=scenario_disturbance(prepared),
                               event_interval=scenario_event_interval(prepared) if event_interval is None
                               else event_interval, bound=bound, limits=lim, max_nfev=max_nfev)


def scenario_converged(prepared, rtol: float = 1e-6, atol: float = 1e-9, factor: float = 10.0,
                       **kwargs) -> Convergence:
    """:func:`converged` of :func:`scenario_run` on a prepared run."""
    return converged(lambda **kw: scenario_run(prepared, **kw), rtol=rtol, atol=atol, factor=factor, **kwargs)


def tip_path_error(prepared, res: ContinuousResult) -> float | None:
    """max |tip - tip of the reference joint path| (m) over a run's records: the actual tip against the rigid
    tip at theta_r (None for a robot without a tip)."""
    try:
        dyn, _, _ = reference_plant(prepared)
        nq = dyn.nq
        d = [np.linalg.norm(np.asarray(tip) - np.asarray(tip_position(dyn.model, np.concatenate(
            [r, np.zeros(nq - len(r))])))) for tip, r in zip(res.tip, res.reference)]
        return float(np.max(d))
    except Exception:  # pragma: no cover - a robot without a tip
        return None
