"""The monolithic reference of a prepared scenario run (harness/run.py ``Prepared``): the same plant
parameters, controller, trajectory, sampling, internal integrator and step as the FMUs, integrated in one
process by :func:`harness.reference.simulate_reference`. Used by the co-simulation-vs-reference tests and by
``flexarm bench``.
"""
from __future__ import annotations

import math

import numpy as np


def reference_controller(prepared):
    """The controller the run's controller FMU builds, from the run's parameter values (cf. the slaves'
    make_controller in fmus/slaves/)."""
    from fmus import runtime as rt

    sc, p = prepared.scenario, prepared
    info = rt.robot_info(sc.robot)
    vlim = p.value("controller", "voltage_limit") if "voltage_limit" in p.info("controller").variables else 0.0
    vlim = None if vlim == 0.0 else vlim
    kind = sc.controller

    def assumed():
        return rt.assumed_description(info, p.value("controller", "assumed_payload_mass"),
                                      p.vector("controller", "assumed_payload_com"),
                                      p.vector("controller", "assumed_payload_inertia"))

    if kind == "CTC":
        from controllers.ctc import CTCController

        ki = p.vector("controller", "KI")
        return CTCController(assumed(), p.vector("controller", "Kp"), p.vector("controller", "Kv"),
                             KI=ki if np.any(ki) else None, voltage_limit=vlim)
    if kind == "Lyapunov":
        from controllers.lyapunov import LyapunovModifiedController

        c_star = ("zero", "right_inverse")[int(p.value("controller", "c_star"))]
        return LyapunovModifiedController(
            assumed(), p.vector("controller", "Kp"), p.vector("controller", "Kv"), p.vector("controller", "KI"),
            (p.vector("controller", "Q1"), p.vector("controller", "Q2"), p.vector("controller", "Q3")),
            c_star=c_star, eta_threshold=p.value("controller", "eta_threshold"), voltage_limit=vlim,
            eta_damping=p.value("controller", "eta_damping"))
    if kind in ("Adaptive", "NonAdaptive"):
        from controllers.adaptive import AdaptiveController
        from controllers.estimation import TerminationRule
        from plant.presets import preset

        th = p.value("controller", "termination_threshold")
        return AdaptiveController(
            preset(sc.robot, payload="none"), Kp=p.vector("controller", "Kp"), KI=p.vector("controller", "KI"),
            rho=p.value("controller", "rho"), alpha1=p.value("controller", "alpha1"),
            sigma=p.value("controller", "sigma"), R0=p.value("controller", "R0"),
            a0=p.vector("controller", "initial_estimate"), adaptive=kind == "Adaptive",
            model_update_interval=p.value("controller", "model_update_interval"),
            termination=TerminationRule(threshold=th) if th > 0 else None,
            u3_guard=p.value("controller", "u3_guard"), voltage_limit=vlim)
    raise NotImplementedError(f"no reference controller for {kind}")


def reference_run(prepared, perturb: float = 0.0, h: float | None = None, continuous_with: str | None = None):
    """The monolithic reference of a prepared run (same plant parameters, controller, trajectory, sampling,
    internal integrator and step). ``perturb`` is added to theta0[1]; ``h`` replaces the base step.
    ``continuous_with``: instead, evaluate the controller at every stage of this integrator (``"sdirk2"``:
    L-stable, for loops whose sampled form needs tiny steps), one step of ``h`` per step: the
    continuous-control reading the sources simulated."""
    from controllers.trajectory import Quintic
    from fmus import runtime as rt
    from harness.reference import simulate_reference
    from plant.dynamics import Dynamics

    sc, p = prepared.scenario, prepared
    info = rt.robot_info(sc.robot)
    plant = p.info("plant").variables
    desc = rt.plant_description(
        info, gravity=p.value("plant", "gravity"), payload_mass=p.value("plant", "payload_mass"),
        payload_com=p.vector("plant", "payload_com"), payload_inertia=p.vector("plant", "payload_inertia"),
        stiffness=p.vector("plant", "stiffness") if "stiffness[1]" in plant else (),
        stiffness_scale=p.value("plant", "stiffness_scale") if "stiffness_scale" in plant else 1.0,
        EI=p.value("plant", "EI") if "EI" in plant else None, armature=p.vector("plant", "armature"))
    dyn = Dynamics(desc, backend=rt.BACKENDS[int(p.value("plant", "backend"))])
    traj = Quintic.from_deltas(p.vector("trajectory", "theta_r0"), p.vector("trajectory", "delta"),
                               p.vector("trajectory", "tf"))
    parts = [p.vector("plant", "theta0"), p.vector("plant", "beta0") if p.n_beta else [],
             p.vector("plant", "theta_dot0"), p.vector("plant", "beta_dot0") if p.n_beta else []]
    x0 = np.concatenate([np.asarray(x, dtype=float) for x in parts])
    x0[0] += perturb
    h = sc.base_step if h is None else h
    internal = p.value("plant", "internal_step")
    substeps = max(1, math.ceil(h / internal * (1.0 - 1e-12)))
    mode = sc.update_mode
    interval = sc.update_interval if h == sc.base_step else h
    if mode == "B" and abs(interval - h) < 1e-12 * h:
        mode = "A"  # sampled at every base step: reference.py's mode A (the parameter hold is the controller's)
    integrator = rt.INTEGRATORS[int(p.value("plant", "integrator"))]
    if continuous_with is not None:
        mode, integrator, substeps = "continuous", continuous_with, 1
    return simulate_reference(dyn, reference_controller(prepared), traj, x0, sc.duration, h, mode=mode,
                              control_interval=interval, integrator=integrator, substeps=substeps,
                              record_interval=sc.record_interval)
