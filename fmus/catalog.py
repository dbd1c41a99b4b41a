"""The FMUs flexarm builds: one (robot, kind) pair per FMU (design §3.3), what ``flexarm build`` and
``flexarm list`` use.

Every preset gets ``<Robot>Plant``, ``<Robot>Motors`` and ``<Robot>Trajectory``; the controllers are those
its source applies: CTC, PID and CED for the paper's two-link arms; the modified Lyapunov law (and CTC as a
baseline) for the T3-776 cases of Ch. 5; adaptive, non-adaptive and CTC for the Ch. 6 arms. Each kind has one
generic slave script in ``fmus/slaves/``, configured at build time by ``settings`` (the preset, and for the
adaptive script whether it adapts), and each FMU gets its own Python module name
``flexarm_<robot>_<kind>`` (pythonfmu issue #228: two FMUs of one kind must load in one process).

Every entry has two interfaces: ``"cs"``, the FMI 2.0 co-simulation FMU (``<Robot><Kind>``, the slave in
``fmus/slaves/``), and ``"me"``, its FMI 3.0 Model Exchange twin (``<Robot><Kind>ME``, module
``flexarm_<robot>_<kind>_me``, the slave of the same name in ``fmus/slaves_me/``), with the same parameters
(fmus/kinds.py) for the continuous loops the Model Exchange master integrates (harness/engine/me.py).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from plant.coupling import INTEGRATORS as _INTEGRATORS
from plant.errors import DescriptionError

__all__ = ["Entry", "KINDS", "CONTROLLERS", "ROBOTS", "ROBOT_PREFIX", "TRAJECTORY_TABLE", "BACKENDS",
           "INTEGRATORS", "entries", "entry", "kinds_of", "SLAVES_DIR", "SLAVES_ME_DIR", "INTERFACES", "FMI_VERSION",
           "RUNTIME_FMUS_FILES", "robot_facts",
           "presets", "preset_notes", "preset_options", "check_preset_options", "DescriptionError",
           "payload_parameters", "task_line"]

SLAVES_DIR = Path(__file__).resolve().parent / "slaves"
SLAVES_ME_DIR = Path(__file__).resolve().parent / "slaves_me"
INTERFACES = ("cs", "me")
"""The two FMU interfaces of every catalog entry: FMI 2.0 co-simulation, FMI 3.0 Model Exchange."""
FMI_VERSION = {"cs": "2.0", "me": "3.0"}
RUNTIME_FMUS_FILES = ("runtime.py", "catalog.py", "glue.py", "kinds.py")
"""Files of fmus/ every catalog FMU carries besides the FMI mechanics of fmus/fmi/."""

ROBOT_PREFIX = {
    "t3776-case1": "T3776Case1",
    "t3776-case2": "T3776Case2",
    "t3776-case3": "T3776Case3",
    "ch6-3link": "Ch63Link",
    "ch6-6link": "Ch66Link",
    "twolink-rigid": "TwoLinkRigid",
    "twolink-flexible": "TwoLinkFlexible",
}
"""Preset name -> the prefix of its FMU model names (``T3776Case2Plant``)."""

ROBOTS = tuple(ROBOT_PREFIX)
"""Preset names, in the order of plant.presets."""

TRAJECTORY_TABLE = {
    "t3776-case1": "t3776", "t3776-case2": "t3776", "t3776-case3": "t3776",
    "ch6-3link": "ch6-3link", "ch6-6link": "ch6-6link",
    "twolink-rigid": "twolink", "twolink-flexible": "twolink",
}
"""Preset name -> the printed trajectory table of :func:`controllers.trajectory.table_trajectory`."""

INTEGRATORS = _INTEGRATORS
"""Codes of the plant FMU's ``integrator`` parameter (plant.coupling's methods, in this order)."""
BACKENDS = ("auto", "lagrange", "rnea", "pinocchio")
"""Codes of the plant FMU's ``backend`` parameter (plant.dynamics kernels)."""

KINDS: dict[str, tuple[str, dict[str, Any], str]] = {
    "Plant": ("plant.py", {}, "compliant arm with rotor inertia; torque law input (design 3.4)"),
    "Motors": ("motors.py", {}, "DC motor bank: voltages and joint speeds in, currents and torques out"),
    "Trajectory": ("trajectory.py", {}, "quintic reference trajectory of the preset's table"),
    "CTC": ("ctc.py", {}, "computed-torque controller"),
    "PID": ("pid.py", {}, "independent-joint PID controller (paper eq 31)"),
    "CED": ("ced.py", {}, "CED modal PD/PID controller (paper section III)"),
    "Lyapunov": ("lyapunov.py", {}, "modified Lyapunov controller (report eq 5.46)"),
    "Adaptive": ("adaptive.py", {"adaptive": True}, "payload-adaptive controller (report section 6.3)"),
    "NonAdaptive": ("adaptive.py", {"adaptive": False}, "non-adaptive variant (report section 6.7)"),
}
"""Kind -> (slave script in fmus/slaves, build settings besides the robot, one-line summary)."""

CONTROLLERS: dict[str, tuple[str, ...]] = {
    "t3776-case1": ("Lyapunov", "CTC"),
    "t3776-case2": ("Lyapunov", "CTC"),
    "t3776-case3": ("Lyapunov", "CTC"),
    "ch6-3link": ("Adaptive", "NonAdaptive", "CTC"),
    "ch6-6link": ("Adaptive", "NonAdaptive", "CTC"),
    "twolink-rigid": ("CTC", "PID", "CED"),
    "twolink-flexible": ("CTC", "PID", "CED"),
}
"""Controller kinds built for each preset."""


@dataclass(frozen=True)
class Entry:
    """One FMU of the catalog."""

    robot: str
    kind: str
    settings: dict[str, Any] = field(hash=False, compare=False)
    interface: str = "cs"

    @property
    def model_name(self) -> str:
        return ROBOT_PREFIX[self.robot] + self.kind + ("ME" if self.interface == "me" else "")

    @property
    def file_name(self) -> str:
        return self.model_name + ".fmu"

    @property
    def module_name(self) -> str:
        return f"flexarm_{ROBOT_PREFIX[self.robot].lower()}_{self.kind.lower()}" + ("_me" if self.interface == "me" else "")

    @property
    def script(self) -> Path:
        return (SLAVES_ME_DIR if self.interface == "me" else SLAVES_DIR) / KINDS[self.kind][0]

    @property
    def fmi_version(self) -> str:
        return FMI_VERSION[self.interface]

    @property
    def summary(self) -> str:
        return KINDS[self.kind][2]


def kinds_of(robot: str) -> tuple[str, ...]:
    return ("Plant", "Motors", "Trajectory") + CONTROLLERS[robot]


def entry(robot: str, kind: str, interface: str = "cs") -> Entry:
    if robot not in ROBOT_PREFIX:
        raise KeyError(f"unknown robot {robot!r}; valid: {', '.join(ROBOTS)}")
    if kind not in kinds_of(robot):
        raise KeyError(f"no {kind!r} FMU for {robot}; kinds: {', '.join(kinds_of(robot))}")
    if interface not in INTERFACES:
        raise KeyError(f"unknown interface {interface!r}; valid: {', '.join(INTERFACES)}")
    return Entry(robot, kind, {"robot": robot, **KINDS[kind][1]}, interface)


def entries(robot: str = "all", interface: str = "cs") -> list[Entry]:
    """Every catalog entry of one robot, or of all (``"all"``), of one interface (``"cs"``, ``"me"``) or of
    both (``"all"``: each co-simulation FMU followed by its Model Exchange twin)."""
    if robot != "all" and robot not in ROBOT_PREFIX:
        raise KeyError(f"unknown robot {robot!r}; valid: all, {', '.join(ROBOTS)}")
    if interface != "all" and interface not in INTERFACES:
        raise KeyError(f"unknown interface {interface!r}; valid: all, {', '.join(INTERFACES)}")
    robots = ROBOTS if robot == "all" else (robot,)
    interfaces = INTERFACES if interface == "all" else (interface,)
    return [entry(r, k, i) for r in robots for k in kinds_of(r) for i in interfaces]


# ------------------------------------------------------------------------------------------------ robot facts
# What a master needs to know about a robot's FMUs without loading them (harness/runs reads these, never
# plant/ or controllers/ themselves: the contracts in pyproject.toml).
def robot_facts(robot: str):
    """Sizes, units and labels of a preset's FMU variables (``theta[1..n_theta]``, ``beta[1..n_beta]``,
    ``theta_units``, ``beta_units``, ``beta_labels``, ``has_motors``): plant.parameters.RobotInfo."""
    from plant.parameters import robot_info

    return robot_info(robot)


def presets() -> list[tuple[str, str]]:
    """(preset name, one-line summary) of every robot preset."""
    from plant.presets import list_presets

    return list_presets()


def preset_notes(robot: str) -> str:
    """The readings a preset chose where its source is ambiguous."""
    from plant.presets import preset_notes as notes

    return notes(robot)


def preset_options(robot: str) -> dict[str, tuple[Any, str]]:
    """Option -> (default, what it means) of a preset."""
    from plant.presets import preset_options as options

    return options(robot)


def check_preset_options(robot: str, options: dict[str, Any]) -> None:
    """DescriptionError (naming the field) when the preset with these options is no valid robot."""
    from plant.presets import preset

    preset(robot, **options)


def payload_parameters(mass: float, com, inertia6) -> np.ndarray:
    """The 10 parameters a = [m, m r, I_p] (report eq 6.14, about the gripper point) of a payload given as a
    plant FMU's ``payload_mass``, ``payload_com`` and ``payload_inertia`` parameters: what the adaptive
    controller FMUs' ``payload_estimate`` outputs estimate."""
    from controllers.regressor import body_to_params
    from plant.description import Body
    from plant.parameters import inertia_matrix

    body = Body(mass=float(mass), com=tuple(float(c) for c in com), inertia=tuple(map(tuple, inertia_matrix(inertia6))))
    return np.asarray(body_to_params(body), dtype=float)


def task_line(robot: str):
    """The paper's task line y = 0.268 x + 0.5 of the two-link arms (``slope``, ``intercept``, end points ``P``
    and ``Q``, ``distance(x, y)``; controllers.trajectory.straight_line_task), None for other robots."""
    if not robot.startswith("twolink"):
        return None
    from controllers.trajectory import straight_line_task

    return straight_line_task()


def desired_tip(robot: str, theta_ref) -> np.ndarray:
    """The desired tool point (x, y, z per row) of reference angles ``theta_ref`` (one row per sample): the rigid
    arm's tool point there (plant.kinematics on the preset without springs or modes; the tip geometry does not
    depend on the masses)."""
    from plant.kinematics import tip_position
    from plant.model import Model
    from plant.presets import preset

    desc = preset(robot)
    model = Model(desc.rigid() if desc.n_beta else desc)
    return np.array([tip_position(model, th) for th in np.atleast_2d(np.asarray(theta_ref, dtype=float))])
