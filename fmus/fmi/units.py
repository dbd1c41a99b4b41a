"""The SI units a flexarm FMU variable may carry, with their base-unit exponents, and the display units offered
to tools: one table for the FMI 2.0 slaves (fmus/fmi/xml.py) and the FMI 3.0 Model Exchange models
(fmus/fmi3/structure.py). Standard library only: every FMU carries it, whatever its wrapper."""
from __future__ import annotations

import math

__all__ = ["UNITS", "DISPLAY_UNITS"]

UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "kg": {"kg": 1},
    "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m2": {"kg": 1, "m": 3, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "A": {"A": 1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
    "N.m/(rad.s)": {"kg": 1, "m": 2, "s": -3, "rad": -1},
    "N.m.s": {"kg": 1, "m": 2, "s": -1},
    "N.s": {"kg": 1, "m": 1, "s": -1},
    "m2/s": {"m": 2, "s": -1},
    "1/(m.s)": {"m": -1, "s": -1},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "rad.s": {"rad": 1, "s": 1},  # an integral of an angle error (the ME controllers' integral states)
}
"""SI units a variable may carry, with their base-unit exponents (FMI BaseUnit)."""

DISPLAY_UNITS: dict[str, dict[str, float]] = {
    "rad": {"deg": 180.0 / math.pi},
    "rad/s": {"deg/s": 180.0 / math.pi, "rpm": 30.0 / math.pi},
    "rad/s2": {"deg/s2": 180.0 / math.pi},
}
"""Display units offered to tools (display value = factor * value)."""
