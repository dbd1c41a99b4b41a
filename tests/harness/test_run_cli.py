"""``run_scenario`` / ``sweep`` and the CLI commands (harness/runs/run.py, sweep.py, commands.py): short forms of a
few scenarios write every file and every summary key; forced divergence ends with status diverged and the
time, not a traceback; the progress bar only on a terminal; every error a user can cause is one line and exit
code 2 (the CLI run in a subprocess, ``python -m harness.cli.commands``, as a user would)."""
from __future__ import annotations

import io
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("fmpy")

from harness.engine.timeseries import TimeSeries  # noqa: E402
from harness.runs.summary import ADAPTIVE_KEYS, SUMMARY_KEYS, read_summary  # noqa: E402
from harness.engine.observers import ProgressBar, want_progress  # noqa: E402
from harness.runs.run import run_scenario
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)

ROOT = Path(__file__).resolve().parents[2]


def cli(*args, cwd=None, timeout=600):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)], cwd=cwd or ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def assert_one_line_error(proc, *fragments, code=2):
    """One line ``flexarm: error: ...`` holding every fragment, exit ``code`` (2 bad input, 3 an output that
    cannot be written), no traceback."""
    assert proc.returncode == code, (proc.returncode, proc.stdout, proc.stderr)
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert "Traceback" not in proc.stderr and "error:" in lines[0]
    for f in fragments:
        assert f in lines[0], (f, lines[0])


# ----------------------------------------------------------------------------------------- run
def test_run_writes_every_file_and_summary_key(scenario_fmus, tmp_path):
    s = run_scenario("twolink-rigid-ctc", tmp_path, quiet=True, build_dir=scenario_fmus,
                     sets=["duration=1", "interface=cs"])  # the ME run's files: tests/harness/test_me_path.py
    assert s["status"] == "ok" and s["message"] == "ok" and s["t_end"] == 1.0
    for f in ("results.csv", "summary.json", "system.ssp", "tracking.png", "voltage.png", "torque.png", "tip_path.png"):
        assert (tmp_path / f).is_file() and (tmp_path / f).stat().st_size > 0, f
    assert sorted(s["files"]) == sorted(p.name for p in tmp_path.iterdir())
    summary = read_summary(tmp_path / "summary.json")
    assert set(SUMMARY_KEYS) <= set(summary)
    assert summary == json.loads(json.dumps(s))
    assert len(summary["rms_tracking_error_deg"]) == 2 and len(summary["max_voltage_V"]) == 2
    assert summary["max_deflection"] == [] and summary["rtf"] > 0 and summary["wall_s"] > 0
    assert summary["max_tracking_error_deg"][0] < 0.01  # computed torque on its own model tracks
    series = TimeSeries.from_csv(tmp_path / "results.csv")
    assert len(series) == 101 and series.times[-1] == 1.0
    assert series.unit("plant.theta[1]") == "rad" and series.unit("controller.voltage[2]") == "V"
    assert series.unit("plant.tip_position[1]") == "m" and "motors.torque[1]" in series
    header = (tmp_path / "results.csv").read_text().splitlines()[0]
    assert header.startswith("time [s],plant.theta[1] [rad],")
    from harness.interop.ssp import load_ssp

    assert set(load_ssp(tmp_path / "system.ssp").instances) == {"plant", "trajectory", "controller", "motors"}


def test_adaptive_run_has_the_estimation_keys_and_plots(scenario_fmus, tmp_path):
    s = run_scenario("ch6-6link-100hz-zero", tmp_path, quiet=True, build_dir=scenario_fmus, sets=["duration=0.2"])
    assert s["status"] == "ok", s["message"]
    assert set(ADAPTIVE_KEYS) <= set(s) and len(s["final_estimate"]) == 10
    assert s["true_payload"][:4] == pytest.approx([90.0, 9.0, 9.0, 9.0])
    assert s["estimation_stop_time_s"] is None and s["trace_R_at_stop"] is None  # still estimating at 0.2 s
    assert s["final_estimate_error"] == pytest.approx(np.subtract(s["final_estimate"], s["true_payload"]).tolist())
    assert len(s["max_deflection"]) == 3 and s["deflection_units"] == ["m"] * 3
    for f in ("estimates.png", "deflection.png", "tracking.png", "voltage.png"):
        assert (tmp_path / f).is_file(), f


def test_variants_run_one_after_the_other_and_are_compared(scenario_fmus, tmp_path):
    s = run_scenario("twolink-rigid-step-pd", tmp_path, quiet=True, build_dir=scenario_fmus,
                     sets=["duration=0.5", "interface=cs"])
    assert s["status"] == "ok" and s["variants"] == ["ced", "ctc"]
    assert set(SUMMARY_KEYS) <= set(s)
    assert set(s["max_tracking_error_deg"]) == {"ced", "ctc"}
    for v in ("ced", "ctc"):
        sub = read_summary(tmp_path / v / "summary.json")
        assert sub["variant"] == v and sub["status"] == "ok" and set(SUMMARY_KEYS) <= set(sub)
        for f in ("results.csv", "system.ssp", "tracking.png", "tip_path.png"):
            assert (tmp_path / v / f).is_file()
        series = TimeSeries.from_csv(tmp_path / v / "results.csv")
        assert np.all(series["plant.disturbance[1]"] == 1.0)  # the step load, from t = 0
    assert sub["controller"] == "CTC"
    assert (tmp_path / "comparison.png").is_file() and (tmp_path / "tip_path.png").is_file()
    # the two controllers do differ under the load
    assert s["max_tracking_error_deg"]["ced"] != s["max_tracking_error_deg"]["ctc"]


def test_a_late_step_load_is_applied_by_the_master(scenario_fmus, tmp_path):
    s = run_scenario("twolink-rigid-step-pd", tmp_path, quiet=True, build_dir=scenario_fmus,
                     sets=["duration=0.3", "disturbance.time=0.1", "variants=ctc"])
    assert s["variants"] == ["ctc"] and s["status"] == "ok"
    series = TimeSeries.from_csv(tmp_path / "ctc" / "results.csv")
    t, d = series.times, series["plant.disturbance[2]"]
    assert np.all(d[t < 0.1 - 1e-9] == 0.0) and np.all(d[t > 0.1 + 1e-9] == 1.0)
    assert any("SetAt" in n for n in s["notes"]["ctc"])


def test_forced_divergence_is_a_status_not_a_traceback(scenario_fmus, tmp_path):
    # the sampled loop (the continuous one with these gains is stable: tests/harness/test_me_path.py)
    s = run_scenario("twolink-rigid-ctc", tmp_path / "a", quiet=True, build_dir=scenario_fmus,
                     sets=["duration=1", "controller.Kp=[1e9, 1e9]", "interface=cs"])
    assert s["status"] == "diverged" and "t = " in s["message"] and s["t_end"] < 0.1, s["message"]
    assert read_summary(tmp_path / "a" / "summary.json")["status"] == "diverged"
    assert (tmp_path / "a" / "results.csv").is_file()
    # a bound of the scenario, checked by the monitor
    s = run_scenario("twolink-rigid-ctc", tmp_path / "b", quiet=True, build_dir=scenario_fmus,
                     sets=["duration=1", "bounds.tracking_error_deg=1e-6", "interface=cs"])
    assert s["status"] == "diverged" and "tracking error of joint" in s["message"]
    assert 0 < s["t_end"] < 1.0 and f"t = {s['t_end']:.6g} s" in s["message"]
    proc = cli("run", "twolink-rigid-ctc", "--out", tmp_path / "c", "--build-dir", scenario_fmus,
               "--set", "duration=0.5", "--set", "controller.Kp=[1e9,1e9]", "--set", "interface=cs")
    assert proc.returncode == 1 and "diverged" in proc.stdout, proc.stdout + proc.stderr
    assert "Traceback" not in proc.stderr + proc.stdout


def test_progress_bar_only_on_a_terminal():
    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert not want_progress(False, io.StringIO()) and not want_progress(True, Tty())
    assert want_progress(False, Tty())
    stream = Tty()
    bar = ProgressBar(1000, "x", stream=stream, after=0.0, every=0.0)

    class Ex:
        class system:
            base_step = 1e-3

    bar.setup(Ex)
    for k in range(1, 1001):
        bar.step_complete(Ex, k, k * 1e-3)
    bar.simulation_ended(Ex, 1000, 1.0, None)
    text = stream.getvalue()
    assert "\rx [" in text and " 96.0%" in text and "rtf" in text and text.endswith("\r")


def test_cli_run_and_export_ssp(scenario_fmus, tmp_path):
    proc = cli("run", "twolink-rigid-ced", "--out", tmp_path / "r", "--build-dir", scenario_fmus,
               "--set", "duration=0.2", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith("twolink-rigid-ced: ok") and proc.stderr == ""
    assert (tmp_path / "r" / "summary.json").is_file()
    proc = cli("export-ssp", "t3776-case2", "--out", tmp_path / "x" / "case2.ssp", "--build-dir", scenario_fmus,
               "--set", "interface=cs")  # its co-simulation form (the ME one is refused: test_me_path.py)
    assert proc.returncode == 0, proc.stderr
    from harness.interop.ssp import load_ssp

    system = load_ssp(tmp_path / "x" / "case2.ssp")
    assert system.base_step == 1e-4 and system.stop_time == 10.0 and len(system.instances) == 4
    proc = cli("export-ssp", "twolink-rigid-step-pid", "--out", tmp_path / "v.ssp", "--build-dir", scenario_fmus,
               "--set", "interface=cs")
    assert proc.returncode == 0 and "variant ced" in proc.stdout, proc.stdout + proc.stderr


def test_cli_list_shows_the_scenarios():
    from harness.runs.scenarios import list_scenarios_lines

    lines = "\n".join(list_scenarios_lines())
    for name in ("twolink-rigid-ctc", "t3776-case2", "ch6-6link-100hz-over"):
        assert name in lines
    proc = cli("list")
    assert proc.returncode == 0 and "scenarios (flexarm run NAME):" in proc.stdout
    assert "ch6-6link-nonadaptive-100hz" in proc.stdout and "T3776Case2Plant.fmu" in proc.stdout


# ----------------------------------------------------------------------------------------- sweep
def test_sweep_runs_in_parallel_and_writes_one_table_and_plot(scenario_fmus, tmp_path):
    from harness.runs.sweep import sweep

    rows = sweep("twolink-rigid-ctc", "controller.Kp", "[100, 50],[289, 121],[1e9, 1e9]", 2, tmp_path / "p",
                 build_dir=scenario_fmus, sets=["duration=0.2", "interface=cs"])
    assert [r["controller.Kp"] for r in rows] == ["[100, 50]", "[289, 121]", "[1e9, 1e9]"]
    assert [r["status"] for r in rows] == ["ok", "ok", "diverged"]
    assert (tmp_path / "p" / "sweep.csv").is_file() and (tmp_path / "p" / "sweep.png").is_file()
    text = (tmp_path / "p" / "sweep.csv").read_text().splitlines()
    assert len(text) == 4 and text[0].startswith("controller.Kp,status,t_end,")
    assert rows[0]["max_tracking_error_deg[2]"] > rows[1]["max_tracking_error_deg[2]"]  # softer gains track worse
    serial = sweep("twolink-rigid-ctc", "controller.Kp", ["[100, 50]", "[289, 121]"], 1, tmp_path / "s",
                   build_dir=scenario_fmus, sets=["duration=0.2", "interface=cs"])
    for a, b in zip(rows, serial):  # deterministic: the same numbers whatever the number of processes
        assert {k: v for k, v in a.items() if k not in ("wall_s", "rtf")} == \
               {k: v for k, v in b.items() if k not in ("wall_s", "rtf")}


def test_cli_sweep(scenario_fmus, tmp_path):
    proc = cli("sweep", "ch6-6link-100hz-zero", "--param", "update_interval", "--values", "0.01,0.02",
               "--jobs", "2", "--out", tmp_path, "--build-dir", scenario_fmus, "--set", "duration=0.1",
               "--set", "controller.model_update_interval=0.01")
    assert proc.returncode == 0, proc.stderr
    rows = (tmp_path / "sweep.csv").read_text().splitlines()
    assert len(rows) == 3 and rows[1].startswith("0.01,ok") and rows[2].startswith("0.02,ok")
    assert (tmp_path / "sweep.png").is_file()


# ----------------------------------------------------------------------------------------- user errors
@pytest.mark.parametrize("args,fragments", [
    (["run", "no-such-scenario"], ["unknown scenario 'no-such-scenario'"]),
    (["run", "twolink-rigid-ctc", "--set", "duration"], ["--set duration: expected KEY=VALUE"]),
    (["run", "twolink-rigid-ctc", "--set", "durration=2"], ["unknown key 'durration'", "did you mean 'duration'"]),
    (["run", "twolink-rigid-ctc", "--set", "duration=two"], ["--set duration=two", "must be a finite number"]),
    (["run", "twolink-rigid-ctc", "--set", "controller.Kp=[1,2"], ["not a valid TOML value"]),
    (["run", "twolink-rigid-ctc", "--set", "update_mode=Z"], ["update_mode must be one of A, B, C"]),
    (["run", "twolink-rigid-ctc", "--master", "nope"], ["unknown master 'nope'"]),
    (["run", "/no/such/file.toml"], ["scenario file /no/such/file.toml does not exist"]),
    (["run", "/tmp/"], ["is not a file"]),
    (["run"], ["the following arguments are required: SCENARIO"]),
    (["run", "twolink-rigid-ctc", "--bogus"], ["unrecognized arguments: --bogus"]),
    (["sweep", "twolink-rigid-ctc", "--param", "duration"], ["required: --values"]),
    (["sweep", "twolink-rigid-ctc", "--param", "durration", "--values", "1,2"], ["unknown key 'durration'"]),
    (["sweep", "twolink-rigid-ctc", "--param", "duration", "--values", "1,,2"], ["empty value"]),
    (["sweep", "twolink-rigid-ctc", "--param", "duration", "--values", "1,x"], ["duration must be a finite number"]),
    (["sweep", "twolink-rigid-ctc", "--param", "duration", "--values", "1,2", "--jobs", "0"], ["--jobs must be >= 1"]),
    (["sweep", "twolink-rigid-ctc", "--param", "duration", "--values", "1,2", "--jobs", "two"], ["invalid int value"]),
    (["export-ssp", "twolink-rigid-ctc"], ["required: --out"]),
    (["export-ssp", "nope", "--out", "x.ssp"], ["unknown scenario 'nope'"]),
    (["export-ssp", "twolink-rigid-ctc", "--out", "x.ssp", "--set", "foo=1"], ["--set foo=1"]),
])
def test_cli_user_errors_are_one_line_and_exit_2(tmp_path, args, fragments):
    assert_one_line_error(cli(*args, cwd=tmp_path), *fragments)


def test_cli_errors_that_need_the_fmus(scenario_fmus, tmp_path):
    b = ["--build-dir", scenario_fmus]
    assert_one_line_error(cli("run", "twolink-rigid-ctc", "--set", "controller.Kpp=1", *b, cwd=tmp_path),
                          "--set controller.Kpp=1", "no parameter 'Kpp'", "did you mean 'Kp'")
    assert_one_line_error(cli("run", "ch6-6link-adaptive-zero", "--set", "controller.Kp=[1,2]", *b, cwd=tmp_path),
                          "controller.Kp has 9 elements, got 2 values")
    for master in ("libcosim", "ecos"):  # scenarios default to Gauss-Seidel, which these tools cannot run
        assert_one_line_error(cli("run", "twolink-rigid-ctc", "--master", master, "--set", "interface=cs", *b,
                                  cwd=tmp_path),
                              "Gauss-Seidel", "--set algorithm=jacobi")
    assert_one_line_error(cli("run", "twolink-rigid-ctc", "--set", "update_mode=A", *b, cwd=tmp_path),
                          "update mode A needs parameter 'controller.model_update_interval'")
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "bad"\nrobot = "twolink-rigid"\ncontroller = "CTC"\nbase_step = 1e-3\nduration = 1\n'
                   "[parameters.plant]\nstifness = 1\n")
    assert_one_line_error(cli("run", bad, *b, cwd=tmp_path), str(bad), "plant.stifness")
    bad.write_text("name = [\n")
    assert_one_line_error(cli("run", bad, *b, cwd=tmp_path), "not valid TOML")
    out = tmp_path / "dir.ssp"
    out.mkdir()
    assert_one_line_error(cli("export-ssp", "twolink-rigid-ctc", "--out", out, *b, cwd=tmp_path), "is a folder")
    assert_one_line_error(cli("export-ssp", "twolink-rigid-ctc", "--out", "/proc/nope/x.ssp", *b, cwd=tmp_path),
                          "/proc/nope", code=3)
    afile = tmp_path / "afile"
    afile.write_text("x")
    assert_one_line_error(cli("run", "twolink-rigid-ctc", "--out", afile / "sub", *b, cwd=tmp_path),
                          "cannot create the output folder", str(afile / "sub"), code=3)


def test_workers_drop_fmu_resource_folders_from_the_path(tmp_path, monkeypatch):
    """A process that loaded an FMU in-process has its resources/ first on sys.path (pythonfmu); spawned
    sweep workers inherit it, and must not import the FMU's bundled packages instead of the installed ones."""
    import importlib
    import sys

    from harness.runs.workers import drop_fmu_resource_paths

    (tmp_path / "modelDescription.xml").write_text("<fmiModelDescription/>")
    res = tmp_path / "resources"
    (res / "flexarm_bundled_probe").mkdir(parents=True)
    (res / "flexarm_bundled_probe" / "__init__.py").write_text("")
    plain = tmp_path / "elsewhere" / "resources"  # a folder named resources that is not an FMU's: kept
    plain.mkdir(parents=True)
    # only these two entries: the FMU folders this test process itself has on its path (and the modules
    # loaded from them) must stay
    monkeypatch.setattr(sys, "path", [str(res), str(plain)])
    importlib.import_module("flexarm_bundled_probe")
    assert drop_fmu_resource_paths() == [str(res)]
    assert sys.path == [str(plain)]
    assert "flexarm_bundled_probe" not in sys.modules
