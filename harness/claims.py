"""Registry of every checkable claim of the four reference notes, each with an evaluator that measures it.

Ids: ``M-C<n>`` (models-ch2-4.md §4), ``C5-C<n>`` / ``C5-S<n>`` (controllers-ch5.md §13), ``A6-<n>``
(adaptive-ch6.md §8), ``CED-...`` (ced-modal-2link.md §4-7). Each claim has the source statement (with its
line reference in the report or paper) and, where the source gives one, its value; the evaluator computes
our value from plant/ and controllers/ (design claims) or from the scenario runs (simulation claims) and
returns a :class:`Verdict`. The measured column is always computed: an evaluator never returns the source's
number. A claim that cannot be evaluated says why (``verdict = "cannot be evaluated"``).

Structural claims that an existing unit test measures (to a stated tolerance) are evaluated by running that
test node (:func:`run_test_nodes`, one pytest process for all of them); the quick form skips them with that
reason.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = ["Claim", "Verdict", "Runs", "CLAIMS", "claims_by_id", "evaluate_all", "run_test_nodes", "REPO"]

REPO = Path(__file__).resolve().parents[1]
DEG = 180.0 / math.pi


@dataclass
class Verdict:
    measured: str
    verdict: str  # "agrees" | "differs" | "cannot be evaluated"
    why: str = ""


@dataclass
class Claim:
    id: str
    note: str
    lines: str
    statement: str
    source_value: str
    evaluate: Callable[["Context"], Verdict]
    kind: str = "design"  # design | test | sim
    scenarios: tuple[str, ...] = ()
    section: str = ""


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
        if base is None or not (base / "summary.json").exists():
            raise CannotEvaluate(f"scenario {name} was not run in this form of reproduce")
        return base / variant if variant else base

    def summary(self, name: str, variant: str | None = None) -> dict:
        from .results import read_summary

        return read_summary(self.folder(name, variant) / "summary.json")

    def series(self, name: str, variant: str | None = None):
        key = (name, variant)
        if key not in self._series:
            from .results import read_results

            f = self.folder(name, variant) / "results.csv"
            if not f.exists():
                raise CannotEvaluate(f"{name}: no results.csv")
            self._series[key] = read_results(f)
        return self._series[key]

    def ok(self, name: str, variant: str | None = None) -> tuple[bool, str]:
        s = self.summary(name, variant)
        return s.get("status") == "ok", f"{s.get('status')} (t_end {s.get('t_end'):.3g} s)"


@dataclass
class Context:
    runs: Runs
    tests: dict[str, tuple[str, float, str]] | None = None  # node -> (outcome, seconds, message)
    quick: bool = False


# -------------------------------------------------------------------------------------------- helpers
def _err(s, nt: int) -> np.ndarray:
    """Tracking error theta - theta_ref (deg), shape (n, nt)."""
    th = s.matrix([f"plant.theta[{j + 1}]" for j in range(nt)])
    ref = s.matrix([f"trajectory.theta_ref[{j + 1}]" for j in range(nt)])
    return (th - ref) * DEG


def _nt(s) -> int:
    n = 0
    while f"plant.theta[{n + 1}]" in s:
        n += 1
    return n


def _nb(s) -> int:
    n = 0
    while f"plant.beta[{n + 1}]" in s:
        n += 1
    return n


def _beta(s) -> np.ndarray:
    return s.matrix([f"plant.beta[{i + 1}]" for i in range(_nb(s))])


def _volt(s) -> np.ndarray:
    return s.matrix([f"controller.voltage[{j + 1}]" for j in range(_nt(s))])


def _est(s) -> np.ndarray:
    return s.matrix([f"controller.payload_estimate[{k}]" for k in range(1, 11)])


def _rms(x, axis=0):
    return np.sqrt(np.mean(np.asarray(x) ** 2, axis=axis))


def _win(s, t0=None, t1=None):
    t = s.times
    m = np.ones_like(t, bool)
    if t0 is not None:
        m &= t >= t0
    if t1 is not None:
        m &= t <= t1
    return m


def _at(s, t_query: float) -> int:
    return int(np.argmin(np.abs(s.times - t_query)))


def _f(x, d=3) -> str:
    if x is None:
        return "n/a"
    if isinstance(x, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_f(v, d) for v in x) + "]"
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.{d}g}"


def _cannot(reason: str) -> Callable[[Context], Verdict]:
    return lambda ctx: Verdict("—", "cannot be evaluated", reason)


def _agree(cond: bool, measured: str, why_ok: str = "", why_bad: str = "") -> Verdict:
    return Verdict(measured, "agrees" if cond else "differs", why_ok if cond else why_bad)


def _safe(fn: Callable[[Context], Verdict]) -> Callable[[Context], Verdict]:
    def wrapped(ctx: Context) -> Verdict:
        try:
            return fn(ctx)
        except CannotEvaluate as exc:
            return Verdict("—", "cannot be evaluated", str(exc))
        except Exception as exc:  # an evaluator bug must show as a row, not lose the report
            return Verdict("—", "cannot be evaluated", f"evaluator failed: {type(exc).__name__}: {exc}")
    return wrapped


# ------------------------------------------------------------------------------------------ test nodes
def _tests(*nodes: str) -> Callable[[Context], Verdict]:
    def ev(ctx: Context) -> Verdict:
        if ctx.tests is None:
            return Verdict("—", "cannot be evaluated",
                           "measured by the unit test(s) " + ", ".join(nodes) +
                           "; not re-run in the quick form (run `flexarm reproduce` for the full form)")
        parts, bad = [], []
        for n in nodes:
            outcome, secs, msg = ctx.tests.get(n, ("not collected", 0.0, ""))
            parts.append(f"`{n.split('::')[-1]}` {outcome}")
            if not _passed(outcome):
                bad.append(f"{n}: {outcome} {msg[:200]}")
        return _agree(not bad, "; ".join(parts), "the test asserts the claim to its stated tolerance",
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


def _passed(outcome: str) -> bool:
    return outcome.startswith("passed")


# ---------------------------------------------------------------------------------------- design claims
def _m_c1(ctx):
    from plant.description import rot_x, rot_y, rot_z

    rng = np.random.default_rng(0)
    worst = 0.0
    for a in rng.uniform(-math.pi, math.pi, 20):
        for R in (rot_x(a), rot_y(a), rot_z(a)):
            worst = max(worst, float(np.max(np.abs(R.T @ R - np.eye(3)))))
    ok_sign = abs(rot_z(0.3)[1, 0] - math.sin(0.3)) < 1e-15
    return _agree(worst < 1e-14 and ok_sign, f"max |T'T - I| = {worst:.1e} over 60 rotations; Rot(Z) column 1 = "
                  f"[c, s, 0]: {ok_sign}")


def _m_c24(ctx):
    from .tables import y2_y3_inaccessible

    n2, n3 = y2_y3_inaccessible()
    return _agree(n2 == 0 and n3 == 0, f"grid points where inaccessible: y2 {n2}, y3 {n3} (of 49, all 8 springs)")


def _m_c25(ctx):
    from .tables import table_4_1

    rows = table_4_1()
    bad = [f"({r['mode']} of {r['subset']})" for r in rows if not r["agrees"]]
    expected_bad = {"(z2 of x2z2)", "(x3 of x3)", "(x3 of x3z3)"}
    return Verdict(f"{len(rows) - len(bad)} of {len(rows)} printed rows equal the scanned sets; differ: "
                   f"{', '.join(bad) or 'none'}",
                   "agrees" if set(bad) <= expected_bad else "differs",
                   "the differing rows are exactly the ones the reference marks [X] ((d) row 2, (e) rows 1-2): "
                   "see the Table 4.1 section" if set(bad) <= expected_bad else "rows beyond the known [X] ones differ")


def _c5_gains(poles_list):
    def ev(ctx):
        from .tables import ch5_tables

        g = ch5_tables()["gains"]
        parts, ok = [], True
        for p in poles_list:
            comp = tuple(float(x) for x in g[p]["computed"])
            parts.append(f"{p} -> {tuple(round(x, 9) for x in comp)}")
            ok &= np.allclose(comp, g[p]["printed"], atol=1e-9)
        return _agree(ok, "; ".join(parts))
    return ev


def _c5_p(case, label):
    def ev(ctx):
        from .tables import ch5_tables

        rows = ch5_tables()["P"][case]["rows"]
        bad = [r for r in rows if not r["within_last_digit"]]
        meas = f"{len(rows) - len(bad)} of {len(rows)} printed values within one unit of the last digit"
        if bad:
            meas += "; off: " + ", ".join(f"{r['block']} {r['part']} printed {r['printed']} computed "
                                          f"{r['computed']:.5g}" for r in bad)
        if case == "case1":
            known = all(r["block"] == "P6" and r["part"] == "vibratory" for r in bad)
            return Verdict(meas, "agrees" if known else "differs",
                           "only the vibratory P6 differs, as the reference derives (printed 299 vs 228.96)" if known
                           else "P blocks other than the known misprint differ")
        return _agree(not bad, meas, "", "printed values differ from eq 5.43")
    return ev


def _c5_c5(ctx):
    from .tables import ch5_tables

    P = ch5_tables()["P"]
    r2 = {(r["block"], r["part"]): r["computed"] for r in P["case2"]["rows"]}
    r3 = {(r["block"], r["part"]): r["computed"] for r in P["case3b"]["rows"]}
    ratios = [r3[(b, "vibratory")] / r2[(b, "vibratory")] for b in ("P1", "P2", "P3", "P4", "P5", "P6")]
    nom = max(abs(r3[(b, "nominal")] / r2[(b, "nominal")] - 1) for b in ("P1", "P2", "P3", "P4", "P5", "P6"))
    return _agree(np.allclose(ratios, 100, rtol=1e-9) and nom < 1e-12,
                  f"vibratory P ratio case3b/case2: {_f(ratios, 6)}; nominal unchanged to {nom:.1e}")


def _c5_c6(ctx):
    from .tables import ch5_tables

    g = ch5_tables()
    m = [g["gains"][p]["KpKv_minus_KI"] for p in ((-3, -6, -7), (-3, -4, -5), (-1, -2, -3))]
    eig = [g["P"][c]["min_eig"] for c in ("case1", "case2", "case3b")]
    return _agree(np.allclose(m, (1170, 504, 60)) and min(eig) > 0,
                  f"Kp Kv - KI = {_f(m, 6)}; smallest eigenvalue of P per case {_f(eig, 3)}")


def _a6_4(ctx):
    return _c5_gains([(-3, -4), (-1, -2)])(ctx)


def _ced_t3(ctx):
    from .tables import ced_tables

    c = ced_tables()
    r0, r1 = c[("table3", 0.0)], c[("table3", 0.1)]
    worst = max(r0["rel_Kv"], r1["rel_Kv"], r0["rel_Kp"], r1["rel_Kp"])
    return _agree(worst < 0.005, f"max relative deviation over Kp and Kv, theta_2e = 0 and 0.1: {100 * worst:.4f} %")


def _ced_t4(ctx):
    from .tables import ced_tables

    r = ced_tables()["table4"]
    return _agree(max(r["rel_Kp"], r["rel_Kv_row1"]) < 0.005,
                  f"Kp max rel. dev. {100 * r['rel_Kp']:.4f} %, Kv row 1 {100 * r['rel_Kv_row1']:.4f} %; "
                  f"recomputed Kv row 2 = {_f(r['Kv'][1], 6)} (printed row garbled)")


# -------------------------------------------------------------------------------------- simulation claims
def _status_line(runs: Runs, name: str, variant=None) -> str:
    s = runs.summary(name, variant)
    return f"{name}{'/' + variant if variant else ''}: {s.get('status')} at t = {_f(s.get('t_end'))} s"


def _require_ok(runs: Runs, *names) -> None:
    for n in names:
        s = runs.summary(n)
        if s.get("status") != "ok":
            raise _Diverged(f"{n} ended {s.get('status')} at t = {_f(s.get('t_end'))} s: {str(s.get('message'))[:160]}")


class _Diverged(Exception):
    pass


def _continuous_note(runs: Runs, names) -> str:
    """What the continuous-control reference of the same scenario did (harness.reproduce.continuous_check),
    for the runs that have one: tells a divergence of the sampled loop from one of the model."""
    notes = []
    for n in names:
        try:
            c = runs.summary(f"{n}-continuous-reference")
        except CannotEvaluate:
            continue
        what = "ran to the end" if c["status"] == "ok" else f"stopped at {_f(c['t_end'])} s ({c['status']})"
        notes.append(f"the continuous-control reference of {n} (controller at every stage of SDIRK2, "
                     f"{_f(c['h'] * 1e3)} ms) {what}, max |beta| {_f(max(c['max_deflection']))}")
    if not notes:
        return ""
    return "; " + "; ".join(notes) + (" (continuous control reaches the same deflections: the growth is the "
                                       "model's, not the 20 us sampling's)" if all("stopped" in x for x in notes) else "")


def _sim(fn, *names, early: bool = False):
    """A simulation claim on the runs ``names``. When a run did not end ok, the claim is still measured on the
    recorded part, and the verdict is "differs" unless ``early`` (the claim is about the start of the run)."""
    def ev(ctx: Context) -> Verdict:
        try:
            _require_ok(ctx.runs, *names)
        except _Diverged as exc:
            try:
                part = fn(ctx.runs)
                inner = f"on the recorded part: {part.measured} ({part.verdict})"
            except Exception as e2:  # the measure itself may need the whole run
                part, inner = None, f"not measurable on the recorded part ({type(e2).__name__})"
            if early and part is not None:
                return Verdict(f"{inner}; note: {exc}", part.verdict, "the claim concerns the start of the run")
            why = "our run did not complete (a divergence bound was exceeded)"
            why += _continuous_note(ctx.runs, names)
            if any(n.startswith("t3776") for n in names):
                why += ("; the modified law's u3 = -(mu/eta'eta) eta drives eta to zero in finite time "
                        "(docs/controllers.md): the runs use the damped u3 (delta = 1e5, a conditioning reading), "
                        "which is then close to zero and leaves the beta coupling gamma uncompensated; eq 5.60 "
                        "itself (delta = 0) diverges too, at a time set by round-off")
            return Verdict(f"{exc}; {inner}", "differs", why)
        return fn(ctx.runs)
    return ev


def _conv(name):
    def ev(runs):
        s = runs.series(name)
        e = _err(s, _nt(s))
        r = np.abs(e[-1]) / np.maximum(np.abs(e[0]), 1e-9)
        return _agree(bool(np.max(np.abs(e[-1])) < 0.05 * max(np.max(np.abs(e[0])), 1e-3) or np.max(np.abs(e[-1])) < 0.05),
                      f"|e(t_end)| = {_f(np.abs(e[-1]))} deg vs |e(0)| = {_f(np.abs(e[0]))} deg",
                      "final errors below 5 % of the initial ones", "errors not converged by the end of the run")
    return ev


def _s3(runs):
    s = runs.series("t3776-case1")
    b = _beta(s)
    late = _win(s, s.times[-1] - 2.0)
    mean, std = np.mean(b[late], 0), np.std(b[late], 0)
    ok = bool(np.all(std <= 0.2 * np.maximum(np.abs(mean), 1e-12) + 1e-7))
    return _agree(ok, f"last 2 s: mean beta (rad) {_f(mean)}; std {_f(std, 2)}",
                  "deflections settle to static values with small residual oscillation",
                  "residual oscillation not small against the static value")


def _s4(runs):
    s = runs.series("t3776-case1")
    v = _volt(s)
    early = _win(s, None, 0.1)
    late = _win(s, 0.5)
    pk = np.max(np.abs(v[early]), 0)
    rest = np.max(np.abs(v[late]), 0)
    j = int(np.argmax(pk / np.maximum(rest, 1e-9)))
    return _agree(j == 1 and pk[1] > 2 * rest[1],
                  f"peak |V| for t < 0.1 s: {_f(pk)} V; after 0.5 s: {_f(rest)} V; largest spike ratio on actuator {j + 1}")


def _ripple(name):
    def ev(runs):
        s = runs.series(name)
        v = _volt(s)
        late = _win(s, s.times[-1] - 2.0)
        dt = float(np.mean(np.diff(s.times)))
        k = max(int(round(0.1 / dt)), 1)
        vv = v[late]
        smooth = np.array([np.convolve(vv[:, j], np.ones(k) / k, mode="same") for j in range(vv.shape[1])]).T
        rip = np.std((vv - smooth)[k:-k], 0) if len(vv) > 3 * k else np.std(vv, 0)
        peak = np.max(np.abs(v), 0)
        rel = rip / np.maximum(peak, 1e-9)
        return _agree(bool(np.max(rel) < 0.05) and bool(np.max(rip) > 0),
                      f"ripple (std of V minus its 0.1 s moving mean, last 2 s) {_f(rip, 2)} V = {_f(100 * rel, 2)} % of peak |V|",
                      "small, nonzero high-frequency ripple at steady state", "ripple absent or not small")
    return ev


def _s6(runs):
    a, b = runs.series("t3776-case1"), runs.series("t3776-case1-clip50")
    n = min(len(a), len(b))
    d = np.max(np.abs(_err(a, 6)[:n] - _err(b, 6)[:n]))
    ra, rb = _rms(_err(a, 6)), _rms(_err(b, 6))
    return _agree(d < 1.0, f"max |theta_clip - theta_unclipped| = {_f(d)} deg; RMS error ratio clip/unclipped "
                  f"{_f(rb / np.maximum(ra, 1e-12))}", "almost identical (< 1 deg everywhere)", "the clipped run differs")


def _s8(runs):
    s = runs.series("t3776-case2")
    b = _beta(s)[:, 3:]
    t_end = s.times[-1]
    first, last = _win(s, 0.0, 2.0), _win(s, t_end - 2.0)
    a1 = np.std(b[first], 0)
    a2 = np.std(b[last], 0)
    return _agree(bool(np.all(a2 < 0.2 * np.maximum(a1, 1e-12))),
                  f"link deflections beta4-7: oscillation std first 2 s {_f(a1, 2)} m, last 2 s {_f(a2, 2)} m",
                  "decaying to negligible residual oscillation", "residual oscillation not negligible")


def _s9(runs):
    s = runs.series("t3776-case2")
    b = _beta(s)
    mean = np.abs(np.mean(b[_win(s, s.times[-1] - 1.0)], 0))
    mx = np.max(np.abs(b), 0)
    rel = mean / np.maximum(mx, 1e-15)
    nonzero = [1, 2, 3, 5]  # joint 2, joint 3, beta4, beta6 (0-based indices of beta)
    zero = [0, 4, 6]
    ok = all(rel[i] > 0.2 for i in nonzero) and all(rel[i] < 0.2 or mean[i] < 1e-2 * np.max(mean) for i in zero)
    return _agree(ok, f"|mean beta| last 1 s: {_f(mean, 2)}; as fraction of peak |beta|: {_f(rel, 2)}",
                  "nonzero static offset in joints 2, 3, beta4, beta6; about zero in joint 1, beta5, beta7",
                  "the pattern of static offsets differs")


def _payload_ratio(joints, expect_degraded):
    def ev(runs):
        a, b = runs.series("t3776-case2"), runs.series("t3776-case2-227kg")
        ra, rb = _rms(_err(a, 6)), _rms(_err(b, 6))
        r = rb / np.maximum(ra, 1e-12)
        sel = r[list(joints)]
        ok = bool(np.all(sel > 1.5)) if expect_degraded else bool(np.all(sel < 1.5))
        return _agree(ok, f"RMS tracking error ratio 227 kg / 91 kg per joint: {_f(r)} (joints "
                      f"{[j + 1 for j in joints]}: {_f(sel)})",
                      "", "threshold used: ratio > 1.5 means visibly degraded, < 1.5 barely affected")
    return ev


def _s12(runs):
    s = runs.series("t3776-case3")
    e = _err(s, 6)
    return _agree(bool(np.max(np.abs(e[-1])) < 0.5), f"final |e| {_f(np.abs(e[-1]))} deg; RMS {_f(_rms(e))} deg",
                  "satisfactory: final errors below 0.5 deg", "final errors above 0.5 deg")


def _improper_ratio(runs, suffix: str = "") -> float:
    a, b = runs.series("t3776-case3" + suffix), runs.series("t3776-case3-improper-p" + suffix)
    return float(np.sqrt(np.mean(_rms(_err(b, 6)) ** 2)) / max(np.sqrt(np.mean(_rms(_err(a, 6)) ** 2)), 1e-12))


def _s13(runs):
    r = _improper_ratio(runs)
    measured, why_bad = f"RMS tracking error ratio improper P / proper P: {_f(r, 6)}", "not drastically worse (threshold 2x)"
    try:  # the same pair under eq 5.60 (harness.reproduce runs it in the full form)
        r0 = _improper_ratio(runs, "-eq5.60")
        measured += f"; with eq 5.60 (delta = 0): {_f(r0)}"
        why_bad += ("; P acts only through u3, and the damped u3 (delta = 1e5) is close to zero once eta has "
                    "collapsed, so the two P give the same response" + ("" if r0 > 2.0 else
                                                                          "; with eq 5.60 not either"))
    except (CannotEvaluate, _Diverged):
        pass
    return _agree(r > 2.0, measured, "stable and drastically worse (> 2x)", why_bad)


def _s14(runs):
    from .tables import ch5_tables

    P = ch5_tables()["P"]
    def ratio(case, blk):
        rows = {(r["block"], r["part"]): r["computed"] for r in P[case]["rows"]}
        return abs(rows[(blk, "nominal")] / rows[(blk, "vibratory")])
    r2 = [ratio("case2", b) for b in ("P2", "P4", "P5")]
    r3 = [ratio("case3b", b) for b in ("P2", "P4", "P5")]
    v = _s13(runs)
    return Verdict(f"nominal/vibratory ratio of P2, P4, P5: Case 2 {_f(r2)}, Case 3b {_f(r3)}; {v.measured}",
                   v.verdict, "the larger ratio (Case 2 P) gives the better response" if v.verdict == "agrees"
                   else v.why)


def _s15(runs):
    ok, line = runs.ok("t3776-case2-227kg")
    v = _payload_ratio((0, 1, 2), True)(runs)
    return Verdict(f"227 kg run {line}; {v.measured}", "agrees" if ok and v.verdict == "agrees" else "differs",
                   v.why)


def _s10(runs):
    ok, line = runs.ok("t3776-case2-227kg")
    v = _payload_ratio((0, 1, 2), True)(runs)
    return Verdict(f"{line}; {v.measured}", "agrees" if ok and v.verdict == "agrees" else "differs", v.why)


# ---- Ch. 6
_TRUE = np.array([90.0, 9.0, 9.0, 9.0, 10.0, 5.0, 5.0, 10.0, 5.0, 10.0])


def _est_err(runs, name):
    s = runs.series(name)
    true = np.asarray(runs.summary(name).get("true_payload") or _TRUE, float)
    return s, _est(s) - true, true


def _a6_5(runs):
    s = runs.summary("ch6-3link-adaptive")
    tr = s.get("final_trace_R")
    series = runs.series("ch6-3link-adaptive")
    trc = series["controller.trace_R"]
    half = trc[_at(series, series.times[-1] / 2)]
    dev = (tr - 706.7) / 706.7
    return _agree(abs(dev) < 0.05, f"trace R at t_end = {_f(tr, 5)} (at t_end/2: {_f(half, 5)}); {100 * dev:+.1f} % "
                  "from the source", "plateau within 5 %",
                  "the plateau level depends on the excitation, i.e. on the reconstructed 3-link geometry and "
                  "trajectory (adaptive-ch6.md §4.2: Tables 6.2-6.5 are lost) and R(0) = 1e3 I")


def _a6_6(runs):
    s, err, true = _est_err(runs, "ch6-3link-adaptive")
    rel = np.abs(err[-1]) / np.abs(true)
    ok = bool(np.all(rel[:4] < 0.1) and np.any(rel[4:] > 0.1))
    return _agree(ok, f"final |error|/true: m, m r: {_f(rel[:4], 2)}; inertias: {_f(rel[4:], 2)}",
                  "", "threshold: 10 % of the true value")


def _a6_7(runs):
    s = runs.series("ch6-3link-adaptive")
    b = _beta(s)
    mean = np.mean(b[_win(s, s.times[-1] - 1.0)], 0) * 1000
    ok = abs(mean[0]) > 0.1 and abs(mean[1]) > 0.1 and abs(mean[2]) < 0.1 * max(abs(mean[0]), abs(mean[1]))
    return _agree(bool(ok), f"mean beta over the last 1 s: {_f(mean)} mm", "",
                  "expected beta1, beta2 nonzero (~1-2 mm) and beta3 near zero")


def _a6_8(runs):
    parts, ok = [], True
    for n in ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"):
        s, err, true = _est_err(runs, n)
        i = _at(s, 1.67)
        r = np.linalg.norm(err[i]) / max(np.linalg.norm(err[0]), 1e-12)
        rel = np.max(np.abs(err[i]) / np.abs(true))
        parts.append(f"{n.split('-')[-1]}: |a~(1.67)|/|a~(0)| = {_f(r, 3)}, max per-parameter error {100 * rel:.2g} %")
        ok &= rel < 0.05
    return _agree(bool(ok), "; ".join(parts), "all ten estimates within 5 % of the truth at 1.67 s",
                  "threshold 5 % per parameter at 1.67 s")


def _a6_9(runs):
    vals, ok = [], True
    for n, lim, late in (("ch6-6link-adaptive-zero", 32, 4), ("ch6-6link-adaptive-over", 220, 16)):
        s = runs.series(n)
        tr = s["controller.trace_R"]
        a, b = tr[_at(s, 1.67)], tr[-1]
        vals.append(f"{n.split('-')[-1]}: trace R(1.67 s) = {_f(a, 4)} (source < {lim}), at t_end = {_f(b, 3)} "
                    f"(source ~{late}), still falling: {bool(tr[-1] < tr[_at(s, s.times[-1] - 1.0)])}")
        ok &= a < lim
    return _agree(bool(ok), "; ".join(vals), "",
                  "R(0) = 1e3 I and rho read from L4265-L4270; trace R falls with the excitation, i.e. with "
                  "the trajectory (Table 6.10) and the plant's link springs")


def _t_conv(s, err, true, idx, tol=0.05):
    rel = np.abs(err[:, idx]) / np.abs(true[idx])
    bad = np.where(np.any(rel > tol, axis=1))[0]
    return float(s.times[bad[-1] + 1]) if len(bad) and bad[-1] + 1 < len(s.times) else (
        float("inf") if len(bad) else float(s.times[0]))


def _a6_10(runs):
    parts, ok = [], True
    for n in ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"):
        s, err, true = _est_err(runs, n)
        t1 = _t_conv(s, err, true, slice(0, 4))
        t2 = _t_conv(s, err, true, slice(4, 10))
        parts.append(f"{n.split('-')[-1]}: mass/CoM within 5 % from {_f(t1)} s, inertias from {_f(t2)} s")
        ok &= t1 < t2
    return _agree(bool(ok), "; ".join(parts))


def _a6_11(runs, pair=("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over")):
    a, b = runs.series(pair[0]), runs.series(pair[1])
    n = min(len(a), len(b))
    ea, eb = _err(a, 6)[:n], _err(b, 6)[:n]
    d13 = np.max(np.abs(ea[:, :3] - eb[:, :3]))
    w = _win(a, None, 2.0)[:n]
    wa, wb = np.max(np.abs(ea[w, 3:])), np.max(np.abs(eb[w, 3:]))
    va, vb = _volt(a)[:n], _volt(b)[:n]
    dv = [float(np.max(np.abs(va[:, j] - vb[:, j])) / max(np.max(np.abs(va[:, j])), 1e-9)) for j in range(6)]
    ok = d13 < 0.2 * max(np.max(np.abs(ea[:, :3])), 1e-9) and wa > wb and max(dv[3], dv[5]) > max(dv[:3])
    return _agree(bool(ok), f"max |e_zero - e_over| joints 1-3 = {_f(d13)} deg; wrist peak |e| t < 2 s: zero "
                  f"{_f(wa)} deg vs over {_f(wb)} deg; relative voltage difference per joint {_f(dv, 2)}")


def _a6_12(runs):
    a = runs.summary("ch6-6link-adaptive-zero").get("final_trace_R")
    b = runs.summary("ch6-6link-adaptive-over").get("final_trace_R")
    return _agree(a < b, f"final trace R: zero {_f(a, 4)}, over {_f(b, 4)}")


def _a6_13(runs):
    a, b = runs.series("ch6-6link-adaptive-zero"), runs.series("ch6-6link-adaptive-over")
    n = min(len(a), len(b))
    ba, bb = _beta(a)[:n], _beta(b)[:n]
    mean = np.mean(ba[_win(a, a.times[-1] - 1.0)[:n]], 0) * 1000
    diff = np.max(np.abs(ba - bb), 0) / np.maximum(np.max(np.abs(ba), 0), 1e-12)
    ok = abs(mean[0]) > 0.1 and abs(mean[1]) > 0.1 and np.all(diff[:2] < 0.3)
    return _agree(bool(ok), f"static beta (last 1 s) {_f(mean)} mm; max |beta_zero - beta_over| / max |beta| {_f(diff, 2)}")


def _a6_14(runs):
    parts, ok = [], True
    for c, h in (("ch6-6link-adaptive-zero", "ch6-6link-100hz-zero"), ("ch6-6link-adaptive-over", "ch6-6link-100hz-over")):
        rc = _rms(_err(runs.series(c), 6))
        rh = _rms(_err(runs.series(h), 6))
        r = np.sqrt(np.mean(rh ** 2)) / max(np.sqrt(np.mean(rc ** 2)), 1e-12)
        parts.append(f"{c.split('-')[-1]}: RMS error 100 Hz / continuous = {_f(r)}")
        ok &= 0.5 < r < 2.0
    return _agree(bool(ok), "; ".join(parts), "similar (ratio within 0.5-2)", "ratio outside 0.5-2")


def _stop(name, t_src, tr_src, extra=None):
    def ev(runs):
        s = runs.summary(name)
        t, tr = s.get("estimation_stop_time_s"), s.get("trace_R_at_stop")
        if t is None:
            return Verdict(f"estimation never stopped (final trace R {_f(s.get('final_trace_R'), 4)})", "differs",
                           "the termination rule (drop < 0.5 per 10 ms update) never fired")
        meas = f"stops at {t:.3f} s (source {t_src}: {t - t_src:+.2f} s), trace R = {_f(tr, 4)} (source {tr_src}: " \
               f"{100 * (tr - tr_src) / tr_src:+.0f} %)"
        if extra:
            meas += "; " + extra(runs, t)
        ok = abs(t - t_src) <= 0.1 * t_src and abs(tr - tr_src) <= 0.1 * tr_src
        return _agree(ok, meas, "within 10 %",
                      "the stop time is where trace R's drop per update falls below 0.5, i.e. where the "
                      "excitation weakens: it moves with the trajectory timing (Table 6.10 reading), the "
                      "regressor's update instants (mode A parameter hold, measurement at the update) and R(0)")
    return ev


def _inertia_at_stop(runs, t):
    s, err, true = _est_err(runs, "ch6-6link-100hz-over")
    i = _at(s, t)
    rel = np.abs(err[i, 4:]) / np.abs(true[4:])
    return f"inertia errors at the stop {_f(100 * rel, 2)} % (not converged: {bool(np.max(rel) > 0.05)})"


def _a6_17(runs):
    z, o = runs.summary("ch6-6link-100hz-zero"), runs.summary("ch6-6link-100hz-over")
    a, b = runs.series("ch6-6link-100hz-zero"), runs.series("ch6-6link-100hz-over")
    n = min(len(a), len(b))
    w = _win(a, None, 2.0)[:n]
    wa, wb = np.max(np.abs(_err(a, 6)[:n][w, 3:])), np.max(np.abs(_err(b, 6)[:n][w, 3:]))
    ta = z.get("trace_R_at_stop") or z.get("final_trace_R")
    tb = o.get("trace_R_at_stop") or o.get("final_trace_R")
    return _agree(bool(wa > wb and ta < tb), f"wrist peak |e| t < 2 s: zero {_f(wa)} vs over {_f(wb)} deg; trace R at "
                  f"stop: zero {_f(ta, 4)} vs over {_f(tb, 4)}")


def _a6_18(runs):
    ad, na = runs.series("ch6-6link-100hz-over"), runs.series("ch6-6link-nonadaptive-100hz")
    ea, en = _err(ad, 6), _err(na, 6)
    wa, wn = np.max(np.abs(ea[:, 3:])), np.max(np.abs(en[:, 3:]))
    la, ln = _win(ad, ad.times[-1] - 3.0), _win(na, na.times[-1] - 3.0)
    b3a, b3n = np.std(_beta(ad)[la, 2]), np.std(_beta(na)[ln, 2])
    va, vn = np.max(np.abs(_volt(ad)[:, 3:])), np.max(np.abs(_volt(na)[:, 3:]))
    ok = wn > 1.2 * wa and b3n > 1.2 * b3a and vn > 1.2 * va
    return _agree(bool(ok), f"non-adaptive / adaptive: wrist peak |e| {_f(wn)} / {_f(wa)} deg; beta3 std last 3 s "
                  f"{_f(b3n, 2)} / {_f(b3a, 2)} m; wrist peak |V| {_f(vn)} / {_f(va)} V",
                  "clearly worse on all three (> 1.2x)", "threshold 1.2x on each")


# ---- CED paper
def _ced_fig3(runs):
    a = runs.summary("twolink-rigid-ced").get("max_tip_line_deviation_m")
    b = runs.summary("twolink-rigid-ctc").get("max_tip_line_deviation_m")
    return _agree(bool(a < 0.01 and b < 0.01), f"max tip distance from the line: CED {_f(a)} m, CTC {_f(b)} m",
                  "both within 1 cm of the line", "threshold 1 cm")


def _ced_fig4(runs):
    a = np.asarray(runs.summary("twolink-rigid-ced").get("max_torque"), float)
    b = np.asarray(runs.summary("twolink-rigid-ctc").get("max_torque"), float)
    r = a / b
    return _agree(bool(0.8 < r[0] < 1.25 and r[1] < 1.0), f"peak |torque| CED/CTC: joint 1 {_f(r[0])}, joint 2 {_f(r[1])} "
                  f"(CED {_f(a)}, CTC {_f(b)} N m)")


def _ced_fig5(runs):
    parts, ok = [], True
    for sc in ("twolink-rigid-step-pd", "twolink-rigid-step-pid"):
        fin = {}
        pk = {}
        for v in ("ced", "ctc"):
            s = runs.series(sc, v)
            e = _err(s, 2)
            fin[v] = np.abs(e[-1])
            pk[v] = np.max(np.abs(e), 0)
        parts.append(f"{sc.split('-')[-1].upper()}: final |e| CED {_f(fin['ced'])}, CTC {_f(fin['ctc'])} deg; "
                     f"peak |e| CED {_f(pk['ced'])}, CTC {_f(pk['ctc'])} deg")
        if sc.endswith("pd"):
            ok &= bool(np.all(fin["ctc"] < fin["ced"]))
        else:
            ok &= bool(np.all(fin["ced"] < 0.05 * pk["ced"] + 1e-3) and np.all(pk["ced"] > pk["ctc"]))
    return _agree(ok, "; ".join(parts))


def _ced_secv(runs):
    dr = {c: runs.summary(f"twolink-rigid-{c}").get("max_tip_line_deviation_m") for c in ("ced", "ctc")}
    df = {c: runs.summary(f"twolink-flexible-{c}").get("max_tip_line_deviation_m") for c in ("ced", "ctc")}
    tf = {c: np.asarray(runs.summary(f"twolink-flexible-{c}").get("max_torque"), float) for c in ("ced", "ctc")}
    dur = runs.summary("twolink-flexible-ced").get("t_end")
    ok = df["ced"] / dr["ced"] > df["ctc"] / dr["ctc"] and bool(np.all(tf["ced"] <= tf["ctc"]))
    return _agree(bool(ok), f"tip deviation flexible/rigid: CED {_f(df['ced'] / dr['ced'])}, CTC "
                  f"{_f(df['ctc'] / dr['ctc'])}; flexible peak |torque| CED {_f(tf['ced'])} vs CTC {_f(tf['ctc'])} N m "
                  f"(flexible runs end at {_f(dur)} s)")


# ------------------------------------------------------------------------------------------- the registry
M, C5, A6, CED = "models-ch2-4.md", "controllers-ch5.md", "adaptive-ch6.md", "ced-modal-2link.md"


def _c(id, note, lines, statement, value, ev, kind="design", scenarios=(), section=""):
    return Claim(id, note, lines, statement, value, _safe(ev), kind, tuple(scenarios), section)


def _t(id, note, lines, statement, value, *nodes, section=""):
    return _c(id, note, lines, statement, value, _tests(*nodes), "test", section=section)


TA = "tests/plant/test_analysis.py::"
TP = "tests/plant/test_physics.py::"
TD = "tests/plant/test_dynamics_paths.py::"
TL = "tests/controllers/test_lyapunov.py::"
TAD = "tests/controllers/test_adaptive.py::"

CLAIMS: list[Claim] = [
    # ---------------------------------------------------------------- models-ch2-4.md §4
    _c("M-C1", M, "349-377", "T'T = I; Rot(X/Y/Z) as in 2.4", "identity", _m_c1, section="ch2"),
    _t("M-C2", M, "414-435", "Fig. 2.3 arm G functions", "dP/dtheta = [z1 x P, z2, z3 x l3 y3]",
       TD + "test_rnea_crba_match_lagrange", section="ch2"),
    _t("M-C3", M, "426-445", "Tables 2.1-2.2 give the velocity Jacobian columns", "FD ~1e-10",
       TD + "test_rnea_crba_match_lagrange", TD + "test_crba_columns_are_unit_acceleration_rnea", section="ch2"),
    _t("M-C4", M, "507, 529", "Eq 2.19 H entries; T_H symmetric", "identity", TP + "test_mdot_minus_2c_is_skew",
       section="ch2"),
    _t("M-C5", M, "537, 551-553", "Eq 2.21 R_H_p single entry; R_H not symmetric", "identity",
       TP + "test_mdot_minus_2c_is_skew", section="ch2"),
    _t("M-C6", M, "511-549", "Tables 2.3-2.4 equal dG/dtheta (mixed R/P chain)", "FD ~2e-10",
       TD + "test_random_cases_cover_the_features", TD + "test_rnea_crba_match_lagrange", section="ch2"),
    _t("M-C7", M, "585-587", "I* symmetric positive definite", "SPD", TP + "test_mass_matrix_spd_and_symmetric",
       section="ch2"),
    _t("M-C8", M, "755", "Eq 2.49 equals the Lagrange equations", "1.7e-8 on a random 5-DOF chain",
       TD + "test_rnea_crba_match_lagrange", TD + "test_double_pendulum_closed_form", section="ch2"),
    _t("M-C9", M, "845-847", "Newton-Euler form 2.60 identical to 2.48", "identity",
       TD + "test_rnea_crba_match_lagrange", TD + "test_dynamics_facade_backends_agree", section="ch2"),
    _t("M-C10", M, "643, 805", "dT'w = 0; gyroscopic identity", "identity", TP + "test_mdot_minus_2c_is_skew",
       TP + "test_free_undamped_arm_keeps_energy", section="ch2"),
    _t("M-C11", M, "721-733", "gravity g = [0,0,g], PE = m P'g, g(theta) = sum m G'g", "Z up",
       TD + "test_gravity_forces_are_the_potential_gradient", section="ch2"),
    _c("M-C12", M, "1050-1133", "lumped model: 8 DOF per link, n_beta = 7 n_theta; Fig. 3.4 q in R^24", "24",
       _cannot("our lumped links carry only the springs a description lists (plant/description.py); the "
               "all-six-pseudo-joints-per-link counting is a property of the report's notation, not of a model we "
               "run (the 3-link Ch. 4 arm uses up to 8 lumped modes, checked in M-C24/C25)"), section="ch3"),
    _c("M-C13", M, "964-980", "first-order tip rotation W = I + [alpha]x, order independent", "first order",
       _cannot("our pseudo-joints compose exact rotations (plant/kinematics.py screw_exp); the first-order "
               "statement is about the report's linearisation and is not a quantity of our model"), section="ch3"),
    _t("M-C14", M, "1014-1022", "modal stiffness integrals constant", "constant",
       TA + "test_clamped_free_link_first_frequency", section="ch3"),
    _t("M-C15", M, "1181-1207", "L = 0 reduction of the DC motor to 3.54; 3.56; 3.59", "algebra",
       "tests/plant/test_motors.py::test_reduced_form_is_the_zero_inductance_limit",
       "tests/plant/test_motors.py::test_voltage_torque_conversion_eq_359", section="ch3"),
    _t("M-C16", M, "1231-1235", "rigid limit K -> inf", "rigid dynamics + rotor inertia",
       TP + "test_stiff_springs_converge_to_rigid_arm_with_rotor_inertia", section="ch4"),
    _t("M-C17", M, "1241-1251", "locked-joint frequencies eig(Lambda2^-1 K), n_beta, configuration dependent",
       "n_beta values", TA + "test_natural_frequencies_three_link_generalized_eigenproblem",
       TA + "test_compliant_joint_two_inertia_frequencies", section="ch4"),
    _t("M-C18", M, "1257", "quasi-static deflection beta = -K^-1(Sigma thetadd + f2)", "formula",
       TA + "test_quasi_static_deflection_matches_full_equilibrium", section="ch4"),
    _t("M-C19", M, "1269", "block inverse 4.7 (Schur complement)", "identity",
       TA + "test_joint_springs_only_inverse_blocks", section="ch4"),
    _t("M-C20", M, "1287-1299", "row j of C zero <=> row j of Lambda2^-1 Sigma zero", "equivalence",
       TA + "test_rows_of_C_and_D_vanish_together", section="ch4"),
    _t("M-C21", M, "1341-1343", "inaccessible to u <=> inaccessible to thetadd", "follows from C20",
       TA + "test_rows_of_C_and_D_vanish_together", section="ch4"),
    _t("M-C22", M, "1349-1368", "Fig. 4.1 accessibility pattern at theta2 = 0 and 90 deg; D as printed", "pattern",
       TA + "test_fig_4_1_lumped_two_link", section="ch4"),
    _t("M-C23", M, "1372-1380", "Fig. 4.2: orthogonal shapes, Sigma as printed, inaccessible iff cos theta2 = 0",
       "pattern", TA + "test_fig_4_2_distributed_two_link", section="ch4"),
    _c("M-C24", M, "1430", "y2 and y3 always accessible in the 3-link arm", "never inaccessible", _m_c24,
       section="ch4"),
    _c("M-C25", M, "1432-1476", "Table 4.1 (a)-(f) inaccessible positions", "28 rows", _m_c25, section="ch4"),
    _t("M-C26", M, "1486-2022", "Table 4.2 expressions", "26 of 28 blocks", TA + "test_table_4_2_factored_rows",
       TA + "test_three_link_D_matches_reference_vectors", section="ch4"),
    _t("M-C27", M, "1480", "Table 4.2 elements zero for every configuration", "pattern",
       TA + "test_table_4_2_factored_rows", section="ch4"),
    _t("M-C28", M, "1484, 2641-2649", "joint-spring modes always accessible; inverse blocks with joint springs only",
       "identities", TA + "test_joint_springs_always_accessible", TA + "test_joint_springs_only_inverse_blocks",
       section="ch4"),
    _t("M-C29", M, "2100-2114", "Example 1: C = 0, Psi rank 2 of 4, uncontrollable", "rank 2",
       TA + "test_example1_inaccessible_and_uncontrollable", section="ch4"),
    _t("M-C30", M, "2121-2168", "Example 2: I*, f, C, Delta as printed; A, B, determinants; locally controllable",
       "as printed", TA + "test_example2_inertia_nonlinear_terms_and_C", TA + "test_example2_linearisation_at_theta2_90",
       TA + "test_example2_rank_table", section="ch4"),
    # ---------------------------------------------------------------- controllers-ch5.md §13
    _c("C5-C1", C5, "L2672-L2674", "poles (-3,-6,-7) give Kp, Kv, KI", "(-81, -16, 126)", _c5_gains([(-3, -6, -7)]),
       section="ch5"),
    _c("C5-C2", C5, "L2943", "poles (-3,-4,-5) and (-1,-2,-3)", "(-47, -12, 60), (-11, -6, 6)",
       _c5_gains([(-3, -4, -5), (-1, -2, -3)]), section="ch5"),
    _c("C5-C3", C5, "L2456-L2460, L2702", "eq 5.43 reproduces Case 1 P1-P6 (vibratory P6 printed 299 is wrong)",
       "P1 = 19499 / 37.57 ... P6 = 136022 / 299", _c5_p("case1", "Case 1"), section="ch5"),
    _c("C5-C4", C5, "L2947", "eq 5.43 reproduces all Case 2 P values", "P1 = 19380 / 2 ...", _c5_p("case2", "Case 2"),
       section="ch5"),
    _c("C5-C5", C5, "L3213-L3217", "P linear in Q: vibratory Q x 100 gives vibratory P x 100", "x 100", _c5_c5,
       section="ch5"),
    _c("C5-C6", C5, "L2466", "Kp Kv - KI > 0 in all cases (1170, 504, 60), P positive definite", "1170, 504, 60",
       _c5_c6, section="ch5"),
    _t("C5-C7", C5, "L2641-L2664", "Case 1: A1 = J^-1, C = -J^-1, A2 = Lambda1'^-1 + J^-1, C+ = -J", "identities",
       TL + "test_case1_identities_used_by_the_controller", section="ch5"),
    _t("C5-C8", C5, "L2666", "with J = 0 the Case 1 inertia matrix is singular", "singular",
       "tests/plant/test_description.py::test_case1_inverse_block_identities_and_singular_without_rotor_inertia",
       section="ch5"),
    _t("C5-C9", C5, "L2548-L2556", "S^2 = S, v'(I - S) = 0, closed loop [u1; u2] + (I - S) gamma", "identities",
       TL + "test_exact_model_gives_the_ideal_rate_and_the_s_projector", section="ch5"),
    _t("C5-C10", C5, "L2516-L2542", "d(e'Pe)/dt = -e'Qe along the simulated trajectory (exact model)", "identity",
       TL + "test_lyapunov_identity_along_a_closed_loop_run", section="ch5"),
    _t("C5-C11", C5, "L2402-L2408", "projection method impossible for Cases 2 and 3", "B3 singular",
       TL + "test_projection_law_refuses_cases_2_and_3", section="ch5"),
    _t("C5-C12", C5, "L2676-L2682", "f(0) = 0, f(tf) = 1, first two derivatives vanish at both ends", "exact",
       "tests/controllers/test_trajectory.py::test_report_eq_5_70_normalised_polynomial",
       "tests/controllers/test_trajectory.py::test_boundary_conditions_exact", section="ch5"),
    _c("C5-S1", C5, "L2635", "0.1 ms step stable; a larger (unstated) step unstable", "unstated step",
       _cannot("our plant FMU treats the stiff motor poles implicitly (scenario notes), so the explicit-method step "
               "limit of the report's integrator is not a property of our set-up; the report gives no step value "
               "to compare"), kind="sim", section="ch5"),
    _c("C5-S2", C5, "L2704, Fig. 5.5 a-f", "Case 1 joints converge to the references", "qualitative",
       _sim(_conv("t3776-case1"), "t3776-case1"), "sim", ("t3776-case1",), "ch5"),
    _c("C5-S3", C5, "L2704, Fig. 5.5 g-l", "Case 1 deflections settle to static gravity values, small residual "
       "oscillation", "qualitative", _sim(_s3, "t3776-case1"), "sim", ("t3776-case1",), "ch5"),
    _c("C5-S4", C5, "L2704, Fig. 5.5 n", "large voltage spike at t ~ 0 on actuator 2", "qualitative",
       _sim(_s4, "t3776-case1", early=True), "sim", ("t3776-case1",), "ch5"),
    _c("C5-S5", C5, "L2704, Figs. 5.5-5.6 m-r", "small high-frequency voltage ripple at steady state", "qualitative",
       _sim(_ripple("t3776-case1"), "t3776-case1"), "sim", ("t3776-case1",), "ch5"),
    _c("C5-S6", C5, "L2704, Fig. 5.6", "with +-50 V clipping the response is almost identical", "qualitative",
       _sim(_s6, "t3776-case1", "t3776-case1-clip50"), "sim", ("t3776-case1", "t3776-case1-clip50"), "ch5"),
    _c("C5-S7", C5, "L2955, Fig. 5.8 a-f", "Case 2 tracking converges despite 30 % payload error", "qualitative",
       _sim(_conv("t3776-case2"), "t3776-case2"), "sim", ("t3776-case2",), "ch5"),
    _c("C5-S8", C5, "L2955, Fig. 5.8 j-m", "link deflections in decaying envelopes, negligible residual", "qualitative",
       _sim(_s8, "t3776-case2"), "sim", ("t3776-case2",), "ch5"),
    _c("C5-S9", C5, "L2955", "nonzero static deflection in joint 2, joint 3, beta4, beta6; ~0 in joint 1, beta5, beta7",
       "qualitative", _sim(_s9, "t3776-case2"), "sim", ("t3776-case2",), "ch5"),
    _c("C5-S10", C5, "L2957, Fig. 5.9", "227 kg vs 68 kg assumed: stable, joints 1-3 visibly degraded", "qualitative",
       _sim(_s10, "t3776-case2", "t3776-case2-227kg"), "sim", ("t3776-case2", "t3776-case2-227kg"), "ch5"),
    _c("C5-S11", C5, "L2959, Fig. 5.9 d-f", "same run: wrist joints 4-6 barely affected", "qualitative",
       _sim(_payload_ratio((3, 4, 5), False), "t3776-case2", "t3776-case2-227kg"), "sim",
       ("t3776-case2", "t3776-case2-227kg"), "ch5"),
    _c("C5-S12", C5, "L3219, Fig. 5.12", "Case 3 with the Case 2 P performs satisfactorily", "qualitative",
       _sim(_s12, "t3776-case3"), "sim", ("t3776-case3",), "ch5"),
    _c("C5-S13", C5, "L3219, Fig. 5.13", "vibratory Q x 100: stable, drastically worse", "qualitative",
       _sim(_s13, "t3776-case3", "t3776-case3-improper-p"), "sim", ("t3776-case3", "t3776-case3-improper-p"), "ch5"),
    _c("C5-S14", C5, "L2544-L2556, L2580, L3219", "large nominal/vibratory ratio in P2, P4, P5 gives better response",
       "qualitative", _sim(_s14, "t3776-case3", "t3776-case3-improper-p"), "sim",
       ("t3776-case3", "t3776-case3-improper-p"), "ch5"),
    _c("C5-S15", C5, "L5074", "stable under wrong payload and initial errors, degrades when uncertainty dominates",
       "qualitative", _sim(_s15, "t3776-case2", "t3776-case2-227kg"), "sim", ("t3776-case2", "t3776-case2-227kg"),
       "ch5"),
    # ---------------------------------------------------------------- adaptive-ch6.md §8
    _t("A6-1", A6, "3541-3595, 3697-3759", "Newton-Euler and Lagrange regressors identical", "identity",
       TAD + "test_regressor_equals_payload_dynamics_both_forms", TAD + "test_regressor_blocks_table_6_1",
       section="ch6"),
    _t("A6-2", A6, "3872, 3904, 3916", "LS closed form a~(t) = e^-st R(t) R(0)^-1 a~(0)", "identity",
       TAD + "test_least_squares_closed_form_on_recorded_trajectory", section="ch6"),
    _t("A6-3", A6, "4136", "V' = -alpha1 e'e - eps'eps/2 - sigma a~'R^-1 a~/2 with continuous updating", "identity",
       TAD + "test_adaptive_lyapunov_identity", section="ch6"),
    _c("A6-4", A6, "4239", "(-3,-4) gives Kp = 7, KI = 12; (-1,-2) gives 3, 2", "7, 12; 3, 2", _a6_4, section="ch6"),
    _c("A6-5", A6, "4276, 4466", "3-link trace(R) plateaus at 706.7", "706.7",
       _sim(_a6_5, "ch6-3link-adaptive"), "sim", ("ch6-3link-adaptive",), "ch6"),
    _c("A6-6", A6, "4276", "3-link: m, m r converge; inertias do not", "qualitative",
       _sim(_a6_6, "ch6-3link-adaptive"), "sim", ("ch6-3link-adaptive",), "ch6"),
    _c("A6-7", A6, "4274", "3-link: beta1, beta2 settle at gravity offsets (~1-2 mm), beta3 none", "~1-2 mm",
       _sim(_a6_7, "ch6-3link-adaptive"), "sim", ("ch6-3link-adaptive",), "ch6"),
    _c("A6-8", A6, "4466", "6-link continuous: all 10 estimate errors ~0 within 1.67 s, both sets", "1.67 s",
       _sim(_a6_8, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-9", A6, "4466", "trace(R) by 1.67 s < 32 (zero) and < 220 (over); later ~4 and ~16", "< 32, < 220; 4, 16",
       _sim(_a6_9, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-10", A6, "4472", "mass and CoM converge much faster than inertias", "qualitative",
       _sim(_a6_10, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-11", A6, "4468", "joints 1-3 alike for both sets; zero set: larger wrist overshoot (first 2 s), different "
       "voltages at joints 4 and 6", "qualitative",
       _sim(_a6_11, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-12", A6, "4472", "zero-initial ends with smaller trace(R) than overestimated", "qualitative",
       _sim(_a6_12, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-13", A6, "4472", "beta1, beta2 offsets from structural weight; deflections similar for both sets",
       "qualitative", _sim(_a6_13, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-14", A6, "4792", "100 Hz (remedies): response similar to continuous", "qualitative",
       _sim(_a6_14, "ch6-6link-adaptive-zero", "ch6-6link-100hz-zero", "ch6-6link-adaptive-over",
            "ch6-6link-100hz-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-100hz-zero", "ch6-6link-adaptive-over", "ch6-6link-100hz-over"), "ch6"),
    _c("A6-15", A6, "4792", "100 Hz zero-initial: estimation stops at 1.07 s with trace R = 41.9", "1.07 s, 41.9",
       _sim(_stop("ch6-6link-100hz-zero", 1.07, 41.9), "ch6-6link-100hz-zero"), "sim", ("ch6-6link-100hz-zero",),
       "ch6"),
    _c("A6-16", A6, "4792", "100 Hz overestimated: stops at 1.89 s with trace R = 147; inertias not converged",
       "1.89 s, 147", _sim(_stop("ch6-6link-100hz-over", 1.89, 147.0, _inertia_at_stop), "ch6-6link-100hz-over"),
       "sim", ("ch6-6link-100hz-over",), "ch6"),
    _c("A6-17", A6, "4792", "100 Hz: zero-initial again larger wrist overshoot and better excitation", "qualitative",
       _sim(_a6_17, "ch6-6link-100hz-zero", "ch6-6link-100hz-over"), "sim",
       ("ch6-6link-100hz-zero", "ch6-6link-100hz-over"), "ch6"),
    _c("A6-18", A6, "4951", "non-adaptive at 100 Hz clearly worse: wrist overshoot, beta3 oscillation, wrist voltages",
       "qualitative", _sim(_a6_18, "ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz"), "sim",
       ("ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz"), "ch6"),
    _c("A6-19", A6, "3442, 2693, 2957", "known-parameter controller stable with payload errors, degrades as the error "
       "grows (68 kg assumed vs 91 / 227 kg)", "qualitative", _sim(_s15, "t3776-case2", "t3776-case2-227kg"), "sim",
       ("t3776-case2", "t3776-case2-227kg"), "ch6"),
    # ---------------------------------------------------------------- ced-modal-2link.md §4-7
    _c("CED-Table3", CED, "§4, Table 3", "the modal design lands within 0.5 % of every Table 3 entry",
       "Kp = [289, .1156; .1156, 121], Kv(0) = [12.5539, 3.8761; 3.8809, 4.6529], Kv(0.1) = ...", _ced_t3,
       section="ced"),
    _c("CED-Table4", CED, "§6, Table 4", "flexible-arm CED gains (Kv row 2 garbled: recompute)",
       "Kp = [324, .1156; .1156, 144], Kv row 1 = [13.3406, 4.1638]", _ced_t4, section="ced"),
    _c("CED-Fig3", CED, "§6, Fig. 3", "tip paths of CED and CTC both close to the line; CED a few small fluctuations",
       "qualitative", _sim(_ced_fig3, "twolink-rigid-ced", "twolink-rigid-ctc"), "sim",
       ("twolink-rigid-ced", "twolink-rigid-ctc"), "ced"),
    _c("CED-Fig4", CED, "§6, Fig. 4", "torques: joint 1 about the same, joint 2 slightly lower with CED", "qualitative",
       _sim(_ced_fig4, "twolink-rigid-ced", "twolink-rigid-ctc"), "sim", ("twolink-rigid-ced", "twolink-rigid-ctc"),
       "ced"),
    _c("CED-Fig5", CED, "§6, Fig. 5", "step load: PD: CTC better steady state; PID: CED errors to zero with large "
       "overshoot, CTC small decaying", "qualitative",
       _sim(_ced_fig5, "twolink-rigid-step-pd", "twolink-rigid-step-pid"), "sim",
       ("twolink-rigid-step-pd", "twolink-rigid-step-pid"), "ced"),
    _c("CED-SecV", CED, "§6, Sec. V, Figs. 8-9", "flexible: CED tip accuracy degrades somewhat, CTC only slightly; "
       "CED needs lower torques", "qualitative",
       _sim(_ced_secv, "twolink-rigid-ced", "twolink-rigid-ctc", "twolink-flexible-ced", "twolink-flexible-ctc"),
       "sim", ("twolink-rigid-ced", "twolink-rigid-ctc", "twolink-flexible-ced", "twolink-flexible-ctc"), "ced"),
]


def claims_by_id() -> dict[str, Claim]:
    return {c.id: c for c in CLAIMS}


def test_nodes() -> list[str]:
    out: list[str] = []
    for c in CLAIMS:
        if c.kind == "test":
            nodes = _NODES.get(c.id, ())
            out += [n for n in nodes if n not in out]
    return out


_NODES: dict[str, tuple[str, ...]] = {}


def _collect_nodes() -> None:
    # the evaluator closures carry their node ids; keep a map for run_test_nodes
    for c in CLAIMS:
        if c.kind == "test":
            fn = c.evaluate.__closure__[0].cell_contents  # the _tests(...) function wrapped by _safe
            _NODES[c.id] = tuple(getattr(fn, "nodes", ()))


_collect_nodes()


def evaluate_all(runs: Runs, quick: bool = False, tests: dict | None = None) -> list[tuple[Claim, Verdict]]:
    """Evaluate every claim; the structural test nodes are run once unless ``quick`` (or given)."""
    if tests is None and not quick:
        tests = run_test_nodes(test_nodes())
    ctx = Context(runs=runs, tests=tests, quick=quick)
    return [(c, c.evaluate(ctx)) for c in CLAIMS]
