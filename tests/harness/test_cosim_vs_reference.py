"""Co-simulation against the monolithic reference (design §5): a scenario run by the FMPy master on the catalog
FMUs against ``harness.reference.monolithic.simulate_reference`` integrating the same equations in one process.

The reference is built from the *run's own parameter values* (the FMUs' start values plus the scenario's
overrides, read from the prepared system), with the controller the FMU itself builds (controllers.constructors), so it checks
the split (plant / motors / controller / trajectory FMUs, the linear torque law of design §3.4, the master's
ordering and hold) and not a second copy of the defaults.

Default run: the three scenarios at their default steps over shortened durations; ``-m slow``: the full
durations and the deviation table for communication steps 0.1-10 ms. ``python -m
tests.harness.test_cosim_vs_reference --docs`` writes docs/cosim-vs-reference.md and .png.

t3776-case2 is checked with the regularised u3 = -(mu / (eta'eta + delta)) eta at delta = 1e5, set here (the
scenarios' own reading is delta = 1e-2, docs/continuous-reference.md). The split is what is tested, and it needs a
loop that a 0.1 ms sampled integration resolves: at small delta (and at eq 5.60, delta = 0) the law has a mode
near -5e6 1/s that explicit steps of 0.1 ms cannot follow, so the sampled loop (co-simulation and fixed-step
reference alike) amplifies a 1e-15 rad change of one initial angle to ~1e-2 rad within 0.1 s and no two
sampled integrations agree to a fixed tolerance; at delta = 1e5 u3 is capped and that mode is gone. The tests
check the delta = 1e5 loop to 1e-3 rad (and to round-off), and the eq 5.60 loop (a) to 1e-9 rad over its first
3 ms and (b) against its own sensitivity band. The seeds' continuous loop itself is the continuous reference's
(tests/harness/test_continuous_reference.py).
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")

from harness.runs.scenarios import load_scenario  # noqa: E402

CS = ["interface=cs"]
"""These tests are about the co-simulation path (the seeds' continuous scenarios default to Model Exchange)."""
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)

ROOT = Path(__file__).resolve().parents[2]
CASES = ("twolink-rigid-ctc", "t3776-case2", "ch6-6link-adaptive-zero")
CASE_SETS = {"t3776-case2": ["controller.eta_damping=1e5"]}  # the documented table's loop (see above)
SHORT = {"twolink-rigid-ctc": 2.0, "t3776-case2": 0.3, "ch6-6link-adaptive-zero": 1.0}
TOL = 1e-3  # rad
STEPS_MS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)


# ----------------------------------------------------------------------------------------- the two runs
from harness.reference.monolithic import reference_controller, reference_run  # noqa: E402,F401  (moved there)


def cosim_run(scenario, build_dir):
    """(prepared, RunResult) of the scenario on the FMPy master, recording what the comparison needs."""
    from harness.engine import simulate
    from harness.runs.monitor import DivergenceMonitor, classify

    from harness.runs.assembly import build_system
    prepared = build_system(scenario, build_dir)
    rec = [f"plant.theta[{j + 1}]" for j in range(prepared.n_theta)]
    rec += [f"plant.beta[{i + 1}]" for i in range(prepared.n_beta)]
    result = simulate(prepared.system, scenario.duration, record=rec, record_interval=scenario.record_interval,
                      observers=[DivergenceMonitor(prepared)], manipulators=prepared.manipulators)
    result.status, result.message = classify(result)  # ok | diverged | error, as `flexarm run` reports it
    return prepared, result


def theta_of(prepared, series) -> np.ndarray:
    return np.column_stack([series[f"plant.theta[{j + 1}]"] for j in range(prepared.n_theta)])


def deviation(prepared, result, ref) -> float:
    """max over recorded samples and joints of |theta_cosim - theta_ref| (rad); inf if either stopped."""
    if result.status != "ok" or ref.status != "ok":
        return math.inf
    co = theta_of(prepared, result.series)
    assert np.allclose(result.series.times, ref.time, rtol=0, atol=1e-12)
    return float(np.max(np.abs(co - ref.q[:, :prepared.n_theta])))


# ----------------------------------------------------------------------------------------- tests
@pytest.fixture(scope="module")
def build_dir(scenario_fmus):
    return scenario_fmus


def _compare(name, duration, build_dir, sets=()):
    sc = load_scenario(name, CS + [f"duration={duration}", *sets])
    prepared, result = cosim_run(sc, build_dir)
    assert result.status == "ok", result.message
    ref = reference_run(prepared)
    assert ref.status == "ok", ref.message
    motion = float(np.max(np.abs(ref.q[:, :prepared.n_theta] - ref.q[0, :prepared.n_theta])))
    return prepared, result, ref, deviation(prepared, result, ref), motion


@pytest.mark.parametrize("name", ["twolink-rigid-ctc", "ch6-6link-adaptive-zero"])
def test_joint_trajectories_agree_at_the_default_step(build_dir, name):
    prepared, result, ref, dev, motion = _compare(name, SHORT[name], build_dir)
    assert motion > 1e-3  # the arm moves
    assert dev < TOL, dev
    assert dev < 1e-8, dev  # in fact the split is exact up to round-off (linear torque law, design §3.4)


EQ_5_60 = ["controller.eta_damping=0"]  # the report's u3 exactly (no damping)
DAMPED = ["controller.eta_damping=1e5"]  # u3 capped: a loop the 0.1 ms sampled integration resolves


def test_t3776_case2_joint_trajectories_agree_within_1e3_rad(build_dir):
    prepared, result, ref, dev, motion = _compare("t3776-case2", SHORT["t3776-case2"], build_dir, DAMPED)
    assert motion > 1e-3
    assert dev < TOL, dev
    assert dev < 1e-8, dev  # the damped loop is well-conditioned: the split is exact up to round-off


def test_t3776_case2_damped_loop_is_well_conditioned(build_dir):
    """With delta = 1e5 a 1e-15 rad change of theta0[1] stays below 1e-9 rad in the sampled loop."""
    prepared, result, ref, dev, motion = _compare("t3776-case2", SHORT["t3776-case2"], build_dir, DAMPED)
    twin = reference_run(prepared, perturb=1e-15)
    assert float(np.max(np.abs(twin.q[:, :prepared.n_theta] - ref.q[:, :prepared.n_theta]))) < 1e-9


def test_eq_5_60_agrees_until_roundoff_is_amplified(build_dir):
    """Every 0.1 ms step over the first 3 ms (round-off grows ~1e3-fold per ms in this loop)."""
    prepared, result, ref, dev, motion = _compare("t3776-case2", 0.003, build_dir,
                                                  ["record_interval=1e-4", *EQ_5_60])
    assert motion > 1e-7
    assert dev < 1e-9, dev


def test_eq_5_60_deviation_is_the_loops_own_sensitivity(build_dir):
    """Over 0.3 s the eq 5.60 co-simulation is as far from the reference as the reference is from itself
    after a 1e-15 rad change of theta0[1]: the deviation is the closed loop's amplification of round-off."""
    prepared, result, ref, dev, motion = _compare("t3776-case2", SHORT["t3776-case2"], build_dir, EQ_5_60)
    twin = reference_run(prepared, perturb=1e-15)
    band = float(np.max(np.abs(twin.q[:, :prepared.n_theta] - ref.q[:, :prepared.n_theta])))
    assert band > 1e-6  # a round-off-sized change does grow by > 1e9: the loop is ill-conditioned
    assert dev < 10.0 * band, (dev, band)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["twolink-rigid-ctc", "ch6-6link-adaptive-zero"])  # t3776-case2 diverges at ~8 s
def test_joint_trajectories_agree_over_the_full_run(build_dir, name):
    sc = load_scenario(name, CS)
    prepared, result, ref, dev, motion = _compare(name, sc.duration, build_dir)
    assert dev < TOL, dev


# ----------------------------------------------------------------------------------------- the table
def deviation_table(build_dir, names=CASES, steps_ms=STEPS_MS, durations=None, log=print):
    """Rows of the docs table: per scenario and communication step H (base step = controller interval = H,
    plant internal step unchanged): max |theta| deviation from (a) the reference sampled at H (the split's
    own error), (b) the reference at the scenario's default step (what choosing H costs, controller hold
    included), (c) the reference sampled at H with theta0[1] changed by 1e-15 rad (the loop's sensitivity)."""
    rows = []
    for name in names:
        base = load_scenario(name, CS)
        dur = (durations or {}).get(name, base.duration)
        extra = CASE_SETS.get(name, [])
        default = load_scenario(name, CS + [f"duration={dur}", *extra])
        from harness.runs.assembly import build_system

        ref0 = reference_run(build_system(default, build_dir))
        for H_ms in steps_ms:
            H = H_ms * 1e-3
            sc = load_scenario(name, CS + [f"duration={dur}", f"base_step={H}", f"update_interval={H}", *extra])
            t0 = time.perf_counter()
            prepared, result = cosim_run(sc, build_dir)
            wall = time.perf_counter() - t0
            ref = reference_run(prepared)
            twin = reference_run(prepared, perturb=1e-15)
            row = {"scenario": name, "H_ms": H_ms, "duration": dur, "status": result.status,
                   "t_stop": result.t_end, "ref_status": ref.status, "wall_s": wall,
                   "dev_same": deviation(prepared, result, ref),
                   "dev_default": deviation(prepared, result, ref0) if result.status == "ok" else math.inf,
                   "sensitivity": (float(np.max(np.abs(twin.q[:, :prepared.n_theta] - ref.q[:, :prepared.n_theta])))
                                   if twin.status == "ok" and ref.status == "ok" else math.inf),
                   "ref_default_vs_ref": (float(np.max(np.abs(ref.q[:, :prepared.n_theta] - ref0.q[:, :prepared.n_theta])))
                                          if ref.status == "ok" else math.inf)}
            rows.append(row)
            if log:
                log(f"{name} H={H_ms} ms: {row}")
    return rows


def _fmt(x: float) -> str:
    return "diverged" if not math.isfinite(x) else f"{x:.2e}"


def write_docs(rows, md: Path, png: Path) -> None:
    from harness.runs.plots import figure, save

    lines = []
    for r in rows:
        status = r["status"] if r["status"] == "ok" else f"{r['status']} at {r['t_stop']:.3g} s"
        lines.append(f"| {r['scenario']} | {r['H_ms']:g} | {r['duration']:g} | {status} | {_fmt(r['dev_same'])} | "
                     f"{_fmt(r['sensitivity'])} | {_fmt(r['dev_default'])} | {r['wall_s']:.1f} |")
    table = "\n".join(["| scenario | H (ms) | run (s) | co-simulation | (a) vs reference at H (rad) | "
                       "(c) reference's own sensitivity at H (rad) | (b) vs reference at the default step (rad) | "
                       "co-simulation wall s |", "|---|---|---|---|---|---|---|---|"] + lines)
    text = md.read_text(encoding="utf-8") if md.is_file() else ""
    start, end = "<!-- table:start -->", "<!-- table:end -->"
    if start in text and end in text:
        text = text.split(start)[0] + start + "\n" + table + "\n" + end + text.split(end, 1)[1]
    else:
        text += f"\n{start}\n{table}\n{end}\n"
    md.write_text(text, encoding="utf-8")

    names = list(dict.fromkeys(r["scenario"] for r in rows))
    fig, axes = figure(len(names), cols=len(names), size=(4.2, 3.4), sharex=False)
    for ax, name in zip(axes, names):
        sel = [r for r in rows if r["scenario"] == name]
        H = np.array([r["H_ms"] for r in sel])
        for key, label, style in (("dev_same", "(a) vs reference at H", "o-"),
                                  ("sensitivity", "(c) reference's sensitivity", "s:"),
                                  ("dev_default", "(b) vs reference at default step", "^--")):
            y = np.array([r[key] for r in sel], dtype=float)
            y = np.where(np.isfinite(y) & (y > 0), y, np.nan)
            ax.loglog(H, np.maximum(y, 1e-16), style, ms=4, label=label)
        bad = [r["H_ms"] for r in sel if r["status"] != "ok"]
        for b in bad:
            ax.axvline(b, color="r", ls=":", lw=0.8)
        ax.axhline(TOL, color="k", lw=0.6, ls="--")
        ax.set_title(name, fontsize=8)
        ax.set_xlabel("communication step H (ms)")
        ax.grid(alpha=0.3, which="both")
    axes[0].set_ylabel("max |theta deviation| (rad)")
    axes[0].legend(fontsize=6)
    fig.suptitle("co-simulation vs monolithic reference (dashed: 1e-3 rad; red: co-simulation diverged)", fontsize=8)
    save(fig, png)


@pytest.mark.slow
def test_deviation_table(build_dir, tmp_path):
    rows = deviation_table(build_dir, durations={n: SHORT[n] for n in CASES}, log=None)
    write_docs(rows, tmp_path / "table.md", tmp_path / "table.png")
    for r in rows:
        if r["status"] == "ok":
            assert r["dev_same"] < TOL, r


def main(argv=None) -> int:  # pragma: no cover - documentation generator
    import argparse

    from harness.runs.fmu_cache import ensure_fmus

    ap = argparse.ArgumentParser(description="co-simulation vs reference table for docs/cosim-vs-reference.md")
    ap.add_argument("--docs", action="store_true", help="write docs/cosim-vs-reference.md and .png")
    ap.add_argument("--build-dir", default=None)
    ap.add_argument("--only", default=None, help="comma-separated scenarios")
    ap.add_argument("--rows", default=None, help="write/read rows as JSON here (merge several partial runs)")
    ap.add_argument("--duration", action="append", default=[], help="NAME=SECONDS")
    args = ap.parse_args(argv)
    names = args.only.split(",") if args.only else list(CASES)
    durations = {k: float(v) for k, v in (d.split("=") for d in args.duration)}
    import json

    for name in names:
        sc = load_scenario(name, CS)
        ensure_fmus(sc.robot, ["Plant", "Motors", "Trajectory", sc.controller], args.build_dir, log=print)
    rows = deviation_table(args.build_dir, names, durations=durations)
    if args.rows:
        f = Path(args.rows)
        old = json.loads(f.read_text()) if f.is_file() else []
        keep = [r for r in old if r["scenario"] not in names]
        rows = keep + rows
        f.write_text(json.dumps(rows, indent=1))
        order = {n: i for i, n in enumerate(CASES)}
        rows.sort(key=lambda r: (order.get(r["scenario"], 99), r["H_ms"]))
    if args.docs:
        write_docs(rows, ROOT / "docs" / "cosim-vs-reference.md", ROOT / "docs" / "cosim-vs-reference.png")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
