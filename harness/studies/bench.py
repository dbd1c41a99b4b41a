"""``flexarm bench [--quick] [--out DIR]``: the speed figures of issues 8 and 17, measured side by side in one run.

``bench(out_dir, quick=False)`` measures, prints a table and writes ``out_dir/bench.json``:

* ``dynamics``: microseconds per forward-dynamics evaluation of ``ch6-6link`` and ``t3776-case2`` by the numpy
  path (``Dynamics[lagrange]``), the accelerated backend (``Dynamics[pinocchio]``) and raw ``pinocchio.aba``
  from Python on the same model, interleaved blocks, with the ratios (harness/reference/kernels.py);
* ``fmi_step``: a FlexarmSlave with an empty step against a bare pythonfmu slave, per doStep through FMPy
  (harness/studies/bench_fmi.py): what the flexarm mechanics cost around a model;
* ``cosim``: for ``twolink-rigid-ctc``, ``t3776-case2`` and ``ch6-6link-100hz-zero``: our master (Gauss-Seidel,
  the default; and Jacobi, the algorithm the third-party masters run), the monolithic reference (the same
  equations and kernels in one loop), libcosim and Ecos (same FMUs, same steps), the runs interleaved
  (A B A B, harness/studies/bench_cosim.py) with the 10th percentile, median and mean per step as well as the
  wall time; the ratios (ours/monolithic of per-step 10th percentiles; ours/libcosim and ours/Ecos of wall
  times, Jacobi against Jacobi);
* ``breakdown``: where a step of our master goes, per FMU and per layer (controller math, plant dynamics,
  trajectory, guard, slave glue, FMI crossing, master) in microseconds per step, from a py-spy profile of one
  run (harness/studies/bench_profile.py), with every FMU's FMI calls timed; and the ``floor``: the monolithic
  step plus the measured FMI crossing, what no work inside the FMUs can go below while the FMUs are pythonfmu
  FMUs stepped through the FMI C API;
* ``scaling``: forward-dynamics time against the number of coordinates (generated chains, 2..48), with the
  fitted exponent; co-simulation time of ``twolink-rigid-ctc`` against the number of steps;
* ``study``: the ``ch6-6link-100hz-zero`` study's real-time factor with the default install plus ``fast`` and
  numpy-only (a process where Pinocchio cannot be imported);
* ``sweep``: the update-rate sweep with 1 and 2 jobs, the speed-up, and whether the tables are identical;
* ``targets``: every target with the measured value, ``met`` and, when missed, the gap and where the time
  goes, written from the run's own figures.

``quick=True``: short runs, one round, few sizes; the figures are indicative only and the JSON says
``"quick": true``. Speed is reported as ratios measured in the same run, never asserted in tests (design §5).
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

from harness.reference.kernels import dynamics_table, fit_exponent, scaling_dynamics
from harness.runs.sweep import sweep

from .bench_cosim import numpy_only_run, ours_run, prepare, side_by_side, step_stats
from .bench_fmi import fmi_step
from .bench_profile import LAYERS, profile

__all__ = ["bench", "TARGETS", "table_lines", "markdown"]

SCENARIOS = ("twolink-rigid-ctc", "t3776-case2", "ch6-6link-100hz-zero")
STUDY = "ch6-6link-100hz-zero"
MASTERS3 = ("libcosim", "ecos")

FULL_DURATION = {"t3776-case2": 1.0, "twolink-rigid-ctc": 10.0}
"""Full-form durations shorter than the scenario's (t3776-case2: 10 s at 0.1 ms steps is 100 000 steps; the 25 s
two-link run under the third-party masters takes minutes): per-step costs and the ratios do not depend on the
length once setup is small against stepping. ch6-6link-100hz-zero runs its full 10 s (the study's figure)."""
QUICK_DURATION = {"twolink-rigid-ctc": 0.5, "t3776-case2": 0.05, "ch6-6link-100hz-zero": 0.2}

TARGETS = {
    "ours_over_monolithic": {"ch6-6link-100hz-zero": 1.3, "t3776-case2": 1.5, "twolink-rigid-ctc": 1.6},
    "ours_over_ecos": 0.5, "ours_over_libcosim": 0.5,
    "accelerated_over_pinocchio": 1.5, "numpy_over_pinocchio": 30.0, "empty_step_above_bare_us": 1.5,
    "study_rtf_min": 5.0, "study_numpy_only_rtf_min": 1.0,
    "scaling_exponent": 2.0, "sweep_speedup_min": 1.8,
}
"""Issue 17's targets (ours/monolithic per scenario, third-party ratios, the facade and numpy ratios at nq >= 6,
the empty step, the study's real-time factors) and issue 8's that stay (scaling exponents, the sweep)."""


# ------------------------------------------------------------------------------------------ co-simulation
def _cosim(quick: bool, build_dir, log) -> dict:
    rounds = 1 if quick else 2
    res = {}
    for name in SCENARIOS:
        d = QUICK_DURATION[name] if quick else FULL_DURATION.get(name)
        sets = [f"duration={d:g}"] if d is not None else []
        row = side_by_side(name, sets, build_dir, rounds, log)
        log(f"  cosim {name}: profile")
        row["breakdown"] = profile(name, sets, build_dir)
        row["floor"] = _floor(row)
        res[name] = row
    return res


def _floor(row: dict) -> dict:
    """The monolithic step plus the FMI crossing: the crossing's share of our profiled step applied to our
    per-step 10th percentile (the profile's run and the timed runs see different loads; shares travel)."""
    b = row["breakdown"]
    share = (b.get("shares") or {}).get("FMI crossing")
    mono, ours = row["monolithic"].get("p10_us"), row["ours"].get("p10_us")
    if share is None or not mono or not ours:
        return dict(crossing_us=None, floor_us=None, floor_over_monolithic=None)
    crossing = share * ours
    return dict(crossing_us=crossing, crossing_share=share, floor_us=mono + crossing,
                floor_over_monolithic=(mono + crossing) / mono)


# ------------------------------------------------------------------------------------------ scaling, study, sweep
def _scaling_steps(quick: bool, build_dir) -> dict:
    durations = (0.25, 0.5, 1.0) if quick else (1.0, 2.0, 4.0, 8.0)
    walls, steps = [], []
    for d in durations:
        r = ours_run(prepare("twolink-rigid-ctc", [f"duration={d:g}"], build_dir))
        walls.append(r["wall_s"])
        steps.append(int(round(d / 1e-3)))
    return dict(scenario="twolink-rigid-ctc", n_steps=steps, wall_s=walls, exponent=fit_exponent(steps, walls),
                us_per_step=[w / n * 1e6 for w, n in zip(walls, steps)])


def _study(quick: bool, build_dir, cosim: dict, log) -> dict:
    """The ch6-6link-100hz-zero study's real-time factor: with the default install plus ``fast`` (the best of our
    master's runs in the co-simulation rows and one more) and numpy-only (a child process where Pinocchio
    cannot be imported: the plant and the controller's model on the numpy paths)."""
    name = STUDY
    row = cosim[name]
    sets = [f"duration={row['duration']:g}"]
    log(f"  study {name}: numpy only, then the default once more")
    numpy_only = numpy_only_run(name, sets, build_dir)
    default = step_stats([ours_run(prepare(name, sets, build_dir))])
    runs = [r for r in row["ours"].get("rtf_all", [row["ours"]["rtf"]])] + [default["rtf"]]
    return dict(scenario=name, duration=row["duration"], rtf=max(runs), rtf_runs=runs,
                numpy_only_rtf=numpy_only.get("rtf"), numpy_only_wall_s=numpy_only.get("wall_s"),
                numpy_only_p10_us=numpy_only.get("p10_us"), numpy_only_median_us=numpy_only.get("median_us"),
                numpy_only_status=numpy_only.get("status"))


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
def _where(row: dict) -> str:
    """Where our step goes (the profile's layers, then per FMU), for a missed target's cause."""
    b = row["breakdown"]
    layers = b.get("layers")
    n = row["n_steps"]
    ours, mono = row["ours"], row["monolithic"]
    head = (f"ours {_f(ours.get('p10_us'))} us per step (p10) against the monolithic {_f(mono.get('p10_us'))} us")
    fl = row["floor"]
    if fl.get("floor_us"):
        head += (f"; floor (monolithic + FMI crossing {_f(fl['crossing_us'])} us) {_f(fl['floor_us'])} us = "
                 f"{_f(fl['floor_over_monolithic'], 3)} x the monolithic")
    if not layers:
        return head + f"; layers not measured ({b.get('layers_unavailable') or b.get('status')})"
    total = sum(layers.values())
    parts = ", ".join(f"{k} {100 * v / total:.0f}%" for k, v in sorted(layers.items(), key=lambda kv: -kv[1]) if v)
    per = b.get("per_fmu") or {}
    fmus = "; ".join(f"{k} {sum(v.values()):.0f} us" for k, v in per.items())
    calls = sum(c["calls"] for f in (b.get("calls") or {}).values() for c in f.values()) / max(n, 1)
    return (f"{head}; our step by layer: {parts}; by FMU: {fmus} per step; {calls:.0f} FMI calls per step. "
            "The model work (controller law, reference, forward dynamics) is the monolithic's; on top of it come "
            "the FMI crossings (pythonfmu's C wrapper and our marshalling), the motors as their own FMU, the "
            "guard and the glue around each model call")


def _targets(r: dict) -> list[dict]:
    t: list[dict] = []

    def add(name, value, target, kind, cause, valid=True):
        ok = None if value is None or not math.isfinite(value) else (value <= target if kind == "max" else value >= target)
        ok = ok and valid  # a figure from a failed measurement meets nothing
        t.append(dict(name=name, value=value, target=target, kind=kind, met=ok,
                      gap=None if ok in (True, None) or not valid else (value - target if kind == "max" else target - value),
                      cause=None if ok else cause))

    fs = r["fmi_step"]
    above = fs["above_bare doStep"]["p10"]
    add("empty FlexarmSlave doStep above a bare pythonfmu slave (us, p10)", above, TARGETS["empty_step_above_bare_us"],
        "max", f"the guard around an empty step: {_f(fs['empty doStep']['p10'])} us against {_f(fs['bare doStep']['p10'])} "
               "us per doStep (p10): the step-size and flag checks, np.errstate's two calls, the empty step's call, "
               "the view check and the finiteness sum of the outputs, in Python on a loaded machine")
    for name, row in r["cosim"].items():
        where = _where(row)
        add(f"{name}: ours/monolithic (per-step p10)", row["ours_over_monolithic"],
            TARGETS["ours_over_monolithic"][name], "max", where)
        for m in MASTERS3:
            add(f"{name}: ours/{m} (wall, Jacobi)", row[f"ours_over_{m}"], TARGETS[f"ours_over_{m}"], "max",
                f"ours (Jacobi) {_f(row['ours_jacobi']['wall_s'])} s against {_f(row[m]['wall_s'])} s; " + where)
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
    row = r["cosim"][STUDY]
    add(f"{STUDY} rtf (default + fast)", st["rtf"], TARGETS["study_rtf_min"], "min",
        f"{1e3 / st['rtf'] if st['rtf'] else math.nan:.0f} us of wall time per 1 ms step; " + _where(row))
    numpy_us = r["dynamics"].get("ch6-6link", {}).get("numpy_us")
    evals = 8  # ch6-6link plant: RK4 (4 evaluations) at 0.5 ms internal steps, 2 per 1 ms communication step
    add(f"{STUDY} rtf (numpy only)", st["numpy_only_rtf"], TARGETS["study_numpy_only_rtf_min"], "min",
        f"the numpy forward dynamics alone: {evals} evaluations per 1 ms step at {_f(numpy_us)} us each are "
        f"{_f(evals * numpy_us / 1000.0 if numpy_us else None)} ms of every 1 ms step; the controller's model "
        "(mass matrix, payload regressor) runs on the numpy paths too")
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
               cpus=os.cpu_count(), platform=platform.platform(), load_average_start=_load_average())
    try:
        import pinocchio

        env["pinocchio"] = pinocchio.__version__
    except ImportError:
        env["pinocchio"] = None
    r: dict[str, Any] = dict(quick=quick, environment=env, targets_spec=TARGETS)
    log("dynamics kernel")
    r["dynamics"] = dynamics_table(quick)
    log("empty FMU step")
    r["fmi_step"] = fmi_step(quick, work_dir=out)
    log("co-simulation")
    r["cosim"] = _cosim(quick, build_dir, log)
    log("scaling")
    r["scaling"] = dict(dynamics=scaling_dynamics(quick), steps=_scaling_steps(quick, build_dir))
    log("study")
    r["study"] = _study(quick, build_dir, r["cosim"], log)
    log("sweep")
    r["sweep"] = _sweep_speedup(out, quick, build_dir)
    r["targets"] = _targets(r)
    env["load_average_end"] = _load_average()
    r["bench_wall_s"] = time.perf_counter() - t_all
    tmp = out / "bench.json.tmp"
    tmp.write_text(json.dumps(r, indent=2, default=float))
    tmp.replace(out / "bench.json")
    return r


def _f(x, d=3):
    return "-" if x is None else (f"{x:.{d}g}" if isinstance(x, float) else str(x))


def table_lines(r: dict) -> list[str]:
    env = r["environment"]
    L = [f"flexarm bench{' --quick' if r['quick'] else ''} (python {env['python']}, {env['cpus']} CPUs, "
         f"pinocchio {env['pinocchio']}, load average {_f(env.get('load_average_start'), 2)} at the start, "
         f"{_f(env.get('load_average_end'), 2)} at the end)", "",
         "forward dynamics (us/eval)", f"  {'robot':<14}{'nq':>4}{'numpy':>10}{'accel.':>10}{'raw ABA':>10}"
         f"{'numpy/raw':>11}{'accel/raw':>11}"]
    for n, d in r["dynamics"].items():
        L.append(f"  {n:<14}{d['nq']:>4}{_f(d['numpy_us']):>10}{_f(d['accelerated_us']):>10}"
                 f"{_f(d['pinocchio_raw_aba_us']):>10}{_f(d['numpy_over_pinocchio']):>11}{_f(d['accelerated_over_pinocchio']):>11}")
    fs = r["fmi_step"]
    L += ["", "FMI step through FMPy (us per call, p10 / median)"]
    for k in ("bare doStep", "empty doStep", "above_bare doStep", "bare set+doStep+get", "empty set+doStep+get",
              "above_bare set+doStep+get"):
        L.append(f"  {k:<28}{_f(fs[k]['p10']):>8} / {_f(fs[k]['median'])}")
    L += ["", "co-simulation per step (us: p10 / median; wall s; interleaved runs; ours = our master, Gauss-Seidel)",
          f"  {'scenario':<22}{'steps':>7}{'ours':>18}{'monolithic':>18}{'o/mono p10':>11}{'median':>8}{'wall':>6}"
          f"{'floor':>7}"]
    for n, c in r["cosim"].items():
        o, m = c["ours"], c["monolithic"]
        L.append(f"  {n:<22}{c['n_steps']:>7}{_f(o.get('p10_us')) + ' / ' + _f(o.get('median_us')):>18}"
                 f"{_f(m.get('p10_us')) + ' / ' + _f(m.get('median_us')):>18}{_f(c['ours_over_monolithic'], 3):>11}"
                 f"{_f(c['ours_over_monolithic_median'], 3):>8}{_f(c['ours_over_monolithic_wall'], 3):>6}"
                 f"{_f(c['floor'].get('floor_over_monolithic'), 3):>7}")
    L += ["", "wall s / rtf (Jacobi for the third-party comparison)",
          f"  {'scenario':<22}{'ours GS':>14}{'ours J':>14}{'libcosim':>14}{'ecos':>14}{'monolithic':>14}"
          f"{'o/lc':>7}{'o/ecos':>7}"]
    for n, c in r["cosim"].items():
        cells = "".join(f"{_f(c[k]['wall_s']) + '/' + _f(c[k]['rtf'], 2):>14}"
                        for k in ("ours", "ours_jacobi", "libcosim", "ecos", "monolithic"))
        L.append(f"  {n:<22}{cells}{_f(c['ours_over_libcosim'], 2):>7}{_f(c['ours_over_ecos'], 2):>7}")
    L += ["", "where our step goes (us per step, py-spy profile of one run; FMI crossing: C side of each call + marshalling)"]
    for n, c in r["cosim"].items():
        b = c["breakdown"]
        if not b.get("per_fmu"):
            L.append(f"  {n}: {b.get('layers_unavailable') or b.get('status')}")
            continue
        L.append(f"  {n} ({b['samples']} samples, {_f(b['stepping_us_per_step'])} us per step in that run)")
        L.append(f"    {'':<12}" + "".join(f"{k[:13]:>14}" for k in LAYERS) + f"{'total':>9}")
        for fmu, layers in list(b["per_fmu"].items()) + [("all", b["layers"])]:
            L.append(f"    {fmu:<12}" + "".join(f"{_f(layers.get(k), 2) if layers.get(k) else '':>14}" for k in LAYERS)
                     + f"{_f(sum(layers.values()), 3):>9}")
        L.append("    FMI calls (us per call): " + "; ".join(
            f"{fmu} " + ", ".join(f"{k} {v['us_per_call']:.1f}" for k, v in calls.items() if v["calls"])
            for fmu, calls in b["calls"].items()))
    sd, ss = r["scaling"]["dynamics"], r["scaling"]["steps"]
    st = r["study"]
    L += ["", f"scaling: forward dynamics vs nq {sd['nq']}",
          f"  numpy us {[round(x, 1) for x in sd['numpy_us'] or []]} exponent {_f(sd['numpy_exponent'])}",
          f"  accel us {[round(x, 1) for x in sd['accelerated_us'] or []]} exponent {_f(sd['accelerated_exponent'])}",
          f"scaling: cosim wall vs steps {ss['n_steps']}: {[round(x, 3) for x in ss['wall_s']]} s, exponent {_f(ss['exponent'])}",
          "", f"study {st['scenario']} ({st['duration']:g} s): rtf {_f(st['rtf'])} (runs {[round(x, 2) for x in st['rtf_runs']]}), "
          f"numpy-only rtf {_f(st['numpy_only_rtf'])}",
          f"sweep {r['sweep']['param']} x{len(r['sweep']['values'])}: jobs 1 {_f(r['sweep']['jobs1_s'])} s, jobs 2 "
          f"{_f(r['sweep']['jobs2_s'])} s, speed-up {_f(r['sweep']['speedup'])}, identical {r['sweep']['identical']}",
          "", "targets"]
    for t in r["targets"]:
        op = "<=" if t["kind"] == "max" else ">="
        state = {True: "met", False: "MISSED", None: "n/a"}[t["met"]]
        L.append(f"  {t['name']:<58} {_f(t['value']):>8} {op} {t['target']:<5} {state}")
    return L


def markdown(r: dict) -> str:
    """docs/performance.md body: the table, then the targets with met or the gap and its cause."""
    L = ["# Performance (`flexarm bench`)", "",
         f"Measured on this machine in one run ({'`--quick`' if r['quick'] else 'full form'}; "
         f"{r['environment']['platform']}, {r['environment']['cpus']} CPUs, python {r['environment']['python']}, "
         f"pinocchio {r['environment']['pinocchio']}); figures in [bench.json](bench.json). Every comparison is "
         "a ratio of figures measured side by side in that run, the compared runs interleaved (design §5); tests "
         "never assert timings.", "",
         "```", *table_lines(r), "```", "", "## Targets (issues 17 and 8)", "",
         "| target | measured | bound | result | where the time goes |", "|---|---|---|---|---|"]
    for t in r["targets"]:
        op = "<=" if t["kind"] == "max" else ">="
        res = "met" if t["met"] else "not measured" if t["gap"] is None else f"missed by {_f(t['gap'])}"
        L.append(f"| {t['name']} | {_f(t['value'])} | {op} {t['target']} | {res} | {t['cause'] or ''} |")
    return "\n".join(L) + "\n"
