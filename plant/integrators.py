"""Fixed-step integrators for x_dot = f(t, x) on numpy vectors.

Two one-step methods, selected by name (``available_methods()``):

* ``"rk4"``: the classical explicit Runge-Kutta method, order 4. Cheap, but its stability region reaches
  only to h*lambda ~ -2.79 on the real axis. The T3-776 motors put poles near -D/J ~ -2500 to -6100 1/s
  (eq 3.56; reference controllers-ch5 §10.3), which is why the report needed a 0.1 ms step.
* ``"sdirk2"``: the 2-stage singly diagonally implicit Runge-Kutta method of Alexander (1977),
  gamma = 1 - 1/sqrt(2),

      c = [gamma, 1],  A = [[gamma, 0], [1 - gamma, gamma]],  b = [1 - gamma, gamma].

  Order 2, and L-stable because it is stiffly accurate (b = last row of A, so x_{k+1} is the last stage):
  the stability function R(z) -> 0 as z -> -inf, so a stiff motor pole is damped out at any step instead of
  forcing the step below 1/|lambda|. Each stage solves Y = base + h gamma f(t_c, Y) by simplified Newton
  iterations with one iteration matrix I - h gamma J per step (J from ``jac(t, x)`` or a forward-difference
  Jacobian at the start of the step; both stages share it because A has one diagonal value).

Time is counted in integer steps (t_k = t0 + k h) so long runs do not drift as ``t += h`` does (design §3.5).
Failures raise :class:`plant.errors.IntegrationError` naming the time: a non-finite state, or a Newton
iteration that diverges or does not converge.
"""
from __future__ import annotations

import math
from typing import Callable

import numpy as np
from scipy.linalg import lu_factor, lu_solve

from .errors import IntegrationError

RHS = Callable[[float, np.ndarray], np.ndarray]
Jacobian = Callable[[float, np.ndarray], np.ndarray]

SDIRK2_GAMMA = 1.0 - 1.0 / math.sqrt(2.0)

# Newton tolerances, per component: |increment| <= atol + rtol * max(|x|, |Y|). Tight by default: the
# iteration matrix is usually good (the motor and arm models are nearly linear over a step) and two or
# three iterations reach these, while a loose tolerance would put a Newton error on top of the O(h^2) one.
NEWTON_RTOL = 1e-10
NEWTON_ATOL = 1e-12
MAX_NEWTON = 10

# Relative tolerance within which interval / h counts as a whole number of substeps. A host that keeps time
# in integer nanoseconds (libcosim) hands an FMU h = t(k+1) - t(k) in double: from t = 8 s a nominal 1 ms
# step arrives as 0.0010000000000012221 s (1.2e-12 relative), and ceil() would then take one substep more
# than at exactly 1e-3 (3 RK4 substeps of the ch6 plant instead of 2: a different integration, 8e-6 rad
# apart after 10 s). 1e-9 is far above double round-off of times up to ~1e6 s of nanosecond grids (the
# noise is ~1e-16 * t / h) and far below any step a user would choose on purpose (a substep 1e-9 longer
# than the internal step changes RK4's stability and accuracy by that relative amount).
SUBSTEP_RTOL = 1e-9


def available_methods() -> tuple[str, ...]:
    """Names accepted by ``method=``."""
    return tuple(_STEPS)


def substep_count(interval: float, h: float, rtol: float = SUBSTEP_RTOL) -> int:
    """Number of equal substeps of at most ~h covering ``interval``: ``round(interval / h)`` when interval / h
    is within ``rtol`` (relative) of that whole number, else ``ceil(interval / h)``; at least 1.

    The rounding makes the count independent of the float noise in a host's step size (``SUBSTEP_RTOL``);
    the price is a substep that may exceed h by the relative amount rtol."""
    r = interval / h
    n = round(r)
    if n >= 1 and abs(r - n) <= rtol * n:
        return n
    return max(1, math.ceil(r))


# ------------------------------------------------------------------------------------------------- steps
def rk4_step(f: RHS, t: float, x: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step of length h from (t, x)."""
    half = 0.5 * h
    k1 = f(t, x)
    k2 = f(t + half, x + half * k1)
    k3 = f(t + half, x + half * k2)
    k4 = f(t + h, x + h * k3)
    return x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def finite_difference_jacobian(f: RHS, t: float, x: np.ndarray, fx: np.ndarray | None = None) -> np.ndarray:
    """Forward-difference df/dx at (t, x), one column per state; ``fx`` = f(t, x) if already known."""
    x = np.asarray(x, dtype=float)
    fx = np.asarray(f(t, x) if fx is None else fx, dtype=float)
    # sqrt(eps) balances truncation against cancellation; the floor of 1 keeps the increment from
    # vanishing at zero states (the iteration matrix only needs a few correct digits).
    delta = math.sqrt(np.finfo(float).eps) * np.maximum(np.abs(x), 1.0)
    jac = np.empty((fx.size, x.size))
    for j in range(x.size):
        xp = x.copy()
        xp[j] += delta[j]
        # the increment actually representable, so roundoff in x + delta does not bias the column
        dj = xp[j] - x[j]
        jac[:, j] = (np.asarray(f(t, xp), dtype=float) - fx) / dj
    return jac


def sdirk2_step(f: RHS, t: float, x: np.ndarray, h: float, jac: Jacobian | None = None, *,
                rtol: float = NEWTON_RTOL, atol: float = NEWTON_ATOL,
                max_newton: int = MAX_NEWTON) -> np.ndarray:
    """One L-stable 2-stage SDIRK step (Alexander, gamma = 1 - 1/sqrt(2)) of length h from (t, x)."""
    x = np.asarray(x, dtype=float)
    hg = h * SDIRK2_GAMMA
    J = np.asarray(jac(t, x), dtype=float) if jac is not None else finite_difference_jacobian(f, t, x)
    if J.shape != (x.size, x.size):
        raise IntegrationError(f"sdirk2 step from t={t:.12g}: jacobian has shape {J.shape}, "
                               f"expected {(x.size, x.size)}")
    if not np.all(np.isfinite(J)):
        raise IntegrationError(f"sdirk2 step from t={t:.12g} (h={h:g}): non-finite Jacobian "
                               f"(f is not finite near the state)")
    lu = lu_factor(np.eye(x.size) - hg * J, check_finite=False)
    solve = _NewtonSolver(f, lu, hg, x, t, h, rtol, atol, max_newton)

    y1 = solve(t + SDIRK2_GAMMA * h, base=x, guess=x, stage=1)
    # k1 from the stage equation instead of f(Y1): exact at convergence, and free of the amplified Newton
    # residual a stiff f would multiply.
    k1 = (y1 - x) / hg
    base2 = x + (h * (1.0 - SDIRK2_GAMMA)) * k1
    # Y1 is the better guess for stiff components (already near their fast equilibrium) than an extrapolation.
    return solve(t + h, base=base2, guess=y1, stage=2)


class _NewtonSolver:
    """Simplified Newton for Y = base + hg f(t_c, Y) with a fixed factored iteration matrix I - hg J."""

    def __init__(self, f, lu, hg, x, t, h, rtol, atol, max_newton):
        self.f, self.lu, self.hg = f, lu, hg
        self.x_abs = np.abs(x)
        self.t, self.h = t, h
        self.rtol, self.atol, self.max_newton = rtol, atol, max_newton

    def __call__(self, tc: float, base: np.ndarray, guess: np.ndarray, stage: int) -> np.ndarray:
        y = np.array(guess, dtype=float)
        previous = None
        for _ in range(self.max_newton):
            residual = y - base - self.hg * np.asarray(self.f(tc, y), dtype=float)
            dy = lu_solve(self.lu, -residual, check_finite=False)
            y = y + dy
            if not np.all(np.isfinite(y)):
                raise IntegrationError(f"sdirk2 step from t={self.t:.12g} (h={self.h:g}), stage {stage}: "
                                       f"non-finite Newton iterate")
            norm = float(np.max(np.abs(dy) / (self.atol + self.rtol * np.maximum(self.x_abs, np.abs(y)))))
            if norm <= 1.0:
                return y
            if previous is not None:
                rate = norm / previous
                if rate >= 1.0:
                    raise IntegrationError(
                        f"sdirk2 step from t={self.t:.12g} (h={self.h:g}), stage {stage}: Newton iteration "
                        f"diverges (contraction {rate:.3g}); reduce h or supply a better jac")
                # Remaining error of a linearly converging iteration ~ rate/(1-rate) * last increment.
                if rate / (1.0 - rate) * norm <= 1.0:
                    return y
            previous = norm
        raise IntegrationError(
            f"sdirk2 step from t={self.t:.12g} (h={self.h:g}), stage {stage}: Newton did not converge in "
            f"{self.max_newton} iterations (last scaled increment {norm:.3g}); reduce h or supply jac")


_STEPS = {"rk4": rk4_step, "sdirk2": sdirk2_step}
_isfinite, _total = math.isfinite, np.add.reduce
_IMPLICIT = {"sdirk2"}


# ------------------------------------------------------------------------------------------------ stepper
class Stepper:
    """A configured one-step method: ``step(t, x)`` advances one step h; ``advance(t, x, interval)`` one
    communication interval in equal substeps (what an FMU's do_step needs).
    """

    def __init__(self, f: RHS, method: str, h: float, jac: Jacobian | None = None, *,
                 rtol: float = NEWTON_RTOL, atol: float = NEWTON_ATOL, max_newton: int = MAX_NEWTON):
        if method not in _STEPS:
            raise ValueError(f"unknown integration method {method!r}; available: {', '.join(available_methods())}")
        if not (math.isfinite(h) and h > 0):
            raise ValueError(f"step h must be finite and > 0, got {h}")
        if jac is not None and method not in _IMPLICIT:
            raise ValueError(f"method {method!r} is explicit and takes no jac")
        self.f, self.method, self.h, self.jac = f, method, float(h), jac
        if method in _IMPLICIT:
            options = dict(jac=jac, rtol=rtol, atol=atol, max_newton=max_newton)
            self._step = lambda t, x, h: sdirk2_step(f, t, x, h, **options)
        else:
            self._step = lambda t, x, h: rk4_step(f, t, x, h)

    def __repr__(self) -> str:
        return f"Stepper(method={self.method!r}, h={self.h:g})"

    def step(self, t: float, x: np.ndarray) -> np.ndarray:
        """The state at t + h."""
        return self._checked_step(t, np.asarray(x, dtype=float), self.h)

    def advance(self, t: float, x: np.ndarray, interval: float) -> np.ndarray:
        """The state at t + interval, in n = substep_count(interval, h) equal substeps
        of interval / n (<= h up to SUBSTEP_RTOL).

        Substep times are t + k * (interval / n) (integer counting); the last one lands on t + interval.
        """
        if not (math.isfinite(interval) and interval >= 0):
            raise ValueError(f"interval must be finite and >= 0, got {interval}")
        x = np.asarray(x, dtype=float)
        if interval == 0:
            return x.copy()
        # an interval that is a multiple of h up to a host's float noise keeps its count (substep_count)
        n = substep_count(interval, self.h)
        hs = interval / n
        for k in range(n):
            x = self._checked_step(t + k * hs, x, hs)
        return x

    def _checked_step(self, t: float, x: np.ndarray, h: float) -> np.ndarray:
        x_next = self._step(t, x, h)
        # one reduction: NaN or inf make the sum non-finite (an overflowing finite sum is checked in full);
        # np.all(np.isfinite(.)) costs ~3 us per step in numpy's reduction wrappers
        if not _isfinite(_total(x_next)) and not np.all(np.isfinite(x_next)):
            bad = np.flatnonzero(~np.isfinite(x_next)).tolist()
            raise IntegrationError(f"{self.method} step from t={t:.12g} to t={t + h:.12g}: "
                                   f"non-finite state (components {bad})")
        return x_next


def rk4_advance(f: Callable[[np.ndarray], np.ndarray], t: float, x: np.ndarray, interval: float,
                h: float, components: np.ndarray | None = None) -> np.ndarray:
    """``Stepper(lambda t, x: f(x), "rk4", h).advance(t, x, interval)`` for an autonomous ``f(x)``: the
    same substeps, the same arithmetic (rk4_step's) and the same errors, with less Python per substep
    (what a plant FMU's doStep runs thousands of times a second). ``components``: the number an error
    message gives each entry of x (default its index; for a state kept in another coordinate order)."""
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"step h must be finite and > 0, got {h}")
    if not (math.isfinite(interval) and interval >= 0):
        raise ValueError(f"interval must be finite and >= 0, got {interval}")
    x = np.asarray(x, dtype=float)
    if interval == 0:
        return x.copy()
    n = substep_count(interval, h)
    hs = interval / n
    half, sixth = 0.5 * hs, hs / 6.0
    isfinite = math.isfinite
    for k in range(n):
        k1 = f(x)
        k2 = f(x + half * k1)
        k3 = f(x + half * k2)
        k4 = f(x + hs * k3)
        x_next = x + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        # one dot product: NaN or inf make it non-finite (an overflowing finite one is checked in full)
        if not isfinite(x_next.dot(x_next)) and not np.all(np.isfinite(x_next)):
            tk = t + k * hs
            bad = np.flatnonzero(~np.isfinite(x_next))
            bad = sorted((bad if components is None else np.asarray(components)[bad]).tolist())
            raise IntegrationError(f"rk4 step from t={tk:.12g} to t={tk + hs:.12g}: non-finite state "
                                   f"(components {bad})")
        x = x_next
    return x


# ---------------------------------------------------------------------------------------------- integrate
def step_count(t0: float, t1: float, h: float) -> int:
    """The integer n with t0 + n h = t1 (to 1e-9 relative); ValueError if t1 - t0 is not a multiple of h."""
    if not (math.isfinite(h) and h > 0):
        raise ValueError(f"step h must be finite and > 0, got {h}")
    span = t1 - t0
    if not math.isfinite(span) or span < 0:
        raise ValueError(f"need finite t1 >= t0, got t0={t0}, t1={t1}")
    n = round(span / h)
    if abs(n * h - span) > 1e-9 * max(abs(span), h):
        raise ValueError(f"t1 - t0 = {span!r} is not an integer multiple of h = {h!r}")
    return int(n)


def integrate(f: RHS, x0, t0: float, t1: float, h: float, method: str = "rk4",
              callback: Callable[[int, float, np.ndarray], None] | None = None,
              jac: Jacobian | None = None, **newton_options):
    """Integrate x_dot = f(t, x) from t0 to t1 with n = (t1 - t0)/h fixed steps of ``method``.

    Step k ends at t_k = t0 + k h (never an accumulated sum), so the last time is exactly t0 + n h.
    Without ``callback``: returns ``(times, states)``, arrays of shapes (n+1,) and (n+1, len(x0)).
    With ``callback``: calls ``callback(k, t_k, x_k)`` for k = 0..n, stores nothing, and returns the final
    ``(t_n, x_n)``. ``jac`` and ``newton_options`` (rtol, atol, max_newton) apply to implicit methods.
    """
    n = step_count(t0, t1, h)
    stepper = Stepper(f, method, h, jac, **newton_options)
    x = np.array(x0, dtype=float)
    if x.ndim != 1:
        raise ValueError(f"x0 must be a 1-D state vector, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise IntegrationError(f"non-finite initial state at t={t0:.12g}")
    record = callback is None
    if record:
        states = np.empty((n + 1, x.size))
        states[0] = x
    else:
        callback(0, t0, x)
    for k in range(n):
        try:
            x = stepper.step(t0 + k * h, x)
        except IntegrationError as exc:
            raise IntegrationError(f"step {k + 1} of {n}: {exc}") from exc
        if record:
            states[k + 1] = x
        else:
            callback(k + 1, t0 + (k + 1) * h, x)
    if record:
        return t0 + np.arange(n + 1) * h, states
    return t0 + n * h, x
