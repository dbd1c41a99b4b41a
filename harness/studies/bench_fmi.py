"""The cost of the flexarm FMI mechanics per doStep (``flexarm bench``'s ``fmi_step``): a FlexarmSlave with an empty
step (fmus/slaves/bench_empty.py) against a bare pythonfmu slave with the same variables (bench_bare.py), both
built here and stepped through FMPy's raw FMI functions as the master calls them, in interleaved blocks
(harness.reference.kernels: p10 and median per call). ``above_bare`` is what the guard around the model costs:
the issue 17 target is <= 1.5 us per doStep. A set+doStep+get cycle of three values each is timed too."""
from __future__ import annotations

import ctypes
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

from fmus.builder import FMUS_DIR, build_fmu
from harness.reference.kernels import per_call_stats_interleaved

__all__ = ["fmi_step", "SLAVES"]

SLAVES = {"bare": FMUS_DIR / "slaves" / "bench_bare.py", "empty": FMUS_DIR / "slaves" / "bench_empty.py"}


def _instance(fmu: Path, name: str, unzip: Path):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu))
    s = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(fmu), unzipdir=str(unzip)),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    s.instantiate(loggingOn=True)
    s.setupExperiment(startTime=0.0)
    s.enterInitializationMode()
    s.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ins = [vr[n] for n in sorted(vr) if n.startswith("u")]
    outs = [vr[n] for n in sorted(vr) if n.startswith("y")]
    return s, ins, outs


def _calls(s, ins, outs, h: float = 1e-3):
    """(doStep, set+doStep+get) closures on the raw FMI functions, as harness.engine.slave calls them."""
    dll, c = s.dll, s.component
    do, get, set_ = dll.fmi2DoStep, dll.fmi2GetReal, dll.fmi2SetReal
    vin, vout = (ctypes.c_uint * len(ins))(*ins), (ctypes.c_uint * len(outs))(*outs)
    values, results = (ctypes.c_double * len(ins))(1.0, 2.0, 3.0), (ctypes.c_double * len(outs))()
    n_in, n_out = len(ins), len(outs)
    k = [0]

    def step():
        k[0] += 1
        if do(c, k[0] * h, h, 1):
            raise RuntimeError("fmi2DoStep failed")

    def cycle():
        set_(c, vin, n_in, values)
        k[0] += 1
        do(c, k[0] * h, h, 1)
        get(c, vout, n_out, results)
    return step, cycle


def fmi_step(quick: bool = False, work_dir: str | os.PathLike | None = None) -> dict[str, Any]:
    """p10/median microseconds per call of both FMUs and the empty one's excess over the bare one."""
    blocks, block_ms = (7, 15.0) if quick else (41, 30.0)
    tmp = Path(tempfile.mkdtemp(prefix="flexarm-fmi-step-", dir=work_dir))
    instances = []
    try:
        fns = {}
        for kind, script in SLAVES.items():
            fmu = build_fmu(script, tmp / kind)
            s, ins, outs = _instance(fmu, kind, tmp / f"{kind}-unzipped")
            instances.append(s)
            fns[f"{kind} doStep"], fns[f"{kind} set+doStep+get"] = _calls(s, ins, outs)
        stats = per_call_stats_interleaved(fns, blocks, block_ms)
    finally:
        for s in instances:
            try:
                s.terminate()
                s.freeInstance()
            except Exception:  # pragma: no cover - the figures are kept either way
                pass
        shutil.rmtree(tmp, ignore_errors=True)
    out: dict[str, Any] = {k: v for k, v in stats.items()}
    for what in ("doStep", "set+doStep+get"):
        out[f"above_bare {what}"] = {q: stats[f"empty {what}"][q] - stats[f"bare {what}"][q] for q in ("p10", "median")}
    out.update(blocks=blocks, block_ms=block_ms)
    return out
