"""The update-rate study (reference adaptive-ch6.md §5): how the control update interval changes the Ch. 6 runs.

Parts (all on the ch6-6link FMUs, through harness.runs.run with ``--set`` style overrides):

* reproductions: §6.4.6 continuous update (scenarios ch6-6link-adaptive-zero/-over) and §6.6 100 Hz with its
  remedies (rho = 1e-6, R(0) = 1e4 I, termination when trace R falls by < 0.5 per update; scenarios
  ch6-6link-100hz-zero/-over);
* the ablation the report does not show: 100 Hz *without* the remedies (rho = alpha1 = 1e-3, R(0) = 1e3 I,
  no termination), both initial-estimate sets (:data:`ABLATION`);
* the non-adaptive comparison (§6.7, scenario ch6-6link-nonadaptive-100hz);
* the sweep: update interval 1, 2, 5, 10, 20, 50, 100 ms in modes A (parameter hold), B (full hold) and C
  (hold + one-interval latency) for the adaptive controller (the §6.6 settings, zero initial estimate) and
  for CTC as a baseline (controller FMU defaults), with the stability limit per mode and controller.

Readings chosen (stated in the report): the termination threshold 0.5 is applied per *update* (so it means
a different rate of change of trace R at each interval); "stable" = status ok and every joint's peak
tracking error below :data:`STABLE_ERROR_DEG` (the peak may be larger: the zero-initial wrist overshoot is
a transient of some 35 deg). Mode A (parameter hold) needs model terms: CTC declares no
``model_update_interval``, so CTC has no mode-A points ("not applicable").
"""
from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from harness.engine.update_modes import UPDATE_MODES
from harness.runs.assembly import build_system
from harness.runs.run import run_scenario
from harness.runs.scenarios import load_scenario
from harness.runs.workers import process_pool

from harness.engine.files import write_atomic

from .claim_tools import Runs
from .report_md import key_numbers, md, study_md
from .update_baseline import (T_MID, baseline_row, comparison_md, ctc_scenario_file, difference_rows, trace_at,
                              write_tables)

__all__ = ["run_many", "ABLATION", "INTERVALS_MS", "MODES", "STABLE_ERROR_DEG", "sweep_tasks", "run_study",
           "stability_limits", "plot_summary", "ctc_scenario_file", "study", "REPRODUCTIONS"]

INTERVALS_MS = (1, 2, 5, 10, 20, 50, 100)
MODES = UPDATE_MODES
STABLE_ERROR_DEG = 45.0
"""A run counts as stable when it ends with status ok (every error inside the scenario's divergence bounds, 90 deg
and 0.1 m, over the whole run) and every joint's final tracking error is below this (deg, half the bound). It is
not a convergence test: with alpha1/rho = 1 the adaptive wrist errors still decay slowly at 10 s (docs/controllers.md)."""

ABLATION = {  # 100 Hz without the §6.6 remedies: the §6.4 settings at a 10 ms parameter hold
    "ablation-100hz-noremedy-zero": ("ch6-6link-100hz-zero",
                                     ["controller.rho=1e-3", "controller.alpha1=1e-3", "controller.R0=1000.0",
                                      "controller.termination_threshold=0.0"]),
    "ablation-100hz-noremedy-over": ("ch6-6link-100hz-over",
                                     ["controller.rho=1e-3", "controller.alpha1=1e-3", "controller.R0=1000.0",
                                      "controller.termination_threshold=0.0"]),
}

# ------------------------------------------------------------------------------------------------ running
def _run_task(task) -> dict:
    ref, sets, out, plots = task
    try:
        return run_scenario(ref, out, quiet=True, sets=sets, write_ssp=False, plots=plots)
    except Exception as exc:  # a run that cannot start is a row with status error
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}", "sets": list(sets)}


def reusable(out: Path, sets: Sequence[str]) -> dict | None:
    f = out / "summary.json"
    if not f.exists():
        return None
    try:
        s = json.loads(f.read_text())
    except ValueError:
        return None
    if s.get("status") == "interrupted":  # stopped by the user: never a result to keep
        return None
    got = s.get("sets")
    if isinstance(got, dict):  # variants: every variant carries the same sets
        got = next(iter(got.values()), None)
    return s if list(got or []) == list(sets) else None


def run_many(tasks: Iterable[tuple[str, Sequence[str], str | os.PathLike, bool]], jobs: int = 2,
             reuse: bool = True, progress=None) -> list[dict]:
    """Run (scenario, sets, out_dir, plots) tasks on ``jobs`` processes; a folder whose summary.json has the
    same sets is reused when ``reuse``. Returns the summaries in task order."""
    tasks = [(str(r), list(s), str(o), bool(p)) for r, s, o, p in tasks]
    results: list[dict | None] = [None] * len(tasks)
    todo = []
    for i, t in enumerate(tasks):
        old = reusable(Path(t[2]), t[1]) if reuse else None
        if old is not None:
            results[i] = old
        else:
            todo.append(i)
    if todo:
        if jobs <= 1 or len(todo) == 1:
            for i in todo:
                results[i] = _run_task(tasks[i])
                if progress:
                    progress(tasks[i], results[i])
        else:
            with process_pool(min(jobs, len(todo))) as pool:
                for i, s in zip(todo, pool.map(_run_task, [tasks[i] for i in todo])):
                    results[i] = s
                    if progress:
                        progress(tasks[i], s)
    return results  # type: ignore[return-value]


# ------------------------------------------------------------------------------------------------ sweep
def sweep_tasks(out_dir: str | os.PathLike, intervals_ms: Sequence[int] = INTERVALS_MS,
                modes: Sequence[str] = MODES, controllers: Sequence[str] = ("Adaptive", "CTC"),
                duration: float | None = None) -> list[tuple[dict, tuple]]:
    """(row key, task) per sweep point."""
    out = Path(out_dir)
    ctc = ctc_scenario_file(out / "scenarios")
    items = []
    for ctrl in controllers:
        ref = "ch6-6link-100hz-zero" if ctrl == "Adaptive" else str(ctc)
        for mode in modes:
            for ms in intervals_ms:
                sets = [f"update_mode={mode}", f"update_interval={ms / 1000.0!r}"]
                if duration is not None:
                    sets.append(f"duration={duration!r}")
                if ctrl == "Adaptive" and mode == "A" and ms == 10 and duration is None:
                    pass  # the §6.6 run itself, at the same settings (re-run here so the sweep is self-contained)
                key = {"controller": ctrl, "mode": mode, "interval_ms": ms}
                items.append((key, (ref, sets, out / "sweep" / f"{ctrl.lower()}-{mode}-{ms:03d}ms", False)))
    return items


def _not_applicable(s: dict) -> bool:
    """A sweep point the controller cannot run (mode A without model terms: CTC)."""
    return s.get("status") == "error" and "does not declare" in str(s.get("message"))


def status_text(s: dict) -> str:
    """A run's status as the progress lines and tables show it."""
    return "not applicable" if _not_applicable(s) else str(s.get("status"))


def _trace_mid(folder: Path | None) -> float | None:
    """trace R at 1.67 s (L4466) from a run's results.csv (None without the file, the trace or the time)."""
    f = None if folder is None else Path(folder) / "results.csv"
    if f is None or not f.is_file():
        return None
    from harness.engine.timeseries import TimeSeries

    ts = TimeSeries.from_csv(f)
    return trace_at(ts.times, ts["controller.trace_R"], T_MID) if "controller.trace_R" in ts else None


def _row(key: dict, s: dict, folder: Path | None = None) -> dict[str, Any]:
    def arr(k):
        v = s.get(k)
        return np.asarray([np.nan if x is None else x for x in v], float) if isinstance(v, list) and v else None

    e_rms, e_max = arr("rms_tracking_error_deg"), arr("max_tracking_error_deg")
    defl, volt = arr("max_deflection"), arr("max_voltage_V")
    row = dict(key)
    row.update({
        "status": s.get("status"), "t_end": s.get("t_end"),
        "rms_err_deg": float(np.sqrt(np.mean(e_rms ** 2))) if e_rms is not None else None,
        "peak_err_deg": float(np.nanmax(e_max)) if e_max is not None else None,
        "peak_deflection": float(np.nanmax(defl)) if defl is not None else None,
        "peak_voltage_V": float(np.nanmax(volt)) if volt is not None else None,
        "final_estimate_error_norm": s.get("final_estimate_error_norm"),
        "estimation_stop_time_s": s.get("estimation_stop_time_s"),
        "trace_R_at_stop": s.get("trace_R_at_stop"), "final_trace_R": s.get("final_trace_R"),
        "trace_R_mid": _trace_mid(folder), "message": s.get("message"),
    })
    fin = arr("final_tracking_error_deg")
    row["final_err_deg"] = float(np.nanmax(np.abs(fin))) if fin is not None else None
    row["applicable"] = not _not_applicable(s)
    if not row["applicable"]:
        row["status"] = "not applicable"
    row["stable"] = bool(row["status"] == "ok" and row["final_err_deg"] is not None
                         and np.isfinite(row["final_err_deg"]) and row["final_err_deg"] < STABLE_ERROR_DEG)
    return row


def stability_limits(rows: list[dict]) -> dict[tuple[str, str], int | str | None]:
    """(controller, mode) -> the largest interval (ms) whose run is stable with every shorter one stable too."""
    out = {}
    for ctrl in sorted({r["controller"] for r in rows}):
        for mode in sorted({r["mode"] for r in rows}):
            sel = [r for r in rows if r["controller"] == ctrl and r["mode"] == mode]
            if sel and not any(r["applicable"] for r in sel):
                out[(ctrl, mode)] = "not applicable"
                continue
            pts = sorted((r["interval_ms"], r["stable"]) for r in sel)
            best = None
            for ms, ok in pts:
                if not ok:
                    break
                best = ms
            out[(ctrl, mode)] = best
    return out


def plot_summary(rows: list[dict], path: str | os.PathLike) -> Path:
    """Tracking error (RMS over joints of the per-joint RMS) against update interval, a line per mode and
    controller; unstable points are marked with x at their (clipped) value."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    styles = {"Adaptive": "-", "CTC": "--"}
    colors = {"A": "C0", "B": "C1", "C": "C2"}
    for ctrl in sorted({r["controller"] for r in rows}):
        for mode in sorted({r["mode"] for r in rows}):
            pts = sorted((r["interval_ms"], r["rms_err_deg"], r["stable"]) for r in rows
                         if r["controller"] == ctrl and r["mode"] == mode and r["rms_err_deg"] is not None)
            if not pts:
                continue
            x = [p[0] for p in pts]
            y = [max(p[1], 1e-6) for p in pts]
            ax.plot(x, y, styles.get(ctrl, ":"), color=colors.get(mode, "k"), marker="o", label=f"{ctrl}, mode {mode}")
            bad = [(a, b) for a, b, ok in zip(x, y, [p[2] for p in pts]) if not ok]
            if bad:
                ax.plot(*zip(*bad), "x", color="k", markersize=10)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("control update interval (ms)")
    ax.set_ylabel("RMS tracking error (deg, RMS over joints)")
    ax.set_title("ch6-6link: tracking error against update interval (x: unstable or failed)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


QUICK_SWEEP = dict(intervals_ms=(1, 20), modes=("A",), controllers=("Adaptive",), duration=1.0)
"""The sweep of ``reproduce --quick`` (CI): two points of 1 s."""
STUDY_QUICK_SWEEP = dict(intervals_ms=(1, 10, 100), modes=MODES, controllers=("Adaptive", "CTC"), duration=3.0)
"""The sweep of ``flexarm study --quick``: every mode and both controllers at three intervals, 3 s runs."""


def _baseline_or_error(out: Path, controller: str, duration: float, reuse: bool) -> dict:
    """The continuous baseline, or a row with status error and the reason (the sweep's tables still come)."""
    try:
        return baseline_row(out, controller, duration, reuse=reuse)
    except Exception as exc:
        return {"controller": controller, "mode": "continuous", "interval_ms": 0, "status": "error",
                "message": f"continuous baseline: {type(exc).__name__}: {exc}"}


def run_study(out_dir: str | os.PathLike, quick: bool = False, jobs: int = 2, reuse: bool = True,
              progress=None, sweep: dict | None = None, ablation_duration: float | None = None,
              baseline: bool = False) -> dict:
    """The sweep, the ablation and the sweep's continuous baseline; returns {"rows", "limits", "ablation",
    "figure", "baselines", "comparison", "tables"} (the reproductions and the non-adaptive run are scenarios
    of the list, run by :mod:`harness.studies.reproduce`). ``sweep``: keywords of :func:`sweep_tasks`
    (default: the full sweep, or :data:`QUICK_SWEEP` when ``quick``). ``ablation_duration``: shortens the
    ablation runs (default: full length, 1 s when ``quick``); ``quick`` also drops the overestimated ablation
    run. ``baseline``: also compute each swept controller's continuous loop
    (:func:`harness.studies.update_baseline.baseline_row`, cached under ``out_dir/baseline``) in the parent
    while the pool runs the sweep, and write the per-interval difference from it."""
    out = Path(out_dir)
    kw = dict(sweep if sweep is not None else QUICK_SWEEP if quick else {})
    items = sweep_tasks(out, **kw)
    if ablation_duration is None and quick:
        ablation_duration = 1.0
    abl_items = []
    for name, (ref, sets) in ABLATION.items():
        if quick and name.endswith("over"):
            continue
        if ablation_duration is not None:
            sets = sets + [f"duration={ablation_duration!r}"]
        abl_items.append((name, (ref, sets, out / name, True)))
    for ref in dict.fromkeys(t[0] for _, t in items + abl_items):  # build missing FMUs once, in the parent
        build_system(load_scenario(ref))
    controllers = list(dict.fromkeys(k["controller"] for k, _ in items)) if baseline else []
    T = float(kw.get("duration") or load_scenario("ch6-6link-100hz-zero").duration)
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(max_workers=1) as side:  # the parent is idle while the pool runs: the baseline
        pending = {c: side.submit(_baseline_or_error, out, c, T, reuse) for c in controllers}
        results = run_many([t for _, t in items] + [t for _, t in abl_items], jobs=jobs, reuse=reuse,
                           progress=progress)
        baselines = {c: f.result() for c, f in pending.items()}
    rows = [_row(k, s, Path(t[2])) for (k, t), s in zip(items, results[:len(items)])]
    ablation = {name: s for (name, _), s in zip(abl_items, results[len(items):])}
    fig = plot_summary(rows, out / "update_rate_summary.png")
    import csv
    import io

    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["controller"])
    w.writeheader()
    w.writerows(rows)
    write_atomic(out / "update_rate.csv", buf.getvalue())
    comparison = difference_rows(rows, baselines) if baselines else []
    tables = write_tables(out, comparison) if comparison else ()
    return {"rows": rows, "limits": stability_limits(rows), "ablation": ablation, "figure": fig,
            "ablation_dirs": {name: Path(t[2]) for name, t in abl_items}, "baselines": baselines,
            "comparison": comparison, "tables": tables}


def baseline_md(res: dict) -> list[str]:
    """STUDY.md's section: the sweep against the continuous loop, and the baselines' diag R."""
    if not res.get("comparison"):
        return []
    L = ["## The update interval against the continuous loop", "",
         "Each sampled row as value (difference from the continuous loop of the same controller and settings: "
         "the continuous reference of docs/continuous-reference.md, LSODA at rtol 1e-6, the termination rule "
         "checked every 10 ms, the report's update step L4790). The baseline rows are marked; "
         "`update_rate_vs_continuous.csv` holds the same numbers.", ""]
    L += comparison_md(res["comparison"])
    for c, b in res["baselines"].items():
        if b.get("diag_R_mid") is not None:
            L += ["", f"{c} continuous baseline, diag R (m, m r_x, m r_y, m r_z, I_xx, I_xy, I_xz, I_yy, I_yz, "
                  f"I_zz) at 1.67 s: {md(np.round(b['diag_R_mid'], 4).tolist())}; at the stop or end: "
                  f"{md(np.round(b['diag_R_stop'], 4).tolist())}"]
    return L


# ------------------------------------------------------------------------------------------------ flexarm study
REPRODUCTIONS = ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over", "ch6-6link-100hz-zero",
                 "ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz")
"""The study's scenario runs: §6.4.6 continuous and §6.6 100 Hz for both initial-estimate sets, and §6.7."""


def study(out_dir: str | os.PathLike = "study", quick: bool = False, jobs: int = 2, reuse: bool = True,
          progress=print, duration: float | None = None) -> Path:
    """The update-rate study on its own: the reproductions (full: all five of :data:`REPRODUCTIONS`; quick: the
    two 100 Hz ones; full length in both forms), the ablation and the sweep (full: every interval and mode,
    10 s runs; quick: :data:`STUDY_QUICK_SWEEP`). Writes
    ``out_dir/STUDY.md`` (key numbers against the report, the sweep table, stability limits, the ablation)
    and ``out_dir/update_rate_summary.png``; prints the key numbers and the limits; returns the .md path.
    ``duration`` shortens every run (tests)."""
    import time

    t0 = time.time()
    out = Path(out_dir)
    say = progress or (lambda *a: None)
    names = REPRODUCTIONS if not quick else REPRODUCTIONS[2:4]
    say(f"study: {len(names)} reproductions ({'quick' if quick else 'full'} form), {jobs} jobs")
    sets = [] if duration is None else [f"duration={duration!r}"]
    run_many([(n, sets, out / "runs" / n, True) for n in names], jobs=jobs, reuse=reuse,
             progress=lambda t, s: say(f"  {Path(t[2]).name}: {status_text(s)}"))
    say("study: ablation and sweep")
    sweep = dict(STUDY_QUICK_SWEEP if quick else {})
    if duration is not None:
        sweep["duration"] = duration
    res = run_study(out, jobs=jobs, reuse=reuse, sweep=sweep, ablation_duration=duration, baseline=True,
                    progress=lambda t, s: say(f"  {Path(t[2]).name}: {status_text(s)}"))
    runs = Runs(out / "runs")
    key = key_numbers(runs)
    lines = ["# flexarm update-rate study", "",
             f"Generated by `flexarm study{' --quick' if quick else ''}` in {time.time() - t0:.0f} s. "
             "The full comparison with both sources is `docs/REPORT.md` (`flexarm reproduce`).", ""]
    lines += key + [""] + study_md(res, "update_rate_summary.png", runs, STABLE_ERROR_DEG)
    lines += [""] + baseline_md(res)
    md_path = write_atomic(out / "STUDY.md", "\n".join(lines) + "\n")
    for line in key[2:]:  # the measured ones (STUDY.md also lists what this form did not run)
        if line.startswith("| ") and not line.startswith("|---") and "not measured" not in line:
            say("  " + " | ".join(c.strip() for c in line.strip("|").split("|")))
    say("largest stable interval (ms): " + ", ".join(
        f"{c} {m}: {v if v is not None else 'none'}" for (c, m), v in sorted(res["limits"].items())
        if v != "not applicable"))
    g = lambda x: "none" if x is None else f"{x:.4g}"  # noqa: E731
    for c, b in res["baselines"].items():
        est = (f", trace R(1.67 s) {g(b.get('trace_R_mid'))}, stop {g(b.get('estimation_stop_time_s'))} s"
               if b.get("final_trace_R") is not None else "")
        say(f"continuous baseline ({c}): RMS err {g(b.get('rms_err_deg'))} deg, peak err {g(b.get('peak_err_deg'))} deg{est}")
    say(f"study: wrote {md_path}, {res['figure']} and update_rate_vs_continuous.csv/.md (the report: docs/REPORT.md)")
    return md_path
