"""Robot descriptions: the immutable data a compliant serial arm is built from (design §3.1).

A description lists, per link, the actuated joint (revolute or prismatic) with its placement in the parent
link's frame, the rigid body of the link, its DC-motor actuator, and its compliance of three kinds:

* a **joint spring**: a torsional (R) or translational (P) spring collinear with the actual joint, between
  the gearbox and the link, so the link angle is theta_j + beta_j0 (report §3.2, Fig. 3.3, and §3.3 item 1);
* **link springs**: massless lumped springs at a point of the link (usually its distal end), translational
  along or torsional about an axis fixed in the link; each is a pseudo-joint (report §3.2, eqs 3.34-3.46);
* an **assumed-mode flexible link** (report §3.1, eqs 3.1-3.33): Euler-Bernoulli bending of a slender link
  lying along its frame's x axis, with a configurable number of modes per bending direction.

Conventions (each preset documents the readings it chooses):

* A link's frame is reached from its parent link's frame by the joint *placement* (a translation, then a
  rotation), then the joint motion about/along the joint *axis* (in the placed frame, default z), then the
  joint spring (same axis). Bodies, springs, the flexible length and children are given in that link frame.
* Gravity is an acceleration vector in the base frame; the report's convention (Z up, PE = m P.g_hat with
  g_hat = [0, 0, +g]) is ``gravity = (0, 0, -9.81)``.
* Generalized coordinates are q = [theta; beta], beta ordered: all joint springs (link order), then per
  link its flexible modes (y-bending modes, then z-bending modes) and its link springs (declared order):
  a link's springs sit distal to its flexible tip.
  That is the order of the report's Ch. 5 cases (joint deflections first, link deflections after).

The description is data only; :mod:`plant.model` compiles it into the arrays the algorithms use, in the way
Pinocchio separates ``Model`` (here: :class:`plant.model.Model`) from ``Data``.

Validation: every field is checked when a record is made (finite numbers, masses >= 0, positive
semidefinite inertias, non-zero axes, ...), each error naming its field. A description read as *data*
(:meth:`RobotDescription.from_dict`, hence :func:`load_description` of TOML/JSON files) is also refused when a
body's inertia violates the rigid-body triangle inequality Ixx <= Iyy + Izz (of its principal moments),
which no mass distribution does, unless its top-level ``allow_nonphysical_inertia = true`` says that is
deliberate: the T3-776 and Ch. 6 presets set it because the source's own tables violate it
(adaptive-ch6.md §9 D3). Descriptions built in code are not held to it (the Ch. 4 worked examples give
moments about one axis only, and synthetic test chains draw random PSD inertias);
:meth:`RobotDescription.check_physical_inertia` applies the check on request.
"""
from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import DescriptionError
from .motors import DCMotor

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]


# ----------------------------------------------------------------------------------------------- helpers
def _finite(where: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DescriptionError(f"{where} must be a number, got {value!r}") from None
    if not math.isfinite(x):
        raise DescriptionError(f"{where} must be finite, got {value!r}")
    return x


def _nonneg(where: str, value: Any) -> float:
    x = _finite(where, value)
    if x < 0:
        raise DescriptionError(f"{where} must be >= 0, got {value!r}")
    return x


def _positive(where: str, value: Any) -> float:
    x = _finite(where, value)
    if x <= 0:
        raise DescriptionError(f"{where} must be > 0, got {value!r}")
    return x


def _vec3(where: str, value: Any) -> Vec3:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DescriptionError(f"{where} must be a 3-vector of numbers, got {value!r}") from None
    if arr.shape != (3,):
        raise DescriptionError(f"{where} must be a 3-vector, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DescriptionError(f"{where} must be finite, got {value!r}")
    return tuple(float(v) for v in arr)


def _axis(where: str, value: Any) -> Vec3:
    v = np.asarray(_vec3(where, value))
    n = float(np.linalg.norm(v))
    if n < 1e-12:
        raise DescriptionError(f"{where} must be a non-zero axis, got {list(v)}")
    return tuple(float(x) for x in v / n)


def _rotation(where: str, value: Any) -> Mat3:
    """Accept a 3x3 rotation matrix or an ``{"axis": [...], "angle_deg": a}`` mapping."""
    if isinstance(value, Mapping):
        axis = np.asarray(_axis(f"{where}.axis", value.get("axis")))
        if "angle_deg" in value:
            ang = math.radians(_finite(f"{where}.angle_deg", value["angle_deg"]))
        else:
            ang = _finite(f"{where}.angle", value.get("angle"))
        mat = axis_angle(axis, ang)
    else:
        try:
            mat = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise DescriptionError(f"{where} must be a 3x3 rotation matrix, got {value!r}") from None
        if mat.shape != (3, 3) or not np.all(np.isfinite(mat)):
            raise DescriptionError(f"{where} must be a finite 3x3 rotation matrix")
        if not np.allclose(mat.T @ mat, np.eye(3), atol=1e-9) or np.linalg.det(mat) < 0:
            raise DescriptionError(f"{where} must be orthonormal with determinant +1")
    return tuple(tuple(float(x) for x in row) for row in mat)


def _inertia(where: str, value: Any) -> Mat3:
    """Accept 3 principal moments, 6 values (xx, yy, zz, xy, xz, yz) or a 3x3 matrix; check PSD."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise DescriptionError(f"{where} must be numbers, got {value!r}") from None
    if arr.shape == (3,):
        mat = np.diag(arr)
    elif arr.shape == (6,):
        xx, yy, zz, xy, xz, yz = arr
        mat = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    elif arr.shape == (3, 3):
        mat = arr
    else:
        raise DescriptionError(f"{where} must have 3, 6 or 3x3 entries, got shape {arr.shape}")
    if not np.all(np.isfinite(mat)):
        raise DescriptionError(f"{where} must be finite")
    if not np.allclose(mat, mat.T, atol=1e-12):
        raise DescriptionError(f"{where} must be symmetric")
    eig = np.linalg.eigvalsh(mat)
    if eig[0] < -1e-12 * max(1.0, abs(eig[-1])):
        raise DescriptionError(f"{where} must be positive semidefinite, eigenvalues {eig.tolist()}")
    # The triangle inequality is checked by RobotDescription, which knows whether it is waived.
    return tuple(tuple(float(x) for x in row) for row in mat)


_TRIANGLE_RTOL = 1e-9  # round-off of a lamina (Izz = Ixx + Iyy exactly) or a rod computed in floating point


def _triangle_problem(where: str, inertia: Mat3) -> str | None:
    """Why ``inertia`` cannot belong to a rigid body (None: it can).

    A body's principal moments obey I1 <= I2 + I3 (each pair of moments sums the same r^2 terms as the
    third plus a non-negative one), so a larger moment means a mass distribution that does not exist,
    however positive definite the matrix. Diagonal inertias are named by axis, others by principal moments.
    """
    mat = np.asarray(inertia, dtype=float)
    diagonal = not np.any(mat - np.diag(np.diag(mat)))
    moments = np.diag(mat) if diagonal else np.linalg.eigvalsh(mat)
    k = int(np.argmax(moments))
    others = [float(moments[i]) for i in range(3) if i != k]
    top = float(moments[k])
    if top - sum(others) <= _TRIANGLE_RTOL * top:
        return None
    if diagonal:
        names = ["Ixx", "Iyy", "Izz"]
        rest = [names[i] for i in range(3) if i != k]
        detail = f"{names[k]} = {top:.6g} > {rest[0]} + {rest[1]} = {sum(others):.6g}"
    else:
        detail = (f"principal moments {', '.join(f'{m:.6g}' for m in moments)}: "
                  f"{top:.6g} > {others[0]:.6g} + {others[1]:.6g}")
    return (f"{where} violates the triangle inequality Ixx <= Iyy + Izz ({detail}: no rigid body has it); "
            "set allow_nonphysical_inertia = true to accept it")


def triangle_problem(where: str, inertia: Mat3) -> str | None:
    """Why ``inertia`` cannot belong to a rigid body, naming ``where`` (None: it can); the check every
    description gets, for callers with an inertia of their own (a plant FMU's payload parameter)."""
    return _triangle_problem(where, inertia)


def axis_angle(axis: Sequence[float], angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` rad about the unit ``axis`` (Rodrigues); Rot(X/Y/Z) of eq 2.4."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def rot_x(angle: float) -> np.ndarray:
    return axis_angle((1, 0, 0), angle)


def rot_y(angle: float) -> np.ndarray:
    return axis_angle((0, 1, 0), angle)


def rot_z(angle: float) -> np.ndarray:
    return axis_angle((0, 0, 1), angle)


IDENTITY: Mat3 = ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _mapping(where: str, value: Any) -> Mapping:
    if not isinstance(value, Mapping):
        raise DescriptionError(f"{where} must be a table/object, got {type(value).__name__}")
    return value


def _known_keys(where: str, data: Mapping, cls) -> None:
    names = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise DescriptionError(f"{where}: unknown field(s) {unknown}; known: {sorted(names)}")


# ------------------------------------------------------------------------------------------- the records
@dataclass(frozen=True)
class Body:
    """Rigid inertial data in a link frame: mass, centre of mass, inertia about the CoM (link axes)."""

    mass: float = 0.0
    com: Vec3 = (0.0, 0.0, 0.0)
    inertia: Mat3 = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    def validated(self, where: str) -> "Body":
        return Body(
            mass=_nonneg(f"{where}.mass", self.mass),
            com=_vec3(f"{where}.com", self.com),
            inertia=_inertia(f"{where}.inertia", self.inertia),
        )

    @classmethod
    def from_dict(cls, where: str, data: Mapping) -> "Body":
        data = _mapping(where, data)
        _known_keys(where, data, cls)
        return cls(**data).validated(where)


@dataclass(frozen=True)
class Spring:
    """A massless lumped spring as a pseudo-joint of a link (report §3.2).

    ``kind`` is ``"translation"`` (pseudo-prismatic along ``axis``) or ``"rotation"`` (pseudo-revolute about
    ``axis`` through ``position``); ``axis`` and ``position`` are in the link frame. ``position=None`` (the
    default) means the link's ``tip``, filled in by :meth:`Link.validated`. ``damping`` is an optional
    structural damping coefficient (off by default, as in the report).
    """

    kind: str
    axis: Vec3
    stiffness: float
    position: Vec3 | None = None  # None: the link's tip
    damping: float = 0.0
    name: str = ""

    KINDS = ("translation", "rotation")

    def validated(self, where: str) -> "Spring":
        if self.kind not in self.KINDS:
            raise DescriptionError(f"{where}.kind must be one of {self.KINDS}, got {self.kind!r}")
        return replace(
            self,
            axis=_axis(f"{where}.axis", self.axis),
            stiffness=_positive(f"{where}.stiffness", self.stiffness),
            position=None if self.position is None else _vec3(f"{where}.position", self.position),
            damping=_nonneg(f"{where}.damping", self.damping),
            name=str(self.name),
        )

    @classmethod
    def from_dict(cls, where: str, data: Mapping) -> "Spring":
        data = _mapping(where, data)
        _known_keys(where, data, cls)
        if "kind" not in data or "axis" not in data or "stiffness" not in data:
            raise DescriptionError(f"{where}: a spring needs 'kind', 'axis' and 'stiffness'")
        return cls(**data).validated(where)


@dataclass(frozen=True)
class FlexibleLink:
    """Assumed-mode Euler-Bernoulli link along its frame's x axis, clamped at the link frame origin.

    ``bending`` lists the bending directions ("y": deflection along the link y axis, slope about z;
    "z": deflection along z, slope about -y), each with ``n_modes`` modes. ``shapes`` chooses the
    admissible functions of s = r/L (all satisfy the clamped geometric conditions phi(0) = phi'(0) = 0):

    * ``"polynomial"`` (default): s^2, s^3, ..., s^(n+1);
    * ``"report"``: the report's case-study shapes s^2 and s^2 - 1.2 s^3 (n_modes <= 2);
    * ``"beam"``: clamped-free Euler-Bernoulli eigenfunctions.

    ``EI`` is the flexural rigidity for the deflection along the link's y axis (bending about z: the
    report's EI_z, eq 3.28), ``EI_z`` (default: ``EI``) the one for the deflection along z (the report's
    EI_y, eq 3.27). The names follow the deflection direction, not the report's bending-axis subscript.

    Assumptions of the report's §3.1 (line 881): slender link (no shear, no rotary inertia of bending),
    small deflections, no centrifugal stiffening. The distal frame follows the tip deflection and slope
    (report eqs 3.14-3.19, with exact rotations instead of the first-order W).
    """

    length: float
    mass_per_length: float
    EI: float
    EI_z: float | None = None
    n_modes: int = 2
    bending: tuple[str, ...] = ("y",)
    shapes: str = "polynomial"
    quadrature_points: int = 8
    damping: float = 0.0  # Kelvin-Voigt coefficient: structural damping matrix = damping * K

    SHAPES = ("polynomial", "report", "beam")

    def validated(self, where: str) -> "FlexibleLink":
        bending = tuple(self.bending)
        if not bending or any(b not in ("y", "z") for b in bending) or len(set(bending)) != len(bending):
            raise DescriptionError(f"{where}.bending must be a non-empty subset of ('y', 'z'), got {bending}")
        if self.shapes not in self.SHAPES:
            raise DescriptionError(f"{where}.shapes must be one of {self.SHAPES}, got {self.shapes!r}")
        if not isinstance(self.n_modes, int) or self.n_modes < 1:
            raise DescriptionError(f"{where}.n_modes must be a positive integer, got {self.n_modes!r}")
        if self.shapes == "report" and self.n_modes > 2:
            raise DescriptionError(f"{where}.n_modes must be <= 2 with shapes='report', got {self.n_modes}")
        if not isinstance(self.quadrature_points, int) or self.quadrature_points < self.n_modes + 2:
            raise DescriptionError(
                f"{where}.quadrature_points must be an integer >= n_modes + 2, got {self.quadrature_points!r}")
        return replace(
            self,
            length=_positive(f"{where}.length", self.length),
            mass_per_length=_positive(f"{where}.mass_per_length", self.mass_per_length),
            EI=_positive(f"{where}.EI", self.EI),
            EI_z=None if self.EI_z is None else _positive(f"{where}.EI_z", self.EI_z),
            bending=bending,
            damping=_nonneg(f"{where}.damping", self.damping),
        )

    @classmethod
    def from_dict(cls, where: str, data: Mapping) -> "FlexibleLink":
        data = dict(_mapping(where, data))
        _known_keys(where, data, cls)
        if "bending" in data:
            data["bending"] = tuple(data["bending"])
        return cls(**data).validated(where)


@dataclass(frozen=True)
class Link:
    """One actuated joint and the link it moves.

    ``placement_translation`` / ``placement_rotation`` place the joint frame in the parent link frame;
    the joint then moves about (R) or along (P) ``axis`` of that placed frame. ``joint_spring`` is the
    stiffness of a spring collinear with the joint (None: rigid joint). ``tip`` is the link's distal point
    in its frame (default position of link springs, the payload attachment of the last link).

    A joint spring without rotor inertia on its joint (no actuator, or ``rotor_inertia=False``) is a valid
    description for kinematic analysis (accessibility), but its I* is singular: theta_j and the spring move
    the same bodies (report L2666, Case 1 without J), so forward dynamics fails on it.
    """

    name: str = ""
    joint_type: str = "R"
    axis: Vec3 = (0.0, 0.0, 1.0)
    placement_translation: Vec3 = (0.0, 0.0, 0.0)
    placement_rotation: Mat3 = IDENTITY
    body: Body = field(default_factory=Body)
    joint_spring: float | None = None
    joint_spring_damping: float = 0.0
    springs: tuple[Spring, ...] = ()
    flexible: FlexibleLink | None = None
    actuator: DCMotor | None = None
    tip: Vec3 = (0.0, 0.0, 0.0)

    JOINT_TYPES = ("R", "P")

    def validated(self, where: str) -> "Link":
        if self.joint_type not in self.JOINT_TYPES:
            raise DescriptionError(f"{where}.joint_type must be 'R' or 'P', got {self.joint_type!r}")
        actuator = self.actuator
        if actuator is not None and not isinstance(actuator, DCMotor):
            raise DescriptionError(f"{where}.actuator must be a DCMotor")
        tip = _vec3(f"{where}.tip", self.tip)
        springs = tuple(s.validated(f"{where}.springs[{i}]") for i, s in enumerate(self.springs))
        springs = tuple(s if s.position is not None else replace(s, position=tip) for s in springs)
        return replace(
            self,
            name=str(self.name),
            axis=_axis(f"{where}.axis", self.axis),
            placement_translation=_vec3(f"{where}.placement_translation", self.placement_translation),
            placement_rotation=_rotation(f"{where}.placement_rotation", self.placement_rotation),
            body=self.body.validated(f"{where}.body"),
            joint_spring=None if self.joint_spring is None
            else _positive(f"{where}.joint_spring", self.joint_spring),
            joint_spring_damping=_nonneg(f"{where}.joint_spring_damping", self.joint_spring_damping),
            springs=springs,
            flexible=None if self.flexible is None else self.flexible.validated(f"{where}.flexible"),
            tip=tip,
        )

    @classmethod
    def from_dict(cls, where: str, data: Mapping) -> "Link":
        data = dict(_mapping(where, data))
        _known_keys(where, data, cls)
        if "body" in data:
            data["body"] = Body.from_dict(f"{where}.body", data["body"])
        if "springs" in data:
            if not isinstance(data["springs"], (list, tuple)):
                raise DescriptionError(f"{where}.springs must be a list")
            data["springs"] = tuple(Spring.from_dict(f"{where}.springs[{i}]", s)
                                    for i, s in enumerate(data["springs"]))
        if data.get("flexible") is not None:
            data["flexible"] = FlexibleLink.from_dict(f"{where}.flexible", data["flexible"])
        if data.get("actuator") is not None:
            data["actuator"] = _motor_from_dict(f"{where}.actuator", data["actuator"])
        return cls(**data).validated(where)


def _motor_from_dict(where: str, data: Mapping) -> DCMotor:
    data = dict(_mapping(where, data))
    _known_keys(where, data, DCMotor)
    try:
        return DCMotor(**data)
    except DescriptionError as exc:
        raise DescriptionError(f"{where}: {exc}") from None
    except TypeError as exc:
        raise DescriptionError(f"{where}: {exc}") from None


@dataclass(frozen=True)
class RobotDescription:
    """A whole arm: links from base to tip, payload, gravity, tool point and the readings chosen."""

    name: str
    links: tuple[Link, ...]
    payload: Body | None = None
    gravity: Vec3 = (0.0, 0.0, -9.81)
    tool: Vec3 | None = None  # point of the last link frame reported as tip position (default: its tip)
    rotor_inertia: bool = True  # add the reflected rotor inertia N^2 J_m on theta (eq 3.58)
    notes: str = ""
    readings: tuple[tuple[str, str], ...] = ()  # (option, value) pairs: the readings a preset chose
    # Accept inertias no rigid body has (see _triangle_problem) when the description is read as data.
    # Off by default: in a file such a value is almost always a typo; presets that reproduce a source's
    # own impossible tables set it, saying why.
    allow_nonphysical_inertia: bool = False

    def __post_init__(self):
        where = self.name or "robot"
        if not isinstance(self.links, (tuple, list)) or len(self.links) == 0:
            raise DescriptionError(f"{where}.links must list at least one link")
        allow = self.allow_nonphysical_inertia
        if not isinstance(allow, (bool, np.bool_)):
            raise DescriptionError(f"{where}.allow_nonphysical_inertia must be true or false, got {allow!r}")
        object.__setattr__(self, "allow_nonphysical_inertia", bool(allow))
        links = tuple(link.validated(f"{where}.links[{i}]") for i, link in enumerate(self.links))
        object.__setattr__(self, "links", links)
        if self.payload is not None:
            object.__setattr__(self, "payload", self.payload.validated(f"{where}.payload"))
        object.__setattr__(self, "gravity", _vec3(f"{where}.gravity", self.gravity))
        if self.tool is not None:
            object.__setattr__(self, "tool", _vec3(f"{where}.tool", self.tool))
        object.__setattr__(self, "readings", tuple((str(k), str(v)) for k, v in self.readings))
        actuated = [link.actuator is not None for link in links]
        if any(actuated) and not all(actuated):
            missing = [i for i, a in enumerate(actuated) if not a]
            raise DescriptionError(f"{where}.links{missing}.actuator missing: either every joint or none has a motor")

    def inertia_problem(self, where: str | None = None) -> str | None:
        """The first body (links, then payload) whose inertia no rigid body has, as a message naming its
        field; None if every one is physical. Ignores ``allow_nonphysical_inertia``."""
        where = where or self.name or "robot"
        bodies = [(f"{where}.links[{i}].body", link.body) for i, link in enumerate(self.links)]
        if self.payload is not None:
            bodies.append((f"{where}.payload", self.payload))
        for name, body in bodies:
            problem = _triangle_problem(f"{name}.inertia", body.inertia)
            if problem:
                return problem
        return None

    def check_physical_inertia(self, where: str | None = None) -> "RobotDescription":
        """Raise DescriptionError naming the first impossible inertia, unless the description waives it."""
        problem = None if self.allow_nonphysical_inertia else self.inertia_problem(where)
        if problem:
            raise DescriptionError(problem)
        return self

    # -------------------------------------------------------------------------- counts and conveniences
    @property
    def n_theta(self) -> int:
        return len(self.links)

    @property
    def n_beta(self) -> int:
        n = sum(1 for link in self.links if link.joint_spring is not None)
        for link in self.links:
            n += len(link.springs)
            if link.flexible is not None:
                n += link.flexible.n_modes * len(link.flexible.bending)
        return n

    @property
    def has_actuators(self) -> bool:
        return self.links[0].actuator is not None

    @property
    def motors(self) -> tuple[DCMotor, ...]:
        return tuple(link.actuator for link in self.links if link.actuator is not None)

    def with_payload(self, payload: Body | None) -> "RobotDescription":
        return replace(self, payload=payload)

    def with_payload_mass(self, mass: float) -> "RobotDescription":
        base = self.payload or Body()
        return replace(self, payload=replace(base, mass=mass))

    def scaled_stiffness(self, factor: float) -> "RobotDescription":
        """Every spring (joint, link, flexible EI) multiplied by ``factor`` (rigid-limit studies, §4.1)."""
        factor = _positive("factor", factor)
        links = []
        for link in self.links:
            flex = link.flexible
            if flex is not None:
                flex = replace(flex, EI=flex.EI * factor, EI_z=None if flex.EI_z is None else flex.EI_z * factor)
            links.append(replace(
                link,
                joint_spring=None if link.joint_spring is None else link.joint_spring * factor,
                springs=tuple(replace(s, stiffness=s.stiffness * factor) for s in link.springs),
                flexible=flex))
        return replace(self, links=tuple(links))

    def rigid(self) -> "RobotDescription":
        """The same arm with every spring and flexible mode removed (the rigid model of Ch. 2)."""
        links = tuple(replace(link, joint_spring=None, springs=(), flexible=None) for link in self.links)
        return replace(self, links=links, name=f"{self.name}-rigid")

    # ---------------------------------------------------------------------------------- serialisation
    def to_dict(self) -> dict:
        """Plain data for TOML/JSON. A description built in code with an impossible inertia is written with
        ``allow_nonphysical_inertia = true``, so what was accepted once reads back (and the file says so)."""
        data = _plain(asdict(self))
        if not self.allow_nonphysical_inertia and self.inertia_problem() is not None:
            data["allow_nonphysical_inertia"] = True
        return data

    @classmethod
    def from_dict(cls, data: Mapping, where: str = "robot") -> "RobotDescription":
        data = dict(_mapping(where, data))
        _known_keys(where, data, cls)
        if "name" not in data:
            raise DescriptionError(f"{where}.name is required")
        if "links" not in data or not isinstance(data["links"], (list, tuple)):
            raise DescriptionError(f"{where}.links must be a list of links")
        data["links"] = tuple(Link.from_dict(f"{where}.links[{i}]", link) for i, link in enumerate(data["links"]))
        if data.get("payload") is not None:
            data["payload"] = Body.from_dict(f"{where}.payload", data["payload"])
        if "readings" in data:
            readings = data["readings"]
            if isinstance(readings, Mapping):
                readings = list(readings.items())
            data["readings"] = tuple(tuple(r) for r in readings)
        return cls(**data).check_physical_inertia(where)


def _plain(obj):
    """asdict output -> JSON/TOML-friendly (tuples to lists, None kept out of TOML by the writer)."""
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    return obj


def load_description(path: str | Path) -> RobotDescription:
    """Read a description from a ``.toml`` or ``.json`` file; errors name the file and the field."""
    path = Path(path)
    if not path.is_file():
        raise DescriptionError(f"{path}: no such file")
    text = path.read_text()
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        elif path.suffix.lower() == ".json":
            data = json.loads(text)
        else:
            raise DescriptionError(f"{path}: unknown format (use .toml or .json)")
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise DescriptionError(f"{path}: malformed {path.suffix[1:].upper()}: {exc}") from None
    if "robot" in data and isinstance(data["robot"], Mapping) and "links" not in data:
        data = data["robot"]
    try:
        return RobotDescription.from_dict(data, where=data.get("name", "robot") if isinstance(data, Mapping) else "robot")
    except DescriptionError as exc:
        raise DescriptionError(f"{path}: {exc}") from None


def save_description(desc: RobotDescription, path: str | Path) -> None:
    """Write a description as JSON (TOML has no null; JSON round-trips every optional field)."""
    Path(path).write_text(json.dumps(desc.to_dict(), indent=2))
