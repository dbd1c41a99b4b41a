"""Least-squares estimation of constant linear parameters (report §6.2) and its termination rule (§6.5-6.6).

Source: Tesar, Tosunoglu & Lin (1990), seed ``002_28ef8c0aea08b32c.txt``, eqs 6.42-6.58 (L3796-L3922) and
the termination remedy (L4786, L4790); restated in ``docs/reference/adaptive-ch6.md`` §2 and §5.

For Z0(t) a = U(t) the cost J = int_0^t e^{-sigma (t-s)} |Z0 a_hat - U|^2 ds (6.42) gives

    d(R^-1)/dt = Z0'Z0 - sigma R^-1                         (6.47)
    dR/dt      = sigma R - R Z0'Z0 R                         (6.48, Riccati form)
    da_hat/dt  = -R Z0' eps,   eps = Z0 a_hat - U = Z0 a_tilde      (6.50-6.51)

and, with sigma = 0, a_tilde(t) = R(t) R(0)^-1 a_tilde(0) (6.58; 6.56 with the factor e^{-sigma t}).

**Information form (used).** Integrating the Riccati equation explicitly at a 1 ms step with R(0) = 1e3-1e4 I
is fragile (adaptive-ch6.md §2, numerical advice), and so is integrating a_hat against the stiff term
R Z0'Z0. The estimator therefore carries the information matrix Lam = R^-1 and the information vector
eta = Lam a_hat, both plain integrals:

    Lam' = Z0'Z0 - sigma Lam,          eta' = Z0'U - sigma eta + g,        a_hat = Lam^-1 eta

where g is any extra term of the update law written as a_hat' = R (g - Z0' eps) (g = 0 for pure least
squares; g = rho(1/2 Z2' - Z1' e) for the adaptive law 6.98). Differentiating a_hat = Lam^-1 eta recovers
6.48 and 6.50/6.98 exactly. Because Lam and eta are linear in the data, a_tilde = e^{-sigma t} Lam(t)^-1
Lam(0) a_tilde(0) holds for *any* quadrature of the two integrals (the same one for both) when U = Z0 a:
claim 2 of adaptive-ch6.md §8 holds to round-off, not just to the integration error.

**Termination** (§6.5 remedy, L4786; §6.6 rule, L4790): stop estimating when trace(R) decreases by less
than a threshold over one update step (the report: 0.5 per 10 ms step, "from experience"), then freeze
a_hat and R. :class:`TerminationRule` implements the per-step form and the rate form (trace units per
second; 0.5 per 10 ms = 50 /s) with the edge cases of adaptive-ch6.md §9 F4: never at the first check
(no previous trace), and only once trace(R) has been seen to fall by at least the threshold, since with
held data Z0(0) = 0 gives no decrease over the first interval.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgesv as _dgesv

__all__ = [
    "riccati_rate",
    "information_rate",
    "estimate_rate",
    "ls_lyapunov",
    "ls_lyapunov_rate",
    "closed_form_error",
    "InformationLS",
    "TerminationRule",
]


# ------------------------------------------------------------------------------- small dense linear algebra
# np.linalg.inv / solve spend ~5 us per call in argument checks around a sub-microsecond LAPACK call on the
# 6x6..13x13 matrices of the controllers. These call the same gufuncs under the same error state, so the
# results are bitwise those of numpy (and a singular matrix still raises LinAlgError); anything but a float64
# square matrix (and a float64 right-hand side) goes through numpy itself.
try:  # numpy >= 1.8 keeps its LAPACK gufuncs here (private; the fallback keeps working without them)
    from numpy.linalg import _umath_linalg as _gufuncs

    _GU_INV, _GU_SOLVE1, _GU_SOLVE = _gufuncs.inv, _gufuncs.solve1, _gufuncs.solve
except (ImportError, AttributeError):  # pragma: no cover - exotic numpy builds
    _GU_INV = _GU_SOLVE1 = _GU_SOLVE = None

_F64 = np.dtype(np.float64)


def _raise_singular(err, flag):
    raise np.linalg.LinAlgError("Singular matrix")


def _square_f64(a) -> bool:
    return (type(a) is np.ndarray and a.dtype == _F64 and a.ndim == 2 and a.shape[0] == a.shape[1]
            and a.shape[0] > 0)


def _inv_f64(a: np.ndarray) -> np.ndarray:
    """:func:`fast_inv` for a known float64 square ndarray (no argument checks)."""
    if _GU_INV is None:  # pragma: no cover
        return np.linalg.inv(a)
    with np.errstate(call=_raise_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _GU_INV(a, signature="d->d")


def _solve1_f64(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`fast_solve` for a known float64 square ndarray and float64 vector (no argument checks)."""
    if _GU_SOLVE1 is None:  # pragma: no cover
        return np.linalg.solve(a, b)
    with np.errstate(call=_raise_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _GU_SOLVE1(a, b, signature="dd->d")


# The adaptive controller's per-evaluation solve a_hat = Lam^-1 eta and its trace(R) = trace(Lam^-1): LAPACK's
# dgesv called through scipy's wrapper, without numpy's error-state context manager (~1 us of the ~3 us of
# _solve1_f64 at 10 x 10). dgesv is what numpy's solve and inv run (LU with partial pivoting; inv solves against
# the identity), so where numpy and scipy load the same LAPACK build the numbers are bitwise numpy's (checked
# in tests/controllers/test_adaptive.py), elsewhere equal to round-off. Float64 arrays only; a singular
# matrix raises LinAlgError like numpy.
_EYES: dict[int, np.ndarray] = {}


def lapack_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)`` for a float64 square matrix and vector, by LAPACK dgesv directly."""
    _, _, x, info = _dgesv(a, b)
    if info:
        raise np.linalg.LinAlgError("Singular matrix" if info > 0 else f"dgesv: illegal argument {-info}")
    return x


def lapack_inv(a: np.ndarray) -> np.ndarray:
    """``np.linalg.inv(a)`` for a float64 square matrix, by LAPACK dgesv against the identity."""
    n = a.shape[0]
    eye = _EYES.get(n)
    if eye is None:
        eye = _EYES[n] = np.eye(n)
        eye.setflags(write=False)  # dgesv copies its right-hand side; the identity is shared
    _, _, x, info = _dgesv(a, eye)
    if info:
        raise np.linalg.LinAlgError("Singular matrix" if info > 0 else f"dgesv: illegal argument {-info}")
    return x


def fast_inv(a: np.ndarray) -> np.ndarray:
    """``np.linalg.inv(a)``, bitwise, without numpy's per-call overhead for a float64 square matrix."""
    if _GU_INV is None or not _square_f64(a):
        return np.linalg.inv(a)
    with np.errstate(call=_raise_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return _GU_INV(a, signature="d->d")


def fast_solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.linalg.solve(a, b)``, bitwise, without numpy's per-call overhead (float64, b of 1 or 2 dims)."""
    if (_GU_SOLVE is None or not _square_f64(a) or type(b) is not np.ndarray or b.dtype != _F64
            or b.ndim not in (1, 2) or b.shape[0] != a.shape[0]):
        return np.linalg.solve(a, b)
    gufunc = _GU_SOLVE1 if b.ndim == 1 else _GU_SOLVE
    with np.errstate(call=_raise_singular, invalid="call", over="ignore", divide="ignore", under="ignore"):
        return gufunc(a, b, signature="dd->d")


# ---------------------------------------------------------------------------------- the report's forms
def information_rate(Lam: np.ndarray, Z0: np.ndarray, sigma: float = 0.0) -> np.ndarray:
    """d(R^-1)/dt = Z0'Z0 - sigma R^-1 (6.47)."""
    return Z0.T @ Z0 - sigma * Lam


def riccati_rate(R: np.ndarray, Z0: np.ndarray, sigma: float = 0.0) -> np.ndarray:
    """dR/dt = sigma R - R Z0'Z0 R (6.48); for reference and tests (the estimator uses the information form)."""
    RZ = R @ Z0.T
    return sigma * R - RZ @ RZ.T


def estimate_rate(R: np.ndarray, Z0: np.ndarray, U: np.ndarray, a_hat: np.ndarray,
                  extra: np.ndarray | None = None) -> np.ndarray:
    """da_hat/dt = R (extra - Z0' eps), eps = Z0 a_hat - U (6.50; 6.98 with extra = rho(Z2'/2 - Z1'e))."""
    g = -Z0.T @ (Z0 @ a_hat - U)
    if extra is not None:
        g = g + extra
    return R @ g


def ls_lyapunov(a_tilde: np.ndarray, Lam: np.ndarray) -> float:
    """V = a_tilde' R^-1 a_tilde (6.53)."""
    return float(a_tilde @ Lam @ a_tilde)


def ls_lyapunov_rate(a_tilde: np.ndarray, Lam: np.ndarray, Z0: np.ndarray, sigma: float = 0.0) -> float:
    """dV/dt = -eps'eps - sigma V (6.54), eps = Z0 a_tilde."""
    eps = Z0 @ a_tilde
    return float(-eps @ eps - sigma * (a_tilde @ Lam @ a_tilde))


def closed_form_error(Lam_t: np.ndarray, Lam_0: np.ndarray, a_tilde_0: np.ndarray, t: float,
                      sigma: float = 0.0) -> np.ndarray:
    """a_tilde(t) = e^{-sigma t} R(t) R^-1(0) a_tilde(0) (6.56; 6.58 for sigma = 0)."""
    return math.exp(-sigma * t) * fast_solve(np.asarray(Lam_t, dtype=float), Lam_0 @ a_tilde_0)


# ---------------------------------------------------------------------------------- information form
class InformationLS:
    """Least squares in information form: states Lam = R^-1 (p x p) and eta = Lam a_hat (p).

    ``pack``/``unpack`` give the flat layout [eta; Lam.ravel()] the controllers keep among their continuous
    states. ``sigma`` is the forgetting rate of 6.42 (the report's runs use 0, L4265).
    """

    def __init__(self, n_params: int = 10, sigma: float = 0.0):
        if int(n_params) != n_params or n_params < 1:
            raise ValueError(f"n_params: expected a positive integer, got {n_params!r}")
        sigma = float(sigma)
        if not math.isfinite(sigma) or sigma < 0:
            raise ValueError(f"sigma: expected a finite number >= 0, got {sigma!r}")
        self.p = int(n_params)
        self.sigma = sigma

    @property
    def size(self) -> int:
        return self.p + self.p * self.p

    # ------------------------------------------------------------------------------------ layout
    def initial(self, a0, R0) -> np.ndarray:
        """Flat state for a_hat(0) = a0 and R(0) = R0 (scalar: R0 I; vector: diagonal; or a matrix).

        Strictly R(0) = infinity (R^-1(0) = 0); the report uses a large finite diagonal (1e3 I in §6.4,
        1e4 I in §6.6; L4270, L4790), whose influence fades as in 6.52."""
        a0 = np.asarray(a0, dtype=float)
        if a0.shape != (self.p,):
            raise ValueError(f"a0: expected {self.p} values, got shape {a0.shape}")
        R0 = np.asarray(R0, dtype=float)
        if R0.ndim == 0:
            R0 = float(R0) * np.eye(self.p)
        elif R0.ndim == 1:
            R0 = np.diag(R0)
        if R0.shape != (self.p, self.p):
            raise ValueError(f"R0: expected a scalar, {self.p} diagonal entries or a {self.p}x{self.p} matrix")
        R0 = 0.5 * (R0 + R0.T)
        try:
            np.linalg.cholesky(R0)
        except np.linalg.LinAlgError:
            raise ValueError("R0: must be symmetric positive definite") from None
        Lam0 = np.linalg.inv(R0)
        Lam0 = 0.5 * (Lam0 + Lam0.T)
        return self.pack(Lam0, Lam0 @ a0)

    def pack(self, Lam: np.ndarray, eta: np.ndarray) -> np.ndarray:
        return np.concatenate([eta, Lam.ravel()])

    def unpack(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(Lam, eta) from the flat state; Lam symmetrised (round-off of the integrator)."""
        p = self.p
        Lam = x[p:p + p * p].reshape(p, p)
        return 0.5 * (Lam + Lam.T), x[:p]

    # --------------------------------------------------------------------------------- quantities
    @staticmethod
    def estimate(Lam: np.ndarray, eta: np.ndarray) -> np.ndarray:
        """a_hat = Lam^-1 eta."""
        return fast_solve(Lam, eta)

    @staticmethod
    def covariance(Lam: np.ndarray) -> np.ndarray:
        """R = Lam^-1."""
        R = fast_inv(Lam)
        return 0.5 * (R + R.T)

    @staticmethod
    def trace_R(Lam: np.ndarray) -> float:
        """trace(R), the report's excitation indicator (Figs 6.4(t), 6.6(z), 6.7(z))."""
        return float(np.trace(fast_inv(Lam)))

    # ------------------------------------------------------------------------------------- dynamics
    def rates(self, Lam: np.ndarray, eta: np.ndarray, Z0: np.ndarray, U: np.ndarray,
              extra: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(Lam', eta') for data (Z0, U) and the extra update term g (see the module docstring)."""
        dLam = Z0.T @ Z0 - self.sigma * Lam
        deta = Z0.T @ U - self.sigma * eta
        if extra is not None:
            deta = deta + extra
        return dLam, deta

    def derivative(self, x: np.ndarray, Z0: np.ndarray, U: np.ndarray,
                   extra: np.ndarray | None = None) -> np.ndarray:
        Lam, eta = self.unpack(x)
        dLam, deta = self.rates(Lam, eta, Z0, U, extra)
        return self.pack(dLam, deta)

    def estimate_derivative(self, x: np.ndarray, dx: np.ndarray) -> np.ndarray:
        """da_hat/dt = Lam^-1 (eta' - Lam' a_hat) from the state and its derivative (equals 6.50/6.98)."""
        Lam, eta = self.unpack(x)
        dLam, deta = self.unpack(dx)
        a = fast_solve(Lam, eta)
        return fast_solve(Lam, deta - dLam @ a)

    def discrete_step(self, x: np.ndarray, Z0: np.ndarray, U: np.ndarray, dt: float,
                      extra: np.ndarray | None = None) -> np.ndarray:
        """Exact update over dt with Z0, U (and extra) held: Lam <- e^{-sigma dt} Lam + phi(dt) Z0'Z0,
        phi = (1 - e^{-sigma dt})/sigma (= dt for sigma = 0); the same for eta. For sigma = 0 this is
        R_{k+1} = (R_k^-1 + Z0'Z0 dt)^-1 of adaptive-ch6.md §2."""
        Lam, eta = self.unpack(x)
        s = self.sigma
        decay = math.exp(-s * dt)
        phi = dt if s == 0.0 else (1.0 - decay) / s
        g = Z0.T @ U if extra is None else Z0.T @ U + extra
        return self.pack(decay * Lam + phi * (Z0.T @ Z0), decay * eta + phi * g)


# ------------------------------------------------------------------------------------------ termination
@dataclass(frozen=True)
class TerminationRule:
    """Stop estimating when trace(R) stops falling (§6.5 remedy; §6.6: "decrement less than 0.5 over an
    update step", L4790).

    ``threshold``: decrease of trace(R) per check (``per="step"``, the report's form) or per second
    (``per="second"``: the decrease over the check divided by its length; 0.5 per 10 ms = 50 /s), so a
    rule keeps its meaning when the update interval changes (adaptive-ch6.md §5.3).
    ``interval``: seconds between checks; None: the controller's update interval (every sample when the
    controller updates continuously). ``min_time``: no stop before t0 + min_time.

    Edge cases (adaptive-ch6.md §9 F4): the first check only records trace(R) (never a stop at t0); the
    rule is *armed* only after one check has seen trace(R) fall by at least the threshold ("once trace(R)
    has started to fall": with the held Z0(0) = 0 of mode A, R does not move over the first interval);
    after a stop the caller freezes a_hat and R. A trace that never falls by the threshold never stops.

    The rule's state is a small float array (:attr:`STATE` names its entries) kept among the controller's
    states, so it travels with them (FMU state save/restore, monolithic integration).
    """

    threshold: float = 0.5
    per: str = "step"
    interval: float | None = None
    min_time: float = 0.0

    STATE = ("checks", "t_prev", "trace_prev", "armed", "stopped", "t_stop", "trace_stop")
    PERS = ("step", "second")

    def __post_init__(self):
        if self.per not in self.PERS:
            raise ValueError(f"per: expected one of {self.PERS}, got {self.per!r}")
        th = float(self.threshold)
        if not math.isfinite(th) or th <= 0:
            raise ValueError(f"threshold: expected a finite number > 0, got {self.threshold!r}")
        if self.interval is not None and not (math.isfinite(self.interval) and self.interval > 0):
            raise ValueError(f"interval: expected None or a number > 0, got {self.interval!r}")
        if not (math.isfinite(self.min_time) and self.min_time >= 0):
            raise ValueError(f"min_time: expected a number >= 0, got {self.min_time!r}")

    @staticmethod
    def initial_state() -> np.ndarray:
        """All finite (the state travels with continuous states that integrators check for finiteness)."""
        return np.zeros(len(TerminationRule.STATE))

    @staticmethod
    def stopped(state: np.ndarray) -> bool:
        return bool(state[4])

    def check_interval(self, default: float) -> float:
        """Seconds between checks (0: every sample)."""
        return self.interval if self.interval is not None else float(default)

    def due(self, state: np.ndarray, t: float, default_interval: float) -> bool:
        """Is a check due at t? (always at the first sample; then every check interval, to 1e-9 of it)."""
        if state[4]:
            return False
        if not state[0]:
            return True
        dt = self.check_interval(default_interval)
        return t - state[1] >= dt * (1.0 - 1e-9)

    def decrease(self, state: np.ndarray, t: float, trace: float) -> float | None:
        """The measured decrease (per step or per second) since the last check; None at the first check."""
        if not state[0]:
            return None
        d = state[2] - trace
        if self.per == "second":
            span = t - state[1]
            return d / span if span > 0 else None
        return d

    def update(self, state: np.ndarray, t: float, trace: float, t0: float = 0.0) -> np.ndarray:
        """The state after a check at t with the current trace(R); ``stopped`` becomes 1 on a stop."""
        s = np.array(state, dtype=float)
        if s[4]:
            return s
        d = self.decrease(s, t, trace)
        th = float(self.threshold)
        if d is not None:
            if s[3] and d < th and t - t0 >= self.min_time * (1.0 - 1e-12):
                s[4], s[5], s[6] = 1.0, t, trace
            elif d >= th:
                s[3] = 1.0
        s[0] += 1.0
        s[1], s[2] = t, trace
        return s

    @classmethod
    def report_6_6(cls) -> "TerminationRule":
        """The §6.6 rule: decrease < 0.5 over one update step (L4790)."""
        return cls(threshold=0.5, per="step")
