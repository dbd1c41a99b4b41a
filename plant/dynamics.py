"""The compliant-arm equations of motion (report eqs 3.47-3.51, 3.59, 4.7) on top of a rigid-tree kernel.

    [Lambda1  Sigma'] [theta_dd]   [f1]            [u]
    [Sigma  Lambda2 ] [beta_dd ] + [f2 + K beta] = [0]          (3.59)

where Lambda1 = Lambda1' + J (reflected rotor inertia), f1 = f1' + D theta_d + Kc theta when the motors are
folded in (3.58), u = Kt u'. The tree part (I* and [f1'; f2]) comes from one of two independent kernels:

* ``"lagrange"``: the report's influence-coefficient form (:mod:`plant.lagrange`), the default and oracle;
* ``"rnea"``: recursive Newton-Euler and composite-rigid-body (:mod:`plant.rnea`);
* ``"pinocchio"``: Pinocchio for lumped models when the ``fast`` extra is installed (:mod:`plant.fast`).

Spring forces K beta, optional structural damping, motor damping and rotor inertia are added here, once, so
every kernel sees the same physics.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import lagrange
from .description import RobotDescription
from .model import Model


@dataclass
class Blocks:
    """Partition of I* (3.48) and of its inverse (4.7)."""

    Lambda1: np.ndarray
    Sigma: np.ndarray  # n_beta x n_theta (models-ch2-4.md A16)
    Lambda2: np.ndarray
    A1: np.ndarray | None = None
    C: np.ndarray | None = None
    A2: np.ndarray | None = None


def available_backends() -> tuple[str, ...]:
    names = ["lagrange", "rnea"]
    try:
        from . import fast  # noqa: F401

        if fast.available():
            names.append("pinocchio")
    except ImportError:
        pass
    return tuple(names)


class Dynamics:
    """Equations of motion of one compiled model with a chosen tree kernel.

    ``motors=True`` folds the DC motors in as in eq 3.59 (rotor inertia on theta, D and Kc in f1, voltage
    input); with ``motors=False`` the input is the joint-side generalized force v of eq 3.50 and only the
    rotor inertia (when the description keeps it) stays on theta, as the split arm/motor FMUs need.
    """

    def __init__(self, model: Model | RobotDescription, backend: str = "lagrange"):
        if isinstance(model, RobotDescription):
            model = Model(model)
        self.model = model
        self.data = model.create_data()
        self.backend = backend
        self.nt, self.nb, self.nq = model.n_theta, model.n_beta, model.nq
        if backend == "lagrange":
            self._m = lambda q: lagrange.mass_matrix(model, self.data, q)
            self._f = lambda q, qd: lagrange.nonlinear_effects(model, self.data, q, qd)
            self._mf = lambda q, qd: lagrange.mass_and_nle(model, self.data, q, qd)
        elif backend == "rnea":
            from . import rnea

            self._m = lambda q: rnea.crba(model, q)
            self._f = lambda q, qd: rnea.nonlinear_effects(model, q, qd)
            self._mf = lambda q, qd: (rnea.crba(model, q), rnea.nonlinear_effects(model, q, qd))
        elif backend == "pinocchio":
            from . import fast

            kern = fast.PinocchioKernel(model)
            self._m, self._f, self._mf = kern.mass_matrix, kern.nonlinear_effects, kern.mass_and_nle
        else:
            raise ValueError(f"unknown dynamics backend {backend!r}; available: {available_backends()}")
        arm = np.zeros(self.nq)
        arm[: self.nt] = model.armature
        self._armature = arm

    # ---------------------------------------------------------------------------------- the pieces
    def mass_matrix(self, q) -> np.ndarray:
        """I*(q) including the reflected rotor inertia on theta (Lambda1 = Lambda1' + J, eq 3.58)."""
        return self._m(np.asarray(q, dtype=float)) + np.diag(self._armature)

    def nonlinear_effects(self, q, qd) -> np.ndarray:
        """[f1'; f2]: Coriolis, centrifugal, gyroscopic and gravity terms (3.33)."""
        return self._f(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))

    def passive_forces(self, q, qd, motors: bool = False) -> np.ndarray:
        """[D theta_d + Kc theta (motors folded); K beta + D_s beta_d]: springs and dissipation."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        m = self.model
        out = np.zeros(self.nq)
        if self.nb:
            out[self.nt:] = m.K @ q[self.nt:] + m.structural_damping @ qd[self.nt:]
        if motors:
            out[: self.nt] = m.Dm * qd[: self.nt] + m.Kc * q[: self.nt]
        return out

    def generalized_input(self, tau=None, voltage=None) -> np.ndarray:
        """[v; 0] from joint-side forces, or [Kt u'; 0] from armature voltages (eq 3.59)."""
        out = np.zeros(self.nq)
        if voltage is not None:
            out[: self.nt] = self.model.Kt * np.asarray(voltage, dtype=float)
        if tau is not None:
            out[: self.nt] += np.asarray(tau, dtype=float)
        return out

    # --------------------------------------------------------------------------- forward / inverse
    def forward_dynamics(self, q, qd, tau=None, voltage=None, tau_ext=None) -> np.ndarray:
        """q_dd from I* q_dd = [v; 0] + tau_ext - f - passive.

        Give ``tau`` (joint-side v, motors not folded) or ``voltage`` (motors folded in, eq 3.59).
        ``tau_ext`` is an optional generalized force on all coordinates (disturbances).
        """
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        M, f = self._mf(q, qd)
        M = M + np.diag(self._armature)
        rhs = self.generalized_input(tau, voltage) - f - self.passive_forces(q, qd, motors=voltage is not None)
        if tau_ext is not None:
            rhs += np.asarray(tau_ext, dtype=float)
        # LU through numpy: for these small matrices scipy's Cholesky wrappers cost more than the solve.
        return np.linalg.solve(M, rhs)

    def inverse_dynamics(self, q, qd, qdd, motors: bool = False) -> np.ndarray:
        """Generalized force on every coordinate producing qdd (its beta part is 0 for feasible qdd)."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        M, f = self._mf(q, qd)
        M = M + np.diag(self._armature)
        return M @ np.asarray(qdd, dtype=float) + f + self.passive_forces(q, qd, motors)

    def state_derivative(self, x, tau=None, voltage=None, tau_ext=None) -> np.ndarray:
        """x = [q; qd] -> [qd; qdd] for the integrators."""
        q, qd = x[: self.nq], x[self.nq:]
        return np.concatenate([qd, self.forward_dynamics(q, qd, tau, voltage, tau_ext)])

    # ---------------------------------------------------------------------------- blocks (4.7)
    def blocks(self, q, inverse: bool = True) -> Blocks:
        """Lambda1 (with J), Sigma, Lambda2 of 3.48/3.59 and, if asked, A1, C, A2 of eq 4.7."""
        M = self.mass_matrix(q)
        nt = self.nt
        b = Blocks(M[:nt, :nt].copy(), M[nt:, :nt].copy(), M[nt:, nt:].copy())
        if inverse:
            b.A1, b.C, b.A2 = inverse_blocks(b.Lambda1, b.Sigma, b.Lambda2)
        return b

    # ------------------------------------------------------------------------------------ energy
    def kinetic_energy(self, q, qd) -> float:
        qd = np.asarray(qd, dtype=float)
        return 0.5 * float(qd @ self.mass_matrix(q) @ qd)

    def potential_energy(self, q, motors: bool = True) -> float:
        """Gravity (2.46) + springs 1/2 beta' K beta (3.44) + motor shaft springs 1/2 Kc theta^2."""
        q = np.asarray(q, dtype=float)
        pe = lagrange.gravity_potential(self.model, self.model.create_data(), q)
        beta = q[self.nt:]
        pe += 0.5 * float(beta @ self.model.K @ beta)
        if motors:
            pe += 0.5 * float(np.sum(self.model.Kc * q[: self.nt] ** 2))
        return pe

    def energy(self, q, qd, motors: bool = True) -> float:
        return self.kinetic_energy(q, qd) + self.potential_energy(q, motors)

    def dissipation(self, qd, motors: bool = False) -> float:
        """Power dissipated by structural damping (and by motor damping when folded in)."""
        qd = np.asarray(qd, dtype=float)
        b = qd[self.nt:]
        p = float(b @ self.model.structural_damping @ b)
        if motors:
            p += float(np.sum(self.model.Dm * qd[: self.nt] ** 2))
        return p


def inverse_blocks(Lambda1, Sigma, Lambda2):
    """A1, C, A2 of eq 4.7 by the Schur complement of Lambda2.

    A1 = (Lambda1 - Sigma' Lambda2^-1 Sigma)^-1, C = -Lambda2^-1 Sigma A1,
    A2 = Lambda2^-1 + Lambda2^-1 Sigma A1 Sigma' Lambda2^-1.
    """
    if Lambda2.size == 0:
        return np.linalg.inv(Lambda1), np.zeros((0, Lambda1.shape[0])), np.zeros((0, 0))
    L2inv_S = np.linalg.solve(Lambda2, Sigma)
    A1 = np.linalg.inv(Lambda1 - Sigma.T @ L2inv_S)
    A1 = 0.5 * (A1 + A1.T)
    C = -L2inv_S @ A1
    A2 = np.linalg.inv(Lambda2) + L2inv_S @ A1 @ L2inv_S.T
    return A1, C, 0.5 * (A2 + A2.T)
