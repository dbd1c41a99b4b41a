"""Reference trajectories and the two-link task geometry.

Implements
- the normalised quintic point-to-point law of the 1990 report (Tesar, Tosunoglu & Lin, NAG 9-3),
  eq 5.70 (repeated as eq 6.113; seed ``002_28ef8c0aea08b32c.txt`` L2676-L2682, L4219)::

      theta_r(t) = dtheta * f(t, t_f) + theta_r0,   f = 6 tau^5 - 15 tau^4 + 10 tau^3,  tau = t / t_f

  which is the same curve as the paper's eq 28 (Mishra 2022, seed ``000_ea01299f2bb72db6.txt``)
  once the typo in its velocity line is fixed (the last term is t^4, not t^5);
- the trajectory tables as printed, in degrees: report Table 5.4 (T3-776, L2684-L2691), Table 6.6
  (3-link, L4223), Table 6.10 (6-link, L4437) and the paper's Table 2;
- the paper's planar 2R inverse kinematics (eq 29), its forward kinematics, and the paper's task line
  y = 0.268 x + 0.5 (Section IV, Fig. 2).

Angles are radians everywhere except inside ``TRAJECTORY_TABLES``, which keeps the printed degrees so
the data can be checked against the sources line by line.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Quintic",
    "TRAJECTORY_TABLES",
    "table_trajectory",
    "ik_2r",
    "fk_2r",
    "StraightLineTask",
    "straight_line_task",
]


def _as_vector(value, field: str, n: int | None = None) -> np.ndarray:
    """1-D float array with finite entries; a scalar is broadcast to length n when n is given."""
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{field}: not numeric ({exc})") from None
    if arr.ndim == 0:
        if n is None:
            arr = arr.reshape(1)
        else:
            arr = np.full(n, float(arr))
    if arr.ndim != 1:
        raise ValueError(f"{field}: expected a scalar or 1-D sequence, got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{field}: empty")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: values must be finite, got {arr.tolist()}")
    if n is not None and arr.size != n:
        raise ValueError(f"{field}: length {arr.size} does not match the number of joints {n}")
    return arr


@dataclass(frozen=True, eq=False)  # eq=False: array fields make the generated __eq__ ambiguous
class Quintic:
    """Rest-to-rest quintic per joint (report eq 5.70 / paper eq 28).

    ``theta_r0``, ``delta`` and ``tf`` are arrays of one entry per joint (radians, seconds); each joint
    may have its own t_f. Before t = 0 the reference sits at the start point and after its t_f at the
    end point, with zero speed and acceleration: the report implies this hold (it only defines the
    polynomial on [0, t_f]) and the harness needs a reference defined for all t.

    Build with :meth:`from_deltas` or :meth:`from_endpoints`, which validate their inputs.
    """

    theta_r0: np.ndarray
    delta: np.ndarray
    tf: np.ndarray

    def __post_init__(self):
        # Validate here too so that direct construction cannot bypass the checks.
        start = _as_vector(self.theta_r0, "theta_r0")
        n = start.size
        delta = _as_vector(self.delta, "delta")
        if delta.size != n:
            raise ValueError(f"delta: length {delta.size} does not match theta_r0 length {n}")
        tf = _as_vector(self.tf, "tf", n)
        if np.any(tf <= 0.0):
            raise ValueError(f"tf: final times must be > 0, got {tf.tolist()}")
        for name, arr in (("theta_r0", start), ("delta", delta), ("tf", tf)):
            arr = arr.copy()
            arr.setflags(write=False)  # frozen dataclass: keep the arrays immutable as well
            object.__setattr__(self, name, arr)
        # Constants of the scalar-time path (:meth:`_at`): t_f^2 per joint, and the common t_f when every
        # joint shares it (all the printed tables), so that tau and the three polynomials are Python floats.
        tf2 = self.tf**2
        tf2.setflags(write=False)
        object.__setattr__(self, "_tf2", tf2)
        object.__setattr__(self, "_tf_common", float(self.tf[0]) if np.all(self.tf == self.tf[0]) else None)

    @classmethod
    def from_deltas(cls, theta_r0, delta, tf) -> "Quintic":
        """Report form: start ``theta_r0``, displacement ``delta`` (the report's dtheta), time ``tf``."""
        return cls(theta_r0=theta_r0, delta=delta, tf=tf)

    @classmethod
    def from_endpoints(cls, start, end, tf) -> "Quintic":
        """Paper form (Table 2): start and end angles per joint."""
        start_v = _as_vector(start, "start")
        end_v = _as_vector(end, "end")
        if end_v.size != start_v.size:
            raise ValueError(f"end: length {end_v.size} does not match start length {start_v.size}")
        return cls(theta_r0=start_v, delta=end_v - start_v, tf=tf)

    @property
    def n_joints(self) -> int:
        return int(self.theta_r0.size)

    @property
    def start(self) -> np.ndarray:
        return self.theta_r0.copy()

    @property
    def end(self) -> np.ndarray:
        return self.theta_r0 + self.delta

    @property
    def t_final(self) -> float:
        """Time after which every joint is at rest at its end point."""
        return float(np.max(self.tf))

    def evaluate(self, t):
        """Reference position, velocity and acceleration at time(s) ``t``.

        Scalar t gives three arrays of shape (n_joints,); a 1-D array of m times gives (m, n_joints).
        """
        if type(t) is float or type(t) is np.float64 or type(t) is int:
            return self._at(float(t))
        t_arr = np.asarray(t, dtype=float)
        scalar = t_arr.ndim == 0
        if t_arr.ndim > 1:
            raise ValueError(f"t: expected a scalar or 1-D array, got shape {t_arr.shape}")
        if not np.all(np.isfinite(t_arr)):
            raise ValueError("t: times must be finite")
        tt = np.atleast_1d(t_arr)[:, None]
        # Clipping tau to [0, 1] gives the hold for free: f(0) = 0, f(1) = 1 and f', f'' vanish at both
        # ends, so the clipped polynomial is C2 across t = 0 and t = t_f.
        tau = np.clip(tt / self.tf, 0.0, 1.0)
        f = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
        df = 30.0 * tau**2 * (1.0 - tau) ** 2  # = 30 tau^4 - 60 tau^3 + 30 tau^2
        ddf = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)  # = 120 tau^3 - 180 tau^2 + 60 tau
        pos = self.theta_r0 + self.delta * f
        vel = self.delta * df / self.tf
        acc = self.delta * ddf / self._tf2
        if scalar:
            return pos[0], vel[0], acc[0]
        return pos, vel, acc

    def _at(self, t: float):
        """:meth:`evaluate` at one time, the same operations in the same order (so the same numbers): with a
        common t_f, tau and f, f', f'' are Python floats and only the three per-joint products are array
        operations; otherwise one Python pass per joint. A samplers' and integrators' path (one call per
        step), where numpy's per-call cost on 1 x n arrays was most of the work."""
        if not math.isfinite(t):
            raise ValueError("t: times must be finite")
        tf = self._tf_common
        if tf is None:
            fs, dfs, ddfs = [], [], []
            for tfj in self.tf.tolist():
                f, df, ddf = _normalised_quintic(t / tfj)
                fs.append(f)
                dfs.append(df)
                ddfs.append(ddf)
            f, df, ddf = np.array(fs), np.array(dfs), np.array(ddfs)
        else:
            f, df, ddf = _normalised_quintic(t / tf)
        delta = self.delta
        return self.theta_r0 + delta * f, delta * df / self.tf, delta * ddf / self._tf2


def _normalised_quintic(tau: float) -> tuple[float, float, float]:
    """f, df/dtau, d2f/dtau2 of eq 5.70 at one normalised time, clipped to [0, 1] like ``np.clip`` (the hold
    outside [0, t_f]); the expressions of :meth:`Quintic.evaluate`, evaluated in the same order."""
    tau = tau if tau > 0.0 else 0.0
    tau = tau if tau < 1.0 else 1.0
    s = 1.0 - tau
    f = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    df = 30.0 * (tau * tau) * (s * s)  # numpy's x**2 is x * x
    ddf = 60.0 * tau * s * (1.0 - 2.0 * tau)
    return f, df, ddf


# Printed values, in degrees and seconds. ``theta0`` is the actual initial joint angle of the plant
# (the report deliberately starts the arm off the reference); ``printed_offset`` is the table's own
# theta0 - theta_r0 column, kept so the data entry can be cross-checked.
TRAJECTORY_TABLES: dict[str, dict] = {
    "t3776": {
        "source": "Tesar et al. 1990, Table 5.4 (L2684-L2691); reused for Cases 2 and 3 (L2941, L3196)",
        "tf": [8, 8, 8, 8, 8, 8],
        "delta": [50, 40, -40, 40, 50, 20],
        "theta_r0": [0, 35, -55, 0, 0, 0],
        "theta0": [-10, 30, -45, -5, -5, -5],
        "printed_offset": [-10, -5, 10, -5, -5, -5],
    },
    "ch6-3link": {
        "source": "Tesar et al. 1990, Table 6.6 (L4223-L4227)",
        "tf": [10, 10, 10],
        "delta": [60, 70, 50],
        "theta_r0": [0, 0, 0],
        "theta0": [6, 6, 6],
        "printed_offset": [6, 6, 6],
    },
    "ch6-6link": {
        "source": "Tesar et al. 1990, Table 6.10 (L4437-L4446)",
        "tf": [10, 10, 10, 10, 10, 10],
        "delta": [60, 70, 50, 40, 50, 60],
        "theta_r0": [0, 0, 0, 0, 0, 0],
        "theta0": [10, 10, 10, 10, 10, 10],
        "printed_offset": [10, 10, 10, 10, 10, 10],
    },
    "twolink": {
        # The paper's Table 2 gives start and end angles; delta is end - start (15-30, 105-30).
        # "Both the joints start from the initial orientation of 30 deg at t = 0": the actual arm
        # starts on the reference, so theta0 equals the start angles.
        "source": "Mishra 2022, Table 2 and eq 28 (t_f = 20 s)",
        "tf": [20, 20],
        "delta": [-15, 75],
        "theta_r0": [30, 30],
        "theta0": [30, 30],
        "printed_offset": [0, 0],
    },
}


def table_trajectory(name: str) -> tuple[Quintic, np.ndarray]:
    """(reference quintic, actual initial joint angles), both in radians, for a printed table.

    Names: ``"t3776"`` (Table 5.4), ``"ch6-3link"`` (Table 6.6), ``"ch6-6link"`` (Table 6.10),
    ``"twolink"`` (paper Table 2).
    """
    try:
        row = TRAJECTORY_TABLES[name]
    except KeyError:
        raise ValueError(
            f"name: unknown trajectory table {name!r}; known: {sorted(TRAJECTORY_TABLES)}"
        ) from None
    quintic = Quintic.from_deltas(
        np.radians(row["theta_r0"]), np.radians(row["delta"]), np.asarray(row["tf"], dtype=float)
    )
    theta0 = row["theta0"] if row.get("theta0") is not None else row["theta_r0"]
    return quintic, np.radians(np.asarray(theta0, dtype=float))


# ---------------------------------------------------------------------------------------------------
# Planar 2R kinematics (paper eq 29 and Fig. 1): joint 1 at the origin, angles counter-clockwise from
# the x axis, theta2 relative to link 1.


def fk_2r(theta1, theta2, L1: float, L2: float):
    """Tip position (x, y) of the planar 2R arm; broadcasts over array inputs."""
    t1 = np.asarray(theta1, dtype=float)
    t12 = t1 + np.asarray(theta2, dtype=float)
    x = L1 * np.cos(t1) + L2 * np.cos(t12)
    y = L1 * np.sin(t1) + L2 * np.sin(t12)
    return x, y


def ik_2r(x, y, L1: float, L2: float, elbow: str = "positive"):
    """Joint angles (theta1, theta2) placing the tip at (x, y): the paper's eq 29.

    ``elbow="positive"`` is eq 29 as printed (theta2 = +acos(...), in [0, pi]; the branch of the
    paper's task, theta2 = 30..105 deg); ``"negative"`` is the mirror branch (theta2 <= 0).
    atan2 replaces the printed tan^-1(y/x) so the result is right in every quadrant.
    Raises ValueError for points outside the annulus |L1 - L2| <= r <= L1 + L2.
    """
    if elbow not in ("positive", "negative"):
        raise ValueError(f"elbow: expected 'positive' or 'negative', got {elbow!r}")
    if not (L1 > 0 and L2 > 0):
        raise ValueError(f"L1, L2: link lengths must be > 0, got {L1}, {L2}")
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    c2 = (x**2 + y**2 - L1**2 - L2**2) / (2.0 * L1 * L2)
    # Allow rounding noise at the workspace boundary but reject genuinely unreachable points.
    if np.any(np.abs(c2) > 1.0 + 1e-12):
        raise ValueError("x, y: point outside the reachable workspace of the 2R arm")
    theta2 = np.arccos(np.clip(c2, -1.0, 1.0))
    if elbow == "negative":
        theta2 = -theta2
    theta1 = np.arctan2(y, x) - np.arctan2(L2 * np.sin(theta2), L1 + L2 * np.cos(theta2))
    return theta1, theta2


@dataclass(frozen=True)
class StraightLineTask:
    """The paper's task line y = slope * x + intercept, with its end points P (start) and Q (end).

    P and Q are the forward kinematics of the Table-2 start and end angles; the paper obtained those
    angles by inverse kinematics at P and Q (Fig. 2, lost in the text), so they lie on the line up to
    the rounding of the slope (0.268 for tan 15 deg = 0.26795).
    """

    slope: float
    intercept: float
    P: tuple[float, float]
    Q: tuple[float, float]

    def distance(self, x, y):
        """Signed perpendicular distance of (x, y) from the line (positive above it), metres."""
        x = np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float)
        return (y - self.slope * x - self.intercept) / np.hypot(1.0, self.slope)


def straight_line_task(L1: float = 0.5, L2: float = 0.5) -> StraightLineTask:
    """The paper's task (Section IV): line y = 0.268 x + 0.5 between the Table-2 poses.

    The joint-space quintic of Table 2 moves the tip from P to Q but not along the line: the tip path
    bows off it by several centimetres mid-way (measured in tests/controllers/test_trajectory.py).
    """
    quintic, _ = table_trajectory("twolink")
    p = fk_2r(quintic.start[0], quintic.start[1], L1, L2)
    q = fk_2r(quintic.end[0], quintic.end[1], L1, L2)
    return StraightLineTask(
        slope=0.268,
        intercept=0.5,
        P=(float(p[0]), float(p[1])),
        Q=(float(q[0]), float(q[1])),
    )
