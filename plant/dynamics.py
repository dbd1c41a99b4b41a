"""The compliant-arm equations of motion (report eqs 3.47-3.51, 3.59, 4.7) on top of a rigid-tree kernel.

    [Lambda1  Sigma'] [theta_dd]   [f1]            [u]
    [Sigma  Lambda2 ] [beta_dd ] + [f2 + K beta] = [0]          (3.59)

where Lambda1 = Lambda1' + J (reflected rotor inertia), f1 = f1' + D theta_d + Kc theta when the motors are
folded in (3.58), u = Kt u'. The tree part (I* and [f1'; f2]) comes from one of three kernels:

* ``"lagrange"``: the report's influence-coefficient form (:mod:`plant.lagrange`);
* ``"rnea"``: recursive Newton-Euler and composite-rigid-body (:mod:`plant.rnea`);
* ``"pinocchio"``: Pinocchio for lumped models when the ``fast`` extra is installed (:mod:`plant.fast`).

``backend="auto"`` (the default) picks ``"pinocchio"`` when the extra is installed and the model is lumped
(:func:`plant.fast.supports`), else ``"lagrange"``; :attr:`Dynamics.backend_name` tells which one it got. The
numpy paths (``lagrange`` and ``rnea``) are the oracle that the Pinocchio path is tested against, and
``lagrange`` is the default wherever the ``fast`` extra is absent or the model has assumed-mode links; code
that compares paths must name its backends explicitly.

Spring forces K beta, optional structural damping, motor damping and rotor inertia are added here, once, so
every kernel sees the same physics. Forward dynamics and the state derivative with a torque or a voltage
input (and no ``tau_ext``) take a lean path: the generalized force is one constant linear map of [u; q; qd]
formed by one product; on the Pinocchio backend it goes straight to ABA
(:meth:`plant.fast.PinocchioKernel.linear_forward_dynamics`), on ``lagrange`` I* is factored in place. The
other calls (``tau_ext``, both inputs, ``rnea``) assemble the force term by term and solve: the general
path, equal to the lean one to round-off (tests/plant/test_fast.py, test_kernels.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dposv as _dposv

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


_NDARRAY = np.ndarray
_F64 = np.dtype(np.float64)

GRAVITY_READINGS = ("plane", "joints")
"""Where gravity acts (Dynamics ``gravity_reading``): on every coordinate, or on the joints as on the rigid arm."""

COND_MAX = 1e12  # condition number above which I* (or a block of it) is treated as singular


def speed_gain_matrix(dtau_dtheta_dot, nt: int) -> np.ndarray:
    """d tau / d theta_dot of a linear torque law as the nt x nt matrix G (tau_i depends on theta_dot_j through
    G_ij): a vector is the diagonal (a motor's damping acts on its own joint), an nt x nt array or its nt*nt
    row-major ravel (the plant FMU's input) is taken as it is (a controller's coupled derivative gain,
    e.g. the CED Kv of Mishra 2022 eq 25)."""
    g = np.asarray(dtau_dtheta_dot, dtype=float)
    if g.shape == (nt,):
        return np.diag(g)
    if g.size == nt * nt:
        return g.reshape(nt, nt)
    raise ValueError(f"torque_speed_derivative: expected {nt} or {nt} x {nt} values, got shape {g.shape}")


def available_backends() -> tuple[str, ...]:
    names = ["lagrange", "rnea"]
    try:
        from . import fast  # noqa: F401

        if fast.available():
            names.append("pinocchio")
    except ImportError:
        pass
    return tuple(names)


def resolve_backend(model: Model, backend: str = "auto") -> str:
    """The kernel ``backend`` names for ``model``: ``"auto"`` is Pinocchio when installed and the model is
    lumped, else the Lagrange path; other names are returned unchanged."""
    if backend != "auto":
        return backend
    try:
        from . import fast
    except ImportError:  # pragma: no cover - plant.fast only imports numpy besides the optional pinocchio
        return "lagrange"
    return "pinocchio" if fast.available() and fast.supports(model) else "lagrange"


class Dynamics:
    """Equations of motion of one compiled model with a chosen tree kernel.

    ``motors=True`` folds the DC motors in as in eq 3.59 (rotor inertia on theta, D and Kc in f1, voltage
    input); with ``motors=False`` the input is the joint-side generalized force v of eq 3.50 and only the
    rotor inertia (when the description keeps it) stays on theta, as the split arm/motor FMUs need.

    ``backend``: ``"auto"`` (default; see the module docstring), ``"lagrange"``, ``"rnea"`` or
    ``"pinocchio"``. ``backend`` keeps the name asked for, ``backend_name`` the kernel in use.

    ``gravity_reading`` (:data:`GRAVITY_READINGS`): ``"plane"`` (default, physical) lets gravity act on every
    coordinate of the arm, the vibratory ones included; ``"joints"`` replaces the generalized gravity by that of
    the undeflected arm on the joint rows only, [g_theta(theta, 0); 0] (Mishra 2022 eq 32-33: the joint
    torques' gravity G1, G2 "are same as given in equation (1)", the rigid arm's; the flexible part is a
    disturbance, and a link "undergoing small elastic deformations" is not loaded by its own weight). It is
    the potential of the rigid arm, V(theta, 0), so energy() stays a conserved quantity. Numpy kernels only.
    """

    def __init__(self, model: Model | RobotDescription, backend: str = "auto", gravity_reading: str = "plane"):
        if isinstance(model, RobotDescription):
            model = Model(model)
        if gravity_reading not in GRAVITY_READINGS:
            raise ValueError(f"gravity_reading: unknown reading {gravity_reading!r}; available: "
                             f"{', '.join(GRAVITY_READINGS)}")
        self.gravity_reading = gravity_reading
        self.model = model
        self.data = model.create_data()
        self.backend = backend
        self.backend_name = name = resolve_backend(model, backend)
        self.nt, self.nb, self.nq = nt, nb, nq = model.n_theta, model.n_beta, model.nq
        self._fd_torque = self._fd_voltage = self._sd_torque = self._sd_voltage = None
        self._input_shape = (nt,)
        self._state_shape = (2 * nq,)
        self._coord_shape = (nq,)
        # The generalized force is linear in [u; q; qd] (eq 3.59): torque input [v; -K beta - Ds beta_d],
        # voltage input (motors folded) [Kt u' - Dm theta_d - Kc theta; -K beta - Ds beta_d]; the lean paths of
        # forward_dynamics / state_derivative form it as one product A @ [u; q; qd].
        beta = np.zeros((nb, nt + 2 * nq))
        beta[:, 2 * nt:nt + nq] = -model.K
        beta[:, nt + nq + nt:] = -model.structural_damping
        A_torque = np.zeros((nq, nt + 2 * nq))
        A_torque[:nt, :nt] = np.eye(nt)
        A_torque[nt:] = beta
        A_voltage = A_torque.copy()
        A_voltage[:nt, :nt] = np.diag(model.Kt)
        A_voltage[:nt, nt:2 * nt] = -np.diag(model.Kc)
        A_voltage[:nt, nt + nq:nt + nq + nt] = -np.diag(model.Dm)
        self._zero_input = np.zeros(nt)
        arm = np.zeros(nq)
        arm[:nt] = model.armature
        self._armature = arm
        self._armature_diag = np.diag(arm)
        if name == "lagrange":
            self._m = lambda q: lagrange.mass_matrix(model, self.data, q)
            self._f = lambda q, qd: lagrange.nonlinear_effects(model, self.data, q, qd)
            self._mf = lambda q, qd: lagrange.mass_and_nle(model, self.data, q, qd)
            self._joint_gravity_only()
            self._fd_torque, self._sd_torque = self._numpy_linear(A_torque)
            self._fd_voltage, self._sd_voltage = self._numpy_linear(A_voltage)
        elif name == "rnea":
            from . import rnea

            self._m = lambda q: rnea.crba(model, q)
            self._f = lambda q, qd: rnea.nonlinear_effects(model, q, qd)
            if hasattr(rnea, "mass_and_nle"):  # one set of joint transforms for both
                self._mf = lambda q, qd: rnea.mass_and_nle(model, q, qd)
            else:  # pragma: no cover - older plant.rnea
                self._mf = lambda q, qd: (rnea.crba(model, q), rnea.nonlinear_effects(model, q, qd))
            self._joint_gravity_only()
        elif name == "pinocchio":
            from . import fast

            if gravity_reading != "plane":
                raise ValueError(f"gravity_reading {gravity_reading!r} needs a numpy backend (lagrange or rnea), "
                                 f"not pinocchio")
            kern = fast.PinocchioKernel(model)
            self._m, self._f, self._mf = kern.mass_matrix, kern.nonlinear_effects, kern.mass_and_nle
            # ABA takes the generalized force A @ [u; q; qd] directly
            self._fd_torque = kern.linear_forward_dynamics(A_torque)
            self._fd_voltage = kern.linear_forward_dynamics(A_voltage)
            self._sd_torque = kern.linear_state_derivative(A_torque)
            self._sd_voltage = kern.linear_state_derivative(A_voltage)
            self._A_torque_state = A_torque[:, nt:].copy()  # the state columns: force = [u; 0] + this @ x
            # torque_law_derivative's template: the state columns with their rows in Pinocchio's order, and
            # where the per-joint gains of a linear torque law land in it
            self._Ap_torque_state = np.ascontiguousarray(self._A_torque_state[kern.perm])
            self._law_rows = np.asarray(kern.pos[:nt], dtype=int)
            self._law_theta, self._law_theta_dot = np.arange(nt), nq + np.arange(nt)
            self.kernel = kern
        else:
            raise ValueError(f"unknown dynamics backend {backend!r}; available: {available_backends()} or 'auto'")
        # Kernels whose I* and f are fresh arrays the facade may change in place (plant.rnea may cache).
        self._fresh = name in ("lagrange", "pinocchio")
        self._has_structural_damping = bool(np.any(model.structural_damping))
        self._pe_data = None  # work data of potential_energy (kept apart from the kernel's)

    def _joint_gravity_only(self) -> None:
        """Under ``gravity_reading = "joints"``: f and (I*, f) of the kernel with the generalized gravity g(q)
        replaced by [g_theta(theta, 0); 0] (two more gravity evaluations per call: q and the undeflected arm)."""
        if self.gravity_reading == "plane":
            return
        nt, nq = self.model.n_theta, self.model.nq
        f, mf = self._f, self._mf
        still = np.zeros(nq)

        def correction(q):
            rigid = np.concatenate([q[:nt], np.zeros(nq - nt)])
            c = -f(q, still)
            c[:nt] += f(rigid, still)[:nt]
            return c

        self._f = lambda q, qd: f(q, qd) + correction(q)

        def mf_joints(q, qd):
            M, fq = mf(q, qd)
            return M, fq + correction(q)
        self._mf = mf_joints

    def _numpy_linear(self, A: np.ndarray):
        """(fd(q, qd, u), sd(x, u)) for the generalized force A @ [u; q; qd] on a numpy kernel whose I* and f
        are fresh arrays: one work vector, one product for the force, I* with the rotor inertia added in place
        and Cholesky in place (dposv; the general path's LU fallback when I* is not numerically positive
        definite). The same equations as the general path of forward_dynamics, its force sums in another
        order."""
        m_in, nq = A.shape[1] - 2 * self.nq, self.nq
        A = np.ascontiguousarray(A)
        z = np.empty(m_in + 2 * nq)
        i_q = m_in + nq
        mf, arm, dot, posv, empty = self._mf, self._armature_diag, np.dot, _dposv, np.empty

        def fd(q, qd, u):
            z[:m_in] = u
            z[m_in:i_q] = q
            z[i_q:] = qd
            M, f = mf(q, qd)
            rhs = dot(A, z)
            rhs -= f
            M += arm  # rotor inertia on theta (eq 3.58)
            # M.T: the same symmetric matrix in Fortran order, so LAPACK factors it in place without a copy
            _, x, info = posv(M.T, rhs, lower=0, overwrite_a=1, overwrite_b=1)
            if info == 0:
                return x
            # not numerically positive definite: LU on a fresh I* (dposv overwrote it), raising when singular
            M, f = mf(q, qd)
            return np.linalg.solve(M + arm, dot(A, z) - f)

        def sd(x, u):
            out = empty(2 * nq)
            out[:nq] = x[nq:]
            out[nq:] = fd(x[:nq], x[nq:], u)
            return out
        return fd, sd

    def _with_armature(self, M: np.ndarray) -> np.ndarray:
        if self._fresh:
            M += self._armature_diag
            return M
        return M + self._armature_diag

    # ---------------------------------------------------------------------------------- the pieces
    def mass_matrix(self, q) -> np.ndarray:
        """I*(q) including the reflected rotor inertia on theta (Lambda1 = Lambda1' + J, eq 3.58)."""
        return self._with_armature(self._m(np.asarray(q, dtype=float)))

    def nonlinear_effects(self, q, qd) -> np.ndarray:
        """[f1'; f2]: Coriolis, centrifugal, gyroscopic and gravity terms (3.33)."""
        return self._f(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))

    def mass_and_nonlinear_effects(self, q, qd) -> tuple[np.ndarray, np.ndarray]:
        """I*(q) (with rotor inertia) and [f1'; f2] from one kinematics pass: what model-based controllers need."""
        M, f = self._mf(np.asarray(q, dtype=float), np.asarray(qd, dtype=float))
        return M + self._armature_diag, f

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
    def _lean_input(self, tau, voltage) -> np.ndarray:
        """The input of the lean paths (one of tau, voltage, or zero) as a float64 vector of n_theta entries
        (scalars broadcast); float64 vectors of the right length pass through untouched."""
        u = (self._zero_input if tau is None else tau) if voltage is None else voltage
        if not (type(u) is _NDARRAY and u.dtype is _F64 and u.shape == self._input_shape):
            u = np.asarray(u, dtype=float)
            if u.shape != (self.nt,):
                u = np.broadcast_to(u, (self.nt,))
        return u

    def forward_dynamics(self, q, qd, tau=None, voltage=None, tau_ext=None) -> np.ndarray:
        """q_dd from I* q_dd = [v; 0] + tau_ext - f - passive.

        Give ``tau`` (joint-side v, motors not folded) or ``voltage`` (motors folded in, eq 3.59).
        ``tau_ext`` is an optional generalized force on all coordinates (disturbances).
        """
        fd = self._fd_torque
        if fd is not None and tau_ext is None and (tau is None or voltage is None):
            if voltage is not None:
                fd = self._fd_voltage
            u = self._lean_input(tau, voltage)
            if not (type(q) is _NDARRAY and q.dtype is _F64):
                q = np.asarray(q, dtype=float)
            if not (type(qd) is _NDARRAY and qd.dtype is _F64):
                qd = np.asarray(qd, dtype=float)
            if q.shape != self._coord_shape or qd.shape != self._coord_shape:
                raise ValueError(f"q and qd must have shape ({self.nq},), got {q.shape} and {qd.shape}")
            return fd(q, qd, u)
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        M, f = self._mf(q, qd)
        if not self._fresh:
            f = f.copy()
        M = self._with_armature(M)
        rhs = np.negative(f, out=f)
        nt = self.nt
        m = self.model
        if tau is not None:
            rhs[:nt] += np.asarray(tau, dtype=float)
        if voltage is not None:
            rhs[:nt] += m.Kt * np.asarray(voltage, dtype=float)
            rhs[:nt] -= m.Dm * qd[:nt] + m.Kc * q[:nt]
        if self.nb:
            rhs[nt:] -= m.K @ q[nt:]
            if self._has_structural_damping:
                rhs[nt:] -= m.structural_damping @ qd[nt:]
        if tau_ext is not None:
            rhs += np.asarray(tau_ext, dtype=float)
        if not M.flags.c_contiguous:
            M = np.ascontiguousarray(M)
        # Cholesky in place (M.T is the same symmetric matrix in Fortran order, so LAPACK needs no copy);
        # an I* that is not numerically positive definite falls back to LU, which raises when singular.
        _, x, info = _dposv(M.T, rhs, lower=0, overwrite_a=1, overwrite_b=1)
        if info == 0:
            return x
        M, f = self._mf(q, qd)
        return np.linalg.solve(M + self._armature_diag, self.generalized_input(tau, voltage) - f
                               - self.passive_forces(q, qd, motors=voltage is not None)
                               + (0.0 if tau_ext is None else np.asarray(tau_ext, dtype=float)))

    def torque_law_derivative(self, tau0, dtau_dtheta_dot, dtau_dtheta):
        """``f(x) -> [qd; qdd]`` (x = [q; qd]) for the joint-side input tau = tau0 + dtau_dtheta_dot theta_dot
        + dtau_dtheta theta (per-joint vectors, constant while f is used; motors not folded), or None when
        the kernel has no lean path (numpy backends: use :meth:`state_derivative` with that tau).

        On the Pinocchio backend the input, springs and dissipation are one affine map of the state, so a
        call is a gather, a small matmul and ABA (:meth:`plant.fast.PinocchioKernel.affine_state_derivative`);
        equal to ``state_derivative(x, tau=tau(x))`` up to round-off.
        """
        law = self.torque_law_map(dtau_dtheta_dot, dtau_dtheta)
        if law is None:
            return None
        A, rows = law
        b = np.zeros(self.nq)
        b[rows] = tau0
        return self.kernel.pinocchio_rows_affine_state_derivative(A, b)

    def torque_law_map(self, dtau_dtheta_dot, dtau_dtheta):
        """``(A, rows)`` of :meth:`torque_law_derivative`'s affine map on the Pinocchio backend: the generalized
        force is A @ x + b with A (nq x 2 nq) in Pinocchio's row order and our column order, and b zero but
        for tau0 on ``rows``; None on the numpy backends. What depends on the law's gains alone, for a caller
        that keeps it while they do not change."""
        if self._fd_torque is None:
            return None
        # the affine map with its rows in Pinocchio's order straight from a template: the same entries as
        # A = A_state + the gains on the theta columns and b = [tau0; 0], permuted
        A = self._Ap_torque_state.copy()
        rows = self._law_rows
        A[rows, self._law_theta] += np.asarray(dtau_dtheta, dtype=float)
        # d tau / d theta_dot: per joint (the motors' damping) or a full matrix (a controller's derivative gain)
        A[np.ix_(rows, self._law_theta_dot)] += speed_gain_matrix(dtau_dtheta_dot, self.nt)
        return A, rows

    def inverse_dynamics(self, q, qd, qdd, motors: bool = False) -> np.ndarray:
        """Generalized force on every coordinate producing qdd (its beta part is 0 for feasible qdd)."""
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        M, f = self._mf(q, qd)
        M = self._with_armature(M)
        return M @ np.asarray(qdd, dtype=float) + f + self.passive_forces(q, qd, motors)

    def state_derivative(self, x, tau=None, voltage=None, tau_ext=None) -> np.ndarray:
        """x = [q; qd] -> [qd; qdd] for the integrators."""
        sd = self._sd_torque
        if sd is not None and tau_ext is None and (tau is None or voltage is None) and type(x) is _NDARRAY \
                and x.dtype is _F64 and x.shape == self._state_shape:
            # the lean path of forward_dynamics, with [qd; qdd] assembled by the kernel
            if voltage is not None:
                sd = self._sd_voltage
            return sd(x, self._lean_input(tau, voltage))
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
        if self._pe_data is None:
            self._pe_data = self.model.create_data()
        beta = q[self.nt:]
        # gravity_reading "joints": the rigid arm's potential (its joint rows are the gravity applied)
        q_gravity = q if self.gravity_reading == "plane" else np.concatenate([q[:self.nt], np.zeros_like(beta)])
        pe = lagrange.gravity_potential(self.model, self._pe_data, q_gravity)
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


def _require_regular(name: str, X: np.ndarray, cond_max: float, hint: str) -> None:
    c = np.linalg.cond(X) if X.size else 0.0
    if not c < cond_max:  # also catches inf / nan
        raise np.linalg.LinAlgError(
            f"I* singular at this configuration: {name} has condition number {c:.3g} (>= {cond_max:.0e}); "
            f"{hint}; the inverse blocks A1, C, A2 of eq 4.7 are undefined")


def inverse_blocks(Lambda1, Sigma, Lambda2, cond_max: float = COND_MAX):
    """A1, C, A2 of eq 4.7 by the Schur complement of Lambda2.

    A1 = (Lambda1 - Sigma' Lambda2^-1 Sigma)^-1, C = -Lambda2^-1 Sigma A1,
    A2 = Lambda2^-1 + Lambda2^-1 Sigma A1 Sigma' Lambda2^-1.

    Raises ``numpy.linalg.LinAlgError`` when I* is singular at this configuration (Lambda2 or the Schur
    complement with a condition number of ``cond_max`` or more) rather than returning round-off inverses.
    """
    if Lambda2.size == 0:
        _require_regular("Lambda1", Lambda1, cond_max,
                         "some joint moves no inertia (a massless link without rotor inertia)")
        return np.linalg.inv(Lambda1), np.zeros((0, Lambda1.shape[0])), np.zeros((0, 0))
    _require_regular("Lambda2", Lambda2, cond_max,
                     "some vibratory coordinate moves no mass (a massless pseudo-joint at this pose)")
    L2inv_S = np.linalg.solve(Lambda2, Sigma)
    schur = Lambda1 - Sigma.T @ L2inv_S
    _require_regular("the Schur complement Lambda1 - Sigma' Lambda2^-1 Sigma", schur, cond_max,
                     "the joint accelerations are not determined by the torques (e.g. joint springs or massless "
                     "links without rotor inertia, or a pose where the tree loses rank)")
    A1 = np.linalg.inv(schur)
    A1 = 0.5 * (A1 + A1.T)
    C = -L2inv_S @ A1
    A2 = np.linalg.inv(Lambda2) + L2inv_S @ A1 @ L2inv_S.T
    return A1, C, 0.5 * (A2 + A2.T)
