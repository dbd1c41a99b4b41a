"""Build the catalog FMUs (``flexarm build``): ``build(robot="all", out=DEFAULT_OUT) -> list[Path]``.

Each FMU bundles plant/, controllers/ and fmus/{base,runtime}.py, so it runs in any Python with numpy and
scipy (pythonfmu's wrapper puts resources/ first on sys.path). Builds run in child processes
(fmus.builder), ``jobs`` at a time.
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable

from .builder import build_fmu
from .catalog import RUNTIME_FMUS_FILES, Entry, entries

__all__ = ["build", "build_entry", "DEFAULT_OUT", "bundled_packages"]

DEFAULT_OUT = Path(__file__).resolve().parent / "build"
"""Default output folder (fmus/build/, not committed)."""


def bundled_packages() -> list[Path]:
    """The packages every catalog FMU carries in resources/."""
    import controllers
    import plant

    return [Path(plant.__file__).resolve().parent, Path(controllers.__file__).resolve().parent]


def build_entry(e: Entry, out: str | os.PathLike = DEFAULT_OUT) -> Path:
    """Build one catalog FMU into ``out``; returns its path (``<Robot><Kind>.fmu``)."""
    return build_fmu(e.script, out, e.module_name, bundled_packages(), model_name=e.model_name,
                     settings=e.settings, fmus_files=RUNTIME_FMUS_FILES)


def build(robot: str = "all", out: str | os.PathLike = DEFAULT_OUT, jobs: int | None = None,
          progress: Callable[[Entry, Path, float], None] | None = None) -> list[Path]:
    """Build every catalog FMU of ``robot`` (a preset name or ``"all"``) into ``out``; returns the paths in
    catalog order. ``jobs``: parallel builds (default: the CPU count, at most 4). ``progress(entry, path,
    seconds)`` is called as each one finishes. Raises KeyError for an unknown robot."""
    todo = entries(robot)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = jobs or min(4, os.cpu_count() or 1)

    def one(e: Entry) -> Path:
        t0 = time.perf_counter()
        path = build_entry(e, out)
        if progress is not None:
            progress(e, path, time.perf_counter() - t0)
        return path

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(one, todo))
