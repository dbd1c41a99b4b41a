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
    assert text.startswith("# Performance (`flexarm bench`)") and "## Targets (issue 8)" in text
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
    for sc in ("twolink-rigid-ctc", "t3776-case2", "ch6-6link-100hz-zero"):
        c = r["cosim"][sc]
        for m in ("ours", "ours_gauss_seidel", "libcosim", "ecos", "monolithic"):
            assert c[m]["status"] == "ok", (sc, m, c[m]["status"])
            assert _finite(c[m]["wall_s"]) and _finite(c[m]["rtf"]), (sc, m)
        for k in ("ours_over_libcosim", "ours_over_ecos", "ours_over_monolithic"):
            assert _finite(c[k]), (sc, k)
        b = c["breakdown"]
        for k in ("stepping_s", "setup_s", "fmu_code_s", "fmi_get_set_s", "master_overhead_s", "fmu_code_share",
                  "fmi_get_set_share", "master_overhead_share"):
            assert _finite(b[k]), (sc, k)
        assert b["fmu_code_s"] + b["fmi_get_set_s"] <= b["stepping_s"] * 1.0001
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
    assert len(names) == 3 * 3 + 2 * 2 + 2 + 2 + 1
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
