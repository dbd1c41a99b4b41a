"""Fixed-step integrators (plant/integrators.py): order, stiff stability, integer time, failures."""
import math

import numpy as np
import pytest

from plant.errors import IntegrationError
from plant.integrators import (SUBSTEP_RTOL, Stepper, available_methods, finite_difference_jacobian, integrate,
                               rk4_advance, rk4_step, sdirk2_step, step_count, substep_count)


def oscillator(t, x):
    return np.array([x[1], -x[0]])


def oscillator_exact(t):
    return np.array([np.cos(t), -np.sin(t)])


def logistic(t, x):
    return x * (1.0 - x)


def logistic_exact(t, x0=0.1):
    return 1.0 / (1.0 + (1.0 / x0 - 1.0) * np.exp(-t))


def observed_orders(method, problem, exact, x0, t1, steps):
    errors = []
    for h in steps:
        _, x = integrate(problem, x0, 0.0, t1, h, method=method)
        errors.append(np.max(np.abs(x[-1] - exact(t1))))
    errors = np.array(errors)
    return np.log2(errors[:-1] / errors[1:])


def test_available_methods():
    assert set(available_methods()) == {"rk4", "sdirk2"}


@pytest.mark.parametrize("problem,exact,x0,t1", [
    (oscillator, oscillator_exact, [1.0, 0.0], 2.0),
    (logistic, logistic_exact, [0.1], 4.0),
])
def test_rk4_is_order_4(problem, exact, x0, t1):
    orders = observed_orders("rk4", problem, exact, x0, t1, [0.2, 0.1, 0.05])
    # error ratio ~16 on halving h
    assert np.all((orders > 3.8) & (orders < 4.2)), orders


@pytest.mark.parametrize("problem,exact,x0,t1", [
    (oscillator, oscillator_exact, [1.0, 0.0], 2.0),
    (logistic, logistic_exact, [0.1], 4.0),
])
def test_sdirk2_is_order_2(problem, exact, x0, t1):
    orders = observed_orders("sdirk2", problem, exact, x0, t1, [0.04, 0.02, 0.01])
    assert np.all((orders > 1.9) & (orders < 2.1)), orders


# Prothero-Robinson: a stiff pole lambda pulling x onto the slow solution cos t, x(t) = cos t + e^{lambda t}(x0 - 1).
LAMBDA = -6000.0


def prothero_robinson(t, x):
    return LAMBDA * (x - np.cos(t)) - np.sin(t)


def test_stiff_pole_at_h_lambda_minus_60():
    h = 0.01
    assert h * LAMBDA == -60.0
    with np.errstate(over="ignore", invalid="ignore"):
        with pytest.raises(IntegrationError, match="non-finite"):
            integrate(prothero_robinson, [2.0], 0.0, 1.0, h, method="rk4")
    t, x = integrate(prothero_robinson, [2.0], 0.0, 1.0, h, method="sdirk2")
    assert np.all(np.abs(x) <= 2.0)
    # after the fast transient the slow component is followed closely (L-stability damps the transient)
    slow = t >= 0.05
    assert np.max(np.abs(x[slow, 0] - np.cos(t[slow]))) < 1e-4


def test_stiff_system_with_slow_dynamics():
    """x1' = -6000 (x1 - x2) fast, x2' = x3, x3' = -x2 slow: at h = 0.01 the implicit method tracks the slow
    oscillation (x1 ~ x2 - x2'/6000 on the slow manifold) with an O(h^2) error."""
    def f(t, x):
        return np.array([LAMBDA * (x[0] - x[1]), x[2], -x[1]])

    t, x = integrate(f, [0.0, 1.0, 0.0], 0.0, 2.0, 0.01, method="sdirk2")
    np.testing.assert_allclose(x[:, 1], np.cos(t), atol=2e-5)
    late = t > 0.05
    # the slow-manifold offset -sin(t)/6000 ~ 1.7e-4 is resolved, not lost in the error
    np.testing.assert_allclose(x[late, 0], np.cos(t[late]) - np.sin(t[late]) / LAMBDA, atol=2e-5)


def test_user_jacobian_gives_the_same_step():
    def f(t, x):
        return np.array([LAMBDA * (x[0] - np.cos(t)) + x[1] ** 2, -x[0] * x[1]])

    def jac(t, x):
        return np.array([[LAMBDA, 2 * x[1]], [-x[1], -x[0]]])

    x = np.array([1.3, 0.4])
    # forward differences lose ~sqrt(eps) * |f| / |x| to cancellation (|f| ~ 2e3 here)
    np.testing.assert_allclose(finite_difference_jacobian(f, 0.2, x), jac(0.2, x), rtol=1e-6, atol=1e-4)
    np.testing.assert_allclose(sdirk2_step(f, 0.2, x, 0.01, jac=jac), sdirk2_step(f, 0.2, x, 0.01),
                               rtol=1e-10)


def test_newton_failure_names_the_time():
    # A zero "Jacobian" turns simplified Newton into fixed-point iteration, which diverges at h lambda = -60.
    with pytest.raises(IntegrationError, match=r"t=0\.5\b.*Newton"):
        sdirk2_step(prothero_robinson, 0.5, np.array([2.0]), 0.01, jac=lambda t, x: np.zeros((1, 1)))
    with pytest.raises(IntegrationError, match=r"step 1 of 10: sdirk2 step from t=0\b"):
        integrate(prothero_robinson, [2.0], 0.0, 0.1, 0.01, method="sdirk2", jac=lambda t, x: np.zeros((1, 1)))


def test_non_finite_state_raises_naming_the_time():
    def f(t, x):
        return np.where(t > 0.5, np.nan, -x)

    for method in available_methods():
        with pytest.raises(IntegrationError, match=r"step 51 of 100: .*t=0\.5\b"):
            integrate(f, [1.0], 0.0, 1.0, 0.01, method=method)
    with pytest.raises(IntegrationError, match="initial state"):
        integrate(f, [np.inf], 0.0, 1.0, 0.01)


def test_integer_step_counting():
    """t_k = t0 + k h: the last time is exactly t0 + n h, where the accumulated sum t += h has drifted."""
    t0, h, n = 0.3, 1e-3, 20_000
    t1 = t0 + n * h
    seen = []
    t_end, _ = integrate(lambda t, x: -x, [1.0], t0, t1, h, callback=lambda k, t, x: seen.append(t))
    accumulated = t0
    for _ in range(n):
        accumulated += h
    assert accumulated != t0 + n * h          # the naive loop would fail this test
    assert t_end == t0 + n * h
    assert seen[-1] == t0 + n * h and len(seen) == n + 1
    assert seen == [t0 + k * h for k in range(n + 1)]
    times, states = integrate(lambda t, x: -x, [1.0], t0, t0 + 1000 * h, h)
    np.testing.assert_array_equal(times, t0 + np.arange(1001) * h)
    assert states.shape == (1001, 1)


@pytest.mark.slow
def test_integer_step_counting_one_million_steps():
    t0, h = 0.0, 1e-3
    n = step_count(t0, t0 + 1000.0, h)
    assert n == 10**6
    t_end, _ = integrate(lambda t, x: x * 0.0, [1.0], t0, t0 + 1000.0, h, callback=lambda k, t, x: None)
    assert t_end == t0 + n * h == t0 + 1000.0


def test_step_count_rejects_non_multiples():
    assert step_count(0.0, 1.0, 0.1) == 10
    with pytest.raises(ValueError, match="multiple"):
        step_count(0.0, 1.0, 0.3)
    with pytest.raises(ValueError):
        step_count(1.0, 0.0, 0.1)
    with pytest.raises(ValueError):
        step_count(0.0, 1.0, 0.0)


@pytest.mark.parametrize("method", ["rk4", "sdirk2"])
def test_stepper_advance_matches_integrate(method):
    stepper = Stepper(logistic, method, 0.01)
    x = np.array([0.1])
    t = 0.0
    for _ in range(5):                  # five communication intervals of 10 substeps each
        x = stepper.advance(t, x, 0.1)
        t += 0.1
    _, states = integrate(logistic, [0.1], 0.0, 0.5, 0.01, method=method)
    np.testing.assert_allclose(x, states[-1], rtol=1e-13)
    np.testing.assert_allclose(stepper.step(0.0, [0.1]), states[1], rtol=1e-13)


def test_stepper_advance_uses_equal_substeps_that_land_on_the_interval():
    # x' = 1 integrates exactly, so the result is the elapsed time; an interval that is not a multiple of h
    # is split into ceil(interval/h) equal substeps.
    calls = []

    def f(t, x):
        calls.append(t)
        return np.ones(1)

    x = Stepper(f, "rk4", 0.03).advance(1.0, np.zeros(1), 0.1)
    assert x[0] == pytest.approx(0.1, rel=1e-14)
    assert len(calls) == 4 * 4          # 4 substeps of 0.025, 4 stages each
    assert max(calls) == pytest.approx(1.1, rel=1e-14)


def _nanosecond_steps(step_ns: int, n: int) -> set[float]:
    """The distinct step sizes a host keeping time in integer nanoseconds hands an FMU over n steps (libcosim:
    h = t(k+1) - t(k), each t the count of ns as a double in seconds)."""
    return {((k + 1) * step_ns) / 1e9 - (k * step_ns) / 1e9 for k in range(n)}


def test_substep_count_ignores_a_hosts_nanosecond_float_noise():
    # libcosim's 1 ms steps over the ch6 runs' 10 s: 13 distinct doubles, among them 0.0010000000000012221
    # (624 of the steps from t = 8 s), which ceil(interval / h * (1 - 1e-12)) split into 3 substeps of 0.5 ms
    steps = _nanosecond_steps(1_000_000, 10_000)
    assert 0.0010000000000012221 in steps and len(steps) > 5
    assert math.ceil(0.0010000000000012221 / 5e-4 * (1.0 - 1e-12)) == 3  # the old rule's count
    longer = _nanosecond_steps(1_000_000, 1_000_000) | _nanosecond_steps(10_000_000, 100_000)  # 1000 s
    for internal in (1e-3, 5e-4, 2.5e-4, 1e-4, 1e-3 / 3):
        for h in sorted(steps | longer):
            nominal = 1e-3 if abs(h - 1e-3) < 1e-9 else 1e-2
            assert substep_count(h, internal) == substep_count(nominal, internal) == round(nominal / internal), \
                (h, internal)


def test_substep_count_is_ceil_outside_the_tolerance():
    assert substep_count(1e-3, 1e-3) == 1 and substep_count(0.1, 0.03) == 4 and substep_count(1e-5, 1e-3) == 1
    assert substep_count(1e-3 * (1 + 10 * SUBSTEP_RTOL), 5e-4) == 3   # a step longer on purpose: one more
    assert substep_count(1e-3 * (1 + 0.5 * SUBSTEP_RTOL), 5e-4) == 2  # within the tolerance: rounded
    assert substep_count(1e-3 * (1 - 10 * SUBSTEP_RTOL), 5e-4) == 2


@pytest.mark.parametrize("h", [0.0010000000000012221, 0.0009999999999994458])
def test_advance_takes_the_same_substeps_at_a_noisy_step(h):
    """Stepper.advance and rk4_advance at libcosim's step sizes: the substeps of h = 1e-3, each h / 2."""
    for advance in (lambda f, t, x, i: Stepper(lambda t, x: f(x), "rk4", 5e-4).advance(t, x, i),
                    lambda f, t, x, i: rk4_advance(f, t, x, i, 5e-4)):
        calls = []

        def f(x):
            calls.append(1)
            return -x

        x = advance(f, 8.0, np.ones(1), h)
        assert len(calls) == 2 * 4
        assert x[0] == pytest.approx(math.exp(-h), rel=1e-12)


def test_stepper_rejects_bad_configuration():
    with pytest.raises(ValueError, match="available"):
        Stepper(logistic, "euler", 0.01)
    with pytest.raises(ValueError):
        Stepper(logistic, "rk4", -0.01)
    with pytest.raises(ValueError, match="explicit"):
        Stepper(logistic, "rk4", 0.01, jac=lambda t, x: np.zeros((1, 1)))


def test_rk4_step_single():
    # one step on x' = x is the degree-4 Taylor polynomial of e^h
    h = 0.1
    assert rk4_step(lambda t, x: x, 0.0, np.array([1.0]), h)[0] == pytest.approx(
        sum(h**k / math.factorial(k) for k in range(5)), rel=1e-15)
