"""Forward kinematics and kinematic influence coefficients (report Ch. 2, eqs 2.8-2.21, Tables 2.1-2.4).

* ``forward_kinematics`` places every segment frame and computes, for every motion entry (a coordinate
  acting through a segment), its world screw: rotation axis w and the linear velocity field at the origin
  v0, so a point x moves with v0 + w x x per unit rate.
* ``g_functions`` fills the first-order influence coefficients of every body's centre of mass:
  TG columns (Table 2.1: S x r for R, S for P, 0 for distal joints) and RG columns (Table 2.2: S or 0).
* ``h_functions`` returns the second-order coefficients TH, RH (Tables 2.3-2.4) explicitly, by the compact
  rule of models-ch2-4.md §1.4: (TH)_ki = w_a x TG_b with a the more proximal and b the more distal of
  (k, i); (RH)_ki = w_k x w_i for k strictly proximal to i. The dynamics never form H: the contraction
  qdot' H qdot is computed directly in :func:`bias_accelerations`.

Arrays are batched over bodies (einsum), per design §3.2; the only Python loop is the frame recursion.
"""
from __future__ import annotations

import math
import threading
import weakref

import numpy as np

from .model import Data, Model


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def cross3(a: np.ndarray, b: np.ndarray, axis: int = -1) -> np.ndarray:
    """a x b along ``axis`` (which must have length 3), broadcasting the rest.

    numpy.cross spends tens of microseconds in axis bookkeeping per call; the dynamics call it a dozen
    times per evaluation, so the components are written out.
    """
    if axis == 1:
        a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
        b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    elif axis == -1:
        a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
        b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    else:
        a0, a1, a2 = np.moveaxis(a, axis, 0)
        b0, b1, b2 = np.moveaxis(b, axis, 0)
    return np.stack((a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0), axis=axis)


def _cross_vec(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))


_EYE = np.eye(3)


def screw_exp(w: np.ndarray, u: np.ndarray, q: float, k=None, k2=None, nw=None) -> tuple[np.ndarray, np.ndarray]:
    """Rigid motion exp(q [w; u]) of a twist with angular part w and origin velocity u (Rodrigues).

    ``k`` = skew(w/|w|), ``k2`` = k @ k and ``nw`` = |w| may be passed precomputed (the model stores them).
    """
    if nw is None:
        nw = math.sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2])
    if nw == 0.0:
        return _EYE, q * u
    if k is None:
        k = _skew(w / nw)
        k2 = k @ k
    th = q * nw
    s, c = math.sin(th), math.cos(th)
    R = _EYE + s * k + (1.0 - c) * k2
    if not (u[0] or u[1] or u[2]):
        return R, np.zeros(3)
    V = q * _EYE + ((1.0 - c) / nw) * k + ((th - s) / nw) * k2
    return R, V @ u


_I1 = np.array([1, 2, 0])  # cyclic index pairs: (a x b)_j = a[I1_j] b[I2_j] - a[I2_j] b[I1_j]
_I2 = np.array([2, 0, 1])


def _cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise a x b of (n, 3) arrays (two fancy gathers each instead of numpy.cross's bookkeeping)."""
    return a[:, _I1] * b[:, _I2] - a[:, _I2] * b[:, _I1]


def _skew_generator() -> np.ndarray:
    """G (3, 9) with skew(p).ravel() = p @ G, skew(p) = [[0, -p2, p1], [p2, 0, -p0], [-p1, p0, 0]]."""
    g = np.zeros((3, 3, 3))
    for k in range(3):
        g[k] = _skew(np.eye(3)[k])
    return g.reshape(3, 9)


_SKEW_G = _skew_generator()
# vee as one product: vee(C) = C.reshape(b, 9) @ _VEE (entries +-1 and 0: the same differences, exactly)
_VEE = np.zeros((9, 3))
_VEE[3 * _I1 + _I2, np.arange(3)] = 1.0
_VEE[3 * _I2 + _I1, np.arange(3)] = -1.0


def _skews(p: np.ndarray) -> np.ndarray:
    """Batched skew(p) (n, 3, 3) of rows p (n, 3), by one product with the generator."""
    return (p @ _SKEW_G).reshape(-1, 3, 3)


def _vee(C: np.ndarray) -> np.ndarray:
    """For a stack C (b, 3, 3) the vector (b, 3) with vee(C)_j = C[I1_j, I2_j] - C[I2_j, I1_j].

    With C = A B' for A, B (b, 3, n): vee(C) = sum_i A[:, :, i] x B[:, :, i], the sum of column cross
    products in one batched matmul.
    """
    return C.reshape(-1, 9) @ _VEE


def forward_kinematics(model: Model, data: Data, q: np.ndarray) -> Data:
    """Frames of every segment and world screws of every motion entry at configuration q.

    Batched (design §3.2): the local transforms of all segments at once (Rodrigues on vectors of sin/cos,
    constants of :meth:`plant.model.Model._precompute_kinematics`), one 4 x 4 product per segment in the
    frame recursion, then the world screws of all entries and the body poses at once. Counted in numpy calls
    (each ~0.3-1 us, far above its arithmetic at these sizes): the Rodrigues coefficients are written into
    Data's work array by ufuncs with ``out=``, the local transforms by one product into Data.Tl.
    """
    q = np.asarray(q, dtype=float)
    Tw, Tl = data.Tw, data.Tl
    ss = model.screw_segment
    S = len(ss)
    if S:
        coef, th = data.fk_coef, data.fk_theta  # coef[:, 0] = (1, sin th, 1 - cos th, q, th - sin th)
        qs, sn, omc = coef[:, 0, 3], coef[:, 0, 1], coef[:, 0, 2]
        q.take(model.screw_coord, out=qs, mode="clip")  # valid indices: no bounds buffer (method: no wrapper)
        np.multiply(qs, model.screw_nw, out=th)
        np.sin(th, out=sn)
        np.cos(th, out=omc)
        np.subtract(1.0, omc, out=omc)
        np.subtract(th, sn, out=coef[:, 0, 4])
        if model.all_screws:
            np.matmul(coef, model.screw_local_basis16, out=Tl.reshape(S, 1, 16))
        else:
            Tl[ss] = (coef @ model.screw_local_basis16).reshape(S, 4, 4)
    ps = model.points_segment
    if len(ps):  # translation p0 + R0 T q of the quadrature points
        Tl[ps, :3, 3] = model.points_p0 + (model.points_R0T @ q[model.points_coords][:, :, None])[:, :, 0]
    dot = np.dot  # 2-D products with out=: np.dot's fixed cost is ~0.6 us below np.matmul's (same BLAS call)
    for parent, local, out in data.fk_steps:
        dot(parent, local, out=out)
    lp = model.leaf_points
    if len(lp):
        Tw[lp] = Tw[model.leaf_points_parent_slot] @ Tl[lp]

    ew, ev = data.entry_w, data.entry_v0
    if S:  # world screw of each screw entry from its segment's frame: w = R w, v0 = R u - w x p = R u + [p x] w
        Ts = Tw[:S] if model.all_screws else Tw[ss]
        X = Ts[:, :3, :3] @ model.screw_wu
        v0 = X[:, :, 1] + (_skews(Ts[:, :3, 3]) @ X[:, :, :1])[:, :, 0]
        if model.all_screws:
            ew[:S] = X[:, :, 0]
            ev[:S] = v0
        else:
            ew[model.screw_entry] = X[:, :, 0]
            ev[model.screw_entry] = v0
    if len(model.points_entry):  # points entries translate only: w = 0, v0 = Rp R0 T[:, col]
        Rp = Tw[model.points_entry_parent_slot, :3, :3]
        ev[model.points_entry] = (Rp @ model.points_entry_R0T)[:, :, 0]
    Tb = Tw[model.body_segment]
    data.body_R = Tb[:, :3, :3]
    data.body_x = (Tb @ model.body_com_h)[:, :3, 0]  # R c + p in one homogeneous product
    data.q = q
    return data


def g_functions(model: Model, data: Data) -> Data:
    """First-order influence coefficients of every body CoM (Tables 2.1-2.2), shape (bodies, 3, nq).

    One gather of the entry screws per (body, axis, coordinate) straight into the (b, 3, nq) layout (the
    extra zero row standing for coordinates that do not move the body): RG = w, and TG = v0 + w x x
    = v0 + skew(-x) w, one batched product. Both are C-contiguous, so the dynamics reshape them for free.
    """
    idx = model.g_flat_index
    RG = data.entry_w.reshape(-1)[idx]  # (b, 3, nq)
    TG = _skews(-data.body_x) @ RG
    TG += data.entry_v0.reshape(-1)[idx]
    data.RG, data.TG = RG, TG
    return data


def kinematics(model: Model, data: Data, q: np.ndarray) -> Data:
    """Forward kinematics followed by the G functions."""
    forward_kinematics(model, data, q)
    return g_functions(model, data)


def h_functions(model: Model, data: Data) -> tuple[np.ndarray, np.ndarray]:
    """Second-order influence coefficients TH, RH of every body CoM, shape (bodies, 3, nq, nq).

    (H)_{ki} = d(G)_i / d q_k (models-ch2-4.md A4). TH is symmetric in (k, i); RH is strictly upper
    triangular in path order (lines 551-553).
    """
    TG, RG, prox = data.TG, data.RG, model.proximal
    nb, _, nq = TG.shape
    # pairwise cross products w_k x TG_i and w_k x w_i: (b, 3, k, i)
    wk = RG[:, :, :, None]
    cross_wt = np.cross(wk, TG[:, :, None, :], axis=1)  # not on the hot path: clarity over speed
    cross_ww = np.cross(wk, RG[:, :, None, :], axis=1)
    P = prox[:, None, :, :]
    PT = np.transpose(prox, (0, 2, 1))[:, None, :, :]
    diag = np.eye(nq, dtype=bool)[None, None, :, :] & model.body_mask[:, None, None, :]
    TH = np.where(P | diag, cross_wt, 0.0) + np.where(PT, np.transpose(cross_wt, (0, 1, 3, 2)), 0.0)
    RH = np.where(P, cross_ww, 0.0)
    return TH, RH


def bias_accelerations(model: Model, data: Data, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """qdot' TH qdot and qdot' RH qdot for every body (eqs 2.13, 2.20) without forming H.

    With W_i = sum over k proximal to i of qdot_k w_k (angular velocity of the frame coordinate i is
    carried by), the compact rule gives  qd'TH qd = sum_i qd_i (2 W_i + qd_i w_i) x TG_i  and
    qd'RH qd = sum_i qd_i W_i x w_i.
    """
    TG, RG = data.TG, data.RG
    RGqd = RG * qd  # (b, 3, k): w_k qd_k
    U = model.chain_proximal
    if U is None:
        W = RGqd @ model.proximal_f  # (b, 3, i): sum over k proximal to i
    else:  # a chain: one proximal matrix for every body (plant.model), one 2-D product
        W = np.dot(RGqd.reshape(-1, U.shape[0]), U).reshape(RGqd.shape)
    # sum_i qd_i A_i x B_i = vee((A qd) B') as one batched (3 x nq)(nq x 3) product per body
    A = 2.0 * W
    A += RGqd
    A *= qd
    aT = _vee(A @ TG.transpose(0, 2, 1))  # methods, not np.transpose: no Python wrapper per call
    W *= qd
    aR = _vee(W @ RG.transpose(0, 2, 1))
    return aT, aR


def tool_pose(model: Model, data: Data) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation of the tool point (after forward_kinematics)."""
    R = data.R[model.tool_segment]
    return data.p[model.tool_segment] + R @ model.tool_point, R


def tool_jacobian(model: Model, data: Data) -> tuple[np.ndarray, np.ndarray]:
    """Translational and rotational Jacobians (3 x nq) of the tool point (after forward_kinematics)."""
    x, _ = tool_pose(model, data)
    nq = model.nq
    JT = np.zeros((3, nq))
    JR = np.zeros((3, nq))
    s = model.tool_segment
    e_of_seg = {}
    for e, (seg, c, _) in enumerate(model.entries):
        e_of_seg.setdefault(seg, []).append((e, c))
    while s >= 0:
        for e, c in e_of_seg.get(s, []):
            JR[:, c] = data.entry_w[e]
            JT[:, c] = data.entry_v0[e] + _cross_vec(data.entry_w[e], x)
        s = model.segments[s].parent
    return JT, JR


_WORK = threading.local()


def _work_data(model: Model) -> Data:
    """A Data of ``model`` for the convenience functions below, one per thread and model (creating one per
    call cost as much as the forward kinematics itself)."""
    cache = getattr(_WORK, "data", None)
    if cache is None:
        cache = _WORK.data = weakref.WeakKeyDictionary()
    data = cache.get(model)
    if data is None:
        data = cache[model] = model.create_data()
    return data


def tip_position(model: Model, q: np.ndarray, data: Data | None = None) -> np.ndarray:
    data = data or _work_data(model)
    forward_kinematics(model, data, q)
    return tool_pose(model, data)[0]


def tip_velocity(model: Model, q: np.ndarray, qd: np.ndarray, data: Data | None = None) -> np.ndarray:
    data = data or _work_data(model)
    forward_kinematics(model, data, q)
    JT, _ = tool_jacobian(model, data)
    return JT @ np.asarray(qd, dtype=float)
