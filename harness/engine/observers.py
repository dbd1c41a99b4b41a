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
from .files import OutputError, RowJournal
from .system import split_name, steps_of
from .timeseries import TimeSeries

if TYPE_CHECKING:
    from .execution import Execution
    from .slave import Simulator

__all__ = ["Observer", "Recorder", "ProgressBar", "want_progress", "tell_ended"]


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


def tell_ended(execution) -> list[str]:
    """Tell every observer of a run (co-simulation or Model Exchange) that it ended; an observer's failure
    becomes a problem line instead of an exception, because the caller must still free the FMUs."""
    problems: list[str] = []
    for o in execution.observers:
        try:
            o.simulation_ended(execution, execution.step_count, execution.time, execution.error)
        except Exception as exc:
            problems.append(f"observer {type(o).__name__}: {exc}")
    return problems


class Recorder(Observer):
    """Record chosen Real variables (default: every output of every instance) every ``record_interval``.

    ``record_interval`` (seconds) or ``every`` (base steps) must be a whole number of base steps; rows are
    taken at t_0, at every k*h with k a multiple of it (times computed from k), and at the end of a run
    that ended without an error when its last step is off that grid (the final state is always there).

    With ``csv``, rows are streamed there as they come (harness/engine/files.py ``RowJournal``, the
    results.csv dialect of harness/engine/timeseries.py): kept in a block of at most ``block_bytes``, which
    is written when full or ``flush_interval`` s (wall time) after the previous write, fsynced every
    ``sync_interval`` s and at the end. Memory is then bounded whatever the duration: the block, plus an
    in-memory copy (``series``) of at most ``memory_rows`` rows, every row while they fit, then every 2nd,
    4th... (``series.stride``), always with the last row. A write that fails stops the run (the master
    reports the observer's error) and is kept in ``failure``. Without ``csv`` every row is kept in memory.
    """

    memory_rows = 1 << 16
    block_bytes = 1 << 18
    flush_interval = 1.0
    sync_interval = 5.0

    def __init__(self, variables: Iterable[str] | None = None, *, record_interval: float | None = None,
                 every: int | None = None, csv: str | os.PathLike | None = None):
        self.variables = None if variables is None else list(variables)
        self.record_interval, self.every_steps = record_interval, every
        self.csv = None if csv is None else Path(csv)
        self.series: TimeSeries | None = None
        self.journal: RowJournal | None = None
        self.failure: OutputError | None = None
        self._cols: list[tuple[Simulator, int]] = []
        self._sims: list[Simulator] = []  # the simulators of the columns (their lazy values refreshed per row)
        self.names: list[str] = []
        self.units: list[str | None] = []
        self._start, self._h = 0.0, 1.0
        self._reset_rows(0)

    def _reset_rows(self, ncols: int) -> None:
        self._block_rows = max(8, min(4096, self.block_bytes // (8 * (ncols + 1))))
        self._block = np.empty((self._block_rows, ncols))
        self._bsteps = np.empty(self._block_rows, dtype=np.int64)
        self._bn = 0  # rows in the block
        self.rows = 0  # rows recorded (written or in the block)
        self._done = 0  # rows moved out of the block
        self._mem = np.empty((0, ncols))
        self._mem_steps = np.empty(0, dtype=np.int64)
        self._mn, self._stride = 0, 1
        self._last: tuple[int, np.ndarray] | None = None  # the last row moved out of the block
        self._last_step = -1
        self._row_format = ",".join(["%.17g"] * (ncols + 1)) + "\n"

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
        if execution.n_steps is not None and every > execution.n_steps:
            execution.warnings.append(f"the recording interval ({every} steps) is longer than the run "
                                      f"({execution.n_steps} steps): only t_0 and the final state are recorded")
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
        self._reset_rows(len(cols))
        self._start, self._h = execution.system.start_time, execution.system.base_step

    # ------------------------------------------------------------------ recording
    def _record(self, step: int) -> None:
        for sim in self._sims:  # values read only on recording steps are fetched now
            sim.refresh(None, step)
        b = self._bn
        self._block[b] = [sim.values[i] for sim, i in self._cols]
        self._bsteps[b] = step
        self._bn = b + 1
        self.rows += 1
        self._last_step = step
        if b + 1 == self._block_rows or (self.journal is not None and _time.monotonic() >= self._next_flush):
            self._flush()

    def _times(self, steps: np.ndarray) -> np.ndarray:
        # t_k = t_0 + k*h from the integer k, elementwise as in Execution.time_of (the same IEEE operations)
        return self._start + steps.astype(float) * self._h

    def _flush(self) -> None:
        """Move the block out: to the journal (one write), and the rows the stride keeps to memory."""
        n = self._bn
        if n == 0:
            return
        steps, data = self._bsteps[:n], self._block[:n]
        self._bn = 0
        if self.journal is not None:
            table = np.column_stack([self._times(steps), data]).tolist()
            fmt = self._row_format
            try:
                self.journal.append("".join([fmt % tuple(r) for r in table]).encode("ascii"), n)
                now = _time.monotonic()
                self._next_flush = now + self.flush_interval
                if now >= self._next_sync:
                    self.journal.sync()
                    self._next_sync = now + self.sync_interval
            except OutputError as exc:
                self.failure = exc
                raise
        self._keep(steps, data)

    def _keep(self, steps: np.ndarray, data: np.ndarray) -> None:
        first, n = self._done, len(steps)
        self._done += n
        self._last = (int(steps[-1]), data[-1].copy())
        sel = slice((-first) % self._stride, n, self._stride)  # rows i with i % stride == 0
        steps, data = steps[sel], data[sel]
        need = self._mn + len(steps)
        if need > len(self._mem_steps):  # grow by doubling (a cap of memory_rows with csv)
            cap = max(need, 2 * len(self._mem_steps), 64)
            if self.journal is not None:
                cap = min(cap, max(self.memory_rows, need))
            mem, mem_steps = np.empty((cap, self._mem.shape[1])), np.empty(cap, dtype=np.int64)
            mem[:self._mn], mem_steps[:self._mn] = self._mem[:self._mn], self._mem_steps[:self._mn]
            self._mem, self._mem_steps = mem, mem_steps
        self._mem[self._mn:need], self._mem_steps[self._mn:need] = data, steps
        self._mn = need
        while self.journal is not None and self._mn > self.memory_rows:  # keep every other row: bounded
            keep = slice(0, self._mn, 2)
            kept = len(range(*keep.indices(self._mn)))
            self._mem[:kept], self._mem_steps[:kept] = self._mem[keep].copy(), self._mem_steps[keep].copy()
            self._mn, self._stride = kept, 2 * self._stride

    def simulation_initialized(self, execution, step, time):
        if self.csv is not None:
            header = ["time [s]"] + [f"{n} [{u or ''}]" for n, u in zip(self.names, self.units)]
            self.journal = RowJournal(self.csv, (",".join(header) + "\n").encode("utf-8"))
            now = _time.monotonic()
            self._next_flush, self._next_sync = now + self.flush_interval, now + self.sync_interval
        self._record(step)

    def step_complete(self, execution, step, time):
        if step % self.every == 0:
            self._record(step)

    def simulation_ended(self, execution, step, time, error):
        try:
            if error is None and self.rows and self._last_step != step:
                self._record(step)  # the final state, off the recording grid
            if self.failure is None:
                self._flush()
        finally:
            self.series = self.result()
            if self.journal is not None:
                try:
                    self.journal.close()
                except OutputError as exc:
                    self.failure = self.failure or exc
                    raise

    def result(self) -> TimeSeries:
        """The rows in memory (every one, or every ``stride``-th and the last), as a TimeSeries."""
        steps, data = self._mem_steps[:self._mn], self._mem[:self._mn]
        b, last = self._bn, self._last
        if b:  # rows still in the block
            sel = slice((-self._done) % self._stride, b, self._stride)
            steps = np.concatenate([steps, self._bsteps[:b][sel]])
            data = np.concatenate([data, self._block[:b][sel]])
            last = (int(self._bsteps[b - 1]), self._block[b - 1])
        if last is not None and (not len(steps) or steps[-1] != last[0]):
            steps = np.append(steps, last[0])
            data = np.vstack([data, last[1][None, :]])
        series = TimeSeries(self._times(steps), list(self.names), data.copy(), list(self.units))
        series.stride = self._stride
        return series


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
        try:
            self.stream.write(text)
            self.stream.flush()
        except (OSError, ValueError):  # the terminal went away (SIGHUP): draw nothing more, keep running
            self._next = math.inf
            return
        self.drawn = True

    def simulation_ended(self, execution, step, time, error):
        if self.drawn:
            try:
                self.stream.write("\r" + " " * (self.width + len(self.label) + 60) + "\r")
                self.stream.flush()
            except (OSError, ValueError):
                pass


def want_progress(quiet: bool, stream=None) -> bool:
    stream = stream if stream is not None else sys.stderr
    if quiet:
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False
