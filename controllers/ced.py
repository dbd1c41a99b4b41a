"""Coupled-error-dynamics (CED) modal gain design (Mishra 2022, seed ``000_ea01299f2bb72db6.txt``).

The paper writes the arm dynamics in the joint errors theta_e = theta_d - theta (eq 2) and, freezing
the coefficients at a representative trajectory point, gets (eq 7)::

    M_e theta_e'' - C_e theta_e' - G_e theta_e = tau_d - tau.

With u = tau = Kv theta_e' + Kp theta_e (eq 8) the closed loop is (eq 9)::

    M_e theta_e'' + (Kv - C_e) theta_e' + (Kp - G_e) theta_e = tau_d.

Design (Section III, eqs 10-25), implemented by :func:`ced_gains`:

1. Off-diagonal Kp_ij = G_e_ij (eq 12-13), so Kp - G_e is diagonal.
2. Generalised eigenproblem (Kp - G_e) w = omega^2 M_e w (eqs 11, 14-16); mass-normalised modes
   W' (eq 17; the printed c_i = [..]^-1 should be [..]^-1/2 for W'^T M_e W' = I to hold).
3. Rayleigh damping (Kv - C_e) = a1 M_e + a2 (Kp - G_e) (eq 23) makes the modal equations (eq 19)
   decouple with modal damping 2 zeta_i omega_i = a1 + a2 omega_i^2; unit damping in both modes gives
   a1 = 2 w1 w2 / (w1 + w2), a2 = 2 / (w1 + w2) (eq 24), and every Kv entry follows (eq 25).
4. Off-diagonal Kv: eq 22a (Kv_ij carries +C_e_ij, so the C_e coupling is cancelled and Kv - C_e is
   exactly the Rayleigh matrix; this is what eq 25 and Table 3 use) or eq 22b (Kv_ij carries -C_e_ji,
   which makes Kv - C_e symmetric with off-diagonal Rayleigh term - (C_e_ij + C_e_ji): a symmetric
   damping matrix, but not exactly proportional, so the modes stay weakly coupled; the achieved modal
   damping matrix is returned so the effect can be seen).
5. Optional PID integral gains K_I = Kp Kv per joint (eq 31).

:func:`ced_coefficients_twolink` computes M_e, C_e, G_e of the paper's two-link arm (eqs 1a, 3-6, with
Table-1 parameters) as functions of the error bound theta_2e, in the form eq 30 prints them. Two
things in the paper need a stated choice (see the reference note ``ced-modal-2link.md`` section 3):

- gravity: eq 5b/30 drop the factor g from G_e (``include_g=False``, the paper's convention, needed to
  reproduce Table 3); ``include_g=True`` keeps it (G_e = dG/dtheta_e, physically consistent);
- Coriolis: ``coriolis="paper"`` uses the printed beta, gamma of eqs 3c-3d with the sign eq 30 carries
  (C_e = +2 L1 L2 sin(theta_2) d(beta, gamma)/d(theta_dot_d), the opposite of what eqs 6-7 imply);
  ``coriolis="standard"`` uses the Coriolis/centrifugal terms of the same mass model from Christoffel
  symbols, with the sign eq 7 requires (C_e = -dN/dtheta_dot, so tau_d - tau contains -C_e theta_e').
  The paper's eq 1b is internally inconsistent (its Mp terms do not follow from eq 1a); the plant uses
  the standard terms, so a controller meant to match the plant should use ``"standard"``.

Both conventions linearise sin(theta_2d - theta_2e) in theta_2e for C_e (eq 3) but keep cos/sin of
theta_2e in M_e (eq 4, 30), and both drop the velocity-squared stiffness term -dN_d/dtheta_2d theta_2e
that eq 3 contains but eq 6 leaves out (it is of order 1e-4 N m/rad on the paper's trajectory).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

from .design import integral_gains_eq31
from .trajectory import table_trajectory

__all__ = [
    "TWO_LINK_PARAMS",
    "twolink_params",
    "CEDCoefficients",
    "ced_coefficients_twolink",
    "ced_matrices_twolink",
    "twolink_design_point",
    "CEDDesign",
    "ced_gains",
    "ced_design_twolink",
]

# Paper Table 1; mh2 (hub mass at joint 2) is not given and g is not stated (reference note sec. 1).
TWO_LINK_PARAMS: dict[str, float] = {
    "L1": 0.5,  # m, length of link 1
    "L2": 0.5,  # m, length of link 2
    "m1": 0.0312,  # kg, mass of link 1 (lumped at its distal end by eq 1a)
    "m2": 0.0312,  # kg, mass of link 2 (lumped at its distal end by eq 1a)
    "Ih1": 8e-5,  # kg m^2, hub inertia at joint 1
    "Ih2": 8e-5,  # kg m^2, hub inertia at joint 2
    "Mp": 0.2,  # kg, payload at the tip
    "mh2": 0.0,  # kg, hub mass at joint 2 (not given in the paper)
    "g": 9.81,  # m/s^2
}


def twolink_params(params: dict | None = None, **overrides) -> dict[str, float]:
    """Validated copy of the two-link parameters: Table-1 defaults, updated by ``params``/``overrides``."""
    out = dict(TWO_LINK_PARAMS)
    for source in (params or {}), overrides:
        for key, value in source.items():
            if key not in TWO_LINK_PARAMS:
                raise ValueError(f"{key}: unknown two-link parameter; known: {sorted(TWO_LINK_PARAMS)}")
            try:
                out[key] = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"{key}: expected a number, got {value!r}") from None
    for key, value in out.items():
        if not np.isfinite(value):
            raise ValueError(f"{key}: must be finite, got {value}")
    for key in ("L1", "L2"):
        if out[key] <= 0.0:
            raise ValueError(f"{key}: link length must be > 0, got {out[key]}")
    for key in ("m1", "m2", "Ih1", "Ih2", "Mp", "mh2", "g"):
        if out[key] < 0.0:
            raise ValueError(f"{key}: must be >= 0, got {out[key]}")
    return out


@dataclass(frozen=True, eq=False)
class CEDCoefficients:
    """M_e, C_e, G_e of eq 30 as functions of the error bound theta_2e::

        M_e = M0 + M_cos cos(theta_2e) + M_sin sin(theta_2e)
        C_e = C0 + C1 theta_2e
        G_e = G
    """

    M0: np.ndarray
    M_cos: np.ndarray
    M_sin: np.ndarray
    C0: np.ndarray
    C1: np.ndarray
    G: np.ndarray
    include_g: bool
    coriolis: str

    def at(self, theta_2e: float):
        """(M_e, C_e, G_e) at the error bound ``theta_2e`` (rad)."""
        th = float(theta_2e)
        if not np.isfinite(th):
            raise ValueError("theta_2e: must be finite")
        M = self.M0 + self.M_cos * np.cos(th) + self.M_sin * np.sin(th)
        C = self.C0 + self.C1 * th
        return M, C, self.G.copy()


def _pair(value, field: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float).ravel()
    if arr.size != 2 or not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: expected two finite values (joints 1, 2), got {value!r}")
    return arr


def ced_coefficients_twolink(
    params: dict | None,
    theta_d,
    theta_d_dot,
    include_g: bool = False,
    coriolis: str = "paper",
) -> CEDCoefficients:
    """Eq-30 coefficients of the paper's two-link arm at the design point (theta_d, theta_d_dot).

    ``params``: dict with keys L1, L2, m1, m2, Ih1, Ih2, Mp, mh2, g (None: Table 1, mh2 = 0,
    g = 9.81). ``theta_d`` in rad, ``theta_d_dot`` in rad/s. See the module docstring for
    ``include_g`` and ``coriolis``.
    """
    if coriolis not in ("paper", "standard"):
        raise ValueError(f"coriolis: expected 'paper' or 'standard', got {coriolis!r}")
    p = twolink_params(params)
    th1, th2 = _pair(theta_d, "theta_d")
    w1, w2 = _pair(theta_d_dot, "theta_d_dot")
    L1, L2, m1, m2, Mp, mh2 = p["L1"], p["L2"], p["m1"], p["m2"], p["Mp"], p["mh2"]
    m2t = m2 + Mp  # everything eq 1a lumps at the tip of link 2

    # Inertia, eq 4a: the configuration-free parts and a11d = 2 L1 L2 (m2 + Mp) cos(theta_2d).
    M11d = (m1 + m2 + mh2 + Mp) * L1**2 + m2t * L2**2 + p["Ih1"]
    M12d = m2t * L2**2
    M22d = m2t * L2**2 + p["Ih2"]
    M0 = np.array([[M11d, M12d], [M12d, M22d]])
    # phi = a11d cos(theta_2e) - (d a11d / d theta_2d) sin(theta_2e) = 2 L1 L2 (m2+Mp) cos(theta_2),
    # entering M11 whole and M12, M21 by half (eq 4b).
    S = np.array([[1.0, 0.5], [0.5, 0.0]])
    a11d = 2.0 * L1 * L2 * m2t * np.cos(th2)
    da11d = -2.0 * L1 * L2 * m2t * np.sin(th2)
    M_cos = a11d * S
    M_sin = -da11d * S

    if coriolis == "paper":
        # Eqs 3c-3d: beta = (Mp - m2) w1 w2 - (m2 + Mp) w2^2, gamma = m2 w1^2 - 2 Mp w1 w2, and their
        # Jacobian with respect to the desired rates; eq 1b writes N = 2 L1 L2 sin(theta_2) [beta; gamma].
        J = np.array(
            [
                [(Mp - m2) * w2, (Mp - m2) * w1 - 2.0 * m2t * w2],
                [2.0 * m2 * w1 - 2.0 * Mp * w2, -2.0 * Mp * w1],
            ]
        )
        # sin(theta_2d - theta_2e) ~ sin(theta_2d) - theta_2e cos(theta_2d); eq 30's sign is +.
        C0 = 2.0 * L1 * L2 * np.sin(th2) * J
        C1 = -2.0 * L1 * L2 * np.cos(th2) * J
    else:
        # Christoffel symbols of the eq-1a inertia matrix (only dM/dtheta_2 is non-zero):
        # N1 = -b sin(theta_2) (2 w1 w2 + w2^2), N2 = b sin(theta_2) w1^2, b = (m2 + Mp) L1 L2.
        # dN/dw = b sin(theta_2) Js and eq 7 needs C_e = -dN/dw.
        b = m2t * L1 * L2
        Js = np.array([[-2.0 * w2, -2.0 * (w1 + w2)], [2.0 * w1, 0.0]])
        C0 = -b * np.sin(th2) * Js
        C1 = b * np.cos(th2) * Js

    # Gravity, eq 5b: G = G_d + G_e theta_e with theta = theta_d - theta_e, so G_e = -dG/dtheta.
    # Eq 5b/30 print it without g; Table 3 was computed that way.
    s1 = np.sin(th1)
    s12 = np.sin(th1 + th2)
    G11 = (m1 + mh2 + m2 + Mp) * L1 * s1 + m2t * L2 * s12
    G12 = m2t * L2 * s12
    G = np.array([[G11, G12], [G12, G12]])
    if include_g:
        G = p["g"] * G

    return CEDCoefficients(
        M0=M0, M_cos=M_cos, M_sin=M_sin, C0=C0, C1=C1, G=G,
        include_g=bool(include_g), coriolis=coriolis,
    )


def ced_matrices_twolink(
    params: dict | None,
    theta_d,
    theta_d_dot,
    theta_2e: float,
    include_g: bool = False,
    coriolis: str = "paper",
):
    """(M_e, C_e, G_e) of eq 30 for the paper's two-link arm at a design point and error bound."""
    coeffs = ced_coefficients_twolink(params, theta_d, theta_d_dot, include_g=include_g, coriolis=coriolis)
    return coeffs.at(theta_2e)


def twolink_design_point(t: float | None = None):
    """(theta_d, theta_d_dot) in rad, rad/s on the paper's Table-2 trajectory.

    Default: mid-trajectory (t = t_f / 2 = 10 s), the point eq 30 was evaluated at (its cos/sin
    coefficients are 0.1156 cos 67.5 deg and 0.1156 sin 67.5 deg, reference note sec. 3).
    """
    quintic, _ = table_trajectory("twolink")
    if t is None:
        t = 0.5 * quintic.t_final
    pos, vel, _ = quintic.evaluate(float(t))
    return pos, vel


@dataclass(frozen=True, eq=False)
class CEDDesign:
    """Result of :func:`ced_gains`.

    ``omega``: modal frequencies (rad/s, ascending); ``W``: mass-normalised modes (columns,
    W^T M_e W = I); ``a1, a2``: Rayleigh coefficients; ``modal_damping``: W^T (Kv - C_e) W
    (diagonal for eq 22a); ``zeta``: its diagonal divided by 2 omega; ``KI``: None unless requested.
    """

    Kp: np.ndarray
    Kv: np.ndarray
    KI: np.ndarray | None
    omega: np.ndarray
    W: np.ndarray
    a1: float
    a2: float
    modal_damping: np.ndarray
    zeta: np.ndarray
    offdiag: str


def _square(value, field: str, n: int | None = None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.ndim != 2 or arr.shape[0] != arr.shape[1]:
        raise ValueError(f"{field}: expected a square matrix, got shape {arr.shape}")
    if n is not None and arr.shape[0] != n:
        raise ValueError(f"{field}: size {arr.shape[0]} does not match M_e ({n})")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: values must be finite")
    return arr


def ced_gains(
    M_e,
    C_e,
    G_e,
    Kp_diag,
    offdiag: str = "22a",
    zeta: float = 1.0,
    pid: bool = False,
    ki_mode: str = "diagonal",
    modes: tuple[int, int] = (0, -1),
) -> CEDDesign:
    """CED modal PD (or PID) gains from frozen error-dynamics coefficients (paper eqs 8-25, 31).

    ``M_e, C_e, G_e``: n x n arrays (M_e symmetric positive definite). ``Kp_diag``: the chosen diagonal
    of Kp (the paper: 289, 121). ``offdiag``: ``"22a"`` or ``"22b"`` (module docstring, item 4).
    ``zeta``: target modal damping ratio (the paper uses 1, eq 24 is the zeta = 1 case of
    a1 = 2 zeta w_i w_j / (w_i + w_j), a2 = 2 zeta / (w_i + w_j)). ``modes``: the two modes whose
    damping Rayleigh damping sets exactly; for n = 2 that is both, for n > 2 modes in between get less.
    ``pid``: also return K_I = Kp Kv (eq 31, ``ki_mode`` as in :func:`design.integral_gains_eq31`).
    """
    M = _square(M_e, "M_e")
    n = M.shape[0]
    C = _square(C_e, "C_e", n)
    G = _square(G_e, "G_e", n)
    if offdiag not in ("22a", "22b"):
        raise ValueError(f"offdiag: expected '22a' or '22b', got {offdiag!r}")
    if not (np.isfinite(zeta) and zeta > 0.0):
        raise ValueError(f"zeta: expected a positive damping ratio, got {zeta!r}")
    kp = np.asarray(Kp_diag, dtype=float).ravel()
    if kp.size != n or not np.all(np.isfinite(kp)):
        raise ValueError(f"Kp_diag: expected {n} finite values, got {np.asarray(Kp_diag).tolist()}")
    if not np.allclose(M, M.T, rtol=1e-12, atol=1e-15):
        raise ValueError("M_e: must be symmetric")
    try:
        np.linalg.cholesky(M)
    except np.linalg.LinAlgError:
        raise ValueError("M_e: must be positive definite") from None

    # Eqs 12-13: copying G_e's off-diagonals into Kp leaves Kp - G_e diagonal.
    Kp = G.copy()
    np.fill_diagonal(Kp, kp)
    K = Kp - G  # off-diagonals are exactly zero by construction
    if np.any(np.diag(K) <= 0.0):
        raise ValueError(
            f"Kp_diag: Kp - G_e must be positive definite; diagonal is {np.diag(K).tolist()}"
        )

    # Eq 11: (Kp - G_e) w = omega^2 M_e w; eigh returns M_e-normalised vectors (eq 17).
    omega2, W = scipy.linalg.eigh(K, M)
    omega = np.sqrt(omega2)
    try:
        i, j = (int(m) % n for m in modes)
    except (TypeError, ValueError):
        raise ValueError(f"modes: expected two mode indices, got {modes!r}") from None
    if n > 1 and i == j:
        raise ValueError(f"modes: Rayleigh damping needs two different modes, got {modes!r}")
    wi, wj = omega[i], omega[j]
    a1 = 2.0 * zeta * wi * wj / (wi + wj)  # eq 24 (zeta = 1)
    a2 = 2.0 * zeta / (wi + wj)

    # Eq 23/25: Kv - C_e = a1 M_e + a2 (Kp - G_e).
    rayleigh = a1 * M + a2 * K
    Kv = rayleigh + C
    if offdiag == "22b":
        # Eq 22b: the off-diagonal C_e contribution is -C_e_ji instead of +C_e_ij.
        off = ~np.eye(n, dtype=bool)
        Kv[off] = (rayleigh - C.T)[off]

    modal = W.T @ (Kv - C) @ W
    zeta_modal = np.diag(modal) / (2.0 * omega)
    KI = integral_gains_eq31(Kp, Kv, mode=ki_mode) if pid else None
    return CEDDesign(
        Kp=Kp, Kv=Kv, KI=KI, omega=omega, W=W, a1=float(a1), a2=float(a2),
        modal_damping=modal, zeta=zeta_modal, offdiag=offdiag,
    )


def ced_design_twolink(
    Kp_diag=(289.0, 121.0),
    theta_2e: float = 0.0,
    params: dict | None = None,
    include_g: bool = False,
    coriolis: str = "paper",
    t_design: float | None = None,
    **kwargs,
) -> CEDDesign:
    """CED gains of the paper's two-link arm from its parameters (Table 3 / Table 4 designs).

    Evaluates eq 30 at the Table-2 trajectory point ``t_design`` (default mid-trajectory) and error bound
    ``theta_2e``, then calls :func:`ced_gains` (extra keywords are passed on).
    """
    theta_d, theta_d_dot = twolink_design_point(t_design)
    M, C, G = ced_matrices_twolink(
        params, theta_d, theta_d_dot, theta_2e, include_g=include_g, coriolis=coriolis
    )
    return ced_gains(M, C, G, Kp_diag, **kwargs)
