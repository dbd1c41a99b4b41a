"""The controller update modes of the update-rate study (design §3.5): the one vocabulary every room uses.

- **A, parameter hold** (the report's scheme): the controller runs at the plant step on fresh state but
  refreshes its model-based quantities only every update interval (its own ``model_update_interval``);
- **B, full hold**: the controller is stepped at the update interval and its output held (ordinary
  multi-rate co-simulation: step multiplier = interval / base step);
- **C, hold plus latency**: B with the command computed from the samples at t_k applied from t_(k+1)
  (a delay of one controller sample on every connection leaving it).

The words live here, beside the :class:`~harness.engine.system.System` that records a mode
(``System.update_modes``, carried by the SSP annotation), so that the SSP reader, the scenario runs, the
monolithic reference and the studies all say the same thing; harness/runs/update_modes.py applies a mode
to a system.
"""
from __future__ import annotations

from enum import Enum

from .errors import ConfigError

__all__ = ["UpdateMode", "UPDATE_MODES"]


class UpdateMode(str, Enum):
    """A, B or C (see the module docstring); compares equal to its letter."""

    A = "A"
    B = "B"
    C = "C"

    __str__ = str.__str__
    __format__ = str.__format__

    @property
    def label(self) -> str:
        """The mode's name in the report's words."""
        return {"A": "parameter hold", "B": "full hold", "C": "hold plus latency"}[self.value]

    @classmethod
    def of(cls, value: "str | UpdateMode") -> "UpdateMode":
        """The mode a letter names (case-insensitive); ConfigError listing the modes otherwise."""
        try:
            return cls(str(value).upper())
        except ValueError:
            raise ConfigError(f"update mode {value!r} is not one of {', '.join(UPDATE_MODES)}") from None


UPDATE_MODES = tuple(m.value for m in UpdateMode)
"""The letters, in order: ("A", "B", "C")."""
