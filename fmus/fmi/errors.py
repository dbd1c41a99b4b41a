"""The two errors of a flexarm slave: an invalid parameter value, and the failure raised to the pythonfmu
wrapper once its reason was logged."""
from __future__ import annotations

from typing import Any

__all__ = ["ParameterError", "FmuFatalError"]


class ParameterError(ValueError):
    """A parameter value is invalid; ``name`` is the FMU variable (``stiffness[2]``)."""

    def __init__(self, name: str, value: Any, reason: str):
        self.name, self.value, self.reason = name, value, reason
        super().__init__(f"parameter '{name}' = {value!r} {reason}")


class FmuFatalError(RuntimeError):
    """Raised to the pythonfmu wrapper after the reason was logged; the master sees fmi2Fatal."""
