"""Run outputs: ``results.csv`` (time series), ``summary.json`` (metrics) and their readers.

``results.csv``: one header line, then one row per recorded instant. The header holds ``time [s]`` and one
``INSTANCE.VARIABLE [UNIT]`` per column (the unit as the FMU declares it, SI: rad, rad/s, m, V, A, N.m...;
``[]`` when none), values with 17 significant digits (they read back bit for bit). Variable names contain
no spaces, so a column splits at its last ``" ["`` (:func:`read_results`).

``summary.json`` (design §3.6), a JSON object; lists are per joint / vibratory coordinate / motor, and
a value that is not finite is written as null:

* ``scenario``, ``variant`` (null without variants), ``status`` (``ok`` | ``diverged`` | ``interrupted`` | ``error``),
  ``message``, ``t_end`` (s, where the run stopped), ``steps``, ``wall_s``, ``rtf`` (simulated s per wall s);
* ``rms_tracking_error_deg``, ``max_tracking_error_deg``: theta - theta_ref over the recorded samples (deg
  for revolute joints; prismatic ones would be in m);
* ``max_deflection``: max |beta_i| (m or rad, ``deflection_units``), ``max_voltage_V`` per motor (the
  controller's armature voltages), ``max_torque`` (the generalized torque u the controller asks for);
* adaptive controllers (Adaptive, NonAdaptive): ``estimation_stop_time_s`` and ``trace_R_at_stop`` (null
  while estimating), ``final_trace_R``, ``final_estimate`` (a = [m, m r, I_p], eq 6.14), ``true_payload`` (a of
  the plant's payload), ``final_estimate_error`` (final - true) and its norm;
* two-link arms: ``max_tip_line_deviation_m`` (distance of the tool point from the task line y = 0.268 x + 0.5);
* settings: ``robot``, ``controller``, ``base_step``, ``duration``, ``update_mode``, ``update_interval``,
  ``algorithm``, ``record_interval``, ``sets`` (the --set overrides), ``source``, ``description``; and ``notes``,
  ``warnings`` (the system's validation warnings), ``files``.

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

__all__ = ["summarize", "write_results_csv", "read_results", "write_summary", "read_summary", "combine",
           "SUMMARY_KEYS", "ADAPTIVE_KEYS", "Series"]

SUMMARY_KEYS = ("scenario", "status", "message", "t_end", "wall_s", "rtf", "rms_tracking_error_deg",
                "max_tracking_error_deg", "max_deflection", "max_voltage_V")
"""Keys every summary.json has (design §3.6)."""
ADAPTIVE_KEYS = ("estimation_stop_time_s", "trace_R_at_stop", "final_estimate", "final_estimate_error")
"""Keys a summary of an adaptive (or non-adaptive Ch. 6) controller adds."""

_STATUS_ORDER = {"ok": 0, "diverged": 1, "interrupted": 2, "error": 3}


class Series:
    """Columns of a results.csv by name (``series["plant.theta[1]"]``), with ``names``, ``units``, ``time``."""

    def __init__(self, times, names, data, units=None):
        self.times = np.asarray(times, dtype=float)
        self.names = list(names)
        self.data = np.asarray(data, dtype=float).reshape(len(self.times), len(self.names))
        self.units = list(units) if units is not None else [None] * len(self.names)
        self._index = {n: i for i, n in enumerate(self.names)}

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.times
        try:
            return self.data[:, self._index[name]]
        except KeyError:
            raise KeyError(f"'{name}' was not recorded") from None

    def __contains__(self, name: str) -> bool:
        return name == "time" or name in self._index

    def __len__(self) -> int:
        return len(self.times)

    def unit(self, name: str) -> str | None:
        return self.units[self._index[name]]

    def matrix(self, names) -> np.ndarray:
        return np.column_stack([self[n] for n in names]) if names else np.zeros((len(self), 0))

    @classmethod
    def of(cls, ts) -> "Series":
        """From a harness.master.TimeSeries (or a Series)."""
        if isinstance(ts, Series):
            return ts
        units = ts.units if getattr(ts, "units", None) else None
        return cls(ts.times, ts.names, ts.data, units)


# ------------------------------------------------------------------------------------------------ CSV
def write_results_csv(series, path: str | os.PathLike) -> Path:
    s = Series.of(series)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    header = ["time [s]"] + [f"{n} [{u or ''}]" for n, u in zip(s.names, s.units)]
    table = np.column_stack([s.times, s.data]) if len(s) else np.zeros((0, 1 + len(s.names)))
    with open(path, "w", encoding="utf-8", newline="") as f:
        f.write(",".join(header) + "\n")
        np.savetxt(f, table, delimiter=",", fmt="%.17g")
    return path


def read_results(path: str | os.PathLike) -> Series:
    """A results.csv as a :class:`Series` (names and units from the header)."""
    path = Path(path)
    with open(path, encoding="utf-8") as f:
        header = f.readline().rstrip("\n").split(",")
    names, units = [], []
    for col in header:
        if col.endswith("]") and " [" in col:
            n, u = col.rsplit(" [", 1)
            names.append(n)
            units.append(u[:-1] or None)
        else:
            names.append(col)
            units.append(None)
    table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    if table.size == 0:
        table = np.zeros((0, len(names)))
    if names[0] != "time":
        raise ValueError(f"{path}: first column is {names[0]!r}, not time")
    return Series(table[:, 0], names[1:], table[:, 1:], units[1:])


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
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_clean(dict(summary)), indent=1, allow_nan=False) + "\n", encoding="utf-8")
    return path


def read_summary(path: str | os.PathLike) -> dict[str, Any]:
    return json.loads(Path(path).read_text(encoding="utf-8"))


# ------------------------------------------------------------------------------------------------ metrics
def _true_payload(prepared) -> np.ndarray:
    from controllers.regressor import body_to_params
    from plant.description import Body

    from fmus.runtime import inertia_matrix

    m = prepared.value("plant", "payload_mass")
    com = prepared.vector("plant", "payload_com")
    six = prepared.vector("plant", "payload_inertia")
    body = Body(mass=m, com=tuple(float(c) for c in com), inertia=tuple(map(tuple, inertia_matrix(six))))
    return np.asarray(body_to_params(body), dtype=float)


def _stopped(x: float) -> float | None:
    return None if (x is None or not math.isfinite(x) or x < 0) else float(x)


def summarize(prepared, series, result, status: str, message: str) -> dict[str, Any]:
    """The summary of one run (see the module docstring)."""
    sc = prepared.scenario
    s = Series.of(series) if series is not None else Series([], [], np.zeros((0, 0)))
    nt, nb = prepared.n_theta, prepared.n_beta
    out: dict[str, Any] = {
        "scenario": sc.name, "variant": sc.variant, "status": status, "message": message,
        "t_end": result.t_end, "steps": result.steps, "wall_s": result.wall_s, "rtf": result.rtf,
    }
    theta_names = [f"plant.theta[{j + 1}]" for j in range(nt)]
    ref_names = [f"trajectory.theta_ref[{j + 1}]" for j in range(nt)]
    n = len(s)
    scale = np.array([180.0 / math.pi if u == "rad" else 1.0 for u in prepared.theta_units])
    if n and all(r in s for r in ref_names):
        err = (s.matrix(theta_names) - s.matrix(ref_names)) * scale
        out["rms_tracking_error_deg"] = np.sqrt(np.mean(err ** 2, axis=0))
        out["max_tracking_error_deg"] = np.max(np.abs(err), axis=0)
        out["final_tracking_error_deg"] = err[-1]
    else:
        out["rms_tracking_error_deg"] = out["max_tracking_error_deg"] = out["final_tracking_error_deg"] = None
    beta_names = [f"plant.beta[{i + 1}]" for i in range(nb)]
    out["max_deflection"] = np.max(np.abs(s.matrix(beta_names)), axis=0) if n and nb else []
    out["deflection_units"] = list(prepared.beta_units)
    v_names = [f"controller.voltage[{j + 1}]" for j in range(nt)]
    out["max_voltage_V"] = (np.max(np.abs(s.matrix(v_names)), axis=0)
                            if n and prepared.has_motors and all(v in s for v in v_names) else [])
    u_names = [f"controller.torque[{j + 1}]" for j in range(nt)]
    out["max_torque"] = np.max(np.abs(s.matrix(u_names)), axis=0) if n and all(u in s for u in u_names) else None
    if prepared.adaptive:
        a_names = [f"controller.payload_estimate[{k}]" for k in range(1, 11)]
        true = _true_payload(prepared)
        if n and all(a in s for a in a_names):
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
    if sc.robot.startswith("twolink") and n and "plant.tip_position[1]" in s:
        from controllers.trajectory import straight_line_task

        task = straight_line_task()
        d = task.distance(s["plant.tip_position[1]"], s["plant.tip_position[2]"])
        out["max_tip_line_deviation_m"] = float(np.max(np.abs(d)))
    out.update({
        "robot": sc.robot, "controller": sc.controller, "base_step": sc.base_step, "duration": sc.duration,
        "record_interval": sc.record_interval, "update_mode": sc.update_mode,
        "update_interval": sc.update_interval, "algorithm": sc.algorithm, "sets": list(sc.sets),
        "source": sc.source, "description": sc.description,
        "notes": list(prepared.notes), "warnings": list(result.warnings or prepared.warnings),
    })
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
