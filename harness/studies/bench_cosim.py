"""The co-simulation part of ``flexarm bench``: one scenario under our master, the monolithic reference and the
third-party masters, measured side by side in one process, the compared runs interleaved (A B A B) so that a
change of machine load hits each alike.

Per run: wall time, the real-time factor and, for our master and the monolithic reference, the wall time of
every step (:class:`StepClock`; the reference through ``simulate_reference(step_hook=...)``), from which the
10th percentile and the median per step are taken over the interleaved runs. On a loaded machine the median
moves with the load; the 10th percentile is what the code costs when it gets the CPU, so the ratios the
targets use are of 10th percentiles measured in the same run (the wall-time ratios are reported beside them).
libcosim and Ecos step inside their own loops: for them only the wall time exists, and ours/libcosim and
ours/Ecos are wall-time ratios against our master running the same algorithm (Jacobi).
"""
from __future__ import annotations

import statistics
import time
from typing import Any, Callable

from harness.engine.execution import simulate
from harness.engine.observers import Observer
from harness.interop.thirdparty import available, simulate_with
from harness.reference.kernels import percentile
from harness.reference.monolithic import reference_run
from harness.runs.assembly import Prepared, build_system
from harness.runs.monitor import DivergenceMonitor
from harness.runs.scenarios import load_scenario

__all__ = ["StepClock", "prepare", "ours_run", "monolithic_run", "third_party_run", "numpy_only_run", "step_stats",
           "side_by_side"]

MASTERS3 = ("libcosim", "ecos")


class StepClock(Observer):
    """The wall time of every macro step of a run (from the end of initialization to the end of each step)."""

    def __init__(self) -> None:
        self.stamps: list[float] = []

    def simulation_initialized(self, execution, step, time_):
        self.stamps = [time.perf_counter()]

    def step_complete(self, execution, step, time_):
        self.stamps.append(time.perf_counter())

    def step_us(self) -> list[float]:
        s = self.stamps
        return [(b - a) * 1e6 for a, b in zip(s, s[1:])]


CO_SIMULATION = "interface=cs"
"""The bench times the co-simulation path (the masters it compares run FMI 2.0 co-simulation FMUs); the
scenarios whose seed runs are continuous default to the Model Exchange path."""


def prepare(scenario: str, sets: list[str], build_dir) -> Prepared:
    sc = load_scenario(scenario, [CO_SIMULATION] + list(sets))
    return build_system(sc.resolved_variants()[0], build_dir)


def ours_run(p: Prepared, observers: tuple = ()) -> dict[str, Any]:
    """Our master on the prepared scenario (what ``flexarm run`` does: recording at the scenario's interval and
    the divergence monitor), with the per-step clock."""
    sc = p.scenario
    clock = StepClock()
    r = simulate(p.system, sc.duration, record=p.record, record_interval=sc.record_interval,
                 observers=[DivergenceMonitor(p), clock, *observers], manipulators=p.manipulators)
    steps = clock.step_us()
    return dict(wall_s=r.wall_s, rtf=r.rtf, status=r.status, stepping_s=sum(steps) * 1e-6, step_us=steps)


def monolithic_run(p: Prepared) -> dict[str, Any]:
    """The monolithic reference (the same equations, kernels, sampling and integrator in one loop)."""
    stamps: list[float] = []
    t0 = time.perf_counter()
    ref = reference_run(p, step_hook=lambda k: stamps.append(time.perf_counter()))
    wall = time.perf_counter() - t0
    steps = [(b - a) * 1e6 for a, b in zip(stamps, stamps[1:])]
    return dict(wall_s=wall, rtf=p.scenario.duration / wall, status=getattr(ref, "status", "ok"),
                stepping_s=sum(steps) * 1e-6, step_us=steps)


def third_party_run(p: Prepared, master: str) -> dict[str, Any]:
    why = available(master)
    if why:
        return dict(wall_s=None, rtf=None, status=f"unavailable: {why}")
    sc = p.scenario
    r = simulate_with(p.system, master, sc.duration, record=p.record, record_interval=sc.record_interval)
    return dict(wall_s=r.wall_s, rtf=r.rtf, status=r.status)


def step_stats(runs: list[dict]) -> dict[str, Any]:
    """Per-step 10th percentile, median and mean (us) over the pooled steps of runs, and their wall times."""
    steps = [x for r in runs for x in r.get("step_us", ())]
    walls = [r["wall_s"] for r in runs if r.get("wall_s") is not None]
    rtfs = [r["rtf"] for r in runs if r.get("rtf")]
    out: dict[str, Any] = dict(runs=len(runs), status=_status(runs), wall_s=min(walls) if walls else None,
                               wall_s_all=walls, rtf=max(rtfs, default=None), rtf_all=rtfs)
    if steps:
        out.update(p10_us=percentile(steps, 10.0), median_us=statistics.median(steps),
                   mean_us=sum(steps) / len(steps), steps=len(steps))
    return out


def _status(runs: list[dict]) -> str:
    bad = [r["status"] for r in runs if r["status"] != "ok"]
    return bad[0] if bad else "ok"


def _ratio(a, b):
    return a / b if a is not None and b else None


def side_by_side(scenario: str, sets: list[str], build_dir, rounds: int,
                 log: Callable[[str], None] = lambda m: None) -> dict[str, Any]:
    """``rounds`` x (ours Gauss-Seidel, monolithic) and ``rounds`` x (ours Jacobi, libcosim, Ecos), interleaved;
    the per-step figures and the ratios (see the module doc)."""
    p = prepare(scenario, sets, build_dir)
    p_jacobi = prepare(scenario, sets + ["algorithm=jacobi"], build_dir)  # what the third-party masters can run
    sc = p.scenario
    runs: dict[str, list[dict]] = {k: [] for k in ("ours", "monolithic", "ours_jacobi", *MASTERS3)}
    for i in range(rounds):
        log(f"  cosim {scenario}: round {i + 1}/{rounds}: ours, monolithic, ours (jacobi), {', '.join(MASTERS3)}")
        runs["ours"].append(ours_run(p))
        runs["monolithic"].append(monolithic_run(p))
        runs["ours_jacobi"].append(ours_run(p_jacobi))
        for m in MASTERS3:
            runs[m].append(third_party_run(p_jacobi, m))
    row: dict[str, Any] = dict(duration=sc.duration, base_step=sc.base_step, n_steps=sc.n_steps, rounds=rounds)
    for k, rs in runs.items():
        row[k] = step_stats(rs)
    ours, mono = row["ours"], row["monolithic"]
    row["ours_over_monolithic"] = _ratio(ours.get("p10_us"), mono.get("p10_us"))
    row["ours_over_monolithic_median"] = _ratio(ours.get("median_us"), mono.get("median_us"))
    row["ours_over_monolithic_wall"] = _ratio(ours["wall_s"], mono["wall_s"])
    for m in MASTERS3:
        row[f"ours_over_{m}"] = _ratio(row["ours_jacobi"]["wall_s"], row[m]["wall_s"])
    return row


def numpy_only_run(scenario: str, sets: list[str], build_dir, timeout: float = 3600.0) -> dict[str, Any]:
    """:func:`ours_run` in a child process where Pinocchio cannot be imported (the default install without the
    ``fast`` extra: every model, the plant's and the controllers', on the numpy paths); its per-step stats."""
    import json
    import os
    import subprocess
    import sys
    import tempfile
    from pathlib import Path

    with tempfile.TemporaryDirectory(prefix="flexarm-numpy-only-") as tmp:
        out = Path(tmp) / "run.json"
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(p for p in sys.path if p))
        proc = subprocess.run([sys.executable, "-m", "harness.studies.bench_cosim", scenario, str(out),
                               str(build_dir or ""), *sets], capture_output=True, text=True, timeout=timeout, env=env)
        if proc.returncode != 0 or not out.is_file():
            return dict(status="failed: " + " | ".join((proc.stderr or proc.stdout).strip().splitlines()[-3:]),
                        wall_s=None, rtf=None)
        return json.loads(out.read_text())


if __name__ == "__main__":  # numpy_only_run's child: python -m harness.studies.bench_cosim SCENARIO OUT BUILD [SET ...]
    import json
    import sys

    sys.modules["pinocchio"] = None  # import pinocchio raises ImportError: plant.fast reports it unavailable
    _scenario, _out, _build = sys.argv[1:4]
    _stats = step_stats([ours_run(prepare(_scenario, sys.argv[4:], _build or None))])
    _stats["pinocchio_hidden"] = True
    open(_out, "w").write(json.dumps(_stats))
