"""``flexarm bench [--quick] [--out DIR]``: the speed figures of issue 8, measured side by side in one run.

``bench(out_dir, quick=False)`` measures, prints a table and writes ``out_dir/bench.json``:

* ``dynamics``: microseconds per forward-dynamics evaluation of ``ch6-6link`` and ``t3776-case2`` by the
  numpy path (``Dynamics[lagrange]``) and the accelerated backend (``Dynamics[pinocchio]``), and raw
  ``pinocchio.aba`` called from Python on the same (rigid-equivalent, armature-folded) Pinocchio model, with
  the ratios (timing code: benchmarks/bench_dynamics.py);
* ``cosim``: for ``twolink-rigid-ctc``, ``t3776-case2`` and ``ch6-6link-100hz-zero``: wall time and real-time
  factor under our master (Jacobi, as the third-party masters can only run Jacobi; our default Gauss-Seidel
  run too), libcosim, Ecos (same exported FMUs, same steps) and the monolithic reference
  (harness.reference, same equations in one process); the ratios; and where the time of our master's
  stepping goes (FMU doStep code, FMI get/set calls, the master's own bookkeeping; and per FMU the
  microseconds per doStep and per get/set call), by wrapping the FMI functions with timers after
  initialization (the wrapper cost is calibrated and reported separately);
* ``scaling``: forward-dynamics time against the number of coordinates for generated revolute chains
  (2..48 coordinates), with the fitted exponent (log-log least squares), per path; co-simulation time of
  ``twolink-rigid-ctc`` against the number of steps, with its exponent;
* ``study``: the ``ch6-6link-100hz-zero`` study's real-time factor (default plant backend and numpy-only);
* ``sweep``: the update-rate sweep (``update_interval`` of ``ch6-6link-100hz-zero``) with 1 and 2 jobs, the
  speed-up, and whether the tables are identical apart from wall time;
* ``targets``: every target of issue 8 with the measured value, ``met`` and, when missed, the gap and the
  cause, written from the run's own figures (a sweep whose 2-job table differs from the serial one meets
  nothing: its time is then no speed-up).

``quick=True``: short runs (fractions of a second simulated), few chain sizes, few sweep points; the figures
are then indicative only (setup costs weigh more), and the JSON says ``"quick": true``.
Speed is reported as ratios measured in the same run, never asserted in tests (design §5).
"""
from __future__ import annotations

import json
import math
import os
import platform
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from harness.engine.execution import simulate
from harness.interop.thirdparty import available
from harness.reference.kernels import dynamics_table, fit_exponent, scaling_dynamics
from harness.reference.monolithic import reference_run
from harness.runs.assembly import build_system
from harness.runs.run import run_scenario
from harness.runs.scenarios import load_scenario
from harness.runs.sweep import sweep

__all__ = ["bench", "TARGETS", "table_lines", "markdown"]

ROBOTS = ("ch6-6link", "t3776-case2")
SCENARIOS = ("twolink-rigid-ctc", "t3776-case2", "ch6-6link-100hz-zero")
MASTERS3 = ("libcosim", "ecos")

FULL_DURATION = {"t3776-case2": 1.0}
"""Full-form durations shorter than the scenario's (t3776-case2: 10 s at 0.1 ms steps is 100 000 steps, some
100 s per master at rtf 0.1; 1 s = 10 000 steps keeps the full bench within minutes; per-step costs and the
ratios do not depend on the length once setup is small against stepping)."""

TARGETS = {
    "ours_over_ecos": 1.2, "ours_over_libcosim": 1.1, "ours_over_monolithic": 1.5,
    "accelerated_over_pinocchio": 2.0, "numpy_over_pinocchio": 50.0, "scaling_exponent": 2.0,
    "study_rtf_min": 1.0, "sweep_speedup_min": 1.8,
}


# ------------------------------------------------------------------------------------------ dynamics
# ------------------------------------------------------------------------------------------ co-simulation
class _Timers:
    """An observer that wraps every simulator's doStep / getReal / setReal with timers once initialized."""

    def __init__(self):
        self.do_step = self.get_set = 0.0
        self.calls = 0
        self.t_start = self.t_end = None
        self.per_fmu: dict[str, list] = {}  # instance -> [doStep s, doStep calls, get/set s, get/set calls]

    def setup(self, execution):
        pass

    def simulation_initialized(self, execution, step, time_):
        pc = time.perf_counter
        timers = self

        def wrap(fn, attr, acc, k):
            def timed(*a):
                t0 = pc()
                r = fn(*a)
                dt = pc() - t0
                setattr(timers, attr, getattr(timers, attr) + dt)
                timers.calls += 1
                acc[k] += dt
                acc[k + 1] += 1
                return r
            return timed

        for name, sim in execution.simulators.items():
            acc = self.per_fmu.setdefault(name, [0.0, 0, 0.0, 0])
            sim._doStep = wrap(sim._doStep, "do_step", acc, 0)
            sim._getReal = wrap(sim._getReal, "get_set", acc, 2)
            sim._setReal = wrap(sim._setReal, "get_set", acc, 2)
        self.t_start = pc()

    def step_complete(self, execution, step, time_):
        pass

    def simulation_ended(self, execution, step, time_, error):
        self.t_end = time.perf_counter()


def _wrapper_cost_s() -> float:
    """Seconds one timed wrapper adds around a call (timer pair + attribute update), calibrated here."""
    pc = time.perf_counter

    class T:
        x = 0.0
    t = T()

    def f(*a):
        return 0

    def timed(*a):
        t0 = pc()
        r = f(*a)
        t.x = t.x + pc() - t0
        return r
    n = 200000
    t0 = pc()
    for _ in range(n):
        f(1, 2, 3)
    bare = pc() - t0
    t0 = pc()
    for _ in range(n):
        timed(1, 2, 3)
    return max(0.0, (pc() - t0 - bare) / n)


CO_SIMULATION = "interface=cs"
"""The bench times the co-simulation path (the masters it compares run FMI 2.0 co-simulation FMUs); the
scenarios whose seed runs are continuous default to the Model Exchange path."""


def _breakdown(scenario: str, sets: list[str], build_dir) -> dict:
    """Where our master's stepping time goes (instrumented run, same settings as the timed one)."""
    sc = load_scenario(scenario, [CO_SIMULATION] + list(sets))
    prepared = build_system(sc.resolved_variants()[0], build_dir)
    timers = _Timers()
    t0 = time.perf_counter()
    r = simulate(prepared.system, sc.duration, record=prepared.record, record_interval=sc.record_interval,
                 observers=[timers], manipulators=prepared.manipulators)
    total = time.perf_counter() - t0
    r.raise_for_status()
    stepping = timers.t_end - timers.t_start
    wrap = _wrapper_cost_s() * timers.calls
    master = max(0.0, stepping - timers.do_step - timers.get_set - wrap)
    cost = _wrapper_cost_s()
    per_fmu = {name: dict(do_step_us=(a[0] - cost * a[1]) / max(a[1], 1) * 1e6, do_step_calls=a[1],
                          get_set_us=(a[2] - cost * a[3]) / max(a[3], 1) * 1e6, get_set_calls=a[3])
               for name, a in timers.per_fmu.items()}
    return dict(total_s=total, setup_s=total - stepping, stepping_s=stepping, fmu_code_s=timers.do_step, fmi_get_set_s=timers.get_set,
                master_overhead_s=master, instrumentation_s=wrap, fmi_calls=timers.calls,
                fmu_code_share=timers.do_step / stepping, fmi_get_set_share=timers.get_set / stepping,
                master_overhead_share=master / stepping, per_fmu=per_fmu)


def _monolithic(scenario: str, sets: list[str], build_dir) -> dict:
    sc = load_scenario(scenario, [CO_SIMULATION] + list(sets))
    prepared = build_system(sc.resolved_variants()[0], build_dir)
    t0 = time.perf_counter()
    ref = reference_run(prepared)
    wall = time.perf_counter() - t0
    return dict(wall_s=wall, rtf=sc.duration / wall, status=getattr(ref, "status", "ok"))


def _run(scenario, master, sets, out, build_dir) -> dict:
    s = run_scenario(scenario, out, master=master, sets=[CO_SIMULATION] + list(sets), quiet=True, build_dir=build_dir,
                     write_csv=False, write_ssp=False, plots=False)
    return dict(wall_s=s["wall_s"], rtf=s["rtf"], status=s["status"])


def _cosim(out: Path, quick: bool, build_dir, log) -> dict:
    quick_duration = {"twolink-rigid-ctc": 0.5, "t3776-case2": 0.05, "ch6-6link-100hz-zero": 0.2}
    res = {}
    for name in SCENARIOS:
        base = (["duration=%g" % quick_duration[name]] if quick else
                ["duration=%g" % FULL_DURATION[name]] if name in FULL_DURATION else [])
        sc = load_scenario(name, [CO_SIMULATION] + base)
        jac = base + ["algorithm=jacobi"]
        row: dict[str, Any] = dict(duration=sc.duration, base_step=sc.base_step, n_steps=sc.n_steps)
        log(f"  cosim {name}: ours (jacobi)")
        row["ours"] = _run(name, "fmpy", jac, out / "runs" / f"{name}-ours", build_dir)
        row["ours_gauss_seidel"] = _run(name, "fmpy", base, out / "runs" / f"{name}-ours-gs", build_dir)
        for m in MASTERS3:
            why = available(m)
            if why:
                row[m] = dict(wall_s=None, rtf=None, status=f"unavailable: {why}")
                continue
            log(f"  cosim {name}: {m}")
            row[m] = _run(name, m, jac, out / "runs" / f"{name}-{m}", build_dir)
        log(f"  cosim {name}: monolithic reference")
        row["monolithic"] = _monolithic(name, base, build_dir)
        ours = row["ours"]["wall_s"]
        for k in ("libcosim", "ecos", "monolithic"):
            w = row[k]["wall_s"]
            row[f"ours_over_{k}"] = (ours / w) if w else None
        log(f"  cosim {name}: breakdown")
        row["breakdown"] = _breakdown(name, jac, build_dir)
        res[name] = row
    return res


def _scaling_steps(out: Path, quick: bool, build_dir) -> dict:
    durations = (0.25, 0.5, 1.0) if quick else (1.0, 2.0, 4.0, 8.0)
    walls, steps = [], []
    for d in durations:
        r = _run("twolink-rigid-ctc", "fmpy", [f"duration={d:g}"], out / "runs" / f"steps-{d:g}", build_dir)
        walls.append(r["wall_s"])
        steps.append(int(round(d / 1e-3)))
    return dict(scenario="twolink-rigid-ctc", n_steps=steps, wall_s=walls, exponent=fit_exponent(steps, walls),
                us_per_step=[w / n * 1e6 for w, n in zip(walls, steps)])


def _study(out: Path, quick: bool, build_dir, cosim: dict) -> dict:
    name = "ch6-6link-100hz-zero"
    base = ["duration=0.2"] if quick else []
    default = cosim[name]["ours_gauss_seidel"]
    numpy_only = _run(name, "fmpy", base + ["plant.backend=1"], out / "runs" / f"{name}-numpy", build_dir)
    return dict(scenario=name, duration=cosim[name]["duration"], rtf=default["rtf"], wall_s=default["wall_s"],
                numpy_only_rtf=numpy_only["rtf"], numpy_only_wall_s=numpy_only["wall_s"])


def _sweep_speedup(out: Path, quick: bool, build_dir) -> dict:
    name = "ch6-6link-100hz-zero"
    # The study's update intervals (plus 25 ms, for an even count: 2 workers), at the study's 10 s: a sweep
    # whose points are short against a worker's start-up (spawn, imports, FMU loading, ~2 s) measures that
    # start-up, not the sweep.
    values = ["0.001", "0.002", "0.005", "0.01"] if quick else \
        ["0.001", "0.002", "0.005", "0.01", "0.02", "0.025", "0.05", "0.1"]
    sets = ["duration=0.5"] if quick else []
    walls, tables, statuses, messages = {}, {}, {}, {}
    load_before = _load_average()
    for jobs in (1, 2):
        t0 = time.perf_counter()
        rows = sweep(name, "update_interval", values, jobs, out / f"sweep-jobs{jobs}", build_dir=build_dir, sets=sets)
        walls[jobs] = time.perf_counter() - t0
        tables[jobs] = [{k: v for k, v in r.items() if k not in ("wall_s", "rtf")} for r in rows]
        statuses[jobs] = [str(r.get("status")) for r in rows]
        messages[jobs] = sorted({str(r.get("message")) for r in rows if r.get("status") != "ok"})
    return dict(scenario=name, param="update_interval", values=values, sets=sets, jobs1_s=walls[1],
                jobs2_s=walls[2], speedup=walls[1] / walls[2], identical=tables[1] == tables[2],
                statuses={str(k): v for k, v in statuses.items()},
                messages={str(k): v for k, v in messages.items()}, cpus=os.cpu_count(),
                load_average=[load_before, _load_average()])


def _load_average() -> float | None:
    """The 1-minute load average (how busy the CPUs already are with other work), where the OS has one."""
    try:
        return float(os.getloadavg()[0])
    except (AttributeError, OSError):
        return None


# ------------------------------------------------------------------------------------------ targets
def _targets(r: dict) -> list[dict]:
    t: list[dict] = []

    def add(name, value, target, kind, cause, valid=True):
        ok = None if value is None or not math.isfinite(value) else (value <= target if kind == "max" else value >= target)
        ok = ok and valid  # a figure from a failed measurement meets nothing
        t.append(dict(name=name, value=value, target=target, kind=kind, met=ok,
                      gap=None if ok in (True, None) or not valid else (value - target if kind == "max" else target - value),
                      cause=None if ok else cause))

    for name, row in r["cosim"].items():
        b = row["breakdown"]
        where = (f"FMU code {100 * b['fmu_code_share']:.0f}%, FMI get/set {100 * b['fmi_get_set_share']:.0f}%, "
                 f"master {100 * b['master_overhead_share']:.0f}% of our stepping")
        add(f"{name}: ours/ecos", row["ours_over_ecos"], TARGETS["ours_over_ecos"], "max",
            f"{where}; the master's own share is below the gap, so setup and FMU-side costs differ per tool")
        add(f"{name}: ours/libcosim", row["ours_over_libcosim"], TARGETS["ours_over_libcosim"], "max",
            f"{where}; the master's own share is below the gap, so setup and FMU-side costs differ per tool")
        n = row["n_steps"]
        per = b.get("per_fmu") or {}
        dosteps = ", ".join(f"{k} {v['do_step_us']:.0f}" for k, v in per.items())
        calls = sum(v["do_step_calls"] + v["get_set_calls"] for v in per.values()) / max(n, 1)
        getset = (sum(v["get_set_us"] * v["get_set_calls"] for v in per.values())
                  / max(sum(v["get_set_calls"] for v in per.values()), 1))
        add(f"{name}: ours/monolithic", row["ours_over_monolithic"], TARGETS["ours_over_monolithic"], "max",
            f"not the master ({100 * b['master_overhead_share']:.0f}% of our stepping): ours "
            f"{1e6 * row['ours']['wall_s'] / n:.0f} us per step against the monolithic "
            f"{1e6 * row['monolithic']['wall_s'] / n:.0f} us; doStep us: {dosteps} (FMU code "
            f"{100 * b['fmu_code_share']:.0f}%, FMI get/set {100 * b['fmi_get_set_share']:.0f}%, "
            f"{calls:.0f} FMI calls per step at {getset:.1f} us per get/set through the C wrapper). "
            "The model work (controller law, reference, forward dynamics) is the monolithic's; on top of it "
            "the FMU path does what the one-process loop has no need for: every FMI call into pythonfmu's "
            "wrapper, the motor FMU's outputs, the plant's tool-point kinematics, the controllers' diagnostic "
            "outputs, input/output copies and the rollback snapshot")
    for name, row in r["dynamics"].items():
        raw, acc = row["pinocchio_raw_aba_us"], row["accelerated_us"]
        add(f"{name}: accelerated/pinocchio", row["accelerated_over_pinocchio"], TARGETS["accelerated_over_pinocchio"],
            "max", f"the facade around ABA costs {_f(acc - raw if raw else None)} us per call next to "
                   f"{_f(raw)} us of raw ABA: gathers of q and qd into Pinocchio's order and of qdd back, the "
                   "generalized force [u; -K beta] and one Python call; a lower ratio needs that in C")
        add(f"{name}: numpy/pinocchio", row["numpy_over_pinocchio"], TARGETS["numpy_over_pinocchio"], "max",
            "numpy path: per-body Python loops and small-array numpy overhead")
    s = r["scaling"]["dynamics"]
    add("scaling exponent (numpy)", s.get("numpy_exponent"), TARGETS["scaling_exponent"], "max",
        "Lagrange path builds the full mass matrix (O(n^2) entries, O(n^3) solve)")
    add("scaling exponent (accelerated)", s.get("accelerated_exponent"), TARGETS["scaling_exponent"], "max",
        "facade overhead")
    st = r["study"]
    b = r["cosim"]["ch6-6link-100hz-zero"]["breakdown"]
    add("ch6-6link-100hz-zero rtf (default backend)", st["rtf"], TARGETS["study_rtf_min"], "min",
        f"FMU code is {100 * b['fmu_code_share']:.0f}% of the stepping; the numpy-only plant gives rtf "
        f"{_f(st['numpy_only_rtf'])}: the accelerated kernel helps, but most of the per-step cost is the FMUs' "
        "other Python work (adaptive controller, plant integrator, FMI wrappers) at 1 ms steps")
    numpy_us = r["dynamics"].get("ch6-6link", {}).get("numpy_us")
    evals = 8  # ch6-6link plant: RK4 (4 evaluations) at 0.5 ms internal steps, 2 per 1 ms communication step
    add("ch6-6link-100hz-zero rtf (numpy only)", st["numpy_only_rtf"], TARGETS["study_rtf_min"], "min",
        f"the numpy forward dynamics alone: {evals} evaluations per 1 ms step at {_f(numpy_us)} us each are "
        f"{_f(evals * numpy_us / 1000.0 if numpy_us else None)} ms of every 1 ms step, before any other work")
    sw = r["sweep"]
    failed = [m for ms in (sw.get("messages") or {}).values() for m in ms]
    if not sw.get("identical", True):
        cause = ("the 2-job sweep did not reproduce the serial table (point statuses "
                 + "; ".join(f"{k} job(s): {', '.join(v)}" for k, v in (sw.get("statuses") or {}).items())
                 + (f"; {failed[0]}" if failed else "") + "), so its time is not a speed-up")
    else:
        load = [x for x in (sw.get("load_average") or []) if x is not None]
        busy = (f"; load average {min(load):.1f}-{max(load):.1f} around the sweep on {sw['cpus']} CPUs: "
                "the second worker competes with other work" if load else "")
        cause = f"process start-up and FMU loading per worker, uneven points ({sw['cpus']} CPUs){busy}"
    add("sweep speed-up with 2 jobs", sw["speedup"], TARGETS["sweep_speedup_min"], "min", cause,
        valid=bool(sw.get("identical", True)))
    return t


# ------------------------------------------------------------------------------------------ driver
def bench(out_dir: str | os.PathLike = "bench", quick: bool = False, *, build_dir: str | os.PathLike | None = None,
          log: Callable[[str], None] | None = None) -> dict:
    """Measure everything (see the module doc); write ``out_dir/bench.json``; return the dict."""
    log = log or (lambda m: None)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t_all = time.perf_counter()
    env = dict(python=platform.python_version(), numpy=np.__version__, machine=platform.machine(),
               cpus=os.cpu_count(), platform=platform.platform())
    try:
        import pinocchio

        env["pinocchio"] = pinocchio.__version__
    except ImportError:
        env["pinocchio"] = None
    r: dict[str, Any] = dict(quick=quick, environment=env, targets_spec=TARGETS)
    log("dynamics kernel")
    r["dynamics"] = dynamics_table(quick)
    log("co-simulation")
    r["cosim"] = _cosim(out, quick, build_dir, log)
    log("scaling")
    r["scaling"] = dict(dynamics=scaling_dynamics(quick), steps=_scaling_steps(out, quick, build_dir))
    log("study")
    r["study"] = _study(out, quick, build_dir, r["cosim"])
    log("sweep")
    r["sweep"] = _sweep_speedup(out, quick, build_dir)
    r["targets"] = _targets(r)
    r["bench_wall_s"] = time.perf_counter() - t_all
    (out / "bench.json").write_text(json.dumps(r, indent=2, default=float))
    return r


def _f(x, d=3):
    return "-" if x is None else (f"{x:.{d}g}" if isinstance(x, float) else str(x))


def table_lines(r: dict) -> list[str]:
    L = [f"flexarm bench{' --quick' if r['quick'] else ''} (python {r['environment']['python']}, "
         f"{r['environment']['cpus']} CPUs, pinocchio {r['environment']['pinocchio']})", "",
         "forward dynamics (us/eval)", f"  {'robot':<14}{'nq':>4}{'numpy':>10}{'accel.':>10}{'raw ABA':>10}"
         f"{'numpy/raw':>11}{'accel/raw':>11}"]
    for n, d in r["dynamics"].items():
        L.append(f"  {n:<14}{d['nq']:>4}{_f(d['numpy_us']):>10}{_f(d['accelerated_us']):>10}"
                 f"{_f(d['pinocchio_raw_aba_us']):>10}{_f(d['numpy_over_pinocchio']):>11}{_f(d['accelerated_over_pinocchio']):>11}")
    L += ["", "co-simulation (wall s / rtf; ours = fmpy master, Jacobi)",
          f"  {'scenario':<22}{'steps':>7}{'ours':>14}{'ours GS':>14}{'libcosim':>14}{'ecos':>14}{'monolithic':>14}"
          f"{'o/lc':>7}{'o/ecos':>7}{'o/mono':>7}"]
    for n, c in r["cosim"].items():
        cells = "".join(f"{_f(c[k]['wall_s']) + '/' + _f(c[k]['rtf'], 2):>14}"
                        for k in ("ours", "ours_gauss_seidel", "libcosim", "ecos", "monolithic"))
        L.append(f"  {n:<22}{c['n_steps']:>7}{cells}{_f(c['ours_over_libcosim'], 2):>7}{_f(c['ours_over_ecos'], 2):>7}"
                 f"{_f(c['ours_over_monolithic'], 2):>7}")
    L += ["", "where our stepping time goes (share of stepping wall time)"]
    for n, c in r["cosim"].items():
        b = c["breakdown"]
        L.append(f"  {n:<22} FMU code {100 * b['fmu_code_share']:5.1f}%  FMI get/set {100 * b['fmi_get_set_share']:5.1f}%"
                 f"  master {100 * b['master_overhead_share']:5.1f}%  (timer cost {_f(b['instrumentation_s'])} s removed)")
        if b.get("per_fmu"):
            L.append("  " + " " * 22 + " us per doStep: " + ", ".join(
                f"{k} {v['do_step_us']:.0f}" for k, v in b["per_fmu"].items())
                + "; us per get/set call: " + ", ".join(f"{k} {v['get_set_us']:.1f}" for k, v in b["per_fmu"].items()))
    sd, ss = r["scaling"]["dynamics"], r["scaling"]["steps"]
    L += ["", f"scaling: forward dynamics vs nq {sd['nq']}",
          f"  numpy us {[round(x, 1) for x in sd['numpy_us'] or []]} exponent {_f(sd['numpy_exponent'])}",
          f"  accel us {[round(x, 1) for x in sd['accelerated_us'] or []]} exponent {_f(sd['accelerated_exponent'])}",
          f"scaling: cosim wall vs steps {ss['n_steps']}: {[round(x, 3) for x in ss['wall_s']]} s, exponent {_f(ss['exponent'])}",
          "", f"study {r['study']['scenario']} ({r['study']['duration']:g} s): rtf {_f(r['study']['rtf'])}, "
          f"numpy-only rtf {_f(r['study']['numpy_only_rtf'])}",
          f"sweep {r['sweep']['param']} x{len(r['sweep']['values'])}: jobs 1 {_f(r['sweep']['jobs1_s'])} s, jobs 2 "
          f"{_f(r['sweep']['jobs2_s'])} s, speed-up {_f(r['sweep']['speedup'])}, identical {r['sweep']['identical']}",
          "", "targets"]
    for t in r["targets"]:
        op = "<=" if t["kind"] == "max" else ">="
        state = {True: "met", False: "MISSED", None: "n/a"}[t["met"]]
        L.append(f"  {t['name']:<44} {_f(t['value']):>8} {op} {t['target']:<5} {state}"
                 + (f"  (cause: {t['cause']})" if t["met"] is False else ""))
    return L


def markdown(r: dict) -> str:
    """docs/performance.md body: the table, then the targets with met or the gap and its cause."""
    L = ["# Performance (`flexarm bench`)", "",
         f"Measured on this machine in one run ({'`--quick`' if r['quick'] else 'full form'}; "
         f"{r['environment']['platform']}, {r['environment']['cpus']} CPUs, python {r['environment']['python']}, "
         f"pinocchio {r['environment']['pinocchio']}); figures in [bench.json](bench.json). Every comparison is "
         "a ratio of figures measured side by side in that run (design §5); tests never assert timings.", "",
         "```", *table_lines(r), "```", "", "## Targets (issue 8)", "",
         "| target | measured | bound | result | cause of the gap |", "|---|---|---|---|---|"]
    for t in r["targets"]:
        op = "<=" if t["kind"] == "max" else ">="
        res = "met" if t["met"] else "not measured" if t["gap"] is None else f"missed by {_f(t['gap'])}"
        L.append(f"| {t['name']} | {_f(t['value'])} | {op} {t['target']} | {res} | {t['cause'] or ''} |")
    return "\n".join(L) + "\n"
