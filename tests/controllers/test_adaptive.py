"""Payload regressor, least squares and the adaptive controller of the report's Ch. 6.

Source: Tesar, Tosunoglu & Lin (1990), seed ``002_28ef8c0aea08b32c.txt``; reference
``docs/reference/adaptive-ch6.md``. Printed values used as expected values here: Table 6.11 (true payload,
L4451), Table 6.12 (overestimated set, L4461), the Ch. 6 gains (L4239), the §6.4/§6.6 settings (L4265,
L4270, L4790). Structural claims checked: §8 claims 1-4 of the reference.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.adaptive import AdaptiveController, ch6_controller
from controllers.base import Measurement, Reference
from controllers.estimation import (
    InformationLS,
    TerminationRule,
    closed_form_error,
    estimate_rate,
    ls_lyapunov,
    ls_lyapunov_rate,
    riccati_rate,
)
from controllers.regressor import (
    PayloadRegressor,
    body_to_params,
    mass_matrix_dot,
    params_to_body,
    payload_params,
)
from controllers.trajectory import table_trajectory
from plant import lagrange
from plant.dynamics import Dynamics, available_backends
from plant.integrators import rk4_step
from plant.presets import payload_from_table, preset

# Table 6.11 (true payload) and Table 6.12 (overestimated initial set), eq 6.14 order.
TABLE_6_11_TRUE = np.array([90, 9, 9, 9, 10, 5, 5, 10, 5, 10], dtype=float)
TABLE_6_12_OVER = np.array([120, 18, 18, 18, 15, 8, 8, 15, 8, 15], dtype=float)
PRESETS = ("ch6-6link", "ch6-3link")
# Oracles for "dynamics with payload minus without": the report's Lagrange kernel, and Pinocchio (an
# independent library) when the `fast` extra is installed.
ORACLES = [b for b in ("lagrange", "pinocchio") if b in available_backends()]


def _random_states(dyn: Dynamics, rng, count: int):
    for _ in range(count):
        q = rng.uniform(-math.pi, math.pi, dyn.nq)
        q[dyn.nt:] = rng.uniform(-0.01, 0.01, dyn.nb)  # spring deflections of millimetres
        yield q, rng.uniform(-1.0, 1.0, dyn.nq), rng.uniform(-2.0, 2.0, dyn.nq)


# --------------------------------------------------------------------------------------- parameters
def test_table_6_11_payload_parameters_round_trip():
    desc = preset("ch6-6link")
    a = payload_params(desc)
    np.testing.assert_allclose(a, TABLE_6_11_TRUE, rtol=1e-12, atol=1e-12)
    body = params_to_body(TABLE_6_11_TRUE)
    ref = payload_from_table(TABLE_6_11_TRUE)
    assert body.mass == pytest.approx(90.0)
    np.testing.assert_allclose(body.com, [0.1, 0.1, 0.1], rtol=1e-12)
    np.testing.assert_allclose(body.inertia, ref.inertia, rtol=1e-12)
    np.testing.assert_allclose(body_to_params(body), TABLE_6_11_TRUE, rtol=1e-12, atol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(5):
        a = np.r_[rng.uniform(1, 50), rng.normal(size=9)]
        np.testing.assert_allclose(body_to_params(params_to_body(a)), a, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError):
        params_to_body(np.r_[0.0, 1.0, np.zeros(8)])


# --------------------------------------------------------------------------------------- regressor
@pytest.mark.parametrize("backend", ORACLES)
@pytest.mark.parametrize("name", PRESETS)
def test_regressor_equals_payload_dynamics_both_forms(name, backend):
    """Claim 1: Y(q, qd, qdd) a = (dynamics with payload) - (without), Newton-Euler and Lagrange alike."""
    with_p = Dynamics(preset(name), backend=backend)
    without = Dynamics(preset(name, payload="none"), backend=backend)
    a = payload_params(preset(name))
    reg = PayloadRegressor(without.model)
    rng = np.random.default_rng(11)
    for q, qd, qdd in _random_states(without, rng, 6):
        ref = with_p.inverse_dynamics(q, qd, qdd) - without.inverse_dynamics(q, qd, qdd)
        scale = max(1.0, np.max(np.abs(ref)))
        Yn = reg.newton_euler(q, qd, qdd)
        Yl = reg.lagrange(q, qd, qdd)
        assert np.max(np.abs(Yn @ a - ref)) <= 1e-9 * scale
        assert np.max(np.abs(Yl @ a - ref)) <= 1e-9 * scale
        assert np.max(np.abs(Yn - Yl)) <= 1e-9 * max(1.0, np.max(np.abs(Yn)))
        # Linear in a column by column: a payload of another mass distribution gives the same Y.
        a2 = body_to_params(params_to_body(np.r_[7.0, 0.3, -0.2, 0.5, 1.1, 0.1, -0.2, 0.9, 0.05, 0.7]))
        w2 = Dynamics(preset(name).with_payload(params_to_body(a2)), backend=backend)
        ref2 = w2.inverse_dynamics(q, qd, qdd) - without.inverse_dynamics(q, qd, qdd)
        assert np.max(np.abs(Yn @ a2 - ref2)) <= 1e-9 * max(1.0, np.max(np.abs(ref2)))


@pytest.mark.parametrize("name", PRESETS)
def test_regressor_blocks_table_6_1(name):
    """I_i*, dI_i*/dt, the momentum-form integrand and Z2 of the two forms agree; M_u and Mdot_u match the
    dynamics; the known arm's Mdot matches C + C' and a central difference."""
    with_p = Dynamics(preset(name), backend="lagrange")
    without = Dynamics(preset(name, payload="none"), backend="lagrange")
    a = payload_params(preset(name))
    reg = PayloadRegressor(without.model)
    rng = np.random.default_rng(5)
    h = 1e-6
    for q, qd, _ in _random_states(without, rng, 3):
        kin = reg.kinematics(q, qd)
        lt = reg.lagrange_terms(q, qd)
        np.testing.assert_allclose(reg.inertia_basis(kin), lt.I_star, atol=1e-10)
        dM = with_p.mass_matrix(q) - without.mass_matrix(q)
        np.testing.assert_allclose(reg.mass_matrix(kin, a), dM, atol=1e-9 * np.max(np.abs(dM)))
        fd = ((with_p.mass_matrix(q + h * qd) - without.mass_matrix(q + h * qd))
              - (with_p.mass_matrix(q - h * qd) - without.mass_matrix(q - h * qd))) / (2 * h)
        Md = reg.mass_matrix_dot(kin, a)
        np.testing.assert_allclose(Md, fd, atol=1e-6 * np.max(np.abs(fd)))
        np.testing.assert_allclose(np.einsum("kij,k->ij", lt.I_star_dot, a), Md, atol=1e-9 * np.max(np.abs(Md)))
        np.testing.assert_allclose(reg.integrand(kin), lt.dPE - lt.dKE, atol=1e-10)
        np.testing.assert_allclose(reg.momentum(kin), (lt.I_star @ qd).T, atol=1e-10)
        e = rng.normal(size=without.nq)
        np.testing.assert_allclose(reg.z2(kin, e), np.einsum("i,kij,j->k", e, lt.I_star_dot, e), atol=1e-9)
        # Known arm: dI*/dt = C + C' (models-ch2-4.md §1.5), independent of plant.lagrange.coriolis_matrix.
        M, _ = lagrange.mass_and_nle(with_p.model, with_p.data, q, qd)
        Mk = mass_matrix_dot(with_p.model, with_p.data, qd)
        C = lagrange.coriolis_matrix(with_p.model, with_p.data, q, qd)
        np.testing.assert_allclose(Mk, C + C.T, atol=1e-10 * np.max(np.abs(Mk)))
        fdk = (with_p.mass_matrix(q + h * qd) - with_p.mass_matrix(q - h * qd)) / (2 * h)
        np.testing.assert_allclose(Mk, fdk, atol=1e-6 * np.max(np.abs(fdk)))


# ----------------------------------------------------------------------------------- closed loop
def _closed_loop(ctrl: AdaptiveController, name: str, t_end: float, h: float = 1e-3, record=None,
                 backend: str = "auto"):
    """Plant (true payload) and controller integrated together by RK4 at step h, the controller inside the
    right-hand side; ``on_sample`` at every step start. ``record(k, t, z, m, r)`` before each step."""
    plant = Dynamics(preset(name), backend=backend)
    quintic, theta0 = table_trajectory(name)
    nt, nb, n = plant.nt, plant.nb, plant.nq
    z = np.r_[theta0, np.zeros(nb), np.zeros(n), ctrl.initial_state()]

    def split(t, z):
        return Measurement.from_state(z[:2 * n], nt, nb), Reference(*quintic.evaluate(t))

    def rhs(t, z):
        m, r = split(t, z)
        ev = ctrl.evaluate(t, z[2 * n:], m, r, with_derivative=True)
        qdd = plant.forward_dynamics(z[:n], z[n:2 * n], voltage=ev.voltage)
        return np.concatenate([z[n:2 * n], qdd, ev.derivative])

    steps = int(round(t_end / h))
    for k in range(steps + 1):
        t = k * h
        m, r = split(t, z)
        z[2 * n:] = ctrl.on_sample(t, z[2 * n:], m, r)
        if record is not None:
            record(k, t, z.copy(), m, r)
        if k == steps:
            break
        z = rk4_step(rhs, t, z, h)
        assert np.all(np.isfinite(z)), f"non-finite state at t = {t + h}"
    return plant, quintic, z


@pytest.fixture(scope="module")
def continuous_run():
    """0.15 s of the §6.4.6 baseline (zero initial estimates, continuous updating) on ch6-6link."""
    ctrl = ch6_controller("ch6-6link", initial="zero")
    rows = []
    plant, quintic, _ = _closed_loop(ctrl, "ch6-6link", 0.15,
                                     record=lambda k, t, z, m, r: rows.append((t, z, m, r)))
    return ctrl, plant, rows


def test_ch6_gains_from_poles():
    """Claim 4: poles (-3, -4) give K_p = 7, K_I = 12; (-1, -2) give 3, 2 (L4239)."""
    ctrl = ch6_controller("ch6-6link")
    np.testing.assert_allclose(ctrl.kp, [7] * 6 + [3] * 3, rtol=1e-12)
    np.testing.assert_allclose(ctrl.ki, [12] * 6 + [2] * 3, rtol=1e-12)
    assert ctrl.rho == pytest.approx(0.001) and ctrl.alpha1 == pytest.approx(0.001)
    np.testing.assert_allclose(ctrl.covariance(), 1000 * np.eye(10), rtol=1e-12)
    slow = ch6_controller("ch6-6link", initial="over", model_update_interval=0.01)
    assert slow.rho == pytest.approx(1e-6) and slow.termination.threshold == pytest.approx(0.5)
    np.testing.assert_allclose(slow.covariance(), 10000 * np.eye(10), rtol=1e-12)
    np.testing.assert_allclose(slow.estimate(), TABLE_6_12_OVER, rtol=1e-12)


def test_time_integrated_regression_holds_along_run(continuous_run):
    """Z0(t) a = U(t) along the closed loop (eqs 6.40-6.41, 6.84-6.85) with no acceleration measured."""
    ctrl, _, rows = continuous_run
    worst = 0.0
    for t, z, m, r in rows[1:]:
        ev = ctrl.evaluate(t, z[18:], m, r)
        worst = max(worst, np.max(np.abs(ev.Z0 @ TABLE_6_11_TRUE - ev.U)) / np.max(np.abs(ev.U)))
    # The residual is the RK4 error of the coupled run (1e-7 at h = 1 ms, 16x smaller at 0.5 ms); a wrong
    # integrand or momentum term gives O(1).
    assert worst < 1e-6, worst


def test_adaptive_lyapunov_identity(continuous_run):
    """Claim 3 (6.102): dV/dt = -alpha1 e'e - eps'eps/2 - sigma a_tilde'R^-1 a_tilde/2 along a run with
    continuous updating, dV/dt by the chain rule on the true plant (payload of Table 6.11)."""
    ctrl, plant, rows = continuous_run
    n = plant.nq
    h = 1e-6
    checked = 0
    for t, z, m, r in rows[5::10]:
        xc = z[2 * n:]
        ev = ctrl.evaluate(t, xc, m, r, with_derivative=True)
        assert not ev.guard_active
        q, qd = z[:n], z[n:2 * n]
        qdd = plant.forward_dynamics(q, qd, voltage=ev.voltage)
        M = plant.mass_matrix(q)
        Mdot = (plant.mass_matrix(q + h * qd) - plant.mass_matrix(q - h * qd)) / (2 * h)
        de = qdd - ev.qdd_d  # e' = qdd - qdd_d by construction (6.73)
        a_t = ev.a_hat - TABLE_6_11_TRUE
        Lam = ctrl.information(xc)
        dLam = ctrl.state_part(ev.derivative, "est")[10:].reshape(10, 10)
        da = ctrl.estimate_rate(xc, ev.derivative)
        e = ev.e
        dV_e = ctrl.rho * (e @ M @ de) + 0.5 * ctrl.rho * (e @ Mdot @ e)
        dV_a = a_t @ Lam @ da + 0.5 * a_t @ dLam @ a_t
        eps = ev.eps
        rhs = -ctrl.alpha1 * (e @ e) - 0.5 * (eps @ eps)
        scale = abs(a_t @ Lam @ da) + 0.5 * abs(a_t @ dLam @ a_t)
        assert abs(dV_e + dV_a - rhs) <= 1e-6 * scale + 1e-9, (t, dV_e + dV_a, rhs)
        # The tracking part alone (the control law): d(rho e'Me/2)/dt = -alpha1 e'e + rho a_tilde'(Z1'e - Z2'/2)
        part = -ctrl.alpha1 * (e @ e) + ctrl.rho * a_t @ (ev.Z1.T @ e - 0.5 * ev.Z2)
        terms = (ctrl.rho * abs(e @ M @ de), 0.5 * ctrl.rho * abs(e @ Mdot @ e), ctrl.alpha1 * (e @ e),
                 ctrl.rho * abs(a_t @ ev.Z1.T @ e), 0.5 * ctrl.rho * abs(a_t @ ev.Z2))
        assert abs(dV_e - part) <= 1e-6 * sum(terms), (t, dV_e, part, terms)
        checked += 1
    assert checked >= 10


# ------------------------------------------------------------------------------------- least squares
@pytest.mark.parametrize("sigma", [0.0, 0.5])
def test_least_squares_closed_form_on_recorded_trajectory(continuous_run, sigma):
    """Claim 2: a_tilde(t) = e^{-sigma t} R(t) R(0)^-1 a_tilde(0) (6.56/6.58) and dV/dt = -eps'eps - sigma V
    (6.54) for pure least squares on the recorded Z0(t), U(t); the information form agrees with the report's
    Riccati form 6.48 + 6.50 integrated directly."""
    ctrl, _, rows = continuous_run
    data = []
    for t, z, m, r in rows:
        ev = ctrl.evaluate(t, z[18:], m, r)
        data.append((t, ev.Z0.copy(), ev.U.copy()))
    ls = InformationLS(10, sigma=sigma)
    a0 = TABLE_6_12_OVER
    x = ls.initial(a0, 1000.0)
    Lam0, _ = ls.unpack(x)
    R = 1000.0 * np.eye(10)
    a_r = a0.copy()
    a_t0 = a0 - TABLE_6_11_TRUE

    def interp(i, frac):
        t0, Z0a, Ua = data[i]
        _, Z0b, Ub = data[i + 1]
        return Z0a + frac * (Z0b - Z0a), Ua + frac * (Ub - Ua)

    def rhs_info(i):
        return lambda s, xx: ls.derivative(xx, *interp(i, s))

    def rhs_ric(i):
        def f(s, y):
            Rm = y[10:].reshape(10, 10)
            Z0, U = interp(i, s)
            return np.r_[estimate_rate(Rm, Z0, U, y[:10]), riccati_rate(Rm, Z0, sigma).ravel()]
        return f

    y = np.r_[a_r, R.ravel()]
    worst_cf = worst_ric = 0.0
    for i in range(len(data) - 1):
        dt = data[i + 1][0] - data[i][0]
        # RK4 in normalised time s in [0, 1] over the recorded step (Z0, U linear between samples)
        x = rk4_step(lambda s, xx: dt * rhs_info(i)(s, xx), 0.0, x, 1.0)
        y = rk4_step(lambda s, yy: dt * rhs_ric(i)(s, yy), 0.0, y, 1.0)
        Lam, eta = ls.unpack(x)
        a_hat = ls.estimate(Lam, eta)
        t = data[i + 1][0]
        cf = closed_form_error(Lam, Lam0, a_t0, t, sigma)
        worst_cf = max(worst_cf, np.max(np.abs((a_hat - TABLE_6_11_TRUE) - cf)))
        worst_ric = max(worst_ric, np.max(np.abs(y[:10] - a_hat)))
        # 6.54 pointwise at the sample
        Z0, U = data[i + 1][1], data[i + 1][2]
        dx = ls.derivative(x, Z0, U)
        da = ls.estimate_derivative(x, dx)
        dLam, _ = ls.unpack(dx)
        at = a_hat - TABLE_6_11_TRUE
        dV = 2 * at @ Lam @ da + at @ dLam @ at
        exp = ls_lyapunov_rate(at, Lam, Z0, sigma)
        assert abs(dV - exp) <= 1e-7 * (abs(exp) + 1e-3 * ls_lyapunov(at, Lam)), (t, dV, exp)
    # The closed form holds to the consistency of the recorded U with Z0 a (test above), not to RK4 error.
    assert worst_cf < 1e-6 * np.max(np.abs(a_t0)), worst_cf
    assert worst_ric < 1e-3 * np.max(np.abs(a_t0)), worst_ric
    # And estimation did happen: the error shrank.
    assert np.linalg.norm(a_hat - TABLE_6_11_TRUE) < 0.5 * np.linalg.norm(a_t0)


def test_discrete_information_step_is_exact_for_held_data():
    rng = np.random.default_rng(2)
    ls = InformationLS(10, sigma=0.3)
    x = ls.initial(rng.normal(size=10), 50.0)
    Z0, U = rng.normal(size=(9, 10)), rng.normal(size=9)
    xa = ls.discrete_step(x, Z0, U, 0.01)
    xb = x.copy()
    for _ in range(100):
        xb = rk4_step(lambda t, xx: ls.derivative(xx, Z0, U), 0.0, xb, 1e-4)
    np.testing.assert_allclose(xa, xb, rtol=1e-10, atol=1e-12)


# --------------------------------------------------------------------------------------- termination
def test_termination_rule_edge_cases():
    rule = TerminationRule(threshold=0.5)  # per update step (§6.6)
    s = rule.initial_state()
    # At t = 0 (first check) nothing can stop, and a flat trace before R starts to fall (held Z0(0) = 0)
    # does not stop either.
    for k, tr in enumerate([1e5, 1e5, 1e5]):
        assert rule.due(s, 0.01 * k, 0.01)
        s = rule.update(s, 0.01 * k, tr)
        assert not rule.stopped(s)
    assert not s[3]  # not armed
    assert not rule.due(s, 0.025, 0.01)  # between checks
    traces = [9e4, 5e4, 1e3, 200.0, 100.3, 100.0, 99.9]
    stop_at = None
    for k, tr in enumerate(traces, start=3):
        s = rule.update(s, 0.01 * k, tr)
        if rule.stopped(s) and stop_at is None:
            stop_at = k
    assert stop_at == 3 + traces.index(100.0)  # decrease 200 -> 100.3 is 99.7; 100.3 -> 100.0 is 0.3 < 0.5
    assert s[5] == pytest.approx(0.01 * (3 + traces.index(100.0)))
    assert s[6] == pytest.approx(100.0)
    # Frozen after the stop: later traces change nothing.
    s2 = rule.update(s, 1.0, 1.0)
    np.testing.assert_array_equal(s2, s)
    assert not rule.due(s, 2.0, 0.01)
    # Rate form: 50 per second at 10 ms steps is the same rule.
    rate = TerminationRule(threshold=50.0, per="second")
    r = rate.initial_state()
    for k, tr in enumerate([1e5, 1e5, 1e5] + traces):
        r = rate.update(r, 0.01 * k, tr)
    np.testing.assert_array_equal(r[4:], s[4:])
    # min_time defers the stop.
    late = TerminationRule(threshold=0.5, min_time=1.0)
    ls_ = late.initial_state()
    for k, tr in enumerate([1e5, 1e5, 1e5] + traces):
        ls_ = late.update(ls_, 0.01 * k, tr)
    assert not late.stopped(ls_)


def test_termination_in_held_run_freezes_estimate_and_R():
    """Mode A at 100 Hz with termination: the stop happens at an update instant after t = 0 when the trace
    decrease over the last update step falls below the threshold; a_hat and R are frozen afterwards."""
    threshold = 100.0  # larger than the report's 0.5 so that the stop comes within a short run (~0.4 s)
    ctrl = ch6_controller("ch6-6link", initial="zero", model_update_interval=0.01,
                          terminate=TerminationRule(threshold=threshold))
    log = []

    def rec(k, t, z, m, r):
        xc = z[18:]
        log.append((t, ctrl.trace_R(xc), ctrl.estimating(xc), ctrl.estimate(xc), ctrl.covariance(xc)))

    _, _, z = _closed_loop(ctrl, "ch6-6link", 0.5, record=rec)
    stops = [i for i, row in enumerate(log) if not row[2]]
    assert stops, "estimation never stopped"
    i_stop = stops[0]
    t_stop = log[i_stop][0]
    assert t_stop > 0.015  # never at t = 0 nor at the first update (Z0o(0) = 0 holds R still)
    assert abs(t_stop / 0.01 - round(t_stop / 0.01)) < 1e-6  # at an update instant
    updates = [row for row in log if abs(row[0] / 0.01 - round(row[0] / 0.01)) < 1e-6 and row[0] <= t_stop + 1e-9]
    decreases = [a[1] - b[1] for a, b in zip(updates[:-1], updates[1:])]
    assert decreases[-1] < threshold
    assert max(decreases[:-1]) >= threshold
    # Before the stop every armed check saw a decrease of at least the threshold.
    first_armed = next(i for i, d in enumerate(decreases) if d >= threshold)
    assert all(d >= threshold for d in decreases[first_armed:-1])
    for t, tr, est, a, R in log[i_stop:]:
        np.testing.assert_array_equal(a, log[i_stop][3])
        np.testing.assert_array_equal(R, log[i_stop][4])
    summary = ctrl.estimation_summary(z[18:], a_true=TABLE_6_11_TRUE)
    assert summary["estimation_stop_time_s"] == pytest.approx(t_stop)
    assert summary["trace_R_at_stop"] == pytest.approx(log[i_stop][1])


# --------------------------------------------------------------------------------------- hold, modes
def test_parameter_hold_refreshes_model_terms_only_at_updates():
    ctrl = ch6_controller("ch6-6link", model_update_interval=0.01)
    quintic, theta0 = table_trajectory("ch6-6link")
    xc = ctrl.initial_state()
    m0 = Measurement(theta0.copy(), np.zeros(6), np.zeros(3), np.zeros(3))
    r0 = Reference(*quintic.evaluate(0.0))
    xc = ctrl.on_sample(0.0, xc, m0, r0)
    held = ctrl.evaluate(0.0, xc, m0, r0).terms
    m1 = Measurement(theta0 + 0.01, np.full(6, 0.05), np.full(3, 1e-4), np.zeros(3))
    r1 = Reference(*quintic.evaluate(0.005))
    xc = ctrl.on_sample(0.005, xc, m1, r1)
    ev = ctrl.evaluate(0.005, xc, m1, r1)
    assert ev.terms is held  # model terms held between updates
    np.testing.assert_allclose(ev.q[:6], theta0 + 0.01)  # feedback on the fresh state
    fresh = ch6_controller("ch6-6link").evaluate(0.005, xc, m1, r1)
    np.testing.assert_allclose(ev.e, fresh.e, rtol=1e-12)
    assert not np.allclose(ev.u, fresh.u)
    xc = ctrl.on_sample(0.01, xc, m1, Reference(*quintic.evaluate(0.01)))
    assert ctrl.evaluate(0.01, xc, m1, Reference(*quintic.evaluate(0.01))).terms is not held


def test_non_adaptive_keeps_fixed_payload_values():
    ctrl = ch6_controller("ch6-6link", adaptive=False, model_update_interval=0.01)
    np.testing.assert_allclose(ctrl.estimate(), TABLE_6_12_OVER, rtol=1e-12)  # §6.7 uses Table 6.12
    log = []
    _closed_loop(ctrl, "ch6-6link", 0.05, record=lambda k, t, z, m, r: log.append(z[18:].copy()))
    est = [ctrl.state_part(x, "est") for x in log]
    for x in est[1:]:
        np.testing.assert_array_equal(x, est[0])


def test_state_save_restore_reproduces_output():
    ctrl = ch6_controller("ch6-6link", model_update_interval=0.01)
    quintic, theta0 = table_trajectory("ch6-6link")
    m = Measurement(theta0.copy(), np.zeros(6), np.zeros(3), np.zeros(3))
    for k in range(3):
        out = ctrl.step(0.01 * k, 0.01, m, Reference(*quintic.evaluate(0.01 * k)))
    saved = ctrl.get_state()
    r = Reference(*quintic.evaluate(0.03))
    a = ctrl.step(0.03, 0.01, m, r)
    x_after = ctrl.xc.copy()
    ctrl.set_state(saved)
    b = ctrl.step(0.03, 0.01, m, r)
    np.testing.assert_array_equal(a.u, b.u)
    np.testing.assert_array_equal(ctrl.xc, x_after)
    assert np.all(np.isfinite(out.u))


# ------------------------------------------------------------------------------------ closed loop run
def test_short_closed_loop_ch6_6link_is_stable_and_mass_converges():
    """0.6 s of the §6.4.6 baseline: RK4 at 1 ms, the plant with the Table 6.11 payload, the controller
    estimating from zero. The run stays bounded and the mass estimate approaches 90 kg (claim 10: mass and
    CoM converge within a few time steps, much faster than the inertia)."""
    ctrl = ch6_controller("ch6-6link", initial="zero")
    masses = []
    worst = {"err": 0.0, "beta": 0.0}

    def rec(k, t, z, m, r):
        if k % 50 == 0:
            masses.append(ctrl.estimate(z[18:])[0])
        worst["err"] = max(worst["err"], np.max(np.abs(np.degrees(z[:6] - r.theta))))
        worst["beta"] = max(worst["beta"], np.max(np.abs(z[6:9])))

    _, _, z = _closed_loop(ctrl, "ch6-6link", 0.6, record=rec)
    assert worst["err"] < 60.0  # degrees: starts 10 deg off the reference; the wrist overshoots (claim 11)
    assert worst["beta"] < 0.01  # metres: millimetre deflections of 4e6 N/m springs
    assert abs(masses[-1] - 90.0) < 0.05 * 90.0
    assert abs(masses[-1] - 90.0) < abs(masses[len(masses) // 3] - 90.0)
    a = ctrl.estimate(z[18:])
    np.testing.assert_allclose(a[1:4], [9, 9, 9], atol=3.0)  # first moments also close
    assert ctrl.trace_R(z[18:]) < 0.1 * 10000  # trace R(0) = 10 x 1000


@pytest.mark.parametrize("plant_integrals, bound", [(True, 1e-6), (False, None)])
def test_sampled_regression_identity_with_the_plant_integrals(plant_integrals, bound):
    """The sampled controller (the monolithic reference's mode A: stepped every 1 ms with the measurement held,
    plant RK4 at 0.5 ms with the motors folded in): Z0 a = U at the samples to 1e-6 of max |U| when Z0 and U
    come from the plant's running integrals; with the controller's own held-sample rule the motor damping
    leaves a bias of ~(h/2) D theta_dot per sample (percent level)."""
    from harness.reference.monolithic import simulate_reference

    ctrl = ch6_controller("ch6-6link", initial="zero", plant_integrals=plant_integrals)
    plant = Dynamics(preset("ch6-6link"))
    quintic, theta0 = table_trajectory("ch6-6link")
    x0 = np.r_[theta0, np.zeros(plant.nb), np.zeros(plant.nq)]
    rows = []
    res = simulate_reference(plant, ctrl, quintic, x0, 0.2, 1e-3, mode="A", substeps=2,
                             step_hook=lambda k: rows.append(ctrl._last_regression))
    assert res.status == "ok"
    Z0 = np.array([z for z, _ in rows[1:]])
    U = np.array([u for _, u in rows[1:]])
    worst = np.max(np.abs(Z0 @ TABLE_6_11_TRUE - U)) / np.max(np.abs(U))
    if bound is None:
        assert worst > 1e-2, worst
    else:
        assert worst < bound, worst
