"""The report's Chapter 4 example arms as robot descriptions (reference models-ch2-4.md §3.4, §3.6, §3.8).

Every figure of Ch. 4 is missing from the OCR; the geometries below are the reference's reconstructions,
which reproduce the printed matrices (Fig. 4.1: eq 4.22 up to the typos A24; Fig. 4.2: Sigma and Lambda2 up
to A25-A26; Fig. 4.3: 26 of the 28 blocks of Table 4.2; Fig. 4.4: eqs 4.49-4.59 up to A36-A37).

Common frame (Z up, gravity along -Z, the report's A9 reading):

* joint 1 is revolute about Z at the origin; link 1 is a vertical column of length l1 on that axis, its frame
  x1 = [c1, s1, 0] (horizontal, in the arm plane), y1 = [-s1, c1, 0], z1 = Z;
* joint 2 sits on top of link 1 at l1 Z with axis z2 = -y1 (horizontal, normal to the arm plane); link 2 lies
  along x2 = cos(theta2) x1 + sin(theta2) Z, so theta2 is the elevation above the horizontal. In our
  description that is ``placement_translation = (0, 0, l1)``, ``placement_rotation = Rot(X, 90 deg)``, joint
  about the placed z axis;
* (3-link arm) joint 3 at the link-2 tip, axis z3 = z2; link 3 along x3 = cos(theta3) x2 + sin(theta3) y2.

Compliance is lumped at the distal end of each link (pseudo-joints, report §3.2): translations along and
twists about the link's own axes. All Ch. 4 analysis is at beta = 0, where the order of the pseudo-joints at
one tip does not matter; ``order`` records the choice for beta != 0 (the reference's §2.3 recommends
translations first, along the untwisted axes, then the twists).

Readings chosen (each also listed in ``RobotDescription.readings``):

* spring stiffnesses: the report gives none for Ch. 4 (accessibility does not depend on K); default 1e5
  (N/m or N m/rad) for every spring;
* Example 2: the payload inertia is I3 about X2 only; ``payload_inertia_yz`` (default (0, 0), the report's
  case) gives small I_y, I_z > 0 when a regular I* is needed at theta2 = 0, beta = 0 (reference §3.8 [D]).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Iterable, Mapping, Sequence

import numpy as np

from .description import Body, FlexibleLink, Link, RobotDescription, Spring, rot_x
from .errors import DescriptionError

__all__ = [
    "THREE_LINK_MODES",
    "ThreeLinkParams",
    "example1",
    "example2",
    "scan_inaccessible",
    "three_link",
    "two_link_distributed",
    "two_link_lumped",
]

ROT_X_90 = tuple(tuple(float(v) for v in row) for row in np.round(rot_x(math.pi / 2), 15))

# label -> (link index 0..2, kind, axis in the link frame); the report's beta1..beta8 (§3.6 mode table).
THREE_LINK_MODES: dict[str, tuple[int, str, tuple[float, float, float]]] = {
    "x1": (0, "translation", (1.0, 0.0, 0.0)),
    "y1": (0, "translation", (0.0, 1.0, 0.0)),
    "x2": (1, "rotation", (1.0, 0.0, 0.0)),
    "y2": (1, "translation", (0.0, 1.0, 0.0)),
    "z2": (1, "translation", (0.0, 0.0, 1.0)),
    "x3": (2, "rotation", (1.0, 0.0, 0.0)),
    "y3": (2, "translation", (0.0, 1.0, 0.0)),
    "z3": (2, "translation", (0.0, 0.0, 1.0)),
}
ALL_MODES = tuple(THREE_LINK_MODES)


@dataclass(frozen=True)
class ThreeLinkParams:
    """Parameters of the Fig. 4.3 arm; defaults are the reference's §3.6.4 test-vector values.

    ``lengths`` l1..l3 and ``coms`` r1..r3 (CoM distance from the joint along the link axis), ``masses``
    m1..m4 (m4: the payload, "link 4", with its CoM at the link-3 tip), ``inertias`` the centroidal principal
    moments (Ix, Iy, Iz) of bodies 1..4 in their link frames (the payload in frame 3). ``stiffness`` is one
    value for every spring or a mapping label -> value; ``joint_stiffness`` likewise for the joint springs.
    """

    lengths: tuple[float, float, float] = (0.8, 1.0, 0.8)
    coms: tuple[float, float, float] = (0.4, 0.5, 0.35)
    masses: tuple[float, float, float, float] = (20.0, 10.0, 6.0, 2.0)
    inertias: tuple[tuple[float, float, float], ...] = (
        (1.0, 1.0, 0.5), (0.05, 0.9, 0.9), (0.03, 0.35, 0.35), (0.01, 0.02, 0.025))
    stiffness: float | Mapping[str, float] = 1.0e5
    joint_stiffness: float | Sequence[float] = 1.0e5
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)

    def spring_k(self, label: str) -> float:
        if isinstance(self.stiffness, Mapping):
            return float(self.stiffness[label])
        return float(self.stiffness)

    def joint_k(self, j: int) -> float:
        if np.ndim(self.joint_stiffness):
            return float(self.joint_stiffness[j])
        return float(self.joint_stiffness)


def _params(params, cls):
    if params is None:
        return cls()
    if isinstance(params, cls):
        return params
    if isinstance(params, Mapping):
        return replace(cls(), **params)
    raise DescriptionError(f"params must be a {cls.__name__} or a mapping of its fields, got {type(params).__name__}")


def three_link(modes: Iterable[str] = ALL_MODES, params: ThreeLinkParams | Mapping | None = None,
               order: str = "table", joint_springs: bool = False, name: str | None = None) -> RobotDescription:
    """The 3-link arm of Fig. 4.3 (reconstructed, reference §3.6) with a chosen subset of the 8 lumped modes.

    ``modes`` lists labels among x1, y1, x2, y2, z2, x3, y3, z3 (translations x1, y1 of the link-1 tip along
    x1, y1; twist x2 about the link-2 axis, translations y2, z2 at the link-2 tip; likewise x3, y3, z3 at the
    link-3 tip, where the payload sits). The springs are named by their labels, which become the model's
    coordinate labels.

    ``order="table"``: within each tip the pseudo-joints follow the table order (x, y, z: the twist first on
    links 2 and 3), so beta numbering is the report's beta1..beta8 restricted to ``modes``. ``order=
    "translations_first"``: translations along the untwisted axes, then the twist (the report's Fig. 3.4
    chain); beta then lists y2, z2 before x2. Both agree at beta = 0. ``joint_springs`` adds a torsional
    spring on each joint (they come first in beta and are always accessible, §3.7).
    """
    p = _params(params, ThreeLinkParams)
    modes = tuple(modes)
    unknown = [m for m in modes if m not in THREE_LINK_MODES]
    if unknown:
        raise DescriptionError(f"three_link: unknown mode label(s) {unknown}; known: {list(THREE_LINK_MODES)}")
    if len(set(modes)) != len(modes):
        raise DescriptionError(f"three_link: repeated mode label in {modes}")
    if order not in ("table", "translations_first"):
        raise DescriptionError(f"three_link: order must be 'table' or 'translations_first', got {order!r}")
    l1, l2, l3 = p.lengths
    r1, r2, r3 = p.coms
    m1, m2, m3, m4 = p.masses
    I1, I2, I3, I4 = p.inertias
    tips = [(0.0, 0.0, l1), (l2, 0.0, 0.0), (l3, 0.0, 0.0)]

    def springs_of(j: int) -> tuple[Spring, ...]:
        chosen = [m for m in ALL_MODES if m in modes and THREE_LINK_MODES[m][0] == j]
        if order == "translations_first":
            chosen.sort(key=lambda m: THREE_LINK_MODES[m][1] == "rotation")
        return tuple(Spring(kind=THREE_LINK_MODES[m][1], axis=THREE_LINK_MODES[m][2], stiffness=p.spring_k(m),
                            position=tips[j], name=m) for m in chosen)

    js = (lambda j: p.joint_k(j)) if joint_springs else (lambda j: None)
    links = (
        Link(name="link 1", axis=(0, 0, 1), body=Body(m1, (0.0, 0.0, r1), I1), joint_spring=js(0),
             springs=springs_of(0), tip=tips[0]),
        Link(name="link 2", axis=(0, 0, 1), placement_translation=(0.0, 0.0, l1), placement_rotation=ROT_X_90,
             body=Body(m2, (r2, 0.0, 0.0), I2), joint_spring=js(1), springs=springs_of(1), tip=tips[1]),
        Link(name="link 3", axis=(0, 0, 1), placement_translation=(l2, 0.0, 0.0),
             body=Body(m3, (r3, 0.0, 0.0), I3), joint_spring=js(2), springs=springs_of(2), tip=tips[2]),
    )
    label = "".join(m for m in ALL_MODES if m in modes) or "rigid"
    return RobotDescription(
        name=name or f"ch4-3link-{label}", links=links, payload=Body(m4, (0.0, 0.0, 0.0), I4),
        gravity=p.gravity,
        notes="Report Fig. 4.3 (missing from the OCR), reconstructed per models-ch2-4.md §3.6; payload 'link 4' "
              "with its CoM at the link-3 tip; parameters default to §3.6.4.",
        readings=(("fig4.3_geometry", "reference §3.6 reconstruction"), ("tip_order", order),
                  ("spring_stiffness", "not given by the report; default 1e5")))


def scan_inaccessible(desc: RobotDescription, theta2_deg: Sequence[float], theta3_deg: Sequence[float],
                      theta1_deg: float = 17.0, tol: float = 1e-9) -> dict[str, set[tuple[float, float]]]:
    """Grid scan of the 3-link arm: label -> set of (theta2, theta3) in degrees where the mode is inaccessible."""
    from .analysis import accessibility
    from .dynamics import Dynamics

    dyn = Dynamics(desc)
    labels = dyn.model.coordinate_labels[dyn.nt:]
    out: dict[str, set[tuple[float, float]]] = {lab: set() for lab in labels}
    for t2 in theta2_deg:
        for t3 in theta3_deg:
            res = accessibility(dyn, np.radians([theta1_deg, t2, t3]), tol=tol)
            for lab in res.inaccessible:
                out[lab].add((t2, t3))
    return out


# ------------------------------------------------------------------------------------ two-link arms
def _two_link(l1: float, l2: float, springs: tuple[Spring, ...], payload: Body, gravity, name: str,
              notes: str, readings=(), flexible: FlexibleLink | None = None) -> RobotDescription:
    links = (
        Link(name="link 1", axis=(0, 0, 1), tip=(0.0, 0.0, l1)),
        Link(name="link 2", axis=(0, 0, 1), placement_translation=(0.0, 0.0, l1), placement_rotation=ROT_X_90,
             springs=springs, flexible=flexible, tip=(l2, 0.0, 0.0)),
    )
    return RobotDescription(name=name, links=links, payload=payload, gravity=gravity, notes=notes,
                            readings=tuple(readings))


def two_link_lumped(m: float = 2.0, l2: float = 0.8, Ix: float = 0.02, Iy: float = 0.03, Iz: float = 0.04,
                    K1: float = 1.0e4, K2: float = 1.0e3, l1: float = 0.5,
                    gravity=(0.0, 0.0, -9.81)) -> RobotDescription:
    """Fig. 4.1 (eqs 4.22-4.24): massless links, payload m with inertia diag(Ix, Iy, Iz) in link-2 axes.

    beta1 ("z2"): tip translation along Z2 (parallel to joint axis 2); beta2 ("x2"): tip twist about X2.
    I* is singular at theta2 = 90 deg (no actuator inertia; reference §3.4 [D]); D is defined everywhere.
    """
    tip = (l2, 0.0, 0.0)
    springs = (Spring("translation", (0, 0, 1), K1, tip, name="z2"),
               Spring("rotation", (1, 0, 0), K2, tip, name="x2"))
    return _two_link(l1, l2, springs, Body(m, (0, 0, 0), (Ix, Iy, Iz)), gravity, "ch4-fig4.1",
                     "Report Fig. 4.1 (missing from the OCR), geometry per models-ch2-4.md §3.4(a).",
                     (("fig4.1_geometry", "reference §3.4(a)"),))


def two_link_distributed(m: float = 1.5, L2: float = 1.0, M: float = 0.5, EI: float = 500.0,
                         shapes: str = "report", n_modes: int = 2, l1: float = 0.5,
                         gravity=(0.0, 0.0, -9.81)) -> RobotDescription:
    """Fig. 4.2: link 2 a uniform clamped beam (mass m, length L2) with a point payload M at its tip.

    Only the lateral deflection along Z2 is modelled (bending "z"), with the report's shapes s^2 and
    s^2 - 1.2 s^3 by default; rotary inertia neglected (as the report, line 1372).
    """
    flex = FlexibleLink(length=L2, mass_per_length=m / L2, EI=EI, n_modes=n_modes, bending=("z",), shapes=shapes)
    return _two_link(l1, L2, (), Body(M, (0, 0, 0), (0, 0, 0)), gravity, "ch4-fig4.2",
                     "Report Fig. 4.2 (missing from the OCR), geometry per models-ch2-4.md §3.4(b).",
                     (("fig4.2_geometry", "reference §3.4(b)"), ("mode_shapes", shapes)), flexible=flex)


def example1(m1: float = 1.0, I1: float = 0.1, r: float = 0.25, l: float = 0.5, m2: float = 0.5,
             I2: float = 0.01, K: float = 100.0) -> RobotDescription:
    """Example 1 (Fig. 4.4a, eqs 4.49-4.52): one link about Z, one tip spring along the joint axis, no gravity.

    Link 1: mass m1, moment I1 about its CoM (about the joint-axis direction), CoM at r along the link; tip
    payload m2, I2 at distance l. Equations a theta_dd = u, m2 beta_dd + K beta = 0 with
    a = I1 + I2 + m1 r^2 + m2 l^2: the mode is decoupled, so C = 0 everywhere.
    """
    tip = (l, 0.0, 0.0)
    link = Link(name="link 1", axis=(0, 0, 1), body=Body(m1, (r, 0.0, 0.0), (0.0, 0.0, I1)),
                springs=(Spring("translation", (0, 0, 1), K, tip, name="z1"),), tip=tip)
    return RobotDescription(
        name="ch4-example1", links=(link,), payload=Body(m2, (0, 0, 0), (0.0, 0.0, I2)), gravity=(0.0, 0.0, 0.0),
        notes="Report Example 1 (Fig. 4.4a): spring parallel to Z1, i.e. along the joint axis (A35); no gravity.",
        readings=(("example1_spring", "along the joint axis (A35)"), ("gravity", "absent")))


def example2(m3: float = 2.0, l2: float = 0.8, I3: float = 0.3, K: float = 100.0, g: float = 9.81,
             l1: float = 0.5, payload_inertia_yz: tuple[float, float] = (0.0, 0.0)) -> RobotDescription:
    """Example 2 (Fig. 4.4b, eqs 4.53-4.59): the Fig. 4.1 geometry, massless links, one tip spring along Z2.

    The payload has mass m3 and inertia I3 about X2 only (the report's case; defaults are the reference's
    rank-table values m3 = 2, l2 = 0.8, I3 = 0.3, K = 100, g = 9.81). I* is then singular at theta2 = 0,
    beta = 0; ``payload_inertia_yz`` = (Iy, Iz) > 0 makes it regular there. q = [theta1, theta2, beta].
    """
    Iy, Iz = payload_inertia_yz
    tip = (l2, 0.0, 0.0)
    springs = (Spring("translation", (0, 0, 1), K, tip, name="z2"),)
    return _two_link(l1, l2, springs, Body(m3, (0, 0, 0), (I3, Iy, Iz)), (0.0, 0.0, -g), "ch4-example2",
                     "Report Example 2 (Fig. 4.4b): geometry of Fig. 4.1, payload inertia about X2 only.",
                     (("payload_inertia_yz", f"{Iy}, {Iz}"),))
