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
"""
from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np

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
        """Write the results.csv dialect (see the module docstring); returns the path."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        header = ["time [s]"] + [f"{n} [{u or ''}]" for n, u in zip(self.names, self.units)]
        table = np.column_stack([self.times, self.data]) if len(self) else np.zeros((0, 1 + len(self.names)))
        with open(path, "w", encoding="utf-8", newline="") as f:
            f.write(",".join(header) + "\n")
            np.savetxt(f, table, delimiter=",", fmt="%.17g")
        return path

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> "TimeSeries":
        """Read a results.csv (names and units from the header), or a CSV of plain names (FMPy's)."""
        path = Path(path)
        with open(path, encoding="utf-8", newline="") as f:
            header = next(csv.reader(f), [])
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
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        if table.size == 0:
            table = np.zeros((0, len(names)))
        return cls(table[:, 0].copy(), names[1:], table[:, 1:].copy(), units[1:])
