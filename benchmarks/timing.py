"""Timing helpers shared by the benchmark scripts: block-median microseconds per call, optionally with the
functions' blocks interleaved (fair under a varying machine load; harness/reference/kernels.py, the timing
``flexarm bench`` uses), and loading a baseline copy of a package to time old against new in one run."""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

from harness.reference.kernels import calls_per_block, per_call_us, per_call_us_interleaved  # noqa: F401


def load_baseline(path: Path, submodule: str):
    """``submodule`` of a copy of the controllers package at ``path`` (imported as ``controllers_baseline``,
    its relative imports resolved inside the copy)."""
    path = Path(path).resolve()
    init = path / "__init__.py"
    if not init.is_file():
        raise SystemExit(f"--baseline {path}: not a package directory (no __init__.py)")
    name = "controllers_baseline"
    spec = importlib.util.spec_from_file_location(name, init, submodule_search_locations=[str(path)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return importlib.import_module(f"{name}.{submodule}")
