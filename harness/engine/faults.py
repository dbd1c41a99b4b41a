"""Fault injection for reliability tests (issue 9): manipulators of the FMPy master (harness/engine/execution.py) that
make one FMU instance misbehave from a given time on, and record what the master then does to the FMUs.

::

    from harness.engine.faults import FaultAt
    fault = FaultAt(0.05, "plant", "raise")          # or "discard", "error", "nonfinite", "interrupt"
    prepared.manipulators.append(fault)              # harness.runs.assembly.build_system(...) -> Prepared
    summary = run_one(prepared, out)                 # status/message in summary.json, results.csv kept
    assert fault.all_freed() and fault.calls["plant"] == ["fmi2Terminate", "fmi2FreeInstance"]

Kinds (the fault replaces the instance's raw ctypes entry points the master calls on its hot path, so it is
seen exactly as a misbehaving FMU binary would be):

``raise``      ``fmi2DoStep`` raises a Python exception (:class:`InjectedFault`) at the first step at or
               after ``time``;
``discard``    ``fmi2DoStep`` returns fmi2Discard without stepping;
``error``      ``fmi2DoStep`` returns fmi2Error without stepping;
``nonfinite``  ``fmi2GetReal`` after each step from ``time`` on returns NaN (``value``: another non-finite
               value, e.g. ``math.inf``) for ``variable`` (default: the instance's first exposed output);
``interrupt``  a :class:`KeyboardInterrupt` is raised at the start of the step at ``time`` (what SIGINT does
               in the master's loop when no ``stop_on_sigint`` handler turns it into a stop request); the
               master ends the run with status ``interrupted``, as for the request.

Nothing here changes the master: the manipulator only uses ``setup`` / ``step_starting``
(:class:`harness.engine.Manipulator`). ``calls[instance]`` lists the life-cycle calls the master made after
setup (``fmi2Terminate``, ``fmi2FreeInstance``), ``all_freed()`` says whether every instance was freed.
"""
from __future__ import annotations

import math
from typing import Any

from .manipulators import Manipulator
from .system import steps_of

__all__ = ["FaultAt", "InjectedFault", "KINDS"]

KINDS = ("raise", "discard", "error", "nonfinite", "interrupt")
_FMI2_DISCARD, _FMI2_ERROR = 2, 3


class InjectedFault(RuntimeError):
    """What ``FaultAt(kind="raise")`` raises inside the instance's fmi2DoStep."""


class FaultAt(Manipulator):
    """Make instance ``instance`` misbehave (``kind``, see the module docstring) from ``time`` on."""

    def __init__(self, time: float, instance: str, kind: str, *, variable: str | None = None,
                 value: float = math.nan):
        if kind not in KINDS:
            raise ValueError(f"fault kind {kind!r} is not one of {', '.join(KINDS)}")
        self.at, self.instance, self.kind = float(time), instance, kind
        self.variable, self.value = variable, float(value)
        self.execution = None
        self.step: int | None = None
        self.fired_at: float | None = None
        self.calls: dict[str, list[str]] = {}

    # ------------------------------------------------------------------ master hooks
    def setup(self, execution) -> None:
        self.execution = execution
        self.step = steps_of(self.at - execution.system.start_time, execution.system.base_step, "fault time")
        if self.instance not in execution.simulators:
            raise KeyError(f"fault: no instance {self.instance!r}")
        for name, sim in execution.simulators.items():
            self.calls[name] = []
            self._spy(name, sim.fmu, "terminate", "fmi2Terminate")
            self._spy(name, sim.fmu, "freeInstance", "fmi2FreeInstance")

    def step_starting(self, execution, step: int, time: float) -> None:
        if step != self.step:
            return
        self.fired_at = time
        sim = execution.simulators[self.instance]
        if self.kind == "interrupt":
            raise KeyboardInterrupt(f"injected interrupt at t = {time:g} s")
        if self.kind in ("raise", "discard", "error"):
            kind, name = self.kind, self.instance

            def do_step(c, t, h, flag):
                if kind == "raise":
                    raise InjectedFault(f"injected fault in {name}.fmi2DoStep at t = {t:g} s")
                return _FMI2_DISCARD if kind == "discard" else _FMI2_ERROR

            sim._doStep = do_step
        else:  # nonfinite
            var = self.variable or next(v for v in sim.exposed if sim.info.variables[v].causality == "output")
            index, value, original = sim.index_of[var], self.value, sim._getReal

            def get_real(c, vrs, n, values):
                res = original(c, vrs, n, values)
                values[index] = value
                return res

            sim._getReal = get_real
            self.variable = var

    # ------------------------------------------------------------------ what happened
    def _spy(self, name: str, fmu: Any, method: str, label: str) -> None:
        original = getattr(fmu, method)
        log = self.calls

        def wrapper(*args, **kwargs):
            log[name].append(label)
            return original(*args, **kwargs)

        setattr(fmu, method, wrapper)

    def all_freed(self) -> bool:
        """Every instance of the run freed (``fmi2FreeInstance`` called, component released)."""
        sims = self.execution.simulators
        return bool(sims) and all(s.state == "freed" and s._c is None and "fmi2FreeInstance" in self.calls[n]
                                  for n, s in sims.items())
