"""The per-step hot path of a flexarm slave: one float buffer behind every vector variable (see
:class:`HotPath`)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .variables import Group

if TYPE_CHECKING:
    from .slave import FlexarmSlave

__all__ = ["HotPath"]


class HotPath:
    """What do_step, get_real and set_real need per call, built once from the declarations.

    Every vector variable's storage is a view of one float buffer, laid out as [inputs | parameters |
    outputs and locals] (group by group, elements in order), so the per-step work is a few operations on
    that buffer instead of one Python call per scalar: the non-finite input check is one reduction over
    the inputs, the rollback snapshot one copy, a getReal one gather and a setReal of inputs one scatter
    (plans cached per value-reference list). Scalar variables stay plain float attributes. A slave that
    rebinds a vector variable (``self.y = array``) instead of writing into it is repaired by ``sync``
    after each hook (the value is copied into the buffer and the view put back).
    """

    __slots__ = ("buf", "inputs", "scalar_inputs", "views", "out_views", "after_idx", "after_others",
                 "after_names", "after_contiguous", "scratch", "scalar_names", "state_names", "capture_plan", "get_plans", "set_plans",
                 "vr_slot")

    def __init__(self, slave: "FlexarmSlave"):
        groups = list(slave._groups.values())
        spans = self._lay_out(slave, groups)
        self._after_step_check(slave, spans)
        self._capture(slave, spans)
        self.vr_slot = self._slots(slave, groups, spans)
        self.get_plans: dict[tuple, Any] = {}
        self.set_plans: dict[tuple, Any] = {}

    def _lay_out(self, slave: "FlexarmSlave", groups: list[Group]) -> dict[str, tuple[int, int]]:
        """One float buffer, [inputs | parameters | outputs and locals]; every vector variable's storage
        becomes a view of it (values unchanged). Returns each vector's span in the buffer."""
        d = slave.__dict__
        sections = (("input",), ("parameter",), ("output", "local"))
        vectors = [g for sec in sections for g in groups if g.causality in sec and g.size is not None]
        total = sum(g.size for g in vectors)
        buf = np.zeros(total + 1)  # the last slot stands in for scalars in a gather (see get_plan)
        spans: dict[str, tuple[int, int]] = {}
        views: list[tuple[str, np.ndarray]] = []
        pos = 0
        for g in vectors:
            a, b = pos, pos + g.size
            buf[a:b] = np.asarray(d[g.name], dtype=float).reshape(-1)
            view = buf[a:b]
            d[g.name] = view
            spans[g.name] = (a, b)
            views.append((g.name, view))
            pos = b
        self.buf = buf
        self.scratch = total
        n_in = sum(g.size for g in vectors if g.causality == "input")
        self.inputs = buf[:n_in] if n_in else None
        self.scalar_inputs = [g.name for g in groups if g.causality == "input" and g.size is None]
        self.views = views
        self.out_views = [(n, v) for n, v in views if slave._groups[n].causality in ("output", "local")]
        return spans

    def _after_step_check(self, slave: "FlexarmSlave", spans: dict[str, tuple[int, int]]) -> None:
        """The after-step finiteness check: vector parts in one gather, the rest (states, scalars) one by one."""
        self.after_names = list(slave._checked_after_step())
        idx = [i for n in self.after_names if n in spans for i in range(*spans[n])]
        self.after_contiguous = bool(idx) and idx == list(range(idx[0], idx[-1] + 1))
        if self.after_contiguous:  # every output and local: a view of the buffer's last section
            self.after_idx = self.buf[idx[0]:idx[-1] + 1]
        else:  # a subset: gathered by position
            self.after_idx = np.asarray(idx, dtype=np.intp) if idx else None
        self.after_others = [n for n in self.after_names if n not in spans]

    def _capture(self, slave: "FlexarmSlave", spans: dict[str, tuple[int, int]]) -> None:
        """The rollback snapshot, in the order (and with the keys) of FlexarmSlave._capture."""
        names = slave._names("input", "parameter", "output", "local", states=True)
        self.scalar_names = [n for n in names if n in slave._groups and n not in spans]
        self.state_names = [n for n in names if n not in slave._groups]
        sc = {n: k for k, n in enumerate(self.scalar_names)}
        st = {n: k for k, n in enumerate(self.state_names)}
        self.capture_plan = [(n, "v", spans[n]) if n in spans else (n, "s", sc[n]) if n in sc else (n, "t", st[n])
                             for n in names]

    @staticmethod
    def _slots(slave: "FlexarmSlave", groups: list[Group], spans: dict[str, tuple[int, int]]) -> dict:
        """Value reference -> (group, element index or None, buffer position or -1)."""
        vr_of = {v.name: vr for vr, v in slave.vars.items()}
        slot: dict[int, tuple[Group, int | None, int]] = {}
        for g in groups:
            if g.size is None:
                slot[vr_of[g.name]] = (g, None, -1)
            else:
                a = spans.get(g.name, (None,))[0]
                for i, elem in enumerate(g.element_names()):
                    slot[vr_of[elem]] = (g, i, a + i)
        return slot

    def sync(self, d: dict, views) -> None:
        """Put the buffer views back where a hook rebound a vector variable (copying its value in)."""
        for name, view in views:
            value = d[name]
            if value is not view:
                view[...] = value
                d[name] = view

    def get_plan(self, vrs: tuple):
        """(positions, [(k, scalar name)], reads a feedthrough output) for a getReal, or False."""
        slot = self.vr_slot
        idx, scalars, ft = [], [], False
        for k, vr in enumerate(vrs):
            entry = slot.get(vr)
            if entry is None:
                return False  # not ours: the generic path raises the proper error
            g, i, p = entry
            ft = ft or bool(g.depends_on)
            if i is None:
                scalars.append((k, g.name))
                idx.append(self.scratch)
            else:
                idx.append(p)
        return np.asarray(idx, dtype=np.intp), scalars, ft

    def set_plan(self, vrs: tuple):
        """(positions, [(k, scalar name)]) for a setReal of inputs only (no repeats), or False."""
        if len(set(vrs)) != len(vrs):
            return False
        slot = self.vr_slot
        idx, ks, scalars = [], [], []
        for k, vr in enumerate(vrs):
            entry = slot.get(vr)
            if entry is None or entry[0].causality != "input":
                return False  # parameters, outputs and foreign references take the generic path
            g, i, p = entry
            if i is None:
                scalars.append((k, g.name))
            else:
                idx.append(p)
                ks.append(k)
        if len(ks) == len(vrs):
            return np.asarray(idx, dtype=np.intp), None, scalars
        return np.asarray(idx, dtype=np.intp), np.asarray(ks, dtype=np.intp), scalars
