"""Worker processes for sweeps and studies: spawned Pythons that import the harness, not an FMU's copy.

A process that has loaded one of our FMUs in-process has that FMU's ``resources/`` folder at the front of
``sys.path`` (pythonfmu puts it there on every instantiation, docs/pythonfmu-quirks.md Q10). ``spawn`` hands the
parent's ``sys.path`` to each worker, so ``import fmus`` there would find the FMU's bundled copy of the
package (slaves and runtime only: no ``fmus.catalog``) before the installed one, and every run would end
in ``ModuleNotFoundError``. :func:`process_pool` starts workers that drop such folders first.
"""
from __future__ import annotations

import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor

__all__ = ["process_pool", "drop_fmu_resource_paths"]


def _is_fmu_resources(entry: str) -> bool:
    """An extracted FMU's resources/ folder: named resources, beside a modelDescription.xml."""
    path = os.path.abspath(entry or os.curdir)
    return (os.path.basename(path) == "resources"
            and os.path.isfile(os.path.join(os.path.dirname(path), "modelDescription.xml")))


def drop_fmu_resource_paths() -> list[str]:
    """Remove FMU resources/ folders from ``sys.path`` and forget modules imported from them; returns the
    removed entries."""
    removed = [p for p in sys.path if _is_fmu_resources(p)]
    if not removed:
        return []
    sys.path[:] = [p for p in sys.path if p not in removed]
    roots = [os.path.abspath(p) + os.sep for p in removed]
    for name, module in list(sys.modules.items()):
        where = getattr(module, "__file__", None) or ""
        if any(os.path.abspath(where).startswith(r) for r in roots):
            del sys.modules[name]
    return removed


def process_pool(jobs: int) -> ProcessPoolExecutor:
    """``jobs`` spawned worker processes (fresh Pythons: FMU instances never share a process's state) whose
    imports resolve to the installed packages."""
    return ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"),
                               initializer=drop_fmu_resource_paths)
