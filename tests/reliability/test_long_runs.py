"""Issue 9 part 5 (short form): instantiate/step/terminate/free cycles of FMUs in one process without a crash,
a hang or memory growth above the bound. Default run: 200 cycles of three kinds (a plant, a controller, the
adaptive controller); ``-m slow``: 1000 cycles of every kind of the 2-link and 6-link robots. The 10-minute
soak and the 1000-cycle table of every catalog kind are benchmarks/soak.py (not run in CI). Figures:
docs/reliability.md, section Memory.

What grew before (the bound was 64 KiB per cycle, measured 8-39): pythonfmu 0.7.0's fmi2Instantiate runs
the slave module's source a second time and never releases the MRO lists it builds, so every instantiation
kept one copy of the slave class alive (functions, code objects), and added one sys.path entry. fmus/fmi/
now hands back the existing class for that second run and drops the repeated sys.path entry; what remains
is the wrapper's lists and class reprs (37-49 blocks, ~3 KiB per cycle). The tests check the mechanism (no
class copies, no sys.path growth, the module dict's reference count does not fall) and the growth itself:
Python memory blocks (exact, ``sys.getallocatedblocks``) and RSS per cycle.
"""
from __future__ import annotations

import gc
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import cycle_fmu, rss_kib  # noqa: E402

WARMUP = 50  # cycles: the first load imports numpy/scipy/plant into the process (~110 MiB, once)
BOUND_KIB_PER_CYCLE = 12
RSS_SLACK_KIB = 1024
"""RSS growth after the warm-up may be at most BOUND_KIB_PER_CYCLE per cycle + RSS_SLACK_KIB (the allocator
takes memory in steps: over the 150 cycles of the short form, +-1 MiB shows as +-7 KiB per cycle). Measured
over 1000 cycles of each of the 39 catalog kinds in one process: 0.0-9.0 KiB per cycle, median 2.7 (the 9.0
is T3776Case2Plant after 20 other FMUs, with the same blocks as every plant; 2.0-4.0 alone); 200 cycles of
the CI kinds: 1.4-12.3 (0.2-1.8 MiB). Before the fix: 8-39 KiB per cycle."""
BOUND_BLOCKS_PER_CYCLE = 75
"""Python memory blocks (``sys.getallocatedblocks``) still allocated per cycle: the wrapper's leaked MRO lists
and class reprs, set by the classes the slave script binds at module level. Measured 37-49 for every catalog
kind; before the fix 99-290 (the class copy)."""


def probe_cycles(fmu_path: Path, cycles: int, steps: int = 5, h: float = 1e-3, sample_every: int = 50,
                 warmup: int = WARMUP, reset: bool = False) -> dict:
    """``cycles`` x (load, fmi2Instantiate, setupExperiment, initialization, ``steps`` doSteps, fmi2Terminate,
    fmi2FreeInstance + unload) of one FMU in this process (tests.reliability.common.cycle_fmu), sampling
    every ``sample_every`` cycles the RSS (KiB) and the Python memory blocks (after a gc). Returns the
    samples (the first before any cycle), the per-cycle growth after ``warmup`` cycles, and after the warm-up
    and at the end: sys.path length, copies of the slave class alive, the slave module dict's refcount.
    ``reset``: the cycles of a kept instance (fmi2Reset instead of free + instantiate)."""
    def probe(unzipdir) -> dict:
        gc.collect()
        module_name = (Path(unzipdir) / "resources" / "slavemodule.txt").read_text().strip()
        mod = sys.modules.get(module_name)
        return {"rss": rss_kib(), "blocks": sys.getallocatedblocks(), "path": len(sys.path),
                "classes": sum(1 for o in gc.get_objects() if isinstance(o, type) and o.__module__ == module_name),
                "dict_refs": sys.getrefcount(vars(mod)) if mod is not None else 0}

    t0 = time.perf_counter()
    samples = cycle_fmu(fmu_path, cycles, steps, h, sample_every, probe=probe, reset=reset)
    seconds = time.perf_counter() - t0
    k = warmup // sample_every
    first, last, n = samples[k], samples[-1], cycles - warmup
    return {"samples": samples, "seconds": seconds, "cycles": cycles, "warm": first, "end": last,
            "kib_per_cycle": (last["rss"] - first["rss"]) / n,
            "blocks_per_cycle": (last["blocks"] - first["blocks"]) / n}


def check(r: dict) -> dict:
    warm, end = r["warm"], r["end"]
    assert end["path"] <= warm["path"], ("sys.path grows per instantiation", warm["path"], end["path"])
    assert end["classes"] <= warm["classes"] + 1, ("copies of the slave class stay alive", warm, end)
    assert end["dict_refs"] >= warm["dict_refs"], ("the slave module dict loses references", warm, end)
    assert r["blocks_per_cycle"] <= BOUND_BLOCKS_PER_CYCLE, (r["blocks_per_cycle"], r["samples"])
    n = r["cycles"] - WARMUP
    assert end["rss"] - warm["rss"] <= BOUND_KIB_PER_CYCLE * n + RSS_SLACK_KIB, (r["kib_per_cycle"], r["samples"])
    return r


@pytest.mark.parametrize("fmu", ["TwoLinkRigidPlant", "TwoLinkRigidCTC", "Ch66LinkAdaptive"])
def test_200_cycles(scenario_fmus, fmu):
    check(probe_cycles(scenario_fmus / f"{fmu}.fmu", 200))


@pytest.mark.slow
@pytest.mark.parametrize("fmu", ["TwoLinkRigidPlant", "TwoLinkRigidMotors", "TwoLinkRigidTrajectory", "TwoLinkRigidCTC",
                                 "TwoLinkRigidCED", "Ch66LinkPlant", "Ch66LinkMotors", "Ch66LinkTrajectory",
                                 "Ch66LinkAdaptive", "Ch66LinkNonAdaptive"])
def test_1000_cycles_of_every_kind(scenario_fmus, fmu):
    check(probe_cycles(scenario_fmus / f"{fmu}.fmu", 1000))


BOUND_BLOCKS_PER_RESET_CYCLE = 1
"""Python memory blocks a cycle of a kept instance (setup ... terminate, fmi2Reset) may leave: the reset only
builds a new instance of the class the wrapper found at instantiation, and nothing of the wrapper's
instantiation leftovers. Measured over cycles 100-1000: 0.3-0.5 for the CI kinds, falling (Ch66LinkPlant over
3000 cycles: 0.15, level over the last 1000); RSS level after cycle 100 (+0.04 MiB over the next 900)."""


@pytest.mark.parametrize("fmu", ["TwoLinkRigidPlant", "TwoLinkRigidCTC", "Ch66LinkAdaptive"])
def test_400_reset_cycles_leave_nothing(scenario_fmus, fmu):
    """The cycle harness/engine/pool.py puts a kept instance through, 400 times: level after a 100-cycle warm-up
    (the first instantiation's caches fill), where a fresh instantiation leaves 37-49 blocks per cycle."""
    r = probe_cycles(scenario_fmus / f"{fmu}.fmu", 400, reset=True, warmup=100)
    warm, end = r["warm"], r["end"]
    assert end["path"] == warm["path"] and end["classes"] == warm["classes"], (warm, end)
    assert r["blocks_per_cycle"] <= BOUND_BLOCKS_PER_RESET_CYCLE, (r["blocks_per_cycle"], r["samples"])
    assert end["rss"] - warm["rss"] <= RSS_SLACK_KIB, (r["kib_per_cycle"], r["samples"])
