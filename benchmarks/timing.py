"""Timing helpers shared by the benchmark scripts (the timing itself is harness/reference/kernels.py, the one
``flexarm bench`` uses: interleaved blocks, the 10th percentile beside the median), and loading a baseline copy
of a package (a directory, or a git revision exported to a temporary directory) to time old against new in one
run."""
from __future__ import annotations

import atexit
import importlib
import importlib.util
import io
import subprocess
import sys
import tarfile
import tempfile
from pathlib import Path

from harness.reference.kernels import (  # noqa: F401  (re-exported for the benchmark scripts)
    calls_per_block, per_call_samples_interleaved, per_call_stats_interleaved, per_call_us,
    per_call_us_interleaved, percentile)

ROOT = Path(__file__).resolve().parents[1]


def load_baseline(path: Path, submodule: str):
    """``submodule`` of a copy of the controllers package at ``path`` (imported as ``controllers_baseline``,
    its relative imports resolved inside the copy)."""
    return load_package_copy(path, "controllers", "controllers_baseline", submodule)


def export_revision(rev: str, packages=("plant", "controllers")) -> Path:
    """The given packages of git revision ``rev`` of this repository, exported to a temporary directory that
    is removed at interpreter exit; returns the directory (holding one folder per package)."""
    tmp = tempfile.TemporaryDirectory(prefix="flexarm-baseline-")
    atexit.register(tmp.cleanup)
    out = Path(tmp.name)
    try:
        blob = subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", rev, *packages],
                              check=True, capture_output=True).stdout
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", b"") or b""
        raise SystemExit(f"--baseline-rev {rev}: git archive failed: {detail.decode(errors='replace').strip() or exc}")
    with tarfile.open(fileobj=io.BytesIO(blob)) as tar:
        tar.extractall(out, filter="data")
    return out


def load_package_copy(path: Path, package: str, alias: str, submodule: str):
    """``submodule`` of a copy of ``package`` at ``path`` imported as ``alias`` (its relative imports resolved
    inside the copy; its absolute imports of other packages resolve to the current tree)."""
    path = Path(path).resolve()
    init = path / "__init__.py"
    if not init.is_file():
        raise SystemExit(f"baseline {package} at {path}: not a package directory (no __init__.py)")
    if alias not in sys.modules:
        spec = importlib.util.spec_from_file_location(alias, init, submodule_search_locations=[str(path)])
        mod = importlib.util.module_from_spec(spec)
        sys.modules[alias] = mod
        spec.loader.exec_module(mod)
    return importlib.import_module(f"{alias}.{submodule}")
