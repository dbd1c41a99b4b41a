"""A run's ``summary.json`` (its metrics) and how it is made from the recorded time series (the run's
``results.csv`` is :class:`harness.engine.timeseries.TimeSeries` on disk).

``summary.json`` (design §3.6), a JSON object; lists are per joint / vibratory coordinate / motor, and
a value that is not finite is written as null:

* ``scenario``, ``variant`` (null without variants), ``status`` (``ok`` | ``diverged`` | ``interrupted`` | ``error``),
  ``message``, ``t_end`` (s, where the run stopped), ``steps``, ``wall_s``, ``rtf`` (simulated s per wall s);
  ``signal`` (``SIGTERM``...) when a signal interrupted the run;
* ``rows``: the data rows of results.csv (the file is complete when it holds that many), ``recorded_until``
  (s): the time of the last row, which every metric below covers (null metrics and a note when no row
  after t_0 was recorded);
* ``rms_tracking_error_deg``, ``max_tracking_error_deg``: theta - theta_ref over the recorded samples (deg
  for revolute joints; prismatic ones would be in m);
* ``max_deflection``: max |beta_i| (m or rad, ``deflection_units``), ``max_voltage_V`` per motor (the
  controller's armature voltages), ``max_torque`` (the generalized torque u the controller asks for);
* adaptive controllers (Adaptive, NonAdaptive): ``estimation_stop_time_s`` and ``trace_R_at_stop`` (null
  while estimating), ``final_trace_R``, ``final_estimate`` (a = [m, m r, I_p], eq 6.14), ``true_payload`` (a of
  the plant's payload), ``final_estimate_error`` (final - true) and its norm;
* two-link arms: ``max_tip_line_deviation_m`` (distance of the tool point from the task line y = 0.268 x + 0.5);
  ``max_tip_path_error_m``, ``rms_tip_path_error_m`` (distance from the desired tip, the rigid arm's tool point
  at theta_ref(t): the eq-28 joint path itself bows off the line, so this is the tracking error at the tip);
* settings: ``robot``, ``controller``, ``base_step``, ``duration``, ``update_mode``, ``update_interval``,
  ``algorithm``, ``record_interval``, ``sets`` (the --set overrides), ``source``, ``description``, ``interface``
  (``cs`` | ``me``), ``plant_backend`` (the dynamics kernel the plant FMU ran, from its ``backend_used``
  output: ``lagrange`` | ``rnea`` | ``pinocchio``; null when not recorded); on the Model Exchange path also ``solver``, ``rtol``, ``atol`` and ``solver_stats`` (right-hand
  sides, Jacobians, LU decompositions, segments, events); and ``notes``, ``warnings`` (the system's validation
  warnings), ``files``.

With variants the top-level summary has the same keys, each a mapping variant -> value (``status`` is the
worst of them, ``t_end`` the smallest, ``wall_s`` the sum), plus ``variants`` (their names).
"""
from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from fmus.catalog import BACKENDS, desired_tip, payload_parameters, task_line
from harness.engine.files import write_atomic
from harness.engine.signals import signal_name
from harness.engine.timeseries import TimeSeries

__all__ = ["summarize", "write_summary", "read_summary", "combine", "true_payload", "SUMMARY_KEYS", "ADAPTIVE_KEYS"]

SUMMARY_KEYS = ("scenario", "status", "message", "t_end", "wall_s", "rtf", "rms_tracking_error_deg",
                "max_tracking_error_deg", "max_deflection", "max_voltage_V")
"""Keys every summary.json has (design §3.6)."""
ADAPTIVE_KEYS = ("estimation_stop_time_s", "trace_R_at_stop", "final_estimate", "final_estimate_error")
"""Keys a summary of an adaptive (or non-adaptive Ch. 6) controller adds."""

_STATUS_ORDER = {"ok": 0, "diverged": 1, "interrupted": 2, "error": 3}


# ------------------------------------------------------------------------------------------------ JSON
def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, np.ndarray):
        return _clean(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    if isinstance(x, Path):
        return str(x)
    return x


def write_summary(summary: Mapping[str, Any], path: str | os.PathLike) -> Path:
    """summary.json, complete or not at all (harness/engine/files.py)."""
    return write_atomic(path, json.dumps(_clean(dict(summary)), indent=1, allow_nan=False) + "\n")


def read_summary(path: str | os.PathLike) -> dict[str, Any]:
    return json.loads(Path(path).read_text(encoding="utf-8"))


# ------------------------------------------------------------------------------------------------ metrics
def true_payload(prepared) -> np.ndarray:
    """a = [m, m r, I_p] (eq 6.14) of the plant's payload parameters in the run (fmus.catalog)."""
    return payload_parameters(prepared.value("plant", "payload_mass"), prepared.vector("plant", "payload_com"),
                              prepared.vector("plant", "payload_inertia"))


def _stopped(x: float) -> float | None:
    return None if (x is None or not math.isfinite(x) or x < 0) else float(x)


def _tracking(prepared, s: TimeSeries) -> dict[str, Any]:
    """RMS, peak and final theta - theta_ref per joint (deg for revolute joints), None without a reference."""
    nt = prepared.n_theta
    theta_names = [f"plant.theta[{j + 1}]" for j in range(nt)]
    ref_names = [f"trajectory.theta_ref[{j + 1}]" for j in range(nt)]
    if not (len(s) and all(r in s for r in ref_names)):
        return dict.fromkeys(("rms_tracking_error_deg", "max_tracking_error_deg", "final_tracking_error_deg"))
    scale = np.array([180.0 / math.pi if u == "rad" else 1.0 for u in prepared.theta_units])
    err = (s.matrix(theta_names) - s.matrix(ref_names)) * scale
    return {"rms_tracking_error_deg": np.sqrt(np.mean(err ** 2, axis=0)),
            "max_tracking_error_deg": np.max(np.abs(err), axis=0), "final_tracking_error_deg": err[-1]}


def _peaks(prepared, s: TimeSeries) -> dict[str, Any]:
    """Peak deflection per vibratory coordinate, peak armature voltage per motor, peak torque per joint."""
    n, nt, nb = len(s), prepared.n_theta, prepared.n_beta
    beta_names = [f"plant.beta[{i + 1}]" for i in range(nb)]
    v_names = [f"controller.voltage[{j + 1}]" for j in range(nt)]
    u_names = [f"controller.torque[{j + 1}]" for j in range(nt)]
    return {
        "max_deflection": np.max(np.abs(s.matrix(beta_names)), axis=0) if n and nb else [],
        "deflection_units": list(prepared.beta_units),
        "max_voltage_V": (np.max(np.abs(s.matrix(v_names)), axis=0)
                          if n and prepared.has_motors and all(v in s for v in v_names) else []),
        "max_torque": np.max(np.abs(s.matrix(u_names)), axis=0) if n and all(u in s for u in u_names) else None,
    }


def _estimation(prepared, s: TimeSeries) -> dict[str, Any]:
    """Adaptive controllers: when estimation stopped, trace R, the final estimate and its error."""
    if not prepared.adaptive:
        return {}
    out: dict[str, Any] = {}
    a_names = [f"controller.payload_estimate[{k}]" for k in range(1, 11)]
    true = true_payload(prepared)
    if len(s) and all(a in s for a in a_names):
        final = s.matrix(a_names)[-1]
        out["estimation_stop_time_s"] = _stopped(float(s["controller.estimation_stop_time"][-1]))
        out["trace_R_at_stop"] = _stopped(float(s["controller.trace_R_at_stop"][-1]))
        out["final_trace_R"] = float(s["controller.trace_R"][-1])
        out["final_estimate"] = final
        out["final_estimate_error"] = final - true
        out["final_estimate_error_norm"] = float(np.linalg.norm(final - true))
    else:
        for k in ADAPTIVE_KEYS + ("final_trace_R", "final_estimate_error_norm"):
            out[k] = None
    out["true_payload"] = true
    return out


def _tip_line(prepared, s: TimeSeries) -> dict[str, Any]:
    """Two-link arms: the largest distance of the tool point from the task line."""
    task = task_line(prepared.scenario.robot)
    if task is None or not len(s) or "plant.tip_position[1]" not in s:
        return {}
    d = task.distance(s["plant.tip_position[1]"], s["plant.tip_position[2]"])
    out = {"max_tip_line_deviation_m": float(np.max(np.abs(d)))}
    refs = [f"trajectory.theta_ref[{j + 1}]" for j in range(prepared.n_theta)]
    if all(r in s for r in refs):
        # the desired tip: the rigid arm's tool point at theta_ref(t) (eq 28's joint path, which itself bows
        # off the straight line: the tip error is measured against it, issue 15 item 5)
        e = tip_path_error(prepared.scenario.robot, s.matrix(refs), s.matrix(["plant.tip_position[1]",
                                                                             "plant.tip_position[2]"]))
        out["max_tip_path_error_m"] = float(np.max(e))
        out["rms_tip_path_error_m"] = float(np.sqrt(np.mean(e ** 2)))
    return out


def tip_path_error(robot: str, theta_ref: np.ndarray, tip_xy: np.ndarray) -> np.ndarray:
    """Distance (m) of the tool point (x, y per row) from the desired tip, the rigid arm's tool point at the
    reference angles of the same row (fmus.catalog.desired_tip)."""
    want = desired_tip(robot, theta_ref)[:, :2]
    return np.linalg.norm(np.asarray(tip_xy, dtype=float) - want, axis=1)


_METRICS = (_tracking, _peaks, _estimation, _tip_line)


def _combine_pieces(parts: list[tuple[int, dict[str, Any]]]) -> dict[str, Any]:
    """The metrics of a whole run from those of its consecutive pieces ((rows, metrics) each): ``max_*``
    the largest of the pieces' (element by element), ``rms_*`` the root of the row-weighted mean square,
    anything else (final values, estimation times, units) the last piece's."""
    out = dict(parts[-1][1])
    for key in out:
        values = [(n, m.get(key)) for n, m in parts if m.get(key) is not None]
        if not values or not (key.startswith("max_") or key.startswith("rms_")):
            continue
        arrays = [(n, np.asarray(v, dtype=float)) for n, v in values]
        if key.startswith("max_"):
            out[key] = np.max([a for _, a in arrays], axis=0)
        else:
            total = sum(n for n, _ in arrays)
            out[key] = np.sqrt(sum(n * a ** 2 for n, a in arrays) / total)
    return out


def _metrics(prepared, s: TimeSeries, csv: Path | None) -> dict[str, Any]:
    """Every metric over the recorded rows: on the series, or, when the recorder kept only every
    ``stride``-th row of a long run in memory, on results.csv read piece by piece (bounded memory)."""
    if s.stride > 1 and csv is not None:
        parts = [(len(piece), {k: v for part in _METRICS for k, v in part(prepared, piece).items()})
                 for piece in TimeSeries.iter_csv(csv)]
        if parts:
            return _combine_pieces(parts)
    return {k: v for part in _METRICS for k, v in part(prepared, s).items()}


_NO_DATA_KEYS = ("rms_tracking_error_deg", "max_tracking_error_deg", "final_tracking_error_deg", "max_deflection",
                 "max_voltage_V", "max_torque", "estimation_stop_time_s", "trace_R_at_stop", "final_trace_R",
                 "final_estimate", "final_estimate_error", "final_estimate_error_norm", "max_tip_line_deviation_m",
                 "max_tip_path_error_m", "rms_tip_path_error_m")
"""Metrics that say something about the run after t_0, null when no row after t_0 was recorded."""


def _plant_backend(series) -> str | None:
    """The kernel named by the plant's ``backend_used`` output in the last row (None if not recorded)."""
    name = "plant.backend_used"
    if name not in series.names or not len(series):
        return None
    code = series[name][-1]
    return BACKENDS[int(code)] if math.isfinite(code) and 0 <= code < len(BACKENDS) else None


def summarize(prepared, series, result, status: str, message: str, csv: str | os.PathLike | None = None) -> dict[str, Any]:
    """The summary of one run (see the module docstring). ``csv``: its results.csv (read back when the
    series in memory is a thinned copy of a long run).

    The metrics are computed on what was recorded (``recorded_until`` says up to when); a run that stopped
    before its first row after t_0 has them null, with a note saying why, never the zeros of t_0 alone."""
    sc = prepared.scenario
    s = series if series is not None else TimeSeries([], [], np.zeros((0, 0)))
    out: dict[str, Any] = {
        "scenario": sc.name, "variant": sc.variant, "status": status, "message": message,
        "t_end": result.t_end, "steps": result.steps, "wall_s": result.wall_s, "rtf": result.rtf,
    }
    signum = getattr(result.error, "signum", None)
    if status == "interrupted" and signum is not None:
        out["signal"] = signal_name(signum)
    out.update(_metrics(prepared, s, Path(csv) if csv is not None else None))
    notes = list(prepared.notes)
    last = float(s.times[-1]) if len(s) else None
    out["rows"] = result.rows if result.rows is not None else len(s)
    out["recorded_until"] = last
    start = prepared.system.start_time
    if last is None or (last <= start and result.t_end > start):
        for k in _NO_DATA_KEYS:
            if k in out:
                out[k] = None
        notes.append(f"no row was recorded after t = {start:g} s (the run stopped at t = {result.t_end:.6g} s, "
                     f"the recording interval is {sc.record_interval:g} s): the metrics are null")
    out.update({
        "robot": sc.robot, "controller": sc.controller, "base_step": sc.base_step, "duration": sc.duration,
        "record_interval": sc.record_interval, "update_mode": sc.update_mode,
        "update_interval": sc.update_interval, "algorithm": sc.algorithm, "sets": list(sc.sets),
        "source": sc.source, "description": sc.description,
        "notes": notes, "warnings": list(result.warnings or prepared.warnings),
        "interface": sc.interface, "plant_backend": _plant_backend(s),
    })
    if sc.interface == "me":  # the Model Exchange path: how the one ODE was integrated, and at what cost
        out.update({"solver": sc.solver.method, "rtol": sc.solver.rtol, "atol": sc.solver.atol_value,
                    "solver_stats": dict(getattr(result, "stats", None) or {})})
    return _clean(out)


def combine(scenario, summaries: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The top-level summary of a scenario with variants: every key as variant -> value."""
    names = list(summaries)
    keys: list[str] = []
    for s in summaries.values():
        keys += [k for k in s if k not in keys]
    out: dict[str, Any] = {"scenario": scenario.name, "variants": names}
    worst = max((s["status"] for s in summaries.values()), key=lambda x: _STATUS_ORDER.get(x, 4))
    out["status"] = worst
    msgs = [f"{n}: {s['message']}" for n, s in summaries.items()]
    out["message"] = "ok" if worst == "ok" else "; ".join(m for m in msgs if not m.endswith(": ok"))
    ends = [s["t_end"] for s in summaries.values() if s.get("t_end") is not None]
    out["t_end"] = min(ends) if ends else None
    out["wall_s"] = float(sum(s.get("wall_s") or 0.0 for s in summaries.values()))
    simulated = sum((s.get("t_end") or 0.0) for s in summaries.values())
    out["rtf"] = simulated / out["wall_s"] if out["wall_s"] > 0 else None
    for k in keys:
        if k in out or k in ("scenario", "variant", "files"):
            continue
        out[k] = {n: s.get(k) for n, s in summaries.items()}
    out["per_variant"] = {n: s.get("status") for n, s in summaries.items()}
    return _clean(out)
