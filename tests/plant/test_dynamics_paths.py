"""The two dynamics paths agree (design §3.2, §5): the report's influence-coefficient Lagrange form
(:mod:`plant.lagrange`, G/H functions, eqs 2.27/2.49) and recursive Newton-Euler / composite-rigid-body
in spatial algebra (:mod:`plant.rnea`, Featherstone RBDA ch. 5-6).

Cases are random chains (mixed R/P joints, random placements, axes and full SPD inertias, with or without
joint springs, translation/rotation link springs at random points and assumed-mode flexible links) plus a
hand-checked planar double pendulum. More descriptions (e.g. the presets) plug in through ``EXTRA_CASES``
or by calling :func:`check_paths_agree` on any :class:`~plant.description.RobotDescription`.
"""
from __future__ import annotations

from typing import Callable

import numpy as np
import pytest

from plant import lagrange, rnea
from plant.description import Body, FlexibleLink, Link, RobotDescription, Spring, axis_angle
from plant.dynamics import Dynamics
from plant.model import Model

RTOL = 1e-9
SEED = 20240611


# ------------------------------------------------------------------------------------ random chains
def _unit(rng) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _rotation(rng) -> np.ndarray:
    return axis_angle(_unit(rng), rng.uniform(-np.pi, np.pi))


def _spd(rng, scale=0.05) -> np.ndarray:
    """A random full (non-diagonal) symmetric positive-definite inertia."""
    A = rng.normal(size=(3, 3)) * scale
    S = A @ A.T + 0.1 * scale**2 * np.eye(3)
    return 0.5 * (S + S.T)


def _body(rng) -> Body:
    return Body(mass=rng.uniform(0.2, 3.0), com=tuple(rng.normal(size=3) * 0.2), inertia=_spd(rng))


def _spring(rng, kind: str) -> Spring:
    return Spring(kind, tuple(_unit(rng)), rng.uniform(10.0, 1e3), position=tuple(rng.normal(size=3) * 0.4))


def _flexible(rng) -> FlexibleLink:
    shapes = ("polynomial", "report", "beam")[rng.integers(3)]
    n_modes = int(rng.integers(1, 3 if shapes == "report" else 4))
    bending = (("y",), ("z",), ("y", "z"))[rng.integers(3)]
    return FlexibleLink(length=rng.uniform(0.3, 1.2), mass_per_length=rng.uniform(0.2, 2.0),
                        EI=rng.uniform(1.0, 50.0), EI_z=rng.uniform(1.0, 50.0), n_modes=n_modes, bending=bending,
                        shapes=shapes, quadrature_points=int(rng.integers(n_modes + 2, n_modes + 7)))


def random_description(rng: np.random.Generator, n_joints: int, springs: bool = False, flexible: bool = False,
                       payload: bool = True, name: str = "random") -> RobotDescription:
    """A random serial chain of ``n_joints`` joints for cross-checking dynamics paths.

    Every link has a random joint type (R/P), unit axis, placement rotation and translation, and a rigid
    body with random mass, CoM and full SPD inertia; gravity is a random vector of norm 9.81.
    ``springs=True`` adds a joint spring on about half the joints (at least one) and 0-2 link springs per
    link, with at least one translation and one rotation spring in the chain, each along a random axis
    through a random point. ``flexible=True`` makes one random link an assumed-mode link (random shapes,
    bending directions, number of modes and quadrature points); its children are placed at its tip.
    """
    types = rng.choice(["R", "P"], size=n_joints)
    types[rng.integers(n_joints)] = "R"  # at least one revolute joint (rotations matter most)
    flex_link = int(rng.integers(n_joints)) if flexible else -1
    joint_spring_links = set(np.flatnonzero(rng.random(n_joints) < 0.5)) if springs else set()
    if springs and not joint_spring_links:
        joint_spring_links = {int(rng.integers(n_joints))}
    forced = {}
    if springs:
        forced = {int(rng.integers(n_joints)): "translation"}
        k = int(rng.integers(n_joints))
        forced[k] = "both" if forced.get(k) else "rotation"
    links = []
    prev_flex = None
    for j in range(n_joints):
        link_springs = []
        if springs:
            kinds = {"translation": ["translation"], "rotation": ["rotation"],
                     "both": ["translation", "rotation"]}.get(forced.get(j, ""), [])
            kinds += list(rng.choice(["translation", "rotation"], size=rng.integers(0, 2)))
            link_springs = [_spring(rng, str(k)) for k in kinds]
        translation = rng.normal(size=3) * 0.4
        if prev_flex is not None:
            translation[0] += prev_flex.length  # sit at the flexible link's tip
        flex = _flexible(rng) if j == flex_link else None
        links.append(Link(
            name=f"link{j + 1}", joint_type=str(types[j]), axis=tuple(_unit(rng)),
            placement_translation=tuple(translation), placement_rotation=_rotation(rng), body=_body(rng),
            joint_spring=rng.uniform(50.0, 500.0) if j in joint_spring_links else None,
            springs=tuple(link_springs), flexible=flex, tip=tuple(rng.normal(size=3) * 0.4)))
        prev_flex = flex
    return RobotDescription(name, tuple(links), payload=_body(rng) if payload else None,
                            gravity=tuple(9.81 * _unit(rng)))


def random_state(model: Model, rng: np.random.Generator, beta_scale: float = 0.3):
    """q (theta ~ N(0, 1), beta ~ N(0, beta_scale)), qd ~ N(0, 1), qdd ~ N(0, 1)."""
    q = rng.normal(size=model.nq)
    q[model.n_theta:] *= beta_scale
    return q, rng.normal(size=model.nq), rng.normal(size=model.nq)


def _random_specs(n_cases: int = 20) -> list[tuple[str, Callable[[], RobotDescription]]]:
    """(id, factory) of the random chains: 2-8 joints crossed with {rigid, springs} x {rigid, flexible}."""
    seeds = np.random.SeedSequence(SEED).spawn(n_cases)
    specs = []
    for i, ss in enumerate(seeds):
        n_joints = 2 + i % 7
        springs, flexible = bool(i % 2), bool((i // 2) % 2)
        tag = f"chain{i:02d}-{n_joints}j" + ("-springs" if springs else "") + ("-flex" if flexible else "")

        def factory(ss=ss, n=n_joints, s=springs, f=flexible, tag=tag):
            return random_description(np.random.default_rng(ss), n, springs=s, flexible=f, name=tag)
        specs.append((tag, factory))
    return specs


# The lead adds the presets here, e.g. [(name, lambda name=name: presets.load(name)) for name in PRESETS].
EXTRA_CASES: list[tuple[str, Callable[[], RobotDescription]]] = []

CASES = _random_specs() + EXTRA_CASES


def cases(specs=None):
    return [pytest.param(factory, id=name) for name, factory in (CASES if specs is None else specs)]


def _rel(a, b) -> float:
    a, b = np.asarray(a), np.asarray(b)
    return float(np.linalg.norm(a - b) / max(np.linalg.norm(b), 1e-300))


# ------------------------------------------------------------------------------------ the checks
def check_paths_agree(desc: RobotDescription, rng: np.random.Generator, n_states: int = 3, rtol: float = RTOL):
    """crba vs mass_matrix, nonlinear_effects vs nonlinear_effects, rnea vs M qdd + f, at random states.

    Usable on any description (the presets, a file): raises AssertionError naming the failing quantity.
    """
    model = Model(desc)
    data = model.create_data()
    for _ in range(n_states):
        q, qd, qdd = random_state(model, rng)
        M_l = lagrange.mass_matrix(model, data, q)
        f_l = lagrange.nonlinear_effects(model, data, q, qd)
        M_r = rnea.crba(model, q)
        f_r = rnea.nonlinear_effects(model, q, qd)
        tau = rnea.rnea(model, q, qd, qdd)
        assert _rel(M_r, M_l) < rtol, f"{desc.name}: crba vs lagrange.mass_matrix: {_rel(M_r, M_l):.2e}"
        assert _rel(f_r, f_l) < rtol, f"{desc.name}: nonlinear_effects: {_rel(f_r, f_l):.2e}"
        assert _rel(tau, M_l @ qdd + f_l) < rtol, f"{desc.name}: rnea vs M qdd + f: {_rel(tau, M_l @ qdd + f_l):.2e}"
        assert _rel(tau, M_r @ qdd + f_r) < rtol, f"{desc.name}: rnea vs its own crba/nle"
        assert np.array_equal(M_r, M_r.T)


@pytest.mark.parametrize("factory", cases())
def test_rnea_crba_match_lagrange(factory):
    desc = factory()
    check_paths_agree(desc, np.random.default_rng([SEED, len(desc.links), desc.n_beta]))


@pytest.mark.parametrize("factory", cases())
def test_crba_columns_are_unit_acceleration_rnea(factory):
    """Within the RNEA path: M e_k = rnea(q, 0, e_k) without gravity; g(q) = rnea(q, 0, 0); gravity=False
    removes exactly g(q)."""
    model = Model(factory())
    rng = np.random.default_rng(SEED + 1)
    q, qd, qdd = random_state(model, rng)
    M = rnea.crba(model, q)
    zero = np.zeros(model.nq)
    cols = np.column_stack([rnea.rnea(model, q, zero, e, gravity=False) for e in np.eye(model.nq)])
    assert _rel(cols, M) < RTOL
    g = rnea.gravity_forces(model, q)
    assert _rel(g, rnea.rnea(model, q, zero, zero)) < 1e-14
    assert _rel(rnea.rnea(model, q, qd, qdd, gravity=False), rnea.rnea(model, q, qd, qdd) - g) < RTOL


@pytest.mark.parametrize("factory", cases(_random_specs()[::3]))
def test_gravity_forces_are_the_potential_gradient(factory):
    """g(q) = dPE/dq by central differences of the gravity potential (an oracle independent of both paths)."""
    model = Model(factory())
    data = model.create_data()
    rng = np.random.default_rng(SEED + 2)
    q, _, _ = random_state(model, rng)
    h = 1e-6
    grad = np.array([(lagrange.gravity_potential(model, data, q + h * e)
                      - lagrange.gravity_potential(model, data, q - h * e)) / (2 * h) for e in np.eye(model.nq)])
    assert _rel(rnea.gravity_forces(model, q), grad) < 1e-7


def test_random_cases_cover_the_features():
    """The random set really contains what it claims: R and P joints, full inertias, joint springs,
    translation and rotation link springs, flexible links whose modes sit in several tree branches, and
    chains of 2 to 8 joints."""
    descs = [factory() for _, factory in _random_specs()]
    links = [link for d in descs for link in d.links]
    assert {link.joint_type for link in links} == {"R", "P"}
    assert all(np.count_nonzero(np.asarray(link.body.inertia) - np.diag(np.diag(link.body.inertia))) for link in links)
    assert any(link.joint_spring is not None for link in links)
    kinds = {s.kind for link in links for s in link.springs}
    assert kinds == {"translation", "rotation"}
    assert any(np.linalg.norm(s.position) > 0 for link in links for s in link.springs)
    assert {len(d.links) for d in descs} == set(range(2, 9))
    n_multi = 0
    for d in descs:
        model = Model(d)
        carriers = np.bincount(model.entry_coord, minlength=model.nq)
        n_multi += int(np.any(carriers > 1))
        if any(link.flexible is not None for link in d.links):
            assert np.any(carriers > 1), d.name
            assert any(s.kind == "points" for s in model.segments)
    assert n_multi >= 5


@pytest.mark.parametrize("factory", cases(_random_specs()[1::4]))
def test_dynamics_facade_backends_agree(factory):
    """Dynamics(backend="rnea") and Dynamics(backend="lagrange") give the same forward/inverse dynamics
    (springs, rotor inertia: none here, and the facade's own terms are shared)."""
    desc = factory()
    dl, dr = Dynamics(desc, backend="lagrange"), Dynamics(desc, backend="rnea")
    rng = np.random.default_rng(SEED + 3)
    q, qd, qdd = random_state(dl.model, rng)
    assert _rel(dr.inverse_dynamics(q, qd, qdd), dl.inverse_dynamics(q, qd, qdd)) < RTOL
    M = dl.mass_matrix(q)
    if np.linalg.cond(M) < 1e8:  # joint springs without rotor inertia leave the tree M singular
        tau = rng.normal(size=dl.nt)
        assert _rel(dr.forward_dynamics(q, qd, tau=tau), dl.forward_dynamics(q, qd, tau=tau)) < 1e-7


@pytest.mark.parametrize("factory", cases(_random_specs()[2::4]))
def test_leaf_batching_does_not_change_results(factory, monkeypatch):
    """plant.rnea handles leaf segments in one batched step when there are enough of them; the plain
    recursion over every segment must give the same numbers."""
    desc = factory()
    rng = np.random.default_rng(SEED + 6)
    model = Model(desc)
    q, qd, qdd = random_state(model, rng)
    results = []
    for threshold in (1, 10**9):  # batch every leaf / loop over every segment
        monkeypatch.setattr(rnea, "_MIN_BATCHED_LEAVES", threshold)
        model = Model(desc)  # a fresh model: the compiled tree is cached per Model object
        assert (len(rnea._tree(model).leaves) > 0) == (threshold == 1)
        results.append((rnea.crba(model, q), rnea.rnea(model, q, qd, qdd)))
    assert _rel(results[0][0], results[1][0]) < 1e-13
    assert _rel(results[0][1], results[1][1]) < 1e-13


def test_mass_and_nle_is_crba_and_nle():
    model = Model(CASES[3][1]())
    rng = np.random.default_rng(SEED + 4)
    q, qd, _ = random_state(model, rng)
    M, f = rnea.mass_and_nle(model, q, qd)
    assert np.array_equal(M, rnea.crba(model, q))
    assert np.array_equal(f, rnea.nonlinear_effects(model, q, qd))


def test_state_shapes_are_checked():
    model = Model(CASES[0][1]())
    with pytest.raises(ValueError, match="qd must have shape"):
        rnea.rnea(model, np.zeros(model.nq), np.zeros(model.nq + 1), np.zeros(model.nq))


# ------------------------------------------------------------------------ hand-checked: double pendulum
M1, M2, L1, LC1, LC2, I1, I2, G = 1.3, 0.7, 0.9, 0.4, 0.35, 0.05, 0.02, 9.81


def double_pendulum() -> RobotDescription:
    """Planar R-R pendulum in the x-y plane, joints about z, gravity along -y, angles from the x axis.

    The inertias have different Ixx, Iyy (which must not matter for motion about z).
    """
    l1 = Link(axis=(0, 0, 1), body=Body(M1, (LC1, 0, 0), (0.011, 0.047, I1)))
    l2 = Link(axis=(0, 0, 1), placement_translation=(L1, 0, 0), body=Body(M2, (LC2, 0, 0), (0.003, 0.021, I2)))
    return RobotDescription("double-pendulum", (l1, l2), gravity=(0, -G, 0))


def double_pendulum_closed_form(q, qd, qdd):
    """M(q), c(q, qd), g(q) of the textbook double pendulum (e.g. Spong, Hutchinson, Vidyasagar §7.3)."""
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    m11 = I1 + I2 + M1 * LC1**2 + M2 * (L1**2 + LC2**2 + 2 * L1 * LC2 * c2)
    m12 = I2 + M2 * (LC2**2 + L1 * LC2 * c2)
    m22 = I2 + M2 * LC2**2
    M = np.array([[m11, m12], [m12, m22]])
    h = M2 * L1 * LC2 * s2
    c = np.array([-h * (2 * qd[0] * qd[1] + qd[1] ** 2), h * qd[0] ** 2])
    g = G * np.array([(M1 * LC1 + M2 * L1) * np.cos(q[0]) + M2 * LC2 * np.cos(q[0] + q[1]),
                      M2 * LC2 * np.cos(q[0] + q[1])])
    return M, c, g


@pytest.mark.parametrize("path", ["lagrange", "rnea"])
def test_double_pendulum_closed_form(path):
    model = Model(double_pendulum())
    data = model.create_data()
    rng = np.random.default_rng(SEED + 5)
    for _ in range(5):
        q, qd, qdd = rng.uniform(-np.pi, np.pi, 2), rng.normal(size=2) * 2, rng.normal(size=2)
        M, c, g = double_pendulum_closed_form(q, qd, qdd)
        zero = np.zeros(2)
        if path == "lagrange":
            Mp = lagrange.mass_matrix(model, data, q)
            gp = lagrange.nonlinear_effects(model, data, q, zero)
            cp = lagrange.nonlinear_effects(model, data, q, qd) - gp
            taup = Mp @ qdd + cp + gp
        else:
            Mp = rnea.crba(model, q)
            gp = rnea.gravity_forces(model, q)
            cp = rnea.nonlinear_effects(model, q, qd) - gp
            taup = rnea.rnea(model, q, qd, qdd)
            assert np.allclose(rnea.rnea(model, q, qd, qdd, gravity=False), M @ qdd + c, rtol=0, atol=1e-12)
        assert np.allclose(Mp, M, rtol=0, atol=1e-13)
        assert np.allclose(cp, c, rtol=0, atol=1e-12)
        assert np.allclose(gp, g, rtol=0, atol=1e-12)
        assert np.allclose(taup, M @ qdd + c + g, rtol=0, atol=1e-12)
