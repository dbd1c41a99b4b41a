"""Per-step overhead of the master against a hand-written FMPy loop on the same FMUs, in one run.

A ring of ``n_fmus`` instances of one FMU with a Real input ``u`` and output ``y`` (instance i's y
feeds instance i+1's u) is stepped ``n_steps`` times, Gauss-Seidel, at one base step:

- by hand: FMU2Slave per instance, then per step and instance ``setReal([u]) ; doStep(k*h, h) ;
  getReal([y])`` with FMPy's list API (the loop a user would write, without recording);
- by the master: ``simulate`` with nothing recorded, and again recording every output every step.

The difference per macro step is the master's overhead (its exchange, ordering, observers); the FMU's
own compute time is in both and cancels. Since that difference is small against the FMU calls and the
machine's noise, ``master_bookkeeping`` also times the master with the FMI calls replaced by no-ops. Report ratios measured in the same run (design §5), never
timed assertions.
"""
from __future__ import annotations

import os
import shutil
import time
from pathlib import Path

from harness.engine.execution import Execution, simulate
from harness.engine.fmu import fmu_info
from harness.engine.observers import Recorder
from harness.engine.system import System

__all__ = ["master_overhead", "master_bookkeeping", "hand_loop"]


def hand_loop(fmu: str | os.PathLike, n_steps: int, n_fmus: int, h: float = 1e-3) -> float:
    """Wall seconds of the plain FMPy loop (instantiation and initialization excluded)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    info = fmu_info(fmu)
    unzip = extract(str(fmu))
    vu = info.variables["u"].value_reference
    vy = info.variables["y"].value_reference
    slaves = []
    try:
        for i in range(n_fmus):
            s = FMU2Slave(guid=info.guid, unzipDirectory=unzip, modelIdentifier=info.model_identifier,
                          instanceName=f"hand{i}")
            s.instantiate(loggingOn=True)
            s.setupExperiment(startTime=0.0)
            s.enterInitializationMode()
            s.exitInitializationMode()
            slaves.append(s)
        y = [s.getReal([vy])[0] for s in slaves]
        t0 = time.perf_counter()
        for k in range(n_steps):
            t = k * h
            for i, s in enumerate(slaves):
                s.setReal([vu], [y[i - 1]])
                s.doStep(t, h)
                y[i] = s.getReal([vy])[0]
        return time.perf_counter() - t0
    finally:
        for s in slaves:
            s.terminate()
            s.freeInstance()
        shutil.rmtree(unzip, ignore_errors=True)


def _ring(fmu: Path, n_fmus: int, h: float) -> System:
    """``n_fmus`` instances of ``fmu``, instance i's y feeding instance i+1's u (and the last the first)."""
    s = System("bench", base_step=h)
    for i in range(n_fmus):
        s.add(f"f{i}", fmu)
    for i in range(n_fmus):
        s.connect(f"f{i - 1 if i else n_fmus - 1}.y", f"f{i}.u")
    return s


def _prepared(fmu: Path, n_steps: int, n_fmus: int, h: float, record_all: bool) -> Execution:
    """An execution of the ring, recording every output or nothing."""
    ex = Execution(_ring(fmu, n_fmus, h))
    ex.add_observer(Recorder(None if record_all else []))
    return ex


def _master(fmu: Path, n_steps: int, n_fmus: int, h: float, record_all: bool) -> float:
    s = _ring(fmu, n_fmus, h)
    t0 = time.perf_counter()
    r = simulate(s, n_steps * h, record=None if record_all else [])
    wall = time.perf_counter() - t0
    r.raise_for_status()
    return wall


def _master_stepping_only(fmu: Path, n_steps: int, n_fmus: int, h: float, record_all: bool) -> float:
    """Stepping time only (setup and initialization excluded), as for the hand loop."""
    with _prepared(fmu, n_steps, n_fmus, h, record_all) as ex:
        ex.setup(n_steps * h)
        ex.initialize()
        t0 = time.perf_counter()
        ex.run()
        return time.perf_counter() - t0


def master_bookkeeping(fmu: Path, n_steps: int, n_fmus: int, h: float = 1e-3, record_all: bool = False) -> float:
    """Wall seconds of the master's own work: the same run with doStep/getReal/setReal replaced by no-ops
    after initialization (what is left is ordering, exchange, hold/delay logic and observers)."""
    with _prepared(fmu, n_steps, n_fmus, h, record_all) as ex:
        ex.setup(n_steps * h)
        ex.initialize()
        for sim in ex.simulators.values():
            sim._doStep = lambda c, t, hh, flag: 0
            sim._getReal = sim._setReal = lambda c, vr, n, buf: 0
        t0 = time.perf_counter()
        ex.run()
        return time.perf_counter() - t0


def master_overhead(fmu: str | os.PathLike, n_steps: int = 20000, n_fmus: int = 2, repeat: int = 3,
                    h: float = 1e-3) -> dict:
    """Best-of-``repeat`` wall times per macro step (microseconds) and the master's overhead."""
    fmu = Path(fmu)
    hand = min(hand_loop(fmu, n_steps, n_fmus, h) for _ in range(repeat))
    bare = min(_master_stepping_only(fmu, n_steps, n_fmus, h, False) for _ in range(repeat))
    rec = min(_master_stepping_only(fmu, n_steps, n_fmus, h, True) for _ in range(repeat))
    whole = min(_master(fmu, n_steps, n_fmus, h, True) for _ in range(repeat))
    own = min(master_bookkeeping(fmu, n_steps, n_fmus, h, False) for _ in range(repeat))
    own_rec = min(master_bookkeeping(fmu, n_steps, n_fmus, h, True) for _ in range(repeat))
    us = 1e6 / n_steps
    return {
        "n_steps": n_steps, "n_fmus": n_fmus,
        "hand_us_per_step": hand * us,
        "master_us_per_step": bare * us,
        "master_recording_us_per_step": rec * us,
        "simulate_us_per_step": whole * us,  # includes setup, instantiation, CSV-free recording
        "overhead_us_per_step": (bare - hand) * us,
        "overhead_recording_us_per_step": (rec - hand) * us,
        "ratio_master_to_hand": bare / hand,
        "bookkeeping_us_per_step": own * us,  # FMI calls stubbed out: the master's own cost
        "bookkeeping_recording_us_per_step": own_rec * us,
    }


if __name__ == "__main__":  # python -m harness.studies.bench_master FMU [n_steps]
    import json
    import sys

    print(json.dumps(master_overhead(sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 20000), indent=1))
