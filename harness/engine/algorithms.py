"""Co-simulation algorithms (libcosim's ``algorithm``): connections as the algorithm sees them (:class:`Link`),
and the fixed-step Jacobi and Gauss-Seidel orderings (see harness/engine/execution.py for the rules)."""
from __future__ import annotations

import collections
import math
from abc import ABC, abstractmethod
from typing import TYPE_CHECKING, Sequence

import numpy as np

from .slave import Simulator
from .system import Connection

if TYPE_CHECKING:
    from .manipulators import Manipulator

__all__ = ["Link", "Algorithm", "FixedStepAlgorithm", "JacobiAlgorithm", "GaussSeidelAlgorithm", "ALGORITHM_CLASSES"]


class Link:
    """One connection between two simulators: where to read, where to write, delay and hooks."""

    __slots__ = ("connection", "src", "src_index", "dst", "dst_index", "delay", "buffer", "hooks")

    def __init__(self, connection: Connection, src: Simulator, src_index: int, dst: Simulator, dst_index: int):
        self.connection = connection
        self.src, self.src_index = src, src_index
        self.dst, self.dst_index = dst, dst_index
        self.delay = int(connection.delay)
        self.buffer: collections.deque = collections.deque(maxlen=self.delay + 1)
        self.hooks: list[Manipulator] = []

    def reset(self) -> None:
        self.buffer.clear()
        v = self.src.values[self.src_index]
        self.buffer.extend([v] * (self.delay + 1))

    def push(self) -> None:
        self.buffer.append(self.src.values[self.src_index])

    def value(self, step: int, t: float) -> float:
        v = self.buffer[0] if self.delay else self.src.values[self.src_index]
        for hook in self.hooks:
            v = hook.transform(self.connection, step, t, v)
        return v



class Algorithm(ABC):
    """libcosim's ``algorithm``: connects variables and steps simulators. Called in this order:
    ``add_simulator``/``connect`` ..., ``setup``, ``initialize``, ``do_step`` (repeatedly)."""

    name = "algorithm"

    def __init__(self) -> None:
        self.simulators: list[Simulator] = []
        self.links: list[Link] = []
        self.base_step = math.nan
        self.start_time = 0.0

    def add_simulator(self, sim: Simulator) -> None:
        self.simulators.append(sim)

    def connect(self, link: Link) -> None:
        self.links.append(link)

    def setup(self, base_step: float, start_time: float, order: Sequence[str]) -> None:
        self.base_step, self.start_time = float(base_step), float(start_time)
        self.order = list(order)

    def time(self, step: int) -> float:
        """t_k = t_0 + k*h from the integer k (never accumulated)."""
        return self.start_time + step * self.base_step

    def initialization_inputs(self, sim: Simulator) -> None:
        """In initialization mode, just before ``sim`` leaves it: set its connected inputs from the
        values its sources have now (default: nothing)."""

    @abstractmethod
    def initialize(self) -> None:
        """After every FMU left initialization mode: first exchange of values."""

    @abstractmethod
    def do_step(self, step: int) -> list[Simulator]:
        """Advance from t_step to t_(step+1); returns the simulators that stepped."""


class FixedStepAlgorithm(Algorithm):
    """Base step h, FMU i stepped every m_i base steps with doStep(t_k, m_i*h). Subclasses order the steps."""

    name = "fixed-step"

    def setup(self, base_step: float, start_time: float, order: Sequence[str]) -> None:
        super().setup(base_step, start_time, order)
        by_name = {s.name: s for s in self.simulators}
        self._ordered = [by_name[n] for n in self.order]
        self._incoming: dict[str, list[Link]] = {s.name: [] for s in self.simulators}
        self._delayed_out: dict[str, list[Link]] = {s.name: [] for s in self.simulators}
        for link in self.links:
            self._incoming[link.dst.name].append(link)
            if link.delay:
                self._delayed_out[link.src.name].append(link)
        for s in self.simulators:
            s.step_size = s.step_multiplier * self.base_step
            links = sorted(self._incoming[s.name], key=lambda l: l.dst_index)
            self._incoming[s.name] = links
        # fast path: the plain links of each simulator as runs of consecutive inputs fed by consecutive values of
        # one source (connections are usually whole vectors, element by element): one array copy per run
        self._plain: dict[str, list[tuple]] = {}
        self._special: dict[str, list[Link]] = {}
        for s in self.simulators:
            self._plain[s.name] = _runs(s, [l for l in self._incoming[s.name] if not l.delay and not l.hooks])
            self._special[s.name] = [l for l in self._incoming[s.name] if l.delay or l.hooks]
        self._all_rate_one = all(s.step_multiplier == 1 for s in self.simulators)

    def _set_inputs(self, sim: Simulator, step: int, t: float) -> None:
        name = sim.name
        for dst, src in self._plain[name]:
            dst[...] = src
        special = self._special[name]
        if special:
            buf = sim.input_values
            for link in special:
                buf[link.dst_index] = link.value(step, t)
        sim.apply_inputs(t, step)

    def _after_step(self, sim: Simulator, step: int, t: float) -> None:
        sim.read(t, step)
        for link in self._delayed_out[sim.name]:
            link.push()

    def initialization_inputs(self, sim: Simulator) -> None:
        t0 = self.time(0)
        buf = sim.input_values
        for link in self._incoming[sim.name]:  # no delay yet: every link passes its source's value
            v = link.src.values[link.src_index]
            for hook in link.hooks:
                v = hook.transform(link.connection, 0, t0, v)
            buf[link.dst_index] = v
        sim.apply_inputs(t0, 0)

    def initialize(self) -> None:
        t0 = self.time(0)
        for s in self._ordered:
            s.read(t0, 0)
        for link in self.links:  # delayed links deliver the initial values (again reset below)
            link.reset()
        for s in self._ordered:
            if s.inputs:  # then re-read: feedthrough outputs, and inputs that are recorded
                self._set_inputs(s, 0, t0)
                s.read(t0, 0)
        for link in self.links:
            link.reset()

    def due(self, step: int) -> list[Simulator]:
        if self._all_rate_one:
            return self._ordered
        return [s for s in self._ordered if step % s.step_multiplier == 0]


class JacobiAlgorithm(FixedStepAlgorithm):
    """All due FMUs take their inputs from the values at t_k, then all step, then all are read."""

    name = "jacobi"

    def do_step(self, step: int) -> list[Simulator]:
        t = self.time(step)
        due = self.due(step)
        for s in due:
            self._set_inputs(s, step, t)
        for s in due:
            s.do_step(t, step)
        for s in due:
            self._after_step(s, step, t)
        return due


class GaussSeidelAlgorithm(FixedStepAlgorithm):
    """Due FMUs one by one in Gauss-Seidel order: set inputs from the latest outputs, step, read."""

    name = "gauss-seidel"

    def do_step(self, step: int) -> list[Simulator]:
        t = self.time(step)
        due = self.due(step)
        for s in due:
            self._set_inputs(s, step, t)
            s.do_step(t, step)
            self._after_step(s, step, t)
        return due


ALGORITHM_CLASSES = {"jacobi": JacobiAlgorithm, "gauss-seidel": GaussSeidelAlgorithm}

def _runs(sim: Simulator, links: list[Link]) -> list[tuple[np.ndarray, np.ndarray]]:
    """(destination, source) numpy views of each run of ``links`` into ``sim``: inputs i, i+1, ... fed by values
    j, j+1, ... of one source. The views share the memory of the ctypes buffers, which live as long as the
    simulators (harness.engine.slave: made once in ``finalize``, before the algorithm's setup)."""
    runs: list[list] = []
    for l in sorted(links, key=lambda l: l.dst_index):
        last = runs[-1] if runs else None
        if last is not None and last[0] is l.src and last[1] + last[3] == l.src_index \
                and last[2] + last[3] == l.dst_index:
            last[3] += 1
        else:
            runs.append([l.src, l.src_index, l.dst_index, 1])
    if not runs:
        return []
    dst = np.frombuffer(sim.input_values, dtype=np.float64)
    return [(dst[i:i + n], np.frombuffer(src.values, dtype=np.float64)[j:j + n]) for src, j, i, n in runs]
