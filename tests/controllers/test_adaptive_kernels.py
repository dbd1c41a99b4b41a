"""The adaptive controller's fast step against a slow straightforward one (speed work, issue 17).

``AdaptiveController.step`` takes shortcuts that must not change the law: within a step it shares the model
terms, targets and Z1 of one (m, r) across the output and the four RK4 stages, evaluates the stages from fewer
intermediates, returns the frozen derivative template once estimation has stopped (one RK4 stage instead of
four), forms the frozen-estimate law from M_k + M_u(a) (``_frozen_output``), and solves with LAPACK directly.
The reference here is the plain path: the public ``evaluate`` on copies of the measurement and reference
(so no identity-keyed sharing applies), its own Evaluation's u, and RK4 of ``derivative`` called outside any
step. Both must give the same commands and controller states to round-off along closed-loop runs, while
estimating and after a stop, held (100 Hz) and continuous, with forgetting and a voltage limit.
"""
from __future__ import annotations

import numpy as np
import pytest

from controllers.adaptive import ch6_controller
from controllers.base import Measurement, Reference
from controllers.estimation import lapack_inv, lapack_solve
from controllers.trajectory import table_trajectory
from plant.dynamics import Dynamics
from plant.integrators import rk4_advance
from plant.presets import preset


def _copy(m: Measurement, r: Reference) -> tuple[Measurement, Reference]:
    return (Measurement(m.theta.copy(), m.theta_dot.copy(), m.beta.copy(), m.beta_dot.copy()),
            Reference(r.theta.copy(), r.theta_dot.copy(), r.theta_ddot.copy()))


def slow_step(ctrl, t: float, h: float, m: Measurement, r: Reference):
    """Controller.step written out on the public, uncached pieces: (u, voltage, a_hat, trace R)."""
    ctrl.xc = ctrl.on_sample(t, ctrl.xc, *_copy(m, r))
    ev = ctrl.evaluate(t, ctrl.xc, *_copy(m, r))
    x = ctrl.xc

    def f(tt, xx):
        ctrl._eval_cache = None  # nothing served from a previous evaluation
        return ctrl.derivative(tt, xx, *_copy(m, r))
    k1 = f(t, x)
    k2 = f(t + h / 2, x + h / 2 * k1)
    k3 = f(t + h / 2, x + h / 2 * k2)
    k4 = f(t + h, x + h * k3)
    ctrl.xc = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ev.u, ev.voltage, ev.a_hat, ctrl.trace_R(x)


CASES = {
    "held, stops at 0.07 s": dict(model_update_interval=0.01, terminate=2000.0),
    "continuous, stops at 0.06 s": dict(terminate=20.0),
    "held, forgetting, voltage limit": dict(model_update_interval=0.01, sigma=0.3, voltage_limit=5.0),
    "continuous, forgetting": dict(sigma=0.2),
    "non-adaptive, held": dict(adaptive=False, model_update_interval=0.01),
}


@pytest.mark.parametrize("opts", CASES.values(), ids=CASES.keys())
def test_fast_step_equals_the_slow_straightforward_step(opts):
    plant = Dynamics(preset("ch6-6link"), backend="lagrange")
    quintic, theta0 = table_trajectory("ch6-6link")
    fast, slow = ch6_controller("ch6-6link", **opts), ch6_controller("ch6-6link", **opts)
    x = np.r_[theta0, np.zeros(3), np.zeros(9)]
    h, stopped_seen, worst_u, worst_x = 1e-3, False, 0.0, 0.0
    for k in range(300):
        t = k * h
        m, r = Measurement.from_state(x, 6, 3), Reference(*quintic.evaluate(t))
        out = fast.step(t, h, m, r)
        u, v, a, trace = slow_step(slow, t, h, m, r)
        scale_u = max(1.0, float(np.max(np.abs(u))))
        worst_u = max(worst_u, float(np.max(np.abs(out.u - u))) / scale_u)
        np.testing.assert_allclose(out.voltage, v, rtol=1e-11, atol=1e-12 * scale_u)
        np.testing.assert_allclose(out.info["a_hat"], a, rtol=1e-11, atol=1e-9)
        assert out.info["trace_R"] == pytest.approx(trace, rel=1e-11)
        assert out.info["estimating"] == slow.estimating(slow.xc) or k == 0
        worst_x = max(worst_x, float(np.max(np.abs(fast.xc - slow.xc) / (1.0 + np.abs(slow.xc)))))
        stopped_seen |= not fast.estimating()
        x = rk4_advance(lambda z: plant.state_derivative(z, voltage=out.voltage), t, x, h, h / 2)
    assert worst_u < 1e-12 and worst_x < 1e-11, (worst_u, worst_x)
    if "terminate" in opts or not opts.get("adaptive", True):
        assert stopped_seen  # the frozen path ran


def test_frozen_law_equals_the_evaluation_on_random_states():
    # _frozen_output's M_k + M_u(a) form against _evaluate's Z1 a_hat form of the same law, off any run
    rng = np.random.default_rng(17)
    for opts in (dict(model_update_interval=0.01), {}):
        ctrl = ch6_controller("ch6-6link", adaptive=False, initial="over", **opts)
        for _ in range(20):
            x = np.r_[rng.uniform(-1, 1, 6), rng.normal(size=3) * 1e-3, rng.normal(size=9)]
            m = Measurement.from_state(x, 6, 3)
            r = Reference(rng.uniform(-1, 1, 6), rng.normal(size=6), rng.normal(size=6))
            xc = ctrl.initial_state()
            xc[ctrl._sl["ie"]] = rng.normal(size=9) * 0.1
            ctrl.reset()
            ctrl.on_sample(0.0, xc, m, r)
            ev = ctrl.evaluate(0.0, xc, *_copy(m, r))
            ctrl.prepare(m, r)
            try:
                out = ctrl.output(0.0, xc, m, r)  # inside a step: the frozen path
            finally:
                ctrl.prepare(None, None)
            np.testing.assert_allclose(out.u, ev.u, rtol=1e-12, atol=1e-12 * np.max(np.abs(ev.u)))
            np.testing.assert_array_equal(out.info["e"], ev.e)
            assert out.info["guard_active"] == ev.guard_active


def test_lapack_helpers_equal_numpy_linalg():
    # bitwise where numpy and scipy load the same LAPACK build; to round-off in any case
    rng = np.random.default_rng(3)
    bitwise = True
    for _ in range(200):
        B = rng.normal(size=(10, 10))
        A = (B @ B.T + 1e-3 * np.eye(10)) * 10 ** rng.uniform(-4, 8)
        b = rng.normal(size=10)
        x, xi = lapack_solve(A, b), lapack_inv(A)
        np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-9, atol=0)
        np.testing.assert_allclose(xi, np.linalg.inv(A), rtol=1e-9, atol=1e-12 * np.max(np.abs(xi)))
        bitwise &= np.array_equal(x, np.linalg.solve(A, b)) and np.array_equal(xi, np.linalg.inv(A))
    with pytest.raises(np.linalg.LinAlgError, match="Singular"):
        lapack_solve(np.zeros((10, 10)), np.ones(10))
    with pytest.raises(np.linalg.LinAlgError, match="Singular"):
        lapack_inv(np.ones((4, 4)))
    print("bitwise equal to numpy.linalg:", bitwise)


@pytest.mark.parametrize("backend", ["auto", "lagrange"])
def test_short_ch6_reference_run_equals_a_slow_straightforward_run(backend):
    # The monolithic reference of the ch6 100 Hz study (harness.reference.monolithic: mode A, RK4 with two substeps per
    # 1 ms step, voltage held) on the fast kernels, against the same run built from the slow forms: the
    # slow controller step above, the plant's general assemble-and-solve path (a zero tau_ext) and the
    # trajectory's vectorised formula. The estimation stops at 0.07 s, so both regimes are covered.
    from harness.reference.monolithic import simulate_reference
    from plant.integrators import rk4_step

    h, t_end = 1e-3, 0.3
    dyn = Dynamics(preset("ch6-6link"), backend=backend)
    quintic, theta0 = table_trajectory("ch6-6link")
    opts = dict(model_update_interval=0.01, terminate=2000.0, backend=backend)
    x0 = np.r_[theta0, np.zeros(3), np.zeros(9)]
    fast = simulate_reference(dyn, ch6_controller("ch6-6link", **opts), quintic, x0, t_end, h, mode="A",
                              substeps=2)
    ctrl = ch6_controller("ch6-6link", **opts)
    zero = np.zeros(dyn.nq)
    x, qs, stopped = x0.copy(), [], False
    for k in range(int(round(t_end / h)) + 1):
        t = k * h
        pos, vel, acc = quintic.evaluate(np.array([t]))
        m, r = Measurement.from_state(x, 6, 3), Reference(pos[0], vel[0], acc[0])
        _, v, _, _ = slow_step(ctrl, t, h, m, r)
        stopped |= not ctrl.estimating()
        qs.append(x[:dyn.nq].copy())
        for j in range(2):
            x = rk4_step(lambda tt, z: dyn.state_derivative(z, voltage=v, tau_ext=zero), t + j * h / 2, x, h / 2)
    assert fast.status == "ok" and stopped
    diff = float(np.max(np.abs(fast.q - np.array(qs))))
    print(f"max |q_fast - q_slow| = {diff:.1e} rad")
    assert diff < 1e-12, diff
