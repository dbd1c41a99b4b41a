"""The continuous loop written directly with plant/ and controllers/ objects, for the tests of the Model
Exchange path: plant + folded motors + controller in ONE ODE, integrated by solve_ivp piecewise between the
controller's ``on_sample`` instants (the first at t0, then every T_s), records from the dense output. The same
equations and event treatment as the continuous reference of the Fidelity I issue (harness/reference/
continuous.py on the branch that brings it); used until that module is on main.

Built from a prepared run (harness.runs.assembly.build_system) by parameter names, which the co-simulation
FMUs and their Model Exchange twins share (fmus/kinds.py), so one prepared ME run gives both the FMU path and
this ODE with the same numbers.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp

from controllers.base import Controller, Measurement, Reference
from controllers.trajectory import Quintic
from fmus.catalog import BACKENDS
from harness.reference.monolithic import reference_controller
from plant.dynamics import Dynamics
from plant.parameters import plant_description, robot_info


def plant_of(prepared):
    """(Dynamics of the true arm with the motors folded in, the quintic, x0 = [q0; qd0])."""
    sc, p = prepared.scenario, prepared
    info = robot_info(sc.robot)
    plant = p.info("plant").variables
    desc = plant_description(
        info, gravity=p.value("plant", "gravity"), payload_mass=p.value("plant", "payload_mass"),
        payload_com=p.vector("plant", "payload_com"), payload_inertia=p.vector("plant", "payload_inertia"),
        stiffness=p.vector("plant", "stiffness") if "stiffness[1]" in plant else (),
        stiffness_scale=p.value("plant", "stiffness_scale") if "stiffness_scale" in plant else 1.0,
        EI=p.value("plant", "EI") if "EI" in plant else None, armature=p.vector("plant", "armature"))
    dyn = Dynamics(desc, backend=BACKENDS[int(p.value("plant", "backend"))])
    traj = Quintic.from_deltas(p.vector("trajectory", "theta_r0"), p.vector("trajectory", "delta"),
                               p.vector("trajectory", "tf"))
    parts = [p.vector("plant", "theta0"), p.vector("plant", "beta0") if p.n_beta else [],
             p.vector("plant", "theta_dot0"), p.vector("plant", "beta_dot0") if p.n_beta else []]
    return dyn, traj, np.concatenate([np.asarray(x, dtype=float) for x in parts])


def event_interval(ctrl: Controller) -> float:
    if type(ctrl).on_sample is Controller.on_sample:
        return 0.0
    T = float(getattr(ctrl, "model_update_interval", 0.0) or 0.0)
    if T > 0:
        return T
    rule = getattr(ctrl, "termination", None)
    return rule.check_interval(0.0) if rule is not None else 0.0


def grid(t0: float, t_end: float, dt: float) -> np.ndarray:
    n = int(math.floor((t_end - t0) / dt + 1e-9))
    g = t0 + dt * np.arange(n + 1)
    return np.append(g, t_end) if t_end - g[-1] > 1e-9 * dt else g


@dataclass
class Loop:
    """The records of a run (the fields of the continuous reference's ContinuousResult the tests read)."""

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    xc: np.ndarray
    controller: Controller
    nfev: int = 0


def scenario_run(prepared, *, method: str, rtol: float, atol: float, duration: float | None = None,
                 record_interval: float | None = None) -> Loop:
    """The continuous reference of a prepared run: harness.reference.continuous.scenario_run once that module
    is on main, else :func:`run` (the same ODE, written here)."""
    try:
        from harness.reference.continuous import scenario_run as reference_run
    except ImportError:
        return run(prepared, method=method, rtol=rtol, atol=atol, duration=duration, record_interval=record_interval)
    r = reference_run(prepared, method=method, rtol=rtol, atol=atol, duration=duration,
                      record_interval=record_interval)
    return Loop(r.time, r.q, r.qd, r.xc, None, r.nfev)


def run(prepared, *, method: str, rtol: float, atol: float, duration: float | None = None,
        record_interval: float | None = None) -> Loop:
    """The loop from t0 = 0 (records every record_interval, the segment ends exact)."""
    sc = prepared.scenario
    dyn, traj, x0 = plant_of(prepared)
    ctrl = reference_controller(prepared)
    nt, nb, nq = dyn.nt, dyn.nb, dyn.nq
    folded = dyn.model.description.has_actuators
    t_end = sc.duration if duration is None else duration
    dist = None
    if sc.disturbance is not None:
        torque = np.resize(np.asarray(sc.disturbance.torque, dtype=float), nt)
        dist = (float(sc.disturbance.time), torque)

    def ref(t):
        p, v, a = traj.evaluate(t)
        return Reference(np.asarray(p, float), np.asarray(v, float), np.asarray(a, float))

    def rhs(t, z):
        x, xc = z[:2 * nq], z[2 * nq:]
        m, r = Measurement.from_state(x, nt, nb), ref(t)
        cmd = ctrl.output(t, xc, m, r)
        ext = None
        if dist is not None:
            ext = np.zeros(nq)
            ext[:nt] = dist[1] * (1.0 if t >= dist[0] else 0.0)
        px = dyn.state_derivative(x, voltage=cmd.voltage, tau_ext=ext) if folded else \
            dyn.state_derivative(x, tau=cmd.u, tau_ext=ext)
        return np.concatenate([px, ctrl.derivative(t, xc, m, r)]) if xc.size else px

    T = event_interval(ctrl)
    events_on = type(ctrl).on_sample is not Controller.on_sample
    cuts = {0.0, float(t_end)}
    if T > 0:
        cuts.update(float(t) for t in grid(0.0, t_end, T))
    if dist is not None and 0 < dist[0] < t_end:
        cuts.add(dist[0])
    cuts = np.array(sorted(cuts))
    rec = grid(0.0, t_end, sc.record_interval if record_interval is None else record_interval)
    ctrl.reset()
    z = np.concatenate([x0, ctrl.xc])
    T_out, Z_out, nfev = [], [], 0
    for i in range(len(cuts) - 1):
        ta, tb = float(cuts[i]), float(cuts[i + 1])
        last = i == len(cuts) - 2
        if events_on and (i == 0 or (T > 0 and abs(round(ta / T) * T - ta) <= 1e-9 * max(1.0, T))):
            z[2 * nq:] = ctrl.on_sample(ta, z[2 * nq:].copy(), Measurement.from_state(z[:2 * nq], nt, nb), ref(ta))
        lo = int(np.searchsorted(rec, ta - 1e-12 * max(1.0, abs(ta)), side="left"))
        hi = len(rec) if last else int(np.searchsorted(rec, tb - 1e-12 * max(1.0, abs(tb)), side="left"))
        keep = np.clip(rec[lo:hi], ta, tb)
        t_eval = keep if keep.size and keep[-1] >= tb else np.append(keep, tb)
        sol = solve_ivp(rhs, (ta, tb), z, method=method, t_eval=t_eval, rtol=rtol, atol=atol)
        assert sol.success, sol.message
        nfev += sol.nfev
        T_out.extend(sol.t[:keep.size])
        Z_out.extend(sol.y.T[:keep.size])
        z = sol.y[:, -1].copy()
    Z = np.array(Z_out)
    return Loop(np.array(T_out), Z[:, :nq], Z[:, nq:2 * nq], Z[:, 2 * nq:], ctrl, nfev)
