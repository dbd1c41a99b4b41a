"""Tiny physics package used only to prove that FMUs carry their own packages in resources/.

The demo FMU (fmus/slaves/demo_oscillator.py) imports it as the top-level package ``_demo_pkg``,
which exists nowhere on sys.path except inside an FMU's resources/ folder, the way plant/ and
controllers/ will travel inside the real FMUs.
"""
from .oscillator import acceleration, rk4_oscillator

__all__ = ["acceleration", "rk4_oscillator"]
