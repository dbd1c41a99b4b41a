"""The flexible two-link study re-posed (Mishra 2022 §V; issue 15 item 3, issue 14): the runs at a 1 ms
exchange against the continuous reference, their convergence in the plant's internal step, and the
sensitivity to the two readings the paper leaves open (docs/flexible-twolink.md is written from its tables).

* ``convergence``: the co-simulated run (``interface = cs``, derivative hand-off, the plant's sdirk2) at an
  internal step of h = 1 ms, h/2 and h/4 over ``--duration``: final state, max / RMS tip error against the
  desired path, and the largest tip distance to the continuous reference (harness.reference.continuous,
  BDF at rtol 1e-8, atol 1e-10) over the common records;
* ``readings``: per controller and reading (start undeflected or at the static deflection: plant parameter
  ``static_start``; gravity on every coordinate or on the joints only: ``gravity_reading``), the 1 ms run
  and the continuous reference over the paper's duration: bounded?, max |beta|, tip error against the
  desired path (max, RMS), peak torques, wall time per simulated second.

``python3 -m harness.studies.flexible_study convergence|readings|all [--out DIR] [--duration T]`` runs a set
(each run cached as ``DIR/<key>.json``, written complete or not at all) and prints its tables.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Sequence

import numpy as np

from harness.reference.continuous import scenario_run
from harness.reference.flexible import desired_tips
from harness.runs.assembly import build_system
from harness.runs.run import run_scenario
from harness.runs.scenarios import load_scenario

CASES = (("CED", "twolink-flexible-ced"), ("CTC", "twolink-flexible-ctc"))
READINGS = (
    ("plane, static start", ("plant.gravity_reading=0", "plant.static_start=1")),
    ("plane, undeflected", ("plant.gravity_reading=0", "plant.static_start=0")),
    ("joints (static = undeflected)", ("plant.gravity_reading=1", "plant.static_start=1")),
)
STEPS = (1e-3, 5e-4, 2.5e-4)
REFERENCE = {"method": "BDF", "rtol": 1e-8, "atol": 1e-10}


def _records(path: Path) -> dict[str, np.ndarray]:
    """results.csv as {column base name (unit dropped): values}."""
    with open(path) as fh:
        header = [h.rsplit(" [", 1)[0] for h in fh.readline().rstrip("\n").split(",")]
    values = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: values[:, k] for k, h in enumerate(header)}


def _columns(rec: dict[str, np.ndarray], base: str) -> np.ndarray:
    names = sorted((k for k in rec if k.startswith(base + "[")), key=lambda k: int(k[len(base) + 1:-1]))
    return np.column_stack([rec[k] for k in names])


def cosim(name: str, sets: Sequence[str], build_dir=None) -> dict:
    """The co-simulated run (interface = cs) with those overrides: its summary's metrics and its records."""
    sc = load_scenario(name, ["interface=cs", *sets])
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_scenario(sc, Path(tmp), build_dir=build_dir, quiet=True, plots=False, write_ssp=False)
        rec = _records(Path(tmp) / "results.csv")
    out = {k: summary[k] for k in ("status", "message", "t_end", "wall_s", "max_deflection", "max_torque",
                                   "max_tip_path_error_m", "rms_tip_path_error_m") if k in summary}
    out["wall_per_sim_s"] = summary["wall_s"] / max(summary["t_end"], 1e-12)
    q = np.hstack([_columns(rec, "plant.theta"), _columns(rec, "plant.beta")])
    out.update(time=rec["time"].tolist(), tip=_columns(rec, "plant.tip_position")[:, :2].tolist(),
               final_q=q[-1].tolist())
    return out


def continuous(name: str, sets: Sequence[str], build_dir=None) -> dict:
    """The continuous reference of the scenario with those overrides (REFERENCE solver)."""
    prepared = build_system(load_scenario(name, ["interface=cs", *sets]), build_dir)
    res = scenario_run(prepared, **REFERENCE)
    err = np.linalg.norm(res.tip[:, :2] - desired_tips(prepared, res.reference)[:, :2], axis=1)
    return {"status": res.status, "message": res.message, "t_end": float(res.time[-1]),
            "wall_s": res.wall, "wall_per_sim_s": res.speed(),
            "max_deflection": np.max(np.abs(res.beta), axis=0).tolist(),
            "max_torque": np.nanmax(np.abs(res.torque), axis=0).tolist(),
            "max_tip_path_error_m": float(np.max(err)), "rms_tip_path_error_m": float(np.sqrt(np.mean(err ** 2))),
            "time": res.time.tolist(), "tip": res.tip[:, :2].tolist(), "final_q": res.q[-1].tolist()}


def tip_distance(a: dict, b: dict) -> float:
    """max distance (m) between two runs' tool points over their common record times."""
    ta, tb = np.round(np.asarray(a["time"]), 9), np.round(np.asarray(b["time"]), 9)
    common, ia, ib = np.intersect1d(ta, tb, return_indices=True)
    if not common.size:
        return float("nan")
    return float(np.max(np.linalg.norm(np.asarray(a["tip"])[ia] - np.asarray(b["tip"])[ib], axis=1)))


# ------------------------------------------------------------------------------------------------ cache
def _cached(out: Path, key: str, compute) -> dict:
    """The row ``key`` from ``out/<key>.json``, computed and written (temp name + rename) when missing."""
    path = out / f"{key}.json"
    if path.exists():
        return json.loads(path.read_text())
    t0 = time.perf_counter()
    row = compute()
    row["study_wall_s"] = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=out, prefix=f".{key}.", suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        json.dump(row, fh)
    os.replace(tmp, path)
    print(f"  {key}: {row['status']} at t = {row['t_end']:.3f} s, wall {row['study_wall_s']:.0f} s", flush=True)
    return row


def convergence_rows(out: Path, duration: float, build_dir=None) -> list[dict]:
    rows = []
    for label, name in CASES:
        d = [f"duration={duration}"]
        ref = _cached(out, f"conv-{label}-ref-{duration:g}", lambda: continuous(name, d, build_dir))
        runs = [_cached(out, f"conv-{label}-{h:g}-{duration:g}",
                        lambda h=h: cosim(name, [*d, f"plant.internal_step={h}"], build_dir)) for h in STEPS]
        for h, run in zip(STEPS, runs):
            rows.append({"controller": label, "h": h, "status": run["status"], "t_end": run["t_end"],
                         "max_tip_path_error_m": run["max_tip_path_error_m"],
                         "rms_tip_path_error_m": run["rms_tip_path_error_m"],
                         "final_beta1": run["final_q"][2], "final_theta2": run["final_q"][1],
                         "to_finest_m": tip_distance(run, runs[-1]), "to_reference_m": tip_distance(run, ref),
                         "wall_per_sim_s": run["wall_per_sim_s"]})
        rows.append({"controller": label, "h": "continuous", "status": ref["status"], "t_end": ref["t_end"],
                     "max_tip_path_error_m": ref["max_tip_path_error_m"],
                     "rms_tip_path_error_m": ref["rms_tip_path_error_m"], "final_beta1": ref["final_q"][2],
                     "final_theta2": ref["final_q"][1], "to_finest_m": tip_distance(ref, runs[-1]),
                     "to_reference_m": 0.0, "wall_per_sim_s": ref["wall_per_sim_s"]})
    return rows


def readings_rows(out: Path, duration: float | None, build_dir=None) -> list[dict]:
    rows = []
    d = [] if duration is None else [f"duration={duration}"]
    tag = "full" if duration is None else f"{duration:g}"
    # the scenarios' own reading first (READINGS[0]: the 1 ms runs of the acceptance, then the continuous
    # loop), then the other readings
    order = [(path, case, reading) for reading in READINGS
             for path in (("cs 1 ms", cosim), ("continuous", continuous)) for case in CASES]
    for (path, fn), (label, name), (reading, sets) in order:
        key = reading.split(" (")[0].replace(", ", "-").replace(" ", "-")
        run = _cached(out, f"read-{label}-{key}-{path.split()[0]}-{tag}",
                      lambda fn=fn, name=name, sets=sets: fn(name, [*d, *sets], build_dir))
        rows.append({"controller": label, "reading": reading, "path": path, "status": run["status"],
                     "t_end": run["t_end"], "max_abs_beta": max(run["max_deflection"]),
                     "max_tip_path_error_m": run["max_tip_path_error_m"],
                     "rms_tip_path_error_m": run["rms_tip_path_error_m"],
                     "max_torque": run["max_torque"], "wall_per_sim_s": run["wall_per_sim_s"]})
    return sorted(rows, key=lambda r: (r["controller"], r["reading"], r["path"]))


# ------------------------------------------------------------------------------------------------ tables
def _g(x, fmt=".4g"):
    return x if isinstance(x, str) else format(x, fmt)


def convergence_table(rows: list[dict]) -> str:
    lines = ["| controller | internal step | status, t_end (s) | max tip error (m) | RMS tip error (m) | final beta1 (m) "
             "| final theta2 (rad) | tip to h/4 run (m) | tip to continuous (m) | wall / sim s |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        h = r["h"] if isinstance(r["h"], str) else f"{r['h'] * 1e3:g} ms"
        lines.append(f"| {r['controller']} | {h} | {r['status']}, {r['t_end']:g} | {_g(r['max_tip_path_error_m'], '.6f')} "
                     f"| {_g(r['rms_tip_path_error_m'], '.6f')} | {r['final_beta1']:.7f} | {r['final_theta2']:.8f} "
                     f"| {r['to_finest_m']:.2e} | {r['to_reference_m']:.2e} | {r['wall_per_sim_s']:.1f} |")
    return "\n".join(lines)


def readings_table(rows: list[dict]) -> str:
    lines = ["| controller | reading | path | status, t_end (s) | max abs beta (m) | max tip error (m) | RMS tip error (m) "
             "| peak torque (N m) | wall / sim s |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        tq = ", ".join(f"{x:.3g}" for x in r["max_torque"])
        lines.append(f"| {r['controller']} | {r['reading']} | {r['path']} | {r['status']}, {r['t_end']:g} "
                     f"| {r['max_abs_beta']:.4f} | {r['max_tip_path_error_m']:.4f} | {r['rms_tip_path_error_m']:.4f} "
                     f"| {tq} | {r['wall_per_sim_s']:.1f} |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python3 -m harness.studies.flexible_study", description=__doc__.split("\n")[0])
    ap.add_argument("set", choices=("convergence", "readings", "all"))
    ap.add_argument("--out", default="out/flexible-study", help="cache folder of the runs")
    ap.add_argument("--duration", type=float, default=None,
                    help="seconds to run (default: the scenario's for readings, 5 s for convergence)")
    ap.add_argument("--build-dir", default=None)
    args = ap.parse_args(argv)
    out = Path(args.out)
    if args.set in ("convergence", "all"):
        print(convergence_table(convergence_rows(out, args.duration or 5.0, args.build_dir)), flush=True)
    if args.set in ("readings", "all"):
        print(readings_table(readings_rows(out, args.duration, args.build_dir)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
