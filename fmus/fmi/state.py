"""FMU state (docs/pythonfmu-quirks.md Q8): every variable's storage plus every declared ``add_state``
attribute, copied (arrays restored in place, bit for bit), and serialised with :mod:`fmus.fmi.codec`."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from .codec import (check_state_header, check_state_value, copy_value, decode_state, decode_state_deferred,
                    encode_state)
from .repairs import describe, fmi_callback

_ndarray = np.ndarray

if TYPE_CHECKING:
    from .hotpath import HotPath

__all__ = ["encode_state", "decode_state", "SavedState", "check_state_value", "copy_value"]


class SavedState:
    """The state methods of FlexarmSlave: capture/restore, the rollback snapshot, and the FMI 2.0 state
    callbacks pythonfmu calls (a mixin: it holds no state of its own)."""

    _FLAGS = ("_initialized", "_params_dirty", "_outputs_stale", "_current_time")

    def _capture(self) -> dict[str, Any]:
        self._complete_outputs()  # outputs computed when read are part of the state: computed now
        names = self._names("input", "parameter", "output", "local", states=True)
        state = {n: copy_value(getattr(self, n)) for n in names}
        for flag in self._FLAGS:
            state[flag] = getattr(self, flag)
        return state

    def _restore(self, state: Mapping[str, Any]) -> None:
        for name, value in state.items():
            current = getattr(self, name, None)
            if (isinstance(current, np.ndarray) and isinstance(value, np.ndarray)
                    and current.shape == value.shape and current.dtype == value.dtype):
                current[...] = value
            else:
                setattr(self, name, copy_value(value))
        hot = self.__dict__.get("_hot")
        if hot is not None:
            hot.sync(self.__dict__, hot.views)
        self._inputs_checked = False  # a state may come from anywhere: its inputs are checked at the next step
        self._derived_stale = False  # a captured state holds its derived outputs (see _capture)

    def _complete_outputs(self) -> None:
        """Bring the outputs computed when read up to date (see FlexarmSlave)."""

    def _snapshot(self, hot: HotPath) -> tuple:
        """What _capture holds, taken cheaply for the rollback of one step (see _expand): the buffer into
        the hot path's spare one, the other states as references (arrays copied)."""
        d = self.__dict__
        hot.saved[:] = hot.buf
        return (hot.saved, [d[n] for n in hot.scalar_names],
                [v.copy() if isinstance(v, _ndarray) else v for v in map(d.__getitem__, hot.state_names)],
                (self._initialized, self._params_dirty, self._outputs_stale, self._current_time),
                d["_derived_stale"])

    def _expand(self, snapshot: tuple) -> dict[str, Any]:
        """A rollback snapshot as the dict _capture returns (same keys, same order)."""
        buf, scalars, states, flags, _ = snapshot
        out: dict[str, Any] = {}
        for name, kind, where in self.__dict__["_hot"].capture_plan:
            if kind == "v":
                out[name] = buf[where[0]:where[1]].reshape(where[2])
            elif kind == "s":
                out[name] = scalars[where]
            else:
                out[name] = states[where]
        out.update(zip(self._FLAGS, flags))
        return out

    @fmi_callback
    def _get_fmu_state(self):
        if not self.can_save_state:
            raise RuntimeError("this FMU does not declare canGetAndSetFMUstate")
        state = self._capture()
        state["__model__"] = type(self).__name__
        return state

    @fmi_callback
    def _set_fmu_state(self, state):
        check_state_header(state, type(self).__name__)
        expected = set(self._capture())
        got = set(state) - {"__model__"}
        if got != expected:
            raise ValueError(f"state does not match this model: missing {sorted(expected - got)}, "
                             f"unexpected {sorted(got - expected)}")
        self._restore({k: v for k, v in state.items() if k != "__model__"})

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return encode_state(state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        return decode_state_deferred(data, describe)
