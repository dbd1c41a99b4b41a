"""Timing helpers shared by the benchmark scripts: block-median microseconds per call, optionally with the
functions' blocks interleaved (fair under a varying machine load), the 10th percentile beside the median (on a
shared machine the low percentile is the better estimate of the cost itself, the median of what a run sees),
and loading a baseline copy of a package (a directory, or a git revision exported to a temporary directory) to
time old against new in one run."""
from __future__ import annotations

import atexit
import gc
import importlib
import importlib.util
import io
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def calls_per_block(fn, block_ms: float) -> int:
    """Calls per block so that one block lasts about ``block_ms`` (after one warm-up call)."""
    fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > block_ms * 1e-3 / 4 or n > 1 << 22:
            break
        n *= 2
    return max(1, int(n * (block_ms * 1e-3) / max(dt, 1e-9)))


def per_call_samples_interleaved(fns: dict, blocks: int = 15, block_ms: float = 40.0) -> dict:
    """Per function, the mean microseconds per call of each block, the functions' blocks alternating
    (A B C A B C ...), so that a change of machine load hits every function alike."""
    ns = {k: calls_per_block(f, block_ms) for k, f in fns.items()}
    samples: dict = {k: [] for k in fns}
    gc_was = gc.isenabled()
    gc.disable()  # a collection inside a block would be charged to whichever function ran then
    try:
        for _ in range(blocks):
            for k, fn in fns.items():
                n = ns[k]
                t0 = time.perf_counter()
                for _ in range(n):
                    fn()
                samples[k].append((time.perf_counter() - t0) / n * 1e6)
    finally:
        if gc_was:
            gc.enable()
    return samples


def percentile(values, p: float) -> float:
    """The p-th percentile (0..100) of ``values`` by linear interpolation between order statistics."""
    v = sorted(values)
    if not v:
        raise ValueError("percentile of no values")
    x = (len(v) - 1) * p / 100.0
    lo = int(x)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (x - lo)


def per_call_stats_interleaved(fns: dict, blocks: int = 15, block_ms: float = 40.0) -> dict:
    """{name: {"p10": us, "median": us}} per call over interleaved blocks (see per_call_samples_interleaved)."""
    samples = per_call_samples_interleaved(fns, blocks, block_ms)
    return {k: {"p10": percentile(v, 10.0), "median": statistics.median(v)} for k, v in samples.items()}


def per_call_us_interleaved(fns: dict, blocks: int = 15, block_ms: float = 40.0) -> dict:
    """Median over blocks of the mean microseconds per call of each function, their blocks alternating."""
    samples = per_call_samples_interleaved(fns, blocks, block_ms)
    return {k: statistics.median(v) for k, v in samples.items()}


def per_call_us(fn, blocks: int = 15, block_ms: float = 40.0) -> float:
    """Median over blocks of the mean microseconds per call."""
    return per_call_us_interleaved({"f": fn}, blocks, block_ms)["f"]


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
