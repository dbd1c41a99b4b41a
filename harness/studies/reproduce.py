"""``flexarm reproduce``: run every case of both sources through the FMUs and the master, and write REPORT.md.

:func:`reproduce` runs the scenarios of the harness list (harness.runs.run) at their own settings (the seeds'
continuous loops on the Model Exchange path, the 100 Hz runs on the sampled path), the update-rate study
(harness.studies.update_study), recomputes the design tables (harness.reference.tables), evaluates every claim of the four
reference notes (harness.studies.claims), then runs the experiments of the claims that differ
(harness.studies.claim_experiments: the same scenarios at a tighter tolerance or step, on the other path, or
under the seed's other readings; harness.studies.claim_report) and writes ``REPORT.md`` with its figures
(``report/*.png``) into the output folder. The measured values in the report are all computed by this run; the
source's values appear only in the "source" columns. Every run is cached in the runs folder and reused by the
next invocation with the same overrides (``reuse``); ``caps`` shortens and ``skip`` leaves out scenarios (the
report says which).

Quick form (``--quick``, the CI test): one scenario per source section with shortened durations, the
structural test nodes not re-run, and a reduced update-rate sweep (2 points, 1 s).
"""
from __future__ import annotations

import datetime as _dt
import math
import os
import shutil
import time
from pathlib import Path
from typing import Sequence


import numpy as np

from fmus.catalog import task_line
from harness.engine.files import write_atomic
from harness.reference.tables import render_all
from harness.runs.scenarios import list_scenarios

from . import claims as claims_mod
from .claim_experiments import DELTA, variant_folder
from .claim_report import claims_table, evaluate_experiments, experiment_tasks
from .claim_tools import CannotEvaluate
from .claim_tools import beta as deflections
from .claim_tools import err as tracking_error
from .claim_tools import est as estimates
from .claim_tools import nb as n_beta
from .claim_tools import nt as n_theta
from .report_md import key_numbers, md, study_md, summary_settings
from .update_study import STABLE_ERROR_DEG, reusable, run_many, run_study, status_text

__all__ = ["reproduce", "SECTIONS", "QUICK", "FULL_CAPS"]

SECTIONS = [
    ("ced", "Paper (Mishra 2022): CED modal control vs computed torque on the two-link arm",
     ["twolink-rigid-ctc", "twolink-rigid-ced", "twolink-rigid-step-pd", "twolink-rigid-step-pid",
      "twolink-flexible-ctc", "twolink-flexible-ced"]),
    ("ch2", "Report Ch. 2: rigid dynamics with influence coefficients", []),
    ("ch3", "Report Ch. 3: compliant models", []),
    ("ch4", "Report Ch. 4: properties of the compliant dynamics (accessibility, Table 4.1)", []),
    ("ch5", "Report Ch. 5: modified Lyapunov controller on the T3-776 (Cases 1-3)",
     ["t3776-case1", "t3776-case1-clip50", "t3776-case2", "t3776-case2-227kg", "t3776-case3",
      "t3776-case3-improper-p"]),
    ("ch6", "Report Ch. 6: adaptive control (3-link, 6-link continuous and 100 Hz, non-adaptive)",
     ["ch6-3link-adaptive", "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over", "ch6-6link-100hz-zero",
      "ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz"]),
]
SECTION_RUNS = {key: names for key, _, names in SECTIONS}

QUICK = {"twolink-rigid-ced": 2.0, "t3776-case2": 0.3, "ch6-6link-100hz-zero": 1.5}
"""Quick form: one scenario per simulated source section, and its shortened duration (s)."""

FULL_CAPS: dict[str, float] = {}
"""Durations capped in the full form by default (none: every scenario runs its full duration; the flexible
CED on the Model Exchange path is the longest, its 25 s at BDF rtol 1e-8; ``caps`` / ``--cap`` shortens
any scenario, ``skip`` / ``--skip`` leaves one out)."""


def _matches(name: str, patterns) -> bool:
    """A scenario is named by its full name or a prefix of it (``twolink-flexible`` names both flexible runs)."""
    return any(name == p or name.startswith(p) for p in patterns)


def _cap(name: str, caps: dict[str, float]) -> float | None:
    hits = [v for p, v in caps.items() if name == p or name.startswith(p)]
    return min(hits) if hits else None


def _tasks(runs_dir: Path, quick: bool, caps: dict[str, float], skip=()) -> list:
    """The scenario runs: the quick form's three, or every shipped scenario (longest first) at its own settings,
    less ``skip``, with the ``caps`` durations."""
    if quick:
        return [(name, [f"duration={d!r}"], runs_dir / name, True) for name, d in QUICK.items()]
    order = sorted(list_scenarios(), key=lambda n: (not n.startswith(("twolink-flex", "t3776", "ch6-6link-adaptive")), n))
    tasks = []
    for name in order:
        if _matches(name, skip):
            continue
        cap = _cap(name, caps)
        tasks.append((name, [f"duration={cap!r}"] if cap is not None else [], runs_dir / name, True))
    return tasks


def _with_caps(tasks: list, caps: dict[str, float]) -> list:
    """An experiment's runs take the same duration caps as the scenario they vary."""
    out = []
    for name, sets, folder, plots in tasks:
        cap = _cap(name, caps)
        out.append((name, ([f"duration={cap!r}"] if cap is not None else []) + list(sets), folder, plots))
    return out


# ------------------------------------------------------------------------------------------------ figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _panel_err(ax, s) -> None:
    e, t = tracking_error(s, n_theta(s)), s.times
    for j in range(e.shape[1]):
        ax.plot(t, e[:, j], label=f"joint {j + 1}")
    ax.set_ylabel("theta - theta_ref (deg)")
    ax.set_title("tracking error")


def _panel_beta(ax, s) -> None:
    b, t = deflections(s), s.times
    for i in range(b.shape[1]):
        ax.plot(t, b[:, i], label=f"beta{i + 1}")
    ax.set_ylabel("deflection (m or rad)")
    ax.set_title("deflections")


def _panel_volt(ax, s) -> None:
    key = "controller.voltage" if "controller.voltage[1]" in s else "controller.torque"
    for j in range(n_theta(s)):
        if f"{key}[{j + 1}]" in s:
            ax.plot(s.times, s[f"{key}[{j + 1}]"], label=f"{j + 1}")
    ax.set_ylabel("voltage (V)" if key.endswith("voltage") else "torque (N m)")
    ax.set_title("armature voltages" if key.endswith("voltage") else "joint torques")


def _panel_est(ax, s) -> None:
    a = estimates(s)
    for k in range(10):
        ax.plot(s.times, a[:, k], label=f"a{k + 1}")
    ax.set_ylabel("estimate")
    ax.set_title("payload estimates [m, m r, I]")


def _panel_trace(ax, s) -> None:
    ax.semilogy(s.times, np.maximum(s["controller.trace_R"], 1e-12))
    ax.set_ylabel("trace R")
    ax.set_title("trace of R")


def _panel_tip(ax, s) -> None:
    task = task_line("twolink-rigid")  # the paper's task line, the same for both two-link arms
    d = task.distance(s["plant.tip_position[1]"], s["plant.tip_position[2]"])
    ax.plot(s.times, np.asarray(d) * 1000)
    ax.set_ylabel("tip distance from line (mm)")
    ax.set_title("tip path against the line")


PANELS = {"err": _panel_err, "beta": _panel_beta, "volt": _panel_volt, "est": _panel_est, "trace": _panel_trace,
          "tip": _panel_tip}
"""The panels of a scenario figure: what the source's figures showed."""


def _panels(name: str, s) -> list[str]:
    """The panels a run's data allow, in order."""
    adaptive = "controller.trace_R" in s
    wanted = {"err": True, "beta": n_beta(s) > 0, "volt": True, "est": adaptive, "trace": adaptive,
              "tip": name.startswith("twolink") and "plant.tip_position[1]" in s}
    return [p for p in PANELS if wanted[p]]


def _figure(s, name: str, v: str | None, fig_dir: Path) -> str:
    """One run's figure, two panels a row; returns its file name."""
    plt = _plt()
    panels = _panels(name, s)
    nrow = math.ceil(len(panels) / 2)
    fig, axes = plt.subplots(nrow, 2, figsize=(11, 3.1 * nrow), squeeze=False)
    for ax, p in zip(axes.flat, panels):
        PANELS[p](ax, s)
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
        if p in ("err", "beta", "volt") and ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6, ncol=3)
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle(name + (f" / {v}" if v else ""))
    fig.tight_layout()
    fname = f"{name}{'-' + v if v else ''}.png"
    fig.savefig(fig_dir / fname, dpi=80)
    plt.close(fig)
    return fname


def _scenario_figure(runs, name: str, fig_dir: Path) -> list[str]:
    """The quantities the source's figures showed, one PNG per run (variant)."""
    folder = runs.folder(name)
    variants = sorted(p.name for p in folder.iterdir() if (p / "results.csv").exists())
    files = []
    for v in ([None] if (folder / "results.csv").exists() else variants):
        try:
            s = runs.series(name, v)
        except CannotEvaluate:
            continue
        if len(s):
            files.append(_figure(s, name, v, fig_dir))
    return files


# ------------------------------------------------------------------------------------------------ report
def _settings_rows(runs, names) -> list[str]:
    rows = ["| scenario | source | robot / controller | path (solver, rtol or step) | base step | duration run | "
            "update mode / interval | overrides | status |", "|---|---|---|---|---|---|---|---|---|"]
    for n in names:
        try:
            s = runs.summary(n)
        except CannotEvaluate:
            rows.append(f"| {n} | — | — | — | — | — | — | — | not run in this form |")
            continue
        def first(k):
            v = s.get(k)
            return next(iter(v.values())) if isinstance(v, dict) else v
        ctrl = s.get("controller")
        ctrl = ", ".join(f"{k}: {v}" for k, v in ctrl.items()) if isinstance(ctrl, dict) else ctrl
        rows.append(f"| {n} | {md(first('source'))} | {first('robot')} / {md(ctrl)} | {summary_settings(s)} | "
                    f"{first('base_step')} s | "
                    f"{md(first('duration'))} s (ended {s.get('t_end'):.4g} s) | {first('update_mode')} / "
                    f"{first('update_interval')} s | {md(' '.join(first('sets') or []) or 'none')} | "
                    f"{md(s.get('status'))} |")
    return rows


def _readings(runs, names) -> list[str]:
    seen, out = set(), []
    for n in names:
        try:
            s = runs.summary(n)
        except CannotEvaluate:
            continue
        notes = s.get("notes")
        if isinstance(notes, dict):
            notes = [x for v in notes.values() for x in (v or [])]
        for line in notes or []:
            if line not in seen:
                seen.add(line)
                out.append(f"- {md(line)}")
    return out


def _u3_reading_table(runs) -> list[str]:
    """Ch. 5 under the readings of the eq 5.60 regulariser the DELTA experiment ran (the scenarios' delta = 1e-2
    beside delta = 0, 1 and 1e5), for the scenarios whose claims differ (the others are not re-run)."""
    def cell(name, folder=None):
        try:
            s = runs.summary(folder or name)
        except CannotEvaluate:
            return None
        st = s["status"] if s["status"] == "ok" else f"{s['status']} at {s['t_end']:.3g} s"
        e = np.asarray([np.nan if x is None else x for x in s.get("max_tracking_error_deg") or []], float)
        fin = np.asarray([np.nan if x is None else x for x in s.get("final_tracking_error_deg") or []], float)
        return (f"{st}; max \\|e\\| {float(np.nanmax(e)):.3g} deg" if e.size else st) + (
            f", final max \\|e\\| {float(np.nanmax(np.abs(fin))):.3g} deg" if fin.size else "")

    rows = []
    for name in SECTION_RUNS["ch5"]:
        cells = [cell(name)] + [cell(name, variant_folder(name, r)) for r in DELTA.readings]
        if any(c is not None for c in cells[1:]):
            rows.append(f"| {name} | " + " | ".join(c or "not run" for c in cells) + " |")
    if not rows:
        return []
    head = " | ".join(r.label for r in DELTA.readings)
    return ["### The eq 5.60 regulariser: the scenarios' delta = 1e-2 against the readings tried", "",
            "Eq 5.60 (u3 = -mu eta / eta'eta, seed L2538-L2542) assumes eta != 0, but the law drives eta to zero in "
            "finite time, where it is singular; the scenarios take u3 = -mu eta / (eta'eta + delta) with delta = 1e-2. "
            "A large delta caps \\|u3\\| at \\|mu\\| / (2 sqrt(delta)), switching u3 off (1e5: the earlier reading, "
            "under which Cases 1 and 2 are unstable: harness.reference.ch5_readings, docs/continuous-reference.md). "
            "Same Model Exchange path and solver as the scenarios; only the scenarios whose claims differ are re-run.",
            "", f"| scenario | delta = 1e-2 (the scenarios) | {head} |", "|---|---|" + "---|" * len(DELTA.readings)
            ] + rows + [""]


def _design_tables(key: str) -> list[str]:
    """The recomputed design tables of a section (harness.reference.tables.render_all split at its headings)."""
    blocks = ["### " + b for b in render_all().split("### ") if b.strip()]
    want = {"ced": ("### CED",), "ch5": ("### Ch. 5",), "ch4": ("### Ch. 4",)}.get(key, ())
    return [b for b in blocks if b.startswith(want)] if want else []


def _figures(runs, fig_dir: Path) -> dict[str, list[str]]:
    """Every scenario's figures (none for a scenario this form did not run)."""
    out: dict[str, list[str]] = {}
    for _, _, names in SECTIONS:
        for n in names:
            try:
                out[n] = _scenario_figure(runs, n, fig_dir)
            except CannotEvaluate:
                out[n] = []
    return out


def _header(quick: bool, caps: dict, skip, with_study: bool, jobs: int, n_tasks: int, n_exp: int, run_wall: float, reused: int,
            seconds: float, results, phases: dict[str, float] | None = None) -> list[str]:
    """The report's title, what generated it and how, and the claim counts."""
    counts = {k: sum(1 for _, v in results if v.verdict == k) for k in ("agrees", "differs", "cannot be evaluated")}
    L = [f"# flexarm reproduction report{' (quick form)' if quick else ''}", "",
         f"Generated by `flexarm reproduce{' --quick' if quick else ''}` on "
         f"{_dt.datetime.now().strftime('%Y-%m-%d %H:%M')} in {seconds:.0f} s ({jobs} jobs; the "
         f"{n_tasks} scenario runs and {n_exp} experiment runs took {run_wall:.0f} s of run time, {reused} of them "
         "reused from an earlier invocation with the same settings" +
         (f"; wall time by phase: {', '.join(f'{k} {v:.0f} s' for k, v in phases.items())}" if phases else "") +
         "). Every value in "
         "the *measured* columns is computed by this run (FMUs and the fmpy master for simulations, plant/ and "
         "controllers/ for the design tables, the unit tests for the structural identities); the *source* columns "
         "are the report's and the paper's numbers as the reference notes give them (design §5: compared, never "
         "copied).", "",
         "Each claim row names the run it is judged on (scenario; ME = the Model Exchange path, the FMUs in one "
         "ODE solved by the stated scipy solver and rtol, for the seeds' continuous loops; CS = the sampled "
         "co-simulation at the stated step, for the 100 Hz study) and, when it differs, the experiment that shows "
         "why: the claim's own measurement repeated on its scenarios at a tighter tolerance or step "
         "(\"converged\"), on the other path (\"sampled path\"), or under the seed's other readings "
         "(\"readings\"), each with its result (harness/studies/claim_experiments.py).", "",
         f"Claims: {len(results)} in all; {counts['agrees']} agree, {counts['differs']} differ, "
         f"{counts['cannot be evaluated']} cannot be evaluated (each says why).", ""]
    if quick:
        L += ["**Quick form**: one scenario per simulated section with shortened durations "
              f"({', '.join(f'{k} {v} s' for k, v in QUICK.items())}), a 2-point update sweep of 1 s runs, the "
              "structural test nodes and the experiments not run; most simulation claims therefore say which run "
              "is missing.", ""]
    else:
        if caps:
            L += ["**Durations capped in this form** (`--cap`): " + ", ".join(f"{k} {v} s" for k, v in caps.items()) +
                  "; the claims on these scenarios are measured on the capped runs.", ""]
        if skip:
            L += ["**Scenarios left out of this form** (`--skip`): " + ", ".join(skip) +
                  "; their claims say the run is missing.", ""]
        if not with_study:
            L += ["**The update-rate study was not run in this form** (`--no-study`).", ""]
    return L


def _sections(runs, results, fig_files: dict[str, list[str]], quick: bool, experiments: dict) -> list[str]:
    """One section per source chapter: settings, readings, figures, design tables, claims."""
    L: list[str] = []
    for key, title, names in SECTIONS:
        sec = [(c, v) for c, v in results if c.section == key]
        L += [f"## {title}", ""]
        if names:
            L += ["### Settings used", ""] + _settings_rows(runs, names) + [""]
            rd = _readings(runs, names)
            if rd:
                L += ["Readings chosen where the source is ambiguous (from the presets and FMUs of these runs):", ""]
                L += rd + [""]
            figs = [f for n in names for f in fig_files.get(n, [])]
            if figs:
                L += ["### Figures", ""] + [f"![{f}](report/{f})" for f in figs] + [""]
        if key == "ch5" and not quick:
            L += _u3_reading_table(runs)
        L += _design_tables(key)
        L += ["### Claims", ""] + claims_table(sec, runs, experiments, quick) + [""]
    return L


def reproduce(out_dir: str | os.PathLike = "reproduce", quick: bool = False, jobs: int = 2,
              runs_dir: str | os.PathLike | None = None, reuse: bool = True, study_dir: str | os.PathLike | None = None,
              progress=print, caps: dict[str, float] | None = None, skip: Sequence[str] = (),
              experiments: bool = True, with_study: bool = True) -> Path:
    """Run everything and write ``out_dir/REPORT.md`` (figures in ``out_dir/report/``); returns the report path.

    ``runs_dir``: where the scenario runs go (default ``out_dir/runs``); a run folder whose summary.json has
    the same overrides is reused when ``reuse``. ``study_dir``: the update-rate study's runs (default
    ``out_dir/update-study``). Full form only: ``caps`` {scenario or prefix: duration s} shortens runs,
    ``skip`` (scenarios or prefixes) leaves them out, ``experiments=False`` does not run the experiments of the
    differing claims (their rows then say so), ``with_study=False`` leaves the update-rate study out (its
    section says so; ``flexarm study`` runs it alone)."""
    t0 = time.time()
    out = Path(out_dir)
    fig_dir = out / "report"
    fig_dir.mkdir(parents=True, exist_ok=True)
    runs_dir = Path(runs_dir) if runs_dir is not None else out / "runs"
    study_dir = Path(study_dir) if study_dir is not None else out / "update-study"
    caps = {} if quick else {**FULL_CAPS, **(caps or {})}
    skip = () if quick else tuple(skip)
    tasks = _tasks(runs_dir, quick, caps, skip)
    say = progress or (lambda *a: None)
    show = lambda t, s: say(f"  {Path(t[2]).name}: {status_text(s)} (t_end {s.get('t_end')}, {s.get('wall_s') or 0:.0f} s)")
    say(f"reproduce: {len(tasks)} scenario runs ({'quick' if quick else 'full'} form), {jobs} jobs")
    reused = sum(1 for t in tasks if reuse and reusable(Path(t[2]), t[1]) is not None)
    summaries = run_many(tasks, jobs=jobs, reuse=reuse, progress=show)
    phases = {"scenario runs": time.time() - t0}
    study = None
    if with_study:
        say("reproduce: update-rate study")
        t1 = time.time()
        study = run_study(study_dir, quick=quick, jobs=jobs, reuse=reuse, progress=show)
        phases["update-rate study"] = time.time() - t1
    runs = claims_mod.Runs(runs_dir)
    say("reproduce: claims")
    t1 = time.time()
    results = claims_mod.evaluate_all(runs, quick=quick)
    phases["claims (with the structural test nodes)"] = time.time() - t1
    t1 = time.time()
    exp_tasks = [] if quick or not experiments else _with_caps(
        experiment_tasks(results, runs_dir, skip=lambda n: _matches(n, skip)), caps)
    if exp_tasks:
        say(f"reproduce: {len(exp_tasks)} experiment runs (for the claims that differ)")
        reused += sum(1 for t in exp_tasks if reuse and reusable(Path(t[2]), t[1]) is not None)
        summaries += run_many(exp_tasks, jobs=jobs, reuse=reuse, progress=show)
        runs = claims_mod.Runs(runs_dir)
    done = {} if quick else evaluate_experiments(results, runs)  # from the cache too when experiments=False
    phases["experiments"] = time.time() - t1
    run_wall = sum(float(s.get("wall_s") or 0.0) for s in summaries)
    t1 = time.time()
    fig_files = _figures(runs, fig_dir)
    phases["figures"] = time.time() - t1
    if study is not None:
        shutil.copyfile(study["figure"], fig_dir / "update_rate_summary.png")
    header = _header(quick, caps, skip, with_study, jobs, len(tasks), len(exp_tasks), run_wall, reused,
                     time.time() - t0, results, phases)
    L = header + key_numbers(runs) + [""] + _sections(runs, results, fig_files, quick, done)
    if study is not None:
        L += study_md(study, "report/update_rate_summary.png", runs, STABLE_ERROR_DEG) + [""]
    else:
        L += ["## Update-rate study (adaptive-ch6.md §5)", "",
              "Not run in this form of reproduce (`--no-study`); `flexarm study` runs it alone (STUDY.md). The 100 Hz "
              "reproductions (ch6-6link-100hz-zero, -over, ch6-6link-nonadaptive-100hz) are scenarios of the Ch. 6 "
              "section above.", ""]
    report = write_atomic(out / "REPORT.md", "\n".join(L) + "\n")
    say(f"reproduce: wrote {report} in {time.time() - t0:.0f} s")
    return report
