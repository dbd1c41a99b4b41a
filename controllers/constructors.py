"""Each catalog controller from its parameter values: the one constructor that a controller FMU
(fmus/slaves/) and the monolithic reference (harness/reference/) both call, so that "the controller an FMU
builds" exists once.

``parameters`` maps the controller FMU's parameter names to their values, vectors as arrays
(``{"Kp": array([289., 121.]), "assumed_payload_mass": 0.0, ...}``), exactly as the FMU declares them;
enumerated choices are the integer codes the FMU's Real parameters hold (the tables below). Each
constructor is pure: the same values give the same controller, whoever calls it.

Kinds (fmus/catalog.py): ``CTC`` (controllers.ctc), ``PID`` (controllers.pid), ``CED``
(controllers.ced_controller), ``Lyapunov`` (controllers.lyapunov, the modified law), ``Adaptive`` and
``NonAdaptive`` (controllers.adaptive). :func:`ctc_default_gains` gives the CTC FMU's default gains by pole
placement (controllers.design.gains_from_poles).
"""
from __future__ import annotations

from functools import partial
from typing import Any, Callable, Mapping

import numpy as np

from plant.parameters import assumed_description, robot_info
from plant.presets import preset

from .adaptive import AdaptiveController
from .base import Controller
from .ced_controller import CEDController
from .ctc import CTCController
from .design import gains_from_poles
from .estimation import TerminationRule
from .parameters import choice, integral_action, voltage_limit
from .lyapunov import LyapunovModifiedController
from .pid import PIDController

__all__ = ["controller_from_parameters", "CONSTRUCTORS", "ctc_default_gains",
           "CED_CONVENTIONS", "CED_FEEDFORWARD", "PID_FEEDFORWARD", "C_STAR", "ON_OFF"]

CED_CONVENTIONS = ("paper", "physical")
"""Codes of the CED controller's ``convention`` parameter (frozen coefficients of the design)."""
CED_FEEDFORWARD = ("none", "inverse_dynamics", "gravity")
"""Codes of the CED controller's ``feedforward`` parameter."""
PID_FEEDFORWARD = ("off", "measured", "desired")
"""Codes of the PID controller's ``gravity_feedforward`` parameter."""
C_STAR = ("zero", "right_inverse")
"""Codes of the Lyapunov controller's ``c_star`` parameter (C* of eq 5.46)."""
ON_OFF = ("off", "on")
"""Codes of a switch parameter (the CED controller's ``pid``)."""

Parameters = Mapping[str, Any]


def _assumed(robot: str, p: Parameters):
    """The controller's model: the preset with the payload its ``assumed_payload_*`` parameters give."""
    return assumed_description(robot_info(robot), p["assumed_payload_mass"], p["assumed_payload_com"],
                               p["assumed_payload_inertia"])


def _vec(p: Parameters, name: str) -> np.ndarray:
    return np.array(p[name], dtype=float)


def ctc(robot: str, p: Parameters) -> CTCController:
    """Computed torque on the assumed model; KI = 0 on every joint: PD."""
    return CTCController(_assumed(robot, p), _vec(p, "Kp"), _vec(p, "Kv"), KI=integral_action(p["KI"]),
                         voltage_limit=voltage_limit(p))


def pid(robot: str, p: Parameters) -> PIDController:
    """Independent-joint PD/PID with the optional gravity feed-forward of the assumed model."""
    return PIDController(_assumed(robot, p), _vec(p, "Kp"), _vec(p, "Kv"), KI=integral_action(p["KI"]),
                         gravity_feedforward=choice(p["gravity_feedforward"], "gravity_feedforward",
                                                    PID_FEEDFORWARD),
                         voltage_limit=voltage_limit(p))


def ced(robot: str, p: Parameters) -> CEDController:
    """CED modal PD/PID designed at the representative point for the error bound ``theta_2e``."""
    return CEDController(
        _assumed(robot, p), Kp_diag=_vec(p, "Kp_diag"), theta_2e=float(p["theta_2e"]),
        convention=choice(p["convention"], "convention", CED_CONVENTIONS),
        design_point=(_vec(p, "design_theta"), _vec(p, "design_theta_dot")),
        pid=choice(p["pid"], "pid", ON_OFF) == "on",
        feedforward=choice(p["feedforward"], "feedforward", CED_FEEDFORWARD), voltage_limit=voltage_limit(p))


def lyapunov(robot: str, p: Parameters) -> LyapunovModifiedController:
    """The modified Lyapunov law (eq 5.46) on the assumed model, Q = blkdiag(Q1, Q2, Q3)."""
    return LyapunovModifiedController(
        _assumed(robot, p), _vec(p, "Kp"), _vec(p, "Kv"), _vec(p, "KI"), (_vec(p, "Q1"), _vec(p, "Q2"), _vec(p, "Q3")),
        c_star=choice(p["c_star"], "c_star", C_STAR), eta_threshold=float(p["eta_threshold"]),
        voltage_limit=voltage_limit(p), eta_damping=float(p["eta_damping"]))


def adaptive(robot: str, p: Parameters, *, adaptive: bool = True) -> AdaptiveController:
    """The payload-adaptive controller (or its non-adaptive variant) on the preset without payload;
    ``termination_threshold`` 0: estimation never stops; ``regression_quadrature`` (the sampled FMU's only)
    0: Z0 and U from the plant's running integrals (fmus/runtime.py), 1 or absent: the controller's own."""
    th = float(p["termination_threshold"])
    return AdaptiveController(
        preset(robot, payload="none"), Kp=_vec(p, "Kp"), KI=_vec(p, "KI"), rho=float(p["rho"]),
        alpha1=float(p["alpha1"]), sigma=float(p["sigma"]), R0=float(p["R0"]), a0=_vec(p, "initial_estimate"),
        adaptive=adaptive, model_update_interval=float(p["model_update_interval"]),
        termination=TerminationRule(threshold=th) if th > 0 else None, u3_guard=float(p["u3_guard"]),
        voltage_limit=voltage_limit(p),
        plant_integrals="regression_quadrature" in p and int(p["regression_quadrature"]) == 0)


CONSTRUCTORS: dict[str, Callable[[str, Parameters], Controller]] = {
    "CTC": ctc, "PID": pid, "CED": ced, "Lyapunov": lyapunov,
    "Adaptive": partial(adaptive, adaptive=True), "NonAdaptive": partial(adaptive, adaptive=False),
}
"""Controller kind (fmus/catalog.py) -> its constructor ``(robot, parameters) -> Controller``."""


def controller_from_parameters(kind: str, robot: str, parameters: Parameters) -> Controller:
    """The controller of catalog kind ``kind`` for preset ``robot`` from the FMU's parameter values."""
    try:
        make = CONSTRUCTORS[kind]
    except KeyError:
        raise ValueError(f"no controller kind {kind!r}; kinds: {', '.join(CONSTRUCTORS)}") from None
    ctrl = make(robot, parameters)
    # the derivative hand-off (Controller.speed_feedback): declared by every controller FMU, taken by the
    # laws with a linear speed feedback (CTC, CED, Adaptive); absent (older FMUs, direct callers) means off
    if choice(parameters.get("derivative_to_plant", 0.0), "derivative_to_plant", ON_OFF) == "on":
        if type(ctrl).speed_feedback is Controller.speed_feedback:
            raise ValueError(f"derivative_to_plant: the {kind} law has no derivative gain to hand to the plant "
                             f"(CTC, CED and Adaptive have)")
        ctrl.derivative_to_plant = True
    return ctrl


def ctc_default_gains(robot: str, n_theta: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Kp, Kv, KI) the CTC FMU starts from: the two-link presets Kp = (289, 121), Kv = 2 sqrt(Kp) (paper
    Table 3, eq 27); the T3-776 cases the error polynomial s^3 + Kv s^2 + Kp s + KI of the Ch. 5 nominal
    poles ((-3, -6, -7) for Case 1, (-3, -4, -5) otherwise); the Ch. 6 presets s^2 + Kv s + Kp with the
    poles (-3, -4) of the Ch. 6 error system (PD)."""
    if robot.startswith("twolink"):
        kp = np.array([289.0, 121.0])
        return kp, 2.0 * np.sqrt(kp), np.zeros(n_theta)
    if robot.startswith("t3776"):
        # report sign convention s^3 - kv s^2 - kp s + kI (controllers.design): CTC's gains are -kp, -kv, kI
        g = gains_from_poles((-3.0, -6.0, -7.0) if robot == "t3776-case1" else (-3.0, -4.0, -5.0))
        return np.full(n_theta, -g.Kp), np.full(n_theta, -g.Kv), np.full(n_theta, g.KI)
    g = gains_from_poles((-3.0, -4.0))  # Ch. 6 form s^2 + Kp s + KI: CTC's Kv is its Kp, CTC's Kp its KI
    return np.full(n_theta, g.KI), np.full(n_theta, g.Kp), np.zeros(n_theta)
