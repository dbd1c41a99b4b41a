"""Observers of a run (libcosim's ``observer``): told when the simulation is initialized, after each macro
step and at the end (also after a failure, so what was recorded is kept). :class:`Recorder` records a
time series; :class:`ProgressBar` draws a progress line on a terminal."""
from __future__ import annotations

import math
import os
import sys
import time as _time
from pathlib import Path
from typing import TYPE_CHECKING, Iterable

import numpy as np

from .errors import ConfigError
from .system import split_name, steps_of
from .timeseries import TimeSeries

if TYPE_CHECKING:
    from .execution import Execution
    from .slave import Simulator

__all__ = ["Observer", "Recorder", "ProgressBar", "want_progress"]


class Observer:
    """Told about the run's events; may expose variables in ``setup`` and read ``Simulator.values``."""

    def setup(self, execution: "Execution") -> None:
        pass

    def simulation_initialized(self, execution: "Execution", step: int, time: float) -> None:
        pass

    def step_complete(self, execution: "Execution", step: int, time: float) -> None:
        """Communication point ``step`` (time t_step) was reached by every FMU due."""

    def simulation_ended(self, execution: "Execution", step: int, time: float,
                         error: BaseException | None) -> None:
        pass



class Recorder(Observer):
    """Record chosen Real variables (default: every output of every instance) every ``record_interval``.

    ``record_interval`` (seconds) or ``every`` (base steps) must be a whole number of base steps; rows are
    taken at t_0 and at every k*h with k a multiple of it (times computed from k). The data is held in
    memory (``series``) and, if ``csv`` is given, written there when the run ends, also after a failure.
    """

    def __init__(self, variables: Iterable[str] | None = None, *, record_interval: float | None = None,
                 every: int | None = None, csv: str | os.PathLike | None = None):
        self.variables = None if variables is None else list(variables)
        self.record_interval, self.every_steps = record_interval, every
        self.csv = None if csv is None else Path(csv)
        self.series: TimeSeries | None = None
        self._cols: list[tuple[Simulator, int]] = []
        self._sims: list[Simulator] = []  # the simulators of the columns (their lazy values refreshed per row)
        self.names: list[str] = []
        self.units: list[str | None] = []
        self._data = np.empty((0, 0))
        self._steps = np.empty(0, dtype=np.int64)
        self._n = 0
        self._start, self._h = 0.0, 1.0

    def setup(self, execution: "Execution") -> None:
        h = execution.system.base_step
        if self.every_steps is not None and self.record_interval is not None:
            raise ConfigError("give a recording interval or a step count, not both")
        if self.every_steps is not None:
            every = self.every_steps
            if isinstance(every, bool) or not isinstance(every, int) or every < 1:
                raise ConfigError(f"recording every {every!r} steps: must be an integer >= 1")
        elif self.record_interval is not None:
            every = steps_of(self.record_interval, h, "recording interval")
            if every < 1:
                raise ConfigError(f"recording interval {self.record_interval!r} s is shorter than the base step")
        else:
            every = 1
        self.every = every
        names = self.variables
        if names is None:
            names = [f"{n}.{v}" for n, sim in execution.simulators.items()
                     for v, vi in sim.info.variables.items() if vi.causality == "output" and vi.type == "Real"]
        problems, cols, units = [], [], []
        for q in names:
            try:
                inst, var = split_name(q)
                sim = execution.simulators[inst]
                cols.append((sim, sim.expose(var, lazy=True)))  # read on recording steps only
                units.append(sim.info.variables[var].unit)
            except KeyError:
                problems.append(f"recorded variable '{q}': no instance '{q.split('.', 1)[0]}'")
            except ConfigError as exc:
                problems.append(f"recorded variable '{q}': {exc.problems[0]}")
        if problems:
            raise ConfigError(problems, title="invalid recording")
        self.names, self.units, self._cols = list(names), units, cols
        self._sims = list({id(sim): sim for sim, _ in cols}.values())
        rows = 1024 if execution.n_steps is None else execution.n_steps // every + 1
        self._data = np.empty((rows, len(cols)))
        self._steps = np.empty(rows, dtype=np.int64)
        self._n = 0
        self._start, self._h = execution.system.start_time, execution.system.base_step

    def _record(self, execution: "Execution", step: int) -> None:
        n = self._n
        if n == len(self._steps):  # open-ended stepping: grow
            self._data = np.concatenate([self._data, np.empty_like(self._data)])
            self._steps = np.concatenate([self._steps, np.empty_like(self._steps)])
        for sim in self._sims:
            sim.refresh(None, step)
        self._data[n] = [sim.values[i] for sim, i in self._cols]
        self._steps[n] = step
        self._n = n + 1

    def simulation_initialized(self, execution, step, time):
        self._record(execution, step)

    def step_complete(self, execution, step, time):
        if step % self.every == 0:
            self._record(execution, step)

    def simulation_ended(self, execution, step, time, error):
        self.series = self.result()
        if self.csv is not None:
            self.series.to_csv(self.csv)

    def result(self) -> TimeSeries:
        n = self._n
        # t_k = t_0 + k*h from the integer k, elementwise as in Execution.time_of
        times = np.array([self._start + int(k) * self._h for k in self._steps[:n]], dtype=float)
        return TimeSeries(times, list(self.names), self._data[:n].copy(), list(self.units))


class ProgressBar(Observer):
    """A one-line progress bar on ``stream`` (stderr), drawn only once a run has taken ``after`` seconds
    of wall time, at most every ``every`` seconds; cleared at the end."""

    def __init__(self, total_steps: int, label: str = "", stream=None, after: float = 2.0, every: float = 0.2,
                 width: int = 30):
        self.total = max(1, int(total_steps))
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.after, self.every, self.width = after, every, width
        self.drawn = False
        self._check_every = 64

    def setup(self, execution):
        self.t0 = _time.perf_counter()
        self._next = self.t0 + self.after
        self._h = execution.system.base_step

    def step_complete(self, execution, step, time):
        if step % self._check_every:
            return
        now = _time.perf_counter()
        if now < self._next:
            return
        self._next = now + self.every
        frac = min(1.0, step / self.total)
        wall = now - self.t0
        eta = wall * (1.0 - frac) / frac if frac > 0 else math.inf
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        sim = step * self._h
        text = (f"\r{self.label} [{bar}] {100 * frac:5.1f}%  t = {sim:.3f} s  rtf {sim / wall:.3g}  "
                f"eta {eta:.0f} s ")
        self.stream.write(text)
        self.stream.flush()
        self.drawn = True

    def simulation_ended(self, execution, step, time, error):
        if self.drawn:
            self.stream.write("\r" + " " * (self.width + len(self.label) + 60) + "\r")
            self.stream.flush()


def want_progress(quiet: bool, stream=None) -> bool:
    stream = stream if stream is not None else sys.stderr
    if quiet:
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
