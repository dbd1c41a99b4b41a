"""The errors of a flexarm slave: an invalid parameter value, a call out of order, and the failure raised to
the pythonfmu wrapper once its reason was logged."""
from __future__ import annotations

from typing import Any

__all__ = ["ParameterError", "FmuFatalError", "CallOrderError"]


class ParameterError(ValueError):
    """A parameter value is invalid; ``name`` is the FMU variable (``stiffness[2]``)."""

    def __init__(self, name: str, value: Any, reason: str):
        self.name, self.value, self.reason = name, value, reason
        super().__init__(f"parameter '{name}' = {value!r} {reason}")


class FmuFatalError(RuntimeError):
    """Raised to the pythonfmu wrapper after the reason was logged; the master sees fmi2Fatal."""


class CallOrderError(RuntimeError):
    """An FMI call the FMU cannot accept in its current state (a fixed parameter set after initialization,
    fmi2DoStep before initialization or after an earlier fatal error). FMI 2.0 wants fmi2Error; pythonfmu
    0.7.0 can only report fmi2Fatal for a failed call (docs/pythonfmu-quirks.md Q17), with the reason logged."""
