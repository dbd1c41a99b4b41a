"""The claims table of the reproduction report and the experiments behind its "differs" rows.

Every row says which run the claim is judged on (:func:`run_cell`: each scenario with the interface it ran
on and its solver and tolerance, or its step and update interval, read from the run's summary.json) and, when
the verdict is "differs", which experiment shows why (:func:`experiment_cell`: the claim's own evaluator
re-applied to its scenarios run under each reading of the claim's :class:`~harness.studies.claim_tools.Experiment`,
harness.studies.claim_experiments). Both come from the claim definitions (harness.studies.claims), never from
text typed into the report.
"""
from __future__ import annotations

from pathlib import Path
from typing import Sequence

from harness.runs.scenarios import load_scenario

from .claim_experiments import variant_folder
from .claim_tools import CannotEvaluate, Claim, Context, Experiment, Reading, Runs, Verdict
from .report_md import md, settings_text, summary_settings

__all__ = ["run_cell", "experiment_cell", "experiment_tasks", "evaluate_experiments", "claims_table",
           "ExperimentResult", "HEADER"]

ExperimentResult = list[tuple[Reading, Verdict]]
HEADER = ["| claim | lines | source says | source value | run judged on | we measure | verdict | why | "
          "experiment (when it differs) |", "|---|---|---|---|---|---|---|---|---|"]


def _scenario_settings(name: str) -> str:
    try:
        s = load_scenario(name)
    except Exception:  # a scenario that is not shipped (a test's): say so, never fail the report
        return "unknown scenario"
    return settings_text(s.interface, s.solver.method, s.solver.rtol, s.base_step, s.update_mode, s.update_interval)


def run_cell(claim: Claim, runs: Runs) -> str:
    """Which run the claim is judged on: each scenario with the settings it ran at (its summary.json), or the
    scenario's own settings and "not run" when this form of reproduce did not run it."""
    if claim.kind == "design":
        return "no run: computed from plant/ and controllers/ (harness.reference.tables)"
    if claim.kind == "test":
        return "no run: the unit test(s) in the measured column"
    if not claim.scenarios:
        return "no run (see why)"
    parts = []
    for n in claim.scenarios:
        try:
            parts.append(f"{n} ({summary_settings(runs.summary(n))})")
        except CannotEvaluate:
            parts.append(f"{n} ({_scenario_settings(n)}; not run in this form)")
    return "; ".join(parts)


def _reading_runs(claim: Claim, exp: Experiment, reading: Reading) -> dict[str, str]:
    return {n: variant_folder(n, reading) for n in exp.varied(claim.scenarios)}


def experiment_tasks(results: Sequence[tuple[Claim, Verdict]], runs_dir: Path, skip=lambda name: False) -> list:
    """The (scenario, sets, folder, plots) run tasks of the experiments of the claims that differ (each run once)."""
    tasks, seen = [], set()
    for c, v in results:
        if v.verdict != "differs":
            continue
        for exp in c.experiments:
            for r in exp.readings:
                for n, folder in _reading_runs(c, exp, r).items():
                    if folder in seen or skip(n):
                        continue
                    seen.add(folder)
                    tasks.append((n, list(r.sets), runs_dir / folder, False))
    return tasks


def evaluate_experiments(results: Sequence[tuple[Claim, Verdict]], runs: Runs
                         ) -> dict[str, list[tuple[Experiment, ExperimentResult]]]:
    """claim id -> its experiments with the claim's verdict under each reading (claims that differ only)."""
    out: dict[str, list[tuple[Experiment, ExperimentResult]]] = {}
    for c, v in results:
        if v.verdict != "differs" or not c.experiments:
            continue
        done = []
        for exp in c.experiments:
            rows = []
            for r in exp.readings:
                alias = _reading_runs(c, exp, r)
                rows.append((r, c.evaluate(Context(runs=runs.aliased(alias), tests=None, quick=False))))
            done.append((exp, rows))
        out[c.id] = done
    return out


def _clip(text: str, n: int = 420) -> str:
    return text if len(text) <= n else text[: n - 3] + "..."


def experiment_cell(claim: Claim, verdict: Verdict, done: list[tuple[Experiment, ExperimentResult]] | None,
                    quick: bool = False) -> str:
    """The experiment column: for a claim that differs, each experiment's question and, per reading, the
    claim's verdict and measurement under it (or why it was not run)."""
    if verdict.verdict != "differs":
        return "—"
    if not claim.experiments:
        return "no experiment defined"
    parts = []
    for i, exp in enumerate(claim.experiments):
        head = f"{exp.kind}: {exp.question}"
        if done is None or quick:
            parts.append(f"{head}: not run in this form" + (" (quick)" if quick else ""))
            continue
        rows = done[i][1]
        parts.append(head + " → " + "; ".join(
            f"{r.label}: {v.verdict} ({_clip(v.measured)})" if v.verdict != "cannot be evaluated"
            else f"{r.label}: not measured ({_clip(v.why, 160)})" for r, v in rows))
    return " ‖ ".join(parts)


def claims_table(results: Sequence[tuple[Claim, Verdict]], runs: Runs,
                 experiments: dict[str, list] | None = None, quick: bool = False) -> list[str]:
    """The claims table of one section: claim, source, the run it is judged on, our measurement, the verdict,
    why, and the experiment of a differing claim."""
    rows = list(HEADER)
    for c, v in results:
        verdict = {"agrees": "agrees", "differs": "**differs**"}.get(v.verdict, v.verdict)
        exp = experiment_cell(c, v, (experiments or {}).get(c.id), quick)
        rows.append(f"| {c.id} | {md(c.lines)} | {md(c.statement)} | {md(c.source_value)} | {md(run_cell(c, runs))} | "
                    f"{md(v.measured)} | {verdict} | {md(v.why)} | {md(exp)} |")
    return rows
