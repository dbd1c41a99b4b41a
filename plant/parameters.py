"""A robot description from flat parameter values, and the sizes, units and labels those values come in.

A co-simulation FMU (fmus/slaves/) and the monolithic reference (harness/reference/) both describe one arm by
the flat parameters an FMU exposes: the payload (mass, centre of mass, a 6-vector inertia), gravity, the
lumped spring stiffnesses in beta order, the flexural rigidity EI of assumed-mode links and the reflected
rotor inertia per joint. This module maps those values onto a :class:`~plant.description.RobotDescription`
of the preset (:func:`plant_description` for the true arm, :func:`assumed_description` for a controller's
model) and says, per preset, how many of each there are and in which units (:func:`robot_info`). It adds no
physics: every description it returns is a preset with some of its fields replaced.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .description import Body, RobotDescription
from .model import Model
from .presets import initial_configuration, preset

__all__ = [
    "INERTIA_ORDER", "inertia_matrix", "inertia_six", "Slot", "RobotInfo", "robot_info", "default_stiffness",
    "default_EI", "with_payload", "plant_description", "assumed_description", "payload_defaults",
]

INERTIA_ORDER = ("xx", "yy", "zz", "xy", "xz", "yz")
"""Element order of the 6-vector inertia parameters (as plant.description accepts them)."""



def inertia_matrix(six) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = (float(v) for v in six)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def inertia_six(mat) -> list[float]:
    m = np.asarray(mat, dtype=float)
    return [m[0, 0], m[1, 1], m[2, 2], m[0, 1], m[0, 2], m[1, 2]]



# ---------------------------------------------------------------------------------------- robots
@dataclass(frozen=True)
class Slot:
    """One lumped spring of a description, in beta order: a joint spring or a link spring."""

    kind: str  # "joint" or "spring"
    link: int
    index: int  # spring index within the link (kind "spring")
    coordinate_unit: str  # "rad" or "m"
    stiffness_unit: str  # "N.m/rad" or "N/m"
    label: str


@dataclass(frozen=True, eq=False)
class RobotInfo:
    """Sizes, units and labels of a preset's variables (built once per process and preset)."""

    name: str
    desc: RobotDescription
    n_theta: int
    n_beta: int
    theta_units: tuple[str, ...]
    beta_units: tuple[str, ...]
    beta_labels: tuple[str, ...]
    slots: tuple[Slot, ...]  # lumped springs in beta order (empty for assumed-mode links)
    flexible: bool  # assumed-mode links (stiffness from EI)
    has_motors: bool
    q0: np.ndarray
    theta_ref0: np.ndarray

    @property
    def nq(self) -> int:
        return self.n_theta + self.n_beta

    def rate_units(self, units) -> list[str]:
        return [u + "/s" for u in units]

    @property
    def force_units(self) -> list[str]:
        return ["N.m" if u == "rad" else "N" for u in self.theta_units]

    def joint(self, j: int) -> str:
        return f"joint {j + 1}"


@functools.lru_cache(maxsize=None)
def robot_info(name: str) -> RobotInfo:
    desc = preset(name)
    model = Model(desc)
    theta_units = tuple("rad" if link.joint_type == "R" else "m" for link in desc.links)
    slots: list[Slot] = []
    beta_units: list[str] = []
    # Same order as plant.model.Model: every joint spring first, then per link its assumed modes and springs.
    for j, link in enumerate(desc.links):
        if link.joint_spring is not None:
            rot = link.joint_type == "R"
            slots.append(Slot("joint", j, 0, "rad" if rot else "m", "N.m/rad" if rot else "N/m",
                              f"joint {j + 1} spring"))
    flexible = False
    for j, link in enumerate(desc.links):
        if link.flexible is not None:
            flexible = True
            beta_units.extend(["m"] * (link.flexible.n_modes * len(link.flexible.bending)))
        for k, spring in enumerate(link.springs):
            rot = spring.kind == "rotation"
            slots.append(Slot("spring", j, k, "rad" if rot else "m", "N.m/rad" if rot else "N/m",
                              spring.name or f"link {j + 1} spring {k + 1}"))
    if flexible and slots:
        raise ValueError(f"{name}: lumped springs together with assumed-mode links are not supported here")
    if not flexible:
        beta_units = [s.coordinate_unit for s in slots]
        k_diag = np.diag(model.K)
        expected = [desc.links[s.link].joint_spring if s.kind == "joint"
                    else desc.links[s.link].springs[s.index].stiffness for s in slots]
        if not np.array_equal(k_diag, np.asarray(expected, dtype=float)):  # pragma: no cover - model order changed
            raise RuntimeError(f"{name}: spring slots do not follow plant.model's beta order")
    labels = tuple(model.coordinate_labels[model.n_theta:])
    return RobotInfo(
        name=name, desc=desc, n_theta=desc.n_theta, n_beta=desc.n_beta,
        theta_units=theta_units, beta_units=tuple(beta_units), beta_labels=labels, slots=tuple(slots),
        flexible=flexible, has_motors=desc.has_actuators, q0=initial_configuration(name),
        theta_ref0=initial_configuration(name, "reference")[:desc.n_theta])


def default_stiffness(info: RobotInfo) -> list[float]:
    d = info.desc
    return [d.links[s.link].joint_spring if s.kind == "joint" else d.links[s.link].springs[s.index].stiffness
            for s in info.slots]


def default_EI(info: RobotInfo) -> float:
    return float(next(link.flexible.EI for link in info.desc.links if link.flexible is not None))


def with_payload(desc: RobotDescription, mass, com, inertia6) -> RobotDescription:
    return desc.with_payload(Body(mass=float(mass), com=tuple(float(c) for c in com),
                                  inertia=tuple(map(tuple, inertia_matrix(inertia6)))))


def plant_description(info: RobotInfo, *, gravity: float, payload_mass: float, payload_com, payload_inertia,
                      stiffness=(), stiffness_scale: float = 1.0, EI: float | None = None,
                      armature=None) -> RobotDescription:
    """The true arm of a plant FMU: the preset with the FMU's parameter values.

    ``stiffness`` lists the lumped springs in beta order (:attr:`RobotInfo.slots`); ``EI`` is the flexural
    rigidity of assumed-mode links; ``armature`` the reflected rotor inertia N^2 J_m per joint (kg m^2),
    stored back into each motor as J_m = armature / N^2.
    """
    options: dict[str, Any] = {"gravity": float(gravity)}
    if info.flexible and EI is not None:
        options["EI"] = float(EI)
    desc = preset(info.name, **options)
    links = list(desc.links)
    for slot, k in zip(info.slots, stiffness):
        link = links[slot.link]
        if slot.kind == "joint":
            links[slot.link] = replace(link, joint_spring=float(k))
        else:
            springs = list(link.springs)
            springs[slot.index] = replace(springs[slot.index], stiffness=float(k))
            links[slot.link] = replace(link, springs=tuple(springs))
    if armature is not None and desc.has_actuators:
        for j, a in enumerate(armature):
            motor = links[j].actuator
            if float(a) != motor.reflected_inertia:  # keep the preset's J_m bit for bit when unchanged
                links[j] = replace(links[j], actuator=replace(motor, inertia=float(a) / motor.gear_ratio**2))
    desc = replace(desc, links=tuple(links))
    desc = with_payload(desc, payload_mass, payload_com, payload_inertia)
    if stiffness_scale != 1.0:
        desc = desc.scaled_stiffness(stiffness_scale)
    return desc


def assumed_description(info: RobotInfo, mass, com, inertia6) -> RobotDescription:
    """A controller's model: the preset with the payload the controller assumes."""
    return with_payload(info.desc, mass, com, inertia6)


def payload_defaults(info: RobotInfo) -> tuple[float, list[float], list[float]]:
    p = info.desc.payload or Body()
    return float(p.mass), [float(c) for c in p.com], inertia_six(p.inertia)
