"""Preset robots of the sources, with every ambiguity a named option (design §3.1).

Presets (the names are part of the interface):

* ``t3776-case1``, ``t3776-case2``, ``t3776-case3``: the Cincinnati Milacron T3-776 of the report's Ch. 5
  (Tables 5.1-5.3; stiffnesses of Sec. 5.9.1-5.9.3; reference ``controllers-ch5.md`` §10-11, §14);
* ``ch6-6link``, ``ch6-3link``: the Ch. 6 adaptive-control arms (Tables 6.7-6.9, 6.11; the 3-link is the
  reconstruction of ``adaptive-ch6.md`` §4.2), three translational link springs of 4e6 N/m, no joint springs;
* ``twolink-rigid``, ``twolink-flexible``: Mishra's planar two-link arm (paper Table 1, eq 1a;
  ``ced-modal-2link.md`` §1 and §6).

``preset(name, **options)`` builds a :class:`~plant.description.RobotDescription`; ``preset_options(name)``
lists each option with its default and its allowed values; ``preset_notes(name, **options)`` prints the
readings chosen, one per line, with the alternative; ``initial_configuration(name, ...)`` gives the start
pose q0 the sources use. A description records its options in ``readings`` and a prose summary in ``notes``.

T3-776 conventions (controllers-ch5.md A1-A2, adaptive-ch6.md §9 C2), used by all five report presets:

* frame j is fixed to link j, z_j along joint j, origin at joint j; the link frame rotates about its local
  z by theta_j (theta_j + beta_j with a joint spring);
* frame j+1 is reached from frame j by translating along link j's length vector (Table 5.1, in frame j),
  then rotating about the twist axis by link j+1's offset angle. Twist option ``"A"`` (recommended):
  Rot(X) for links 2, 5, 6 and Rot(Y, 90 deg) for link 4; ``"B"``: Rot(X) for every link (DH-like);
* centre-of-mass vectors are in frame j from its origin (``com_origin="proximal"``) or from the distal
  joint (``"distal"``); inertias are principal and centroidal in frame j (products of inertia 0);
* the payload sits at the gripper point o_7 (link 6's distal end) plus its CoM vector, in link-6 axes;
* gravity is (0, 0, -g), z_1 vertical.

Mass-model reproduction of the paper's eq 1a (two-link arm): the link masses m1, m2 are point masses at
the link ends, the hub mass mh2 a point mass at joint 2, the payload Mp a point mass at the tip, and the
hub inertias Ih1, Ih2 enter only the diagonal of M (Ih2 is absent from M11 and M12 in eq 1a), i.e. they
are rotor ("armature") inertias of the joints. The description has no motor-free armature field, so the
preset carries them as the rotor inertia of ideal direct-drive motors (K_t = R = N = 1, K_v = D_m = 0:
voltage = joint torque in N m, no damping). ``hub_inertia="body"`` is the alternative where each hub is a
rigid body turning with its link (Ih2 then also enters M11 and M12).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any, Callable, Mapping

import numpy as np

from .description import Body, FlexibleLink, Link, RobotDescription, Spring, rot_x, rot_y
from .errors import DescriptionError
from .motors import DCMotor

__all__ = [
    "PRESETS", "Option", "Preset", "preset", "list_presets", "preset_notes", "preset_options",
    "initial_configuration", "T3776_KINEMATICS", "T3776_INERTIA", "T3776_ACTUATORS",
    "CH6_PAYLOAD_TRUE", "TWOLINK", "T3776_THETA0", "T3776_THETA_R0", "T3776_JOINT_STIFFNESS",
    "T3776_LINK_STIFFNESS", "CH6_LINK_STIFFNESS", "payload_from_table", "combine_bodies",
]


# ------------------------------------------------------------------------------------------ source data
#: Table 5.1 / 6.7: link length vector (m), centre of mass (m), offset angle (deg), per link 1..6.
T3776_KINEMATICS = (
    ((0.0, 0.0, 0.8128), (0.0, 0.0, -0.4318), 0.0),
    ((1.1776, 0.0, 0.0), (0.508, -0.0254, 0.0), 90.0),
    ((0.0, 0.0, 0.0), (0.1016, -0.1778, 0.0), 0.0),
    ((0.0, 0.0, 1.397), (0.0, 0.0, -0.508), 90.0),
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), -60.0),
    ((0.0, 0.0, 0.1524), (0.0, 0.0, -0.1016), 60.0),
)
#: Table 5.1 payload row: CoM from the gripper point (m).
T3776_PAYLOAD_COM = (0.0, 0.0, 0.0254)
#: Table 5.2 / 6.8: mass (kg), principal moments (Ixx, Iyy, Izz) (kg m^2).
T3776_INERTIA = (
    (317.5, (0.0, 0.0, 29.3)),
    (680.4, (5.9, 52.7, 43.9)),
    (453.6, (49.7, 7.61, 49.7)),
    (68.0, (0.59, 0.59, 0.35)),
    (36.3, (0.23, 0.23, 0.06)),
    (27.2, (0.12, 0.12, 0.06)),
)
T3776_PAYLOAD_INERTIA = (0.06, 0.06, 0.06)
#: The report's own inertia tables are no rigid bodies' (adaptive-ch6.md §9 D3): link 1's (0, 0, 29.3) has
#: Izz > Ixx + Iyy = 0, link 2's (5.9, 52.7, 43.9) has Iyy > Ixx + Izz, and the Table 6.11 payload has
#: principal moments (20, 2.3, 2.3) about its CoM. The dynamics stay well posed (M remains positive
#: definite), so the T3-776 and Ch. 6 presets reproduce the tables and waive the triangle-inequality check.
SOURCE_INERTIA_NONPHYSICAL = True
#: Table 5.3 / 6.9 rows as printed: rotor inertia (kg m^2), damping (N m s/rad), resistance (ohm),
#: the row labelled "Torque Constant", gear ratio, the row labelled "Back emf Const.".
T3776_ACTUATORS = {
    "inertia": (4.2e-3, 2.1e-3, 2.1e-3, 1.3e-3, 1.3e-3, 0.8e-3),
    "damping": (0.4, 0.4, 0.3, 0.4, 0.3, 0.3),
    "resistance": (0.8,) * 6,
    "row_torque_constant": (20.0, 20.0, 14.0, 11.0, 8.0, 8.0),
    "gear_ratio": (100.0, 100.0, 100.0, 80.0, 30.0, 10.0),
    "row_back_emf": (0.5, 0.5, 0.4, 0.3, 0.3, 0.2),
}
T3776_JOINT_STIFFNESS = (452000.0, 339000.0, 226000.0, 8500.0, 8500.0, 8500.0)  # N m/rad (Sec. 5.9.1)
T3776_LINK_STIFFNESS = 3.5e6  # N/m (Sec. 5.9.2)
CH6_LINK_STIFFNESS = 4.0e6  # N/m (line 4213)
#: Table 6.11 true payload: a = [m, m r_x, m r_y, m r_z, I_pxx, I_pxy, I_pxz, I_pyy, I_pyz, I_pzz],
#: inertia about the gripper point p (tensor entries, I_p = I_c + m((r.r) I - r r'); adaptive-ch6.md §1.1).
CH6_PAYLOAD_TRUE = (90.0, 9.0, 9.0, 9.0, 10.0, 5.0, 5.0, 10.0, 5.0, 10.0)

# Table 5.4 (T3-776) and Tables 6.10 / 6.6 (Ch. 6): initial references and initial actual angles, deg.
T3776_THETA_R0 = (0.0, 35.0, -55.0, 0.0, 0.0, 0.0)
T3776_THETA0 = (-10.0, 30.0, -45.0, -5.0, -5.0, -5.0)
CH6_6_THETA_R0, CH6_6_THETA0 = (0.0,) * 6, (10.0,) * 6
CH6_3_THETA_R0, CH6_3_THETA0 = (0.0,) * 3, (6.0,) * 3
# Paper eq 28: both joints start at 30 deg (no initial error is stated).
TWOLINK_THETA0 = (30.0, 30.0)

# Paper Table 1.
TWOLINK = dict(L1=0.5, L2=0.5, m1=0.0312, m2=0.0312, Ih1=8e-5, Ih2=8e-5, Mp=0.2)


# ------------------------------------------------------------------------------------------- helpers
def payload_from_table(a: tuple[float, ...] | np.ndarray) -> Body:
    """Body (CoM and centroidal inertia) from the 10 parameters a = [m, m r, I_p] of eq 6.14.

    The table's inertia is about the gripper point p; our Body needs it about the CoM, by the parallel-axis
    theorem I_c = I_p - m((r.r) I - r r'). For Table 6.11: r = (0.1, 0.1, 0.1) m and
    I_c = [[8.2, 5.9, 5.9], [5.9, 8.2, 5.9], [5.9, 5.9, 8.2]] kg m^2 (eigenvalues 20, 2.3, 2.3: PSD but not
    a physical rigid body, adaptive-ch6.md §9 D3; a description holding it must set
    ``allow_nonphysical_inertia``, as the Ch. 6 presets do).
    """
    a = np.asarray(a, dtype=float)
    m = a[0]
    r = a[1:4] / m
    xx, xy, xz, yy, yz, zz = a[4:10]
    Ip = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    Ic = Ip - m * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return Body(mass=float(m), com=tuple(float(x) for x in r), inertia=tuple(tuple(float(x) for x in row) for row in Ic))


def combine_bodies(parts: list[tuple[float, np.ndarray, np.ndarray]]) -> Body:
    """One rigid body from (mass, com, centroidal inertia) parts in a common frame (parallel-axis theorem)."""
    m = sum(p[0] for p in parts)
    c = sum(p[0] * np.asarray(p[1], dtype=float) for p in parts) / m
    inertia = np.zeros((3, 3))
    for mi, ci, Ii in parts:
        d = np.asarray(ci, dtype=float) - c
        inertia += np.asarray(Ii, dtype=float) + mi * (float(d @ d) * np.eye(3) - np.outer(d, d))
    return Body(mass=float(m), com=tuple(float(x) for x in c), inertia=tuple(tuple(float(x) for x in r) for r in inertia))


def _diag(v) -> tuple:
    return tuple(tuple(float(v[i]) if i == j else 0.0 for j in range(3)) for i in range(3))


def _t(v) -> tuple[float, float, float]:
    return tuple(float(x) for x in np.asarray(v, dtype=float))


def _twist(convention: str, link_index: int, offset_deg: float) -> np.ndarray:
    """Twist rotation of link ``link_index`` (0-based) relative to its parent (controllers-ch5.md A1)."""
    a = math.radians(offset_deg)
    if offset_deg == 0.0:
        return np.eye(3)
    if convention == "A" and link_index == 3:  # link 4: Rot(Y, 90 deg)
        return rot_y(a)
    return rot_x(a)


# -------------------------------------------------------------------------------------------- options
@dataclass(frozen=True)
class Option:
    """One named reading: default, allowed values (a tuple of choices, or a kind for numbers), meaning.

    ``kind`` is ``"choice"`` (value must be in ``choices``), ``"positive"``, ``"nonneg"``, ``"int"``
    (integer >= 1), ``"bool"`` or ``"positive_or_none"``. ``alternatives`` says, per choice, what the
    reading means (for ``preset_notes``).
    """

    default: Any
    kind: str
    description: str
    choices: tuple = ()
    meanings: Mapping[Any, str] = field(default_factory=dict)

    def allowed(self) -> str:
        if self.kind == "choice":
            return "one of " + ", ".join(repr(c) for c in self.choices)
        return {
            "positive": "a number > 0",
            "nonneg": "a number >= 0",
            "int": "an integer >= 1",
            "bool": "True or False",
            "positive_or_none": "a number > 0, or None",
        }[self.kind]

    def check(self, where: str, value: Any) -> Any:
        bad = DescriptionError(f"{where} must be {self.allowed()}, got {value!r}")
        if self.kind == "choice":
            if value not in self.choices:
                raise bad
            return value
        if self.kind == "bool":
            if not isinstance(value, (bool, np.bool_)):
                raise bad
            return bool(value)
        if self.kind == "int":
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise bad
            return int(value)
        if self.kind == "positive_or_none" and value is None:
            return None
        if isinstance(value, bool):
            raise bad
        try:
            x = float(value)
        except (TypeError, ValueError):
            raise bad from None
        if not math.isfinite(x) or (x <= 0 if self.kind in ("positive", "positive_or_none") else x < 0):
            raise bad
        return x


@dataclass(frozen=True)
class Preset:
    name: str
    summary: str
    options: Mapping[str, Option]
    build: Callable[[dict], RobotDescription]
    notes: Callable[[dict], list[str]]
    theta0_deg: tuple[float, ...]
    theta_r0_deg: tuple[float, ...]


# --- option sets shared by the report presets
def _report_options(*, payload_default: float | None, spring_placement: bool, ch6: bool) -> dict[str, Option]:
    ref = "controllers-ch5.md A1, adaptive-ch6.md C2" if ch6 else "controllers-ch5.md A1"
    opts = {
        "twist_convention": Option(
            "A", "choice", f"axis of the Table 5.1/6.7 offset-angle twists ({ref})", ("A", "B"),
            {"A": "Rot(X) twist for links 2, 5, 6 and Rot(Y, 90 deg) for link 4 (forearm continues the "
                  "upper arm at theta3 = 0)",
             "B": "Rot(X) twist for every link (DH-like; forearm along -y3, implausible T3-776 posture)"}),
        "com_origin": Option(
            "proximal", "choice", "origin of the Table 5.1 centre-of-mass vectors (controllers-ch5.md A2)",
            ("proximal", "distal"),
            {"proximal": "CoM vectors measured from the proximal joint (frame j origin)",
             "distal": "CoM vectors measured from the distal joint o_{j+1}"}),
        "upper_arm_length": Option(
            1.1776, "positive", "link-2 (upper arm) length in m; 1.1776 printed, 1.1176 = 44 in "
            "(controllers-ch5.md A3, adaptive-ch6.md C3)", (),
            {1.1776: "1.1776 m as printed in Tables 5.1/6.7", 1.1176: "1.1176 m = 44 in (suspected typo fix)"}),
        "actuator_reading": Option(
            "A", "choice", "which Table 5.3/6.9 row is K_t (controllers-ch5.md A4, adaptive-ch6.md B1)",
            ("A", "B"),
            {"A": "K_t = 20, 20, 14, 11, 8, 8 N m/A and K_v = 0.5, 0.5, 0.4, 0.3, 0.3, 0.2 V s/rad "
                  "(unit labels swapped, row names right)",
             "B": "K_t = 0.5, ..., 0.2 N m/A and K_v = 20, ..., 8 V s/rad (row names swapped, units right)"}),
        "rotor_inertia": Option(
            True, "bool", "add the reflected rotor inertia N^2 J_m to Lambda1 (eq 3.58)", (),
            {True: "reflected rotor inertia N^2 J_m on theta (eq 3.58)", False: "no rotor inertia"}),
        "shaft_stiffness": Option(
            0.0, "nonneg", "motor shaft stiffness S (N m/rad, motor side, every motor); not given "
            "(controllers-ch5.md A5)", (), {0.0: "S = 0, K_c = 0 (not given by the report)"}),
        "inductance": Option(
            0.0, "nonneg", "armature inductance L (H, every motor); the report neglects it", (),
            {0.0: "L = 0, the report's reduced motor model (3.54)"}),
        "voltage_limit": Option(
            None, "positive_or_none", "symmetric armature voltage limit (V); Case 1b uses 50", (),
            {None: "no voltage limit"}),
        "gravity": Option(9.81, "nonneg", "gravitational acceleration g (m/s^2) along -z of the base", (),
                          {9.81: "g = 9.81 m/s^2 along -z_1 (value not stated by the report)"}),
    }
    if spring_placement:
        opts["forearm_springs_at"] = Option(
            "link3", "choice", "frame carrying the forearm link springs (controllers-ch5.md A6, adaptive-ch6.md C1)",
            ("link3", "link4"),
            {"link3": "forearm springs fixed in link 3 (elbow frame), not rotating with theta4; links 4-6 "
                      "and the payload move with them",
             "link4": "forearm springs at the wrist end of link 4, rotating with theta4; only links 5, 6 and "
                      "the payload move with them (puts gravity on the out-of-plane spring when theta4 != 0)"})
    if payload_default is not None:
        opts["payload_mass"] = Option(
            payload_default, "nonneg", "payload mass (kg); Table 5.2 plant value 91, controller model 68, "
            "large-error run 227 (Sec. 5.9)", (), {payload_default: f"payload {payload_default:g} kg (plant)"})
    return opts


def _check_options(p: Preset, given: Mapping[str, Any]) -> dict:
    unknown = sorted(set(given) - set(p.options))
    if unknown:
        raise DescriptionError(
            f"preset {p.name!r}: unknown option(s) {unknown}; valid options: {sorted(p.options)}")
    out = {}
    for key, opt in p.options.items():
        out[key] = opt.check(f"preset {p.name!r} option {key!r}", given.get(key, opt.default))
    return out


def _reading_lines(p: Preset, o: dict) -> list[str]:
    lines = []
    for key, opt in p.options.items():
        value = o[key]
        meaning = opt.meanings.get(value)
        if meaning is None:
            meaning = f"{value!r} (user value)"
        alts = [f"{c!r}: {opt.meanings[c]}" for c in opt.meanings if c != value] if opt.meanings else []
        if opt.kind != "choice" and not alts:
            alts = [f"default {opt.default!r}" if value != opt.default else f"any value {opt.allowed()}"]
        elif opt.kind not in ("choice", "bool"):
            alts.append(f"any value {opt.allowed()}")
        lines.append(f"{key} = {value!r}: {meaning} (alternative: {'; '.join(alts)})")
    return lines


# ------------------------------------------------------------------------------------ T3-776 geometry
def _motors(o: dict, n: int) -> list[DCMotor]:
    a = T3776_ACTUATORS
    kt_row, kv_row = (a["row_torque_constant"], a["row_back_emf"])
    if o["actuator_reading"] == "B":
        kt_row, kv_row = kv_row, kt_row
    return [DCMotor(inertia=a["inertia"][j], damping=a["damping"][j], resistance=a["resistance"][j],
                    torque_constant=kt_row[j], back_emf_constant=kv_row[j], gear_ratio=a["gear_ratio"][j],
                    inductance=o["inductance"], shaft_stiffness=o["shaft_stiffness"],
                    voltage_limit=o["voltage_limit"], name=f"motor {j + 1}") for j in range(n)]


def _t3776_tables(o: dict):
    """Per link: (length vector, CoM in frame j, twist rotation R_j0 of frame j in frame j-1)."""
    kin = [list(k) for k in T3776_KINEMATICS]
    kin[1][0] = (float(o["upper_arm_length"]), 0.0, 0.0)
    out = []
    for j, (length, com, offset) in enumerate(kin):
        length = np.asarray(length, dtype=float)
        com = np.asarray(com, dtype=float)
        if o["com_origin"] == "distal":
            com = length + com
        out.append((length, com, _twist(o["twist_convention"], j, offset)))
    return out


def _forearm_axes(o: dict, tables) -> dict[str, np.ndarray]:
    """Forearm direction, in-plane normal and elbow axis, in link-3 and link-4 frames (at theta4 = 0)."""
    Tw4 = tables[3][2]
    f3 = Tw4 @ np.array([0.0, 0.0, 1.0])  # link-4 length vector (0, 0, 1.397) along z4
    e3 = np.array([0.0, 0.0, 1.0])  # elbow axis z3 (= z2: link 3 has no twist)
    n3 = np.cross(e3, f3)  # in the vertical plane of motion, perpendicular to the forearm
    return {"f3": f3, "n3": n3, "e3": e3, "f4": Tw4.T @ f3, "n4": Tw4.T @ n3, "e4": Tw4.T @ e3}


def _link_spring(name: str, axis, k: float, position) -> Spring:
    return Spring(kind="translation", axis=_t(axis), stiffness=k, position=_t(position), name=name)


def _t3776_links(o: dict, *, joint_springs: tuple[float | None, ...], link_springs: float | None,
                 upper_spring_pair: bool) -> tuple[list[Link], np.ndarray]:
    """The six T3-776 links with the chosen compliance. ``link_springs`` is the stiffness of the link springs
    (None: none); ``upper_spring_pair``: two upper-arm springs (Ch. 5: in-plane and along the elbow axis)
    or one (Ch. 6: in-plane only)."""
    tables = _t3776_tables(o)
    motors = _motors(o, 6)
    ax = _forearm_axes(o, tables)
    L2 = tables[1][0]
    L4 = tables[3][0]
    springs: list[tuple[Spring, ...]] = [()] * 6
    if link_springs is not None:
        upper = [_link_spring("upper arm in-plane", (0, 1, 0), link_springs, L2)]
        if upper_spring_pair:
            upper.append(_link_spring("upper arm along elbow axis", (0, 0, 1), link_springs, L2))
        springs[1] = tuple(upper)
        if o["forearm_springs_at"] == "link3":
            wrist3 = ax["f3"] * float(np.linalg.norm(L4))
            springs[2] = (_link_spring("forearm in-plane", ax["n3"], link_springs, wrist3),
                          _link_spring("forearm along elbow axis", ax["e3"], link_springs, wrist3))
        else:
            springs[3] = (_link_spring("forearm in-plane", ax["n4"], link_springs, L4),
                          _link_spring("forearm along elbow axis", ax["e4"], link_springs, L4))
    links = []
    for j in range(6):
        length, com, Rtw = tables[j]
        parent_length = tables[j - 1][0] if j else np.zeros(3)
        mass, moments = T3776_INERTIA[j]
        links.append(Link(
            name=f"link {j + 1}", joint_type="R", axis=(0.0, 0.0, 1.0),
            placement_translation=_t(parent_length), placement_rotation=tuple(map(_t, Rtw)),
            body=Body(mass=mass, com=_t(com), inertia=_diag(moments)),
            joint_spring=joint_springs[j], springs=springs[j], actuator=motors[j], tip=_t(length)))
    return links, ax


def _t3776_common_notes(o: dict) -> list[str]:
    return [
        "Frame j rotates about its local z by theta_j; frame j+1 = translate along link j's length vector "
        "(in frame j), then the offset-angle twist of link j+1 (controllers-ch5.md A1).",
        "Link inertias are principal and centroidal in the link frame, products of inertia 0 (Table 5.2 gives "
        "principal moments only).",
        "Initial pose q0: theta = theta0 of the source's trajectory table, beta = 0 (springs undeflected, the "
        "'sudden release'; alternative: static equilibrium, eq 4.5).",
    ]


# ------------------------------------------------------------------------------------------ Ch. 5
_CASES = {
    "t3776-case1": ("Case 1: six compliant joints (n_theta 6, n_beta 6)",
                    T3776_JOINT_STIFFNESS, False),
    "t3776-case2": ("Case 2: joints 1-3 compliant plus upper-arm and forearm lateral springs (6/7)",
                    T3776_JOINT_STIFFNESS[:3] + (None,) * 3, True),
    "t3776-case3": ("Case 3: wrist joints 4-6 compliant plus upper-arm and forearm lateral springs (6/7)",
                    (None,) * 3 + T3776_JOINT_STIFFNESS[3:], True),
}


def _build_case(name: str):
    summary, joint_k, link_springs = _CASES[name]

    def build(o: dict) -> RobotDescription:
        geo = o if link_springs else dict(o, forearm_springs_at="link3")
        links, _ = _t3776_links(geo, joint_springs=joint_k, link_springs=T3776_LINK_STIFFNESS if link_springs else None,
                                upper_spring_pair=True)
        payload = Body(mass=o["payload_mass"], com=T3776_PAYLOAD_COM, inertia=_diag(T3776_PAYLOAD_INERTIA))
        return RobotDescription(
            name=name, links=tuple(links), payload=payload, gravity=(0.0, 0.0, -o["gravity"]),
            rotor_inertia=o["rotor_inertia"], notes=_prose(PRESETS[name], o), readings=tuple(o.items()),
            allow_nonphysical_inertia=SOURCE_INERTIA_NONPHYSICAL)  # Table 5.2 links 1-2 (adaptive-ch6.md §9 D3)

    def notes(o: dict) -> list[str]:
        lines = _t3776_common_notes(o)
        k = ", ".join(f"{x:g}" if x else "rigid" for x in joint_k)
        lines.append(f"Joint springs (N m/rad, joints 1-6): {k} (Sec. 5.9); no structural damping.")
        if link_springs:
            lines.append(
                "Link springs 3.5e6 N/m, translational, forces only (moments pass rigidly): beta4 upper arm "
                "in-plane (y2, perpendicular to the upper arm in the vertical plane), beta5 upper arm along the "
                "elbow axis (z2), both at the elbow point; beta6 forearm in-plane, beta7 forearm along the "
                "elbow axis, at the wrist end 1.397 m along the forearm (A6). beta order: joint deflections "
                "first, then beta4, beta5, beta6, beta7.")
            lines.append("Spring signs are not defined by the report (A16): positive along +y2/+z2 and "
                         "z3 x forearm / +z3.")
        lines.append("Payload: Table 5.2 (0.06, 0.06, 0.06) kg m^2 taken as centroidal in link-6 axes, CoM "
                     "(0, 0, 0.0254) m from the gripper point o_7 (alternative: inertia about the gripper "
                     "point; the difference is m*0.0254^2 = 0.06 kg m^2 on Ixx, Iyy).")
        return lines

    opts = _report_options(payload_default=91.0, spring_placement=link_springs, ch6=False)
    return Preset(name, "T3-776 " + summary, opts, build, notes, T3776_THETA0, T3776_THETA_R0)


# ------------------------------------------------------------------------------------------ Ch. 6
def _ch6_payload(o: dict) -> Body | None:
    return payload_from_table(CH6_PAYLOAD_TRUE) if o["payload"] == "table6.11" else None


def _ch6_payload_option() -> Option:
    return Option("table6.11", "choice", "true payload of Tables 6.11/6.12", ("table6.11", "none"),
                  {"table6.11": "Table 6.11 true payload: m = 90 kg, CoM r = m r / m = (0.1, 0.1, 0.1) m from "
                                "the gripper point, I_p = [10 5 5; 5 10 5; 5 5 10] kg m^2 about the gripper "
                                "point converted to the centroidal [8.2 5.9 5.9; 5.9 8.2 5.9; 5.9 5.9 8.2] "
                                "(parallel-axis theorem)",
                   "none": "no payload (the known part of the adaptive controller's model)"})


def _build_ch6_6link(o: dict) -> RobotDescription:
    links, _ = _t3776_links(o, joint_springs=(None,) * 6, link_springs=CH6_LINK_STIFFNESS,
                            upper_spring_pair=False)
    return RobotDescription(
        name="ch6-6link", links=tuple(links), payload=_ch6_payload(o), gravity=(0.0, 0.0, -o["gravity"]),
        rotor_inertia=o["rotor_inertia"], notes=_prose(PRESETS["ch6-6link"], o), readings=tuple(o.items()),
        allow_nonphysical_inertia=SOURCE_INERTIA_NONPHYSICAL)  # Table 6.8 links 1-2, the Table 6.11 payload (D3)


def _ch6_notes_common() -> list[str]:
    return [
        "Link springs 4e6 N/m, translational (line 4213): beta1 upper arm in-plane (y2) at the elbow point; "
        "beta2 forearm in-plane (z3 x forearm), beta3 forearm along the elbow axis (z3) (adaptive-ch6.md C1: "
        "beta1, beta2 carry gravity, beta3 not). No joint springs, no structural damping.",
        "Payload frame: origin at the gripper point (distal end of the last link), axes parallel to the last "
        "link's frame (adaptive-ch6.md C4); Table 6.11 inertia read as tensor entries about p (I_pxy = "
        "I_xy - m r_x r_y, §1.1), column 7 'I_pzz' read as I_pxz (D1).",
    ]


def _ch6_6link_notes(o: dict) -> list[str]:
    return _t3776_common_notes(o)[:2] + _ch6_notes_common() + [
        "Initial pose q0: theta0 = 10 deg every joint (Table 6.10), beta = 0 (released undeflected; "
        "alternative: static equilibrium).",
        "Twist default 'A' as for Ch. 5 (adaptive-ch6.md C2 proposes Rot(X) for every twist, i.e. 'B').",
    ]


def _ch6_3link_links(o: dict) -> list[Link]:
    tables = _t3776_tables(o)
    motors = _motors(o, 3)
    ax = _forearm_axes(o, tables)
    L4 = tables[3][0]
    forearm = ax["f3"] * float(np.linalg.norm(L4))  # link 3 length vector, in frame 3
    Tw4 = tables[3][2]
    m3, mom3 = T3776_INERTIA[2]
    m4, mom4 = T3776_INERTIA[3]
    parts = [(m3, tables[2][1], np.diag(mom3))]
    if o["link3_body"] == "elbow+forearm":
        # Row 4 (the forearm) locked to link 3 with theta4 = 0: CoM and inertia rotated into frame 3.
        parts.append((m4, Tw4 @ tables[3][1], Tw4 @ np.diag(mom4) @ Tw4.T))
    body3 = combine_bodies(parts)
    k = CH6_LINK_STIFFNESS
    springs = [(),
               (_link_spring("upper arm in-plane", (0, 1, 0), k, tables[1][0]),),
               (_link_spring("forearm in-plane", ax["n3"], k, forearm),
                _link_spring("forearm along elbow axis", ax["e3"], k, forearm))]
    links = []
    for j in range(3):
        length = forearm if j == 2 else tables[j][0]
        parent_length = tables[j - 1][0] if j else np.zeros(3)
        body = body3 if j == 2 else Body(mass=T3776_INERTIA[j][0], com=_t(tables[j][1]),
                                         inertia=_diag(T3776_INERTIA[j][1]))
        links.append(Link(
            name=f"link {j + 1}", axis=(0.0, 0.0, 1.0), placement_translation=_t(parent_length),
            placement_rotation=tuple(map(_t, tables[j][2])), body=body, springs=springs[j],
            actuator=motors[j], tip=_t(length)))
    return links


def _build_ch6_3link(o: dict) -> RobotDescription:
    return RobotDescription(
        name="ch6-3link", links=tuple(_ch6_3link_links(o)), payload=_ch6_payload(o),
        gravity=(0.0, 0.0, -o["gravity"]), rotor_inertia=o["rotor_inertia"],
        notes=_prose(PRESETS["ch6-3link"], o), readings=tuple(o.items()),
        allow_nonphysical_inertia=SOURCE_INERTIA_NONPHYSICAL)  # Table 6.8 links 1-2, the Table 6.11 payload (D3)


def _ch6_3link_notes(o: dict) -> list[str]:
    return [
        "Reconstruction (Tables 6.2-6.5 are lost; adaptive-ch6.md §4.2): the T3-776 without its wrist: links "
        "1-2 and actuators 1-3 of Tables 6.7-6.9; link 3 is the elbow plus the 1.397 m forearm, its length "
        "vector is the forearm (along the link-4 direction of the 6-link at theta4 = 0), the payload at its "
        "distal end.",
        _t3776_common_notes(o)[1],
        "Link springs 4e6 N/m: beta1 upper arm in-plane (y2) at the elbow; beta2 (in-plane, z3 x forearm) and "
        "beta3 (along the elbow axis z3) at the distal end of link 3 (the forearm tip), so only the payload "
        "moves with them (the description cannot put the forearm body after a link's own springs; in "
        "ch6-6link with forearm_springs_at='link3' the forearm body does move with them).",
        "Payload frame: origin at link 3's distal end, axes parallel to link 3's frame (alternative: the "
        "6-link gripper axes at zero wrist angles); Table 6.11 values converted to the centroidal inertia.",
        "Initial pose q0: theta0 = 6 deg every joint (Table 6.6), beta = 0.",
    ]


# -------------------------------------------------------------------------------------------- paper
def _twolink_options(flexible: bool) -> dict[str, Option]:
    opts = {
        "mh2": Option(0.0, "nonneg", "hub mass at joint 2 (kg); not given by the paper", (),
                      {0.0: "mh2 = 0 (not given in Table 1)"}),
        "payload_mass": Option(TWOLINK["Mp"], "nonneg", "payload point mass Mp at the tip (kg), Table 1", (),
                               {TWOLINK["Mp"]: "Mp = 0.2 kg (Table 1)"}),
        "gravity": Option(9.81, "nonneg", "g (m/s^2) along -y of the vertical X-Y plane; not stated", (),
                          {9.81: "g = 9.81 m/s^2 along -Y (not stated by the paper)"}),
        "hub_inertia": Option(
            "armature", "choice", "how the hub inertias Ih1, Ih2 enter the inertia matrix", ("armature", "body"),
            {"armature": "joint (rotor) inertias on the diagonal of M only, exactly eq 1a (Ih2 absent from "
                         "M11, M12); carried as ideal direct-drive motors (K_t = R = N = 1, K_v = D_m = 0)",
             "body": "rigid hubs turning with their links (Ih2 also in M11 and M12); no motors"}),
    }
    if flexible:
        opts.update({
            "EI": Option(1.0, "positive", "flexural rigidity EI of both links (N m^2), paper Sec. V", (),
                         {1.0: "EI = 1 N m^2 (paper Sec. V)"}),
            "n_modes": Option(2, "int", "assumed modes per link (in-plane bending)", (),
                              {2: "2 modes per link"}),
            "shapes": Option("polynomial", "choice", "admissible functions of the assumed modes",
                             FlexibleLink.SHAPES,
                             {"polynomial": "s^2, s^3, ... (clamped at the joint)",
                              "report": "s^2, s^2 - 1.2 s^3 (report's case study, n_modes <= 2)",
                              "beam": "clamped-free Euler-Bernoulli eigenfunctions"}),
            "quadrature_points": Option(8, "int", "Gauss points per link for the distributed mass", (),
                                        {8: "8 Gauss-Legendre points per link"}),
        })
    return opts


def _twolink_motor(inertia: float, j: int) -> DCMotor:
    return DCMotor(inertia=inertia, damping=0.0, resistance=1.0, torque_constant=1.0, back_emf_constant=0.0,
                   gear_ratio=1.0, name=f"hub {j + 1} (ideal direct drive)")


def _build_twolink(flexible: bool):
    name = "twolink-flexible" if flexible else "twolink-rigid"

    def build(o: dict) -> RobotDescription:
        P = TWOLINK
        L1, L2 = P["L1"], P["L2"]
        armature = o["hub_inertia"] == "armature"
        hub1 = (0.0, 0.0, 0.0) if armature else (0.0, 0.0, P["Ih1"])
        hub2 = (0.0, 0.0, 0.0) if armature else (0.0, 0.0, P["Ih2"])
        motors = [_twolink_motor(P["Ih1"], 0), _twolink_motor(P["Ih2"], 1)] if armature else [None, None]
        if not flexible:
            # Eq 1a: m1 and mh2 at the end of link 1, m2 at the end of link 2 (point masses).
            b1 = Body(mass=P["m1"] + o["mh2"], com=(L1, 0.0, 0.0), inertia=_diag(hub1))
            b2 = Body(mass=P["m2"], com=(L2, 0.0, 0.0), inertia=_diag(hub2))
            flex = [None, None]
        else:
            # Distributed link mass m/L; mh2 rides on the deflected tip of link 1 as a point at link 2's origin.
            b1 = Body(mass=0.0, inertia=_diag(hub1))
            b2 = Body(mass=o["mh2"], com=(0.0, 0.0, 0.0), inertia=_diag(hub2))
            flex = [FlexibleLink(length=L, mass_per_length=m / L, EI=o["EI"], n_modes=o["n_modes"],
                                 bending=("y",), shapes=o["shapes"],
                                 quadrature_points=max(o["quadrature_points"], o["n_modes"] + 2))
                    for L, m in ((L1, P["m1"]), (L2, P["m2"]))]
        links = (
            Link(name="link 1", body=b1, flexible=flex[0], actuator=motors[0], tip=(L1, 0.0, 0.0)),
            Link(name="link 2", placement_translation=(L1, 0.0, 0.0), body=b2, flexible=flex[1],
                 actuator=motors[1], tip=(L2, 0.0, 0.0)),
        )
        payload = Body(mass=o["payload_mass"])
        # Table 1 gives each hub's moment about its joint axis only, so a hub body is diag(0, 0, Ih): no
        # rigid body has that (Izz > Ixx + Iyy = 0), but a planar arm only ever uses Izz. The armature
        # reading carries the hubs as rotor inertias and needs no waiver.
        return RobotDescription(name=name, links=links, payload=payload, gravity=(0.0, -o["gravity"], 0.0),
                                rotor_inertia=True, notes=_prose(PRESETS[name], o), readings=tuple(o.items()),
                                allow_nonphysical_inertia=not armature)

    def notes(o: dict) -> list[str]:
        lines = [
            "Planar 2R arm in the vertical X-Y plane, joint axes along z, angles from +X, gravity (0, -g, 0); "
            "Table 1: L1 = L2 = 0.5 m, m1 = m2 = 0.0312 kg, Ih1 = Ih2 = 8e-5 kg m^2, Mp = 0.2 kg.",
        ]
        if not flexible:
            lines.append("Mass model of eq 1a: m1 (+ mh2) a point mass at the end of link 1, m2 a point mass at "
                         "the end of link 2, Mp a point mass at the tip (no 1/3, 1/4 factors of a uniform rod).")
        else:
            lines.append("Assumed-mode links (Euler-Bernoulli, in-plane bending along each link's y axis, "
                         "clamped at the joint): EI, uniform mass per length m/L; the tip masses stay point "
                         "bodies (mh2 at joint 2 on the deflected tip of link 1, Mp at the deflected tip of "
                         "link 2). Unlike eq 1a the link mass is distributed, so the rigid part of M has the "
                         "uniform-rod 1/3 factors (alternative: concentrated end masses, not offered).")
            lines.append("Beta order: link 1 modes, then link 2 modes.")
        lines.append("The plant uses the Coriolis/centrifugal terms of this mass model (Christoffel symbols), "
                     "not the paper's inconsistent eq 1b.")
        lines.append("Initial pose q0: theta = (30, 30) deg (eq 28 at t = 0), beta = 0.")
        return lines

    summary = ("Mishra two-link arm, assumed-mode flexible links with EI = 1 N m^2 (paper Sec. V)" if flexible
               else "Mishra two-link rigid arm, vertical plane, paper Table 1 and eq 1a")
    return Preset(name, summary, _twolink_options(flexible), build, notes, TWOLINK_THETA0, TWOLINK_THETA0)


# ------------------------------------------------------------------------------------------- registry
def _prose(p: Preset, o: dict) -> str:
    return f"{p.summary}.\n" + "\n".join(p.notes(o)) + "\nReadings:\n" + "\n".join(_reading_lines(p, o))


def _ch6_options(three_link: bool) -> dict[str, Option]:
    opts = _report_options(payload_default=None, spring_placement=not three_link, ch6=True)
    opts["payload"] = _ch6_payload_option()
    if three_link:
        opts["link3_body"] = Option(
            "elbow+forearm", "choice", "inertial data of the 3-link arm's link 3 (Tables 6.2-6.5 lost)",
            ("elbow+forearm", "elbow"),
            {"elbow+forearm": "Tables 6.7/6.8 rows 3 and 4 combined into one rigid body (wrist locked, "
                              "theta4 = 0; parallel-axis theorem)",
             "elbow": "Table 6.8 row 3 only"})
    return opts


PRESETS: dict[str, Preset] = {}
for _name in _CASES:
    PRESETS[_name] = _build_case(_name)
PRESETS["ch6-6link"] = Preset(
    "ch6-6link", "Ch. 6 six-link T3-776 with three lumped link springs and the Table 6.11 payload",
    _ch6_options(False), _build_ch6_6link, _ch6_6link_notes, CH6_6_THETA0, CH6_6_THETA_R0)
PRESETS["ch6-3link"] = Preset(
    "ch6-3link", "Ch. 6 three-link arm (T3-776 without the wrist, reconstruction) with three link springs",
    _ch6_options(True), _build_ch6_3link, _ch6_3link_notes, CH6_3_THETA0, CH6_3_THETA_R0)
PRESETS["twolink-rigid"] = _build_twolink(False)
PRESETS["twolink-flexible"] = _build_twolink(True)


def _get(name: str) -> Preset:
    try:
        return PRESETS[name]
    except (KeyError, TypeError):
        raise DescriptionError(f"unknown preset {name!r}; valid presets: {sorted(PRESETS)}") from None


# ---------------------------------------------------------------------------------------- public API
def preset(name: str, **options) -> RobotDescription:
    """Build preset ``name`` with the given readings (unknown name or option: DescriptionError)."""
    p = _get(name)
    return p.build(_check_options(p, options))


def list_presets() -> list[tuple[str, str]]:
    """(name, one-line summary) of every preset."""
    return [(name, p.summary) for name, p in PRESETS.items()]


def preset_options(name: str) -> dict[str, tuple[Any, str]]:
    """option -> (default, allowed values and meaning)."""
    p = _get(name)
    return {key: (opt.default, f"{opt.allowed()}; {opt.description}") for key, opt in p.options.items()}


def preset_notes(name: str, **options) -> str:
    """The readings chosen (fixed ones and every option), one per line, each with its alternative."""
    p = _get(name)
    o = _check_options(p, options)
    return "\n".join(p.notes(o) + _reading_lines(p, o))


def initial_configuration(name: str, which: str = "actual", **options) -> np.ndarray:
    """Start pose q0 = [theta0; 0] of a preset (rad, m), ``which`` = "actual" (theta0) or "reference"
    (theta_r0, the trajectory's start). beta = 0: springs undeflected (the report's 'sudden release')."""
    p = _get(name)
    if which not in ("actual", "reference"):
        raise DescriptionError(f"which must be 'actual' or 'reference', got {which!r}")
    desc = preset(name, **options)
    theta = np.radians(p.theta0_deg if which == "actual" else p.theta_r0_deg)
    return np.concatenate([theta, np.zeros(desc.n_beta)])
