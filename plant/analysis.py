"""Properties of the compliant dynamics (report Ch. 4, eqs 4.2-4.59; reference models-ch2-4.md §3).

With q = [theta; beta] and the partition of eq 3.48/3.59,

    [Lambda1  Sigma'] [theta_dd]   [f1]            [u]
    [Sigma  Lambda2 ] [beta_dd ] + [f2 + K beta] = [0],

this module evaluates:

* **Locked-joint natural frequencies** (4.2-4.4): with theta held, Lambda2 beta_dd + K beta = 0 for small
  oscillations. The report substitutes beta_dd = +lambda beta (line 1249); the sign must be
  beta_dd = -lambda beta (ambiguity A20), so omega_i = sqrt(lambda_i) with K phi = lambda Lambda2 phi, solved
  as the symmetric generalized problem ``scipy.linalg.eigh(K, Lambda2)`` (claim C17).
* **Quasi-static deflection** (4.5): beta_qs = -K^-1 (Sigma(theta) theta_dd + f2(theta, theta_d)), Sigma and
  f2 evaluated at beta = 0 (claim C18). f2 holds Coriolis, centrifugal and gravity terms only (A17).
* **Accessibility** (4.6-4.21): the inverse blocks A1, C, A2 of eq 4.7 and D = Lambda2^-1 Sigma
  (n_beta x n_theta, A16). Mode j is *inaccessible* when row j of C is zero (line 1281); because A1 is
  nonsingular that is the same as row j of D being zero (4.10-4.12, claim C20), and D needs only Lambda2 to
  be invertible, which still holds in the report's massless-link examples where I* itself is singular.
* **Linearisation and controllability** (4.36-4.48): x = [q; qd], xdot = [qd; h(x) + W(q) u] with
  h = I*^-1 [-f1; -f2 - K beta] and W = [A1; C]; A = df/dx and B = df/du by central differences, and the
  rank of Psi = [B, AB, ..., A^(N-1) B] (N = 2 nq). As the reference notes (A38), the report's operating
  points are not equilibria, so this is a frozen-time test; it is reproduced as stated.
* The minors det[A^p1 B, A^p2 B, ...] used in Example 2 (eqs 4.58-4.59).

Rank tolerance (stated once, used by :func:`controllability_rank`): singular values are compared with
``tol = 1e-7`` relative to |A|_2 (each Krylov step) or |B|_2 (the first block). Central differences with
the default steps give A with a relative error of 1e-9 at worst; the genuine couplings of the report's
examples are above 1e-2 relative, so the decision has a wide margin (the tests check it).
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations
from typing import Sequence

import numpy as np
from scipy.linalg import cho_factor, cho_solve, eigh

from .description import RobotDescription
from .dynamics import Dynamics
from .model import Model

__all__ = [
    "AccessibilityResult",
    "accessibility",
    "controllability_matrix",
    "controllability_minor",
    "controllability_minors",
    "controllability_rank",
    "length_scale",
    "linearize",
    "natural_frequencies",
    "quasi_static_deflection",
    "static_equilibrium",
    "translational_coordinates",
]


def _dynamics(dyn_or_desc) -> Dynamics:
    if isinstance(dyn_or_desc, Dynamics):
        return dyn_or_desc
    if isinstance(dyn_or_desc, (RobotDescription, Model)):
        return Dynamics(dyn_or_desc)
    raise TypeError(f"expected a Dynamics, Model or RobotDescription, got {type(dyn_or_desc).__name__}")


def _configuration(dyn: Dynamics, theta, beta=None) -> np.ndarray:
    theta = np.broadcast_to(np.asarray(theta, dtype=float), (dyn.nt,))
    if beta is None:
        beta = np.zeros(dyn.nb)
    beta = np.broadcast_to(np.asarray(beta, dtype=float), (dyn.nb,))
    return np.concatenate([theta, beta])


def _beta_labels(dyn: Dynamics) -> tuple[str, ...]:
    return tuple(dyn.model.coordinate_labels[dyn.nt:])


# ------------------------------------------------------------------------------- natural frequencies
def natural_frequencies(dyn_or_desc, theta, beta=None) -> tuple[np.ndarray, np.ndarray]:
    """Locked-joint structural natural frequencies (eqs 4.2-4.4 with the sign slip A20 fixed).

    Returns ``(omega, modes)``: omega in rad/s, ascending, n_beta of them; ``modes[:, i]`` is the mode shape
    of omega[i] in beta coordinates, normalised so that modes' Lambda2 modes = I (``scipy.linalg.eigh``).
    Lambda2 is evaluated at (theta, beta), beta = 0 by default (small oscillations about the nominal pose).
    """
    dyn = _dynamics(dyn_or_desc)
    if dyn.nb == 0:
        return np.zeros(0), np.zeros((0, 0))
    q = _configuration(dyn, theta, beta)
    Lambda2 = dyn.mass_matrix(q)[dyn.nt:, dyn.nt:]
    try:
        lam, vec = eigh(dyn.model.K, Lambda2)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError(
            "Lambda2 is not positive definite at this configuration: some vibratory coordinate moves no mass "
            "(massless pseudo-joint); the locked-joint frequencies are undefined") from None
    lam = np.clip(lam, 0.0, None)  # K and Lambda2 are PSD/PD: negative values are round-off only
    return np.sqrt(lam), vec


# --------------------------------------------------------------------------- quasi-static deflection
def quasi_static_deflection(dyn_or_desc, theta, theta_d=0.0, theta_dd=0.0) -> np.ndarray:
    """beta_qs = -K^-1 (Sigma(theta) theta_dd + f2(theta, theta_d)) at beta = 0, beta_d = 0 (eq 4.5).

    A static arm (theta_d = theta_dd = 0) gives the gravity sag -K^-1 d(PE_grav)/d(beta). The result is
    first-order accurate in the deflection: Sigma and f2 are not re-evaluated at the deflected pose.
    """
    dyn = _dynamics(dyn_or_desc)
    nt = dyn.nt
    q = _configuration(dyn, theta)
    theta_d = np.broadcast_to(np.asarray(theta_d, dtype=float), (nt,))
    theta_dd = np.broadcast_to(np.asarray(theta_dd, dtype=float), (nt,))
    qd = np.concatenate([theta_d, np.zeros(dyn.nb)])
    Sigma = dyn.mass_matrix(q)[nt:, :nt]
    f2 = dyn.nonlinear_effects(q, qd)[nt:]
    return -np.linalg.solve(dyn.model.K, Sigma @ theta_dd + f2)


# ------------------------------------------------------------------------------------ accessibility
@dataclass(frozen=True)
class AccessibilityResult:
    """Accessibility of every vibratory coordinate at one configuration (report §4.3).

    ``D`` = Lambda2^-1 Sigma and, when I* is invertible, ``A1``, ``C``, ``A2`` of eq 4.7 (else None).

    Zero test. D_ji has the units [beta_j] / [theta_i] (m/rad, rad/rad, m/m or rad/m), so it is compared with
    ``D_scale[j, i]`` = L^(t_j - t_i), where t = 1 for a translational coordinate (prismatic joint,
    translation spring, modal amplitude) and 0 for a rotational one, and L is the arm's length scale
    (:func:`length_scale`). Row j is zero when every |D_ji| <= tol * D_scale[j, i]; ``row_ratio[j]`` =
    max_i |D_ji| / D_scale[j, i] is the margin. An absolute scale in natural units is used on purpose: a
    scale built from the same products that vanish (e.g. Lambda1'_ii, which is 0 when a link lies on the
    joint-1 axis) would hide exactly the zero-moment-arm cases the test is for. The same test on C uses
    ``C_scale`` = D_scale |A1|.
    """

    theta: np.ndarray
    beta: np.ndarray
    labels: tuple[str, ...]
    Lambda2: np.ndarray
    Sigma: np.ndarray
    D: np.ndarray
    D_scale: np.ndarray
    accessible: np.ndarray  # bool per vibratory coordinate
    tol: float
    A1: np.ndarray | None = None
    C: np.ndarray | None = None
    A2: np.ndarray | None = None
    C_scale: np.ndarray | None = None

    @property
    def row_ratio(self) -> np.ndarray:
        return _row_ratio(self.D, self.D_scale)

    @property
    def inaccessible(self) -> tuple[str, ...]:
        """Labels of the inaccessible vibratory coordinates, in beta order."""
        return tuple(lab for lab, ok in zip(self.labels, self.accessible) if not ok)

    @property
    def accessible_labels(self) -> tuple[str, ...]:
        return tuple(lab for lab, ok in zip(self.labels, self.accessible) if ok)

    @property
    def C_accessible(self) -> np.ndarray | None:
        """The same test applied to the rows of C (eq 4.7's own definition); None when I* is singular."""
        if self.C is None:
            return None
        return ~(_row_ratio(self.C, self.C_scale) <= self.tol)

    def row(self, label: str) -> np.ndarray:
        """Row of D for a vibratory coordinate given by its label."""
        return self.D[self.labels.index(label)]


def static_equilibrium(dyn: Dynamics, theta, tol: float = 1e-13, max_iter: int = 50) -> tuple[np.ndarray, np.ndarray]:
    """(beta_s, tau_s): the deflection at rest with the joints held at ``theta`` and the joint torques holding
    it: f2(q, 0) + K beta = 0 (eq 3.59's vibratory rows at rest) solved by Newton from the first-order sag of
    :func:`quasi_static_deflection`, Jacobian by central differences; tau_s = f1'(q_s, 0), the joint rows.
    The arm's own gravity reading applies (``Dynamics.gravity_reading``)."""
    nt, nb = dyn.nt, dyn.nb
    theta = np.asarray(theta, dtype=float)
    if nb == 0:
        return np.zeros(0), dyn.nonlinear_effects(theta, np.zeros(nt))
    zero = np.zeros(nt + nb)
    K = dyn.model.K

    def load(beta):
        q = np.concatenate([theta, beta])
        return dyn.nonlinear_effects(q, zero) + np.concatenate([np.zeros(nt), K @ beta])

    beta = quasi_static_deflection(dyn, theta)
    for _ in range(max_iter):
        r = load(beta)[nt:]
        if np.max(np.abs(r)) < tol * max(1.0, np.max(np.abs(K @ beta))):
            break
        J = np.empty((nb, nb))
        for i in range(nb):
            e = 1e-7 * max(1.0, abs(beta[i]))
            bp, bm = beta.copy(), beta.copy()
            bp[i] += e
            bm[i] -= e
            J[:, i] = (load(bp)[nt:] - load(bm)[nt:]) / (2 * e)
        beta = beta - np.linalg.solve(J, r)
    else:
        raise RuntimeError(f"static deflection at theta = {theta} did not converge (residual {np.max(np.abs(r)):.3g})")
    return beta, load(beta)[:nt]


def _row_ratio(X: np.ndarray, scale: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(scale > 0, np.abs(X) / np.where(scale > 0, scale, 1.0), np.where(X == 0, 0.0, np.inf))
    return r.max(axis=1) if r.size else np.zeros(X.shape[0])


def translational_coordinates(model: Model) -> np.ndarray:
    """Bool per generalized coordinate: True for translations (P joints, translation springs, modal amplitudes)."""
    out = np.zeros(model.nq, dtype=bool)
    for seg in model.segments:
        if seg.kind == "points":
            out[list(seg.coords)] = True
        elif not np.any(seg.w):
            out[seg.coords[0]] = True
    return out


def length_scale(model: Model) -> float:
    """A configuration-independent length of the arm: the sum of its joint offsets, the last tip offset and the
    flexible lengths (1 m if that is zero). Used only to give the accessibility tolerance its units."""
    desc = model.description
    L = sum(float(np.linalg.norm(link.placement_translation)) for link in desc.links)
    L += float(np.linalg.norm(desc.links[-1].tip))
    L += sum(link.flexible.length for link in desc.links if link.flexible is not None)
    return L if L > 0 else 1.0


def accessibility(dyn_or_desc, theta, beta=None, tol: float = 1e-9, cond_max: float = 1e12,
                  length: float | None = None) -> AccessibilityResult:
    """Per-mode accessibility at (theta, beta) from D = Lambda2^-1 Sigma (eqs 4.7-4.12; claim C20).

    A mode is inaccessible when its row of D is zero within ``tol`` relative to the natural scale of each
    entry (see :class:`AccessibilityResult`; ``length`` overrides :func:`length_scale`). The default 1e-9 sits
    well above round-off (~1e-16, cos(90 deg) = 6e-17) and far below any genuine entry. C, A1, A2 are also
    returned when the Schur complement Lambda1 - Sigma' D has a condition number below ``cond_max`` (it is
    singular in the report's massless examples, §3.4 and §3.8). Labels come from
    :attr:`plant.model.Model.coordinate_labels` (the spring names when given).
    """
    dyn = _dynamics(dyn_or_desc)
    nt, nb = dyn.nt, dyn.nb
    q = _configuration(dyn, theta, beta)
    M = dyn.mass_matrix(q)
    Lambda1, Sigma, Lambda2 = M[:nt, :nt], M[nt:, :nt], M[nt:, nt:]
    try:
        fac = cho_factor(Lambda2)
    except np.linalg.LinAlgError:
        raise np.linalg.LinAlgError(
            "Lambda2 is singular at this configuration (a vibratory coordinate moves no mass); "
            "accessibility is undefined") from None
    D = cho_solve(fac, Sigma)
    L = length_scale(dyn.model) if length is None else float(length)
    t = translational_coordinates(dyn.model).astype(float)
    D_scale = L ** (t[nt:, None] - t[None, :nt])
    accessible = ~(_row_ratio(D, D_scale) <= tol)

    A1 = C = A2 = C_scale = None
    schur = Lambda1 - Sigma.T @ D
    if np.linalg.cond(schur) < cond_max:
        A1 = np.linalg.inv(schur)
        A1 = 0.5 * (A1 + A1.T)
        C = -D @ A1
        A2 = cho_solve(fac, np.eye(nb)) + D @ A1 @ D.T
        A2 = 0.5 * (A2 + A2.T)
        C_scale = D_scale @ np.abs(A1)
    return AccessibilityResult(
        theta=q[:nt].copy(), beta=q[nt:].copy(), labels=_beta_labels(dyn), Lambda2=Lambda2, Sigma=Sigma, D=D,
        D_scale=D_scale, accessible=accessible, tol=tol, A1=A1, C=C, A2=A2, C_scale=C_scale)


# ----------------------------------------------------------------------------------- linearisation
def _state_function(dyn: Dynamics, input: str):
    if input == "torque":
        return lambda q, qd, u: dyn.forward_dynamics(q, qd, tau=u)
    if input == "voltage":
        return lambda q, qd, u: dyn.forward_dynamics(q, qd, voltage=u)
    if input == "u":  # motors folded in (eq 3.59) with the report's input u = Kt u'
        Kt = dyn.model.Kt
        if not np.all(Kt > 0):
            raise ValueError("input='u' needs motors on every joint")
        return lambda q, qd, u: dyn.forward_dynamics(q, qd, voltage=np.asarray(u) / Kt)
    raise ValueError(f"input must be 'torque', 'voltage' or 'u', got {input!r}")


def linearize(dyn_or_desc, x0, u0=None, eps: float = 1e-6, input: str = "torque") -> tuple[np.ndarray, np.ndarray]:
    """A = df/dx and B = df/du of xdot = f(x, u) = [qd; qdd(q, qd, u)] at (x0, u0) (eqs 4.36-4.47).

    Central differences with step ``eps * max(1, |x_i|)`` (likewise for u). ``input`` chooses u:
    ``"torque"`` (joint-side generalized force v of eq 3.50; rotor inertia per the description, no motor
    damping), ``"voltage"`` (motors folded in, eq 3.59, u' in volts) or ``"u"`` (motors folded in, the
    report's u = Kt u'). The state is x = [theta; beta; theta_d; beta_d].
    """
    dyn = _dynamics(dyn_or_desc)
    nq, nt = dyn.nq, dyn.nt
    x0 = np.asarray(x0, dtype=float)
    if x0.shape != (2 * nq,):
        raise ValueError(f"x0 must have {2 * nq} entries [q; qd], got shape {x0.shape}")
    u0 = np.zeros(nt) if u0 is None else np.broadcast_to(np.asarray(u0, dtype=float), (nt,)).copy()
    acc = _state_function(dyn, input)

    def f(x, u):
        return np.concatenate([x[nq:], acc(x[:nq], x[nq:], u)])

    A = np.zeros((2 * nq, 2 * nq))
    for i in range(2 * nq):
        h = eps * max(1.0, abs(x0[i]))
        xp, xm = x0.copy(), x0.copy()
        xp[i] += h
        xm[i] -= h
        A[:, i] = (f(xp, u0) - f(xm, u0)) / (2 * h)
    B = np.zeros((2 * nq, nt))
    for i in range(nt):
        h = eps * max(1.0, abs(u0[i]))
        up, um = u0.copy(), u0.copy()
        up[i] += h
        um[i] -= h
        B[:, i] = (f(x0, up) - f(x0, um)) / (2 * h)
    # The upper half is exactly [0 I | 0]; keep it free of difference noise.
    A[:nq] = 0.0
    A[:nq, nq:] = np.eye(nq)
    B[:nq] = 0.0
    return A, B


# ---------------------------------------------------------------------------------- controllability
def controllability_matrix(A, B, n_powers: int | None = None) -> np.ndarray:
    """Psi = [B, AB, ..., A^(n_powers-1) B] (eq 4.48); n_powers defaults to the state dimension."""
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n_powers = A.shape[0] if n_powers is None else n_powers
    blocks = [B]
    for _ in range(n_powers - 1):
        blocks.append(A @ blocks[-1])
    return np.hstack(blocks)


def controllability_rank(A, B, tol: float = 1e-7, method: str = "staircase", return_singular_values: bool = False):
    """Rank of the controllability matrix Psi of eq 4.48, by SVD with the relative threshold ``tol``.

    Why not the plain SVD of Psi: its blocks grow like |A|^k, and a Krylov column that is zero in exact
    arithmetic (A^2 B of a double integrator) is round-off from the finite-difference A; scaling columns to
    unit length would turn that noise into a spurious direction. Two scale-aware variants:

    * ``"staircase"`` (default; the controllability staircase of Van Dooren): an orthonormal basis of B, then
      of the part of A V orthogonal to the basis so far, block by block. A new direction is kept when its
      singular value exceeds ``tol`` relative to |B|_2 (first block) or |A|_2 (each A step). Never forms
      powers of A.
    * ``"psi"``: Psi itself with block k divided by |A|_2^k |B|_2 (so round-off keeps its relative size), then
      the number of singular values above ``tol`` times the largest.

    The default tol = 1e-7 lies between the relative error of a central-difference A (1e-9 at worst; the
    discarded singular values measure ~1e-16 on the report's examples) and the genuine couplings there (the
    smallest kept value is ~1e-2 with the staircase, ~3e-6 with "psi", at operating values of order 1). ``return_singular_values`` also returns the
    normalised singular values the decision was made on (per staircase step, concatenated; or of Psi).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n = A.shape[0]
    nA = np.linalg.norm(A, 2)
    nB = np.linalg.norm(B, 2)
    if nB == 0.0:
        return (0, np.zeros(0)) if return_singular_values else 0
    if method == "psi":
        blocks = [B / nB]
        for _ in range(n - 1):
            blocks.append(A @ blocks[-1] / (nA if nA > 0 else 1.0))
        sv = np.linalg.svd(np.hstack(blocks), compute_uv=False)
        sv = sv / sv[0]
        rank = int(np.sum(sv > tol))
        return (rank, sv) if return_singular_values else rank
    if method != "staircase":
        raise ValueError(f"method must be 'staircase' or 'psi', got {method!r}")
    kept: list[float] = []
    U, s, _ = np.linalg.svd(B / nB, full_matrices=False)
    r = int(np.sum(s > tol))
    kept.extend(s.tolist())
    V = U[:, :r]
    new = V
    while new.shape[1] and V.shape[1] < n and nA > 0:
        W = A @ new / nA
        W = W - V @ (V.T @ W)
        W = W - V @ (V.T @ W)  # second pass: re-orthogonalise against round-off
        U, s, _ = np.linalg.svd(W, full_matrices=False)
        r = int(np.sum(s > tol))
        kept.extend(s.tolist())
        new = U[:, :r]
        V = np.hstack([V, new])
    rank = V.shape[1]
    return (rank, np.array(kept)) if return_singular_values else rank


def controllability_minor(A, B, powers: Sequence[int], columns: Sequence[int] | None = None) -> float:
    """det[A^p1 B, A^p2 B, ...] for the block powers ``powers`` (eqs 4.58-4.59).

    Example 2 uses det[B, AB, A^2B] (powers 0, 1, 2) and det[B, A^2B, A^3B] (powers 0, 2, 3). ``columns``
    optionally picks columns of the stacked blocks when they do not form a square matrix on their own.
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    mats = [np.linalg.matrix_power(A, p) @ B for p in powers]
    M = np.hstack(mats)
    if columns is not None:
        M = M[:, list(columns)]
    if M.shape[0] != M.shape[1]:
        raise ValueError(f"the selected blocks give a {M.shape[0]}x{M.shape[1]} matrix; pass `columns`")
    return float(np.linalg.det(M))


def controllability_minors(A, B, n_blocks: int | None = None) -> dict[tuple[int, ...], float]:
    """All square block minors det[A^p1 B, ..., A^pk B] with p1 < ... < pk < 2 nq (k = n / m blocks).

    A nonzero minor proves full rank of Psi (sufficient, not necessary: the rank table of §3.8 has full
    rank where both of the report's minors vanish).
    """
    A = np.asarray(A, dtype=float)
    B = np.asarray(B, dtype=float).reshape(A.shape[0], -1)
    n, m = B.shape
    if n % m:
        raise ValueError(f"state dimension {n} is not a multiple of the input dimension {m}")
    k = n // m
    n_blocks = n if n_blocks is None else n_blocks
    return {p: controllability_minor(A, B, p) for p in combinations(range(n_blocks), k)}
