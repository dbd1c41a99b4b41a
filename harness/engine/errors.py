"""The errors of the engine: a system or run that is ill-configured (:class:`ConfigError`, raised before
anything runs), an FMU that failed during a run (:class:`SimulationError`), a run that was stopped
(:class:`Interrupted`); and the one "did you mean" every error message of the package uses."""
from __future__ import annotations

import difflib
from typing import TYPE_CHECKING, Iterable, Sequence

if TYPE_CHECKING:
    from .execution import RunResult

__all__ = ["ConfigError", "SystemError_", "SimulationError", "Interrupted", "did_you_mean", "FMI2_STATUS"]

FMI2_STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}
"""fmi2Status codes by value."""


class ConfigError(ValueError):
    """A system (or run) is ill-configured. ``problems`` lists every problem found, one line each."""

    def __init__(self, problems: str | Sequence[str], title: str = "invalid system"):
        self.problems = [problems] if isinstance(problems, str) else list(problems)
        self.title = title
        if len(self.problems) == 1:
            text = f"{title}: {self.problems[0]}"
        else:
            text = f"{title}: {len(self.problems)} problems:\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(text)


SystemError_ = ConfigError
"""Alias: the brief's name for the one exception type of system validation."""




def did_you_mean(name: str, pool: Iterable[str], n: int = 3) -> str:
    """`` (did you mean 'a' or 'b'?)`` for the names of ``pool`` close to ``name`` (difflib, cutoff 0.6);
    empty when none is close. The one suggestion text of every error message in the package."""
    close = difflib.get_close_matches(str(name), [str(x) for x in pool], n=n, cutoff=0.6)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""


class SimulationError(RuntimeError):
    """An FMU failed during a run. ``result`` holds the partial :class:`RunResult` when ``simulate`` made it;
    ``phase`` is where it failed: "setup" (instantiate, setupExperiment), "initialization" (values, the
    initialization mode, the first exchange) or "stepping"."""

    def __init__(self, message: str, *, instance: str | None = None, call: str | None = None,
                 time: float | None = None, step: int | None = None, status: str | None = None,
                 fmu_messages: Sequence[str] = (), phase: str = "stepping"):
        self.instance, self.call, self.time, self.step, self.status = instance, call, time, step, status
        self.fmu_messages = list(fmu_messages)
        self.phase = phase
        self.result: RunResult | None = None
        super().__init__(message)


class Interrupted(KeyboardInterrupt):
    """The run was interrupted at ``time`` (step ``step``): a KeyboardInterrupt in the master's loop or a
    :class:`StopRequest`. A KeyboardInterrupt itself, so code that re-raises it (``raise_for_status``,
    ``raise_on_error``) stops its caller as Ctrl-C always did. ``signum``: the signal that asked for the
    stop (harness/engine/signals.py), None for a KeyboardInterrupt raised in the loop. ``result``: the
    partial :class:`RunResult`."""

    def __init__(self, time: float, step: int, reason: str = "", signum: int | None = None):
        self.time, self.step, self.reason, self.signum = time, step, reason, signum
        self.result: RunResult | None = None
        super().__init__(f"interrupted at t = {time:.12g} s (step {step})" + (f": {reason}" if reason else ""))

    def __reduce__(self):  # the message is not the constructor's argument list
        return type(self), (self.time, self.step, self.reason, self.signum)
