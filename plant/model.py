"""Compile a :class:`~plant.description.RobotDescription` into the kinematic tree the algorithms use.

Every generalized coordinate moves a *segment* of a tree of frames (report §3.2: "the compliant arm is then
kinematically a rigid serial chain", lines 1061-1063; and §3.1 for assumed modes):

* ``screw`` segments carry one coordinate and move by the exponential of a constant twist (w, u) given in
  the segment's *placed* frame (after its fixed placement R0, p0 in the parent frame): actual joints
  (R: w = axis; P: u = axis), joint springs (collinear with their joint), link springs (translation along or
  rotation about an axis through a point: u = o x w), and the tip motion of each assumed mode (the tip
  deflection phi(L) e and slope phi'(L) about the bending axis, through the tip point; report eqs 3.14-3.19
  with an exact rotation in place of the first-order W);
* ``points`` segments carry the quadrature points of a flexible link (report recipe §2.2, steps 1-2): a
  point at r_g on the neutral axis translated by sum_i beta_i phi_i(r_g) e_i; no rotation.

Because every segment's motion is an exponential of a twist carried rigidly by its ancestors, the influence
coefficients obey the compact rule of models-ch2-4.md §1.4 exactly: the H column pair (k, i) is the rotation
axis of the more proximal coordinate crossed with the G column of the more distal one. :mod:`plant.kinematics`
and :mod:`plant.lagrange` use this; :mod:`plant.rnea` walks the same tree with spatial algebra.

The model is immutable; algorithms fill a :class:`Data` work object (Pinocchio's Model/Data split).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .description import RobotDescription
from .modes import mode_shapes


@dataclass(frozen=True)
class Segment:
    parent: int  # -1: base
    R0: np.ndarray  # placement rotation in the parent frame
    p0: np.ndarray  # placement translation in the parent frame
    kind: str  # "screw" or "points"
    coords: tuple[int, ...]  # one coordinate (screw) or the modes of a flexible link (points)
    w: np.ndarray  # screw: angular part (placed frame); points: zeros
    u: np.ndarray  # screw: linear velocity of the placed-frame origin per unit rate
    T: np.ndarray  # points: (3, m) translation per unit coordinate, placed frame; screw: (3, 0)
    label: str

    def __post_init__(self):
        # Precomputed Rodrigues factors of the screw's rotation axis (forward kinematics is the hot loop).
        nw = float(np.linalg.norm(self.w))
        k = np.zeros((3, 3))
        if nw > 0:
            a = self.w / nw
            k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        object.__setattr__(self, "nw", nw)
        object.__setattr__(self, "k", k)
        object.__setattr__(self, "k2", k @ k)


@dataclass(frozen=True)
class BodyRecord:
    segment: int
    mass: float
    com: np.ndarray  # in the segment frame
    inertia: np.ndarray  # about the CoM, segment-frame axes
    label: str


class Model:
    """The compiled tree: segments, bodies, stiffness, damping and actuator matrices, coordinate names."""

    def __init__(self, desc: RobotDescription):
        self.description = desc
        self.name = desc.name
        self.n_theta = desc.n_theta
        self.n_beta = desc.n_beta
        self.nq = self.n_theta + self.n_beta
        self.gravity = np.asarray(desc.gravity, dtype=float)
        self.joint_types = tuple(link.joint_type for link in desc.links)

        segments: list[Segment] = []
        bodies: list[BodyRecord] = []
        names = [f"theta[{j + 1}]" for j in range(self.n_theta)]
        labels = [f"joint {j + 1}" for j in range(self.n_theta)]
        beta_names: list[str] = []
        beta_labels: list[str] = []
        n_b = self.nq
        K = np.zeros((n_b, n_b))
        Ds = np.zeros((n_b, n_b))

        def new_beta(label: str) -> int:
            beta_names.append(f"beta[{len(beta_names) + 1}]")
            beta_labels.append(label)
            return self.n_theta + len(beta_names) - 1

        # Joint springs come first in beta (design: the Ch. 5 ordering); reserve their indices.
        joint_spring_index = {}
        for j, link in enumerate(desc.links):
            if link.joint_spring is not None:
                c = new_beta(f"joint {j + 1} spring")
                joint_spring_index[j] = c
                K[c, c] = link.joint_spring
                Ds[c, c] = link.joint_spring_damping

        zeros3 = np.zeros(3)
        frame = -1  # the segment whose frame children of the current link are placed in
        for j, link in enumerate(desc.links):
            axis = np.asarray(link.axis)
            w, u = (axis, zeros3) if link.joint_type == "R" else (zeros3, axis)
            segments.append(Segment(frame, np.asarray(link.placement_rotation), np.asarray(link.placement_translation),
                                    "screw", (j,), w.copy(), u.copy(), np.zeros((3, 0)), f"joint {j + 1}"))
            frame = len(segments) - 1
            if j in joint_spring_index:
                segments.append(Segment(frame, np.eye(3), zeros3.copy(), "screw", (joint_spring_index[j],),
                                        w.copy(), u.copy(), np.zeros((3, 0)), f"joint {j + 1} spring"))
                frame = len(segments) - 1
            link_frame = frame
            b = link.body
            if b.mass > 0 or np.any(np.asarray(b.inertia)):
                bodies.append(BodyRecord(link_frame, b.mass, np.asarray(b.com), np.asarray(b.inertia), f"link {j + 1}"))

            if link.flexible is not None:
                frame = self._add_flexible(j, link.flexible, link_frame, segments, bodies, K, Ds, new_beta)

            for k, spring in enumerate(link.springs):
                c = new_beta(spring.name or f"link {j + 1} spring {k + 1}")
                K[c, c] = spring.stiffness
                Ds[c, c] = spring.damping
                sa = np.asarray(spring.axis)
                if spring.kind == "translation":
                    sw, su = zeros3.copy(), sa.copy()
                else:
                    sw, su = sa.copy(), np.cross(np.asarray(spring.position), sa)
                segments.append(Segment(frame, np.eye(3), zeros3.copy(), "screw", (c,), sw, su,
                                        np.zeros((3, 0)), beta_labels[-1]))
                frame = len(segments) - 1

        last = desc.links[-1]
        if desc.payload is not None and (desc.payload.mass > 0 or np.any(np.asarray(desc.payload.inertia))):
            p = desc.payload
            bodies.append(BodyRecord(frame, p.mass, np.asarray(last.tip) + np.asarray(p.com),
                                     np.asarray(p.inertia), "payload"))
        self.tool_segment = frame
        self.tool_point = np.asarray(desc.tool if desc.tool is not None else last.tip, dtype=float)
        self.payload_body = next((i for i, br in enumerate(bodies) if br.label == "payload"), None)

        self.segments = tuple(segments)
        self.bodies = tuple(bodies)
        self.coordinate_names = tuple(names + beta_names)
        self.coordinate_labels = tuple(labels + beta_labels)
        self.K = K[self.n_theta:, self.n_theta:].copy()
        self.structural_damping = Ds[self.n_theta:, self.n_theta:].copy()

        # Actuators (eq 3.56): reflected inertia J, damping D, shaft stiffness Kc, input gain Kt.
        if desc.has_actuators:
            motors = desc.motors
            self.J = np.array([m.reflected_inertia for m in motors])
            self.Dm = np.array([m.reflected_damping for m in motors])
            self.Kc = np.array([m.reflected_stiffness for m in motors])
            self.Kt = np.array([m.voltage_gain for m in motors])
        else:
            self.J = self.Dm = self.Kc = self.Kt = np.zeros(self.n_theta)
        self.armature = self.J.copy() if desc.rotor_inertia else np.zeros(self.n_theta)

        self._precompute_paths()
        self._precompute_kinematics()

    # ---------------------------------------------------------------------------------- flexible links
    def _add_flexible(self, j, flex, link_frame, segments, bodies, K, Ds, new_beta) -> int:
        L = flex.length
        n = flex.n_modes
        coords: list[tuple[int, str]] = []
        for direction in flex.bending:
            for m in range(n):
                coords.append((new_beta(f"link {j + 1} mode {direction}{m + 1}"), direction))
        # Stiffness K_ab = int EI phi_a'' phi_b'' dr (eqs 3.27-3.29), exact Gauss quadrature.
        xs, ws = np.polynomial.legendre.leggauss(max(2 * n + 4, 12))
        s = 0.5 * (xs + 1.0)
        ws = 0.5 * ws
        _, _, d2 = mode_shapes(flex.shapes, n, s)
        k_block = (d2 * ws) @ d2.T / L**3
        for d_i, direction in enumerate(flex.bending):
            EI = flex.EI if direction == "y" or flex.EI_z is None else flex.EI_z
            idx = [c for c, dd in coords if dd == direction]
            K[np.ix_(idx, idx)] = EI * k_block
            Ds[np.ix_(idx, idx)] = flex.damping * EI * k_block

        e_dir = {"y": np.array([0.0, 1.0, 0.0]), "z": np.array([0.0, 0.0, 1.0])}
        slope_axis = {"y": np.array([0.0, 0.0, 1.0]), "z": np.array([0.0, -1.0, 0.0])}  # eq 3.8
        # Quadrature bodies along the neutral axis (report recipe, step 1).
        xq, wq = np.polynomial.legendre.leggauss(flex.quadrature_points)
        sq = 0.5 * (xq + 1.0)
        wq = 0.5 * wq
        phi_q, _, _ = mode_shapes(flex.shapes, n, sq)
        for g in range(flex.quadrature_points):
            T = np.zeros((3, len(coords)))
            for col, (c, direction) in enumerate(coords):
                T[:, col] = phi_q[col % n, g] * e_dir[direction]
            segments.append(Segment(link_frame, np.eye(3), np.array([sq[g] * L, 0.0, 0.0]), "points",
                                    tuple(c for c, _ in coords), np.zeros(3), np.zeros(3), T,
                                    f"link {j + 1} point {g + 1}"))
            bodies.append(BodyRecord(len(segments) - 1, flex.mass_per_length * L * wq[g], np.zeros(3),
                                     np.zeros((3, 3)), f"link {j + 1} point {g + 1}"))
        # Tip motion of each mode acting on everything distal (recipe step 3): a screw through the tip.
        phi1, dphi1, _ = mode_shapes(flex.shapes, n, np.array([1.0]))
        tip = np.array([L, 0.0, 0.0])
        frame = link_frame
        for col, (c, direction) in enumerate(coords):
            t = phi1[col % n, 0] * e_dir[direction]
            w = dphi1[col % n, 0] / L * slope_axis[direction]
            segments.append(Segment(frame, np.eye(3), np.zeros(3), "screw", (c,), w, t + np.cross(tip, w),
                                    np.zeros((3, 0)), f"link {j + 1} tip {direction}{col % n + 1}"))
            frame = len(segments) - 1
        return frame

    # ------------------------------------------------------------------------------ path bookkeeping
    def _precompute_paths(self) -> None:
        """Constant structure: which motion entry moves which body, and which entry is more proximal."""
        entries: list[tuple[int, int, int]] = []  # (segment, coordinate, column within segment)
        seg_entries: list[list[int]] = []
        for s, seg in enumerate(self.segments):
            ids = []
            for col, c in enumerate(seg.coords):
                ids.append(len(entries))
                entries.append((s, c, col))
            seg_entries.append(ids)
        self.entries = tuple(entries)
        self.entry_segment = np.array([e[0] for e in entries], dtype=int)
        self.entry_coord = np.array([e[1] for e in entries], dtype=int)

        nb, nq = len(self.bodies), self.nq
        eidx = np.full((nb, nq), -1, dtype=int)
        depth = np.full((nb, nq), -1, dtype=int)
        for b, body in enumerate(self.bodies):
            s = body.segment
            while s >= 0:
                for e in seg_entries[s]:
                    c = entries[e][1]
                    if eidx[b, c] >= 0:
                        raise ValueError(f"coordinate {c} reaches body {body.label} twice")
                    eidx[b, c] = e
                    depth[b, c] = s  # segments are created parents first: lower index = more proximal
                s = self.segments[s].parent
        self.body_entry = eidx
        self.body_mask = eidx >= 0
        # proximal[b, k, i]: coordinate k acts on body b through a segment strictly proximal to i's.
        dk = depth[:, :, None]
        di = depth[:, None, :]
        self.proximal = (dk >= 0) & (di >= 0) & (dk < di)
        self.proximal_f = self.proximal.astype(float)  # for batched matmul in the bias accelerations
        # For a chain (every body's path a prefix of one order of the coordinates) "proximal" is one matrix for
        # all bodies: U[k, i] = coordinate k is more proximal than i. Entries off a body's path then multiply
        # zero G columns, so W = (RG qd) U holds for every body at once (one 2-D product); None for trees.
        self.chain_proximal = None
        if nq:
            first = np.full(nq, len(self.segments))
            for s_, c_, _ in entries:
                first[c_] = min(first[c_], s_)
            U = (first[:, None] < first[None, :]).astype(float)
            on = self.body_mask.astype(float)
            if np.array_equal(self.proximal_f, U[None] * on[:, :, None] * on[:, None, :]):
                self.chain_proximal = U
        self.body_mass = np.array([b.mass for b in self.bodies])
        self.body_com = np.array([b.com for b in self.bodies]).reshape(nb, 3)
        self.body_inertia = np.array([b.inertia for b in self.bodies]).reshape(nb, 3, 3)
        self.body_segment = np.array([b.segment for b in self.bodies], dtype=int)


    def _precompute_kinematics(self) -> None:
        """Constant arrays of the batched forward kinematics (:func:`plant.kinematics.forward_kinematics`).

        Each segment frame is F_s = F_parent Tl_s with the *local* transform Tl_s = A0_s exp(q [w; u]) in
        homogeneous form. For screws, Rodrigues gives Tl_s[:3, :4] = sum_k c_k B_sk with the coefficients
        c = (1, sin th, 1 - cos th, q, th - sin th), th = q |w|, and the constant matrices
        B_s0 = [R0 | p0], B_s1 = [R0 k | 0], B_s2 = [R0 k^2 | R0 k u / |w|], B_s3 = [0 | R0 u],
        B_s4 = [0 | R0 k^2 u / |w|] (k = skew(w / |w|); all but B_s0, B_s3 vanish for |w| = 0), so every local
        transform is one batched product; ``points`` segments translate by R0 T q. Only the products
        F_parent Tl_s stay in a Python loop (one 4 x 4 matmul per segment, parents first); the world frame
        array has an extra identity slot (index ``len(segments)``) standing for the base, so parent -1 needs no
        branch. Leaf ``points`` segments (the quadrature points of flexible links) are placed in one batch after
        the loop. World screws of the entries follow in one batch from the segments' own frames (a screw is
        invariant under its own motion, Ad_exp(qS) S = S, so Ad_F_s S = Ad_(F_parent A0) S).
        """
        segs = self.segments
        ns = len(segs)
        slot = np.array([s.parent if s.parent >= 0 else ns for s in segs], dtype=int)
        self.segment_parent_slot = slot
        first_entry = np.zeros(ns, dtype=int)
        for e, (s, _, col) in reversed(list(enumerate(self.entries))):
            if col == 0:
                first_entry[s] = e
        parents = {s.parent for s in segs}
        screw = [i for i, s in enumerate(segs) if s.kind == "screw"]
        points = [i for i, s in enumerate(segs) if s.kind == "points"]
        leaf_points = [i for i in points if i not in parents]
        leaf_set = set(leaf_points)
        # the frame recursion: (parent slot, segment) for every segment but the leaf points
        self.fk_chain = tuple((int(slot[i]), i) for i in range(ns) if i not in leaf_set)

        # ---- screw segments
        S = len(screw)
        self.screw_segment = np.array(screw, dtype=int)
        self.screw_coord = np.array([segs[i].coords[0] for i in screw], dtype=int)
        self.screw_parent_slot = slot[self.screw_segment]
        self.screw_entry = first_entry[self.screw_segment]
        nw = np.array([segs[i].nw for i in screw], dtype=float)
        self.screw_nw = nw
        inv_nw = np.divide(1.0, nw, out=np.zeros(S), where=nw > 0)
        B = np.zeros((S, 5, 3, 4))
        wu = np.zeros((S, 3, 2))  # columns w, u: the screw in the segment's own (moved) frame
        for a, i in enumerate(screw):
            seg = segs[i]
            R0, p0 = np.asarray(seg.R0, dtype=float), np.asarray(seg.p0, dtype=float)
            w, u = np.asarray(seg.w, dtype=float), np.asarray(seg.u, dtype=float)
            B[a, 0, :, :3], B[a, 0, :, 3] = R0, p0
            B[a, 1, :, :3] = R0 @ seg.k
            B[a, 2, :, :3] = R0 @ seg.k2
            B[a, 2, :, 3] = R0 @ (seg.k @ u) * inv_nw[a]
            B[a, 3, :, 3] = R0 @ u
            B[a, 4, :, 3] = R0 @ (seg.k2 @ u) * inv_nw[a]
            wu[a] = np.stack([w, u], axis=1)
        self.screw_local_basis = B.reshape(S, 5, 12)
        # the same with the homogeneous last row [0 0 0 1] (carried by the coefficient 1): the product is the
        # whole 4 x 4 local transform, written straight into Data.Tl
        B16 = np.zeros((S, 5, 16))
        B16[:, :, :12] = self.screw_local_basis
        B16[:, 0, 15] = 1.0
        self.screw_local_basis16 = B16
        self.screw_wu = wu
        # lumped models: every segment a screw and entry e = segment e (slices instead of gathers)
        self.all_screws = bool(S == ns and np.array_equal(self.screw_entry, np.arange(S)))

        # ---- points segments (assumed-mode quadrature points): T padded to the widest segment
        P = len(points)
        mmax = max((len(segs[i].coords) for i in points), default=0)
        self.points_segment = np.array(points, dtype=int)
        self.points_R0 = np.array([segs[i].R0 for i in points], dtype=float).reshape(P, 3, 3)
        self.points_p0 = np.array([segs[i].p0 for i in points], dtype=float).reshape(P, 3)
        coords = np.zeros((P, mmax), dtype=int)
        R0T = np.zeros((P, 3, mmax))
        p_entry, p_slot, p_R0T = [], [], []
        for a, i in enumerate(points):
            seg = segs[i]
            m = len(seg.coords)
            coords[a, :m] = seg.coords
            R0T[a, :, :m] = np.asarray(seg.R0, dtype=float) @ seg.T
            for col in range(m):
                p_entry.append(first_entry[i] + col)
                p_slot.append(slot[i])
                p_R0T.append(R0T[a, :, col])
        self.points_coords = coords
        self.points_R0T = R0T
        self.leaf_points = np.array(leaf_points, dtype=int)
        self.leaf_points_parent_slot = slot[self.leaf_points]
        self.points_entry = np.array(p_entry, dtype=int)
        self.points_entry_parent_slot = np.array(p_slot, dtype=int)
        self.points_entry_R0T = np.array(p_R0T, dtype=float).reshape(len(p_entry), 3, 1)
        # G-function gather: the entry moving body b through coordinate c, or the zero row ``ne``
        self.body_entry_or_zero = np.where(self.body_mask, self.body_entry, len(self.entries))
        # ... and as flat indices into entry_w / entry_v0 (rows of 3) giving the (bodies, 3, nq) layout of TG and
        # RG directly: index [b, k, c] -> 3 * entry + k
        self.g_flat_index = 3 * self.body_entry_or_zero[:, None, :] + np.arange(3)[None, :, None]
        self.body_com_h = np.concatenate((self.body_com, np.ones((len(self.bodies), 1))), axis=1)[:, :, None]

    # --------------------------------------------------------------------------------------- helpers
    def create_data(self) -> "Data":
        return Data(self)

    def split(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return q[: self.n_theta], q[self.n_theta:]

    def neutral(self) -> np.ndarray:
        return np.zeros(self.nq)

    def __repr__(self) -> str:
        return (f"Model({self.name!r}, n_theta={self.n_theta}, n_beta={self.n_beta}, "
                f"segments={len(self.segments)}, bodies={len(self.bodies)})")


class Data:
    """Work arrays filled by the algorithms (frames, G columns); one per thread of use.

    ``R`` / ``p`` (segment frames) are views of the homogeneous world transforms ``Tw`` (whose last slot is the
    base identity); ``entry_w`` / ``entry_v0`` have one extra, always-zero row (index ``len(model.entries)``)
    that the G functions gather for coordinates that do not move a body.
    """

    def __init__(self, model: Model):
        ns, nb, ne, nq = len(model.segments), len(model.bodies), len(model.entries), model.nq
        self.Tw = np.zeros((ns + 1, 4, 4))  # world frames, slot ns: the base
        self.Tw[:, 3, 3] = 1.0
        self.Tw[ns] = np.eye(4)
        self.Tl = np.zeros((ns, 4, 4))  # local transforms A0 exp(q [w; u])
        self.Tl[:, 3, 3] = 1.0
        S = len(model.screw_segment)
        self.fk_coef = np.zeros((S, 1, 5))  # Rodrigues coefficients (1, sin th, 1 - cos th, q, th - sin th)
        self.fk_coef[:, 0, 0] = 1.0
        self.fk_theta = np.zeros(S)
        self.Tl[model.points_segment, :3, :3] = model.points_R0  # points segments do not rotate
        rows_w = [self.Tw[i] for i in range(ns + 1)]
        rows_l = [self.Tl[i] for i in range(ns)]
        self.fk_steps = tuple((rows_w[par], rows_l[s], rows_w[s]) for par, s in model.fk_chain)
        self.R = self.Tw[:ns, :3, :3]
        self.p = self.Tw[:ns, :3, 3]
        self.entry_w = np.zeros((ne + 1, 3))  # world rotation axis (x rate) of each motion entry; last row 0
        self.entry_v0 = np.zeros((ne + 1, 3))  # world linear velocity field at the origin (x rate); last row 0
        self.body_x = np.zeros((nb, 3))
        self.body_R = np.zeros((nb, 3, 3))
        self.TG = np.zeros((nb, 3, nq))
        self.RG = np.zeros((nb, 3, nq))
        self.q = None
