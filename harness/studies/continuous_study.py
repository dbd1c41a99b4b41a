"""The seeds' continuous-time runs under the converged continuous reference, with their convergence evidence
(docs/continuous-reference.md is written from this module's tables).

Each run is a scenario of harness/runs/scenarios/ (with ``--set`` style overrides) integrated by
:func:`harness.reference.continuous.scenario_run` at (rtol, atol) and again at (rtol, atol) / ``factor``;
a run's row gives its metrics at the base tolerance and, per metric, the largest difference to the tightened
run (the evidence that the digits shown are the solver's, not its tolerance's).

* ``ch5``: the Ch. 5 (T3-776) sensitivity table over the regulariser delta of eq 5.60 (controllers-ch5.md
  §7, §13; seed L2538-L2542) for Cases 1, 1 at +-50 V, 2, 2 with 227 kg, 3 and 3 with the improper P;
* ``ch6``: the §6.4.6 runs (``ch6-6link-adaptive-zero``, ``-over``): trace R and diag R at 1.67 s and at
  the end, the estimates against the true payload, the wrist overshoot (adaptive-ch6.md §4.3, L4466-L4472);
* ``paper``: Mishra's rigid CTC/CED, the step-load PD/PID runs and the flexible CED/CTC runs
  (ced-modal-2link.md §6): bounded?, peak torques, final and late-time errors.

``python3 -m harness.studies.continuous_study run SCENARIO [--set k=v]...`` runs one scenario (printed);
``python3 -m harness.studies.continuous_study ch5|ch6|ch6-readings|paper|all [--out DIR] [--rtol R]
[--duration T]`` runs a set (each run cached as ``DIR/<key>.json`` with its records in ``<key>.npz``; written complete or not
at all) and prints its tables; ``tables`` prints the tables of the cached rows.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from harness.reference.ch6_readings import CH6_PAYLOAD_TRUE, CH6_READINGS, ch6_loop
from harness.reference.continuous import (METHODS, ContinuousResult, scenario_converged, scenario_run,
                                          simulate_continuous, tip_path_error)
from harness.reference.monolithic import reference_controller
from harness.runs.assembly import build_system
from harness.runs.scenarios import load_scenario

# ------------------------------------------------------------------------------------------------ sets
CH5_CASES = (
    ("Case 1", "t3776-case1"),
    ("Case 1, +-50 V", "t3776-case1-clip50"),
    ("Case 2", "t3776-case2"),
    ("Case 2, 227 kg", "t3776-case2-227kg"),
    ("Case 3", "t3776-case3"),
    ("Case 3, improper P", "t3776-case3-improper-p"),
)
CH5_DELTAS = (0.0, 1.0, 1e3, 1e5)
CH5_RECORD = 1e-3  # s: fine enough to catch the u3 peak of the release

CH6_RUNS = (("zero", "ch6-6link-adaptive-zero"), ("over", "ch6-6link-adaptive-over"))
CH6_T_MID = 1.67  # s: "within the first 1.67 s" (L4466)

PAPER_RUNS = (
    ("rigid CTC", "twolink-rigid-ctc", None, ()),
    ("rigid CED", "twolink-rigid-ced", None, ()),
    ("step PD, CED", "twolink-rigid-step-pd", "ced", ()),
    ("step PD, CTC", "twolink-rigid-step-pd", "ctc", ()),
    ("step PID, CED", "twolink-rigid-step-pid", "ced", ()),
    ("step PID, CTC", "twolink-rigid-step-pid", "ctc", ()),
    ("flexible CED", "twolink-flexible-ced", None, ()),
    ("flexible CTC", "twolink-flexible-ctc", None, ()),
    ("flexible CTC, no deflection bound", "twolink-flexible-ctc", None, ("bounds.deflection=100.0",)),
)
PAPER_LATE = 5.0  # s: the window at the end over which a steady oscillation's amplitude is measured

DEFAULT_RTOL = {"ch5": 1e-6, "ch6": 1e-6, "paper": 1e-8}
DEFAULT_METHOD = {"ch5": "BDF", "ch6": "LSODA", "paper": "BDF"}
ATOL_PER_RTOL = {"ch5": 1e-3, "ch6": 1e-3, "paper": 1e-2}
"""atol = rtol x this. The paper's arms come to rest at their targets, where BDF at atol 1e-12 loses its step to
round-off (step PID CED at rtol 1e-9 stops at t = 24.1 s while LSODA and Radau run through): 1e-2 there."""
"""BDF for the T3-776 loops (the folded motors are stiff: LSODA re-forms its Jacobian too often there);
LSODA for the Ch. 6 loop (229 states: BDF's finite-difference Jacobians dominate, while LSODA stays in its
non-stiff Adams mode); BDF for the paper's small arms."""


def prepare(name: str, sets: Sequence[str] = (), build_dir=None, variant: str | None = None):
    """The prepared run of scenario ``name`` with ``--set`` style overrides (``variant``: one of its
    variants, required when it has any), FMUs built when missing."""
    sc = load_scenario(name, list(sets))
    if sc.variants:
        found = {v.variant: v for v in sc.resolved_variants()}
        if variant not in found:
            raise ValueError(f"scenario {name} has variants {sorted(found)}: name one (variant=...)")
        sc = found[variant]
    elif variant is not None:
        raise ValueError(f"scenario {name} has no variants (got variant={variant!r})")
    return build_system(sc, build_dir)


# ---------------------------------------------------------------------------------------------- metrics
def _deg(x):
    return np.degrees(np.asarray(x, dtype=float))


def _at(res: ContinuousResult, t: float) -> int | None:
    """Index of the record at t (None when the run stopped before it)."""
    if not len(res.time) or res.time[-1] < t - 1e-9:
        return None
    return int(np.argmin(np.abs(res.time - t)))


def _common(res: ContinuousResult) -> dict:
    nt = res.n_theta
    out = {"status": res.status, "message": res.message, "t_stop": res.t_stop, "nfev": res.nfev,
           "wall_s": res.wall, "wall_per_sim_s": res.speed(), "method": res.method, "rtol": res.rtol,
           "atol": res.atol, "segments": res.segments}
    if len(res.time):
        err = _deg(res.tracking_error)
        out["final_error_deg"] = err[-1].tolist()
        out["max_abs_error_deg"] = np.max(np.abs(err), axis=0).tolist()
        out["rms_error_deg"] = np.sqrt(np.mean(err ** 2, axis=0)).tolist()
        later = res.time >= res.time[0] + 2.0
        if np.any(later):
            out["max_abs_error_after_2s_deg"] = np.max(np.abs(err[later]), axis=0).tolist()
        out["peak_abs_torque"] = np.nanmax(np.abs(res.torque), axis=0).tolist()
        if res.voltage is not None:
            out["peak_abs_voltage"] = np.nanmax(np.abs(res.voltage), axis=0).tolist()
        if res.q.shape[1] > nt:
            out["max_abs_beta"] = np.max(np.abs(res.beta), axis=0).tolist()
    return out


def ch5_metrics(res: ContinuousResult) -> dict:
    """Final tracking errors, peak |u3| and its time, min eta'eta, the last second's mean deflections and the
    vibratory integral states at the end (their windup under gravity)."""
    out = _common(res)
    if not len(res.time):
        return out
    u3 = np.array([np.max(np.abs(i.get("u3", np.nan))) for i in res.info])
    eta = np.array([i.get("eta_sq", np.nan) for i in res.info])
    k = int(np.nanargmax(u3))
    out["peak_u3"] = float(u3[k])
    out["t_peak_u3"] = float(res.time[k])
    out["min_eta_sq"] = float(np.nanmin(eta))
    out["t_min_eta_sq"] = float(res.time[int(np.nanargmin(eta))])
    last = res.time >= res.time[-1] - 1.0
    out["beta_mean_last_1s"] = np.mean(res.beta[last], axis=0).tolist()
    out["beta_std_last_1s"] = np.std(res.beta[last], axis=0).tolist()
    nt, nb = res.n_theta, res.q.shape[1] - res.n_theta
    out["e3_beta_end"] = res.xc[-1, nt:nt + nb].tolist()  # e3 = -int e1 (eq 5.21)
    return out


def ch6_metrics(res: ContinuousResult, controller=None) -> dict:
    """trace R, diag R and the estimates at 1.67 s and at the end; the wrist's peak |e| and overshoot in
    the first 2 s (overshoot: how far the error crosses zero against its initial sign)."""
    out = _common(res)
    if not len(res.time) or controller is None:
        return out
    a_true = np.asarray(CH6_PAYLOAD_TRUE, dtype=float)
    for label, idx in (("mid", _at(res, CH6_T_MID)), ("end", len(res.time) - 1)):
        if idx is None:
            continue
        xc = res.xc[idx]
        a = controller.estimate(xc)
        out[f"t_{label}"] = float(res.time[idx])
        out[f"trace_R_{label}"] = float(controller.trace_R(xc))
        out[f"diag_R_{label}"] = np.diag(controller.covariance(xc)).tolist()
        out[f"a_hat_{label}"] = a.tolist()
        out[f"a_rel_error_{label}"] = (np.abs(a - a_true) / np.abs(a_true)).tolist()
    err = _deg(res.tracking_error)
    first = res.time <= 2.0
    e0 = err[0]
    out["wrist_peak_abs_error_2s_deg"] = np.max(np.abs(err[first, 3:6]), axis=0).tolist()
    out["wrist_overshoot_2s_deg"] = np.max(-np.sign(e0[3:6]) * err[first, 3:6], axis=0).tolist()
    out["joints13_final_error_deg"] = err[-1, :3].tolist()
    return out


def paper_metrics(res: ContinuousResult) -> dict:
    """Peak torques, errors, the late-window error amplitude (half peak-to-peak) and mean, max |beta|, and
    the tip's largest distance from the desired (reference) tip path."""
    out = _common(res)
    if not len(res.time):
        return out
    err = _deg(res.tracking_error)
    late = res.time >= res.time[-1] - PAPER_LATE
    out["late_amplitude_deg"] = (0.5 * (np.max(err[late], axis=0) - np.min(err[late], axis=0))).tolist()
    out["late_mean_deg"] = np.mean(err[late], axis=0).tolist()
    return out


def _difference(a, b):
    """Largest |a - b| over the numeric leaves both metrics have (None where either is missing)."""
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        if math.isfinite(a) and math.isfinite(b):
            return abs(a - b)
        return None if a == b or (math.isnan(a) and math.isnan(b)) else math.inf
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        d = [_difference(x, y) for x, y in zip(a, b)]
        d = [x for x in d if x is not None]
        return max(d) if d else None
    return None


SKIP_DIFF = {"nfev", "wall_s", "wall_per_sim_s", "rtol", "atol", "segments", "status", "message", "method"}


def metric_differences(base: dict, tight: dict) -> dict:
    """Per numeric metric, max |base - tight| (the convergence evidence of a row)."""
    out = {}
    for k, v in base.items():
        if k in SKIP_DIFF or k not in tight:
            continue
        d = _difference(v, tight[k])
        if d is not None:
            out[k] = d
    return out


# ------------------------------------------------------------------------------------------------ runs
def _write_json(path: Path, data: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        json.dump(data, f, indent=1, default=float)
    os.replace(tmp, path)  # complete or absent


def _write_records(path: Path, res: ContinuousResult) -> None:
    """The base run's records (time, q, qd, xc, reference, torque, voltage, u3, eta'eta) for comparisons
    between runs; written complete or not at all."""
    arrays = {"time": res.time, "q": res.q, "qd": res.qd, "xc": res.xc, "reference": res.reference,
              "torque": res.torque, "n_theta": np.array(res.n_theta)}
    if res.voltage is not None:
        arrays["voltage"] = res.voltage
    for key in ("u3", "eta_sq", "trace_R"):
        if res.info and key in res.info[0]:
            arrays[key] = np.array([i[key] for i in res.info])
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".npz")
    os.close(fd)
    np.savez_compressed(tmp, **arrays)
    os.replace(tmp, path)


def pair_comparison(out: Path, key_a: str, key_b: str) -> dict | None:
    """Run a against run b from their records: max |theta_a - theta_b| per joint (deg), the RMS tracking
    error ratio a / b per joint, over the times both have (None if a record is missing)."""
    a, b = load_records(out, key_a), load_records(out, key_b)
    if a is None or b is None:
        return None
    n = min(len(a["time"]), len(b["time"]))
    if n == 0:
        return None
    nt = int(a["n_theta"])
    ea = np.degrees(a["q"][:n, :nt] - a["reference"][:n])
    eb = np.degrees(b["q"][:n, :nt] - b["reference"][:n])
    return {"t_end": float(min(a["time"][n - 1], b["time"][n - 1])),
            "max_abs_dtheta_deg": np.max(np.abs(ea - eb), axis=0).tolist(),
            "rms_ratio": (np.sqrt(np.mean(ea ** 2, axis=0)) / np.sqrt(np.mean(eb ** 2, axis=0))).tolist(),
            "rms_a_deg": np.sqrt(np.mean(ea ** 2, axis=0)).tolist(), "rms_b_deg": np.sqrt(np.mean(eb ** 2, axis=0)).tolist()}


def load_records(out: Path, key: str) -> dict | None:
    f = Path(out) / f"{key}.npz"
    if not f.is_file():
        return None
    with np.load(f) as z:
        return {k: z[k] for k in z.files}


def run_row(kind: str, name: str, sets=(), variant=None, *, rtol=None, atol=None, method=None,
            factor: float = 10.0, duration=None, record_interval=None, max_nfev=None, out: Path | None = None,
            key: str | None = None, reuse: bool = True, build_dir=None) -> dict:
    """One row: the scenario at (rtol, atol) and at both / ``factor``; metrics and their differences (the
    base run's records in ``out/<key>.npz`` and the row in ``out/<key>.json`` when ``out`` and ``key`` are
    given; ``build_dir``: where the run's FMUs are, built when missing)."""
    rtol = DEFAULT_RTOL[kind] if rtol is None else rtol
    atol = rtol * ATOL_PER_RTOL[kind] if atol is None else atol
    method = DEFAULT_METHOD[kind] if method is None else method
    path = None if out is None or key is None else Path(out) / f"{key}.json"
    if path is not None and reuse and path.is_file():
        return json.loads(path.read_text())
    prepared = prepare(name, list(sets), build_dir, variant=variant)
    rows = []
    for tol_scale in (1.0, 1.0 / factor):
        ctrl = reference_controller(prepared)
        t0 = time.perf_counter()
        res = scenario_run(prepared, method=method, rtol=rtol * tol_scale, atol=atol * tol_scale, duration=duration,
                           record_interval=record_interval, max_nfev=max_nfev, controller=ctrl)
        if kind == "ch5":
            m = ch5_metrics(res)
        elif kind == "ch6":
            m = ch6_metrics(res, ctrl)
        else:
            m = paper_metrics(res)
            m["max_tip_error_m"] = tip_path_error(prepared, res)
        m["wall_total_s"] = time.perf_counter() - t0
        rows.append(m)
        if path is not None and tol_scale == 1.0:
            _write_records(path.with_suffix(".npz"), res)
    row = {"kind": kind, "scenario": name, "variant": variant, "sets": list(sets), "factor": factor,
           "base": rows[0], "tight": rows[1], "difference": metric_differences(rows[0], rows[1]),
           "same_status": rows[0]["status"] == rows[1]["status"]}
    if path is not None:
        _write_json(path, row)
    return row


def ch6_reading_rows(out: Path | None = None, duration: float | None = None, rtol: float | None = None,
                     factor: float = 10.0, reuse: bool = True) -> list[dict]:
    """The §6.4.6 runs (both initial sets) under each reading of :data:`CH6_READINGS`."""
    rtol = DEFAULT_RTOL["ch6"] if rtol is None else rtol
    T = 10.0 if duration is None else duration
    rows = []
    for i, (label, options, static) in enumerate(CH6_READINGS):
        for initial in ("zero", "over"):
            key = f"ch6reading-{i}-{initial}" + ("" if duration is None else f"-{duration:g}s")
            path = None if out is None else Path(out) / f"{key}.json"
            if path is not None and reuse and path.is_file():
                rows.append(json.loads(path.read_text()))
                continue
            ms = []
            for scale in (1.0, 1.0 / factor):
                dyn, ctrl, traj, x0 = ch6_loop(initial, options, static)
                res = simulate_continuous(dyn, ctrl, traj, x0, T, method=DEFAULT_METHOD["ch6"], rtol=rtol * scale,
                                          atol=rtol * ATOL_PER_RTOL["ch6"] * scale, record_interval=0.01,
                                          limits=None)
                ms.append(ch6_metrics(res, ctrl))
            row = {"kind": "ch6reading", "label": label, "initial": initial, "options": options, "static": static,
                   "base": ms[0], "tight": ms[1], "difference": metric_differences(ms[0], ms[1]),
                   "same_status": ms[0]["status"] == ms[1]["status"]}
            if path is not None:
                _write_json(path, row)
            rows.append(row)
            b = row["base"]
            print(f"{label}, {initial}: {b['status']} trace R(1.67) {b.get('trace_R_mid')} end {b.get('trace_R_end')} "
                  f"[{b['wall_s']:.0f} s]", flush=True)
    return rows


def ch6_reading_table(rows) -> str:
    def cells(r, b, d):
        return [r["label"], r["initial"], _fmt(b.get("trace_R_mid"), 2), _fmt(b.get("trace_R_end"), 3),
                _fmt(max(b.get("a_rel_error_mid", [math.nan])), 3), _fmt(b.get("wrist_peak_abs_error_2s_deg"), 1),
                _fmt(d.get("trace_R_mid"), 2)]
    return _table(["reading", "set", "trace R (1.67 s)", "trace R (10 s)", "max rel. estimate error, 1.67 s",
                   "wrist peak abs e, t < 2 s (deg)", "converged: d trace R (1.67 s)"], rows, cells)


def ch5_rows(out: Path | None = None, deltas=CH5_DELTAS, cases=CH5_CASES, duration=None, **kw) -> list[dict]:
    rows = []
    max_nfev = kw.pop("max_nfev", 400_000)  # eq 5.60 at eta = 0: the solver's step collapses, stop it there
    for label, name in cases:
        for d in deltas:
            key = f"ch5-{name}-delta{d:g}" + ("" if duration is None else f"-{duration:g}s")
            row = run_row("ch5", name, [f"controller.eta_damping={d!r}"], out=out, key=key, duration=duration,
                          record_interval=CH5_RECORD, max_nfev=max_nfev, **kw)
            row["label"], row["delta"] = label, d
            rows.append(row)
            print(_ch5_line(row), flush=True)
    return rows


def ch6_rows(out: Path | None = None, duration=None, **kw) -> list[dict]:
    rows = []
    for label, name in CH6_RUNS:
        key = f"ch6-{name}" + ("" if duration is None else f"-{duration:g}s")
        row = run_row("ch6", name, out=out, key=key, duration=duration, **kw)
        row["label"] = label
        rows.append(row)
        b = row["base"]
        print(f"{name}: {b['status']} trace R(1.67) {b.get('trace_R_mid')} end {b.get('trace_R_end')} "
              f"[{b['wall_s']:.0f} s]", flush=True)
    return rows


def paper_rows(out: Path | None = None, duration=None, **kw) -> list[dict]:
    rows = []
    for label, name, variant, sets in PAPER_RUNS:
        key = (f"paper-{name}" + (f"-{variant}" if variant else "") + ("-nobound" if sets else "")
               + ("" if duration is None else f"-{duration:g}s"))
        row = run_row("paper", name, sets, variant=variant, out=out, key=key, duration=duration, **kw)
        row["label"] = label
        rows.append(row)
        b = row["base"]
        print(f"{label}: {b['status']} {b['message']} peak tau {b.get('peak_abs_torque')} [{b['wall_s']:.0f} s]",
              flush=True)
    return rows


# ---------------------------------------------------------------------------------------------- tables
def _fmt(x, nd=3):
    if x is None:
        return "-"
    if isinstance(x, str):
        return x
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_fmt(v, nd) for v in x) + "]"
    if not math.isfinite(x):
        return str(x)
    if x != 0 and (abs(x) >= 1e4 or abs(x) < 10 ** -(nd)):
        return f"{x:.{max(nd - 1, 1)}e}"
    return f"{x:.{nd}f}".rstrip("0").rstrip(".") if "." in f"{x:.{nd}f}" else f"{x:.{nd}f}"


def _status(b: dict) -> str:
    if b["status"] == "ok":
        return "ok"
    return f"{b['status']} at {b['t_stop']:.3f} s"


def _ch5_line(row) -> str:
    b = row["base"]
    return (f"{row['label']}, delta = {row['delta']:g}: {_status(b)}; final e {_fmt(b.get('final_error_deg'), 3)} deg; "
            f"peak |u3| {_fmt(b.get('peak_u3'), 0)}; conv {_fmt(row['difference'].get('final_error_deg'), 2)} deg "
            f"[{b['wall_s']:.0f} s]")


def _table(header: list[str], rows, cells) -> str:
    """A Markdown table: ``header``, then ``cells(row, row["base"], row["difference"])`` per row."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cells(r, r["base"], r.get("difference", {}))) + " |" for r in rows]
    return "\n".join(lines)


def ch5_table(rows) -> str:
    def cells(r, b, d):
        ok = b["status"] == "ok"
        late = b.get("max_abs_error_after_2s_deg")
        return [r["label"], f"{r['delta']:g}", _status(b), _fmt(b.get("final_error_deg"), 3) if ok else "-",
                _fmt(late[:3], 2) if late is not None and ok else "-",
                f"{_fmt(b.get('peak_u3'), 0)} at {_fmt(b.get('t_peak_u3'), 3)}", _fmt(b.get("min_eta_sq"), 2),
                f"{_fmt(d.get('final_error_deg'), 2)}, {_status(r['tight'])}" if ok else _status(r["tight"])]
    return _table(["run", "delta", "status", "final theta - theta_r (deg), joints 1-6",
                   "max abs e after 2 s (deg), joints 1-3", "peak abs u3 (N m) at t (s)", "min eta'eta",
                   "converged (rtol/10): d final e (deg) or stop times"], rows, cells)


def ch6_table(rows) -> str:
    def cells(r, b, d):
        return [r["label"], _fmt(b.get("trace_R_mid"), 2), _fmt(b.get("trace_R_end"), 3), _fmt(b.get("diag_R_mid"), 2),
                f"{_fmt(max(b.get('a_rel_error_mid', [math.nan])), 3)} / "
                f"{_fmt(max(b.get('a_rel_error_end', [math.nan])), 4)}",
                _fmt(b.get("wrist_peak_abs_error_2s_deg"), 1), _fmt(b.get("wrist_overshoot_2s_deg"), 1),
                f"{_fmt(d.get('trace_R_mid'), 2)} / {_fmt(d.get('trace_R_end'), 2)}"]
    return _table(["run", "trace R (1.67 s)", "trace R (end)", "diag R (1.67 s)",
                   "max rel. estimate error (1.67 s) / (end)", "wrist peak abs e, t < 2 s (deg)",
                   "wrist overshoot (deg)", "converged: d trace R (1.67 s) / (end)"], rows, cells)


def paper_table(rows) -> str:
    def cells(r, b, d):
        return [r["label"], _status(b), _fmt(b.get("peak_abs_torque"), 3), _fmt(b.get("max_abs_error_deg"), 3),
                _fmt(b.get("final_error_deg"), 3), _fmt(b.get("late_amplitude_deg"), 3), _fmt(b.get("max_abs_beta"), 3),
                _fmt(b.get("max_tip_error_m"), 4), _fmt(d.get("max_abs_error_deg"), 2)]
    return _table(["run", "status", "peak abs torque (N m)", "max abs e (deg)", "final e (deg)",
                   "late amplitude (deg)", "max abs beta (m)", "max tip error (m)", "converged: d max e (deg)"],
                  rows, cells)


def cached_rows(out: Path, prefix: str) -> list[dict]:
    """Every cached row whose key starts with ``prefix`` (labels and deltas restored)."""
    rows = []
    labels = {name: label for label, name in CH5_CASES}
    labels.update({name: label for label, name in CH6_RUNS})
    for f in sorted(Path(out).glob(f"{prefix}*.json")):
        row = json.loads(f.read_text())
        row["key"] = f.stem
        if row["kind"] == "ch5":
            row["label"] = labels[row["scenario"]]
            row["delta"] = float(row["sets"][0].split("=", 1)[1])
        elif row["kind"] == "ch6":
            row["label"] = labels[row["scenario"]]
        else:
            row["label"] = next(lab for lab, n, v, st in PAPER_RUNS
                                if n == row["scenario"] and v == row["variant"] and list(st) == row["sets"])
        rows.append(row)
    return rows


def speed_table(rows) -> str:
    def cells(r, b, d):
        suffix = f", delta = {r['delta']:g}" if r["kind"] == "ch5" else ""
        return [f"{r['label']}{suffix}", f"{b['method']}, {b['rtol']:g}", _status(b), f"{b['t_stop']:.3g}",
                f"{b['wall_s']:.1f}", f"{b['wall_per_sim_s']:.2f}", str(b["nfev"])]
    return _table(["run", "method, rtol", "status", "simulated s", "wall s", "wall s per simulated s", "RHS calls"],
                  rows, cells)


def doc_tables(out: Path) -> dict[str, str]:
    """The tables of docs/continuous-reference.md from the cached rows: ``ch5``, ``ch6``, ``ch6_readings``,
    ``paper`` and ``speed``."""
    ch5 = cached_rows(out, "ch5-")
    order = {n: i for i, (_, n) in enumerate(CH5_CASES)}
    ch5.sort(key=lambda r: (order[r["scenario"]], r["delta"]))
    ch6 = cached_rows(out, "ch6-")
    paper = cached_rows(out, "paper-")
    porder = {(n, v, tuple(st)): i for i, (_, n, v, st) in enumerate(PAPER_RUNS)}
    paper.sort(key=lambda r: porder[(r["scenario"], r["variant"], tuple(r["sets"]))])
    readings = [json.loads(f.read_text()) for f in sorted(Path(out).glob("ch6reading-*.json"))]
    return {"ch5": ch5_table(ch5), "ch6": ch6_table(ch6), "ch6_readings": ch6_reading_table(readings),
            "paper": paper_table(paper),
            "speed": speed_table([r for r in ch5 if r["delta"] == 1e-2] + ch6 + paper)}


def run_main(argv=None) -> int:  # pragma: no cover - a small driver
    """``python3 -m harness.studies.continuous_study run SCENARIO [--set k=v]... [--variant V] [--method M]
    [--rtol R] [--atol A] [--duration T] [--converged]``: one scenario under the continuous reference."""
    ap = argparse.ArgumentParser(prog="python3 -m harness.studies.continuous_study run", description=run_main.__doc__)
    ap.add_argument("scenario")
    ap.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--variant", default=None)
    ap.add_argument("--method", default="LSODA", choices=METHODS)
    ap.add_argument("--rtol", type=float, default=1e-6)
    ap.add_argument("--atol", type=float, default=None, help="default: rtol / 1000")
    ap.add_argument("--duration", type=float, default=None)
    ap.add_argument("--converged", action="store_true", help="also run at tolerances / 10 and compare")
    args = ap.parse_args(argv)
    prepared = prepare(args.scenario, args.sets, variant=args.variant)
    atol = args.rtol * 1e-3 if args.atol is None else args.atol
    kw = dict(method=args.method, duration=args.duration)
    conv = scenario_converged(prepared, rtol=args.rtol, atol=atol, **kw) if args.converged else None
    res = conv.base if conv is not None else scenario_run(prepared, rtol=args.rtol, atol=atol, **kw)
    err = np.degrees(res.tracking_error)
    print(f"{args.scenario}: {res.status} {res.message} (t = {res.time[-1]:.6g} s, {res.method}, rtol {res.rtol:g}, "
          f"atol {res.atol:g}; {res.nfev} calls, {res.wall:.1f} s wall, {res.speed():.2f} s per simulated s)")
    print("final theta - theta_r (deg):", np.array2string(err[-1], precision=4))
    print("max |theta - theta_r| (deg):", np.array2string(np.max(np.abs(err), axis=0), precision=4))
    print("peak |u| (N m):", np.array2string(np.nanmax(np.abs(res.torque), axis=0), precision=4))
    if conv is not None:
        print("converged:", conv.summary())
    return 0


def main(argv=None) -> int:  # pragma: no cover - a study driver
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["run"]:
        return run_main(argv[1:])
    ap = argparse.ArgumentParser(prog="python3 -m harness.studies.continuous_study", description=__doc__.split("\n")[0])
    ap.add_argument("which", choices=("ch5", "ch6", "ch6-readings", "paper", "all", "tables"))
    ap.add_argument("--out", default="out/continuous", help="folder of the per-run JSON files")
    ap.add_argument("--rtol", type=float, default=None)
    ap.add_argument("--duration", type=float, default=None, help="shorten every run (s)")
    ap.add_argument("--deltas", default=None, help="comma-separated deltas (ch5)")
    ap.add_argument("--cases", default=None, help="comma-separated scenario names (ch5)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.which == "tables":  # the cached rows only, as the doc shows them
        for name, table in doc_tables(out).items():
            print(f"### {name}\n\n{table}\n")
        return 0
    kw = {"rtol": args.rtol, "duration": args.duration}
    if args.which in ("ch5", "all"):
        deltas = CH5_DELTAS if args.deltas is None else tuple(float(x) for x in args.deltas.split(","))
        cases = CH5_CASES if args.cases is None else tuple(c for c in CH5_CASES if c[1] in args.cases.split(","))
        print(ch5_table(ch5_rows(out, deltas=deltas, cases=cases, **kw)))
    if args.which in ("ch6", "all"):
        print(ch6_table(ch6_rows(out, **kw)))
    if args.which in ("ch6-readings", "all"):
        print(ch6_reading_table(ch6_reading_rows(out, duration=args.duration, rtol=args.rtol)))
    if args.which in ("paper", "all"):
        print(paper_table(paper_rows(out, **kw)))
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
