"""Manipulators of a run (libcosim's ``manipulator``): parameter and start values before initialization,
actions at the start of a step, and values altered on their way between FMUs. Fault injection is
harness/engine/faults.py."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Callable, Iterable, Mapping

from .system import Connection, split_name, steps_of

if TYPE_CHECKING:
    from .execution import Execution

__all__ = ["Manipulator", "Overrides", "TransferHook", "SetAt"]


class Manipulator:
    """Acts on the run: initial values before initialization, actions at step starts, values in transit.

    ``transform`` is applied to the connections for which ``applies_to`` is true (by default: every
    connection, if the subclass overrides ``transform``); it gets the value the destination would receive
    at step k (time t_k, when the destination steps) and returns the value it does receive.
    """

    def initial_values(self, execution: "Execution") -> Mapping[str, Any]:
        """``{"inst.var": value}``: parameters and start values, set before initialization."""
        return {}

    def setup(self, execution: "Execution") -> None:
        pass

    def step_starting(self, execution: "Execution", step: int, time: float) -> None:
        pass

    def applies_to(self, connection: Connection) -> bool:
        return type(self).transform is not Manipulator.transform

    def transform(self, connection: Connection, step: int, time: float, value: float) -> float:
        return value


class Overrides(Manipulator):
    """Parameter overrides and start values by qualified name (validated like the system's own)."""

    def __init__(self, values: Mapping[str, Any]):
        self.values = dict(values)

    def initial_values(self, execution):
        return self.values


class TransferHook(Manipulator):
    """``func(connection, step, time, value) -> value`` on the given connections (``"a.y -> b.u"`` strings,
    destination names ``"b.u"``, or Connection objects; None: all)."""

    def __init__(self, func: Callable[[Connection, int, float, float], float],
                 connections: Iterable[str | Connection] | None = None):
        self.func = func
        self.targets = None if connections is None else {
            (c if isinstance(c, str) else f"{c.src} -> {c.dst}").replace(" ", "") for c in connections}

    def applies_to(self, connection):
        if self.targets is None:
            return True
        return (f"{connection.src}->{connection.dst}" in self.targets) or (connection.dst in self.targets)

    def transform(self, connection, step, time, value):
        return self.func(connection, step, time, value)


class SetAt(Manipulator):
    """Set a variable (a tunable parameter, an unconnected input) to ``value`` at the start of the step
    at ``time`` (a whole number of base steps after the start)."""

    def __init__(self, time: float, target: str, value: Any):
        self.at, self.target, self.value = time, target, value
        self._step: int | None = None

    def setup(self, execution):
        self._step = steps_of(self.at - execution.system.start_time, execution.system.base_step, "SetAt time")
        split_name(self.target)

    def step_starting(self, execution, step, time):
        if step == self._step:
            execution.set_value(self.target, self.value)


