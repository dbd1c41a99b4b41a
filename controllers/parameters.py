"""Controller parameters as the control laws take them: the one gain-vector validator every law uses
(:func:`diag_vector`), the one reading of an all-zero integral gain (:func:`integral_action`), of a zero
voltage limit (:func:`voltage_limit`) and of an integer-coded choice (:func:`choice`, the form in which an
FMU's Real parameters carry an enumeration)."""
from __future__ import annotations

from typing import Any, Mapping

import numpy as np

__all__ = ["diag_vector", "integral_action", "voltage_limit", "choice"]


def diag_vector(value, field: str, n: int, *, positive: bool = False, allow_zero: bool = True) -> np.ndarray:
    """A diagonal gain as a length-n vector (scalar, vector or diagonal matrix accepted)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    elif arr.ndim == 2:
        if arr.shape != (n, n):
            raise ValueError(f"{field}: expected a {n}x{n} matrix, got shape {arr.shape}")
        d = np.diag(arr).copy()
        if np.any(arr - np.diag(d)):
            raise ValueError(f"{field}: expected a diagonal matrix (independent joints)")
        arr = d
    if arr.shape != (n,):
        raise ValueError(f"{field}: expected {n} values, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{field}: values must be finite")
    if positive and (np.any(arr < 0) or (not allow_zero and np.any(arr == 0))):
        raise ValueError(f"{field}: entries must be {'>' if not allow_zero else '>='} 0, got {arr.tolist()}")
    return arr


def integral_action(KI) -> np.ndarray | None:
    """``KI`` as given, or None when every entry is 0: no integral action (the PD law, without its state).

    A controller FMU always declares KI (fixed parameters cannot come and go), so 0 on every joint is how a
    user asks for PD; the laws take None for that."""
    ki = np.asarray(KI, dtype=float)
    return ki if np.any(ki) else None


def voltage_limit(parameters: Mapping[str, Any]) -> float | None:
    """The symmetric armature voltage limit, None for 0 (no limit) or when the FMU declares none."""
    v = float(parameters.get("voltage_limit", 0.0))
    return None if v == 0.0 else v


def choice(value: float, name: str, choices: tuple[str, ...]) -> str:
    """The choice an integer-coded parameter selects; ValueError naming the parameter otherwise."""
    i = int(round(value))
    if i != value or not 0 <= i < len(choices):
        raise ValueError(f"parameter '{name}' = {value!r} must be one of "
                         + ", ".join(f"{k} ({c})" for k, c in enumerate(choices)))
    return choices[i]
