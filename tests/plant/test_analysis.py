"""Ch. 4 properties (plant/analysis.py, plant/ch4.py) against models-ch2-4.md §3 (claims C16-C30).

Every expected number below is the reference's (or the report's, with the reference's corrections); the
code computes from the robot descriptions and never sees them.
"""
from functools import lru_cache

import numpy as np
import pytest
from scipy.optimize import fsolve

from plant import analysis, ch4
from plant.description import Body, FlexibleLink, Link, RobotDescription
from plant.dynamics import Dynamics
from plant.motors import DCMotor

RNG_SEED = 20240611
GRID = (0, 30, 45, 90, 135, 180, 270)
ALL8 = ("x1", "y1", "x2", "y2", "z2", "x3", "y3", "z3")
SIX = ("x1", "y1", "x2", "z2", "x3", "z3")


def generic_params(seed: int) -> ch4.ThreeLinkParams:
    """A random, generic parameter set (for the parameter-independence of the structural zeros)."""
    rng = np.random.default_rng(seed)
    lengths = tuple(rng.uniform(0.5, 1.5, 3))
    coms = tuple(float(f * l) for f, l in zip(rng.uniform(0.2, 0.8, 3), lengths))
    masses = tuple(rng.uniform(1.0, 20.0, 4))
    inertias = tuple(tuple(rng.uniform(0.01, 1.0, 3)) for _ in range(4))
    return ch4.ThreeLinkParams(lengths=lengths, coms=coms, masses=masses, inertias=inertias)


PARAM_SETS = {"ref364": ch4.ThreeLinkParams(), "generic": generic_params(RNG_SEED)}


# ------------------------------------------------------------------------ §3.6.4 numeric test vectors
D_VECTORS = {
    (17.0, 40.0, -65.0): ((), {
        "x1": [0, -0.123329, 0.111513], "y1": [0.383022, 0, 0], "x2": [0.96535, 0, 0],
        "y2": [0, 1.027378, 0.196364], "z2": [-0.394014, 0, 0], "x3": [-0.830593, 0, 0],
        "y3": [0, 0.840551, 0.669886], "z3": [-0.014132, 0, 0]}),
    (17.0, 90.0, -65.0): (("y1", "z2", "x3", "z3"), {
        "x1": [0, -0.5, 0], "y1": [0, 0, 0], "x2": [1, 0, 0], "y2": [0, 0.616122, 0.116122],
        "z2": [0, 0, 0], "x3": [0, 0, 0], "y3": [0, 0.750925, 0.750925], "z3": [0, 0, 0]}),
    (0.0, 0.0, 90.0): (("x2", "z3"), {
        "x1": [0, -0.13125, -0.13125], "y1": [0.5, 0, 0], "x2": [0, 0, 0], "y2": [0, 1, 0],
        "z2": [-0.5, 0, 0], "x3": [1, 0, 0], "y3": [0, 0.66875, 0.66875], "z3": [0, 0, 0]}),
}


@pytest.mark.parametrize("theta_deg", list(D_VECTORS))
def test_three_link_D_matches_reference_vectors(theta_deg):
    inaccessible, rows = D_VECTORS[theta_deg]
    res = analysis.accessibility(ch4.three_link(ALL8), np.radians(theta_deg))
    assert res.labels == ALL8
    expected = np.array([rows[lab] for lab in ALL8], dtype=float)
    np.testing.assert_allclose(res.D, expected, atol=1e-5)
    assert res.inaccessible == inaccessible


def test_tip_order_does_not_change_D_at_beta_zero():
    a = analysis.accessibility(ch4.three_link(ALL8), np.radians([17, 40, -65]))
    b = analysis.accessibility(ch4.three_link(ALL8, order="translations_first"), np.radians([17, 40, -65]))
    assert b.labels != a.labels
    for lab in ALL8:
        np.testing.assert_allclose(b.row(lab), a.row(lab), atol=1e-12)


# ------------------------------------------------------------------------------- Table 4.1 grid scan
def _s(t):  # theta in {0, 180} (sin = 0) on the grid
    return t % 180 == 0


def _c(t):  # theta in {90, 270} (cos = 0) on the grid
    return (t - 90) % 180 == 0


def _s23(a, b):  # sin(theta2 + theta3) = 0: link 3 horizontal
    return (a + b) % 180 == 0


SUBSETS = {"x1": ("x1",), "x1y1": ("x1", "y1"), "x1y1x2z2": ("x1", "y1", "x2", "z2"), "6": SIX, "8": ALL8,
           "y1": ("y1",), "x2": ("x2",), "x2z2": ("x2", "z2"), "z2": ("z2",), "x3": ("x3",),
           "x3z3": ("x3", "z3"), "z3": ("z3",)}

# (mode, subset, condition on (theta2, theta3) in degrees, status) for Table 4.1 (a)-(f), lines 1432-1476.
# "V": printed and verified by the reference; "corrected": the reference's correction of a printed row.
TABLE_4_1 = [
    # (a) beta1 (x1)
    ("x1", "x1", lambda a, b: _s(a) and _s(b), "V"),
    ("x1", "x1y1", lambda a, b: _s(a) and _s(b), "V"),
    ("x1", "x1y1x2z2", lambda a, b: _s(a) and _s(b), "V"),
    ("x1", "6", lambda a, b: _s(a) and _s(b), "V"),
    ("x1", "8", lambda a, b: _s(a) and _s(b), "V"),
    # (b) beta2 (y1)
    ("y1", "y1", lambda a, b: _c(a) and _s(b), "V"),
    ("y1", "x1y1", lambda a, b: _c(a) and _s(b), "V"),
    ("y1", "x1y1x2z2", lambda a, b: _c(a), "V"),
    ("y1", "6", lambda a, b: _c(a), "V"),
    ("y1", "8", lambda a, b: _c(a), "V"),
    # (c) beta3 (x2)
    ("x2", "x2", lambda a, b: _s(a) and _s(b), "V"),
    ("x2", "x2z2", lambda a, b: _s(a) and (_s(b) or _c(b)), "V"),
    ("x2", "x1y1x2z2", lambda a, b: _s(a) and (_s(b) or _c(b)), "V"),
    ("x2", "6", lambda a, b: _s(a) and (_s(b) or _c(b)), "V"),
    ("x2", "8", lambda a, b: _s(a) and (_s(b) or _c(b)), "V"),
    # (d) beta5 (z2); row 2 printed "theta2 = 90/270 and theta3 = 0/180", corrected (A30, §3.6.3)
    ("z2", "z2", lambda a, b: _c(a) and _s(b), "V"),
    ("z2", "x2z2", lambda a, b: _c(a), "corrected"),
    ("z2", "x1y1x2z2", lambda a, b: _c(a), "V"),
    ("z2", "6", lambda a, b: _c(a), "V"),
    ("z2", "8", lambda a, b: _c(a), "V"),
    # (e) beta6 (x3); rows 1-2 printed on the 90-deg grid only, exact set sin(theta2 + theta3) = 0 (A31)
    ("x3", "x3", _s23, "corrected"),
    ("x3", "x3z3", _s23, "corrected"),
    ("x3", "6", lambda a, b: _c(a) or _s(b), "V"),
    ("x3", "8", lambda a, b: _c(a) or _s(b), "V"),
    # (f) beta8 (z3)
    ("z3", "z3", lambda a, b: _c(a) and _s(b), "V"),
    ("z3", "x3z3", lambda a, b: _c(a) and _s(b), "V"),
    ("z3", "6", lambda a, b: _c(a) or _c(b), "V"),
    ("z3", "8", lambda a, b: _c(a) or _c(b), "V"),
]


@lru_cache(maxsize=None)
def _scan(subset: str, params: str, theta1: float = 17.0):
    desc = ch4.three_link(SUBSETS[subset], params=PARAM_SETS[params])
    return ch4.scan_inaccessible(desc, GRID, GRID, theta1_deg=theta1)


@pytest.mark.parametrize("params", list(PARAM_SETS))
@pytest.mark.parametrize("mode,subset,condition,status", TABLE_4_1,
                         ids=[f"{m}-of-{s}-{st}" for m, s, _, st in TABLE_4_1])
def test_table_4_1_inaccessible_positions(mode, subset, condition, status, params):
    found = _scan(subset, params)[mode]
    expected = {(a, b) for a in GRID for b in GRID if condition(a, b)}
    assert found == expected, f"extra {sorted(found - expected)}, missing {sorted(expected - found)}"


@pytest.mark.parametrize("subset", ["y1", "x1y1", "x1y1x2z2", "6", "8"])
def test_table_4_1_independent_of_theta1(subset):
    assert _scan(subset, "generic", 17.0) == _scan(subset, "generic", -123.0)


def test_y2_y3_always_accessible_on_the_grid():
    for subset in ("8",):
        for params in PARAM_SETS:
            scan = _scan(subset, params)
            assert scan["y2"] == set() and scan["y3"] == set()  # claim C24


def test_table_4_1_printed_rows_that_the_model_contradicts():
    """The printed (d) row 2 and (e) rows 1-2 differ from the exact sets exactly where the reference says."""
    z2 = _scan("x2z2", "ref364")["z2"]
    printed_d2 = {(a, b) for a in GRID for b in GRID if _c(a) and _s(b)}
    assert printed_d2 < z2 and (90, 30) in z2 - printed_d2  # inaccessible at theta2 = 90 for every theta3
    for subset in ("x3", "x3z3"):
        x3 = _scan(subset, "ref364")["x3"]
        printed_e = {(a, b) for a in GRID for b in GRID if (_c(a) and _c(b)) or (_s(a) and _s(b))}
        assert x3 - printed_e == {(45, 135), (135, 45)} and printed_e <= x3


# ---------------------------------------------------------------------- Table 4.2 in factored form
def _table_4_2(p: ch4.ThreeLinkParams, th):
    """Rows of adj(Lambda2) Sigma and det(Lambda2) per (mode, subset): reference §3.6.2 (x2z2: its derivation)."""
    _, l2, l3 = p.lengths
    _, r2, r3 = p.coms
    _, m2, m3, m4 = p.masses
    _, _, I3, I4 = p.inertias
    _, t2, t3 = th
    s2, c2, s3, c3 = np.sin(t2), np.cos(t2), np.sin(t3), np.cos(t3)
    s23, c23 = np.sin(t2 + t3), np.cos(t2 + t3)
    a = l3 * m4 + r3 * m3
    b = l2 * (m3 + m4) + r2 * m2
    M234, M34 = m2 + m3 + m4, m3 + m4
    Ix3, Iy3 = I3[0], I3[1]
    Ix4, Iy4 = I4[0], I4[1]
    Ix, Iy = Ix3 + Ix4, Iy3 + Iy4
    e = (l3 - r3) ** 2
    J3 = m3 * r3**2 + m4 * l3**2
    F = M34 * (Ix * c3**2 + Iy * s3**2) + m3 * m4 * e * s3**2
    G6 = Ix3 * c3**2 + Iy * s3**2
    P8 = m2 * m3 + m2 * m4 * s3**2 + m3 * M34 * c2**2
    k6 = Ix4 * m2 * m3 * m4
    k8 = Ix4 * m2 * m3 * m4**2
    det = {"x1": M234, "x1y1": M234**2, "x1y1x2z2": m2 * M234 * F, "6": k6 * M234 * G6, "8": k8 * G6 * P8,
           "y1": M234, "x2": Ix * c3**2 + (Iy + J3) * s3**2, "x2z2": F, "z2": M34, "x3": Ix4,
           "x3z3": Ix4 * m4, "z3": m4, "y2": M34, "y3": m4}
    x1 = np.array([0.0, -(b * s2 + a * s23), -a * s23])
    x2b = M34 * Ix * c3 * s23 - (M34 * Iy + m3 * m4 * e) * s3 * c23
    x26 = Ix3 * c3 * s23 - Iy * s3 * c23
    z26 = (l2 - r2) * G6 + Ix3 * r3 * c3
    row = {
        ("x1", "x1"): x1, ("x1", "x1y1"): M234 * x1, ("x1", "x1y1x2z2"): m2 * F * x1, ("x1", "6"): k6 * G6 * x1,
        ("x1", "8"): [0, -k8 * G6 * (m2 * r2 * (m3 + m4 * s3**2) * s2 + m3 * M34 * r3 * c2 * s3),
                      -Ix4 * m2 * m3**2 * m4**2 * M34 * r3 * G6 * c2 * s3],
        ("y1", "y1"): [b * c2 + a * c23, 0, 0], ("y1", "x1y1"): [M234 * (b * c2 + a * c23), 0, 0],
        ("y1", "x1y1x2z2"): [m2 * r2 * M234 * F * c2, 0, 0], ("y1", "6"): [k6 * r2 * M234 * G6 * c2, 0, 0],
        ("y1", "8"): [k8 * r2 * G6 * P8 * c2, 0, 0],
        ("x2", "x2"): [Ix * c3 * s23 - (Iy + J3) * s3 * c23 - l2 * a * c2 * s3, 0, 0],
        ("x2", "x2z2"): [x2b, 0, 0], ("x2", "x1y1x2z2"): [m2 * M234 * x2b, 0, 0],
        ("x2", "6"): [k6 * M234 * x26, 0, 0], ("x2", "8"): [k8 * P8 * x26, 0, 0],
        ("z2", "z2"): [-(l2 * M34 * c2 + a * c23), 0, 0], ("z2", "x2z2"): [-c2 * (Ix * a * c3 + l2 * F), 0, 0],
        ("z2", "x1y1x2z2"): [-m2 * M234 * c2 * (Ix * a * c3 + (l2 - r2) * F), 0, 0],
        ("z2", "6"): [-k6 * M234 * c2 * z26, 0, 0], ("z2", "8"): [-k8 * P8 * c2 * z26, 0, 0],
        ("x3", "x3"): [Ix4 * s23, 0, 0], ("x3", "x3z3"): [Ix4 * m4 * s23, 0, 0],
        ("x3", "6"): [k6 * M234 * Iy * c2 * s3, 0, 0], ("x3", "8"): [k8 * Iy * P8 * c2 * s3, 0, 0],
        ("z3", "z3"): [-m4 * (l2 * c2 + l3 * c23), 0, 0], ("z3", "x3z3"): [-Ix4 * m4 * (l2 * c2 + l3 * c23), 0, 0],
        ("z3", "6"): [-Ix3 * k6 * M234 * (l3 - r3) * c2 * c3, 0, 0],
        ("z3", "8"): [-Ix3 * k8 * (l3 - r3) * P8 * c2 * c3, 0, 0],
        # [D] extra rows, not in the report
        ("y2", "y2"): [0, l2 * M34 + a * c3, a * c3], ("y3", "y3"): [0, m4 * (l2 * c3 + l3), l3 * m4],
    }
    return row, det


TABLE_4_2_BLOCKS = [("x1", s) for s in ("x1", "x1y1", "x1y1x2z2", "6", "8")] + \
    [("y1", s) for s in ("y1", "x1y1", "x1y1x2z2", "6", "8")] + \
    [("x2", s) for s in ("x2", "x2z2", "x1y1x2z2", "6", "8")] + \
    [("z2", s) for s in ("z2", "x2z2", "x1y1x2z2", "6", "8")] + \
    [("x3", s) for s in ("x3", "x3z3", "6", "8")] + [("z3", s) for s in ("z3", "x3z3", "6", "8")] + \
    [("y2", "y2"), ("y3", "y3")]
SUBSETS.update({"y2": ("y2",), "y3": ("y3",)})


@pytest.mark.parametrize("mode,subset", TABLE_4_2_BLOCKS, ids=[f"{m}-of-{s}" for m, s in TABLE_4_2_BLOCKS])
def test_table_4_2_factored_rows(mode, subset):
    rng = np.random.default_rng(7)
    p = generic_params(11)
    desc = ch4.three_link(SUBSETS[subset], params=p)
    dyn = Dynamics(desc)
    for _ in range(3):
        th = rng.uniform(-np.pi, np.pi, 3)
        res = analysis.accessibility(dyn, th)
        rows, det = _table_4_2(p, th)
        np.testing.assert_allclose(np.linalg.det(res.Lambda2), det[subset], rtol=1e-10)
        np.testing.assert_allclose(res.row(mode), np.asarray(rows[(mode, subset)]) / det[subset],
                                   rtol=1e-9, atol=1e-12)


# ------------------------------------------------------------------------- accessibility generalities
def test_rows_of_C_and_D_vanish_together():
    """Claim C20 (and C21): zero rows of C = zero rows of D = Lambda2^-1 Sigma wherever I* is invertible."""
    dyn = Dynamics(ch4.three_link(ALL8))
    rng = np.random.default_rng(3)
    configs = [np.radians(t) for t in D_VECTORS] + [rng.uniform(-3, 3, 3) for _ in range(3)]
    n_inacc = 0
    for th in configs:
        res = analysis.accessibility(dyn, th)
        assert res.C is not None
        np.testing.assert_array_equal(res.C_accessible, res.accessible)
        np.testing.assert_allclose(res.C, -res.D @ res.A1, atol=1e-12)
        n_inacc += len(res.inaccessible)
        # the inverse blocks really are the blocks of I*^-1 (eq 4.7, claim C19)
        Minv = np.linalg.inv(dyn.mass_matrix(np.concatenate([th, np.zeros(8)])))
        np.testing.assert_allclose(Minv[3:, :3], res.C, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(Minv[3:, 3:], res.A2, rtol=1e-8, atol=1e-10)
    assert n_inacc == 6  # 4 + 2 from the reference's second and third test vectors


def test_joint_springs_always_accessible():
    """§3.7: a joint spring shares its joint's G columns, so D[j0, j] = 1 at every pose (claim C28)."""
    dyn = Dynamics(ch4.three_link(ALL8, joint_springs=True))
    assert dyn.model.coordinate_labels[3:6] == ("joint 1 spring", "joint 2 spring", "joint 3 spring")
    for th in [np.radians(t) for t in [(17, 90, -65), (0, 0, 90), (0, 0, 0), (10, 90, 180)]]:
        res = analysis.accessibility(dyn, th)
        np.testing.assert_allclose(res.D[:3, :3], np.eye(3), atol=1e-12)
        assert not set(res.inaccessible) & {"joint 1 spring", "joint 2 spring", "joint 3 spring"}


def _motor(J, N):
    return DCMotor(inertia=J, damping=0.01, resistance=1.0, torque_constant=0.5, back_emf_constant=0.5, gear_ratio=N)


def test_joint_springs_only_inverse_blocks():
    """Claim C28: with joint springs only Lambda1' = Sigma = Lambda2, so A1 = -C = J^-1, A2 = Lambda1'^-1 + J^-1."""
    links = (
        Link(axis=(0, 0, 1), body=Body(3.0, (0.2, 0.05, 0.1), (0.1, 0.2, 0.15)), joint_spring=2.0e3,
             actuator=_motor(2e-4, 50.0), tip=(0.5, 0, 0)),
        Link(axis=(0, 0, 1), placement_translation=(0.5, 0, 0.1), placement_rotation=ch4.ROT_X_90,
             body=Body(2.0, (0.3, 0.0, 0.02), (0.02, 0.1, 0.1)), joint_spring=1.0e3, actuator=_motor(1e-4, 80.0),
             tip=(0.6, 0, 0)),
    )
    desc = RobotDescription("joint-springs-only", links, payload=Body(1.0, (0, 0, 0), (0.01, 0.01, 0.01)))
    dyn = Dynamics(desc)
    J = np.array([50.0**2 * 2e-4, 80.0**2 * 1e-4])
    res = analysis.accessibility(dyn, [0.3, 0.7])
    blocks = dyn.blocks(np.array([0.3, 0.7, 0.0, 0.0]))
    Lambda1p = blocks.Lambda1 - np.diag(J)
    np.testing.assert_allclose(blocks.Sigma, Lambda1p, atol=1e-12)
    np.testing.assert_allclose(blocks.Lambda2, Lambda1p, atol=1e-12)
    np.testing.assert_allclose(res.A1, np.diag(1 / J), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.C, -np.diag(1 / J), rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(res.A2, np.linalg.inv(Lambda1p) + np.diag(1 / J), rtol=1e-9)
    np.testing.assert_allclose(blocks.A1, res.A1, rtol=1e-9, atol=1e-9)  # dynamics.inverse_blocks agrees
    assert res.inaccessible == ()


# ------------------------------------------------------------------------- two-link examples (§3.4)
def test_fig_4_1_lumped_two_link():
    m, l2, Ix, Iy, Iz = 2.0, 0.8, 0.02, 0.03, 0.04
    dyn = Dynamics(ch4.two_link_lumped(m=m, l2=l2, Ix=Ix, Iy=Iy, Iz=Iz))
    rng = np.random.default_rng(5)
    for t1, t2 in rng.uniform(-3, 3, (3, 2)):
        c2, s2 = np.cos(t2), np.sin(t2)
        expected = np.array([[(m * l2**2 + Iy - Ix) * c2**2 + Ix, 0, -m * l2 * c2, Ix * s2],  # eq 4.22, A24 fixed
                             [0, m * l2**2 + Iz, 0, 0], [-m * l2 * c2, 0, m, 0], [Ix * s2, 0, 0, Ix]])
        M = dyn.mass_matrix([t1, t2, 0, 0])
        np.testing.assert_allclose(M, expected, atol=1e-12)
        np.testing.assert_allclose(np.linalg.det(M), m * Ix * Iy * (m * l2**2 + Iz) * c2**2, rtol=1e-8, atol=1e-14)
        res = analysis.accessibility(dyn, [t1, t2])
        np.testing.assert_allclose(res.D, [[-l2 * c2, 0], [s2, 0]], atol=1e-12)
    assert analysis.accessibility(dyn, [0.4, 0.0]).inaccessible == ("x2",)  # eq 4.23: beta2 (twist)
    at90 = analysis.accessibility(dyn, [0.4, np.pi / 2])
    assert at90.inaccessible == ("z2",)  # eq 4.24: beta1 (translation along Z2)
    assert at90.C is None  # I* singular at 90 deg without actuator inertia


def test_fig_4_2_distributed_two_link():
    m, L2, M = 1.5, 1.2, 0.5
    dyn = Dynamics(ch4.two_link_distributed(m=m, L2=L2, M=M))
    for t2 in (0.3, 1.1, -2.0):
        c2 = np.cos(t2)
        res = analysis.accessibility(dyn, [0.2, t2])
        np.testing.assert_allclose(res.Sigma, [[-(m * L2 / 4 + M * L2) * c2, 0],
                                               [(-0.01 * m * L2 + 0.2 * M * L2) * c2, 0]], atol=1e-12)
        np.testing.assert_allclose(res.Lambda2, [[m / 5 + M, -0.2 * M], [-0.2 * M, 1.2 * m / 210 + 0.04 * M]],
                                   atol=1e-12)  # A25: 0.04 M, not the printed 0.02 M
        k = L2 / (4 * (12 * M + m))
        np.testing.assert_allclose(res.D, [[-k * (62 * M + 5 * m) * c2, 0], [-7 * k * (10 * M + m) * c2, 0]],
                                   atol=1e-12)
        assert res.inaccessible == ()
    assert len(analysis.accessibility(dyn, [0.2, np.pi / 2]).inaccessible) == 2


# --------------------------------------------------------------------------- controllability (§3.8)
def test_example1_inaccessible_and_uncontrollable():
    m1, I1, r, l, m2, I2, K = 1.3, 0.07, 0.3, 0.7, 0.4, 0.02, 250.0
    dyn = Dynamics(ch4.example1(m1=m1, I1=I1, r=r, l=l, m2=m2, I2=I2, K=K))
    a = I1 + I2 + m1 * r**2 + m2 * l**2
    res = analysis.accessibility(dyn, [0.9])
    np.testing.assert_allclose(dyn.mass_matrix([0.9, 0.0]), np.diag([a, m2]), atol=1e-12)
    np.testing.assert_allclose(res.C, 0.0, atol=1e-14)
    assert res.inaccessible == ("z1",)
    A, B = analysis.linearize(dyn, np.array([0.9, 0.0, 0.0, 0.0]), [0.0])
    A_ref = np.zeros((4, 4))
    A_ref[0, 2] = A_ref[1, 3] = 1.0
    A_ref[3, 1] = -K / m2
    np.testing.assert_allclose(A, A_ref, atol=1e-7)
    np.testing.assert_allclose(B[:, 0], [0, 0, 1 / a, 0], atol=1e-9)
    Psi = analysis.controllability_matrix(A, B)
    np.testing.assert_allclose(Psi, [[0, 1 / a, 0, 0], [0, 0, 0, 0], [1 / a, 0, 0, 0], [0, 0, 0, 0]], atol=1e-7)
    assert analysis.controllability_rank(A, B) == 2
    assert analysis.controllability_rank(A, B, method="psi") == 2


EX2 = dict(m3=2.0, l2=0.8, I3=0.3, K=100.0, g=9.81)  # reference §3.8 rank-table values


@pytest.fixture(scope="module")
def ex2():
    return Dynamics(ch4.example2(**EX2))


def test_example2_inertia_nonlinear_terms_and_C(ex2):
    m3, l2, I3, K, g = (EX2[k] for k in ("m3", "l2", "I3", "K", "g"))
    rng = np.random.default_rng(9)
    for _ in range(4):
        t1, t2, b = rng.uniform(-1.5, 1.5, 3)
        d1, d2, db = rng.uniform(-2, 2, 3)
        c2, s2 = np.cos(t2), np.sin(t2)
        Istar = np.array([[I3 + m3 * b**2 + (m3 * l2**2 - I3) * c2**2, -m3 * l2 * s2 * b, -m3 * l2 * c2],  # A36
                          [-m3 * l2 * s2 * b, m3 * l2**2, 0], [-m3 * l2 * c2, 0, m3]])
        q, qd = np.array([t1, t2, b]), np.array([d1, d2, db])
        np.testing.assert_allclose(ex2.mass_matrix(q), Istar, atol=1e-12)
        f = np.array([
            -2 * (m3 * l2**2 - I3) * c2 * s2 * d1 * d2 - m3 * l2 * c2 * b * d2**2 + 2 * m3 * b * d1 * db,
            (m3 * l2**2 - I3) * c2 * s2 * d1**2 - 2 * m3 * l2 * s2 * d1 * db + m3 * g * l2 * c2,  # A37
            -m3 * b * d1**2 + 2 * m3 * l2 * s2 * d1 * d2 + K * b])
        np.testing.assert_allclose(ex2.nonlinear_effects(q, qd) + ex2.passive_forces(q, qd), f, atol=1e-10)
        Delta = m3**2 * I3 * l2**2 * s2**2 + m3**3 * l2**2 * b**2 * c2**2
        np.testing.assert_allclose(np.linalg.det(Istar), Delta, rtol=1e-9)
        res = analysis.accessibility(ex2, [t1, t2], beta=[b])
        np.testing.assert_allclose(res.C[0], np.array([m3**2 * l2**3 * c2, m3**2 * l2**2 * c2 * s2 * b]) / Delta,
                                   rtol=1e-8)
    assert analysis.accessibility(ex2, [0.3, np.pi / 2]).inaccessible == ("z2",)
    # theta2 = 0, beta = 0: I* singular (reference §3.8 [D]); small Iy, Iz make it regular
    assert analysis.accessibility(ex2, [0.3, 0.0]).C is None
    reg = analysis.accessibility(ch4.example2(**EX2, payload_inertia_yz=(1e-3, 1e-3)), [0.3, 0.0])
    assert reg.C is not None and reg.inaccessible == ()


def _ex2_point(d1=0.0, d2=0.0, db=0.0, u1=0.0, u2=0.0, t1=0.4):
    return np.array([t1, np.pi / 2, 0.0, d1, d2, db]), np.array([u1, u2])


def test_example2_linearisation_at_theta2_90(ex2):
    m3, l2, I3, K, g = (EX2[k] for k in ("m3", "l2", "I3", "K", "g"))
    d1, d2, db, u1, u2 = 0.7, -0.45, 0.3, 1.3, -0.8
    x0, u0 = _ex2_point(d1, d2, db, u1, u2)
    A, B = analysis.linearize(ex2, x0, u0)
    A_ref = np.zeros((6, 6))
    A_ref[:3, 3:] = np.eye(3)
    A_ref[3] = [0, 2 * d1 * d2, u2 / (I3 * l2), 0, 0, 0]
    A_ref[4] = [0, ((m3 * l2**2 - I3) * d1**2 + m3 * g * l2) / (m3 * l2**2), u1 / (I3 * l2), 2 * db / l2, 0,
                2 * d1 / l2]
    A_ref[5] = [0, -u1 * l2 / I3, (m3 * d1**2 - K) / m3, -2 * l2 * d2, -2 * l2 * d1, 0]
    B_ref = np.zeros((6, 2))
    B_ref[3, 0], B_ref[4, 1] = 1 / I3, 1 / (m3 * l2**2)
    np.testing.assert_allclose(A, A_ref, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, B_ref, rtol=1e-7, atol=1e-8)
    # minors 4.58-4.59
    det1 = 2 * d2 * u1 / (m3**3 * I3**4 * l2**4)
    det2 = 16 * d1**2 * d2**2 / (m3**3 * I3**3 * l2**4) * (d2 * u1 / I3 - (m3 * d1**2 - K) * db / (m3 * l2))
    np.testing.assert_allclose(analysis.controllability_minor(A, B, (0, 1, 2)), det1, rtol=1e-5)
    np.testing.assert_allclose(analysis.controllability_minor(A, B, (0, 2, 3)), det2, rtol=1e-5)
    minors = analysis.controllability_minors(A, B)
    assert minors[(0, 1, 2)] == pytest.approx(det1, rel=1e-5)
    assert analysis.controllability_rank(A, B) == 6  # locally controllable at an inaccessible pose


RANK_TABLE = [({}, 4), ({"db": 0.7}, 4), ({"u2": 0.7}, 4), ({"d1": 0.7}, 6), ({"d2": 0.7}, 6), ({"u1": 0.7}, 6)]


@pytest.mark.parametrize("method", ["staircase", "psi"])
def test_example2_rank_table(ex2, method):
    got = []
    for kw, _ in RANK_TABLE:
        A, B = analysis.linearize(ex2, *_ex2_point(**kw))
        rank, sv = analysis.controllability_rank(A, B, method=method, return_singular_values=True)
        got.append(rank)
        # the decision has margin: no singular value near the tolerance 1e-7 (noise is ~1e-16)
        lo, hi = (1e-9, 1e-5) if method == "staircase" else (1e-11, 1e-6)
        assert not np.any((sv > lo) & (sv < hi)), sv
    assert got == [r for _, r in RANK_TABLE]
    # both printed minors vanish when only d1 (or only u1) is nonzero, yet the rank is full
    A, B = analysis.linearize(ex2, *_ex2_point(d1=0.7))
    assert abs(analysis.controllability_minor(A, B, (0, 1, 2))) < 1e-12
    assert abs(analysis.controllability_minor(A, B, (0, 2, 3))) < 1e-12


# ------------------------------------------------------------------------------ natural frequencies
def test_compliant_joint_two_inertia_frequencies():
    K, J_link, Jm, N = 400.0, 0.05, 2e-5, 60.0
    J_motor = N**2 * Jm
    link = Link(axis=(0, 0, 1), body=Body(0.0, (0, 0, 0), (0.0, 0.0, J_link)), joint_spring=K,
                actuator=_motor(Jm, N))
    dyn = Dynamics(RobotDescription("two-inertia", (link,), gravity=(0, 0, 0)))
    omega, modes = analysis.natural_frequencies(dyn, [0.3])
    np.testing.assert_allclose(omega, [np.sqrt(K / J_link)], rtol=1e-12)  # motor locked
    A, _ = analysis.linearize(dyn, np.array([0.3, 0.0, 0.0, 0.0]), [0.0])
    lam = np.linalg.eigvals(A)
    np.testing.assert_allclose(np.max(np.abs(lam.imag)), np.sqrt(K * (1 / J_link + 1 / J_motor)), rtol=1e-6)
    np.testing.assert_allclose(lam.real, 0.0, atol=1e-6)  # no damping with torque input


def test_natural_frequencies_three_link_generalized_eigenproblem():
    """Claim C17 with A20 fixed: K phi = omega^2 Lambda2 phi; omega^2 = eig(Lambda2^-1 K) (not negated)."""
    k = {lab: 1e4 * (i + 1) for i, lab in enumerate(ALL8)}
    p = ch4.ThreeLinkParams(stiffness=k)
    dyn = Dynamics(ch4.three_link(ALL8, params=p))
    th = np.radians([17, 40, -65])
    omega, phi = analysis.natural_frequencies(dyn, th)
    L2 = dyn.mass_matrix(np.concatenate([th, np.zeros(8)]))[3:, 3:]
    Kmat = np.diag([k[lab] for lab in ALL8])
    assert np.all(np.diff(omega) > 0) and np.all(omega > 0)
    np.testing.assert_allclose(Kmat @ phi, L2 @ phi * omega**2, rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(np.sort(np.linalg.eigvals(np.linalg.solve(L2, Kmat)).real), omega**2, rtol=1e-9)
    # configuration-dependent; stiffness x 100 scales every frequency x 10 (rigid-limit trend, C16)
    omega_b, _ = analysis.natural_frequencies(dyn, np.radians([17, 90, -65]))
    assert np.max(np.abs(omega_b - omega) / omega) > 1e-3
    omega_s, _ = analysis.natural_frequencies(ch4.three_link(ALL8, params=p).scaled_stiffness(100.0), th)
    np.testing.assert_allclose(omega_s, 10 * omega, rtol=1e-10)


BETA1 = 1.8751040687119611  # first root of 1 + cos(b) cosh(b) = 0


@pytest.mark.parametrize("shapes,n_modes,rtol", [("polynomial", 2, 1e-2), ("polynomial", 3, 1e-2),
                                                 ("beam", 2, 1e-2), ("beam", 3, 1e-2), ("beam", 1, 1e-6)])
def test_clamped_free_link_first_frequency(shapes, n_modes, rtol):
    L, rho, EI = 1.3, 2.7, 150.0
    flex = FlexibleLink(length=L, mass_per_length=rho, EI=EI, n_modes=n_modes, shapes=shapes)
    desc = RobotDescription("one-flexible-link", (Link(axis=(0, 0, 1), flexible=flex),), gravity=(0, 0, 0))
    omega, _ = analysis.natural_frequencies(desc, [0.2])
    exact = BETA1**2 * np.sqrt(EI / (rho * L**4))
    np.testing.assert_allclose(omega[0], exact, rtol=rtol)
    assert omega[0] >= exact * (1 - 1e-9)  # Rayleigh-Ritz bounds from above


# --------------------------------------------------------------------------- quasi-static deflection
def _equilibrium(dyn, theta, theta_d, theta_dd, beta0):
    nt = dyn.nt

    def resid(beta):
        q = np.concatenate([theta, beta])
        qd = np.concatenate([theta_d, np.zeros(dyn.nb)])
        qdd = np.concatenate([theta_dd, np.zeros(dyn.nb)])
        return dyn.inverse_dynamics(q, qd, qdd)[nt:]

    beta = fsolve(resid, beta0, xtol=1e-13)
    # converged: the residual is round-off next to the spring forces it balances
    assert np.linalg.norm(resid(beta)) <= 1e-9 * np.linalg.norm(dyn.model.K @ beta)
    return beta


@pytest.mark.parametrize("moving", [False, True])
def test_quasi_static_deflection_matches_full_equilibrium(moving):
    # The arm is planar in a vertical plane, where the gravity loads do not depend on beta at all; tilt
    # gravity (a base on a slope) so that the static case tests the first-order approximation too.
    gravity = (1.5, -2.0, -9.5)
    theta = np.radians([20.0, 35.0, -50.0])
    theta_d = np.array([0.6, -0.4, 0.8]) if moving else np.zeros(3)
    theta_dd = np.array([1.5, 2.0, -1.0]) if moving else np.zeros(3)
    errs = []
    for k in (1e6, 1e7):
        dyn = Dynamics(ch4.three_link(ALL8, params=ch4.ThreeLinkParams(stiffness=k, gravity=gravity)))
        bqs = analysis.quasi_static_deflection(dyn, theta, theta_d, theta_dd)
        beq = _equilibrium(dyn, theta, theta_d, theta_dd, bqs)
        assert np.linalg.norm(bqs) > 1e-6
        errs.append(np.linalg.norm(bqs - beq) / np.linalg.norm(beq))
    assert errs[0] < 1e-3
    # first-order agreement: the residual error is O(beta), so 10x stiffer springs give ~10x less
    assert 5 < errs[0] / errs[1] < 20, errs


def test_quasi_static_deflection_static_gravity_sign():
    """A horizontal cantilevered arm sags downward: z-translations of link 2 and 3 tips go to -Z."""
    dyn = Dynamics(ch4.three_link(("y2", "y3"), params=ch4.ThreeLinkParams(stiffness=1e5)))
    b = analysis.quasi_static_deflection(dyn, [0.0, 0.0, 0.0])
    # at theta = 0 the y2, y3 axes are +Z (frame 2 = Rot(X, 90) of frame 1): deflection is negative
    assert np.all(b < 0)
    p = ch4.ThreeLinkParams()
    m2, m3, m4 = p.masses[1:]
    np.testing.assert_allclose(b, [-(m3 + m4) * 9.81 / 1e5, -m4 * 9.81 / 1e5], rtol=1e-10)
