"""The motor/arm power bond split across two FMUs (design §3.4): the arm integrates a linear torque law over
each communication step (:class:`CoupledArm`), the motors advance their armature currents exactly over the
step with the inputs held (:func:`advance_currents`, eq 3.52).

Why the split does not change the physics is explained in fmus/slaves/plant.py; docs/motor-arm-coupling.md
measures it against the folded equations (eq 3.59) for communication steps of 0.1-10 ms.
"""
from __future__ import annotations

import numpy as np

from .dynamics import Dynamics, speed_gain_matrix
from .errors import IntegrationError
from .integrators import Stepper, rk4_advance
from .kinematics import forward_kinematics, tool_jacobian, tool_pose

__all__ = ["CoupledArm", "advance_currents", "INTEGRATORS"]

INTEGRATORS = ("rk4", "sdirk2")
"""The fixed-step methods the arm may integrate its step with (plant.integrators)."""


class CoupledArm:
    """The arm's equations of motion driven by the linear torque law of design §3.4.

    Over one communication step [t_k, t_k + H] the joint-side input is

        tau(theta, theta_dot) = torque_k + dtau_dthd (theta_dot - theta_dot_k)
                                         + dtau_dth (theta - theta_k) + disturbance

    (the motor FMU's torque and its derivatives at the step start; dtau_dthd per joint, or an nt x nt matrix
    when a controller hands its derivative gain over too, :func:`plant.dynamics.speed_gain_matrix`),
    integrated together with
    I*(q) q_dd + f(q, q_d) + [0; K beta] = [tau; 0] (plant.dynamics, rotor inertia J in I*) by a fixed-step
    method in equal substeps of at most ``internal_step``.

    On the Pinocchio backend with RK4 the step runs the lean path: the torque law, springs and dissipation
    folded into one affine map of the state (``Dynamics.torque_law_map``), built when the law's derivatives
    change (for L = 0 motors at a constant step: once) with only its constant term set per step, and
    ``plant.integrators.rk4_advance`` on the state kept in Pinocchio's coordinate order over the step (one
    gather in, one out, none per stage: ``PinocchioKernel.pinocchio_order_state_derivative``); the tool point
    comes from Pinocchio's forward kinematics. Both agree with the general path (``Stepper`` on
    ``Dynamics.forward_dynamics``, ``plant.kinematics``) to round-off.
    """

    def __init__(self, dyn: Dynamics, method: str, internal_step: float):
        if method not in INTEGRATORS:
            raise ValueError(f"integrator: unknown method {method!r}")
        self.dyn = dyn
        self.nt, self.nq = dyn.nt, dyn.nq
        self.method = method
        self.internal_step = float(internal_step)
        self.jacobian_fallbacks = 0  # sdirk2 steps redone with the difference Jacobian (see advance)
        self.data = dyn.model.create_data()
        self._lean = method == "rk4" and dyn.backend_name == "pinocchio"
        self._tool = None
        self._law: tuple | None = None  # (gains as bytes, constant term, state derivative) of the lean path
        if dyn.backend_name == "pinocchio":
            model = dyn.model
            kern = dyn.kernel
            self._tool = kern.tool_kinematics(model.tool_segment, model.tool_point)
            # x = [q; qd] in Pinocchio's order is x[P]; back: xp[P_inv] (None: the orders agree)
            self._P = None if kern.identity else np.concatenate([kern.perm, self.nq + kern.perm])
            self._P_inv = None if kern.identity else np.argsort(self._P)

    def rhs(self, tau0: np.ndarray, dthd: np.ndarray, dth: np.ndarray):
        nt, nq, fd = self.nt, self.nq, self.dyn.forward_dynamics

        def f(t, x):
            q, qd = x[:nq], x[nq:]
            tau = tau0 + dthd @ qd[:nt] + dth * q[:nt]
            return np.concatenate((qd, fd(q, qd, tau=tau)))
        return f

    def advance(self, t: float, x: np.ndarray, h: float, torque, dtau_dthd, dtau_dth, disturbance) -> np.ndarray:
        nt, nq = self.nt, self.nq
        dthd = speed_gain_matrix(dtau_dthd, nt)
        dth = np.asarray(dtau_dth, dtype=float)
        # tau0 collects everything constant over the step, so tau(x) = tau0 + dthd theta_dot + dth theta
        tau0 = np.asarray(torque, dtype=float) + np.asarray(disturbance, dtype=float) \
            - dthd @ x[nq:nq + nt] - dth * x[:nt]
        if self._lean:
            bp, f = self._lean_law(dthd, dth)
            bp[self._law_rows] = tau0
            P = self._P
            if P is None:
                return rk4_advance(f, t, x, h, self.internal_step)
            return rk4_advance(f, t, x[P], h, self.internal_step, components=P)[self._P_inv]
        f = self.rhs(tau0, dthd, dth)
        jac = self._jacobian(dthd, dth)
        try:
            return Stepper(f, self.method, self.internal_step, jac=jac).advance(t, x, h)
        except IntegrationError:
            if jac is None:
                raise
            # the Newton iteration with the linear-part Jacobian stopped contracting before the tolerance (1 step
            # in 12452 of twolink-flexible-ced: there the difference Jacobian differs by 1.9e4 1/s2 in a modal
            # row, the gravity and geometric terms left out, and the stiff velocity rows' round-off is near
            # the 1e-10 tolerance): this step again with the difference Jacobian (every term of the arm); the
            # result is the same to the Newton tolerance
            self.jacobian_fallbacks += 1
            return Stepper(f, self.method, self.internal_step).advance(t, x, h)

    def advance_with_integrals(self, t: float, x: np.ndarray, integrals: np.ndarray, h: float, integrand,
                               torque, dtau_dthd, dtau_dth, disturbance) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`advance` together with running integrals of ``integrand(x)`` (x = [q; qd] in our order):
        the integrals are extra components of the same integration, evaluated at every stage of every
        substep, so they have the plant's own order and the state comes out as :meth:`advance` gives it (the
        same arithmetic on its components). Returns (state, integrals) at t + h."""
        nt, nq = self.nt, self.nq
        dthd = speed_gain_matrix(dtau_dthd, nt)
        dth = np.asarray(dtau_dth, dtype=float)
        tau0 = np.asarray(torque, dtype=float) + np.asarray(disturbance, dtype=float) \
            - dthd @ x[nq:nq + nt] - dth * x[:nt]
        n2 = 2 * nq
        z = np.concatenate((x, integrals))
        if self._lean:
            bp, f = self._lean_law(dthd, dth)
            bp[self._law_rows] = tau0
            P, P_inv = self._P, self._P_inv
            if P is None:
                def F(z):
                    xs = z[:n2]
                    return np.concatenate((f(xs), integrand(xs)))
                z = rk4_advance(F, t, z, h, self.internal_step)
                return z[:n2], z[n2:]

            def F(z):
                xs = z[:n2]
                return np.concatenate((f(xs), integrand(xs[P_inv])))
            comps = np.concatenate((P, n2 + np.arange(z.size - n2)))
            z[:n2] = x[P]
            z = rk4_advance(F, t, z, h, self.internal_step, components=comps)
            return z[:n2][P_inv], z[n2:]
        g = self.rhs(tau0, dthd, dth)

        def G(t, z):
            xs = z[:n2]
            return np.concatenate((g(t, xs), integrand(xs)))
        # the difference Jacobian here: its rows of the integrand make the integrals converge with the state
        # (with zero rows they would lag the last Newton increment, ~1e-11 relative)
        z = Stepper(G, self.method, self.internal_step).advance(t, z, h)
        return z[:n2], z[n2:]

    def _jacobian(self, dthd: np.ndarray, dth: np.ndarray):
        """The iteration matrix's Jacobian for sdirk2 (None for RK4): the linear part of the state derivative,

            d/dx [qd; qdd] ~ [[0, I], [I*(q)^-1 S]],   S = d(generalized force)/d[q; qd]
                                                         = [[dth, 0, dthd, 0], [0, -K, 0, -D_s]],

        i.e. the torque law's gains (the stiff handed derivative gain among them), the springs and the
        structural damping, exactly; the configuration dependence of I* and of the Coriolis and gravity terms
        is left out. Simplified Newton only needs an approximate Jacobian (the Newton tolerance, not J, sets
        the accuracy: plant.integrators); this one costs one I*(q) and one solve per substep instead of the
        2 nq + 1 state derivatives of the difference Jacobian, and it holds the stiff terms that matter."""
        if self.method != "sdirk2":
            return None
        nt, nq, model = self.nt, self.nq, self.dyn.model
        S = np.zeros((nq, 2 * nq))
        S[:nt, :nt] = np.diag(dth)
        S[:nt, nq:nq + nt] = dthd
        S[nt:, nt:nq] = -model.K
        S[nt:, nq + nt:] = -model.structural_damping
        n = 2 * nq
        mass = self.dyn.mass_matrix

        def jac(t, x):
            J = np.zeros((n, n))
            J[:nq, nq:2 * nq] = np.eye(nq)
            J[nq:2 * nq, :2 * nq] = np.linalg.solve(mass(x[:nq]), S)
            return J
        return jac

    def _lean_law(self, dthd: np.ndarray, dth: np.ndarray):
        """(constant term, state derivative) of the lean path in Pinocchio's order for these gains of the torque
        law, rebuilt only when they change (the term is written per step, in place)."""
        key = dthd.tobytes() + dth.tobytes()
        law = self._law
        if law is None or law[0] != key:
            A, self._law_rows = self.dyn.torque_law_map(dthd, dth)
            if self._P is not None:
                A = A[:, self._P]  # columns in Pinocchio's order too
            bp = np.zeros(self.nq)
            f = self.dyn.kernel.pinocchio_order_state_derivative(np.ascontiguousarray(A), bp)
            law = self._law = (key, bp, f)
        return law[1], law[2]

    def tip(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool-point position and velocity (plant.kinematics, or Pinocchio's on that backend)."""
        if self._tool is not None:
            return self._tool(q, qd)
        model = self.dyn.model
        forward_kinematics(model, self.data, q)
        p, _ = tool_pose(model, self.data)
        JT, _ = tool_jacobian(model, self.data)
        return p, JT @ qd


def advance_currents(bank, current: np.ndarray, voltage, theta_dot, h: float) -> np.ndarray:
    """Armature currents of the L > 0 motors after h with voltage and speed held (eq 3.52 solved exactly:
    i(h) = i_ss + (i(0) - i_ss) exp(-h R / L), i_ss = (u' - K_v N theta_dot) / R)."""
    k = bank.inductive
    if k.size == 0:
        return current
    drive = bank.clip_voltage(voltage) - bank.back_emf_constant * bank.gear_ratio * np.asarray(theta_dot, float)
    i_ss = drive[k] / bank.resistance[k]
    decay = np.exp(-h * bank.resistance[k] / bank.inductance[k])
    out = np.array(current, dtype=float)
    out[k] = i_ss + (out[k] - i_ss) * decay
    return out
