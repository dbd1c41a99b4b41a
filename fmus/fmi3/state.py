"""The FMU state of an FMI 3.0 Model Exchange model (docs/pythonfmu3-quirks.md M10): pythonfmu3's default
saves each registered variable through its getter as JSON, so attributes that are no FMI variable (a
controller's memory, an event counter) are lost and arrays are replaced. Here the state is complete: the
whole variable buffer (restored in place, so the views stay valid), the time, the life-cycle flags, the event
schedule and every ``add_state`` attribute; serialised with fmus/fmi/codec.py (floats exact, no pickle).

:class:`SavedState` is a part of MeModel (a mixin). A model with more state than that overrides
``capture_extra`` (called before a save) and ``restored`` (after a restore).
"""
from __future__ import annotations

import numpy as np

from ..fmi.codec import check_state_header, copy_value, decode_state_deferred, encode_state
from .repairs import describe, fatal

__all__ = ["SavedState"]

_FLAGS = ("_initialized", "_params_dirty", "_next_event", "_events_started")


class SavedState:
    """The FMU state callbacks pythonfmu3 calls (fmi3Get/SetFMUState, fmi3Serialize/DeserializeFMUState)."""

    def capture_extra(self) -> None:
        """Before a save: bring ``add_state`` attributes up to date (default: nothing)."""

    def restored(self) -> None:
        """After a restore: push the restored attributes into whatever they describe (default: nothing)."""

    def _get_fmu_state(self):
        self.capture_extra()
        state = {"__model__": type(self).__name__, "buf": self._buf.copy(), "time": float(self.time)}
        for flag in _FLAGS:
            state[flag] = getattr(self, flag)
        for name in self._internal:
            state["i:" + name] = copy_value(getattr(self, name))
        return state

    def _set_fmu_state(self, state):
        try:
            check_state_header(state, type(self).__name__)
            buf = state["buf"]
            if not (isinstance(buf, np.ndarray) and buf.shape == self._buf.shape):
                raise ValueError("state does not match this model's variables")
            missing = [n for n in self._internal if "i:" + n not in state]
            if missing:
                raise ValueError(f"state lacks internal attributes {missing}")
        except Exception as exc:
            fatal(self, f"setFMUState: {describe(exc)}")
        self._buf[...] = buf  # in place: the views stay valid
        self.__dict__["time"] = state["time"]
        for flag in _FLAGS:
            setattr(self, flag, state[flag])
        for name in self._internal:
            value, current = state["i:" + name], getattr(self, name)
            if isinstance(current, np.ndarray) and isinstance(value, np.ndarray) and current.shape == value.shape:
                current[...] = value
            else:
                object.__setattr__(self, name, copy_value(value))
        self._stale_out = self._stale_der = True
        self.restored()

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return encode_state(state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        return decode_state_deferred(data, describe)
