"""Lyapunov controllers for compliant arms with known parameters (report Ch. 5, Tesar, Tosunoglu & Lin 1990).

Seed ``002_28ef8c0aea08b32c.txt`` (L2174-L3436); reference note ``controllers-ch5.md`` (section numbers
below are the note's). Plant model (eq 3.59 / 5.1) with q = [theta; beta]::

    [Lambda1 Sigma'; Sigma Lambda2] [theta''; beta''] + [f1; f2 + K beta] = [u; 0],
    Lambda1 = Lambda1' + J,  f1 = f1' + D theta' + Kc theta,  u = Kt u'           (u' = armature voltages)

and its inverse blocks A1, C, A2 (eq 4.7 / 5.2), so [theta''; beta''] = [A1; C](u - f1) - [C'; A2](f2 + K beta).

Error system shared by both laws (§3, eqs 5.21-5.31): e1 = [theta - theta_r; beta], e2 = e1', e3' = -e1
(e3 = -int e1 dt, the controller's continuous state, e3(0) = 0), e = [e1; e2; e3], target accelerations
(eq 5.5) u1 = theta_r'' + Kv_th e2_th + Kp_th e1_th + KI_th e3_th, u2 = Kv_b beta' + Kp_b beta + KI_b e3_b, in
the report's sign convention (Kp, Kv < 0, KI > 0; gains from poles by :func:`controllers.design.diag_gains`),
V = e' P e with A' P + P A = -Q, P from Q by eq 5.43 (:func:`controllers.design.lyapunov_p`).

* :class:`LyapunovModifiedController`: the **modified law** (§7, eq 5.46), used in all the report's runs,
  computed by the per-step algorithm of §9::

      u = f1 + A1^-1 u1 + C* u2 + u3,
      gamma = [A1 C* u2; C A1^-1 u1 + (C C* - I) u2] - [C'; A2](f2 + K beta)       (eq 5.48)
      v = B' P e = P2' e1 + P4 e2 + P5 e3,  eta = A1' v_th + C' v_b,  mu = v' gamma  (eq 5.55)
      u3 = -(mu / eta' eta) eta                                                     (eq 5.60)

  with C* = C+ = C'(C C')^-1 (eq 5.49; needs n_beta <= n_theta and C of full row rank: Case 1, where
  C+ = -J) or C* = 0 (eq 5.50; always possible: Cases 2 and 3). Then eta' u3 + mu = 0 and, when the model is
  the plant, dV/dt = -e' Q e exactly (claim C10). Guard (§14 A14, the Ch. 6 rule of L4253): u3 = 0 when
  eta' eta < ``eta_threshold``; activations are counted.
  Regulariser (a reading; docs/continuous-reference.md): eq 5.60 holds "where eta is assumed to be nonzero"
  (seed L2538-L2542) and Ch. 5 gives no rule for eta = 0 (§14 A14); ``eta_damping`` = delta computes
  u3 = -(mu / (eta' eta + delta)) eta, which is eq 5.60 wherever eta' eta >> delta and bounded
  (|u3| <= |mu| / (2 sqrt(delta))) where eta passes through zero.
  Note (measured under the converged continuous reference, harness/reference/continuous.py; not in the
  report): u3 feeds back into eta through v' = ... + P4 e2' and e2' contains [A1; C] u3, so d|eta|^2/dt
  contains -2 mu eta' G eta / |eta|^2 with G = [A1' C'] P4 [A1; C] > 0. Whenever mu > 0 the law therefore
  drives eta to 0 in *finite* time, where u3 ~ mu / |eta| is unbounded. On t3776-case2 (exact model, Table
  5.4 start) eta' eta falls from 7.9e4 to ~2e2 within 0.8 ms of the release, then decays smoothly to 0 at
  t = 0.113 s (Case 1: 0.567 s), where eq 5.60 is singular and an adaptive solver's step collapses; up to
  there the identity V(t) = V(0) - int e'Qe dt holds to the solver's tolerance, with |u3| ~ 1e3-1.9e4 N m.
  Sampled or fixed-step integration at 0.1 ms does not converge on this stiff law (the identity breaks
  within ms, and the loop then chatters): what looked like round-off amplification there is discretisation
  error. With a small delta (1e-2 in the scenarios) the loop passes eta = 0 and converges in rtol; a large
  delta (1e3 and up) caps u3 far below what the law needs (|mu| / 632 N m at 1e5) and in effect switches it
  off, which leaves Cases 1 and 2 unstable (harness/reference/ch5_readings.py: the u3 = 0 linearisation).
* :class:`LyapunovProjectionController`: the **orthogonal projection law** (§4, eqs 5.12-5.39): u = f1 + u3,
  u3 = alpha^-1 [A1' C'] [u4; u5], u4 = B1^-1 (u1 + u6), u5 = B3^-1 (u2 + u7), u8 = [u6; u7] =
  -(gamma2 / Psi' Psi) Psi. It needs B3 = C alpha^-1 C' invertible (§5): it refuses n_beta > n_theta (Cases
  2 and 3, claim C11) at construction and a singular B3 (an inaccessible mode) at run time, with
  :class:`ProjectionLawError` naming the reason.

:func:`t3776_case_controller` builds the Case 1/2/3 controllers with the report's poles and Q (§11).

Readings: the controller is continuous (recomputed at every evaluation, §14 A10); SI units inside (A15);
the model is the *assumed* description (e.g. the 68 kg payload), evaluated at the measured (theta, beta,
theta', beta') (§9 step 3); f1 includes the motor terms D theta' + Kc theta whenever the robot has motors,
and the output is then u' = Kt^-1 u, clipped to ``voltage_limit`` if set (run 1b: 50 V; no anti-windup, the
integrators keep running, A11). Structural damping, if a description has any, enters f2 + K beta.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant.description import RobotDescription

from .base import Controller, ControlOutput, Measurement, Parameter, Reference
from .ctc import make_dynamics
from .parameters import diag_vector as _vector
from .design import diag_gains, lyapunov_p
from .estimation import _inv_f64

__all__ = [
    "LyapunovError",
    "ProjectionLawError",
    "LyapunovTerms",
    "ProjectionTerms",
    "LyapunovModifiedController",
    "LyapunovProjectionController",
    "T3776_CASE_DESIGNS",
    "t3776_case_controller",
]


class LyapunovError(ValueError):
    """A Ch. 5 law cannot be formed for this robot or at this configuration."""


class ProjectionLawError(LyapunovError):
    """The orthogonal projection law's B3 = C alpha^-1 C' is singular (report §5.4)."""


# ------------------------------------------------------------------------------------------- helpers
def _q_matrix(Q, n: int) -> np.ndarray:
    """Q as the full 3n x 3n matrix, from (Q1, Q2, Q3) (vectors/diagonals) or the matrix itself."""
    if isinstance(Q, (tuple, list)) and len(Q) == 3:
        return np.diag(np.concatenate([_vector(Qi, f"Q{i + 1}", n) for i, Qi in enumerate(Q)]))
    Qm = np.asarray(Q, dtype=float)
    if Qm.shape != (3 * n, 3 * n):
        raise ValueError(f"Q: expected (Q1, Q2, Q3) or a {3 * n}x{3 * n} matrix, got shape {Qm.shape}")
    return Qm


def _full_row_rank(Mx: np.ndarray, rcond: float) -> tuple[bool, np.ndarray]:
    s = np.linalg.svd(Mx, compute_uv=False)
    ok = s.size == 0 or (s[-1] > rcond * s[0] and s[-1] > 0.0)
    return ok, s


@dataclass
class _Model:
    """The model quantities of one evaluation (§9 steps 3-4)."""

    M: np.ndarray
    f1: np.ndarray  # f1' + D theta' + Kc theta
    f2K: np.ndarray  # f2 + K beta (+ structural damping)
    A1: np.ndarray
    A1inv: np.ndarray  # the Schur complement Lambda1 - Sigma' Lambda2^-1 Sigma
    C: np.ndarray
    A2: np.ndarray
    g2: np.ndarray  # [C'; A2] (f2 + K beta)


@dataclass
class LyapunovTerms:
    """Everything the modified law computes in one evaluation (for tests and diagnostics)."""

    e: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    model: _Model
    C_star: np.ndarray
    gamma: np.ndarray
    v: np.ndarray
    eta: np.ndarray
    mu: float
    u3: np.ndarray
    u: np.ndarray
    guard: bool


@dataclass
class ProjectionTerms:
    """Everything the projection law computes in one evaluation."""

    e: np.ndarray
    u1: np.ndarray
    u2: np.ndarray
    model: _Model
    B1: np.ndarray
    B2: np.ndarray
    B3: np.ndarray
    gamma1: np.ndarray
    eta: np.ndarray  # B' P e (the report's eta of eq 5.34, = v of the modified law)
    psi: np.ndarray
    gamma2: float
    u8: np.ndarray
    u3: np.ndarray
    u: np.ndarray
    guard: bool


# ------------------------------------------------------------------------------------------ the base
class _Ch5Controller(Controller):
    """Gains, P, the integral states e3 and the model evaluation shared by both Ch. 5 laws."""

    def __init__(self, desc: RobotDescription, Kp, Kv, KI, Q, voltage_limit=None, backend: str | None = None,
                 threshold: float = 1e-12):
        nt, nb = desc.n_theta, desc.n_beta
        n = nt + nb
        self._n = n
        self.description = desc
        self.kp = _vector(Kp, "Kp", n)
        self.kv = _vector(Kv, "Kv", n)
        self.ki = _vector(KI, "KI", n)
        self.Q = _q_matrix(Q, n)
        qd = np.diag(self.Q)
        if np.any(self.Q - np.diag(qd)):
            raise ValueError("Q: eq 5.43 needs a diagonal Q")
        # Eq 5.43 needs diagonal gains and Q, and checks Routh-Hurwitz (Kp Kv - KI > 0) and Q > 0.
        self.P = lyapunov_p(self.kp, self.kv, self.ki, (qd[:n], qd[n:2 * n], qd[2 * n:]))
        self.BtP = self.P[n:2 * n, :].copy()  # B' P = [P2', P4, P5] (eq 5.34)
        # [Kp; Kv; KI] rows: (G3 * e.reshape(3, n)) summed over rows is Kp e1 + Kv e2 + KI e3, in that order
        self._G3 = np.stack((self.kp, self.kv, self.ki))
        if not (np.isfinite(threshold) and threshold >= 0.0):
            raise ValueError(f"threshold: expected a finite number >= 0, got {threshold!r}")
        self.threshold = float(threshold)
        self.dyn = make_dynamics(desc, backend)
        self.has_motors = desc.has_actuators
        self.guard_count = 0
        Kt = self.dyn.model.Kt.copy() if self.has_motors else None
        super().__init__(nt, nb, Kt=Kt, voltage_limit=voltage_limit)
        # Model evaluation: the same kernel calls and arithmetic as Dynamics.mass_matrix, nonlinear_effects
        # and passive_forces (bitwise), with one kinematics pass where the kernel offers it.
        dyn, mdl = self.dyn, self.dyn.model
        arm = np.zeros(n)
        arm[:nt] = mdl.armature
        self._arm_diag = np.diag(arm)
        kern = getattr(dyn, "kernel", None)
        self._model_path = ("kernel" if dyn.backend_name == "pinocchio" and hasattr(kern, "mass_and_nle") else
                            "lagrange" if dyn.backend_name == "lagrange" else "facade")
        self._K, self._Ds, self._Dm, self._Kc = mdl.K, mdl.structural_damping, mdl.Dm, mdl.Kc
        self._step_m = self._step_r = self._step_de3 = None

    # --- contract
    @property
    def n_states(self) -> int:
        return self._n

    def derivative(self, t, xc, m: Measurement, r: Reference) -> np.ndarray:
        if m is self._step_m and r is self._step_r and m is not None:  # inside step: m, r are held
            if self._step_de3 is None:
                self._step_de3 = self._e3_rate(m, r)
            return self._step_de3
        return self._e3_rate(m, r)

    @staticmethod
    def _e3_rate(m: Measurement, r: Reference) -> np.ndarray:
        e1 = np.concatenate([np.asarray(m.theta, dtype=float) - np.asarray(r.theta, dtype=float),
                             np.asarray(m.beta, dtype=float)])
        return -e1  # e3' = -e1 (eq 5.21)

    def prepare(self, m: Measurement | None, r: Reference | None) -> None:
        """Within ``step`` the four RK4 stages of e3' = -e1 share one evaluation (m, r are held)."""
        self._step_m, self._step_r, self._step_de3 = m, r, None

    def reset(self) -> None:
        super().reset()
        self.guard_count = 0

    def get_state(self) -> dict:
        s = super().get_state()
        s["guard_count"] = self.guard_count
        return s

    def set_state(self, state: dict) -> None:
        super().set_state(state)
        self.guard_count = int(state.get("guard_count", 0))

    # --- Lyapunov function
    def error_vector(self, xc, m: Measurement, r: Reference) -> np.ndarray:
        """e = [e1; e2; e3] of eq 5.21 (beta_r = 0)."""
        e1 = np.concatenate([np.asarray(m.theta, dtype=float) - np.asarray(r.theta, dtype=float),
                             np.asarray(m.beta, dtype=float)])
        e2 = np.concatenate([np.asarray(m.theta_dot, dtype=float) - np.asarray(r.theta_dot, dtype=float),
                             np.asarray(m.beta_dot, dtype=float)])
        return np.concatenate([e1, e2, np.asarray(xc, dtype=float)])

    def lyapunov_value(self, e: np.ndarray) -> float:
        """V = e' P e (eq 5.29)."""
        return float(e @ self.P @ e)

    def ideal_rate(self, e: np.ndarray) -> float:
        """-e' Q e: what dV/dt equals when the model is exact and the guard is off (eq 5.53, 5.56)."""
        return -float(e @ self.Q @ e)

    def targets(self, e: np.ndarray, r: Reference) -> tuple[np.ndarray, np.ndarray]:
        """u1, u2 of eq 5.5 (§9 step 2)."""
        n, nt = self._n, self.n_theta
        acc = self.kp * e[:n] + self.kv * e[n:2 * n] + self.ki * e[2 * n:]
        return np.asarray(r.theta_ddot, dtype=float) + acc[:nt], acc[nt:]

    def model_terms(self, m: Measurement) -> _Model:
        """I*, f1, f2 + K beta, A1, A1^-1, C, A2 at the measured state (§9 steps 3-4)."""
        q = np.concatenate([np.asarray(m.theta, dtype=float), np.asarray(m.beta, dtype=float)])
        qd = np.concatenate([np.asarray(m.theta_dot, dtype=float), np.asarray(m.beta_dot, dtype=float)])
        return self._model_terms(q, qd)

    def _model_terms(self, q: np.ndarray, qd: np.ndarray) -> _Model:
        nt = self.n_theta
        path = self._model_path
        if path == "kernel":  # Pinocchio: CRBA then RNEA, as mass_matrix then nonlinear_effects call them
            M, f = self.dyn.kernel.mass_and_nle(q, qd)
            M += self._arm_diag  # Lambda1 includes J
        elif path == "lagrange":  # one kinematics pass for both (the same arithmetic as two calls)
            M, f = self.dyn.mass_and_nonlinear_effects(q, qd)
        else:
            M = self.dyn.mass_matrix(q)
            f = self.dyn.nonlinear_effects(q, qd)
        # f + passive_forces(q, qd, motors) = [f1' + D theta' + Kc theta; f2 + K beta + D_s beta']
        f1 = f[:nt] + (self._Dm * qd[:nt] + self._Kc * q[:nt]) if self.has_motors else f[:nt]
        L1, S, L2 = M[:nt, :nt], M[nt:, :nt], M[nt:, nt:]
        if self.n_beta:
            f2K = f[nt:] + (self._K @ q[nt:] + self._Ds @ qd[nt:])
            L2inv = _inv_f64(L2)
            L2inv_S = L2inv @ S
            A1inv = L1 - S.T @ L2inv_S
            A1inv = 0.5 * (A1inv + A1inv.T)
            A1 = _inv_f64(A1inv)
            A1 = 0.5 * (A1 + A1.T)
            P = L2inv_S @ A1
            C = -P  # = (-L2inv_S) @ A1 exactly (rounding is symmetric under negation)
            A2 = L2inv + P @ L2inv_S.T  # eq 4.7
            A2 = 0.5 * (A2 + A2.T)
            g2 = np.concatenate([C.T @ f2K, A2 @ f2K])
        else:
            f2K = f[nt:]
            A1inv = L1.copy()
            A1 = _inv_f64(L1)
            C = np.zeros((0, nt))
            A2 = np.zeros((0, 0))
            g2 = np.zeros(nt)
        return _Model(M=M, f1=f1, f2K=f2K, A1=A1, A1inv=A1inv, C=C, A2=A2, g2=g2)

    def _parameters(self, extra: dict) -> dict:
        nt = self.n_theta
        out = {
            "Kp": Parameter(self.kp.copy(), "1/s2", "position gains over [theta; beta] (report sign: < 0)"),
            "Kv": Parameter(self.kv.copy(), "1/s", "velocity gains over [theta; beta] (< 0)"),
            "KI": Parameter(self.ki.copy(), "1/s3", "integral gains over [theta; beta] (> 0)"),
            "Q": Parameter(np.diag(self.Q).copy(), "", "diagonal of Q = blkdiag(Q1, Q2, Q3)"),
            "P2": Parameter(np.diag(self.P[:self._n, self._n:2 * self._n]).copy(), "", "eq 5.43 block P2"),
            "voltage_limit": Parameter(self.voltage_limit, "V", "armature voltage clip (None: off)"),
            "model": Parameter(self.description.name, "", f"assumed model ({nt} theta, {self.n_beta} beta)"),
        }
        out.update(extra)
        return out


# -------------------------------------------------------------------------------- the modified law
class LyapunovModifiedController(_Ch5Controller):
    """The modified Lyapunov law u = f1 + A1^-1 u1 + C* u2 + u3 (report eq 5.46, §9 algorithm).

    ``desc``: the controller's assumed robot. ``Kp, Kv, KI``: diagonals over [theta; beta] (report sign).
    ``Q``: (Q1, Q2, Q3) diagonals (P from eq 5.43). ``c_star``: ``"right_inverse"`` (C+, eq 5.49) or
    ``"zero"`` (eq 5.50). ``eta_threshold``: u3 = 0 when eta' eta falls below it (counted in
    ``guard_count`` and ``info["guard"]``). ``rank_rcond``: relative singular-value floor for C+.
    ``eta_damping`` (delta >= 0): the regularised minimum-norm u3 = -(mu / (eta' eta + delta)) eta, a reading
    (eq 5.60, seed L2538-L2542, assumes eta != 0; controllers-ch5.md §14 A14; docs/continuous-reference.md):
    delta = 0 is eq 5.60 exactly; delta > 0 keeps u3 bounded (|u3| <= |mu| / (2 sqrt(delta))) and continuous
    where eq 5.60 drives eta to 0 in finite time, at the price of dV/dt = -e'Qe + 2 mu delta / (eta' eta +
    delta) instead of -e'Qe. The T3-776 scenarios use delta = 1e-2 (the sensitivity table of
    docs/continuous-reference.md); the class default stays 0 (eq 5.60).
    Continuous state: e3 = -int e1 dt (n_theta + n_beta entries).
    """

    name = "lyapunov-modified"
    C_STAR = ("right_inverse", "zero")

    def __init__(self, desc: RobotDescription, Kp, Kv, KI, Q, c_star: str = "zero",
                 eta_threshold: float = 1e-12, voltage_limit=None, backend: str | None = None,
                 rank_rcond: float = 1e-10, eta_damping: float = 0.0):
        if c_star not in self.C_STAR:
            raise ValueError(f"c_star: expected one of {self.C_STAR}, got {c_star!r}")
        if c_star == "right_inverse" and desc.n_beta > desc.n_theta:
            raise LyapunovError(
                f"c_star='right_inverse': C+ (eq 5.49) needs n_beta <= n_theta, but {desc.name!r} has "
                f"n_beta = {desc.n_beta} > n_theta = {desc.n_theta}: C is {desc.n_beta}x{desc.n_theta} and "
                f"has no right inverse; use c_star='zero' (eq 5.50)")
        self.c_star = c_star
        self.rank_rcond = float(rank_rcond)
        super().__init__(desc, Kp, Kv, KI, Q, voltage_limit=voltage_limit, backend=backend,
                         threshold=eta_threshold)
        self.eta_threshold = self.threshold
        if not (np.isfinite(eta_damping) and eta_damping >= 0.0):
            raise ValueError(f"eta_damping: expected a finite number >= 0, got {eta_damping!r}")
        self.eta_damping = float(eta_damping)
        self.parameters = self._parameters({
            "c_star": Parameter(c_star, "", "C* of eq 5.46: 'right_inverse' (C+) or 'zero'"),
            "eta_threshold": Parameter(self.eta_threshold, "", "u3 = 0 when eta' eta is below this"),
            "eta_damping": Parameter(self.eta_damping, "", "delta of u3 = -(mu / (eta' eta + delta)) eta"),
        })

    @classmethod
    def from_poles(cls, desc: RobotDescription, poles_nominal, Q, poles_vibratory=None, **kwargs):
        """Gains by pole placement (eq 5.26): ``poles_nominal`` on theta, ``poles_vibratory`` on beta."""
        g = diag_gains(poles_nominal, desc.n_theta, poles_vibratory, desc.n_beta)
        return cls(desc, np.diag(g.Kp), np.diag(g.Kv), np.diag(g.KI), Q, **kwargs)

    def right_inverse(self, C: np.ndarray, t: float | None = None) -> np.ndarray:
        """C+ = C'(C C')^-1; LyapunovError if C has no full row rank (an inaccessible mode, §7)."""
        ok, s = _full_row_rank(C, self.rank_rcond)
        if not ok:
            when = "" if t is None else f" at t = {t:.6g} s"
            raise LyapunovError(
                f"C* = C+ (eq 5.49){when}: C is rank deficient (singular values {s.tolist()}): a vibratory "
                f"mode is inaccessible, C+ does not exist; use c_star='zero'")
        return C.T @ np.linalg.inv(C @ C.T)

    def evaluate(self, t, xc, m: Measurement, r: Reference) -> LyapunovTerms:
        """One pass of the §9 algorithm (no side effects)."""
        return self._evaluate(t, xc, m, r)[0]

    def _evaluate(self, t, xc, m: Measurement, r: Reference) -> tuple[LyapunovTerms, float]:
        nt, nb, n = self.n_theta, self.n_beta, self._n
        th, be = np.asarray(m.theta, dtype=float), np.asarray(m.beta, dtype=float)
        thd, bed = np.asarray(m.theta_dot, dtype=float), np.asarray(m.beta_dot, dtype=float)
        # step 1: e = [e1; e2; e3] (error_vector); step 2: u1, u2 (targets)
        e = np.concatenate([th - np.asarray(r.theta, dtype=float), be, thd - np.asarray(r.theta_dot, dtype=float),
                            bed, np.asarray(xc, dtype=float)])
        acc = np.add.reduce(self._G3 * e.reshape(3, n), axis=0)  # = targets(e, r)
        u1, u2 = np.asarray(r.theta_ddot, dtype=float) + acc[:nt], acc[nt:]
        qq = np.concatenate([th, be, thd, bed])
        mod = self._model_terms(qq[:n], qq[n:])  # steps 3-4
        zero = self.c_star == "zero" or nb == 0
        # step 5, eq 5.48 (5.49 for C+, 5.50 for C* = 0: the products with C* = 0 vanish exactly)
        A1inv_u1 = mod.A1inv @ u1
        if zero:
            Cs = np.zeros((nt, nb))
            gamma = -mod.g2
            gamma[nt:] += mod.C @ A1inv_u1 - u2
        else:
            Cs = self.right_inverse(mod.C, t)
            Cs_u2 = Cs @ u2
            gamma = np.concatenate([mod.A1 @ Cs_u2, mod.C @ A1inv_u1 + mod.C @ Cs_u2 - u2]) - mod.g2
        # step 6, eq 5.55
        v = self.BtP @ e
        eta = mod.A1.T @ v[:nt] + mod.C.T @ v[nt:]
        mu = float(v @ gamma)
        # step 7, eq 5.60 with the guard
        eta_sq = float(eta @ eta)
        guard = not eta_sq > self.eta_threshold
        u3 = np.zeros(nt) if guard else -(mu / (eta_sq + self.eta_damping)) * eta  # eq 5.60 at delta = 0
        # step 8, eq 5.46
        u = mod.f1 + A1inv_u1 + u3 if zero else mod.f1 + A1inv_u1 + Cs_u2 + u3
        return LyapunovTerms(e=e, u1=u1, u2=u2, model=mod, C_star=Cs, gamma=gamma, v=v, eta=eta, mu=mu,
                             u3=u3, u=u, guard=guard), eta_sq

    def output(self, t, xc, m: Measurement, r: Reference) -> ControlOutput:
        terms, eta_sq = self._evaluate(t, xc, m, r)
        if terms.guard:
            self.guard_count += 1
        # step 9: u' = Kt^-1 u, clipped in the bounded run
        return self.finish(terms.u, guard=terms.guard, guard_count=self.guard_count, eta_sq=eta_sq, mu=terms.mu,
                           u3=terms.u3)

    @staticmethod
    def s_matrix(terms: LyapunovTerms) -> np.ndarray:
        """S = R v v' / (v' R v), R = [A1; C][A1' C'] (eq 5.61-5.62): the closed loop is
        [theta''; beta''] = [u1; u2] + (I - S) gamma when the model is the plant (claim C9)."""
        A = np.vstack([terms.model.A1, terms.model.C])
        R = A @ A.T
        Rv = R @ terms.v
        return np.outer(Rv, terms.v) / float(terms.v @ Rv)


# ------------------------------------------------------------------------------ the projection law
class LyapunovProjectionController(_Ch5Controller):
    """The orthogonal projection law u = f1 + u3 (report §5.3, eqs 5.12-5.39).

    Same gains, Q and state as :class:`LyapunovModifiedController`. ``psi_threshold``: u8 = 0 when
    Psi' Psi falls below it (counted). ``rank_rcond``: relative singular-value floor for B3.
    Raises :class:`ProjectionLawError` for n_beta > n_theta (construction) or a singular B3 (run time).
    """

    name = "lyapunov-projection"

    def __init__(self, desc: RobotDescription, Kp, Kv, KI, Q, psi_threshold: float = 1e-12,
                 voltage_limit=None, backend: str | None = None, rank_rcond: float = 1e-10):
        if desc.n_beta > desc.n_theta:
            raise ProjectionLawError(
                f"orthogonal projection law (report §5.3-5.4) needs n_beta <= n_theta, but {desc.name!r} has "
                f"n_beta = {desc.n_beta} > n_theta = {desc.n_theta}: B3 = C alpha^-1 C' is "
                f"{desc.n_beta}x{desc.n_beta} with rank <= {desc.n_theta}, so B3 is singular and "
                f"u5 = B3^-1 (u2 + u7) (eq 5.19) does not exist; use the modified law with C* = 0 (eq 5.50)")
        self.rank_rcond = float(rank_rcond)
        super().__init__(desc, Kp, Kv, KI, Q, voltage_limit=voltage_limit, backend=backend,
                         threshold=psi_threshold)
        self.psi_threshold = self.threshold
        self.parameters = self._parameters({
            "psi_threshold": Parameter(self.psi_threshold, "", "u8 = 0 when Psi' Psi is below this"),
        })

    @classmethod
    def from_poles(cls, desc: RobotDescription, poles_nominal, Q, poles_vibratory=None, **kwargs):
        g = diag_gains(poles_nominal, desc.n_theta, poles_vibratory, desc.n_beta)
        return cls(desc, np.diag(g.Kp), np.diag(g.Kv), np.diag(g.KI), Q, **kwargs)

    def evaluate(self, t, xc, m: Measurement, r: Reference) -> ProjectionTerms:
        nt, nb = self.n_theta, self.n_beta
        e = self.error_vector(xc, m, r)
        u1, u2 = self.targets(e, r)
        mod = self.model_terms(m)
        A = np.vstack([mod.A1, mod.C])
        alpha = A.T @ A  # eq 5.15
        Ap = np.linalg.solve(alpha, A.T)  # alpha^-1 [A1' C'] (eq 5.16)
        Bm = A @ Ap  # [[B1, B2'], [B2, B3]] (eq 5.17-5.18)
        B1, B2, B3 = Bm[:nt, :nt], Bm[nt:, :nt], Bm[nt:, nt:]
        if nb:
            ok, s = _full_row_rank(B3, self.rank_rcond)
            if not ok:
                raise ProjectionLawError(
                    f"orthogonal projection law at t = {t:.6g} s: B3 = C alpha^-1 C' is singular (singular "
                    f"values {s.tolist()}): C has no full row rank, a vibratory mode is inaccessible "
                    f"(report §5.4); u5 = B3^-1 (u2 + u7) does not exist")
            B3inv = np.linalg.inv(B3)
        else:
            B3inv = np.zeros((0, 0))
        B1inv = np.linalg.inv(B1)
        gamma1 = -mod.g2  # eq 5.14
        eta = self.BtP @ e  # eq 5.34
        eta1, eta2 = eta[:nt], eta[nt:]
        psi = np.concatenate([eta1 + B1inv.T @ (B2.T @ eta2), eta2 + B3inv.T @ (B2 @ eta1)])  # eq 5.36
        gamma2 = float(eta1 @ (B2.T @ (B3inv @ u2)) + eta2 @ (B2 @ (B1inv @ u1)) + eta @ gamma1)  # eq 5.38
        psi_sq = float(psi @ psi)
        guard = not psi_sq > self.psi_threshold
        u8 = np.zeros(nt + nb) if guard else -(gamma2 / psi_sq) * psi  # eq 5.39
        u4 = B1inv @ (u1 + u8[:nt])  # eq 5.19
        u5 = B3inv @ (u2 + u8[nt:])
        u3 = Ap @ np.concatenate([u4, u5])  # eq 5.16
        u = mod.f1 + u3  # eq 5.12
        return ProjectionTerms(e=e, u1=u1, u2=u2, model=mod, B1=B1, B2=B2, B3=B3, gamma1=gamma1, eta=eta,
                               psi=psi, gamma2=gamma2, u8=u8, u3=u3, u=u, guard=guard)

    def output(self, t, xc, m: Measurement, r: Reference) -> ControlOutput:
        terms = self.evaluate(t, xc, m, r)
        if terms.guard:
            self.guard_count += 1
        return self.finish(terms.u, guard=terms.guard, guard_count=self.guard_count,
                           psi_sq=float(terms.psi @ terms.psi), gamma2=terms.gamma2, u3=terms.u3)


# ---------------------------------------------------------------------------------- T3-776 cases
#: Design inputs of the report's three T3-776 cases (§11; L2672, L2943, L3196-L3217): poles per coordinate
#: group and the nominal / vibratory values of Q1, Q2, Q3.
T3776_CASE_DESIGNS = {
    1: dict(poles_nominal=(-3.0, -6.0, -7.0), poles_vibratory=(-3.0, -6.0, -7.0),
            Q_nominal=(100000.0, 1000.0, 100000.0), Q_vibratory=(200.0, 2.0, 100.0), c_star="right_inverse"),
    2: dict(poles_nominal=(-3.0, -4.0, -5.0), poles_vibratory=(-1.0, -2.0, -3.0),
            Q_nominal=(10000.0, 5000.0, 100000.0), Q_vibratory=(1.0, 1.0, 1.0), c_star="zero"),
    3: dict(poles_nominal=(-3.0, -4.0, -5.0), poles_vibratory=(-1.0, -2.0, -3.0),
            Q_nominal=(10000.0, 5000.0, 100000.0), Q_vibratory=(1.0, 1.0, 1.0), c_star="zero"),
}
IMPROPER_P_FACTOR = 100.0  # run 3b: vibratory part of every Q block raised 100-fold (L3213-L3217)


def t3776_case_controller(case: int, assumed_payload: float = 68.0, improper_p: bool = False, clip=None,
                          law: str = "modified", eta_threshold: float = 1e-12, backend: str | None = None,
                          eta_damping: float = 0.0, **preset_options):
    """The report's Case 1/2/3 controller on the T3-776 (§11).

    ``assumed_payload``: the controller model's payload mass (kg; the report: 68, plant 91 or 227).
    ``improper_p``: Case 3 run 3b (vibratory Q x 100). ``clip``: armature voltage limit (run 1b: 50 V).
    ``law``: ``"modified"`` (eq 5.46, the report's runs; C* = C+ for Case 1, 0 for Cases 2-3) or
    ``"projection"`` (§5.3; refuses Cases 2 and 3). Further keywords are readings of the preset
    (``twist_convention``, ``com_origin``, ...), applied to the controller's model.
    """
    if case not in T3776_CASE_DESIGNS:
        raise ValueError(f"case: expected 1, 2 or 3, got {case!r}")
    if improper_p and case != 3:
        raise ValueError(f"improper_p: the report's 'improper P' run is Case 3 (Fig. 5.13), got case {case}")
    from plant.presets import preset

    d = T3776_CASE_DESIGNS[case]
    desc = preset(f"t3776-case{case}", payload_mass=assumed_payload, **preset_options)
    nt, nb = desc.n_theta, desc.n_beta
    factor = IMPROPER_P_FACTOR if improper_p else 1.0
    Q = tuple(np.concatenate([np.full(nt, qn), np.full(nb, qv * factor)])
              for qn, qv in zip(d["Q_nominal"], d["Q_vibratory"]))
    if law == "modified":
        return LyapunovModifiedController.from_poles(
            desc, d["poles_nominal"], Q, d["poles_vibratory"], c_star=d["c_star"], eta_threshold=eta_threshold,
            voltage_limit=clip, backend=backend, eta_damping=eta_damping)
    if law == "projection":
        return LyapunovProjectionController.from_poles(
            desc, d["poles_nominal"], Q, d["poles_vibratory"], psi_threshold=eta_threshold,
            voltage_limit=clip, backend=backend)
    raise ValueError(f"law: expected 'modified' or 'projection', got {law!r}")
