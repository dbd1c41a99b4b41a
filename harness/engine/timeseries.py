"""Recorded values of a run: the one time-series class of the package, and its one CSV dialect.

:class:`TimeSeries` holds ``times`` (n,), ``data`` (n, m) with columns ``names`` (``"instance.variable"``)
and their ``units``. Every master writes it (harness/engine/observers.py ``Recorder``, the third-party
adapters of harness/interop/thirdparty.py), a run's ``results.csv`` is it on disk, and everything that reads
results reads it back with :meth:`TimeSeries.from_csv`.

The CSV dialect (``results.csv``): one header line, then one row per recorded instant. The header holds
``time [s]`` and one ``INSTANCE.VARIABLE [UNIT]`` per column (the unit as the FMU declares it, SI: rad,
rad/s, m, V, A, N.m...; ``[]`` when none); values with 17 significant digits, so they read back bit for
bit. Variable names contain no spaces, so a column splits at its last ``" ["``. :meth:`from_csv` also reads
a header of plain (possibly quoted) names, as ``fmpy simulate --output-file`` writes it, so a container
FMU run by FMPy's command line compares with a master's run.

A run writes results.csv row by row while it records (harness/engine/files.py ``RowJournal``), so the file
of a run that was killed ends at its last whole row, or, if the process died inside a write (SIGKILL, power
loss), in a row without its newline. Readers take the rows that end with a newline and leave a cut last
line out (:meth:`from_csv`, :meth:`iter_csv`). Whether the file is complete is said by the run's
summary.json, written (atomically) after results.csv is closed: its ``rows`` is the number of data rows
and its ``status`` how the run ended; no summary.json means the run did not finish writing.
"""
from __future__ import annotations

import csv
import itertools
import os
from pathlib import Path
from typing import Iterable, Iterator, Sequence

import numpy as np

from .files import atomic_file

__all__ = ["TimeSeries"]


class TimeSeries:
    """Columns by name (``series["plant.theta[1]"]``, ``series["time"]``), with ``names``, ``units``,
    ``times`` and ``data``."""

    def __init__(self, times, names: Iterable[str], data, units: Sequence[str | None] | None = None):
        self.times = np.asarray(times, dtype=float)
        self.names = list(names)
        self.data = np.asarray(data, dtype=float).reshape(len(self.times), len(self.names))
        self.units = list(units) if units else [None] * len(self.names)
        self._index = {n: i for i, n in enumerate(self.names)}
        self.stride = 1  # > 1: every stride-th recorded row (and the last), as a Recorder keeps a long run

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.times
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"'{name}' was not recorded") from None

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self._index

    def __len__(self) -> int:
        return len(self.times)

    def unit(self, name: str) -> str | None:
        return self.units[self._index[name]]

    def matrix(self, names: Sequence[str]) -> np.ndarray:
        """The columns ``names`` side by side, shape (n, len(names))."""
        return np.column_stack([self[n] for n in names]) if names else np.zeros((len(self), 0))

    # ------------------------------------------------------------------ CSV
    def to_csv(self, path: str | os.PathLike) -> Path:
        """Write the results.csv dialect (see the module docstring), complete or not at all; returns the path."""
        path = Path(path)
        header = ["time [s]"] + [f"{n} [{u or ''}]" for n, u in zip(self.names, self.units)]
        table = np.column_stack([self.times, self.data]) if len(self) else np.zeros((0, 1 + len(self.names)))
        fmt = ",".join(["%.17g"] * table.shape[1]) + "\n"
        with atomic_file(path) as f:
            f.write(",".join(header) + "\n")
            for row in table.tolist():
                f.write(fmt % tuple(row))
        return path

    @staticmethod
    def _header(path: Path, f) -> tuple[list[str], list[str | None]]:
        header = next(csv.reader([f.readline()]), [])
        names, units = [], []
        for col in header:
            if col.endswith("]") and " [" in col:
                n, u = col.rsplit(" [", 1)
                names.append(n)
                units.append(u[:-1] or None)
            else:
                names.append(col)
                units.append(None)
        if not names or names[0] != "time":
            raise ValueError(f"{path}: first column is {names[0] if names else None!r}, not time")
        return names, units

    @staticmethod
    def _rows(lines: list[str], ncols: int) -> np.ndarray:
        if lines and not lines[-1].endswith("\n"):  # cut inside its last row (see the module docstring)
            lines = lines[:-1]
        if not lines:
            return np.zeros((0, ncols))
        return np.loadtxt(lines, delimiter=",", ndmin=2)

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> "TimeSeries":
        """Read a results.csv (names and units from the header), or a CSV of plain names (FMPy's); a last
        line without its newline (a file cut by a killed process) is left out."""
        path = Path(path)
        with open(path, encoding="utf-8", newline="") as f:
            names, units = cls._header(path, f)
            table = cls._rows(f.readlines(), len(names))
        return cls(table[:, 0].copy(), names[1:], table[:, 1:].copy(), units[1:])

    @classmethod
    def iter_csv(cls, path: str | os.PathLike, rows: int = 1 << 15) -> Iterator["TimeSeries"]:
        """A results.csv in pieces of at most ``rows`` rows (bounded memory for a file of any length)."""
        path = Path(path)
        with open(path, encoding="utf-8", newline="") as f:
            names, units = cls._header(path, f)
            while True:
                lines = list(itertools.islice(f, rows))
                if not lines:
                    return
                table = cls._rows(lines, len(names))
                if len(table):
                    yield cls(table[:, 0].copy(), names[1:], table[:, 1:].copy(), units[1:])
