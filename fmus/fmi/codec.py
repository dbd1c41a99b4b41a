"""The FMU state codec every flexarm FMU uses (FMI 2.0 slaves: docs/pythonfmu-quirks.md Q8; FMI 3.0 Model
Exchange models: docs/pythonfmu3-quirks.md M10): a state dict of scalars and numeric arrays serialised in a
small binary format, floats as hex (bit for bit), arrays raw; no pickle, because a state blob may come
from anywhere. Standard library and numpy only: every FMU carries it, whatever its wrapper."""
from __future__ import annotations

import json
import struct
from typing import Any, Callable, Mapping

import numpy as np

__all__ = ["STATE_MAGIC", "check_state_value", "check_state_header", "copy_value", "encode_state", "decode_state",
           "decode_state_deferred"]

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


def check_state_header(state: Any, model: str) -> None:
    """What every setFMUState checks before it touches the model: a dict, not a deferred decoding error
    (:func:`decode_state_deferred`), saved by a model of this class. Raises TypeError/ValueError."""
    if not isinstance(state, dict):
        raise TypeError(f"FMU state must be a dict, got {type(state).__name__}")
    if "__error__" in state:
        raise ValueError(state["__error__"])
    if state.get("__model__") != model:
        raise ValueError(f"state of model {state.get('__model__')!r} given to {model}")


def decode_state_deferred(data: bytes, describe: Callable[[BaseException], str]) -> dict[str, Any]:
    """:func:`decode_state`, with a failure returned as ``{"__error__": reason}``: the wrappers call the
    deserializer on the class, where an exception could not be reported properly, so the reason waits
    for setFMUState (:func:`check_state_header`), which logs it and fails."""
    try:
        return decode_state(data)
    except Exception as exc:
        return {"__error__": f"cannot deserialize FMU state: {describe(exc)}"}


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
