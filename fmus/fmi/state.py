"""FMU state (docs/pythonfmu-quirks.md Q8): every variable's storage plus every declared ``add_state``
attribute, copied (arrays restored in place, bit for bit), and serialised in a small binary format
(floats as hex, arrays raw; no pickle: a state blob may come from anywhere)."""
from __future__ import annotations

import json
import struct
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from .repairs import describe, fmi_callback

_ndarray = np.ndarray

if TYPE_CHECKING:
    from .hotpath import HotPath

__all__ = ["encode_state", "decode_state", "SavedState", "check_state_value", "copy_value"]

STATE_MAGIC = b"FLXS1"


def check_state_value(name: str, value: Any) -> None:
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"state '{name}': arrays must be numeric, not dtype {value.dtype}")
    elif not (value is None or isinstance(value, (bool, int, float, str, np.generic))):
        raise TypeError(f"state '{name}': {type(value).__name__} cannot be saved; use numpy arrays "
                        "or scalars")


def copy_value(value: Any) -> Any:
    return value.copy() if isinstance(value, np.ndarray) else value


def encode_state(state: Mapping[str, Any]) -> bytes:
    """Serialise a state dict of scalars and numeric arrays; floats round-trip bit for bit."""
    items: dict[str, Any] = {}
    blobs: list[bytes] = []
    offset = 0
    for name, value in state.items():
        check_state_value(name, value)
        if isinstance(value, np.ndarray):
            raw = np.ascontiguousarray(value).tobytes()
            items[name] = {"t": "array", "dtype": value.dtype.str, "shape": list(value.shape),
                           "offset": offset, "nbytes": len(raw)}
            blobs.append(raw)
            offset += len(raw)
        elif value is None:
            items[name] = {"t": "none"}
        elif isinstance(value, (bool, np.bool_)):
            items[name] = {"t": "bool", "v": bool(value)}
        elif isinstance(value, (int, np.integer)):
            items[name] = {"t": "int", "v": int(value)}
        elif isinstance(value, (float, np.floating)):
            items[name] = {"t": "float", "v": float(value).hex()}
        else:
            items[name] = {"t": "str", "v": str(value)}
    header = json.dumps(items, separators=(",", ":")).encode("utf-8")
    return STATE_MAGIC + struct.pack("<Q", len(header)) + header + b"".join(blobs)


def decode_state(data: bytes) -> dict[str, Any]:
    """Inverse of encode_state."""
    data = bytes(data)
    if not data.startswith(STATE_MAGIC):
        raise ValueError("not a flexarm FMU state (bad magic)")
    n = len(STATE_MAGIC)
    (hlen,) = struct.unpack("<Q", data[n:n + 8])
    items = json.loads(data[n + 8:n + 8 + hlen].decode("utf-8"))
    body = memoryview(data)[n + 8 + hlen:]
    state: dict[str, Any] = {}
    for name, spec in items.items():
        t = spec["t"]
        if t == "array":
            raw = body[spec["offset"]:spec["offset"] + spec["nbytes"]]
            state[name] = np.frombuffer(raw, dtype=np.dtype(spec["dtype"])).reshape(spec["shape"]).copy()
        elif t == "none":
            state[name] = None
        elif t == "bool":
            state[name] = bool(spec["v"])
        elif t == "int":
            state[name] = int(spec["v"])
        elif t == "float":
            state[name] = float.fromhex(spec["v"])
        elif t == "str":
            state[name] = str(spec["v"])
        else:
            raise ValueError(f"unknown state item type {t!r} for '{name}'")
    return state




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
        if not isinstance(state, dict):
            raise TypeError(f"FMU state must be a dict, got {type(state).__name__}")
        if "__error__" in state:
            raise ValueError(state["__error__"])
        if state.get("__model__") != type(self).__name__:
            raise ValueError(f"state of model {state.get('__model__')!r} given to {type(self).__name__}")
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
        # Called on the class, so an exception could not be reported properly: defer it to
        # _set_fmu_state, which logs and fails with the reason.
        try:
            return decode_state(data)
        except Exception as exc:
            return {"__error__": f"cannot deserialize FMU state: {describe(exc)}"}
