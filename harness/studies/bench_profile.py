"""Where a co-simulation step goes, per FMU and per layer (``flexarm bench``'s breakdown).

One run of a scenario under our master in a child process, sampled by py-spy (``pip install py-spy``; a
sampling profiler outside the process, so the run is not slowed by it), every FMU's FMI calls passing through
a wrapper named after its instance (``fmu_plant`` ...), so that each stack sample says which FMU it is in. A
sample is given to the layer of its innermost frame that is flexarm code (numpy, Pinocchio and the standard
library are looked through to their caller):

=================  =====================================================================================
controller math    controllers/ (but the trajectory)
plant dynamics     plant/ (arm, motor bank, kinematics; also the controllers' own model calls into plant/)
trajectory         controllers/trajectory.py
guard              fmus/fmi/ around the model: do_step's checks, derived-output refresh, state snapshots
slave glue         fmus/runtime.py, the slave scripts (fmus/slaves/, renamed in an FMU's resources/)
FMI crossing       the C side of an FMI call (ctypes, pythonfmu's wrapper), pythonfmu's Python, our get_real
                   and set_real (the marshalling)
master             harness/ outside the FMUs' calls: ordering, exchange, observers (recording, monitor)
=================  =====================================================================================

Each layer's share of the samples times the run's measured stepping time per step gives microseconds per
step. Without py-spy the child still runs and gives the per-FMU wall time of each FMI call (the wrappers' own
timers, their cost calibrated and removed); the layers are then absent.

``python -m harness.studies.bench_profile SCENARIO OUT.json BUILD_DIR [SET ...]`` is the child.
"""
from __future__ import annotations

import collections
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import types
from pathlib import Path
from typing import Any

__all__ = ["LAYERS", "profile", "classify", "layer_of", "calibrate_wrapper"]

LAYERS = ("controller math", "plant dynamics", "trajectory", "guard", "slave glue", "FMI crossing", "master")

_FRAME = re.compile(r"^(?P<func>.*) \((?P<file>.*):(?P<line>\d+)\)$")
_CROSSING = {"get_real", "set_real", "_get_real_planned", "_set_real_planned", "_refresh_feedthrough", "wrapper",
             "get_plan", "set_plan", "_get_log_queue"}
"""Functions of fmus/fmi/ that are the marshalling of a getReal/setReal (the FMI crossing, not the guard)."""
_WRAPPER = "fmu_"


def _looked_through(file: str) -> bool:
    """numpy, Pinocchio and the standard library: time there is the caller's."""
    if "site-packages" in file or "dist-packages" in file:
        return not ("/pythonfmu/" in file or "/fmpy/" in file)
    return file.startswith("<") or "/lib/python3" in file


def layer_of(frames: list[str]) -> tuple[str | None, str]:
    """(FMU instance or None, layer) of one stack sample (frames root first, py-spy's "func (file:line)")."""
    fmu = None
    for f in frames:
        m = _FRAME.match(f)
        if m and m["func"].startswith(_WRAPPER):
            fmu = m["func"][len(_WRAPPER):]
            break
    for f in reversed(frames):
        m = _FRAME.match(f)
        if m is None:
            continue
        func, file = m["func"], m["file"].replace("\\", "/")
        name = func.rsplit(".", 1)[-1]
        if _looked_through(file):
            continue
        if func.startswith(_WRAPPER):
            return fmu, "FMI crossing"  # in C: ctypes, pythonfmu's wrapper
        if "/controllers/trajectory" in file:
            return fmu, "trajectory"
        if "/controllers/" in file:
            return fmu, "controller math"
        if "/plant/" in file:
            return fmu, "plant dynamics"
        if "/fmus/fmi/" in file:
            return fmu, "FMI crossing" if name in _CROSSING else "guard"
        if "/pythonfmu/" in file or "/fmpy/" in file:
            return fmu, "FMI crossing"
        if "/fmus/" in file or "/resources/" in file:
            return fmu, "slave glue"
        return fmu, "FMI crossing" if fmu is not None else "master"
    return fmu, "master"


def classify(raw: str, stepping_us_per_step: float) -> dict[str, Any]:
    """py-spy's raw output (one "frame;frame;... count" per line) -> microseconds per step per FMU and layer,
    over the samples inside ``Execution.step``."""
    per: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    total = 0
    for line in raw.splitlines():
        stack, _, n = line.rpartition(" ")
        if not stack or not n.isdigit():
            continue
        frames = stack.split(";")
        if not any(f.startswith("Execution.step ") for f in frames):
            continue  # setup, initialization, interpreter start
        fmu, layer = layer_of(frames)
        per[fmu or "master"][layer] += int(n)
        total += int(n)
    if not total:
        return dict(samples=0, per_fmu={}, layers={})
    us = stepping_us_per_step / total
    per_fmu = {k: {layer: c[layer] * us for layer in LAYERS if c[layer]} for k, c in per.items()}
    layers = {layer: sum(c[layer] for c in per.values()) * us for layer in LAYERS}
    return dict(samples=total, per_fmu=per_fmu, layers=layers, shares={k: v / stepping_us_per_step
                                                                        for k, v in layers.items()})


def calibrate_wrapper(n: int = 200000) -> float:
    """Seconds a timed wrapper adds around a call (its Python frame, two clock reads, the sums)."""
    def f(*a):
        return 0
    timed = _timed(f, [0.0, 0], "calibration")
    t0 = time.perf_counter()
    for _ in range(n):
        f(1, 2, 3)
    bare = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(n):
        timed(1, 2, 3)
    return max(0.0, (time.perf_counter() - t0 - bare) / n)


def _timed(fn, acc: list, name: str):
    """``fn`` wrapped in a function whose code is named ``fmu_<name>`` (what the samples show) that adds its
    wall time and call count to ``acc``."""
    pc = time.perf_counter

    def wrapper(*args):
        t0 = pc()
        r = fn(*args)
        acc[0] += pc() - t0
        acc[1] += 1
        return r
    code = wrapper.__code__.replace(co_name=_WRAPPER + name, co_qualname=_WRAPPER + name) \
        if sys.version_info >= (3, 11) else wrapper.__code__.replace(co_name=_WRAPPER + name)
    return types.FunctionType(code, wrapper.__globals__, code.co_name, None, wrapper.__closure__)


def _child(scenario: str, out: str, build_dir: str, sets: list[str]) -> None:
    """The profiled run (see the module doc): writes the stepping time and the per-FMU call timers to ``out``."""
    from harness.engine.observers import Observer
    from harness.studies.bench_cosim import ours_run, prepare

    timers: dict[str, dict[str, list]] = {}

    class Wrap(Observer):
        def simulation_initialized(self, execution, step, time_):
            for name, sim in execution.simulators.items():
                t = timers[name] = {k: [0.0, 0] for k in ("doStep", "getReal", "setReal")}
                sim._doStep = _timed(sim._doStep, t["doStep"], name)
                sim._getReal = _timed(sim._getReal, t["getReal"], name)
                sim._setReal = _timed(sim._setReal, t["setReal"], name)

    p = prepare(scenario, sets, build_dir)
    r = ours_run(p, observers=(Wrap(),))
    cost = calibrate_wrapper()
    n = len(r["step_us"])
    calls = {name: {k: dict(calls=c, us_per_call=(s - cost * c) / max(c, 1) * 1e6, us_per_step=(s - cost * c) / n * 1e6)
                    for k, (s, c) in t.items()} for name, t in timers.items()}
    Path(out).write_text(json.dumps(dict(status=r["status"], n_steps=n, stepping_s=r["stepping_s"],
                                         wrapper_us=cost * 1e6, calls=calls)))


def profile(scenario: str, sets: list[str], build_dir, rate: int = 500, timeout: float = 1800.0) -> dict[str, Any]:
    """The breakdown of one run (see the module doc): ``per_fmu`` and ``layers`` in us per step (with py-spy),
    ``calls`` (per FMU and FMI call: calls, us per call, us per step), ``stepping_us_per_step``."""
    with tempfile.TemporaryDirectory(prefix="flexarm-profile-") as tmp:
        out, raw = Path(tmp) / "run.json", Path(tmp) / "samples.txt"
        child = [sys.executable, "-m", "harness.studies.bench_profile", scenario, str(out), str(build_dir or ""),
                 *sets]
        spy = shutil.which("py-spy")
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        cmd = child if spy is None else [spy, "record", "-r", str(rate), "--nonblocking", "--full-filenames",
                                         "-f", "raw", "-o", str(raw), "--", *child]
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, env=env)
        if proc.returncode != 0 or not out.is_file():
            why = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            return dict(status="failed: " + " | ".join(why), profiler=spy and "py-spy")
        run = json.loads(out.read_text())
        per_step = run["stepping_s"] / max(run["n_steps"], 1) * 1e6
        res: dict[str, Any] = dict(status=run["status"], n_steps=run["n_steps"], stepping_us_per_step=per_step,
                                   calls=run["calls"], wrapper_us=run["wrapper_us"], profiler="py-spy" if spy else None)
        if spy is None:
            res["layers_unavailable"] = "py-spy is not installed (pip install py-spy)"
        elif raw.is_file():
            res.update(classify(raw.read_text(), per_step), rate_hz=rate)
            _remove_wrappers(res)
        else:
            res["layers_unavailable"] = "py-spy wrote no samples: " + " | ".join(proc.stderr.strip().splitlines()[-2:])
        return res


def _remove_wrappers(res: dict[str, Any]) -> None:
    """Take the timed wrappers' own cost (calibrated) out of each FMU's FMI crossing and of the step."""
    n_steps = max(1, res["n_steps"])
    removed = 0.0
    for fmu, calls in res["calls"].items():
        cost = res["wrapper_us"] * sum(c["calls"] for c in calls.values()) / n_steps
        layers = res["per_fmu"].get(fmu)
        if layers and "FMI crossing" in layers:
            cut = min(cost, layers["FMI crossing"])
            layers["FMI crossing"] -= cut
            removed += cut
    res["layers"] = {k: sum(v.get(k, 0.0) for v in res["per_fmu"].values()) for k in LAYERS}
    res["instrumentation_us_per_step"] = removed
    res["stepping_us_per_step"] -= removed
    total = res["stepping_us_per_step"]
    res["shares"] = {k: v / total for k, v in res["layers"].items()} if total > 0 else {}


if __name__ == "__main__":  # the profiled child
    _scenario, _out, _build = sys.argv[1:4]
    _child(_scenario, _out, _build or None, sys.argv[4:])
