"""Optional accelerated rigid-body kernel: Pinocchio for lumped models (design §3.2, extra ``fast``).

With pseudo-joints the compliant arm is kinematically a rigid serial chain (report §3.2, L1061-1063;
controllers-ch5.md line 35), so any rigid-body library gives the same tree terms. This module turns a compiled
:class:`plant.model.Model` of a *lumped* arm into a ``pinocchio.Model`` and exposes the kernels the
:class:`plant.dynamics.Dynamics` facade needs:

* :meth:`PinocchioKernel.mass_matrix`: I*(q) of the tree by CRBA (no rotor inertia);
* :meth:`PinocchioKernel.nonlinear_effects`: [f1'; f2] = c(q, qd) + g(q) (RNEA with qdd = 0);
* :meth:`PinocchioKernel.forward_dynamics`: ABA with the reflected rotor inertia as Pinocchio's armature,
  for a full generalized force (springs, input and dissipation already in it).

Springs, damping and motors stay in :mod:`plant.dynamics`, as for the numpy kernels. Assumed-mode links
(``points`` segments) and screws with pitch have no Pinocchio joint and always use the numpy paths;
:func:`supports` says which models qualify.

Mapping of our segments to Pinocchio joints. A segment frame moves by F_s = F_parent A0 exp(q [w; u]) with
A0 = (R0, p0). For a revolute with unit w and u = o x w (axis through o) and a rotation Ra taking the joint
axis of an aligned Pinocchio joint (x, y or z) onto w,

    exp(q [w; u]) = T(o) Ra Rot_axis(q) Ra' T(-o),

so with a constant offset C_s = Ra' T(-o) between the Pinocchio joint frame J_s and our frame (F_s = J_s C_s),
the joint placement is C_parent A0 T(o) Ra, the bodies of the segment are C_s . (m, c, I_c), and every joint
is an aligned RX/RY/RZ or PX/PY/PZ (Pinocchio's fastest joints). Prismatic: the same with o = 0.

Coordinate order: ours is q = [theta; beta] (joint springs, then link springs), Pinocchio's is tree order
(segment order). ``perm`` maps Pinocchio indices to ours (q_pin = q[perm]) and ``pos`` the reverse
(M = M_pin[pos][:, pos]); both are skipped when the permutation is the identity.
"""
from __future__ import annotations


import numpy as np

from .model import Model

try:  # the optional extra; everything here degrades to available() == False without it
    import pinocchio as _pin
except ImportError:  # pragma: no cover - exercised only where pin is absent
    _pin = None

_UNIT_TOL = 1e-9  # how close |w| (|u| for prismatic) must be to 1 and w.u to 0


def available() -> bool:
    """True when Pinocchio (PyPI ``pin``) is importable."""
    return _pin is not None


def unsupported_reason(model: Model) -> str | None:
    """Why ``model`` cannot run on Pinocchio, or None when it can (lumped models only)."""
    for s, seg in enumerate(model.segments):
        where = f"segment {s} ({seg.label})"
        if seg.kind != "screw":
            return f"{where} is an assumed-mode link ({seg.kind!r} segment): assumed modes use the numpy paths"
        if len(seg.coords) != 1:
            return f"{where} carries {len(seg.coords)} coordinates"
        w, u = np.asarray(seg.w, dtype=float), np.asarray(seg.u, dtype=float)
        nw, nu = float(np.linalg.norm(w)), float(np.linalg.norm(u))
        if nw == 0.0:
            if abs(nu - 1.0) > _UNIT_TOL:
                return f"{where} is prismatic with a non-unit axis (|u| = {nu:.6g})"
        else:
            if abs(nw - 1.0) > _UNIT_TOL:
                return f"{where} is revolute with a non-unit axis (|w| = {nw:.6g})"
            if abs(float(w @ u)) > _UNIT_TOL * max(1.0, nu):
                return f"{where} is a coupled screw (w.u = {float(w @ u):.3g} != 0: rotation with pitch)"
    return None


def supports(model: Model) -> bool:
    """True for lumped models: every segment a pure revolute (u = o x w) or pure prismatic screw."""
    return unsupported_reason(model) is None


# ------------------------------------------------------------------------------------------- building
_E = np.eye(3)


def _rotation_onto(axis: np.ndarray) -> tuple[np.ndarray, str]:
    """(Ra, aligned axis letter) with Ra e_letter = axis; Ra = I when axis is a positive unit axis."""
    for k, letter in enumerate("XYZ"):
        if np.allclose(axis, _E[k], rtol=0.0, atol=1e-15):
            return np.eye(3), letter
    z = _E[2]
    c = float(axis @ z)
    k = np.cross(z, axis)
    s = float(np.linalg.norm(k))
    if s < 1e-12:  # axis = -z: half turn about x
        return np.diag([1.0, -1.0, -1.0]), "Z"
    k = k / s
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    Ra = np.eye(3) + s * K + (1.0 - c) * (K @ K)
    return Ra, "Z"


def build_pinocchio_model(model: Model, armature: bool = False):
    """A ``pinocchio.Model`` of the lumped tree; returns (pin_model, perm, offsets).

    ``perm[k]`` is our coordinate of Pinocchio's k-th; ``offsets[s]`` is C_s (SE3) with F_s = J_s C_s.
    ``armature=True`` puts ``model.armature`` (reflected rotor inertia) on the theta joints.
    """
    if _pin is None:
        raise ImportError("pinocchio (PyPI 'pin', extra 'fast') is not installed")
    reason = unsupported_reason(model)
    if reason is not None:
        raise ValueError(f"model {model.name!r} cannot use the Pinocchio backend: {reason}")

    pm = _pin.Model()
    pm.name = str(model.name)
    offsets: list = []
    joint_ids: list[int] = []
    perm = np.empty(model.nq, dtype=int)
    for s, seg in enumerate(model.segments):
        w, u = np.asarray(seg.w, dtype=float), np.asarray(seg.u, dtype=float)
        if np.linalg.norm(w) == 0.0:
            axis, o, kind = u / np.linalg.norm(u), np.zeros(3), "P"
        else:
            axis = w / np.linalg.norm(w)
            o, kind = np.cross(axis, u), "R"  # the point of the axis nearest the placed-frame origin
        Ra, letter = _rotation_onto(axis)
        C_parent = _pin.SE3.Identity() if seg.parent < 0 else offsets[seg.parent]
        parent_id = 0 if seg.parent < 0 else joint_ids[seg.parent]
        A0 = _pin.SE3(np.asarray(seg.R0, dtype=float), np.asarray(seg.p0, dtype=float))
        placement = C_parent * A0 * _pin.SE3(Ra, o)  # C_parent A0 T(o) Ra
        joint = getattr(_pin, f"JointModel{kind}{letter}")()
        jid = pm.addJoint(parent_id, joint, placement, f"{seg.label}".replace(" ", "_") + f"_{s}")
        joint_ids.append(jid)
        offsets.append(_pin.SE3(Ra.T, -Ra.T @ o))  # C_s = Ra' T(-o)
        perm[pm.idx_qs[jid]] = seg.coords[0]

    for body in model.bodies:  # several bodies on one segment add up on its joint
        I = _pin.Inertia(float(body.mass), np.asarray(body.com, dtype=float), np.asarray(body.inertia, dtype=float))
        pm.appendBodyToJoint(joint_ids[body.segment], I, offsets[body.segment])

    pm.gravity = _pin.Motion(np.asarray(model.gravity, dtype=float), np.zeros(3))
    if armature:
        arm = np.zeros(model.nq)
        arm[: model.n_theta] = model.armature
        pm.armature = arm[perm]
    return pm, perm, offsets


class PinocchioKernel:
    """Tree kernels of a lumped model on Pinocchio, in our coordinate order (theta first, then beta).

    ``mass_matrix`` / ``nonlinear_effects`` / ``mass_and_nle`` are the tree terms only (no armature, no
    springs), as :class:`plant.dynamics.Dynamics` expects of every kernel. ``forward_dynamics`` is ABA with
    the reflected rotor inertia as armature (what the facade would compute with the same generalized force).
    Returned arrays are fresh (not views of Pinocchio's Data).
    """

    def __init__(self, model: Model):
        self.model = model
        self.nq = model.nq
        self.pin_model, perm, self.offsets = build_pinocchio_model(model, armature=False)
        self.pin_data = self.pin_model.createData()
        self.perm = perm  # q_pin = q[perm]
        self.pos = np.argsort(perm)  # ours = pin[pos]
        self.identity = bool(np.array_equal(perm, np.arange(model.nq)))
        self._ix = np.ix_(self.pos, self.pos)
        # gathers of x = [q; qd] into Pinocchio's order and of a result back (identity too: a gather copies,
        # so the closures below return fresh arrays either way)
        self._gather_q = np.arange(model.nq) if self.identity else perm
        self._gather_v = model.nq + self._gather_q
        self._scatter = np.argsort(self._gather_q)
        self.pin_model_armature = _pin.Model(self.pin_model)  # ABA sees the rotor inertia as armature
        self._set_armature(np.asarray(model.armature, dtype=float))
        self.pin_data_armature = self.pin_model_armature.createData()
        # module attributes bound once: one lookup less per call
        self._crba, self._nle, self._aba = _pin.crba, _pin.nonLinearEffects, _pin.aba

    def _set_armature(self, armature: np.ndarray) -> None:
        nt, nq = self.model.n_theta, self.model.nq
        arm = np.zeros(nq)
        if armature.shape == (nt,):
            arm[:nt] = armature
        elif armature.shape == (nq,):
            arm[:] = armature
        else:
            raise ValueError(f"armature must have {nt} (theta) or {nq} entries, got shape {armature.shape}")
        self.armature = arm  # our order
        self.pin_model_armature.armature = arm[self.perm]

    # ------------------------------------------------------------------------------------ kernels
    def to_pinocchio(self, x: np.ndarray) -> np.ndarray:
        """A coordinate-indexed vector in Pinocchio's order (q, qd, tau)."""
        x = np.asarray(x, dtype=float)
        return x if self.identity else x[self.perm]

    def from_pinocchio(self, x: np.ndarray) -> np.ndarray:
        return x.copy() if self.identity else x[self.pos]

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """I*(q) of the tree (CRBA; Pinocchio's Python binding returns it symmetrised)."""
        if self.identity:
            return self._crba(self.pin_model, self.pin_data, q).copy()
        return self._crba(self.pin_model, self.pin_data, q[self.perm])[self._ix]

    def nonlinear_effects(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """c(q, qd) + g(q), the tree part of [f1'; f2]."""
        if self.identity:
            return self._nle(self.pin_model, self.pin_data, q, qd).copy()
        return self._nle(self.pin_model, self.pin_data, q[self.perm], qd[self.perm])[self.pos]

    def mass_and_nle(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        m, d = self.pin_model, self.pin_data
        if self.identity:
            return self._crba(m, d, q).copy(), self._nle(m, d, q, qd).copy()
        qp, vp = q[self.perm], qd[self.perm]
        return self._crba(m, d, qp)[self._ix], self._nle(m, d, qp, vp)[self.pos]

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau_full: np.ndarray,
                         armature: np.ndarray | None = None) -> np.ndarray:
        """qdd from (I* + diag(armature)) qdd = tau_full - c - g by ABA.

        ``tau_full`` is the whole generalized force on every coordinate (input minus springs and
        dissipation). ``armature`` (n_theta or nq entries) replaces the rotor inertia when given; by
        default it is ``model.armature``, set once at construction.
        """
        if armature is not None:
            self._set_armature(np.asarray(armature, dtype=float))
        m, d = self.pin_model_armature, self.pin_data_armature
        if self.identity:
            return self._aba(m, d, q, qd, tau_full).copy()
        p = self.perm
        return self._aba(m, d, q[p], qd[p], tau_full[p])[self.pos]

    def _aba_result_is_fresh(self) -> bool:
        """Whether ``pinocchio.aba`` returns a new array (not a view of its Data) in this Pinocchio build."""
        m, d = self.pin_model_armature, self.pin_data_armature
        z = np.zeros(self.nq)
        first = self._aba(m, d, z, z, z)
        before = first.copy()
        self._aba(m, d, z, z, np.ones(self.nq))
        return bool(np.array_equal(first, before))

    def _linear_map(self, A: np.ndarray) -> tuple[np.ndarray, int]:
        """(A with its rows in Pinocchio's order, C-contiguous; input width m) for a map of width m + 2 nq."""
        A = np.asarray(A, dtype=float)
        nq = self.nq
        if A.ndim != 2 or A.shape[0] != nq or A.shape[1] < 2 * nq:
            raise ValueError(f"A must be {nq} x (m + {2 * nq}), got shape {A.shape}")
        return np.ascontiguousarray(A if self.identity else A[self.perm]), A.shape[1] - 2 * nq

    # The closures below are the hot path of the plant (one call per integrator stage). At nq = 9 raw ABA from
    # Python costs ~4 us, nearly all of it the binding; so what they add is counted in numpy calls (~0.2-1 us
    # each): gathers into Pinocchio's order (fresh, aligned arrays: a misaligned view costs the binding a
    # copy), the generalized force as one np.dot on a filled work vector (cheaper than np.concatenate and
    # ``@``), ABA, one gather back. Not reentrant: one work vector and one Pinocchio Data per kernel.
    def linear_forward_dynamics(self, A: np.ndarray):
        """A closure ``fd(q, qd, u) -> qdd`` for a generalized force linear in (u, q, qd).

        Solves (I* + diag(armature)) qdd = A @ [u; q; qd] - c - g by ABA, where ``A`` (nq x (m + 2 nq), rows
        and q/qd columns in our coordinate order) is the facade's constant map: input selection or gain,
        -K on beta, structural and motor damping, shaft stiffness. The lean path of
        ``Dynamics.forward_dynamics`` on this backend (arguments must already be float64 arrays of the right
        lengths).
        """
        Ap, m = self._linear_map(A)
        nq = self.nq
        z = np.empty(m + 2 * nq)
        aba, dot = self._aba, np.dot
        pm, pd = self.pin_model_armature, self.pin_data_armature
        i_q = m + nq
        if self.identity:
            copy = not self._aba_result_is_fresh()

            def fd(q, qd, u):
                z[:m] = u
                z[m:i_q] = q
                z[i_q:] = qd
                a = aba(pm, pd, q, qd, dot(Ap, z))
                return a.copy() if copy else a
        else:
            perm, pos = self.perm, self.pos

            def fd(q, qd, u):
                z[:m] = u
                z[m:i_q] = q
                z[i_q:] = qd
                return aba(pm, pd, q[perm], qd[perm], dot(Ap, z))[pos]
        return fd

    def linear_state_derivative(self, A: np.ndarray):
        """A closure ``f(x, u) -> [qd; qdd]`` (x = [q; qd], our order) for the generalized force A @ [u; x]
        of :meth:`linear_forward_dynamics`: what an integrator of the arm with a held input calls (the same
        numbers as ``[qd; fd(q, qd, u)]``)."""
        Ap, m = self._linear_map(A)
        nq = self.nq
        z = np.empty(m + 2 * nq)
        aba, dot, empty = self._aba, np.dot, np.empty
        pm, pd = self.pin_model_armature, self.pin_data_armature
        perm, perm_v, pos = self._gather_q, self._gather_v, self._scatter
        n2 = 2 * nq

        def f(x, u):
            z[:m] = u
            z[m:] = x
            out = empty(n2)
            out[:nq] = x[nq:]
            out[nq:] = aba(pm, pd, x[perm], x[perm_v], dot(Ap, z))[pos]
            return out
        return f

    def affine_state_derivative(self, A: np.ndarray, b: np.ndarray):
        """A closure ``f(x) -> [qd; qdd]`` for x = [q; qd] (our order) under a generalized force A @ x + b.

        ``A`` (nq x 2 nq) and ``b`` (nq) are in our coordinate order and constant over the closure's life
        (an integrator step with a linear torque law: the input, springs and dissipation folded into one
        affine map). A call is two gathers of x into Pinocchio's order, one small product and sum, ABA and
        one gather back: the state derivative without the facade's argument handling, for the plant's
        fixed-step integrator.
        """
        A = np.asarray(A, dtype=float)
        b = np.asarray(b, dtype=float)
        nq = self.nq
        if A.shape != (nq, 2 * nq) or b.shape != (nq,):
            raise ValueError(f"A must be {nq} x {2 * nq} and b of length {nq}, got {A.shape} and {b.shape}")
        if self.identity:
            return self.pinocchio_rows_affine_state_derivative(np.ascontiguousarray(A), b.copy())
        return self.pinocchio_rows_affine_state_derivative(np.ascontiguousarray(A[self.perm]), b[self.perm])

    def pinocchio_rows_affine_state_derivative(self, Ap: np.ndarray, bp: np.ndarray):
        """:meth:`affine_state_derivative` from the map with its rows already in Pinocchio's order: ``Ap``
        (nq x 2 nq, C-contiguous, columns in our order) and ``bp`` (nq); used as given (not copied), for
        callers that build them from a template."""
        nq = self.nq
        aba, dot, empty = self._aba, np.dot, np.empty
        pm, pd = self.pin_model_armature, self.pin_data_armature
        perm, perm_v, pos = self._gather_q, self._gather_v, self._scatter
        n2 = 2 * nq

        def f(x):
            tau = dot(Ap, x)
            tau += bp
            out = empty(n2)
            out[:nq] = x[nq:]
            out[nq:] = aba(pm, pd, x[perm], x[perm_v], tau)[pos]
            return out
        return f

    def pinocchio_order_state_derivative(self, App: np.ndarray, bp: np.ndarray):
        """``f(xp) -> [qd; qdd]`` with x, the result, ``App`` (nq x 2 nq) and ``bp`` in Pinocchio's order (rows
        and columns): the state derivative under the generalized force App @ xp + bp with no gather at all,
        for an integrator that keeps its state in that order over a step (plant.coupling). ``bp`` is read at
        every call (a caller may change it in place between steps); the numbers are those of
        :meth:`pinocchio_rows_affine_state_derivative` on the state in our order, up to the order of the sum
        in App @ xp."""
        nq = self.nq
        aba, dot, empty = self._aba, np.dot, np.empty
        pm, pd = self.pin_model_armature, self.pin_data_armature
        n2 = 2 * nq

        def f(x):
            tau = dot(App, x)
            tau += bp
            out = empty(n2)
            out[:nq] = x[nq:]
            out[nq:] = aba(pm, pd, x[:nq], x[nq:], tau)
            return out
        return f

    def tool_kinematics(self, segment: int, point) -> "callable":
        """A closure ``(q, qd) -> (p, v)``: world position and velocity of a point fixed in our frame of
        ``segment`` (the tool point), by Pinocchio's forward kinematics on a copy of the model with that
        point as an operational frame (what :func:`plant.kinematics.tip_position` / ``tip_velocity``
        compute with the numpy paths, to round-off)."""
        pin = _pin
        km = pin.Model(self.pin_model)
        jid = segment + 1  # joints are added in segment order (build_pinocchio_model)
        local = self.offsets[segment].act(np.asarray(point, dtype=float))  # our frame -> the joint's frame
        fid = km.addFrame(pin.Frame("flexarm_tool", jid, pin.SE3(np.eye(3), local), pin.FrameType.OP_FRAME))
        kd = km.createData()
        fk, place, vel, frame = pin.forwardKinematics, pin.updateFramePlacement, pin.getFrameVelocity, \
            pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        if self.identity:
            def tool(q, qd):
                fk(km, kd, q, qd)
                return place(km, kd, fid).translation.copy(), vel(km, kd, fid, frame).linear.copy()
        else:
            perm = self.perm

            def tool(q, qd):
                fk(km, kd, q[perm], qd[perm])
                return place(km, kd, fid).translation.copy(), vel(km, kd, fid, frame).linear.copy()
        return tool

    def __repr__(self) -> str:
        return (f"PinocchioKernel({self.model.name!r}, joints={self.pin_model.njoints - 1}, "
                f"permuted={not self.identity})")
