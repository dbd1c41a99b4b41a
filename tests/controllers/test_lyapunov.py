"""The Ch. 5 Lyapunov controllers (report seed 002_28ef8c0aea08b32c.txt; reference controllers-ch5.md).

Expected values from the source: gains C1/C2 (L2672-L2674, L2943), printed P blocks C3/C4/C5 (L2702, L2947,
L3213-L3217), Table 5.3 actuator rows (L2626-L2633) for J = N^2 J_m, claims C7 (L2641-L2664), C9
(L2548-L2556), C10 (L2516-L2542) and C11 (L2402-L2408).
"""
import numpy as np
import pytest
from scipy.integrate import simpson

from controllers.base import Measurement, Reference
from controllers.lyapunov import (
    LyapunovError,
    LyapunovModifiedController,
    LyapunovProjectionController,
    ProjectionLawError,
    t3776_case_controller,
)
from controllers.trajectory import table_trajectory
from plant.dynamics import Dynamics
from plant.integrators import rk4_step
from plant.presets import preset

# Table 5.3: rotor inertia (1e-3 kg m^2) and gear ratio per joint -> J = N^2 J_m (eq 3.56).
TABLE53_JM = np.array([4.2, 2.1, 2.1, 1.3, 1.3, 0.8]) * 1e-3
TABLE53_N = np.array([100.0, 100.0, 100.0, 80.0, 30.0, 10.0])


def _state(case_nb, rng, scale=0.05):
    quintic, theta0 = table_trajectory("t3776")
    th = theta0 + rng.normal(scale=scale, size=6)
    m = Measurement(th, rng.normal(scale=scale, size=6), rng.normal(scale=1e-3, size=case_nb),
                    rng.normal(scale=1e-2, size=case_nb))
    t = 1.3
    r = Reference(*quintic.evaluate(t))
    return t, m, r


def _closed_loop_rhs(plant: Dynamics, ctrl, reference):
    nt, nb, nq = plant.nt, plant.nb, plant.nq

    def rhs(t, x):
        m = Measurement.from_state(x[: 2 * nq], nt, nb)
        r = reference(t)
        out = ctrl.output(t, x[2 * nq:], m, r)
        qdd = plant.forward_dynamics(x[:nq], x[nq:2 * nq], voltage=out.voltage)
        return np.concatenate([x[nq:2 * nq], qdd, ctrl.derivative(t, x[2 * nq:], m, r)])

    return rhs


def _e_dot(ctrl, x, dx, r):
    """de/dt from the closed-loop state derivative: [e2; [theta'' - theta_r''; beta'']; -e1]."""
    nt, nq = ctrl.n_theta, ctrl.n_theta + ctrl.n_beta
    e1d = np.concatenate([x[nq:nq + nt] - r.theta_dot, x[nq + nt:2 * nq]])
    e2d = np.concatenate([dx[nq:nq + nt] - r.theta_ddot, dx[nq + nt:2 * nq]])
    return np.concatenate([e1d, e2d, dx[2 * nq:]])


# ----------------------------------------------------------------------------------- design numbers
def test_case_gains_and_printed_p():
    c1 = t3776_case_controller(1)
    np.testing.assert_allclose([c1.kp[0], c1.kv[0], c1.ki[0]], [-81, -16, 126])  # C1
    n = 12
    blk = lambda P, i, j: np.diag(P[i * n:(i + 1) * n, j * n:(j + 1) * n])  # noqa: E731
    # C3: printed Case 1 P2, P4, P5 (nominal, vibratory), the blocks the law uses online.
    for (i, j), nom, vib in [((0, 1), 824.4, 1.56), ((1, 1), 82.78, 0.16), ((1, 2), -396.8, -0.40)]:
        d = blk(c1.P, i, j)
        np.testing.assert_allclose(d[:6], nom, rtol=2e-3)
        np.testing.assert_allclose(d[6:], vib, rtol=2e-2, atol=6e-3)
    c2 = t3776_case_controller(2)
    np.testing.assert_allclose([c2.kp[0], c2.kv[0], c2.ki[0], c2.kp[-1], c2.kv[-1], c2.ki[-1]],
                               [-47, -12, 60, -11, -6, 6])  # C2
    n = 13
    for (i, j), nom, vib in [((0, 1), 654.8, 0.15), ((1, 1), 262.9, 0.11), ((1, 2), -833.3, -0.08)]:
        d = blk(c2.P, i, j)
        np.testing.assert_allclose(d[:6], nom, rtol=2e-3)  # C4
        np.testing.assert_allclose(d[6:], vib, rtol=2e-2, atol=6e-3)
    # C5: run 3b multiplies the vibratory Q, hence the vibratory P, by 100 (printed P1 vib: 200).
    c3 = t3776_case_controller(3)
    c3b = t3776_case_controller(3, improper_p=True)
    np.testing.assert_allclose(blk(c3b.P, 0, 0)[6:], 100.0 * blk(c3.P, 0, 0)[6:], rtol=1e-12)
    np.testing.assert_allclose(blk(c3b.P, 0, 0)[6:], 200.0, rtol=5e-3)
    np.testing.assert_allclose(blk(c3b.P, 0, 0)[:6], blk(c3.P, 0, 0)[:6], rtol=1e-12)
    assert c1.c_star == "right_inverse" and c2.c_star == "zero" and c3.c_star == "zero"
    with pytest.raises(ValueError, match="Case 3"):
        t3776_case_controller(2, improper_p=True)


# ------------------------------------------------------------------------------------- Case 1 (C7)
def test_case1_identities_used_by_the_controller():
    ctrl = t3776_case_controller(1)
    J = TABLE53_N**2 * TABLE53_JM  # 42, 21, 21, 8.32, 1.17, 0.08 kg m^2
    rng = np.random.default_rng(3)
    t, m, r = _state(6, rng)
    terms = ctrl.evaluate(t, rng.normal(scale=1e-2, size=12), m, r)
    mod = terms.model
    np.testing.assert_allclose(mod.A1, np.diag(1.0 / J), rtol=1e-9, atol=1e-12)  # A1 = J^-1
    np.testing.assert_allclose(mod.C, -np.diag(1.0 / J), rtol=1e-9, atol=1e-12)  # C = -J^-1
    np.testing.assert_allclose(terms.C_star, -np.diag(J), rtol=1e-9, atol=1e-9)  # C+ = -J (§11.1)
    # A2 = Lambda1'^-1 + J^-1, Lambda1' the link part of Lambda1.
    Lam1p = mod.M[:6, :6] - np.diag(J)
    np.testing.assert_allclose(mod.A2, np.linalg.inv(Lam1p) + np.diag(1.0 / J), rtol=1e-8)
    # The law reduces to u = f1 + J u1 - J u2 + u3 (eq 5.69).
    np.testing.assert_allclose(terms.u, mod.f1 + J * terms.u1 - J * terms.u2 + terms.u3, rtol=1e-9)


def test_right_inverse_refused_when_n_beta_exceeds_n_theta():
    base = t3776_case_controller(2)
    with pytest.raises(LyapunovError, match=r"n_beta = 7 > n_theta = 6"):
        LyapunovModifiedController(preset("t3776-case2", payload_mass=68.0), base.kp, base.kv, base.ki,
                                   (np.diag(base.Q)[:13], np.diag(base.Q)[13:26], np.diag(base.Q)[26:]),
                                   c_star="right_inverse")


# ------------------------------------------------------------------------------------------ C9, C10
@pytest.mark.parametrize("case", [1, 2])
def test_exact_model_gives_the_ideal_rate_and_the_s_projector(case):
    """V' = -e'Qe at a state when the model is the plant (C10, pointwise), and C9's S identities."""
    ctrl = t3776_case_controller(case, assumed_payload=91.0)
    plant = Dynamics(preset(f"t3776-case{case}", payload_mass=91.0))
    rng = np.random.default_rng(case)
    t, m, r = _state(ctrl.n_beta, rng)
    xc = rng.normal(scale=1e-2, size=ctrl.n_states)
    terms = ctrl.evaluate(t, xc, m, r)
    assert not terms.guard
    q = np.concatenate([m.theta, m.beta])
    qd = np.concatenate([m.theta_dot, m.beta_dot])
    qdd = plant.forward_dynamics(q, qd, voltage=terms.u / plant.model.Kt)
    e = terms.e
    n = ctrl.n_states
    e_dot = np.concatenate([e[n:2 * n], qdd - np.concatenate([r.theta_ddot, np.zeros(ctrl.n_beta)]), -e[:n]])
    vdot = 2.0 * e @ ctrl.P @ e_dot
    assert vdot == pytest.approx(ctrl.ideal_rate(e), rel=1e-9)
    assert float(terms.eta @ terms.u3) == pytest.approx(-terms.mu, rel=1e-12)  # eq 5.56
    S = LyapunovModifiedController.s_matrix(terms)
    np.testing.assert_allclose(S @ S, S, atol=1e-12 * np.abs(S).max())
    np.testing.assert_allclose(terms.v @ (np.eye(n) - S), 0.0, atol=1e-9 * np.abs(terms.v).max())
    target = np.concatenate([terms.u1, terms.u2])
    np.testing.assert_allclose(qdd, target + (np.eye(n) - S) @ terms.gamma, rtol=1e-7,
                               atol=1e-8 * np.abs(qdd).max())
    # With a payload error the identity does not hold (the test can fail). In Case 1 the motor side does
    # not see the payload (f1 - f2 = D theta' + Kc theta), only beta'' does, weighted by the small vibratory
    # P entries, so the mismatch there is small (about 1e-7 relative), still 100 times the tolerance above.
    wrong = Dynamics(preset(f"t3776-case{case}", payload_mass=227.0))
    qdd_w = wrong.forward_dynamics(q, qd, voltage=terms.u / plant.model.Kt)
    e_dot_w = np.concatenate([e[n:2 * n], qdd_w - np.concatenate([r.theta_ddot, np.zeros(ctrl.n_beta)]),
                              -e[:n]])
    assert abs(2.0 * e @ ctrl.P @ e_dot_w - ctrl.ideal_rate(e)) > 5e-8 * abs(ctrl.ideal_rate(e))


def test_lyapunov_identity_along_a_closed_loop_run():
    """C10 on t3776-case2: plant and controller (68 kg in both) in one RK4 ODE from the Table 5.4 start.

    The interval is the first 0.5 ms after the release: with mu > 0 the minimum-norm u3 (eq 5.60) drives
    eta to 0 in finite time (d|eta|^2/dt contains -2 mu eta'G eta/|eta|^2, G = [A1' C'] P4 [A1; C] > 0);
    on this arm eta'eta falls from 8e4 to ~2e2 near 0.8 ms, and from then on the loop has a mode near
    -5e6 1/s that this fixed 20 us RK4 step cannot follow. The converged continuous reference keeps the
    identity up to eta = 0 at 0.113 s (tests/harness/test_continuous_reference.py).
    """
    ctrl = t3776_case_controller(2, assumed_payload=68.0)
    plant = Dynamics(preset("t3776-case2", payload_mass=68.0))
    quintic, theta0 = table_trajectory("t3776")
    reference = lambda t: Reference(*quintic.evaluate(t))  # noqa: E731
    rhs = _closed_loop_rhs(plant, ctrl, reference)
    nq = 13
    x = np.concatenate([theta0, np.zeros(7), np.zeros(nq), ctrl.initial_state()])
    h, steps = 2e-5, 25
    times, V, rate, ideal, eta_sq = [], [], [], [], []
    for k in range(steps + 1):
        t = k * h
        r = reference(t)
        m = Measurement.from_state(x[:2 * nq], 6, 7)
        e = ctrl.error_vector(x[2 * nq:], m, r)
        dx = rhs(t, x)
        terms = ctrl.evaluate(t, x[2 * nq:], m, r)
        times.append(t)
        V.append(ctrl.lyapunov_value(e))
        rate.append(2.0 * e @ ctrl.P @ _e_dot(ctrl, x, dx, r))
        ideal.append(ctrl.ideal_rate(e))
        eta_sq.append(float(terms.eta @ terms.eta))
        if k < steps:
            x = rk4_step(rhs, t, x, h)
    rate, ideal = np.array(rate), np.array(ideal)
    assert min(eta_sq) > 1e3  # eta stays away from 0 on this interval
    assert ctrl.guard_count == 0
    np.testing.assert_allclose(rate, ideal, rtol=1e-9)  # pointwise along the run
    dV = V[-1] - V[0]
    assert dV < 0.0
    assert dV == pytest.approx(simpson(ideal, x=times), rel=1e-5)  # V(T) - V(0) = -int e'Qe dt


# --------------------------------------------------------------------------------------- guard, clip
def test_guard_sets_u3_to_zero_and_counts():
    ctrl = t3776_case_controller(2)
    quintic, _ = table_trajectory("t3776")
    r = Reference(*quintic.evaluate(2.0))
    on_reference = Measurement(r.theta, r.theta_dot, np.zeros(7), np.zeros(7))  # e = 0 -> eta = 0
    out = ctrl.output(2.0, ctrl.initial_state(), on_reference, r)
    assert out.info["guard"] and ctrl.guard_count == 1
    np.testing.assert_array_equal(out.info["u3"], 0.0)
    # A threshold above eta'eta of a small error trips the guard too; a zero threshold does not.
    m = Measurement(r.theta + 1e-4, r.theta_dot, np.zeros(7), np.zeros(7))
    eta_sq = ctrl.output(2.0, ctrl.initial_state(), m, r).info["eta_sq"]
    assert ctrl.guard_count == 1
    strict = t3776_case_controller(2, eta_threshold=10.0 * eta_sq)
    assert strict.output(2.0, strict.initial_state(), m, r).info["guard"]
    strict.reset()
    assert strict.guard_count == 0


def test_voltage_clipping_case1b():
    quintic, theta0 = table_trajectory("t3776")
    r = Reference(*quintic.evaluate(0.0))
    # Joints 2 and 3 moving at 1.5 and -1 rad/s: cancelling the motor damping D theta' (f1, eq 3.58) alone
    # takes about 77 V and 42 V (D = 1.29e5, 7.3e4 N m s/rad; K_t N / R = 2500, 1750 N m/V).
    m = Measurement(theta0, np.array([0.0, 1.5, -1.0, 0.0, 0.0, 0.0]), np.zeros(6), np.zeros(6))
    free = t3776_case_controller(1).output(0.0, np.zeros(12), m, r)
    clipped = t3776_case_controller(1, clip=50.0).output(0.0, np.zeros(12), m, r)
    assert np.max(np.abs(free.voltage)) > 50.0
    assert np.max(np.abs(clipped.voltage)) <= 50.0
    over = np.abs(free.voltage) > 50.0
    np.testing.assert_allclose(clipped.voltage[over], 50.0 * np.sign(free.voltage[over]))
    np.testing.assert_allclose(clipped.voltage[~over], free.voltage[~over])
    np.testing.assert_allclose(clipped.u, free.u)  # the law's u is unchanged; only u' is limited


# ------------------------------------------------------------------------------------ projection law
@pytest.mark.parametrize("case", [2, 3])
def test_projection_law_refuses_cases_2_and_3(case):
    with pytest.raises(ProjectionLawError, match=r"n_beta = 7 > n_theta = 6.*B3.*singular"):
        t3776_case_controller(case, law="projection")


def test_projection_law_case1_gives_the_ideal_rate():
    ctrl = t3776_case_controller(1, assumed_payload=91.0, law="projection")
    assert isinstance(ctrl, LyapunovProjectionController)
    plant = Dynamics(preset("t3776-case1", payload_mass=91.0))
    rng = np.random.default_rng(7)
    t, m, r = _state(6, rng)
    xc = rng.normal(scale=1e-2, size=12)
    terms = ctrl.evaluate(t, xc, m, r)
    assert not terms.guard
    np.testing.assert_allclose(terms.B3, 0.5 * np.eye(6), atol=1e-12)  # Case 1: C alpha^-1 C' = I / 2
    q = np.concatenate([m.theta, m.beta])
    qd = np.concatenate([m.theta_dot, m.beta_dot])
    qdd = plant.forward_dynamics(q, qd, voltage=terms.u / plant.model.Kt)
    e = terms.e
    e_dot = np.concatenate([e[12:24], qdd - np.concatenate([r.theta_ddot, np.zeros(6)]), -e[:12]])
    assert 2.0 * e @ ctrl.P @ e_dot == pytest.approx(ctrl.ideal_rate(e), rel=1e-9)
    assert float(terms.psi @ terms.u8) == pytest.approx(-terms.gamma2, rel=1e-12)  # eq 5.35 = 0


def test_projection_law_refuses_a_singular_b3_at_run_time():
    """A two-link arm whose one link spring is along the link: at theta2 = 0 the mode is inaccessible."""
    from dataclasses import replace

    from plant.description import Spring

    desc = preset("twolink-rigid")
    spring = Spring(kind="translation", axis=(1.0, 0.0, 0.0), stiffness=1e3, position=(0.5, 0.0, 0.0))
    links = (desc.links[0], replace(desc.links[1], springs=(spring,)))
    desc = replace(desc, links=links, gravity=(0.0, 0.0, 0.0))
    ctrl = LyapunovProjectionController.from_poles(desc, (-3, -4, -5), ([1e4, 1e4, 1.0], [1e3, 1e3, 1.0],
                                                   [1e4, 1e4, 1.0]), (-1, -2, -3))
    r = Reference(np.array([0.1, 0.0]), np.zeros(2), np.zeros(2))
    # Stretched straight arm: an axial spring at the tip cannot be accelerated by either joint.
    m = Measurement(np.array([0.0, 0.0]), np.zeros(2), np.zeros(1), np.zeros(1))
    with pytest.raises(ProjectionLawError, match="B3 .*singular.*inaccessible"):
        ctrl.output(0.0, ctrl.initial_state(), m, r)
    bent = Measurement(np.array([0.0, 0.8]), np.zeros(2), np.zeros(1), np.zeros(1))
    assert np.all(np.isfinite(ctrl.output(0.0, ctrl.initial_state(), bent, r).u))
