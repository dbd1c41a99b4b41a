"""The monolithic reference: a scenario's equations integrated in one process (design §2, §3.5).

This is the oracle co-simulation results are judged against. It uses the same plant/ and controllers/
objects the FMUs wrap, but no FMI: the DC motors are folded into the arm (report eq 3.59), so the
electrical damping is part of one ODE, and the controller is sampled exactly as the chosen update mode
says:

* ``mode="continuous"``: the controller output is recomputed at every right-hand-side evaluation and its
  states are integrated with the plant's (the report's "update effect omitted" reading, adaptive-ch6.md
  §9 F6; Ch. 5 A10);
* ``mode="A"`` (parameter hold): the controller is sampled at every base step ``h``; its own
  ``model_update_interval`` holds the model-based quantities;
* ``mode="B"`` (full hold): sampled every ``update_interval``, output held in between (zero-order hold);
* ``mode="C"`` (hold plus latency): as B, but the command computed from the samples at t_k is applied from
  t_(k+1); before the first computed command arrives the output computed at t_0 is applied (the same
  initial value a delayed connection in the master starts from).

Integer step counting throughout (t_k = t0 + k h). Plant integration: fixed-step RK4 or SDIRK2 with
``substeps`` per base step, the plant input held over each base step.

:func:`reference_plant` gives a prepared run's true arm, trajectory and start state (shared with the continuous
reference, harness.reference.continuous); :func:`reference_run` builds this reference from a prepared scenario run (harness/runs ``Prepared``: the
run's own parameter values, the FMUs' start values plus the scenario's overrides), with the controller the
run's controller FMU builds (controllers.constructors, the same constructor the FMU calls).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

import numpy as np

from controllers.base import Controller, ControlOutput, Measurement, Reference
from controllers.constructors import controller_from_parameters
from controllers.trajectory import Quintic
from fmus.catalog import BACKENDS, INTEGRATORS
from harness.engine.system import steps_of
from harness.engine.update_modes import UPDATE_MODES, UpdateMode
from plant.analysis import static_equilibrium
from plant.dynamics import GRAVITY_READINGS, Dynamics
from plant.integrators import Stepper, substep_count
from plant.kinematics import tip_position
from plant.parameters import plant_description, robot_info

__all__ = ["MODES", "ReferenceResult", "simulate_reference", "reference_run", "reference_controller",
           "reference_plant", "parameter_values", "substep_count"]
# substep_count (plant.integrators) is re-exported: the studies count the plant FMU's substeps through it,
# since only harness.reference may import the physics

MODES = ("continuous",) + UPDATE_MODES
"""How the reference samples the controller: continuously, or as update mode A, B or C."""


@dataclass
class ReferenceResult:
    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    voltage: np.ndarray | None
    torque: np.ndarray
    reference: np.ndarray  # theta_ref at the recorded times
    tip: np.ndarray
    info: list[dict] = field(default_factory=list)
    status: str = "ok"
    message: str = ""


def _ratio(interval: float, h: float, what: str) -> int:
    """``interval`` as a whole number (>= 1) of base steps ``h`` (harness.engine.system.steps_of)."""
    m = steps_of(interval, h, what)
    if m < 1:
        raise ValueError(f"{what} = {interval} s is shorter than the base step {h} s")
    return m


def simulate_reference(dyn: Dynamics, controller: Controller, trajectory, x0: np.ndarray, t_end: float, h: float,
                       mode: str = "A", update_interval: float | None = None, integrator: str = "rk4",
                       substeps: int = 1, disturbance: Callable[[float], np.ndarray] | None = None,
                       record_interval: float | None = None, t0: float = 0.0,
                       bound: float = 1e6, step_hook: Callable[[int], None] | None = None) -> ReferenceResult:
    """Integrate plant + folded motors + controller + trajectory from ``x0`` = [q; qd] to ``t_end``.

    ``disturbance(t)`` is an optional joint-side torque (the paper's step load). ``bound`` ends the run
    with status "diverged" when |x| exceeds it or a state is not finite. ``step_hook(k)`` is called at the
    start of every step k (a benchmark's clock, harness.studies.bench_cosim).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
    mode = mode if mode == "continuous" else UpdateMode.of(mode).value
    nt, nb, nq = dyn.nt, dyn.nb, dyn.nq
    n_steps = _ratio(t_end - t0, h, "duration")
    m_ctrl = 1 if mode in ("A", "continuous") else _ratio(update_interval or h, h, "update_interval")
    m_rec = _ratio(record_interval or h, h, "record_interval")
    folded = dyn.model.description.has_actuators
    if getattr(controller, "derivative_to_plant", False) and mode != "continuous" and (m_ctrl != 1 or mode == "C"):
        raise ValueError("derivative_to_plant needs the controller sampled at every base step, undelayed "
                         "(what the co-simulation can carry: harness.runs.assembly)")

    def ref_at(t):
        p, v, a = trajectory.evaluate(t)
        return Reference(np.asarray(p, float), np.asarray(v, float), np.asarray(a, float))

    def plant_rhs(t, x, cmd: ControlOutput):
        ext = None
        if disturbance is not None:
            ext = np.zeros(nq)
            ext[:nt] = disturbance(t)
        # a sampled command with a handed-over derivative gain acts as u_k + G (theta_dot - theta_dot_k)
        u, voltage = (cmd.u, cmd.voltage) if cmd.speed_gain is None else cmd.input_at(x[nq:nq + nt])
        if folded:
            return dyn.state_derivative(x, voltage=voltage, tau_ext=ext)
        return dyn.state_derivative(x, tau=u, tau_ext=ext)

    # A sampled adaptive controller on the plant's regression integrals (fmus/runtime.py): they are integrated
    # here with the plant's state, by the same method and substeps, as the plant FMU does. Inside the ODE
    # (continuous) the controller's own integrals are already exact: it keeps them.
    integrand = None
    if getattr(controller, "plant_integrals", False):
        if mode == "continuous":
            controller.plant_integrals = False
        else:
            integrand = controller.ireg.state_integrand
            integrals = np.zeros(controller.ireg.state_integrand_size)

    def measure(x):
        m = Measurement.from_state(x, nt, nb)
        if integrand is not None:
            m.integrals = integrals.copy()
        return m

    controller.reset()
    x = np.asarray(x0, dtype=float).copy()
    rec_t, rec_x, rec_v, rec_u, rec_r, rec_tip, rec_info = [], [], [], [], [], [], []
    status, message = "ok", ""

    if mode == "continuous":
        def rhs(t, z):
            xp, xc = z[: 2 * nq], z[2 * nq:]
            m, r = measure(xp), ref_at(t)
            cmd = controller.output(t, xc, m, r)
            return np.concatenate([plant_rhs(t, xp, cmd), controller.derivative(t, xc, m, r)])

        stepper = Stepper(rhs, integrator, h / substeps)
        z = np.concatenate([x, controller.xc])
    else:
        held: ControlOutput | None = None
        pending: ControlOutput | None = None
        stepper_cache: dict = {}

    for k in range(n_steps + 1):
        if step_hook is not None:
            step_hook(k)
        t = t0 + k * h
        if mode == "continuous":
            x = z[: 2 * nq]
            m, r = measure(x), ref_at(t)
            # discrete events (hold refresh, estimation termination) still fire at every base step
            z[2 * nq:] = controller.on_sample(t, z[2 * nq:], m, r)
            cmd = controller.output(t, z[2 * nq:], m, r)
        else:
            if k % m_ctrl == 0:
                fresh = controller.step(t, m_ctrl * h, measure(x), ref_at(t))
                if mode == "C":
                    held, pending = (fresh if pending is None else pending), fresh
                else:
                    held = fresh
            cmd = held
        if k % m_rec == 0:
            rec_t.append(t)
            rec_x.append(x.copy())
            rec_v.append(None if cmd.voltage is None else np.array(cmd.voltage, dtype=float))
            rec_u.append(np.array(cmd.u, dtype=float))
            rec_r.append(ref_at(t).theta)
            rec_tip.append(tip_position(dyn.model, x[:nq]))
            rec_info.append(cmd.info)
        if k == n_steps:
            break
        if not np.all(np.isfinite(x)) or np.abs(x).max() > bound:
            status, message = "diverged", f"state left the bound {bound:g} (or became non-finite) at t = {t:.6g} s"
            break
        try:
            if mode == "continuous":
                z = stepper.advance(t, z, h)
                x = z[: 2 * nq]
            else:
                key = id(cmd)
                if key not in stepper_cache:
                    stepper_cache.clear()
                    if integrand is None:
                        rhs_k = lambda tt, xx, c=cmd: plant_rhs(tt, xx, c)  # noqa: E731
                    else:
                        def rhs_k(tt, zz, c=cmd):
                            return np.concatenate((plant_rhs(tt, zz[:2 * nq], c), integrand(zz[:2 * nq])))
                    stepper_cache[key] = Stepper(rhs_k, integrator, h / substeps)
                if integrand is None:
                    x = stepper_cache[key].advance(t, x, h)
                else:
                    z = stepper_cache[key].advance(t, np.concatenate((x, integrals)), h)
                    x, integrals = z[:2 * nq], z[2 * nq:]
        except Exception as exc:  # an integration failure is a divergence of this run, not a crash
            status, message = "diverged", f"integration failed at t = {t:.6g} s: {exc}"
            break
    if not np.all(np.isfinite(x)):
        status, message = "diverged", message or f"non-finite state at t = {rec_t[-1]:.6g} s"

    X = np.array(rec_x)
    has_v = all(v is not None for v in rec_v)
    return ReferenceResult(
        time=np.array(rec_t), q=X[:, :nq], qd=X[:, nq:2 * nq],
        voltage=np.array(rec_v) if has_v else None, torque=np.array(rec_u),
        reference=np.array(rec_r), tip=np.array(rec_tip), info=rec_info, status=status, message=message)


# ------------------------------------------------------------------------------------------------ from a run
def parameter_values(info, overrides: Mapping[str, Any] = {}) -> dict[str, Any]:
    """The parameters of an FMU (``info``: its harness.engine FmuInfo) by their declared names, vectors
    (``Kp[1]``, ``Kp[2]``...) as arrays, each value the override if given, else the FMU's start value:
    what controllers.constructors takes."""
    def value(name: str) -> float:
        if name in overrides:
            return float(overrides[name])
        start = info.variables[name].start
        return float(start) if start is not None else 0.0

    groups: dict[str, list[str]] = {}
    for name, v in info.variables.items():
        if v.causality == "parameter":
            groups.setdefault(name.split("[")[0], []).append(name)
    return {base: value(base) if names == [base] else np.array([value(n) for n in names])
            for base, names in groups.items()}


def reference_controller(prepared) -> Controller:
    """The controller the run's controller FMU builds, from the run's parameter values."""
    inst = prepared.system.instances["controller"]
    return controller_from_parameters(prepared.scenario.controller, prepared.scenario.robot,
                                      parameter_values(inst.info, {**inst.parameters, **inst.start_values}))


def reference_run(prepared, perturb: float = 0.0, h: float | None = None, continuous_with: str | None = None,
                  step_hook: Callable[[int], None] | None = None):
    """The monolithic reference of a prepared run (same plant parameters, controller, trajectory, sampling,
    internal integrator and step). ``perturb`` is added to theta0[1]; ``h`` replaces the base step.
    ``continuous_with``: instead, evaluate the controller at every stage of this integrator (``"sdirk2"``:
    L-stable, for loops whose sampled form needs tiny steps), one step of ``h`` per step: the
    continuous-control reading the sources simulated."""
    sc, p = prepared.scenario, prepared
    dyn, traj, x0 = reference_plant(prepared)
    x0[0] += perturb
    h = sc.base_step if h is None else h
    internal = p.value("plant", "internal_step")
    substeps = substep_count(h, internal)  # the plant FMU's count (plant.integrators)
    mode = sc.update_mode
    interval = sc.update_interval if h == sc.base_step else h
    if mode == "B" and abs(interval - h) < 1e-12 * h:
        mode = "A"  # sampled at every base step: the reference's mode A (the parameter hold is the controller's)
    integrator = INTEGRATORS[int(p.value("plant", "integrator"))]
    if continuous_with is not None:
        mode, integrator, substeps = "continuous", continuous_with, 1
    return simulate_reference(dyn, reference_controller(prepared), traj, x0, sc.duration, h, mode=mode,
                              update_interval=interval, integrator=integrator, substeps=substeps,
                              record_interval=sc.record_interval, step_hook=step_hook)


def reference_plant(prepared) -> tuple[Dynamics, Quintic, np.ndarray]:
    """(Dynamics of the true arm with the motors folded in, the reference quintic, x0 = [q0; qd0]) of a
    prepared run, from the run's plant and trajectory parameter values (the plant FMU's mapping,
    plant.parameters): what every reference of a run integrates (this module's and harness.reference.continuous)."""
    sc, p = prepared.scenario, prepared
    info = robot_info(sc.robot)
    plant = p.info("plant").variables
    desc = plant_description(
        info, gravity=p.value("plant", "gravity"), payload_mass=p.value("plant", "payload_mass"),
        payload_com=p.vector("plant", "payload_com"), payload_inertia=p.vector("plant", "payload_inertia"),
        stiffness=p.vector("plant", "stiffness") if "stiffness[1]" in plant else (),
        stiffness_scale=p.value("plant", "stiffness_scale") if "stiffness_scale" in plant else 1.0,
        EI=p.value("plant", "EI") if "EI" in plant else None, armature=p.vector("plant", "armature"))
    reading = GRAVITY_READINGS[int(p.value("plant", "gravity_reading"))] if "gravity_reading" in plant else "plane"
    dyn = Dynamics(desc, backend=BACKENDS[int(p.value("plant", "backend"))], gravity_reading=reading)
    traj = Quintic.from_deltas(p.vector("trajectory", "theta_r0"), p.vector("trajectory", "delta"),
                               p.vector("trajectory", "tf"))
    parts = [p.vector("plant", "theta0"), p.vector("plant", "beta0") if p.n_beta else [],
             p.vector("plant", "theta_dot0"), p.vector("plant", "beta_dot0") if p.n_beta else []]
    if "static_start" in plant and int(p.value("plant", "static_start")):  # the plant FMU's static start
        parts[1] = static_equilibrium(dyn, parts[0])[0]
    x0 = np.concatenate([np.asarray(x, dtype=float) for x in parts])
    return dyn, traj, x0
