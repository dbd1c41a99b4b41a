"""Model-free gain design: pole placement, the Lyapunov matrix P, computed-torque gains.

Sources (seed files in ``../shared/seeds`` beside the project root):

Report, Tesar, Tosunoglu & Lin (1990), ``002_28ef8c0aea08b32c.txt``
- Error system of both Ch.-5 controllers (eqs 5.21-5.31, matrix A of eq 5.26, repeated at L2446)::

      e = [e1; e2; e3],  e2 = de1/dt,  de3/dt = -e1,
      A = [[0, I, 0], [Kp, Kv, KI], [-I, 0, 0]]

  Per coordinate the characteristic polynomial is s^3 - kv s^2 - kp s + kI, so for chosen poles
  l1, l2, l3: kv = l1+l2+l3, kp = -(l1 l2 + l1 l3 + l2 l3), kI = -l1 l2 l3. This is the report's sign
  convention: stable gains have kp, kv < 0 and kI > 0 (Case 1, L2672: (-3,-6,-7) -> (-81,-16,126);
  Case 2, L2943: (-3,-4,-5) -> (-47,-12,60) and (-1,-2,-3) -> (-11,-6,6)).
- Ch. 6 designed accelerations (eqs 6.71-6.73, L4239): theta_dd_d = theta_dd_r - Kp (dtheta - dtheta_r)
  - KI (theta - theta_r); with e = 0 the integral y = int(theta - theta_r) obeys y'' + Kp y' + KI y = 0,
  so two poles l1, l2 give Kp = -(l1 + l2), KI = l1 l2, both positive ((-3,-4) -> (7,12),
  (-1,-2) -> (3,2)). Note the report's names: this "Kp" multiplies the *velocity* error.
- Lyapunov equation A^T P + P A = -Q (Sec. 5.5) and its closed form for diagonal gains and
  Q = blkdiag(Q1, Q2, Q3), eq 5.43 with D = (Kp Kv - KI)^-1 (eq 5.44), L2434-L2466.

Paper, Mishra (2022), ``000_ea01299f2bb72db6.txt``
- Computed-torque gains Kv = 2 sqrt(Kp) per joint (eq 27) and PID integral gains K_Ii = K_pi K_vi
  (eq 31).

Everything here works on gains alone; no robot model is needed.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import scipy.linalg

__all__ = [
    "Ch5Gains",
    "Ch6Gains",
    "CTCGains",
    "PBlocks",
    "gains_from_poles",
    "diag_gains",
    "error_system_matrix",
    "lyapunov_p",
    "lyapunov_p_scipy",
    "p_blocks",
    "ctc_gains",
    "integral_gains_eq31",
]


class Ch5Gains(NamedTuple):
    """Integral-augmented gains of the report's Ch. 5 (report sign convention: Kp, Kv < 0, KI > 0)."""

    Kp: np.ndarray
    Kv: np.ndarray
    KI: np.ndarray


class Ch6Gains(NamedTuple):
    """Two-pole gains of the report's Ch. 6 (Kp on the velocity error, KI on the position error)."""

    Kp: np.ndarray
    KI: np.ndarray


class CTCGains(NamedTuple):
    """Computed-torque PD/PID gains of the paper (eqs 27, 31), diagonal matrices."""

    Kp: np.ndarray
    Kv: np.ndarray
    KI: np.ndarray


class PBlocks(NamedTuple):
    """The six distinct n x n blocks of P = [[P1, P2, P3], [P2', P4, P5], [P3', P5', P6]] (eq 5.33)."""

    P1: np.ndarray
    P2: np.ndarray
    P3: np.ndarray
    P4: np.ndarray
    P5: np.ndarray
    P6: np.ndarray


# ---------------------------------------------------------------------------------------------------
# Pole placement


def _poles(poles) -> np.ndarray:
    try:
        p = np.asarray(poles, dtype=complex).ravel()
    except (TypeError, ValueError) as exc:
        raise ValueError(f"poles: not numeric ({exc})") from None
    if p.size not in (2, 3):
        raise ValueError(
            f"poles: expected 3 poles (Ch. 5 integral error system) or 2 (Ch. 6 PI form), got {p.size}"
        )
    if not np.all(np.isfinite(p)):
        raise ValueError("poles: values must be finite")
    if np.any(p.real >= 0.0):
        # Both error systems need every pole in the open left half plane (Routh-Hurwitz, L2466).
        raise ValueError(f"poles: every pole must have a negative real part, got {p.tolist()}")
    return p


def _real_coefficients(p: np.ndarray) -> np.ndarray:
    c = np.poly(p)  # monic: s^k + c1 s^(k-1) + ...
    scale = max(1.0, float(np.max(np.abs(c))))
    if np.max(np.abs(c.imag)) > 1e-9 * scale:
        raise ValueError("poles: complex poles must come in conjugate pairs")
    return c.real


def gains_from_poles(poles):
    """Gains placing the given poles on every coordinate of the report's error systems.

    Three poles (Ch. 5, eq 5.26): the monic polynomial s^3 + c1 s^2 + c2 s + c3 is matched with
    s^3 - kv s^2 - kp s + kI, giving ``Ch5Gains(Kp=-c2, Kv=-c1, KI=c3)`` (scalars).
    Two poles (Ch. 6, eqs 6.71-6.73): s^2 + c1 s + c2 is matched with s^2 + Kp s + KI, giving
    ``Ch6Gains(Kp=c1, KI=c2)``.
    Complex poles are accepted in conjugate pairs.
    """
    p = _poles(poles)
    c = _real_coefficients(p)
    if p.size == 3:
        return Ch5Gains(Kp=float(-c[2]), Kv=float(-c[1]), KI=float(c[3]))
    return Ch6Gains(Kp=float(c[1]), KI=float(c[2]))


def diag_gains(poles_nominal, n_theta: int, poles_vibratory=None, n_beta: int = 0):
    """Diagonal gain matrices over q = [theta; beta] (n_theta nominal, n_beta vibratory coordinates).

    ``poles_vibratory=None`` reuses the nominal poles for the vibratory coordinates (Ch. 5 Case 1
    assigns (-3, -6, -7) to all twelve). Returns ``Ch5Gains`` of (n, n) matrices for three poles or
    ``Ch6Gains`` for two, n = n_theta + n_beta. Ch. 6 names its blocks K_ptheta, K_pbeta...: they are
    the leading and trailing diagonal blocks of the matrices returned here.
    """
    if int(n_theta) != n_theta or n_theta < 1:
        raise ValueError(f"n_theta: expected a positive integer, got {n_theta!r}")
    if int(n_beta) != n_beta or n_beta < 0:
        raise ValueError(f"n_beta: expected a non-negative integer, got {n_beta!r}")
    g_nom = gains_from_poles(poles_nominal)
    g_vib = g_nom if poles_vibratory is None else gains_from_poles(poles_vibratory)
    if type(g_nom) is not type(g_vib):
        raise ValueError(
            "poles_vibratory: must have as many poles as poles_nominal (both 3 for Ch. 5, both 2 for Ch. 6)"
        )
    n_theta, n_beta = int(n_theta), int(n_beta)
    mats = [
        np.diag(np.r_[np.full(n_theta, a), np.full(n_beta, b)]) for a, b in zip(g_nom, g_vib)
    ]
    return type(g_nom)(*mats)


# ---------------------------------------------------------------------------------------------------
# Error system and Lyapunov matrix


def _gain_matrix(value, field: str, n: int | None = None) -> np.ndarray:
    """Gain as an (n, n) matrix; a 1-D input is a diagonal."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        if n is None:
            arr = arr.reshape(1, 1)
        else:
            arr = np.eye(n) * float(arr)
    elif arr.ndim == 1:
        arr = np.diag(arr)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ValueError(f"{field}: expected a square matrix or a diagonal vector, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{field}: size {arr.shape[0]} does not match {n}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: values must be finite")
    return arr


def _diagonal(value, field: str, n: int | None = None) -> np.ndarray:
    """Diagonal of a gain given as a vector or a diagonal matrix; rejects non-diagonal matrices."""
    m = _gain_matrix(value, field, n)
    d = np.diag(m).copy()
    if np.any(m - np.diag(d)):
        raise ValueError(f"{field}: eq 5.43 needs a diagonal matrix")
    return d


def error_system_matrix(Kp, Kv, KI) -> np.ndarray:
    """A = [[0, I, 0], [Kp, Kv, KI], [-I, 0, 0]] of eq 5.26, size 3n x 3n (gains: vectors or matrices)."""
    kp = _gain_matrix(Kp, "Kp")
    n = kp.shape[0]
    kv = _gain_matrix(Kv, "Kv", n)
    ki = _gain_matrix(KI, "KI", n)
    z = np.zeros((n, n))
    eye = np.eye(n)
    return np.block([[z, eye, z], [kp, kv, ki], [-eye, z, z]])


def _q_diagonals(Q, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(Q1, Q2, Q3) diagonals from a 3-sequence of blocks or a 3n x 3n block-diagonal matrix."""
    if isinstance(Q, (tuple, list)) and len(Q) == 3:
        q = tuple(_diagonal(Qi, f"Q{i + 1}", n) for i, Qi in enumerate(Q))
    else:
        full = np.asarray(Q, dtype=float)
        if full.shape != (3 * n, 3 * n):
            raise ValueError(f"Q: expected (Q1, Q2, Q3) or a {3 * n}x{3 * n} matrix, got shape {full.shape}")
        d = np.diag(full).copy()
        if np.any(full - np.diag(d)):
            raise ValueError("Q: eq 5.43 needs a diagonal Q (blkdiag of diagonal Q1, Q2, Q3)")
        q = (d[:n], d[n : 2 * n], d[2 * n :])
    for i, qi in enumerate(q):
        if np.any(qi <= 0.0):
            raise ValueError(f"Q{i + 1}: Q must be positive definite (entries > 0), got {qi.tolist()}")
    return q


def _q_matrix(Q, n: int | None) -> np.ndarray:
    if isinstance(Q, (tuple, list)) and len(Q) == 3:
        blocks = [_gain_matrix(Qi, f"Q{i + 1}", n) for i, Qi in enumerate(Q)]
        return scipy.linalg.block_diag(*blocks)
    full = np.asarray(Q, dtype=float)
    if full.ndim != 2 or full.shape[0] != full.shape[1]:
        raise ValueError(f"Q: expected a square matrix, got shape {full.shape}")
    return full


def _assemble(blocks: PBlocks) -> np.ndarray:
    P1, P2, P3, P4, P5, P6 = (np.diag(b) for b in blocks)
    return np.block([[P1, P2, P3], [P2.T, P4, P5], [P3.T, P5.T, P6]])


def lyapunov_p(Kp, Kv, KI, Q) -> np.ndarray:
    """P solving A^T P + P A = -Q by the report's closed form, eq 5.43 (with D from eq 5.44).

    ``Kp, Kv, KI``: diagonal gains (vectors or diagonal matrices) in the report's sign convention.
    ``Q``: (Q1, Q2, Q3) (vectors or diagonal matrices) or the 3n x 3n diagonal matrix.
    Returns the full symmetric 3n x 3n matrix; :func:`p_blocks` extracts the printed P1..P6.

    The formulas hold because diagonal gains commute, so the 3n-dimensional equation splits into n
    scalar 3 x 3 Lyapunov equations; each P_i is then diagonal and linear in the Q_i.
    """
    kp = _diagonal(Kp, "Kp")
    n = kp.size
    kv = _diagonal(Kv, "Kv", n)
    ki = _diagonal(KI, "KI", n)
    q1, q2, q3 = _q_diagonals(Q, n)
    if np.any(ki == 0.0):
        raise ValueError("KI: eq 5.43 divides by KI; every entry must be non-zero")
    denom = kp * kv - ki
    if np.any(denom <= 0.0):
        # Routh-Hurwitz for s^3 - kv s^2 - kp s + kI requires kp kv - kI > 0 (L2466); without it there
        # is no positive definite P, and D of eq 5.44 may not even exist.
        raise ValueError(f"Kp, Kv, KI: Kp*Kv - KI must be > 0 (stable A), got {denom.tolist()}")
    D = 1.0 / denom  # eq 5.44
    inv_ki = 1.0 / ki
    # Eq 5.43, term by term; the printed "I" in (I - Kv^3 KI^-1) is the identity (1 per coordinate).
    p1 = 0.5 * ((kv**2 - kp) * D * q1 + (kp**2 - kv * ki) * D * q2 + (1.0 - kv**3 * inv_ki) * D * q3)
    p2 = 0.5 * (-kv * D * q1 + ki * D * q2 + kv**2 * inv_ki * D * q3)
    p3 = 0.5 * (-ki * D * q1 + kp * ki * D * q2 + kp * kv**2 * inv_ki * D * q3)
    p4 = 0.5 * (D * q1 - kp * D * q2 - kv * inv_ki * D * q3)
    p5 = 0.5 * (-inv_ki * q3)
    p6 = 0.5 * (-kv * ki * D * q1 + ki**2 * D * q2 + (kv**2 + kp - kp**2 * kv * inv_ki) * D * q3)
    return _assemble(PBlocks(p1, p2, p3, p4, p5, p6))


def lyapunov_p_scipy(A, Q) -> np.ndarray:
    """P solving A^T P + P A = -Q numerically (``scipy.linalg.solve_continuous_lyapunov``).

    An independent check of eq 5.43 that also covers non-diagonal gains or Q. ``Q`` may be the full
    matrix or (Q1, Q2, Q3).
    """
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.shape[0] % 3:
        raise ValueError(f"A: expected a 3n x 3n matrix, got shape {A.shape}")
    Qm = _q_matrix(Q, A.shape[0] // 3)
    if Qm.shape != A.shape:
        raise ValueError(f"Q: shape {Qm.shape} does not match A {A.shape}")
    # scipy solves a X + X a^H = q; with a = A^T and q = -Q that is A^T P + P A = -Q.
    P = scipy.linalg.solve_continuous_lyapunov(A.T, -Qm)
    return 0.5 * (P + P.T)  # remove round-off asymmetry; the exact solution is symmetric


def p_blocks(P, diagonal: bool = True) -> PBlocks:
    """The six printed blocks P1..P6 of a 3n x 3n P (upper triangle of the block partition, eq 5.33).

    With ``diagonal=True`` (default) each block is returned as its diagonal, the form the report
    prints ("P1 = [(19499)_6 (37.57)_6]"); otherwise as the n x n block.
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[0] != P.shape[1] or P.shape[0] % 3:
        raise ValueError(f"P: expected a 3n x 3n matrix, got shape {P.shape}")
    n = P.shape[0] // 3

    def blk(i, j):
        b = P[i * n : (i + 1) * n, j * n : (j + 1) * n]
        return np.diag(b).copy() if diagonal else b.copy()

    return PBlocks(blk(0, 0), blk(0, 1), blk(0, 2), blk(1, 1), blk(1, 2), blk(2, 2))


# ---------------------------------------------------------------------------------------------------
# Computed-torque and PID gains (paper)


def integral_gains_eq31(Kp, Kv, mode: str = "diagonal") -> np.ndarray:
    """Integral gains K_I = Kp * Kv (paper eq 31).

    Eq 31 is per joint, K_Ii = K_pi K_vi, so the default ``mode="diagonal"`` gives the diagonal matrix
    of the products of the diagonal entries. Tables 3/4 write "K_i = K_p x K_v" between full CED
    matrices, which could also be read as the elementwise (``"elementwise"``) or the matrix product
    (``"matrix"``); both are offered, the per-joint reading is the default because it is what eq 31
    states.
    """
    kp = _gain_matrix(Kp, "Kp")
    kv = _gain_matrix(Kv, "Kv", kp.shape[0])
    if mode == "diagonal":
        return np.diag(np.diag(kp) * np.diag(kv))
    if mode == "elementwise":
        return kp * kv
    if mode == "matrix":
        return kp @ kv
    raise ValueError(f"mode: expected 'diagonal', 'elementwise' or 'matrix', got {mode!r}")


def ctc_gains(Kp_diag) -> CTCGains:
    """Computed-torque gains: Kv = 2 sqrt(Kp) per joint (eq 27, critical damping of eq 26) and
    K_I = Kp Kv per joint (eq 31). Returns diagonal matrices."""
    kp = np.asarray(Kp_diag, dtype=float)
    if kp.ndim == 2:
        kp = _diagonal(kp, "Kp_diag")
    kp = np.atleast_1d(kp)
    if kp.ndim != 1 or not np.all(np.isfinite(kp)) or np.any(kp <= 0.0):
        raise ValueError(f"Kp_diag: expected finite positive entries, got {np.asarray(Kp_diag).tolist()}")
    kv = 2.0 * np.sqrt(kp)
    return CTCGains(Kp=np.diag(kp), Kv=np.diag(kv), KI=np.diag(kp * kv))
