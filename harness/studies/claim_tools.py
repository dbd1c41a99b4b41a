"""The parts every claim evaluator uses: :class:`Claim`, :class:`Verdict`, the run access (:class:`Runs`:
summary.json and results.csv of a scenario run), the signal helpers (tracking error, deflections, estimates
from a results time series) and :func:`run_test_nodes` (the unit tests a structural claim is measured by)."""
from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from harness.engine.timeseries import TimeSeries
from harness.runs.summary import read_summary

__all__ = ["Claim", "Verdict", "CannotEvaluate", "Runs", "Context", "Experiment", "Reading", "run_test_nodes", "REPO", "DEG", "err", "nt",
           "nb", "beta", "volt", "est", "rms", "win", "at", "f", "cannot", "agree", "safe", "tests", "passed"]

REPO = Path(__file__).resolve().parents[2]
"""The repository root: where the unit tests of the structural claims are (a source checkout)."""
DEG = 180.0 / math.pi


@dataclass
class Verdict:
    measured: str
    verdict: str  # "agrees" | "differs" | "cannot be evaluated"
    why: str = ""


@dataclass(frozen=True)
class Reading:
    """One way of running a claim's scenarios in an :class:`Experiment`: ``sets`` are ``--set`` overrides
    applied to every scenario the experiment varies (``tag`` names the run folders: ``<scenario>~<tag>``)."""

    label: str
    tag: str
    sets: tuple[str, ...]


@dataclass(frozen=True)
class Experiment:
    """The experiment that shows why a claim's measurement differs from the source: the claim's own evaluator
    re-applied to its scenarios run under each :class:`Reading` (``kind``: "converged" -- the same run at a
    tighter tolerance or half the step; "sampled path" / "continuous loop" -- the other interface, which
    integrates the loop differently; "readings" -- the values a reading of the seed can take).
    ``scenarios``: which of the claim's scenarios the readings change (default: all)."""

    kind: str
    question: str
    readings: tuple[Reading, ...]
    scenarios: tuple[str, ...] = ()

    def varied(self, claim_scenarios: tuple[str, ...]) -> tuple[str, ...]:
        return self.scenarios or claim_scenarios


@dataclass
class Claim:
    """A checkable claim. ``judged_on`` says which run a simulation claim is judged on: "me" (the seeds'
    continuous loops, on the Model Exchange path) or "cs" (the sampled co-simulation: the 100 Hz study); the
    report shows each of ``scenarios`` with the interface, solver and tolerance or step it ran with.
    ``experiments``: what the report shows when the verdict is "differs" (:class:`Experiment`)."""

    id: str
    note: str
    lines: str
    statement: str
    source_value: str
    evaluate: Callable[["Context"], Verdict]
    kind: str = "design"  # design | test | sim
    scenarios: tuple[str, ...] = ()
    section: str = ""
    judged_on: str = ""  # sim claims: "me" | "cs"
    experiments: tuple[Experiment, ...] = ()


class CannotEvaluate(Exception):
    pass


# ---------------------------------------------------------------------------------------------- run access
class Runs:
    """Scenario results under ``runs_dir/<scenario>[/<variant>]`` (summary.json, results.csv)."""

    def __init__(self, runs_dir: str | os.PathLike | None, extra: dict[str, Path] | None = None):
        self.dir = Path(runs_dir) if runs_dir is not None else None
        self.extra = dict(extra or {})
        self._series: dict = {}

    def folder(self, name: str, variant: str | None = None) -> Path:
        base = self.extra.get(name) or (self.dir / name if self.dir is not None else None)
        run = name if base is None or base.name == name else f"{name} as {base.name}"
        if base is None or not (base / "summary.json").exists():
            raise CannotEvaluate(f"scenario {run} was not run in this form of reproduce")
        if variant is None and _interrupted(base / "summary.json"):  # stopped by the user: no result to judge
            raise CannotEvaluate(f"scenario {run} was interrupted before its end (not a result)")
        return base / variant if variant else base

    def summary(self, name: str, variant: str | None = None) -> dict:
        return read_summary(self.folder(name, variant) / "summary.json")

    def series(self, name: str, variant: str | None = None):
        key = (name, variant)
        if key not in self._series:
            f = self.folder(name, variant) / "results.csv"
            if not f.exists():
                raise CannotEvaluate(f"{name}: no results.csv")
            self._series[key] = TimeSeries.from_csv(f)
        return self._series[key]

    def aliased(self, alias: dict[str, str]) -> "Runs":
        """The same runs with scenario ``name`` read from folder ``alias[name]`` (an experiment's variant run),
        so an evaluator written for the scenario measures the variant."""
        if self.dir is None:
            return self
        extra = dict(self.extra)
        extra.update({n: self.dir / folder for n, folder in alias.items()})
        return Runs(self.dir, extra)

    def ok(self, name: str, variant: str | None = None) -> tuple[bool, str]:
        s = self.summary(name, variant)
        return s.get("status") == "ok", f"{s.get('status')} (t_end {s.get('t_end'):.3g} s)"


def _interrupted(summary: Path) -> bool:
    try:
        return read_summary(summary).get("status") == "interrupted"
    except Exception:  # an unreadable summary is reported where it is read
        return False


@dataclass
class Context:
    runs: Runs
    tests: dict[str, tuple[str, float, str]] | None = None  # node -> (outcome, seconds, message)
    quick: bool = False


# -------------------------------------------------------------------------------------------- helpers
def err(s, nt: int) -> np.ndarray:
    """Tracking error theta - theta_ref (deg), shape (n, nt)."""
    th = s.matrix([f"plant.theta[{j + 1}]" for j in range(nt)])
    ref = s.matrix([f"trajectory.theta_ref[{j + 1}]" for j in range(nt)])
    return (th - ref) * DEG


def nt(s) -> int:
    n = 0
    while f"plant.theta[{n + 1}]" in s:
        n += 1
    return n


def nb(s) -> int:
    n = 0
    while f"plant.beta[{n + 1}]" in s:
        n += 1
    return n


def beta(s) -> np.ndarray:
    return s.matrix([f"plant.beta[{i + 1}]" for i in range(nb(s))])


def volt(s) -> np.ndarray:
    return s.matrix([f"controller.voltage[{j + 1}]" for j in range(nt(s))])


def est(s) -> np.ndarray:
    return s.matrix([f"controller.payload_estimate[{k}]" for k in range(1, 11)])


def rms(x, axis=0):
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=axis))


def win(s, t0=None, t1=None):
    t = s.times
    m = np.ones_like(t, bool)
    if t0 is not None:
        m &= t >= t0
    if t1 is not None:
        m &= t <= t1
    return m


def at(s, t_query: float) -> int:
    return int(np.argmin(np.abs(s.times - t_query)))


def f(x, d=3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, (list, tuple, np.ndarray)):
        return "[" + ", ".join(f(v, d) for v in x) + "]"
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{d}g}"


def cannot(reason: str) -> Callable[[Context], Verdict]:
    return lambda ctx: Verdict("—", "cannot be evaluated", reason)


def agree(cond: bool, measured: str, why_ok: str = "", why_bad: str = "") -> Verdict:
    return Verdict(measured, "agrees" if cond else "differs", why_ok if cond else why_bad)


def safe(fn: Callable[[Context], Verdict]) -> Callable[[Context], Verdict]:
    def wrapped(ctx: Context) -> Verdict:
        try:
            return fn(ctx)
        except CannotEvaluate as exc:
            return Verdict("—", "cannot be evaluated", str(exc))
        except Exception as exc:  # an evaluator bug must show as a row, not lose the report
            return Verdict("—", "cannot be evaluated", f"evaluator failed: {type(exc).__name__}: {exc}")
    return wrapped


# ------------------------------------------------------------------------------------------ test nodes
def tests(*nodes: str) -> Callable[[Context], Verdict]:
    def ev(ctx: Context) -> Verdict:
        if ctx.tests is None:
            return Verdict("—", "cannot be evaluated",
                           "measured by the unit test(s) " + ", ".join(nodes) +
                           "; not re-run in the quick form (run `flexarm reproduce` for the full form)")
        parts, bad = [], []
        for n in nodes:
            outcome, secs, msg = ctx.tests.get(n, ("not collected", 0.0, ""))
            parts.append(f"`{n.split('::')[-1]}` {outcome}")
            if not passed(outcome):
                bad.append(f"{n}: {outcome} {msg[:200]}")
        return agree(not bad, "; ".join(parts), "the test asserts the claim to its stated tolerance",
                      "; ".join(bad))
    ev.nodes = nodes  # type: ignore[attr-defined]
    return ev


def run_test_nodes(nodes: list[str], timeout: float = 900.0) -> dict[str, tuple[str, float, str]]:
    """Run the given pytest node ids (prefix match on parametrized ones) in one process; node -> outcome."""
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "junit.xml"
        cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={xml}", *nodes]
        try:
            subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=timeout)
        except subprocess.TimeoutExpired:
            return {n: ("timed out", timeout, "") for n in nodes}
        if not xml.exists():
            return {n: ("not run", 0.0, "pytest wrote no report") for n in nodes}
        root = ET.parse(xml).getroot()
        cases = []
        for tc in root.iter("testcase"):
            path = tc.get("classname", "").replace(".", "/") + ".py::" + tc.get("name", "")
            outcome = "passed"
            msg = ""
            for child in tc:
                if child.tag in ("failure", "error"):
                    outcome, msg = "failed", child.get("message", "")
                elif child.tag == "skipped":
                    outcome, msg = "skipped", child.get("message", "")
            cases.append((path, outcome, float(tc.get("time", 0.0)), msg))
    out = {}
    for n in nodes:
        hits = [c for c in cases if c[0] == n or c[0].startswith(n + "[")]
        if not hits:
            out[n] = ("not collected", 0.0, "")
            continue
        worst = "passed"
        msg = ""
        for _, o, _, m in hits:
            if o == "failed":
                worst, msg = "failed", m
            elif o == "skipped" and worst == "passed":
                worst, msg = "skipped", m
        label = worst if len(hits) == 1 else f"{worst} ({len(hits)} cases)"
        out[n] = (label if worst != "passed" else ("passed" if len(hits) == 1 else f"passed ({len(hits)} cases)"),
                  sum(h[2] for h in hits), msg)
    return out


def passed(outcome: str) -> bool:
    return outcome.startswith("passed")
