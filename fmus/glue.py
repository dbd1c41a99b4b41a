"""The slave glue both FMU families share: what lies between an FMU's declarations and plant/ or controllers/,
for the FMI 2.0 co-simulation slaves (fmus/runtime.py, fmus/slaves/) and the FMI 3.0 Model Exchange models
(fmus/runtime_me.py, fmus/slaves_me/) alike. None of it is physics, and none of it imports an FMU wrapper
(pythonfmu or pythonfmu3): a slave is anything with the declaration methods of fmus.fmi.FlexarmSlave or
fmus.fmi3.MeModel (``add_parameter(name, *, unit, description, start, size=None, min=None, max=None)``),
its build ``settings`` and its variables as attributes.

* :func:`robot_of`: the preset a generic slave was built for (``settings["robot"]``);
* :func:`declare_payload`, :func:`require_psd`, :func:`code`, :func:`codes_text`: payload parameters, their
  checks, and the integer codes of enumerated parameters (the FMUs declare Real/Float64 variables only);
* :func:`controller_state`, :func:`restore_controller`: a controller's internal state as numbers and numeric
  arrays (what an FMU state holds, bitwise restorable), and back.
"""
from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from controllers.parameters import choice as code
from plant.description import Body, triangle_problem
from plant.parameters import INERTIA_ORDER, RobotInfo, inertia_matrix, inertia_six, payload_defaults
from plant.presets import PRESETS

from .catalog import ROBOT_PREFIX
from .fmi.errors import ParameterError

__all__ = ["robot_of", "code", "codes_text", "require_psd", "require_rigid_body_inertia", "declare_payload", "controller_state",
           "restore_controller", "controller_state_defaults", "CONTROLLER_STATE", "measurement_types"]


def codes_text(choices: tuple[str, ...]) -> str:
    return ", ".join(f"{k} = {c}" for k, c in enumerate(choices))


def require_psd(slave, name: str) -> None:
    """ParameterError naming an inertia parameter (6-vector) that is not positive semidefinite."""
    six = getattr(slave, name)
    eig = np.linalg.eigvalsh(inertia_matrix(six))
    if eig[0] < -1e-12 * max(1.0, abs(eig[-1])):
        raise ParameterError(name, [float(v) for v in six],
                             f"is not a positive semidefinite inertia (eigenvalues {[round(float(e), 6) for e in eig]})")


def require_rigid_body_inertia(slave, name: str, preset_payload: Body | None) -> None:
    """ParameterError naming a payload inertia (6-vector) no rigid body has: not positive semidefinite, or
    principal moments breaking the triangle inequality I1 <= I2 + I3 (plant/description.py, the rule every
    description file gets). Waived, as the preset waives it, when the preset's own payload breaks it: the
    Table 6.11 payload of the Ch. 6 arms is such a source reading (adaptive-ch6.md §9 D3), and a plant FMU
    of those arms must accept it and its neighbours."""
    require_psd(slave, name)
    if preset_payload is not None and triangle_problem("payload", preset_payload.inertia) is not None:
        return
    six = getattr(slave, name)
    problem = triangle_problem(name, tuple(map(tuple, inertia_matrix(six))))
    if problem:
        raise ParameterError(name, [float(v) for v in six], "is not the inertia of a rigid body, it breaks "
                             + problem.split(" violates ", 1)[-1].split("; set allow_nonphysical", 1)[0])


def robot_of(slave) -> str:
    """The preset a generic slave was built for (``settings["robot"]`` of its build manifest)."""
    name = slave.settings.get("robot")
    if name is None:
        raise ValueError(f"{type(slave).__name__} is a generic slave: build it with settings={{'robot': ...}} "
                         f"(fmus/catalog.py); presets: {sorted(PRESETS)}")
    if name not in ROBOT_PREFIX:
        raise ValueError(f"settings['robot'] = {name!r} is not one of {sorted(ROBOT_PREFIX)}")
    return name


def declare_payload(slave, info: RobotInfo, prefix: str, what: str, mass: float | None = None,
                    body: Body | None = None) -> None:
    """Declare ``<prefix>_mass``, ``<prefix>_com[1..3]`` and ``<prefix>_inertia[1..6]`` parameters."""
    m, c, i6 = payload_defaults(info)
    if body is not None:
        m, c, i6 = float(body.mass), [float(x) for x in body.com], inertia_six(body.inertia)
    if mass is not None:
        m = mass
    frame = f"{info.desc.links[-1].name or 'last link'} axes"
    slave.add_parameter(f"{prefix}_mass", unit="kg", start=m, min=0.0, description=f"{what} mass")
    slave.add_parameter(f"{prefix}_com", size=3, unit="m", start=c,
                        description=[f"{what} centre of mass {ax} from the tool point ({frame})" for ax in "xyz"])
    slave.add_parameter(f"{prefix}_inertia", size=6, unit="kg.m2", start=i6,
                        description=[f"{what} inertia I{ax} about its centre of mass ({frame})"
                                     for ax in INERTIA_ORDER])


# ---------------------------------------------------------------------------------------- controller state
CONTROLLER_STATE = ("xc", "t_last", "guard_count", "hold_valid", "hold_t", "hold_q", "hold_qd", "hold_Z0",
                    "hold_U")
"""The keys of :func:`controller_state`."""


@functools.lru_cache(maxsize=None)
def measurement_types():
    """(Measurement, Reference) of controllers.base, imported once."""
    from controllers.base import Measurement, Reference

    return Measurement, Reference


def controller_state(ctrl) -> dict[str, Any]:
    """Every part of a controller's internal state as numbers and numeric arrays (bitwise restorable)."""
    t_last = ctrl._t_last_sample
    state = {"xc": np.array(ctrl.xc, dtype=float), "t_last": math.nan if t_last is None else float(t_last),
             "guard_count": int(getattr(ctrl, "guard_count", 0)), "hold_valid": False, "hold_t": math.nan,
             "hold_q": np.zeros(0), "hold_qd": np.zeros(0), "hold_Z0": np.zeros((0, 0)), "hold_U": np.zeros(0)}
    hold = getattr(ctrl, "_hold", None)  # the adaptive controller's parameter hold (report §6.5)
    if hold is not None:
        state.update(hold_valid=True, hold_t=float(hold.t), hold_q=hold.terms.q.copy(),
                     hold_qd=hold.terms.qd.copy(), hold_Z0=np.array(hold.Z0, dtype=float),
                     hold_U=np.array(hold.U, dtype=float))
    return state


def restore_controller(ctrl, state: dict[str, Any]) -> None:
    """Inverse of :func:`controller_state`. The adaptive hold is rebuilt from the state it was sampled at
    (its model terms are a deterministic function of q, qd, so the rebuilt hold is bitwise the old one)."""
    t_last = state["t_last"]
    full = {"xc": np.array(state["xc"], dtype=float), "t_last_sample": None if math.isnan(t_last) else t_last}
    if hasattr(ctrl, "guard_count"):
        full["guard_count"] = int(state["guard_count"])
    if hasattr(ctrl, "_hold"):
        hold = None
        if state["hold_valid"]:
            from controllers.adaptive import _Hold

            terms = ctrl.ireg.terms(state["hold_q"], state["hold_qd"])
            hold = _Hold(float(state["hold_t"]), terms, np.array(state["hold_Z0"]), np.array(state["hold_U"]))
        full["hold"] = hold
    ctrl.set_state(full)


def controller_state_defaults() -> dict[str, Any]:
    return {"xc": np.zeros(0), "t_last": math.nan, "guard_count": 0, "hold_valid": False, "hold_t": math.nan,
            "hold_q": np.zeros(0), "hold_qd": np.zeros(0), "hold_Z0": np.zeros((0, 0)), "hold_U": np.zeros(0)}
