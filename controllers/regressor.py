"""The payload regressor of report §6.1: the arm's dynamics are linear in the payload's 10 inertial parameters.

Source: Tesar, Tosunoglu & Lin (1990), seed ``002_28ef8c0aea08b32c.txt``; restated in
``docs/reference/adaptive-ch6.md`` §1 (line numbers below refer to the seed).

Parameters (eq 6.14, L3541-L3560; adaptive-ch6.md §1.1)::

    a = [m, m r_x, m r_y, m r_z, I_pxx, I_pxy, I_pxz, I_pyy, I_pyz, I_pzz]

with r the centre of mass seen from the gripper point p and I_p the inertia *tensor* about p
(I_p = I_c + m((r.r) I - r r'), so I_pxy = I_xy - m r_x r_y), all in payload axes. Here p is the distal
end of the last link (its ``tip``) and the payload axes are the last segment's axes: exactly where
:class:`plant.model.Model` attaches ``RobotDescription.payload`` (adaptive-ch6.md §9 C4).

Two independent forms of the generalized force Q = Y(q, qd, qdd) a that the payload adds to every
coordinate (actual joints and pseudo-joints alike, L3594-L3595):

* **Newton-Euler** (§6.1.1, eqs 6.3-6.19, L3456-L3595): the body wrench at p, in payload axes, is
  R''(P_dd + g_hat, w, w_d) a (eq 6.13, with the operators [w.] of 6.10 and [A x] of 6.11) and is
  projected on the coordinates by [TG_p' RG'] blockdiag(T, T) (eqs 6.15-6.19; the compact form of
  adaptive-ch6.md §1.2 [DERIVED]). :meth:`PayloadRegressor.newton_euler`.
* **Lagrange** (§6.1.2, eqs 6.20-6.39, Table 6.1, L3596-L3793): Y_i = I_i* qdd + (f)_i with
  (f)_i = dI_i*/dt qd - d(1/2 qd' I_i* qd)/dq + dPE_i/dq (eqs 6.36-6.37), every block built from the
  influence coefficients TG_p, RG and their second-order TH_p, RH as in Table 6.1 (with the corrections of
  adaptive-ch6.md §9 E1: I_1* = TG_p' TG_p, no mass, no second transpose).
  :meth:`PayloadRegressor.lagrange`, :meth:`PayloadRegressor.lagrange_terms`.

The **time-integrated form** (eqs 6.40-6.41, 6.84-6.85) needs no acceleration: by the generalized-momentum
identity (adaptive-ch6.md §1.3 [DERIVED])

    Z0_i(t) = I_i*(q) qd |_0^t + int_0^t [dPE_i/dq - d(1/2 qd' I_i* qd)/dq] ds
    U(t)    = int_0^t ([u; 0] - passive - f_k + Mdot_k qd) ds - M_k qd |_0^t

where M_k, f_k are the known arm (links plus rotor inertia; f_k its Coriolis/gravity terms), "passive" the
motor damping and springs [D theta_d + Kc theta; K beta] of eq 3.59, and the identity
f = Mdot qd - dKE/dq + dPE/dq turns M q_dd + f into d(M qd)/dt - dKE/dq + dPE/dq.
:class:`IntegratedRegressor` gives the integrands and the two outputs; the running integrals are the
caller's states (the adaptive controller's continuous states).

Implementation: both forms share the first-order influence coefficients TG_p (point p) and RG (payload
rotation) of Tables 2.1-2.2; the Newton-Euler path contracts the second-order terms directly (bias
accelerations qd'TH qd, qd'RH qd), the Lagrange path forms TH_p, RH explicitly by the compact rule of
:mod:`plant.kinematics` (models-ch2-4.md §1.4) and follows Table 6.1 term by term. The controller uses the
Newton-Euler path and the equivalent spatial form M_u(a) = Jb' Phi(a) Jb, with Jb the payload-axes
Jacobian [T'TG_p; T'RG] and Phi(a) the 6x6 spatial inertia about p, linear in a.

Speed (the controller evaluates these at every sample): :meth:`IntegratedRegressor.terms` takes the known arm's
I*, f, dI*/dt = C + C' and the payload frame's Jacobians from Pinocchio when available (one set of calls), and
forms Y0, [I_i* qd] and the integrand together from one constant linear map (:meth:`PayloadRegressor.basis_terms`);
the per-term methods above stay as the readable reference the tests compare against.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from plant import lagrange
from plant.description import Body, RobotDescription
from plant.dynamics import Dynamics
from plant.kinematics import cross3, forward_kinematics
from plant.model import Data, Model

__all__ = [
    "N_PARAMS",
    "PARAM_NAMES",
    "PHI_BASIS",
    "INERTIA_BASIS",
    "spatial_inertia",
    "inertia_about_p",
    "body_to_params",
    "params_to_body",
    "payload_params",
    "PayloadKinematics",
    "LagrangeTerms",
    "PayloadRegressor",
    "mass_matrix_dot",
    "ArmTerms",
    "IntegratedRegressor",
]

N_PARAMS = 10
PARAM_NAMES = ("m", "m r_x", "m r_y", "m r_z", "I_pxx", "I_pxy", "I_pxz", "I_pyy", "I_pyz", "I_pzz")

# The constant symmetric basis I_p5 ... I_p10 of eq 6.23: I_p = sum_i E_i a_i, tensor entries.
_PAIRS = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))
INERTIA_BASIS = np.zeros((6, 3, 3))
for _k, (_i, _j) in enumerate(_PAIRS):
    INERTIA_BASIS[_k, _i, _j] = INERTIA_BASIS[_k, _j, _i] = 1.0


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _cross_cols(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Column-wise a x b for (3, k) arrays (or a 3-vector against (3, k)); written out because np.cross and
    cross3(axis=0) spend most of their time in axis bookkeeping on arrays this small."""
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))


def _dot_op(w: np.ndarray) -> np.ndarray:
    """The 3x6 operator [w.] of eq 6.10: I_p w = [w.] (I_pxx, I_pxy, I_pxz, I_pyy, I_pyz, I_pzz)."""
    x, y, z = w
    return np.array([[x, y, z, 0.0, 0.0, 0.0], [0.0, x, 0.0, y, z, 0.0], [0.0, 0.0, x, 0.0, y, z]])


# Spatial inertia about p, payload axes, twist ordered [v_p; w]:
#   Phi(a) = [[m I, -[c x]], [[c x], I_p]],  c = m r,   so that KE = 1/2 [v_p; w]' Phi [v_p; w]
# (eqs 6.20-6.22: m |v_p|^2/2 + m v_p.(w x r) + w' I_p w/2). Phi is linear in a: Phi = sum_i a_i PHI_i.
PHI_BASIS = np.zeros((N_PARAMS, 6, 6))
PHI_BASIS[0, :3, :3] = np.eye(3)
for _s in range(3):
    _S = _skew(np.eye(3)[_s])
    PHI_BASIS[1 + _s, :3, 3:] = -_S
    PHI_BASIS[1 + _s, 3:, :3] = _S
PHI_BASIS[4:, 3:, 3:] = INERTIA_BASIS
_PHI_FLAT = PHI_BASIS.reshape(N_PARAMS, 36)


def spatial_inertia(a) -> np.ndarray:
    """Phi(a) = sum_i a_i PHI_i: the 6x6 spatial inertia about p in payload axes (twist [v_p; w])."""
    return (np.asarray(a, dtype=float) @ _PHI_FLAT).reshape(6, 6)


def _linear_maps() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Constant maps of the payload blocks (exact: built by probing with unit vectors).

    ``B_MAP`` (60 x 6): vec [PHI_1 v, ..., PHI_10 v] = B_MAP @ v (row-major 6 x 10, as basis_products).
    ``R_MAP`` (60 x 15): vec R''(acc_g, w, wd) = R_MAP @ [acc_g; wd; vec(w w')], R'' of eq 6.13 (linear in
    acc_g and wd, quadratic in w).
    ``BLOCK_MAP`` (360 x 24): vec [[R'', B(vb), R'' - B(jq)], [0, 0, -B(vb)]] (12 x 30) from
    [vb; jq; c; vec(w w')] with jq = Jbd qd, c = w x v + g (so acc_g = jq_v + c, wd = jq_w), such that
    [Jb; Jbd]' times it is [Y0 | momentum | integrand].
    """
    b_map = np.ascontiguousarray(np.transpose(PHI_BASIS, (1, 0, 2)).reshape(6 * N_PARAMS, 6))
    wr = PayloadRegressor.wrench_regressor
    z = np.zeros(3)
    E = np.eye(3)
    r_map = np.zeros((6 * N_PARAMS, 15))
    for j in range(3):
        r_map[:, j] = wr(E[j], z, z).ravel()
        r_map[:, 3 + j] = wr(z, z, E[j]).ravel()
    quad = [wr(z, E[i], z).ravel() for i in range(3)]
    for i in range(3):
        r_map[:, 6 + 4 * i] = quad[i]
        for j in range(i + 1, 3):
            r_map[:, 6 + 3 * i + j] = wr(z, E[i] + E[j], z).ravel() - quad[i] - quad[j]
    p = N_PARAMS
    block = np.zeros((12, 3 * p, 27))
    R3 = r_map.reshape(6, p, 15)
    B3 = b_map.reshape(6, p, 6)
    block[:6, :p, :15] = R3
    block[:6, p:2 * p, 15:21] = B3
    block[:6, 2 * p:, :15] = R3
    block[:6, 2 * p:, 21:] = -B3
    block[6:, 2 * p:, 15:21] = -B3
    old = block.reshape(12 * 3 * p, 27)  # columns [acc_g; wd; vec(w w'); vb; jq]
    new = np.zeros((12 * 3 * p, 24))  # columns [vb; jq; c; vec(w w')]
    new[:, 0:6] = old[:, 15:21]
    new[:, 6:12] = old[:, 21:27]
    new[:, 6:9] += old[:, 0:3]
    new[:, 12:15] = old[:, 0:3]
    new[:, 9:12] += old[:, 3:6]
    new[:, 15:24] = old[:, 6:15]
    return b_map, r_map, new


# ------------------------------------------------------------------------------------ parameter helpers
def inertia_about_p(a) -> tuple[float, np.ndarray, np.ndarray]:
    """(m, m r, I_p) from a: mass, first moment (3,) and the inertia tensor about p (3, 3)."""
    a = np.asarray(a, dtype=float)
    if a.shape != (N_PARAMS,):
        raise ValueError(f"a: expected {N_PARAMS} parameters, got shape {a.shape}")
    return float(a[0]), a[1:4].copy(), np.tensordot(a[4:], INERTIA_BASIS, axes=1)


def body_to_params(body: Body | None) -> np.ndarray:
    """a of eq 6.14 from a Body (mass, CoM r from p, centroidal inertia, payload axes); None -> zeros.

    The parallel-axis shift of §1.1: I_p = I_c + m((r.r) I - r r').
    """
    if body is None:
        return np.zeros(N_PARAMS)
    m = float(body.mass)
    r = np.asarray(body.com, dtype=float)
    Ic = np.asarray(body.inertia, dtype=float)
    Ip = Ic + m * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return np.r_[m, m * r, [Ip[i, j] for i, j in _PAIRS]]


def params_to_body(a) -> Body:
    """Body (mass, CoM, centroidal inertia) from a; the inverse of :func:`body_to_params`.

    "Once I_p, m r and m are identified, I_c can be recovered" (L3560). A zero mass with a non-zero first
    moment has no CoM: ValueError. A zero mass and zero first moment gives a massless body whose centroidal
    inertia is I_p itself (the CoM is then arbitrary; p is used).
    The result is not validated as physical: Table 6.11's I_p is PSD but violates the triangle inequality
    (adaptive-ch6.md §9 D3), as does the centroidal inertia derived from it.
    """
    m, c, Ip = inertia_about_p(a)
    if m == 0.0:
        if np.any(c):
            raise ValueError("a: zero mass with a non-zero first moment m r has no centre of mass")
        r = np.zeros(3)
    else:
        r = c / m
    Ic = Ip - m * (float(r @ r) * np.eye(3) - np.outer(r, r))
    return Body(mass=m, com=tuple(float(x) for x in r), inertia=tuple(tuple(float(x) for x in row) for row in Ic))


def payload_params(desc: RobotDescription) -> np.ndarray:
    """a of the description's payload (zeros when it has none)."""
    return body_to_params(desc.payload)


# -------------------------------------------------------------------------------------- kinematics
class PayloadKinematics(NamedTuple):
    """Payload-frame kinematics at (q, qd). World quantities: ``T`` (payload axes in world), ``P`` (p),
    ``TG``, ``RG`` (3, nq) first-order influence coefficients of p and of the payload rotation, ``dTG``,
    ``dRG`` their time derivatives (TH qd, RH qd), ``aT``, ``aR`` the bias accelerations qd'TH qd, qd'RH qd.
    Payload axes: ``Jb`` = [T'TG; T'RG] (6, nq), ``Jbd`` = dJb/dt, ``vb`` = Jb qd (twist [v_p; w]),
    ``bias`` = T'[aT; aR] (so [P_dd; w_d] in payload axes is Jb qdd + bias), ``g`` = T' g_hat with
    g_hat = -gravity (the report's upward g_hat of eq 6.3, L3487)."""

    T: np.ndarray
    P: np.ndarray
    TG: np.ndarray
    RG: np.ndarray
    dTG: np.ndarray
    dRG: np.ndarray
    aT: np.ndarray
    aR: np.ndarray
    Jb: np.ndarray
    Jbd: np.ndarray
    vb: np.ndarray
    bias: np.ndarray
    g: np.ndarray


class LagrangeTerms(NamedTuple):
    """Table 6.1 blocks for the payload, i = 1..10: ``I_star`` (10, nq, nq) = I_i*, ``I_star_dot`` = dI_i*/dt,
    ``dKE`` (nq, 10) = d(1/2 qd' I_i* qd)/dq, ``dPE`` (nq, 10) = dPE_i/dq (eq 6.32)."""

    I_star: np.ndarray
    I_star_dot: np.ndarray
    dKE: np.ndarray
    dPE: np.ndarray


class PayloadRegressor:
    """Y(q, qd, qdd) with Y a = generalized force of a payload a fixed at the last link's tip (§6.1).

    ``model``: a :class:`plant.model.Model` or description (the payload, if any, is ignored: only the chain
    to the last segment matters). Methods taking (q, qd) run forward kinematics on the regressor's own Data;
    :meth:`from_data` reuses frames already computed on a Data of the same model (the controller shares the
    pass of its known-arm dynamics).
    """

    def __init__(self, model: Model | RobotDescription):
        if isinstance(model, RobotDescription):
            model = Model(model)
        self.model = model
        self.data = model.create_data()
        self.nq = model.nq
        self.segment = model.tool_segment
        self.point = np.asarray(model.description.links[-1].tip, dtype=float)
        self.ghat = -np.asarray(model.gravity, dtype=float)
        # The coordinates that move the payload segment and their motion entries (the payload body's row of
        # Model.body_entry, built here so a model without a payload body works too).
        eidx = np.full(self.nq, -1, dtype=int)
        depth = np.full(self.nq, -1, dtype=int)
        s = self.segment
        seg_entries: dict[int, list[int]] = {}
        for e, (es, _c, _col) in enumerate(model.entries):
            seg_entries.setdefault(es, []).append(e)
        while s >= 0:
            for e in seg_entries.get(s, []):
                c = model.entries[e][1]
                eidx[c] = e
                depth[c] = s
            s = model.segments[s].parent
        self.mask = eidx >= 0
        self.eidx = np.where(self.mask, eidx, 0)
        on = depth >= 0
        # proximal[k, i]: coordinate k acts through a segment strictly proximal to coordinate i's
        self.proximal = on[:, None] & on[None, :] & (depth[:, None] < depth[None, :])
        self.proximal_f = self.proximal.astype(float)
        # adjacency of "i proximal to k, or k = i" (columns i), for the derivative dTG_i = W_i x TG_i + w_i x V_i
        self._adj = self.proximal_f.T + np.diag(on.astype(float))

    # ------------------------------------------------------------------------------------ kinematics
    def kinematics(self, q, qd) -> PayloadKinematics:
        q = np.asarray(q, dtype=float)
        forward_kinematics(self.model, self.data, q)
        return self.from_data(self.data, qd)

    def from_data(self, data: Data, qd) -> PayloadKinematics:
        """Payload kinematics from a Data whose forward kinematics is current (same model)."""
        qd = np.asarray(qd, dtype=float)
        T = data.R[self.segment]
        P = data.p[self.segment] + T @ self.point
        w = data.entry_w[self.eidx].T  # (3, nq)
        v0 = data.entry_v0[self.eidx].T
        m = self.mask
        RG = np.where(m, w, 0.0)
        TG = np.where(m, v0 + _cross_cols(w, P), 0.0)
        RGqd = RG * qd
        W = RGqd @ self.proximal_f  # angular velocity of the frame carrying each coordinate's axis
        V = (TG * qd) @ self._adj
        # Compact rule (H)_ki = w_a x G_b, a the more proximal of (k, i): contracted with qd over k.
        dTG = _cross_cols(W, TG) + _cross_cols(RG, V)
        dRG = _cross_cols(W, RG)
        aT = dTG @ qd
        aR = dRG @ qd
        Tt = T.T
        Jb = np.vstack((Tt @ TG, Tt @ RG))
        vb = Jb @ qd
        wb = vb[3:]
        # d(T'x)/dt = T' dx/dt - [w_b x] T' x   (dT/dt = [w x] T)
        Wb = _skew(wb)
        Jbd = np.vstack((Tt @ dTG - Wb @ Jb[:3], Tt @ dRG - Wb @ Jb[3:]))
        bias = np.r_[Tt @ aT, Tt @ aR]
        return PayloadKinematics(T, P, TG, RG, dTG, dRG, aT, aR, Jb, Jbd, vb, bias, Tt @ self.ghat)

    def from_jacobians(self, T: np.ndarray, P: np.ndarray, Jb: np.ndarray, Jbd: np.ndarray, qd
                       ) -> PayloadKinematics:
        """Payload kinematics from the payload-axes Jacobian Jb = [T'TG; T'RG] and its time derivative Jbd
        (e.g. a rigid-body library's local frame Jacobian and its time variation), T and p.

        The world quantities follow from dT/dt = [w x] T: TG = T Jb_v, dTG = T Jbd_v + [w x] TG (the same for
        RG), and bias = Jbd qd + [w_b x v_b; 0] (the classical acceleration of p at qdd = 0).
        """
        return self._kinematics_stacked(T, P, np.concatenate((Jb, Jbd)), np.asarray(qd, dtype=float))

    def _kinematics_stacked(self, T: np.ndarray, P: np.ndarray, K: np.ndarray, qd: np.ndarray
                            ) -> PayloadKinematics:
        """:meth:`from_jacobians` with K = [Jb; Jbd] (12 x nq; Jb and Jbd of the result are views of K)."""
        vk = K @ qd  # [vb; Jbd qd]
        vb = vk[:6]
        v0, v1, v2, w0, w1, w2 = vb.tolist()
        bias = vk[6:] + (w1 * v2 - w2 * v1, w2 * v0 - w0 * v2, w0 * v1 - w1 * v0, 0.0, 0.0, 0.0)
        W = T @ K.reshape(4, 3, -1)  # TG, RG, T Jbd_v, T Jbd_w
        x0, x1, x2 = (T @ vb[3:]).tolist()  # world angular velocity
        dG = W[2:] + np.array(((0.0, -x2, x1), (x2, 0.0, -x0), (-x1, x0, 0.0))) @ W[:2]
        a = dG @ qd  # qd'TH qd, qd'RH qd
        return PayloadKinematics(T, P, W[0], W[1], dG[0], dG[1], a[0], a[1], K[:6], K[6:], vb, bias,
                                 T.T @ self.ghat)

    def basis_terms(self, kin: PayloadKinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Y0, momentum, integrand) = (Y(q, qd, 0), [I_i* qd], dPE_i/dq - dKE_i/dq) (each nq x 10) at once.

        The same quantities as :meth:`newton_euler_from` with qdd = 0, :meth:`momentum` and :meth:`integrand`
        (to round-off): with R'' of eq 6.13 at qdd = 0 and B(v) = [PHI_i v], Y0 = Jb'R'', momentum = Jb'B(vb)
        and integrand = Y0 - dI_i*/dt qd = Jb'(R'' - B(Jbd qd)) - Jbd'B(vb), i.e. [Jb; Jbd]' times one
        12 x 30 block that is linear in [vb; Jbd qd; w x v + g; vec(w w')] (one constant map).
        """
        vb = kin.vb
        v0, v1, v2, w0, w1, w2 = vb.tolist()
        jq = kin.bias - (w1 * v2 - w2 * v1, w2 * v0 - w0 * v2, w0 * v1 - w1 * v0, 0.0, 0.0, 0.0)
        return self._basis_stacked(np.concatenate((kin.Jb, kin.Jbd)), np.concatenate((vb, jq)), kin.g)

    @staticmethod
    def _basis_vector(vk: np.ndarray, g: np.ndarray) -> np.ndarray:
        """[vb; jq; c; vec(w w')] (24) of :data:`_BLOCK_MAP` from vk = [Jb; Jbd] qd and g = T' g_hat."""
        v0, v1, v2, w0, w1, w2 = vk[:6].tolist()
        g0, g1, g2 = g.tolist()
        return np.concatenate((vk[:12], (g0 + w1 * v2 - w2 * v1, g1 + w2 * v0 - w0 * v2, g2 + w0 * v1 - w1 * v0,
                                         w0 * w0, w0 * w1, w0 * w2, w1 * w0, w1 * w1, w1 * w2, w2 * w0, w2 * w1,
                                         w2 * w2)))

    @staticmethod
    def _integrand_stacked(K: np.ndarray, vk: np.ndarray, g: np.ndarray) -> np.ndarray:
        """The integrand block of :meth:`_basis_stacked` alone (its last 10 columns, the same products)."""
        y = PayloadRegressor._basis_vector(vk, g)
        return K.T @ (_INTEGRAND_MAP @ y).reshape(12, N_PARAMS)

    @staticmethod
    def _basis_stacked(K: np.ndarray, vk: np.ndarray, g: np.ndarray):
        """:meth:`basis_terms` from K = [Jb; Jbd], vk = K qd (12) and g = T' g_hat."""
        y = PayloadRegressor._basis_vector(vk, g)
        Y = K.T @ (_BLOCK_MAP @ y).reshape(12, 3 * N_PARAMS)
        p = N_PARAMS
        return Y[:, :p], Y[:, p:2 * p], Y[:, 2 * p:]

    def _from_stacked(self, T: np.ndarray, P: np.ndarray, K4: np.ndarray, qd: np.ndarray):
        """(kinematics, Y0, momentum, integrand) from K4 = [Jb; Jbd; [TG; RG]; [dTG; dRG]] (24 x nq): the local
        and the world-aligned Jacobians of the payload frame and their time derivatives (one rigid-body
        library pass). The Jacobian fields of the kinematics are views of K4."""
        vk = K4 @ qd  # [vb; Jbd qd; world twist of p; qd'TH qd, qd'RH qd]
        v0, v1, v2, w0, w1, w2 = vk[:6].tolist()
        g = T.T @ self.ghat
        bias = vk[6:12] + (w1 * v2 - w2 * v1, w2 * v0 - w0 * v2, w0 * v1 - w1 * v0, 0.0, 0.0, 0.0)
        kin = PayloadKinematics(T, P, K4[12:15], K4[15:18], K4[18:21], K4[21:24], vk[18:21], vk[21:24], K4[:6],
                                K4[6:12], vk[:6], bias, g)
        return (kin,) + self._basis_stacked(K4[:12], vk, g)

    def acceleration_matrix(self, kin: PayloadKinematics, qdd) -> np.ndarray:
        """:meth:`acceleration_part` (to round-off) by the constant map of R''."""
        acc = kin.Jb @ np.asarray(qdd, dtype=float)
        return kin.Jb.T @ (_RLIN_MAP @ acc).reshape(6, N_PARAMS)

    # --------------------------------------------------------------------------------- Newton-Euler
    @staticmethod
    def wrench_regressor(acc_g: np.ndarray, w: np.ndarray, wd: np.ndarray) -> np.ndarray:
        """R'' of eq 6.13 (6 x 10), payload axes: [F_p; tau_p] = R'' a with acc_g = P_dd + g_hat.

        F_p = m(P_dd + g_hat) + w_d x (m r) + w x (w x m r)                       (6.3)
        tau_p = I_p w_d + w x (I_p w) + (m r) x (P_dd + g_hat)                    (6.8)
        """
        Rpp = np.zeros((6, N_PARAMS))
        Sw = _skew(w)
        Rpp[:3, 0] = acc_g
        Rpp[:3, 1:4] = _skew(wd) + Sw @ Sw
        Rpp[3:, 1:4] = -_skew(acc_g)
        Rpp[3:, 4:] = _dot_op(wd) + Sw @ _dot_op(w)
        return Rpp

    @staticmethod
    def wrench_regressor_linear(acc: np.ndarray, wd: np.ndarray) -> np.ndarray:
        """The part of R'' linear in (P_dd, w_d): R'' with w = 0 and no gravity, so that
        R''(acc0 + acc, w, wd0 + wd) = R''(acc0, w, wd0) + R''_lin(acc, wd)."""
        Rpp = np.zeros((6, N_PARAMS))
        Rpp[:3, 0] = acc
        Rpp[:3, 1:4] = _skew(wd)
        Rpp[3:, 1:4] = -_skew(acc)
        Rpp[3:, 4:] = _dot_op(wd)
        return Rpp

    def newton_euler_from(self, kin: PayloadKinematics, qdd) -> np.ndarray:
        acc = kin.Jb @ np.asarray(qdd, dtype=float) + kin.bias
        Rpp = self.wrench_regressor(acc[:3] + kin.g, kin.vb[3:], acc[3:])
        return kin.Jb.T @ Rpp  # eqs 6.15-6.19: [TG_p' RG'] blockdiag(T, T) R''

    def newton_euler(self, q, qd, qdd) -> np.ndarray:
        """Y (nq x 10) by Newton-Euler (§6.1.1)."""
        return self.newton_euler_from(self.kinematics(q, qd), qdd)

    def acceleration_part(self, kin: PayloadKinematics, qdd) -> np.ndarray:
        """[I_i* qdd]_i (nq x 10): the inertial part of Y alone."""
        acc = kin.Jb @ np.asarray(qdd, dtype=float)
        return kin.Jb.T @ self.wrench_regressor_linear(acc[:3], acc[3:])

    # ------------------------------------------------------------------------------- spatial form
    @staticmethod
    def basis_products(v: np.ndarray) -> np.ndarray:
        """[PHI_1 v, ..., PHI_10 v] as a 6 x 10 matrix."""
        return (PHI_BASIS @ v).T

    def momentum(self, kin: PayloadKinematics) -> np.ndarray:
        """[I_i* qd]_i (nq x 10): the payload's generalized momentum per parameter (first term of Z0)."""
        return kin.Jb.T @ self.basis_products(kin.vb)

    def inertia_rate_qd(self, kin: PayloadKinematics) -> np.ndarray:
        """[dI_i*/dt qd]_i (nq x 10)."""
        qd_part = kin.Jbd.T @ self.basis_products(kin.vb)
        return qd_part + kin.Jb.T @ self.basis_products(self._Jbd_qd(kin))

    @staticmethod
    def _Jbd_qd(kin: PayloadKinematics) -> np.ndarray:
        # dJb/dt qd = T'[aT; aR] - [w_b x] (T'TG qd, T'RG qd)
        wb = kin.vb[3:]
        out = kin.bias.copy()
        out[:3] -= _cross_cols(wb, kin.vb[:3])  # w x w = 0 for the angular rows
        return out

    def integrand(self, kin: PayloadKinematics, Y0: np.ndarray | None = None) -> np.ndarray:
        """dPE_i/dq - d(1/2 qd' I_i* qd)/dq (nq x 10) = (f)_i - dI_i*/dt qd: the acceleration-free
        integrand of Z0 (6.40-6.41 in momentum form). ``Y0`` = Y(q, qd, 0) if already computed."""
        if Y0 is None:
            Y0 = self.newton_euler_from(kin, np.zeros(self.nq))
        return Y0 - self.inertia_rate_qd(kin)

    def mass_matrix(self, kin: PayloadKinematics, a) -> np.ndarray:
        """M_u(a) = sum_i I_i* a_i = Jb' Phi(a) Jb (eq 6.64)."""
        return kin.Jb.T @ spatial_inertia(a) @ kin.Jb

    def mass_matrix_dot(self, kin: PayloadKinematics, a) -> np.ndarray:
        """dM_u/dt = sum_i dI_i*/dt a_i (eq 6.92)."""
        A = kin.Jbd.T @ spatial_inertia(a) @ kin.Jb
        return A + A.T

    def inertia_basis(self, kin: PayloadKinematics) -> np.ndarray:
        """I_i* for i = 1..10, shape (10, nq, nq)."""
        return np.einsum("ai,kab,bj->kij", kin.Jb, PHI_BASIS, kin.Jb, optimize=True)

    @staticmethod
    def z2(kin: PayloadKinematics, e: np.ndarray) -> np.ndarray:
        """Z_2 = [e' dI_i*/dt e]_i (eq 6.89), shape (10,): 2 (Jbd e)' PHI_i (Jb e)."""
        ve = kin.Jb @ e
        vde = kin.Jbd @ e
        return 2.0 * (PHI_BASIS @ ve) @ vde

    # ------------------------------------------------------------------------------------ Lagrange
    def lagrange_terms(self, q, qd) -> LagrangeTerms:
        """The Table 6.1 blocks of the payload at (q, qd), world frame, from TG_p, RG, TH_p, RH."""
        qd = np.asarray(qd, dtype=float)
        kin = self.kinematics(q, qd)
        TG, RG, T = kin.TG, kin.RG, kin.T
        n = self.nq
        # Second-order influence coefficients by the compact rule (Tables 2.3-2.4): for k proximal to i,
        # (TH)_ki = (TH)_ik = w_k x TG_i and (RH)_ki = w_k x w_i; (TH)_ii = w_i x TG_i.
        cwt = np.cross(RG[:, :, None], TG[:, None, :], axis=0)  # [:, k, i] = w_k x TG_i
        cww = np.cross(RG[:, :, None], RG[:, None, :], axis=0)
        P = self.proximal[None]
        diag = (np.eye(n, dtype=bool) & self.mask[None, :])[None]
        TH = np.where(P | diag, cwt, 0.0) + np.where(np.transpose(P, (0, 2, 1)), np.transpose(cwt, (0, 2, 1)), 0.0)
        RH = np.where(P, cww, 0.0)
        dTG = np.einsum("jki,k->ji", TH, qd)  # TG_dot = TH qd (Table 6.1 auxiliaries)
        dRG = np.einsum("jki,k->ji", RH, qd)
        dv = np.einsum("jki,i->jk", TH, qd)  # d(TG qd)/dq_k
        dw = np.einsum("jki,i->jk", RH, qd)  # d(RG qd)/dq_k
        v = TG @ qd
        w = RG @ qd
        I_star = np.empty((N_PARAMS, n, n))
        I_dot = np.empty((N_PARAMS, n, n))
        dKE = np.empty((n, N_PARAMS))
        dPE = np.zeros((n, N_PARAMS))
        # i = 1 (m): I_1* = TG_p' TG_p (6.29), PE_1 = g_hat . P (6.32)
        I_star[0] = TG.T @ TG
        I_dot[0] = dTG.T @ TG + TG.T @ dTG
        dKE[:, 0] = dv.T @ v
        dPE[:, 0] = TG.T @ self.ghat
        # i = 2..4 (m r_s): I_s* = -A_s - A_s', A_s = TG_p' [s x] RG (6.25-6.28), s a payload axis in world
        for k in range(3):
            s = T[:, k]
            Ss = _skew(s)
            X = RG.T @ Ss @ TG  # = -A_s'; I_s* = X + X'
            sd = np.cross(w, s)  # s_dot = w x s
            Xd = dRG.T @ Ss @ TG + RG.T @ _skew(sd) @ TG + RG.T @ Ss @ dTG
            I_star[1 + k] = X + X.T
            I_dot[1 + k] = Xd + Xd.T
            # 1/2 qd' I_s* qd = w . (s x v); d/dq_k with ds/dq_k = RG_k x s (Table 6.1, nabla T)
            dsk = np.cross(RG.T, s)  # (n, 3): RG_k x s
            sxv = np.cross(s, v)
            dKE[:, 1 + k] = dw.T @ sxv + np.einsum("j,kj->k", w, np.cross(dsk, v)) + (np.cross(s, dv.T)) @ w
            dPE[:, 1 + k] = dsk @ self.ghat  # d(g_hat . s)/dq_k
        # i = 5..10 (I_p entries): I_i* = RG' T E_i T' RG (6.24)
        Wx = _skew(w)
        Ew = T @ INERTIA_BASIS @ T.T  # (6, 3, 3)
        for k in range(6):
            E = Ew[k]
            Ed = Wx @ E - E @ Wx  # d(T E T')/dt
            I_star[4 + k] = RG.T @ E @ RG
            I_dot[4 + k] = dRG.T @ E @ RG + RG.T @ Ed @ RG + RG.T @ E @ dRG
            Ewv = E @ w
            # d(1/2 w' E w)/dq_k = (dw/dq_k)' E w + 1/2 w' ([RG_k x] E - E [RG_k x]) w
            dKE[:, 4 + k] = dw.T @ Ewv - np.cross(RG.T, w) @ Ewv
        return LagrangeTerms(I_star, I_dot, dKE, dPE)

    def lagrange(self, q, qd, qdd) -> np.ndarray:
        """Y (nq x 10) by the Lagrange form (§6.1.2): Y_i = I_i* qdd + dI_i*/dt qd - dKE_i/dq + dPE_i/dq."""
        qd = np.asarray(qd, dtype=float)
        lt = self.lagrange_terms(q, qd)
        return (lt.I_star @ np.asarray(qdd, dtype=float)).T + (lt.I_star_dot @ qd).T - lt.dKE + lt.dPE


_B_MAP, _R_MAP, _BLOCK_MAP = _linear_maps()
# the rows of _BLOCK_MAP that make the integrand block (the last N_PARAMS of each row's 3 N_PARAMS)
_INTEGRAND_MAP = np.ascontiguousarray(
    _BLOCK_MAP.reshape(12, 3 * N_PARAMS, -1)[:, 2 * N_PARAMS:, :].reshape(12 * N_PARAMS, -1))
_RLIN_MAP = np.ascontiguousarray(_R_MAP[:, :6])  # the part linear in (P_dd, w_d): wrench_regressor_linear


# -------------------------------------------------------------------------------------- known arm
def _mdot_constants(model: Model) -> tuple[np.ndarray, np.ndarray]:
    """(proximal, adjacency) per body, constant for a model: W = (RG qd) @ proximal gives the angular velocity
    carrying each axis, V = (TG qd) @ adjacency the sum over coordinates distal to or at each one."""
    prox = model.proximal_f
    n = model.nq
    adj = np.transpose(prox, (0, 2, 1)) + np.eye(n)[None] * model.body_mask[:, None, :]
    return prox, np.ascontiguousarray(adj)


def mass_matrix_dot(model: Model, data: Data, qd, constants: tuple | None = None) -> np.ndarray:
    """dI*/dt of the tree (no rotor inertia: it is constant) at the frames in ``data`` (kinematics current).

    Per body, d/dt(m TG'TG + RG' Ig RG) with dTG = TH qd, dRG = RH qd from the compact rule (contracted,
    no H formed) and dIg/dt = [w x] Ig - Ig [w x]. ``constants``: :func:`_mdot_constants` of the model, if
    cached by the caller. Belongs with :mod:`plant.lagrange`; kept here until plant/ offers it.
    """
    qd = np.asarray(qd, dtype=float)
    TG, RG, m = data.TG, data.RG, model.body_mass
    nb, _, n = TG.shape
    Ig = getattr(data, "Ig", None)
    if Ig is None or Ig.shape[0] != nb:
        R = data.body_R
        Ig = R @ model.body_inertia @ R.transpose(0, 2, 1)
    prox, adj = _mdot_constants(model) if constants is None else constants
    RGqd = RG * qd
    W = RGqd @ prox
    V = (TG * qd) @ adj
    dTG = cross3(W, TG, axis=1) + cross3(RG, V, axis=1)
    dRG = cross3(W, RG, axis=1)
    w = RGqd.sum(axis=2)
    IgRG = Ig @ RG
    # RG'(Igdot)RG with Igdot = [w x]Ig - Ig[w x]: RG'[w x](Ig RG) - (Ig RG)'[w x]RG = X + X', X = -(w x RG)'(Ig RG)
    wxRG = cross3(np.broadcast_to(w[:, :, None], RG.shape), RG, axis=1)
    A = (TG * m[:, None, None]).reshape(-1, n).T @ dTG.reshape(-1, n)
    B = IgRG.reshape(-1, n).T @ dRG.reshape(-1, n)
    X = -wxRG.reshape(-1, n).T @ IgRG.reshape(-1, n)
    return A + A.T + B + B.T + X + X.T


@dataclass
class ArmTerms:
    """Known-arm and payload-basis terms at one (q, qd): what the adaptive controller holds (§6.5).

    ``M`` (with rotor inertia), ``f`` (tree Coriolis/centrifugal/gravity, the f' of eq 3.46), ``Mdot``,
    ``Mdot_qd`` = Mdot qd, ``Mqd`` = M qd; payload: ``kin``, ``Y0`` = [(f)_i] = Y(q, qd, 0),
    ``momentum`` = [I_i* qd], ``integrand`` = dPE_i/dq - dKE_i/dq; ``q``, ``qd`` where evaluated.
    """

    q: np.ndarray
    qd: np.ndarray
    M: np.ndarray
    f: np.ndarray
    Mdot: np.ndarray
    Mdot_qd: np.ndarray
    Mqd: np.ndarray
    kin: PayloadKinematics
    Y0: np.ndarray
    momentum: np.ndarray
    integrand: np.ndarray


class _PinocchioArm:
    """The known-arm and payload-frame kernels on Pinocchio for a lumped model (extra ``fast``).

    One call at (q, qd) gives, in our coordinate order: the tree's I* (CRBA, no rotor inertia), f = c + g
    (RNEA at qdd = 0), C with dI*/dt = C + C' (Pinocchio's Coriolis matrix, the factorisation of
    models-ch2-4.md §1.5), and for the payload frame (axes of the last segment, origin at the gripper point p)
    its rotation T, position p, local Jacobian Jb = [T'TG_p; T'RG] and its time derivative Jbd, and the
    world-aligned pair [TG_p; RG], [dTG_p; dRG] (Pinocchio's LOCAL and LOCAL_WORLD_ALIGNED frame Jacobians and
    their time variations are exactly these). The Pinocchio model is built by
    :func:`plant.fast.build_pinocchio_model` with one extra operational frame at p, and checked against the
    numpy kinematics at construction. Not thread safe (one Pinocchio Data); copies (``copy.deepcopy``,
    pickling) rebuild the Pinocchio objects.
    """

    def __init__(self, model: Model, segment: int, point: np.ndarray):
        self._args = (model, int(segment), np.asarray(point, dtype=float).copy())
        self._build()

    def _build(self) -> None:
        import pinocchio as pin

        from plant import fast

        model, segment, point = self._args
        pm, perm, offsets = fast.build_pinocchio_model(model, armature=False)
        seg = model.segments[segment]
        name = f"{seg.label}".replace(" ", "_") + f"_{segment}"  # plant.fast's joint naming
        jid = pm.getJointId(name) if pm.existJointName(name) else segment + 1
        placement = offsets[segment] * pin.SE3(np.eye(3), point)
        try:
            frame = pin.Frame("flexarm_payload_point", jid, placement, pin.FrameType.OP_FRAME)
        except TypeError:  # Pinocchio versions that want the parent frame too
            frame = pin.Frame("flexarm_payload_point", jid, 0, placement, pin.FrameType.OP_FRAME)
        self.fid = pm.addFrame(frame)
        self.pm, self.pd = pm, pm.createData()
        self.perm = np.asarray(perm, dtype=int)
        self.pos = np.argsort(self.perm)
        self.identity = bool(np.array_equal(self.perm, np.arange(model.nq)))
        self._ix = np.ix_(self.pos, self.pos)
        self._local = pin.ReferenceFrame.LOCAL
        self._lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        self._fns = (pin.computeJointJacobiansTimeVariation, pin.updateFramePlacement, pin.getFrameJacobian,
                     pin.getFrameJacobianTimeVariation, pin.computeCoriolisMatrix, pin.crba, pin.nonLinearEffects)
        self._gravity = pin.computeGeneralizedGravity
        n = model.nq
        # the lean state integrand (integrand_into): x = [q; qd] to Pinocchio's order by one gather, and the
        # frame Jacobians written into one buffer (no concatenation per call)
        self._perm2 = None if self.identity else np.concatenate((self.perm, n + self.perm))
        self._K = np.empty((12, n))

    def __getstate__(self):
        return {"_args": self._args}

    def __setstate__(self, state):
        self._args = state["_args"]
        self._build()

    def _frame_pass(self, q: np.ndarray, qd: np.ndarray):
        """(q, qd) in Pinocchio's order, with the joint Jacobians, their rates and the payload frame computed."""
        qp, vp = (q, qd) if self.identity else (q[self.perm], qd[self.perm])
        self._fns[0](self.pm, self.pd, qp, vp)
        self._fns[1](self.pm, self.pd, self.fid)
        return qp, vp

    def integrand_into(self, x: np.ndarray, out: np.ndarray, ghat: np.ndarray, passive_map: np.ndarray) -> None:
        """IntegratedRegressor.state_integrand into ``out`` (its size): T, [Jb; Jbd] and Mdot qd - f from fewer
        calls than :meth:`__call__` (Mdot qd - f = (C + C') qd - (C qd + g) = C' qd - g with Pinocchio's
        Coriolis matrix C), in our coordinate order, and the integrand block from them, with nothing allocated
        that the arithmetic does not need: the plant evaluates this at every stage of every substep (8 times
        per 1 ms step of ch6-6link), where numpy's per-call cost dominates the small products."""
        n = x.size // 2
        k = n * N_PARAMS
        pm, pd, fid, local = self.pm, self.pd, self.fid, self._local
        jtv, place, jac, djac, coriolis, _, _ = self._fns
        xp = x if self._perm2 is None else x[self._perm2]
        qp, vp = xp[:n], xp[n:]
        jtv(pm, pd, qp, vp)
        place(pm, pd, fid)
        g = pd.oMf[fid].rotation.T @ ghat  # T' g_hat, before the next call moves the frame data
        K = self._K
        K[:6] = jac(pm, pd, fid, local)
        K[6:] = djac(pm, pd, fid, local)
        w = coriolis(pm, pd, qp, vp).T @ vp - self._gravity(pm, pd, qp)  # Mdot qd - f = C' qd - g
        if not self.identity:
            K, w = K[:, self.pos], w[self.pos]
        y = PayloadRegressor._basis_vector(K @ x[n:], g)
        np.matmul(K.T, (_INTEGRAND_MAP @ y).reshape(12, N_PARAMS), out=out[:k].reshape(n, N_PARAMS))
        np.subtract(w, passive_map @ x, out=out[k:k + n])
        out[-1] = 1.0

    def __call__(self, q: np.ndarray, qd: np.ndarray):
        """(I*, f, C, T, p, K) at (q, qd), fresh arrays in our coordinate order; K (24 x nq) stacks the
        payload frame's local Jacobian Jb, its time variation Jbd, and the same two world-aligned ([TG; RG]
        and [dTG; dRG])."""
        _, _, jac, djac, coriolis, crba, nle = self._fns
        pm, pd, fid, local = self.pm, self.pd, self.fid, self._local
        qp, vp = self._frame_pass(q, qd)
        oMf = pd.oMf[fid]
        T, P = np.array(oMf.rotation), np.array(oMf.translation)
        lwa = self._lwa
        K = np.concatenate((jac(pm, pd, fid, local), djac(pm, pd, fid, local), jac(pm, pd, fid, lwa),
                            djac(pm, pd, fid, lwa)))
        if self.identity:
            C = coriolis(pm, pd, qp, vp).copy()
            M = crba(pm, pd, qp).copy()
            f = nle(pm, pd, qp, vp).copy()
        else:
            pos, ix = self.pos, self._ix
            K = K[:, pos]
            C = coriolis(pm, pd, qp, vp)[ix]
            M = crba(pm, pd, qp)[ix]
            f = nle(pm, pd, qp, vp)[pos]
        return M, f, C, T, P, K


def _pinocchio_arm(model: Model, payload: "PayloadRegressor", backend: str) -> _PinocchioArm | None:
    """The Pinocchio kernels for ``backend`` ("auto": when installed and the model is lumped), checked once
    against the numpy kinematics and plant.lagrange; None for the numpy path."""
    if backend not in ("auto", "pinocchio", "lagrange"):
        raise ValueError(f"backend: expected 'auto', 'pinocchio' or 'lagrange', got {backend!r}")
    if backend == "lagrange":
        return None
    from plant import fast

    if not (fast.available() and fast.supports(model)):
        if backend == "pinocchio":
            reason = "not installed" if not fast.available() else fast.unsupported_reason(model)
            raise ValueError(f"backend='pinocchio' for {model.name!r}: {reason}")
        return None
    try:
        arm = _PinocchioArm(model, payload.segment, payload.point)
        # self-check at a generic state (guards the frame placement and the joint mapping)
        rng = np.random.default_rng(20240521)
        q, qd = rng.uniform(-1.0, 1.0, model.nq), rng.uniform(-1.0, 1.0, model.nq)
        M, f, C, T, P, K = arm(q, qd)
    except Exception:
        if backend == "pinocchio":
            raise
        return None  # "auto": an incompatible Pinocchio build falls back to the numpy kernels
    kin = payload.kinematics(q, qd)
    data = model.create_data()
    Mk, fk = lagrange.mass_and_nle(model, data, q, qd)
    Mdk = mass_matrix_dot(model, data, qd)
    world = np.concatenate((kin.TG, kin.RG, kin.dTG, kin.dRG))
    for got, ref in ((M, Mk), (f, fk), (C + C.T, Mdk), (T, kin.T), (P, kin.P), (K[:6], kin.Jb), (K[6:12], kin.Jbd),
                     (K[12:], world)):
        if not np.allclose(got, ref, rtol=0.0, atol=1e-9 * max(1.0, float(np.max(np.abs(ref))))):
            if backend == "pinocchio":
                raise RuntimeError(f"Pinocchio kernels disagree with plant.lagrange on {model.name!r}")
            return None
    return arm


class IntegratedRegressor:
    """The acceleration-free regression Z0(t) a = U(t) (eqs 6.40-6.41, 6.84-6.85) for a known arm.

    ``known``: the arm without the uncertain payload (a description, Model or :class:`Dynamics`); with
    motors folded in as in eq 3.59 (rotor inertia J in M_k, motor damping D theta_d + Kc theta passive).
    The running integrals Xi (nq x 10) and xi (nq) are the caller's states:

        Xi' = dPE_i/dq - dKE_i/dq                         Xi(0) = -[I_i* qd](0)
        xi' = [u; 0] - passive - f_k + Mdot_k qd          xi(0) = M_k(q0) qd0
        Z0  = [I_i* qd] + Xi,          U = xi - M_k qd

    so Z0(0) = U(0) = 0 and no acceleration is needed. ``u`` is the applied joint-side input (N m), passive
    the known arm's [D theta_d + Kc theta; K beta + D_s beta_d].

    ``backend``: the kernels of :meth:`terms`. ``"auto"`` (default): Pinocchio (:class:`_PinocchioArm`: I*,
    f, dI*/dt = C + C' and the payload frame's local Jacobian and its rate from one set of calls) when the
    ``fast`` extra is installed and the model is lumped, else ``"lagrange"``: plant.lagrange's kernels and the
    numpy kinematics of :class:`PayloadRegressor` sharing one kinematics pass. Both give the same terms to
    round-off; :attr:`backend_name` tells which one is in use.
    """

    def __init__(self, known: RobotDescription | Model | Dynamics, backend: str = "auto"):
        # Dynamics is kept for the model and the passive forces only.
        dyn = known if isinstance(known, Dynamics) else Dynamics(known, backend="lagrange")
        self.dynamics = dyn
        self.model = dyn.model
        self.data = self.model.create_data()
        self.payload = PayloadRegressor(self.model)
        self.nq, self.nt = self.model.nq, self.model.n_theta
        arm = np.zeros(self.nq)
        arm[: self.nt] = self.model.armature
        self._armature = np.diag(arm)
        self._mdot_constants = _mdot_constants(self.model)
        self._pin = _pinocchio_arm(self.model, self.payload, backend)
        self.backend_name = "lagrange" if self._pin is None else "pinocchio"
        # passive(q, qd) = passive_map @ [q; qd] (the same forces as Dynamics.passive_forces, motors folded)
        n, nt = self.nq, self.nt
        pm = np.zeros((n, 2 * n))
        m = self.model
        pm[:nt, :nt] = np.diag(m.Kc)
        pm[:nt, n:n + nt] = np.diag(m.Dm)
        pm[nt:, nt:n] = m.K
        pm[nt:, n + nt:] = m.structural_damping
        self.passive_map = pm

    def terms(self, q, qd) -> ArmTerms:
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        pl = self.payload
        if self._pin is not None:
            M, f, C, T, P, K4 = self._pin(q, qd)
            M += self._armature
            Md = C + C.T
            kin, Y0, momentum, integrand = pl._from_stacked(T, P, K4, qd)
        else:
            M, f = lagrange.mass_and_nle(self.model, self.data, q, qd)  # one kinematics pass, shared below
            M = M + self._armature
            Md = mass_matrix_dot(self.model, self.data, qd, self._mdot_constants)
            kin = pl.from_data(self.data, qd)
            Y0, momentum, integrand = pl.basis_terms(kin)
        return ArmTerms(q.copy(), qd.copy(), M, f, Md, Md @ qd, M @ qd, kin, Y0, momentum, integrand)

    def passive(self, q, qd) -> np.ndarray:
        return self.dynamics.passive_forces(q, qd, motors=True)

    def initial_integrals(self, terms: ArmTerms) -> tuple[np.ndarray, np.ndarray]:
        """(Xi(0), xi(0)) making Z0(0) = U(0) = 0 at the initial state."""
        return -terms.momentum, terms.Mqd.copy()

    def rates(self, terms: ArmTerms, u_applied, passive) -> tuple[np.ndarray, np.ndarray]:
        """(Xi', xi') from the terms (possibly held), the applied input and the passive forces."""
        gen = np.zeros(self.nq)
        gen[: self.nt] = u_applied
        return terms.integrand, gen - passive - terms.f + terms.Mdot_qd

    @staticmethod
    def outputs(terms: ArmTerms, Xi, xi) -> tuple[np.ndarray, np.ndarray]:
        """(Z0, U) at the terms' state from the running integrals."""
        return terms.momentum + Xi, xi - terms.Mqd

    @property
    def state_integrand_size(self) -> int:
        """Length of :meth:`state_integrand`: nq x 10 (Xi') + nq (the state part of xi') + 1 (a clock)."""
        return self.nq * N_PARAMS + self.nq + 1

    def state_integrand(self, x: np.ndarray) -> np.ndarray:
        """The parts of (Xi', xi') that are functions of the arm's state x = [q; qd] alone, and 1:

            [vec(dPE_i/dq - dKE_i/dq);  Mdot_k qd - f_k - passive_k;  1]

        xi' = [u; 0] + (the second block): only the controller's own, piecewise-constant command u is left
        out. A plant integrating this alongside its state (fmus/slaves/plant.py, ``regression_integrals``)
        gives the controller the running integrals of Z0 and U to the plant's own order, where a sampled
        controller could only hold the integrand over its sample (a left-endpoint rule against forces the
        plant applies continuously: with the Ch. 6 motor damping, ~(h/2) D theta_dot per sample). The
        trailing 1 integrates to the elapsed time, which tells a controller whether the integrals reach it.
        """
        n = self.nq
        k = n * N_PARAMS
        out = np.empty(self.state_integrand_size)
        if self._pin is not None:  # the same quantities as terms() gives, from what they need only
            self._pin.integrand_into(x, out, self.payload.ghat, self.passive_map)
            return out
        S = self.terms(x[:n], x[n:])
        out[:k] = S.integrand.ravel()
        out[k:k + n] = S.Mdot_qd - S.f
        out[k:k + n] -= self.passive_map @ x
        out[-1] = 1.0
        return out
