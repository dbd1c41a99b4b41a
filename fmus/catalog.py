"""The FMUs flexarm builds: one (robot, kind) pair per FMU (design §3.3), what ``flexarm build`` and
``flexarm list`` use.

Every preset gets ``<Robot>Plant``, ``<Robot>Motors`` and ``<Robot>Trajectory``; the controllers are those
its source applies: CTC, PID and CED for the paper's two-link arms; the modified Lyapunov law (and CTC as a
baseline) for the T3-776 cases of Ch. 5; adaptive, non-adaptive and CTC for the Ch. 6 arms. Each kind has one
generic slave script in ``fmus/slaves/``, configured at build time by ``settings`` (the preset, and for the
adaptive script whether it adapts), and each FMU gets its own Python module name
``flexarm_<robot>_<kind>`` (pythonfmu issue #228: two FMUs of one kind must load in one process).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from .runtime import ROBOT_PREFIX

__all__ = ["Entry", "KINDS", "CONTROLLERS", "ROBOTS", "entries", "entry", "SLAVES_DIR", "RUNTIME_FMUS_FILES"]

SLAVES_DIR = Path(__file__).resolve().parent / "slaves"
RUNTIME_FMUS_FILES = ("runtime.py",)
"""Files of fmus/ every catalog FMU carries besides fmus/base.py."""

ROBOTS = tuple(ROBOT_PREFIX)
"""Preset names, in the order of plant.presets."""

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

    @property
    def model_name(self) -> str:
        return ROBOT_PREFIX[self.robot] + self.kind

    @property
    def file_name(self) -> str:
        return self.model_name + ".fmu"

    @property
    def module_name(self) -> str:
        return f"flexarm_{ROBOT_PREFIX[self.robot].lower()}_{self.kind.lower()}"

    @property
    def script(self) -> Path:
        return SLAVES_DIR / KINDS[self.kind][0]

    @property
    def summary(self) -> str:
        return KINDS[self.kind][2]


def kinds_of(robot: str) -> tuple[str, ...]:
    return ("Plant", "Motors", "Trajectory") + CONTROLLERS[robot]


def entry(robot: str, kind: str) -> Entry:
    if robot not in ROBOT_PREFIX:
        raise KeyError(f"unknown robot {robot!r}; valid: {', '.join(ROBOTS)}")
    if kind not in kinds_of(robot):
        raise KeyError(f"no {kind!r} FMU for {robot}; kinds: {', '.join(kinds_of(robot))}")
    return Entry(robot, kind, {"robot": robot, **KINDS[kind][1]})


def entries(robot: str = "all") -> list[Entry]:
    """Every catalog entry of one robot, or of all (``"all"``)."""
    if robot != "all" and robot not in ROBOT_PREFIX:
        raise KeyError(f"unknown robot {robot!r}; valid: all, {', '.join(ROBOTS)}")
    robots = ROBOTS if robot == "all" else (robot,)
    return [entry(r, k) for r in robots for k in kinds_of(r)]
