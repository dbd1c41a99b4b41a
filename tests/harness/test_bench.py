"""``flexarm bench --quick`` (harness/studies/bench.py) runs and writes every field of bench.json, each finite; and the
Dask executor of ``flexarm sweep`` gives the table a local sweep gives. No timed assertions (design §5):
speed is reported by the bench, never asserted here."""
from __future__ import annotations

import csv
import json
import math
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)

ROOT = Path(__file__).resolve().parents[2]

from harness.studies.bench_profile import LAYERS, classify, layer_of  # noqa: E402


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


_MARKDOWN: dict[str, str] = {}  # what --markdown wrote in the module's one bench run


@pytest.fixture(scope="module")
def quick_bench(scenario_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    proc = subprocess.run([sys.executable, "-m", "harness.cli", "bench", "--quick", "--quiet", "--out", str(out),
                           "--build-dir", str(scenario_fmus), "--markdown", str(out / "performance.md")],
                          cwd=ROOT, capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    _MARKDOWN["text"] = (out / "performance.md").read_text()
    return proc.stdout, json.loads((out / "bench.json").read_text())


def test_bench_markdown_is_the_table_and_the_targets(quick_bench):
    """``flexarm bench --markdown FILE``: docs/performance.md's body from the same run (the table, then one row
    per target with its measured value)."""
    _, r = quick_bench
    text = _MARKDOWN["text"]
    assert text.startswith("# Performance (`flexarm bench`)") and "## Targets (issues 17 and 8)" in text
    rows = [line for line in text.splitlines() if line.startswith("| ") and not line.startswith("| target")]
    assert len(rows) == len(r["targets"])


def test_bench_prints_a_table_and_writes_every_field(quick_bench):
    stdout, r = quick_bench
    assert "forward dynamics" in stdout and "targets" in stdout
    assert r["quick"] is True
    for robot in ("ch6-6link", "t3776-case2"):
        d = r["dynamics"][robot]
        for k in ("numpy_us", "accelerated_us"):
            assert _finite(d[k]) and d[k] > 0, (robot, k)
        if r["environment"]["pinocchio"]:  # the Pinocchio figures exist when it is installed
            for k in ("pinocchio_raw_aba_us", "numpy_over_pinocchio", "accelerated_over_pinocchio"):
                assert _finite(d[k]), (robot, k)
    fs = r["fmi_step"]
    for k in ("bare doStep", "empty doStep", "above_bare doStep", "bare set+doStep+get", "empty set+doStep+get"):
        assert _finite(fs[k]["p10"]) and _finite(fs[k]["median"]), k
    assert fs["bare doStep"]["p10"] > 0 and fs["empty doStep"]["p10"] > 0
    for sc in ("twolink-rigid-ctc", "t3776-case2", "ch6-6link-100hz-zero"):
        c = r["cosim"][sc]
        for m in ("ours", "ours_jacobi", "libcosim", "ecos", "monolithic"):
            assert c[m]["status"] == "ok", (sc, m, c[m]["status"])
            assert _finite(c[m]["wall_s"]) and _finite(c[m]["rtf"]), (sc, m)
        for m in ("ours", "ours_jacobi", "monolithic"):  # per-step figures where the loop is ours
            assert c[m]["steps"] == c["n_steps"] * c["rounds"], (sc, m)
            assert 0 < c[m]["p10_us"] <= c[m]["median_us"], (sc, m)
        for k in ("ours_over_libcosim", "ours_over_ecos", "ours_over_monolithic", "ours_over_monolithic_median",
                  "ours_over_monolithic_wall"):
            assert _finite(c[k]), (sc, k)
        b = c["breakdown"]
        assert b["status"] == "ok" and _finite(b["stepping_us_per_step"]), b
        assert set(b["calls"]) == {"plant", "trajectory", "controller", "motors"}, b["calls"].keys()
        assert all(_finite(v["us_per_call"]) for calls in b["calls"].values() for v in calls.values())
        assert b["calls"]["plant"]["doStep"]["calls"] == c["n_steps"]
        if b.get("layers_unavailable") is None:  # py-spy installed: per FMU and per layer, summing to the step
            assert b["samples"] > 0 and set(b["layers"]) <= set(LAYERS)
            total = sum(b["layers"].values())
            assert abs(total - b["stepping_us_per_step"]) <= 1e-6 * total, (total, b["stepping_us_per_step"])
            assert abs(sum(sum(v.values()) for v in b["per_fmu"].values()) - total) <= 1e-6 * total
            assert _finite(c["floor"]["floor_over_monolithic"]) and c["floor"]["floor_over_monolithic"] >= 1.0
    sd = r["scaling"]["dynamics"]
    assert min(sd["nq"]) == 2 and max(sd["nq"]) == 48
    for k in ("numpy", "accelerated"):
        assert len(sd[f"{k}_us"]) == len(sd["nq"]) and all(_finite(x) for x in sd[f"{k}_us"])
        assert _finite(sd[f"{k}_exponent"])
    ss = r["scaling"]["steps"]
    assert len(ss["wall_s"]) == len(ss["n_steps"]) >= 3 and _finite(ss["exponent"])
    for k in ("rtf", "numpy_only_rtf"):
        assert _finite(r["study"][k])
    sw = r["sweep"]
    assert _finite(sw["jobs1_s"]) and _finite(sw["jobs2_s"]) and _finite(sw["speedup"])
    assert sw["identical"] is True  # the table does not depend on --jobs
    names = [t["name"] for t in r["targets"]]
    assert len(names) == 1 + 3 * 3 + 2 * 2 + 2 + 2 + 1
    for t in r["targets"]:
        assert _finite(t["value"]) and t["met"] in (True, False), t
        assert t["met"] or t["cause"], t  # a missed target states its cause


def _table(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return [{k: v for k, v in row.items() if k not in ("wall_s", "rtf")} for row in csv.DictReader(f)]


def test_sweep_on_a_dask_cluster_matches_a_local_sweep(scenario_fmus, tmp_path):
    distributed = pytest.importorskip("distributed", reason='the optional extra "dask[distributed]" is not installed')
    from harness.runs.sweep import sweep

    args = dict(build_dir=scenario_fmus, sets=["duration=0.2"])
    local = sweep("twolink-rigid-ctc", "controller.Kp", ["[100,100]", "[289,121]", "[400,200]"], 2,
                  tmp_path / "local", **args)
    with distributed.LocalCluster(n_workers=2, processes=True, host="127.0.0.1", threads_per_worker=1,
                                  dashboard_address=None) as cluster:
        remote = sweep("twolink-rigid-ctc", "controller.Kp", ["[100,100]", "[289,121]", "[400,200]"], None,
                       tmp_path / "dask", executor="dask", scheduler=cluster.scheduler_address, **args)
    strip = lambda rows: [{k: v for k, v in r.items() if k not in ("wall_s", "rtf")} for r in rows]  # noqa: E731
    assert all(r["status"] == "ok" for r in remote)
    assert strip(remote) == strip(local)
    assert _table(tmp_path / "dask" / "sweep.csv") == _table(tmp_path / "local" / "sweep.csv")


def test_sweep_executor_arguments_are_checked(tmp_path):
    from harness.runs.scenarios import ScenarioError
    from harness.runs.sweep import sweep

    with pytest.raises(ScenarioError, match="--scheduler"):
        sweep("twolink-rigid-ctc", "controller.Kp", ["[1,1]"], 1, tmp_path, executor="dask")
    with pytest.raises(ScenarioError, match="--executor"):
        sweep("twolink-rigid-ctc", "controller.Kp", ["[1,1]"], 1, tmp_path, executor="ray")
    with pytest.raises(ScenarioError, match="only used with"):
        sweep("twolink-rigid-ctc", "controller.Kp", ["[1,1]"], 1, tmp_path, scheduler="tcp://127.0.0.1:1")


def test_cli_sweep_has_the_executor_options():
    proc = subprocess.run([sys.executable, "-m", "harness.cli", "sweep", "--help"], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 0 and "--executor" in proc.stdout and "--scheduler" in proc.stdout


def test_profile_samples_are_given_to_their_fmu_and_layer():
    """harness/studies/bench_profile.py's classification of py-spy stacks: the FMU from the named wrapper, the
    layer from the innermost flexarm frame (numpy and the standard library looked through); the per-step
    microseconds are the sample shares of the step."""
    w = "fmu_plant (/x/harness/studies/bench_profile.py:80)"
    root = ["<module> (/x/run.py:1)", "Execution.step (/x/harness/engine/execution.py:300)",
            "GaussSeidelAlgorithm.do_step (/x/harness/engine/algorithms.py:170)",
            "Simulator.do_step (/x/harness/engine/slave.py:270)", w]
    fmu = "FlexarmSlave.do_step (/tmp/a/resources/fmus/fmi/slave.py:350)"
    cases = {
        ("plant", "plant dynamics"): root + [fmu, "ArmPlant.step (/tmp/a/resources/flexarm_plant.py:150)",
                                             "CoupledArm.advance (/w/plant/coupling.py:80)",
                                             "dot (/usr/lib/python3.11/site-packages/numpy/core/multiarray.py:1)"],
        ("plant", "guard"): root + [fmu],
        ("plant", "slave glue"): root + [fmu, "ArmPlant._publish (/tmp/a/resources/flexarm_plant.py:160)"],
        ("plant", "FMI crossing"): root,
        (None, "master"): root[:3],
        ("plant", "controller math"): root + [fmu, "C.step (/w/controllers/adaptive.py:5)"],
        ("plant", "trajectory"): root + [fmu, "Quintic._at (/w/controllers/trajectory.py:5)"],
    }
    for (f, layer), frames in cases.items():
        assert layer_of(frames) == (f, layer), (f, layer, layer_of(frames))
    raw = "\n".join(f"{';'.join(frames)} {k + 1}" for k, frames in enumerate(cases.values()))
    raw += "\n<module> (/x/run.py:1);setup (/x/harness/engine/execution.py:200) 50"  # outside the stepping
    out = classify(raw, 280.0)
    assert out["samples"] == sum(range(1, len(cases) + 1)) == 28
    assert out["layers"]["plant dynamics"] == 10.0 and out["layers"]["master"] == 50.0
    assert abs(sum(out["layers"].values()) - 280.0) < 1e-9
