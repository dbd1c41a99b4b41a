"""The numpy kernels against slow straightforward forms (speed work, issue 17).

plant.kinematics / plant.lagrange are written for few numpy calls (ufuncs with out=, one product for all local
transforms, flat gathers into the G layout, a single proximal matrix for chains, the facade's force as one
product). Here every piece is compared with its definition evaluated the plain way (a Python walk over the
segments with screw_exp, np.cross per body and coordinate, the per-body proximal relation, the facade's
assemble-and-solve path) on random chains with springs and assumed-mode links and on the presets.
"""
from __future__ import annotations

import threading

import numpy as np
import pytest

from plant import kinematics, lagrange
from plant.dynamics import Dynamics
from plant.model import Model
from plant.presets import preset
from tests.plant.test_dynamics_paths import CASES, random_state

SPECS = CASES[::3]
PRESETS = ("ch6-6link", "t3776-case2", "twolink-flexible")
TOL = 1e-13


def _models():
    return [pytest.param(f, id=name) for name, f in SPECS] + \
        [pytest.param(lambda n=n: preset(n), id=n) for n in PRESETS]


def _walk_frames(model: Model, q: np.ndarray) -> np.ndarray:
    """World frames of every segment by the definition F_s = F_parent [R0 p0] exp(q [w; u]) (screws) or
    F_parent [R0, p0 + R0 T q] (points), one segment at a time."""
    F = np.zeros((len(model.segments), 4, 4))
    for s, seg in enumerate(model.segments):
        A0 = np.eye(4)
        A0[:3, :3], A0[:3, 3] = seg.R0, seg.p0
        local = np.eye(4)
        if seg.kind == "screw":
            R, p = kinematics.screw_exp(np.asarray(seg.w, float), np.asarray(seg.u, float), float(q[seg.coords[0]]))
            local[:3, :3], local[:3, 3] = R, p
        else:
            local[:3, 3] = seg.T @ q[list(seg.coords)]
        F[s] = (np.eye(4) if seg.parent < 0 else F[seg.parent]) @ A0 @ local
    return F


@pytest.mark.parametrize("factory", _models())
def test_frames_and_g_functions_equal_their_definitions(factory):
    model = Model(factory())
    data = model.create_data()
    rng = np.random.default_rng(7)
    for _ in range(3):
        q, _, _ = random_state(model, rng)
        kinematics.kinematics(model, data, q)
        F = _walk_frames(model, q)
        scale = max(1.0, float(np.max(np.abs(F))))
        np.testing.assert_allclose(data.Tw[:-1], F, rtol=0, atol=TOL * scale)
        # world screw of every entry: w = R w_local, v0 = R u - w x p (screws); v0 = R_parent R0 T[:, col]
        for e, (s, c, col) in enumerate(model.entries):
            seg = model.segments[s]
            if seg.kind == "screw":
                R, p = F[s, :3, :3], F[s, :3, 3]
                w = R @ seg.w
                v0 = R @ seg.u - np.cross(w, p)
            else:
                Rp = np.eye(3) if seg.parent < 0 else F[seg.parent, :3, :3]
                w, v0 = np.zeros(3), Rp @ seg.R0 @ seg.T[:, col]
            np.testing.assert_allclose(data.entry_w[e], w, rtol=0, atol=TOL * scale)
            np.testing.assert_allclose(data.entry_v0[e], v0, rtol=0, atol=TOL * scale)
        # TG (Table 2.1) and RG (Table 2.2) per body and coordinate
        for b, body in enumerate(model.bodies):
            x = F[body.segment, :3, :3] @ body.com + F[body.segment, :3, 3]
            np.testing.assert_allclose(data.body_x[b], x, rtol=0, atol=TOL * scale)
            for c in range(model.nq):
                e = model.body_entry[b, c]
                w, v0 = (data.entry_w[e], data.entry_v0[e]) if e >= 0 else (np.zeros(3), np.zeros(3))
                np.testing.assert_allclose(data.RG[b, :, c], w, rtol=0, atol=0)
                np.testing.assert_allclose(data.TG[b, :, c], v0 + np.cross(w, x), rtol=0, atol=TOL * scale)


@pytest.mark.parametrize("factory", _models())
def test_chain_proximal_matrix_equals_the_per_body_relation(factory, monkeypatch):
    model = Model(factory())
    U = model.chain_proximal
    if U is not None:  # then it is the per-body relation restricted to each body's path
        on = model.body_mask.astype(float)
        np.testing.assert_array_equal(U[None] * on[:, :, None] * on[:, None, :], model.proximal_f)
    data = model.create_data()
    rng = np.random.default_rng(3)
    q, qd, _ = random_state(model, rng)
    kinematics.kinematics(model, data, q)
    aT, aR = kinematics.bias_accelerations(model, data, qd)
    monkeypatch.setattr(model, "chain_proximal", None)
    bT, bR = kinematics.bias_accelerations(model, data, qd)
    for a, b in ((aT, bT), (aR, bR)):
        np.testing.assert_allclose(a, b, rtol=0, atol=TOL * max(1.0, float(np.max(np.abs(b)))))


def test_chain_proximal_is_not_used_for_trees_of_points():
    # an assumed-mode link carries its coordinates through several segments: no single order
    assert Model(preset("twolink-flexible")).chain_proximal is None
    assert Model(preset("ch6-6link")).chain_proximal is not None


@pytest.mark.parametrize("factory", _models())
def test_numpy_lean_path_equals_the_assemble_and_solve_path(factory):
    # Dynamics[lagrange]: the force as one product and I* factored in place, against the facade's general
    # path (a zero tau_ext takes it: passive forces and inputs added one by one, then the solve)
    dyn = Dynamics(factory(), backend="lagrange")
    nt, nq = dyn.nt, dyn.nq
    rng = np.random.default_rng(11)
    zero = np.zeros(nq)
    for _ in range(5):
        q, qd, _ = random_state(dyn.model, rng, beta_scale=0.01)
        x = np.concatenate((q, qd))
        u = rng.normal(size=nt) * 10
        for kw in (dict(tau=u), dict(voltage=u), {}):
            try:
                plain = dyn.state_derivative(x, tau_ext=zero, **kw)
            except np.linalg.LinAlgError:  # a random chain with a singular I* here: both paths must say so
                with pytest.raises(np.linalg.LinAlgError):
                    dyn.state_derivative(x, **kw)
                continue
            lean = dyn.state_derivative(x, **kw)
            assert np.linalg.norm(lean - plain) <= 1e-12 * np.linalg.norm(plain), kw
            np.testing.assert_array_equal(dyn.forward_dynamics(q, qd, **kw), lean[nq:])


def test_numpy_lean_path_solves_an_indefinite_inertia_by_lu(monkeypatch):
    # dposv fails on a matrix that is not positive definite; the lean path then solves by LU like the
    # general path (here: I* with its sign flipped, still regular)
    dyn = Dynamics(preset("ch6-6link"), backend="lagrange")
    real = lagrange.mass_and_nle

    def flipped(model, data, q, qd):
        M, f = real(model, data, q, qd)
        return -M, f
    monkeypatch.setattr(lagrange, "mass_and_nle", flipped)
    rng = np.random.default_rng(5)
    q, qd = rng.uniform(-1, 1, dyn.nq) * 0.1, rng.normal(size=dyn.nq)
    u = rng.normal(size=dyn.nt)
    M, f = flipped(dyn.model, dyn.model.create_data(), q, qd)
    rhs = dyn.generalized_input(voltage=u) - f - dyn.passive_forces(q, qd, motors=True)
    expected = np.linalg.solve(M + dyn._armature_diag, rhs)
    got = dyn.forward_dynamics(q, qd, voltage=u)
    assert np.linalg.norm(got - expected) <= 1e-12 * np.linalg.norm(expected)


def test_tip_position_work_data_is_per_model_and_thread():
    a, b = Model(preset("ch6-6link")), Model(preset("t3776-case2"))
    rng = np.random.default_rng(2)
    qa, qb = rng.normal(size=a.nq), rng.normal(size=b.nq)
    ref_a, ref_b = kinematics.tip_position(a, qa, a.create_data()), kinematics.tip_position(b, qb, b.create_data())
    for _ in range(2):  # interleaved models share no work array
        np.testing.assert_array_equal(kinematics.tip_position(a, qa), ref_a)
        np.testing.assert_array_equal(kinematics.tip_position(b, qb), ref_b)
    mine = kinematics._work_data(a)
    other = []
    t = threading.Thread(target=lambda: other.append(kinematics._work_data(a)))
    t.start()
    t.join()
    assert other[0] is not mine
