"""Timing helpers shared by the benchmark scripts: block-median microseconds per call, optionally with the
functions' blocks interleaved (fair under a varying machine load), and loading a baseline copy of a package
to time old against new in one run."""
from __future__ import annotations

import gc
import importlib
import importlib.util
import statistics
import sys
import time
from pathlib import Path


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


def per_call_us_interleaved(fns: dict, blocks: int = 15, block_ms: float = 40.0) -> dict:
    """Median over blocks of the mean microseconds per call of each function, their blocks alternating."""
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
    return {k: statistics.median(v) for k, v in samples.items()}


def per_call_us(fn, blocks: int = 15, block_ms: float = 40.0) -> float:
    """Median over blocks of the mean microseconds per call."""
    return per_call_us_interleaved({"f": fn}, blocks, block_ms)["f"]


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
