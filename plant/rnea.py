"""Recursive Newton-Euler (RNEA) and composite-rigid-body (CRBA) dynamics of the compiled segment tree.

This is the second, independent dynamics path of design §3.2. It works in spatial-vector algebra
(Featherstone, *Rigid Body Dynamics Algorithms*, Springer 2008: ch. 2 for spatial vectors, Plücker
transforms and the cross operators; ch. 5 for RNEA, Table 5.1; ch. 6 for CRBA, Table 6.2), with every
quantity expressed in the local frame of its segment, 6-vectors ordered [angular; linear]. It shares no
code with :mod:`plant.kinematics` / :mod:`plant.lagrange` (no G or H functions, no world-frame screws):
only the compiled :class:`plant.model.Model` (segments, bodies) is common. The report's own
"Newton-Euler analogue" (eqs 2.50-2.60) is a Jacobian-transpose projection that it shows equal to the
Lagrange form (2.48); the recursive algorithms here must agree with both, which the tests check.

Segments (see :mod:`plant.model`):

* ``screw``: child frame = placed frame * exp(q [w; u]). The exponential of a constant twist commutes with
  the twist, so the motion subspace S = [w; u] is constant in the child frame and the velocity-product
  term is the usual c_J = v x S qd (RBDA §4.4, §5.3);
* ``points``: the placed frame translated by T q (no rotation), a multi-DOF joint with constant motion
  subspace columns [0; T[:, k]] in the child frame.

A coordinate may be carried by several segments on different branches (an assumed mode moves its link's
quadrature points *and* the distal tip screw): each segment has a motion-subspace block ``Sq`` of shape
(6, nq) whose columns are zero except for its own coordinates, so the joint velocity is Sq qd, the
generalized force is sum over segments of Sq' f, and the CRBA sums over every (segment, ancestor-or-self)
pair. Gravity enters by the standard trick a_base = -gravity (RBDA §5.3).

Speed (design §3.2): all joint transforms, joint velocities, spatial-inertia products and cross products
are batched over segments; only the inherently sequential tree recursions loop in Python, one 6x6 (or
12x12) product per segment. When a tree has many leaf segments (notably the quadrature points of flexible
links) the leaves leave the loops and are done in one batched step after the forward and before the
backward recursions. Forward dynamics of a 9-coordinate chain (mass_and_nle + solve) takes ~0.15 ms.

Public functions: :func:`rnea`, :func:`nonlinear_effects`, :func:`gravity_forces`, :func:`crba` and
:func:`mass_and_nle` (both at one pass, for forward dynamics). All are tree terms only: no springs,
damping or rotor inertia, which :mod:`plant.dynamics` adds for every backend alike.
"""
from __future__ import annotations

import weakref

import numpy as np

from .model import Model

__all__ = ["rnea", "nonlinear_effects", "gravity_forces", "crba", "mass_and_nle"]


# --------------------------------------------------------------------------------- spatial operators
def _skew_generators() -> np.ndarray:
    """G3 (3, 9): skew(p).ravel() == p @ G3."""
    g = np.zeros((3, 3, 3))
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        g[k] = [[0.0, -e[2], e[1]], [e[2], 0.0, -e[0]], [-e[1], e[0], 0.0]]
    return g.reshape(3, 9)


def _crm_generators() -> np.ndarray:
    """G6 (6, 36): crm(v).ravel() == v @ G6, crm([w; v]) = [[w x, 0], [v x, w x]] (RBDA eq 2.31)."""
    s = _skew_generators().reshape(3, 3, 3)
    g = np.zeros((6, 6, 6))
    for k in range(3):
        g[k, :3, :3] = s[k]
        g[k, 3:, 3:] = s[k]
        g[k + 3, 3:, :3] = s[k]
    return g.reshape(6, 36)


_SKEW = _skew_generators()
_MIN_BATCHED_LEAVES = 4
_CRM = _crm_generators()


def _skew(p: np.ndarray) -> np.ndarray:
    """Batched 3x3 cross-product matrices of p (n, 3)."""
    return (p @ _SKEW).reshape(-1, 3, 3)


def _crm(v: np.ndarray) -> np.ndarray:
    """Batched motion cross-product matrices v x (n, 6, 6); the force operator is v x* = -crm(v)'."""
    return (v @ _CRM).reshape(-1, 6, 6)


def _rodrigues_coefficients(th: np.ndarray, careful: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sin(t)/t, (1 - cos t)/t^2 and (t - sin t)/t^3, accurate for every t.

    The first two are evaluated in forms without cancellation (the second as sinc(t/2)^2 / 2); the third
    is replaced by its Taylor series for |t| < 0.1 where ``careful`` (the segments whose W^2 u is non-zero,
    the only ones that use it).
    """
    zero = th == 0.0
    ts = th + zero  # 1 where t == 0: keeps the divisions finite, the values are fixed below
    s = np.sin(ts)
    h = np.sin(0.5 * ts) / (0.5 * ts)
    sinc = np.where(zero, 1.0, s / ts)
    a = np.where(zero, 0.5, 0.5 * h * h)
    b = (ts - s) / (ts * ts * ts)
    small = careful & (np.abs(th) < 0.1)
    if small.any():
        t2 = th[small] ** 2
        b[small] = 1.0 / 6.0 - t2 / 120.0 * (1.0 - t2 / 42.0 * (1.0 - t2 / 72.0 * (1.0 - t2 / 110.0)))
    return sinc, a, b


def _spatial_inertia(mass: float, com: np.ndarray, inertia: np.ndarray) -> np.ndarray:
    """6x6 spatial inertia about the frame origin of a body with CoM c and inertia Ic about it (RBDA 2.63)."""
    cx = np.array([[0.0, -com[2], com[1]], [com[2], 0.0, -com[0]], [-com[1], com[0], 0.0]])
    out = np.zeros((6, 6))
    out[:3, :3] = inertia + mass * cx @ cx.T
    out[:3, 3:] = mass * cx
    out[3:, :3] = mass * cx.T
    out[3:, 3:] = mass * np.eye(3)
    return out


# ------------------------------------------------------------------------------ per-model constants
class _Tree:
    """Constant arrays of one model, compiled once (cached per Model object)."""

    def __init__(self, model: Model):
        segs = model.segments
        ns, nq = len(segs), model.nq
        self.ns, self.nq = ns, nq
        # Parents; -1 (the base) indexes the extra last row of the (ns + 1)-row work arrays.
        parent = np.array([s.parent for s in segs], dtype=int)
        if np.any(parent >= np.arange(ns)):
            raise ValueError("plant.rnea needs segments listed parents first (a topological order)")
        self.parent = parent
        has_child = np.zeros(ns, dtype=bool)
        has_child[parent[parent >= 0]] = True
        # Leaves (notably the quadrature points of flexible links) are done in one batched step when there
        # are enough of them to pay for the fancy indexing; the other segments in the Python recursions.
        leaves = np.flatnonzero(~has_child)
        if len(leaves) < _MIN_BATCHED_LEAVES:
            leaves = leaves[:0]
        looped = np.setdiff1d(np.arange(ns), leaves)  # sorted: still parents first
        self.loop = [(int(i), int(parent[i])) for i in looped]
        self.loop_rev = self.loop[::-1]
        self.leaves = leaves
        self.leaf_parent = parent[leaves]
        # incidence (ns + 1, n_leaves) of leaves into their parents; row ns is the base
        inc = np.zeros((ns + 1, len(leaves)))
        inc[self.leaf_parent, np.arange(len(leaves))] = 1.0
        self.leaf_incidence = inc

        # Joint motion in the placed frame, with the placement folded in: child-in-parent
        # R = R0 + c1 R0 W + c2 R0 W^2 and p = p0 + qs R0 u + c2 R0 W u + c3 R0 W^2 u + R0 T q.
        R0 = np.array([s.R0 for s in segs], dtype=float).reshape(ns, 3, 3)
        p0 = np.array([s.p0 for s in segs], dtype=float).reshape(ns, 3)
        screw = np.array([s.kind == "screw" for s in segs])
        w = np.array([s.w if s.kind == "screw" else np.zeros(3) for s in segs], dtype=float).reshape(ns, 3)
        u = np.array([s.u if s.kind == "screw" else np.zeros(3) for s in segs], dtype=float).reshape(ns, 3)
        W = _skew(w)
        W2 = W @ W
        self.coord = np.array([s.coords[0] if s.kind == "screw" else 0 for s in segs], dtype=int)
        self.is_screw = screw.astype(float)
        self.nw = np.linalg.norm(w, axis=1)
        self.R0, self.p0 = R0, p0
        self.R0W, self.R0W2 = R0 @ W, R0 @ W2
        self.R0u = np.einsum("sij,sj->si", R0, u)
        self.R0Wu = np.einsum("sij,sj->si", self.R0W, u)
        self.R0W2u = np.einsum("sij,sj->si", self.R0W2, u)
        self.careful = np.linalg.norm(self.R0W2u, axis=1) > 0.0
        Tq = np.zeros((ns, 3, nq))
        Sq = np.zeros((ns, 6, nq))
        for i, s in enumerate(segs):
            if s.kind == "screw":
                Sq[i, :3, s.coords[0]] += s.w
                Sq[i, 3:, s.coords[0]] += s.u
            elif s.kind == "points":
                for col, c in enumerate(s.coords):
                    Tq[i, :, c] += s.T[:, col]
                    Sq[i, 3:, c] += s.T[:, col]
            else:
                raise ValueError(f"plant.rnea: unknown segment kind {s.kind!r} ({s.label})")
        self.R0T = R0 @ Tq  # (ns, 3, nq)
        self.has_points = bool(np.any(Tq))
        self.Sq = Sq
        self.Sq_flat = Sq.reshape(ns * 6, nq)

        # Spatial inertia of every segment (sum of its bodies), segment frame; row ns: the base.
        I = np.zeros((ns + 1, 6, 6))
        for b in model.bodies:
            I[b.segment] += _spatial_inertia(b.mass, np.asarray(b.com, float), np.asarray(b.inertia, float))
        self.I = I[:ns]
        self.I_ext = I
        self.gravity = np.asarray(model.gravity, dtype=float)

    # ---------------------------------------------------------------------------------- transforms
    def transforms(self, q: np.ndarray) -> np.ndarray:
        """Plücker motion transforms child <- parent, X = [[E, 0], [-E p x, E]] (RBDA eq 2.24), (ns, 6, 6)."""
        qs = q[self.coord] * self.is_screw
        sinc, a, b = _rodrigues_coefficients(qs * self.nw, self.careful)
        c1, c2 = qs * sinc, qs * qs * a
        c3 = qs * qs * qs * b
        R = self.R0 + c1[:, None, None] * self.R0W + c2[:, None, None] * self.R0W2
        p = self.p0 + qs[:, None] * self.R0u + c2[:, None] * self.R0Wu + c3[:, None] * self.R0W2u
        if self.has_points:
            p = p + self.R0T @ q
        E = R.transpose(0, 2, 1)
        X = np.zeros((self.ns, 6, 6))
        X[:, :3, :3] = E
        X[:, 3:, 3:] = E
        X[:, 3:, :3] = -E @ _skew(p)
        return X


_CACHE: "weakref.WeakKeyDictionary[Model, _Tree]" = weakref.WeakKeyDictionary()


def _tree(model: Model) -> _Tree:
    tree = _CACHE.get(model)
    if tree is None:
        tree = _CACHE[model] = _Tree(model)
    return tree


def _vec(x, n: int, name: str) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {x.shape}")
    return x


# ----------------------------------------------------------------------------------------- passes
def _rnea_pass(tree: _Tree, X: np.ndarray, qd: np.ndarray, qdd: np.ndarray, gravity: bool) -> np.ndarray:
    ns = tree.ns
    lv = tree.leaves
    vJ = (tree.Sq_flat @ qd).reshape(ns, 6)  # joint velocities S qd, child frames
    aJ = (tree.Sq_flat @ qdd).reshape(ns, 6)
    # Forward pass on z = [v; a] (RBDA Table 5.1): v_i = X_i v_p + vJ_i and
    # a_i = X_i a_p + aJ_i + v_i x vJ_i = X_i a_p - (vJ_i x) X_i v_p + aJ_i, i.e. z_i = Y_i z_p + [vJ; aJ].
    Y = np.zeros((ns, 12, 12))
    Y[:, :6, :6] = X
    Y[:, 6:, 6:] = X
    Y[:, 6:, :6] = -_crm(vJ) @ X
    bz = np.concatenate([vJ, aJ], axis=1)
    z = np.zeros((ns + 1, 12))
    if gravity:
        z[ns, 9:] = -tree.gravity  # a_base = -g: gravity as a fictitious upward base acceleration
    for i, p in tree.loop:
        z[i] = Y[i] @ z[p] + bz[i]
    if len(lv):
        z[lv] = (Y[lv] @ z[tree.leaf_parent][:, :, None])[:, :, 0] + bz[lv]
    v, a = z[:ns, :6], z[:ns, 6:]
    # Body forces f_i = I_i a_i + v_i x* I_i v_i, with v x* = -crm(v)'.
    I = tree.I
    h = (I @ v[:, :, None])
    f = np.zeros((ns + 1, 6))
    f[:ns] = (I @ a[:, :, None] - _crm(v).transpose(0, 2, 1) @ h)[:, :, 0]
    # Backward pass: f_p += X_i' f_i (leaves batched first; the base row collects the reaction).
    if len(lv):
        f += tree.leaf_incidence @ (f[lv][:, None, :] @ X[lv])[:, 0]
    for i, p in tree.loop_rev:
        f[p] += f[i] @ X[i]
    # tau_c = sum over every segment carrying coordinate c of S' f.
    return f[:ns].reshape(-1) @ tree.Sq_flat


def _crba_pass(tree: _Tree, X: np.ndarray) -> np.ndarray:
    ns, nq = tree.ns, tree.nq
    Sq = tree.Sq
    lv = tree.leaves
    # Composite inertias (RBDA Table 6.2): Ic_p += X_i' Ic_i X_i (leaves batched first).
    Ic = tree.I_ext.copy()
    if len(lv):
        Xl = X[lv]
        Ic += (tree.leaf_incidence @ (Xl.transpose(0, 2, 1) @ Ic[lv] @ Xl).reshape(len(lv), 36)).reshape(ns + 1, 6, 6)
    for i, p in tree.loop_rev:
        Xi = X[i]
        Ic[p] += Xi.T @ Ic[i] @ Xi
    # Motion subspaces of segment i and all its ancestors, in frame i (the local Jacobian of segment i):
    # K_i = X_i K_p + Sq_i; J_i = K_i - Sq_i holds the strict ancestors only.
    K = np.zeros((ns + 1, 6, nq))
    for i, p in tree.loop:
        K[i] = X[i] @ K[p] + Sq[i]
    if len(lv):
        K[lv] = X[lv] @ K[tree.leaf_parent] + Sq[lv]
    # M = sum_i Sq_i' Ic_i Sq_i + (Sq_i' Ic_i J_i + J_i' Ic_i Sq_i): the Table 6.2 inner loop that carries
    # F = Ic_i S_i to every ancestor j and projects it on S_j, summed per coordinate. With F_i = Ic_i Sq_i and
    # G_i = J_i + Sq_i / 2, M = sum_i (F_i' G_i + G_i' F_i).
    F = Ic[:ns] @ Sq
    G = K[:ns] - 0.5 * Sq
    Mh = F.reshape(ns * 6, nq).T @ G.reshape(ns * 6, nq)
    return Mh + Mh.T


# ------------------------------------------------------------------------------------- public API
def rnea(model: Model, q, qd, qdd, gravity: bool = True) -> np.ndarray:
    """Inverse dynamics of the tree, tau = M(q) qdd + c(q, qd) (+ g(q) when ``gravity``), shape (nq,).

    Recursive Newton-Euler (RBDA Table 5.1) over ``model.segments``; no springs, damping or rotor inertia.
    """
    tree = _tree(model)
    n = tree.nq
    q, qd, qdd = _vec(q, n, "q"), _vec(qd, n, "qd"), _vec(qdd, n, "qdd")
    return _rnea_pass(tree, tree.transforms(q), qd, qdd, gravity)


def nonlinear_effects(model: Model, q, qd) -> np.ndarray:
    """Coriolis, centrifugal, gyroscopic and gravity terms f(q, qd) = rnea(q, qd, 0) (the tree part of 3.33)."""
    tree = _tree(model)
    n = tree.nq
    q, qd = _vec(q, n, "q"), _vec(qd, n, "qd")
    return _rnea_pass(tree, tree.transforms(q), qd, np.zeros(n), True)


def gravity_forces(model: Model, q) -> np.ndarray:
    """Generalized gravity forces g(q) = rnea(q, 0, 0)."""
    tree = _tree(model)
    n = tree.nq
    z = np.zeros(n)
    return _rnea_pass(tree, tree.transforms(_vec(q, n, "q")), z, z, True)


def crba(model: Model, q) -> np.ndarray:
    """Joint-space inertia matrix I*(q) of the tree (RBDA Table 6.2), symmetric (nq, nq); no rotor inertia."""
    tree = _tree(model)
    return _crba_pass(tree, tree.transforms(_vec(q, tree.nq, "q")))


def mass_and_nle(model: Model, q, qd) -> tuple[np.ndarray, np.ndarray]:
    """(crba(q), nonlinear_effects(q, qd)) sharing one set of joint transforms (for forward dynamics)."""
    tree = _tree(model)
    n = tree.nq
    q, qd = _vec(q, n, "q"), _vec(qd, n, "qd")
    X = tree.transforms(q)
    return _crba_pass(tree, X), _rnea_pass(tree, X, qd, np.zeros(n), True)
