"""The continuous loop the update-rate study is measured against (issue "Fidelity II", What to build 2).

The sweep (harness.studies.update_study) runs the §6.6 adaptive controller (rho = 1e-6, R(0) = 1e4 I,
termination at a trace R decrease < 0.5 per update, L4790) and the CTC baseline sampled at 1-100 ms. Its
baseline is the same controller, same arm, same start and the same settings, evaluated *continuously*: the
converged continuous reference of Fidelity I (harness.reference.continuous.scenario_run; plant, motors and
controller in one ODE, LSODA at rtol 1e-6), so a row's difference from it is the hold's doing alone (the
sampled path integrates the estimator's regression integrals inside the plant, so it is not the integration).

One reading is needed and stated: a continuous controller has no update step at which to check "a decrease
< 0.5 over one update step" (L4790), so the baseline checks it every 10 ms, the report's own update step
(adaptive-ch6.md §5.2, §5.3: "0.5 per 10 ms"); the sweep's rule stays per *its* update (update_study).

:func:`baseline_row` computes a baseline once per settings and caches it as ``<out>/baseline/<key>.json``
(complete or absent); :func:`difference_rows` gives every sweep row's difference from its controller's
baseline, :func:`write_tables` the CSV and Markdown table.
"""
from __future__ import annotations

import csv
import io
import json
import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from harness.engine.files import write_atomic

__all__ = ["T_MID", "BASELINE_RTOL", "BASELINE_EVENT_INTERVAL", "COMPARED", "baseline_sets", "baseline_row",
           "row_from_continuous", "trace_at", "difference_rows", "write_tables", "comparison_md"]

T_MID = 1.67
"""s: "within the first 1.67 s" (L4466), where the report reads trace R of its continuous runs."""
BASELINE_RTOL = 1e-6
"""The continuous reference's rtol (atol = rtol / 1000), the tolerance docs/continuous-reference.md shows
converged for these runs (trace R at 1.67 s to 3e-5 against rtol / 10)."""
BASELINE_EVENT_INTERVAL = 0.01
"""s: where the continuous baseline checks the termination rule (the report's 10 ms update step, L4790)."""
BASELINE_METHOD = "LSODA"  # 229 states: LSODA stays in its non-stiff mode (continuous_study.DEFAULT_METHOD)

COMPARED = (("rms_err_deg", "RMS err (deg)"), ("peak_err_deg", "peak err (deg)"),
            ("estimation_stop_time_s", "stop time (s)"), ("trace_R_mid", "trace R (1.67 s)"),
            ("trace_R_at_stop", "trace R at stop"), ("final_trace_R", "final trace R"),
            ("final_estimate_error_norm", "final estimate error"))
"""(row key, heading) of the quantities the comparison gives per interval (adaptive-ch6.md §8 claims 9, 15,
16 and §5.3's sweep list)."""


_CTC_TOML = '''name = "ch6-6link-ctc"
description = "Ch. 6 six-link arm, computed-torque baseline (controller FMU defaults) for the update-rate study"
source = "update-rate study baseline (adaptive-ch6.md sec. 5.3)"
robot = "ch6-6link"
controller = "CTC"
base_step = 1e-3
duration = 10.0
update_mode = "B"

[bounds]
tracking_error_deg = 90.0
deflection = 0.1
'''


def ctc_scenario_file(folder: str | os.PathLike) -> Path:
    """The CTC baseline as a scenario file (written into ``folder``, the scenario list is not edited)."""
    p = Path(folder) / "ch6-6link-ctc.toml"
    p.parent.mkdir(parents=True, exist_ok=True)
    if not p.exists() or p.read_text() != _CTC_TOML:
        p.write_text(_CTC_TOML)
    return p


def baseline_sets(controller: str, duration: float) -> tuple[str, list[str]]:
    """(scenario, ``--set`` overrides) of the continuous baseline of ``controller`` ("Adaptive": the §6.6
    run ch6-6link-100hz-zero on the Model Exchange twins, update mode B at the base step = the continuous law,
    no parameter hold; "CTC": the sweep's CTC scenario, whose law has no events)."""
    if controller == "Adaptive":
        return "ch6-6link-100hz-zero", ["interface=me", "update_mode=B", "update_interval=0.001",
                                        f"controller.event_interval={BASELINE_EVENT_INTERVAL!r}",
                                        f"duration={float(duration)!r}"]
    if controller == "CTC":
        return "ch6-6link-ctc", [f"duration={float(duration)!r}"]
    raise ValueError(f"controller: expected 'Adaptive' or 'CTC' for the continuous baseline, got {controller!r}")


def trace_at(times, trace, t: float) -> float | None:
    """trace R at the record nearest t (None when the run ended before t or has no trace)."""
    times = np.asarray(times, dtype=float)
    if trace is None or not len(times) or times[-1] < t - 1e-9:
        return None
    return float(np.asarray(trace, dtype=float)[int(np.argmin(np.abs(times - t)))])


def row_from_continuous(res, controller, a_true=None) -> dict[str, Any]:
    """The sweep row's quantities (update_study._row keys) of a continuous-reference run, plus trace R and
    diag R (the 10 per-parameter variances) at 1.67 s and at the stop (or the end)."""
    err = np.degrees(res.tracking_error)
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    row: dict[str, Any] = {
        "status": res.status, "t_end": float(res.time[-1]) if len(res.time) else None,
        "rms_err_deg": float(np.sqrt(np.mean(rms ** 2))),
        "peak_err_deg": float(np.max(np.abs(err))),
        "peak_deflection": float(np.max(np.abs(res.beta))) if res.beta.size else None,
        "peak_voltage_V": float(np.nanmax(np.abs(res.voltage))) if res.voltage is not None else None,
        "final_err_deg": float(np.max(np.abs(err[-1]))),
        "message": res.message,
    }
    est = getattr(controller, "estimation_summary", None)
    if est is None or not res.xc.shape[1]:
        row.update({k: None for k in ("final_estimate_error_norm", "estimation_stop_time_s", "trace_R_at_stop",
                                      "final_trace_R", "trace_R_mid", "diag_R_mid", "diag_R_stop")})
        return row
    xc_end = res.xc[-1]
    s = controller.estimation_summary(xc_end, a_true)
    traces = [controller.trace_R(x) for x in res.xc]
    row.update({
        "final_estimate_error_norm": (float(np.linalg.norm(s["final_estimate_error"]))
                                      if "final_estimate_error" in s else None),
        "estimation_stop_time_s": s["estimation_stop_time_s"], "trace_R_at_stop": s["trace_R_at_stop"],
        "final_trace_R": float(s["trace_R"]), "trace_R_mid": trace_at(res.time, traces, T_MID),
    })
    i_mid = None if row["trace_R_mid"] is None else int(np.argmin(np.abs(res.time - T_MID)))
    row["diag_R_mid"] = None if i_mid is None else np.diag(controller.covariance(res.xc[i_mid])).tolist()
    row["diag_R_stop"] = np.diag(controller.covariance(xc_end)).tolist()  # R is frozen after a stop
    return row


def baseline_row(out_dir, controller: str, duration: float, *, rtol: float = BASELINE_RTOL,
                 reuse: bool = True, build_dir=None) -> dict[str, Any]:
    """The continuous baseline of ``controller`` over ``duration`` s: computed, or read from
    ``out_dir/baseline/<key>.json`` when that file holds the same settings and ``reuse``."""
    from harness.reference.ch6_readings import CH6_PAYLOAD_TRUE
    from harness.reference.continuous import scenario_run
    from harness.reference.monolithic import reference_controller
    from harness.studies.continuous_study import prepare

    name, sets = baseline_sets(controller, duration)
    settings = {"controller": controller, "scenario": name, "sets": sets, "method": BASELINE_METHOD,
                "rtol": rtol, "atol": rtol * 1e-3, "event_interval": BASELINE_EVENT_INTERVAL}
    path = Path(out_dir) / "baseline" / f"continuous-{controller.lower()}-{float(duration):g}s.json"
    if reuse and path.is_file():
        try:
            old = json.loads(path.read_text())
        except ValueError:
            old = None
        if old is not None and old.get("settings") == settings:
            return old["row"]
    if controller == "CTC":
        name = str(ctc_scenario_file(Path(out_dir) / "scenarios"))
    prepared = prepare(name, sets, build_dir)
    ctrl = reference_controller(prepared)
    res = scenario_run(prepared, method=BASELINE_METHOD, rtol=rtol, atol=rtol * 1e-3, controller=ctrl,
                       record_interval=0.01)
    row = row_from_continuous(res, ctrl, CH6_PAYLOAD_TRUE)
    row.update({"controller": controller, "mode": "continuous", "interval_ms": 0, "applicable": True,
                "stable": res.status == "ok"})
    write_atomic(path, json.dumps({"settings": settings, "row": row}, indent=1, default=float))
    return row


def _d(a, b):
    ok = lambda x: isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)  # noqa: E731
    return a - b if ok(a) and ok(b) else None


def difference_rows(rows: Sequence[dict], baselines: dict[str, dict]) -> list[dict]:
    """Per sweep row: its key, status, and for each of :data:`COMPARED` the value and the difference from
    its controller's continuous baseline (``d_<key>``; None where either is missing). The baselines come
    first, marked ``mode = "continuous"``."""
    out = []
    for ctrl, b in baselines.items():
        r = {"controller": ctrl, "mode": "continuous (baseline)", "interval_ms": 0, "status": b.get("status")}
        for k, _ in COMPARED:
            r[k], r[f"d_{k}"] = b.get(k), (0.0 if isinstance(b.get(k), (int, float)) else None)
        out.append(r)
    for row in rows:
        b = baselines.get(row["controller"])
        r = {"controller": row["controller"], "mode": row["mode"], "interval_ms": row["interval_ms"],
             "status": row["status"]}
        for k, _ in COMPARED:
            r[k] = row.get(k)
            r[f"d_{k}"] = None if b is None or not row.get("applicable", True) else _d(row.get(k), b.get(k))
        out.append(r)
    return out


def _f(x, d=4) -> str:
    if x is None:
        return "—"
    if isinstance(x, float):
        return f"{x:+.{d}g}" if d < 0 else f"{x:.{d}g}"
    return str(x)


def comparison_md(diff: Sequence[dict]) -> list[str]:
    """The Markdown table: per interval and mode, each quantity as "value (difference)"; the baseline rows
    marked."""
    head = ["controller", "mode", "update interval", "status"] + [h for _, h in COMPARED]
    L = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in diff:
        base = str(r["mode"]).startswith("continuous")
        cells = [r["controller"], f"**{r['mode']}**" if base else r["mode"],
                 "continuous" if base else f"{r['interval_ms']} ms", str(r["status"])]
        for k, _ in COMPARED:
            v, d = r.get(k), r.get(f"d_{k}")
            cells.append(_f(v) if base or d is None else f"{_f(v)} ({d:+.3g})")
        L.append("| " + " | ".join(cells) + " |")
    return L


def write_tables(out_dir, diff: Sequence[dict]) -> tuple[Path, Path]:
    """``update_rate_vs_continuous.csv`` and ``.md`` in ``out_dir``, each complete or absent."""
    out = Path(out_dir)
    buf = io.StringIO()
    fields = list(diff[0]) if diff else ["controller"]
    w = csv.DictWriter(buf, fieldnames=fields)
    w.writeheader()
    w.writerows(diff)
    c = write_atomic(out / "update_rate_vs_continuous.csv", buf.getvalue())
    text = ["# Update interval against the continuous loop", "",
            "Each sampled row: value (its difference from the continuous baseline of the same controller and "
            "settings; harness/studies/update_baseline.py). The baseline rows are the continuous reference "
            f"(LSODA, rtol {BASELINE_RTOL:g}; termination checked every {BASELINE_EVENT_INTERVAL * 1e3:g} ms).", ""]
    m = write_atomic(out / "update_rate_vs_continuous.md", "\n".join(text + comparison_md(diff)) + "\n")
    return c, m
