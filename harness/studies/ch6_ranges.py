"""What the seed cannot pin, as ranges over its stated unknowns (issue "Fidelity II", What to build 4).

The §6.6 stop times and trace R at the stop (L4792: 1.07 s / 41.9 zero-initial, 1.89 s / 147 overestimated)
and the §6.4.6 trace R at 1.67 s (L4466: below 32 / below 220) depend on choices the report leaves open. Each
is computed over every combination of:

* the termination threshold: 0.5, 1 and 2 (trace R decrease per 10 ms update; L4790 gives 0.5 "from
  experience", adaptive-ch6.md §5.2; the issue's 0.5-2) -- the 100 Hz runs only, §6.4.6 has no termination;
* the start deflection: undeflected (adaptive-ch6.md A5, the [CHOICE]) or the static deflection of the start
  pose (A5's alternative, eq 4.5; Ch. 5's "sudden release", L2704);
* the spring placement of the lost Fig. 6.5: forearm springs in the link-3 frame or at link 4 (C1; preset
  option ``forearm_springs_at``);
* the twist convention of Table 6.7's offset angles: A or B (C2; preset option ``twist_convention``);

one unknown at a time from the scenario's reading (undeflected, link3, A), or every combination
(``--factorial``).

Every knob exists as a preset option or a controller parameter (harness.reference.ch6_readings); nothing
is added. The catalog FMUs fix the preset options, so the runs are built from plant/ and controllers/:
the 100 Hz runs on the sampled reference (harness.reference.monolithic, mode A at 10 ms, the plant's RK4 and
substeps of the FMU, the estimator's regression integrals integrated with the plant: the FMU path's sound
numerics), the §6.4.6 runs on the continuous reference. A 100 Hz run ends once its estimation stopped and
1.67 s is past (nothing it reports changes after), or at ``t_max``.

A range is [min, max] over the runs of one (initial set, quantity); the seed's value is marked inside or
outside, and every run's trace R is recorded with diag R (the 10 per-parameter variances). Outputs:
``ranges.csv`` (one row per run) and ``RANGES.md`` under the study folder, each complete or absent.
``python3 -m harness.studies.ch6_ranges [--out DIR] [--jobs N] [--t-max T]`` (the slow study).
"""
from __future__ import annotations

import argparse
import csv
import io
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Sequence

import numpy as np

from harness.engine.files import write_atomic

__all__ = ["THRESHOLDS", "STARTS", "PLACEMENTS", "TWISTS", "SEED", "Reading", "readings", "validate_reading",
           "sampled_run", "continuous_run", "ranges", "ranges_md", "study_ranges", "main"]

THRESHOLDS = (0.5, 1.0, 2.0)
STARTS = ("undeflected", "static")
PLACEMENTS = ("link3", "link4")
TWISTS = ("A", "B")
T_MID = 1.67  # s (L4466)
SEED = {  # what the seed prints, for comparison only (adaptive-ch6.md §8 claims 9, 15, 16)
    ("zero", "stop_time_s"): ("=", 1.07, "L4792"), ("zero", "trace_R_at_stop"): ("=", 41.9, "L4792"),
    ("over", "stop_time_s"): ("=", 1.89, "L4792"), ("over", "trace_R_at_stop"): ("=", 147.0, "L4792"),
    ("zero", "trace_R_mid_continuous"): ("<", 32.0, "L4466"),
    ("over", "trace_R_mid_continuous"): ("<", 220.0, "L4466"),
}
QUANTITIES = (("stop_time_s", "100 Hz: estimation stop time (s)"), ("trace_R_at_stop", "100 Hz: trace R at stop"),
              ("trace_R_mid", "100 Hz: trace R at 1.67 s"),
              ("trace_R_mid_continuous", "continuous (§6.4.6): trace R at 1.67 s"))


Reading = dict  # {"threshold", "start", "placement", "twist"}


def validate_reading(r: Reading) -> Reading:
    """One clear error per bad field (name and allowed values)."""
    allowed = {"start": STARTS, "placement": PLACEMENTS, "twist": TWISTS}
    for k, vals in allowed.items():
        if r.get(k) not in vals:
            raise ValueError(f"reading field {k!r}: expected one of {vals}, got {r.get(k)!r}")
    th = r.get("threshold")
    if th is not None and not (isinstance(th, (int, float)) and not isinstance(th, bool) and math.isfinite(th)
                               and th > 0):
        raise ValueError(f"reading field 'threshold': expected a number > 0 (trace R decrease per update), got {th!r}")
    return r


def readings(thresholds: Sequence[float] | None = THRESHOLDS, starts=STARTS, placements=PLACEMENTS,
             twists=TWISTS, factorial: bool = False) -> list[Reading]:
    """Per threshold (None: the §6.4.6 runs, no termination): the scenario's reading (the first of each
    list) and each other value of one unknown with the rest at the scenario's (``factorial``: every
    combination instead)."""
    ths = [None] if thresholds is None else list(thresholds)
    if factorial:
        combos = list(itertools.product(starts, placements, twists))
    else:
        base = (starts[0], placements[0], twists[0])
        combos = [base] + [base[:i] + (v,) + base[i + 1:] for i, vals in enumerate((starts, placements, twists))
                           for v in vals[1:]]
    return [validate_reading({"threshold": th, "start": s, "placement": p, "twist": w})
            for th in ths for s, p, w in combos]


def _options(r: Reading) -> dict:
    return {"forearm_springs_at": r["placement"], "twist_convention": r["twist"]}


def _loop(initial: str, r: Reading, **ctrl_kw):
    """(dyn, controller, trajectory, x0) of the ch6-6link arm under reading ``r``."""
    from harness.reference.ch6_readings import ch6_loop

    return ch6_loop(initial, _options(r), r["start"] == "static", **ctrl_kw)


def _plant_stepping() -> tuple[str, int]:
    """(integrator, substeps per 1 ms) of the ch6-6link plant FMU (the sampled path's numerics)."""
    from fmus.catalog import INTEGRATORS
    from harness.reference.monolithic import substep_count
    from harness.studies.continuous_study import prepare

    p = prepare("ch6-6link-100hz-zero")
    return INTEGRATORS[int(p.value("plant", "integrator"))], substep_count(1e-3, p.value("plant", "internal_step"))


class _Done(Exception):
    """Raised by the step hook once nothing the run reports can change."""


def _diag(ctrl) -> list[float]:
    return np.diag(ctrl.covariance(ctrl.xc)).tolist()


def sampled_run(initial: str, r: Reading, t_max: float = 6.0, stepping: tuple[str, int] | None = None) -> dict:
    """The §6.6 run (rho = 1e-6, R(0) = 1e4 I, mode A at 10 ms, 1 ms steps) under reading ``r``: stop time,
    trace R and diag R at the stop and at 1.67 s."""
    from harness.reference.monolithic import simulate_reference

    validate_reading(r)
    if r["threshold"] is None:
        raise ValueError("reading field 'threshold': the 100 Hz runs need a termination threshold")
    integrator, substeps = stepping or _plant_stepping()
    dyn, ctrl, traj, x0 = _loop(initial, r, model_update_interval=0.01, terminate=float(r["threshold"]),
                                plant_integrals=True)
    h, seen = 1e-3, {}
    n_mid = int(round(T_MID / h))

    def hook(k):  # the controller's state after the sample of step k - 1
        if k == n_mid + 1:
            seen["trace_R_mid"], seen["diag_R_mid"] = float(ctrl.trace_R(ctrl.xc)), _diag(ctrl)
        if k > 0 and "stop" not in seen and not ctrl.estimating(ctrl.xc):
            s = ctrl.estimation_summary(ctrl.xc)
            seen["stop"] = (s["estimation_stop_time_s"], s["trace_R_at_stop"], _diag(ctrl))
        if "stop" in seen and k > n_mid + 1:
            raise _Done

    status, t_end = "ok", t_max
    try:
        res = simulate_reference(dyn, ctrl, traj, x0, t_max, h, mode="A", update_interval=0.01,
                                 integrator=integrator, substeps=substeps, record_interval=0.1, step_hook=hook)
        status = res.status
    except _Done:
        t_end = None  # ended early: estimation stopped and 1.67 s passed
    stop = seen.get("stop")
    return {"kind": "100 Hz", "initial": initial, **r, "status": status, "t_end": t_end,
            "stop_time_s": None if stop is None else stop[0], "trace_R_at_stop": None if stop is None else stop[1],
            "diag_R_at_stop": None if stop is None else stop[2],
            "trace_R_end": None if stop is not None else float(ctrl.trace_R(ctrl.xc)),
            "trace_R_mid": seen.get("trace_R_mid"), "diag_R_mid": seen.get("diag_R_mid")}


def continuous_run(initial: str, r: Reading, rtol: float = 1e-6) -> dict:
    """The §6.4.6 run (rho = 1e-3, R(0) = 1e3 I, no termination) under reading ``r`` on the continuous
    reference (LSODA, rtol) to 1.67 s: trace R and diag R there."""
    from harness.reference.continuous import simulate_continuous

    validate_reading(r)
    dyn, ctrl, traj, x0 = _loop(initial, r)
    res = simulate_continuous(dyn, ctrl, traj, x0, T_MID, method="LSODA", rtol=rtol, atol=rtol * 1e-3,
                              record_interval=T_MID / 167, limits=None, record_info=False)
    xc = res.xc[-1]
    return {"kind": "continuous", "initial": initial, **r, "status": res.status, "t_end": float(res.time[-1]),
            "trace_R_mid_continuous": float(ctrl.trace_R(xc)), "diag_R_mid": np.diag(ctrl.covariance(xc)).tolist()}


def _key(kind: str, initial: str, r: Reading, t_max: float) -> str:
    th = "none" if r["threshold"] is None else f"{r['threshold']:g}"
    tail = f"-{t_max:g}s" if kind == "100 Hz" else ""
    return f"{'hz100' if kind == '100 Hz' else 'cont'}-{initial}-th{th}-{r['start']}-{r['placement']}-{r['twist']}{tail}"


def _task(args):
    """One run, or its cached row (``cache/<key>.json``, written complete or not at all, so an interrupted
    study resumes where it stopped; an error row is never cached)."""
    kind, initial, r, t_max, stepping, cache = args
    f = None if cache is None else Path(cache) / f"{_key(kind, initial, r, t_max)}.json"
    if f is not None and f.is_file():
        try:
            return json.loads(f.read_text())
        except ValueError:
            pass
    try:
        row = sampled_run(initial, r, t_max, stepping) if kind == "100 Hz" else continuous_run(initial, r)
    except Exception as exc:  # a run that fails is a row with its error, not a lost study
        return {"kind": kind, "initial": initial, **r, "status": "error", "message": f"{type(exc).__name__}: {exc}"}
    if f is not None:
        write_atomic(f, json.dumps(row, default=float))
    return row


def ranges(rows: Sequence[dict]) -> list[dict]:
    """Per (initial set, quantity): [min, max] over the rows that have it, the readings at each end, how
    many runs, and the seed's value with inside / outside (for the seed's "below" bounds: how many runs
    satisfy it)."""
    out = []
    for initial in ("zero", "over"):
        for q, label in QUANTITIES:
            vals = [(r[q], r) for r in rows if r.get("initial") == initial and isinstance(r.get(q), (int, float))]
            missing = sum(1 for r in rows if r.get("initial") == initial and q in r and r.get(q) is None)
            if not vals:
                continue
            lo, hi = min(vals, key=lambda v: v[0]), max(vals, key=lambda v: v[0])
            row = {"initial": initial, "quantity": q, "label": label, "min": lo[0], "max": hi[0], "runs": len(vals),
                   "runs_without": missing, "at_min": _name(lo[1]), "at_max": _name(hi[1])}
            seed = SEED.get((initial, q))
            if seed is not None:
                op, v, line = seed
                row["seed"] = f"{op} {v:g} ({line})" if op == "<" else f"{v:g} ({line})"
                if op == "=":
                    row["seed_mark"] = "inside" if lo[0] <= v <= hi[0] else "outside"
                else:
                    n = sum(1 for x, _ in vals if x < v)
                    row["seed_mark"] = f"met by {n} of {len(vals)}"
            out.append(row)
    return out


def _name(r: dict) -> str:
    th = "" if r.get("threshold") is None else f"threshold {r['threshold']:g}, "
    return f"{th}{r['start']}, springs {r['placement']}, twist {r['twist']}"


def _g(x, d=4):
    return "—" if x is None else f"{x:.{d}g}" if isinstance(x, float) else str(x)


def ranges_md(rows: Sequence[dict], rng: Sequence[dict]) -> list[str]:
    L = ["| set | quantity | range | runs (no value) | seed | seed's value | reading at min | reading at max |",
         "|---|---|---|---|---|---|---|---|"]
    for g in rng:
        L.append(f"| {g['initial']} | {g['label']} | {_g(g['min'])} - {_g(g['max'])} | {g['runs']} "
                 f"({g['runs_without']}) | {g.get('seed', '—')} | {g.get('seed_mark', '—')} | {g['at_min']} | "
                 f"{g['at_max']} |")
    L += ["", "Every run (diag R: m, m r_x, m r_y, m r_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz; at the stop for the "
          "100 Hz runs, at 1.67 s for the continuous ones):", "",
          "| kind | set | threshold | start | springs | twist | status | stop (s) | trace R at stop | trace R 1.67 s | "
          "diag R | I_xx share of trace R |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        tr = r.get("trace_R_at_stop")  # the continuous §6.4.6 runs have no termination
        dg = r.get("diag_R_at_stop") if r["kind"] == "100 Hz" else r.get("diag_R_mid")
        share = f"{dg[4] / sum(dg):.0%}" if dg else "—"
        mid = r.get("trace_R_mid") if r["kind"] == "100 Hz" else r.get("trace_R_mid_continuous")
        L.append(f"| {r['kind']} | {r['initial']} | {_g(r.get('threshold'))} | {r['start']} | {r['placement']} | "
                 f"{r['twist']} | {r['status']} | {_g(r.get('stop_time_s'))} | {_g(tr)} | {_g(mid)} | "
                 f"{'—' if not dg else ', '.join(f'{x:.3g}' for x in dg)} | {share} |")
    return L


def study_ranges(out_dir, *, thresholds=THRESHOLDS, starts=STARTS, placements=PLACEMENTS, twists=TWISTS,
                 sets=("zero", "over"), t_max: float = 6.0, jobs: int = 2, continuous: bool = True,
                 factorial: bool = False, reuse: bool = True, progress=print) -> dict:
    """Run the readings of :func:`readings` (100 Hz for each threshold; continuous once per
    start/placement/twist), write ``ranges.csv`` and ``RANGES.md`` into ``out_dir``; returns {"rows",
    "ranges", "files"}. One unknown at a time by default (the range over those runs bounds the full one from
    inside); ``factorial``: every combination. ``reuse``: keep each finished run in ``out_dir/cache`` and
    read it back on the next call (the rows depend only on the reading and ``t_max``)."""
    for s in sets:
        if s not in ("zero", "over"):
            raise ValueError(f"initial set: expected 'zero' or 'over', got {s!r}")
    if not (isinstance(t_max, (int, float)) and math.isfinite(t_max) and t_max > 0):
        raise ValueError(f"t_max: expected a duration > 0 s, got {t_max!r}")
    plan = [("100 Hz", s, r) for s in sets for r in readings(thresholds, starts, placements, twists, factorial)]
    if continuous:
        plan += [("continuous", s, r) for s in sets for r in readings(None, starts, placements, twists, factorial)]
    stepping = _plant_stepping()  # after every input is checked
    cache = Path(out_dir) / "cache" if reuse else None
    tasks = [(kind, s, r, t_max, stepping, cache) for kind, s, r in plan]
    from harness.runs.workers import process_pool

    rows = []
    if jobs <= 1:
        for t in tasks:
            rows.append(_task(t))
            progress(_line(rows[-1]))
    else:
        with process_pool(min(jobs, len(tasks))) as pool:
            for row in pool.map(_task, tasks):
                rows.append(row)
                progress(_line(row))
    rng = ranges(rows)
    out = Path(out_dir)
    fields = ["kind", "initial", "threshold", "start", "placement", "twist", "status", "t_end", "stop_time_s",
              "trace_R_at_stop", "trace_R_mid", "trace_R_mid_continuous", "trace_R_end", "diag_R_at_stop",
              "diag_R_mid", "message"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow({k: (json.dumps(v) if isinstance(v, list) else v) for k, v in r.items()})
    f_csv = write_atomic(out / "ranges.csv", buf.getvalue())
    text = ["# Ch. 6: what the seed cannot pin, as ranges", "",
            "harness/studies/ch6_ranges.py; 100 Hz: the sampled reference (mode A at 10 ms, rho = 1e-6, R(0) = 1e4 I); "
            "continuous: the §6.4.6 settings on the continuous reference (LSODA, rtol 1e-6).", ""]
    f_md = write_atomic(out / "RANGES.md", "\n".join(text + ranges_md(rows, rng)) + "\n")
    return {"rows": rows, "ranges": rng, "files": (f_csv, f_md)}


def _line(r: dict) -> str:
    if r.get("status") == "error":
        return f"  {r['kind']} {r['initial']} {_name(r)}: error {r.get('message')}"
    if r["kind"] == "100 Hz":
        return (f"  100 Hz {r['initial']}, {_name(r)}: stop {_g(r.get('stop_time_s'))} s, trace R "
                f"{_g(r.get('trace_R_at_stop'))}, at 1.67 s {_g(r.get('trace_R_mid'))}")
    return f"  continuous {r['initial']}, {_name(r)}: trace R(1.67 s) {_g(r.get('trace_R_mid_continuous'))}"


def main(argv=None) -> int:  # pragma: no cover - the slow study's driver
    ap = argparse.ArgumentParser(prog="python3 -m harness.studies.ch6_ranges", description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="out/study/ranges")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--t-max", type=float, default=6.0, help="longest 100 Hz run (s)")
    ap.add_argument("--thresholds", default=None, help="comma-separated (default 0.5,1,2)")
    ap.add_argument("--factorial", action="store_true", help="every combination of the unknowns")
    args = ap.parse_args(argv)
    th = THRESHOLDS if args.thresholds is None else tuple(float(x) for x in args.thresholds.split(","))
    res = study_ranges(args.out, thresholds=th, t_max=args.t_max, jobs=args.jobs, factorial=args.factorial)
    print("\n".join(ranges_md(res["rows"], res["ranges"])[:2 + len(res["ranges"])]))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
