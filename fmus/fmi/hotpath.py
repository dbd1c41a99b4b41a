"""The per-step hot path of a flexarm slave: one float buffer behind every vector variable and every
fixed-shape float state (see :class:`HotPath`)."""
from __future__ import annotations

import functools
import math
from typing import TYPE_CHECKING, Any

import numpy as np

from .variables import Group

if TYPE_CHECKING:
    from .slave import FlexarmSlave

__all__ = ["HotPath", "errstate_ignore"]


def errstate_ignore():
    """``(enter, exit)``: what ``np.errstate(all="ignore")`` does on entry and exit, as two C calls.

    numpy >= 2 keeps its floating-point error state in a context variable; setting it to a ready-made
    "ignore" state and resetting it is what ``errstate.__enter__``/``__exit__`` do, without building the
    state (and the context-manager object) at every step: 0.1-0.2 us instead of about 1 us. The ready-made
    state is made from the context current when the hot path is built (only its error modes are used
    inside a step: they are all "ignore", so neither an error callback nor the buffer size matters).
    Elsewhere (numpy 1.x) the plain context manager.
    """
    try:
        from numpy._core.umath import _extobj_contextvar, _make_extobj

        return functools.partial(_extobj_contextvar.set, _make_extobj(all="ignore")), _extobj_contextvar.reset
    except (ImportError, AttributeError, TypeError):  # pragma: no cover - numpy 1.x
        def enter():
            state = np.errstate(all="ignore")
            state.__enter__()
            return state

        return enter, lambda state: state.__exit__(None, None, None)


class HotPath:
    """What do_step, get_real and set_real need per call, built once from the declarations.

    Every vector variable's storage is a view of one float buffer, laid out as [inputs | parameters |
    derived outputs | other outputs and locals | fixed states] (group by group, elements in order), and so is
    every state declared as a non-empty float array (``add_state``; its shape is kept), so that the per-step
    work is a few operations on that buffer instead of one Python call per scalar: the after-step finiteness
    check is one sum or dot product over the outputs, locals and states it covers (NaN or inf make it
    non-finite; derived outputs are computed when read, and checked then), the rollback
    snapshot (where asked for) one copy, a getReal one gather and a setReal of inputs one scatter (plans
    cached per value-reference list). Scalar variables stay plain float attributes. A slave that rebinds a
    vector variable or a fixed state (``self.y = array``) instead of writing into it is repaired by ``sync``
    after each hook (the value is copied into the buffer and the view put back).
    """

    __slots__ = ("buf", "inputs", "scalar_inputs", "views", "out_views", "check", "check_index", "check_scalars",
                 "check_others", "check_list", "check_dot", "check_rest", "after_names", "scratch", "scalar_names",
                 "state_names", "capture_plan", "get_plans", "set_plans", "vr_slot", "saved", "derived", "derived_names",
                 "derived_run", "derived_scalars",
                 "enter_errstate", "leave_errstate", "update_outputs", "rollback")

    def __init__(self, slave: "FlexarmSlave"):
        groups = list(slave._groups.values())
        spans = self._lay_out(slave, groups)
        self._after_step_check(slave, spans)
        self._capture(slave, spans)
        self.vr_slot = self._slots(slave, groups, spans)
        self.get_plans: dict[tuple, Any] = {}
        self.set_plans: dict[tuple, Any] = {}
        self.saved = np.empty_like(self.buf)  # the rollback snapshot's buffer (slave.rollback_on_discard)
        self.derived = any(g.derived for g in groups)
        self.derived_names = [g.name for g in groups if g.derived]
        runs = [spans[n] for n in self.derived_names if n in spans]  # consecutive: laid out together
        self.derived_run = self.buf[runs[0][0]:runs[-1][1]] if runs else None
        self.derived_scalars = [n for n in self.derived_names if n not in spans]
        self.enter_errstate, self.leave_errstate = errstate_ignore()
        self.update_outputs = True  # whether do_step calls the slave's update_outputs (set by the slave)
        self.rollback = False  # whether do_step takes a rollback snapshot (set by the slave)

    def _lay_out(self, slave: "FlexarmSlave", groups: list[Group]) -> dict[str, tuple[int, int]]:
        """One float buffer, [inputs | parameters | derived outputs | other outputs and locals | fixed states];
        every vector variable's and fixed state's storage becomes a view of it (values unchanged). Returns each
        one's span."""
        d = slave.__dict__
        # derived outputs before the others, so that what the after-step check covers is one run
        sections = (("input",), ("parameter",), ("derived",), ("output", "local"))
        vectors = [(g.name, g.size, None) for sec in sections for g in groups
                   if ("derived" if g.derived else g.causality) in sec and g.size is not None]
        fixed = slave._fixed_states
        vectors += [(n, d[n].size, d[n].shape) for n in slave._state_names if n in fixed
                    if isinstance(d[n], np.ndarray) and d[n].dtype == np.float64 and d[n].shape == fixed[n]]
        total = sum(size for _, size, _ in vectors)
        buf = np.zeros(total + 1)  # the last slot stands in for scalars in a gather (see get_plan)
        spans: dict[str, tuple[int, int]] = {}
        views: list[tuple[str, np.ndarray]] = []
        pos = 0
        for name, size, shape in vectors:
            a, b = pos, pos + size
            buf[a:b] = np.asarray(d[name], dtype=float).reshape(-1)
            view = buf[a:b] if shape is None else buf[a:b].reshape(shape)
            d[name] = view
            spans[name] = (a, b)
            views.append((name, view))
            pos = b
        self.buf = buf
        self.scratch = total
        n_in = sum(g.size for g in groups if g.causality == "input" and g.size is not None)
        self.inputs = buf[:n_in] if n_in else None
        self.scalar_inputs = [g.name for g in groups if g.causality == "input" and g.size is None]
        self.views = views
        self.out_views = [(n, v) for n, v in views
                          if n not in slave._groups or slave._groups[n].causality in ("output", "local")]
        return spans

    def _after_step_check(self, slave: "FlexarmSlave", spans: dict[str, tuple[int, int]]) -> None:
        """The after-step finiteness check: the buffered parts in one dot product (over a view when they are
        contiguous, else gathered), the float scalars in one sum, anything else (arrays not in the buffer)
        one by one."""
        d = slave.__dict__
        self.after_names = list(slave._checked_after_step())
        idx = [i for n in self.after_names if n in spans for i in range(*spans[n])]
        self.check = self.check_index = self.check_list = self.check_dot = None
        if idx and idx == list(range(idx[0], idx[-1] + 1)):  # every output, local and fixed state: one view
            self.check = self.buf[idx[0]:idx[-1] + 1]
            # x.x is not finite when an element is not (or when it overflows: then the slow pass finds
            # nothing); for a few elements, the sum of the list is cheaper than numpy's call
            if self.check.size <= 16:
                self.check_list = self.check.tolist
            else:
                self.check_dot = functools.partial(self.check.dot, self.check)
        elif idx:
            self.check_index = np.asarray(idx, dtype=np.intp)
        rest = [n for n in self.after_names if n not in spans]
        self.check_scalars = [n for n in rest if type(d[n]) is float]
        # arrays outside the buffer (and what may become one); ints, bools and strings are never non-finite
        self.check_others = [n for n in rest if type(d[n]) is not float
                             and (d[n] is None or isinstance(d[n], (np.ndarray, np.floating)))]
        self.check_rest = self._rest_check(slave)

    def _rest_check(self, slave: "FlexarmSlave"):
        """A closure ``() -> bool`` (True: finite) for what the after-step check covers besides the run of the
        buffer (do_step's inline sum or dot product) and the arrays kept outside it (``check_others``, do_step's
        own loop): a gathered subset, the float scalars in one sum. None when there is nothing more."""
        isf, buf, index = math.isfinite, self.buf, self.check_index
        scalars = tuple(self.check_scalars)
        get = slave.__dict__.__getitem__
        if index is None:
            return (lambda: isf(sum(map(get, scalars)))) if scalars else None

        def rest():
            part = buf[index]
            return isf(part.dot(part)) and (not scalars or isf(sum(map(get, scalars))))
        return rest

    def _capture(self, slave: "FlexarmSlave", spans: dict[str, tuple[int, int]]) -> None:
        """The rollback snapshot, in the order (and with the keys) of FlexarmSlave._capture."""
        names = slave._names("input", "parameter", "output", "local", states=True)
        self.scalar_names = [n for n in names if n in slave._groups and n not in spans]
        self.state_names = [n for n in names if n not in slave._groups and n not in spans]
        sc = {n: k for k, n in enumerate(self.scalar_names)}
        st = {n: k for k, n in enumerate(self.state_names)}
        d = slave.__dict__
        self.capture_plan = [(n, "v", spans[n] + (d[n].shape,)) if n in spans else (n, "s", sc[n]) if n in sc
                             else (n, "t", st[n]) for n in names]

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
        """Put the buffer views back where a hook rebound a vector variable or a fixed state (copying its
        value in; a fixed state must keep its shape)."""
        for name, view in views:
            value = d[name]
            if value is not view:
                if np.shape(value) != view.shape:
                    raise ValueError(f"'{name}' was rebound to shape {np.shape(value)}; it is declared with "
                                     f"shape {view.shape} (write into it instead)")
                view[...] = value
                d[name] = view

    def get_plan(self, vrs: tuple):
        """(positions, ((k, scalar name), ...), reads a feedthrough output, reads a derived output) for a
        getReal, or False."""
        slot = self.vr_slot
        idx, scalars, ft, derived = [], [], False, False
        for k, vr in enumerate(vrs):
            entry = slot.get(vr)
            if entry is None:
                return False  # not ours: the generic path raises the proper error
            g, i, p = entry
            ft = ft or bool(g.depends_on)
            derived = derived or g.derived
            if i is None:
                scalars.append((k, g.name))
                idx.append(self.scratch)
            else:
                idx.append(p)
        return _where(idx), tuple(scalars), ft, derived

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
            return _where(idx), None, scalars
        return np.asarray(idx, dtype=np.intp), np.asarray(ks, dtype=np.intp), scalars


def _where(idx: list[int]):
    """Buffer positions as a slice where they are one ascending run (a slice copies faster than a gather)."""
    if idx and idx == list(range(idx[0], idx[0] + len(idx))):
        return slice(idx[0], idx[0] + len(idx))
    return np.asarray(idx, dtype=np.intp)
