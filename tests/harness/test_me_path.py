"""The Model Exchange path end to end: the scenario keys ``interface``, ``solver``, ``rtol``, ``atol`` (defaults,
``--set``, one-line errors), the seeds' continuous runs on it, the master's refusals (algebraic loops, a
third-party master, an SSP export), its errors naming FMU, variable and time, a divergence stopped as a solver
event, a stop request (Ctrl-C) keeping the rows, and the run's files and summary keys (harness/engine/me.py,
harness/runs)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.engine.errors import ConfigError, Interrupted, SimulationError
from harness.engine.execution import StopRequest
from harness.engine.me import Limit, MeExecution, simulate_me
from harness.engine.observers import Observer
from harness.engine.system import System
from harness.runs.assembly import build_system
from harness.runs.scenarios import ScenarioError, load_scenario
from tests.harness.test_scenarios import scenario_fmus  # noqa: F401  (shared session fixture)
from tests.reliability.common import default_signal_handlers

fmpy = pytest.importorskip("fmpy")
ROOT = Path(__file__).resolve().parents[2]
CONTINUOUS = ("t3776-case1", "t3776-case1-clip50", "t3776-case2", "t3776-case2-227kg", "t3776-case3",
              "t3776-case3-improper-p", "ch6-3link-adaptive", "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over",
              "twolink-rigid-ctc", "twolink-rigid-ced", "twolink-rigid-step-pd", "twolink-rigid-step-pid",
              "twolink-flexible-ctc", "twolink-flexible-ced")
SAMPLED = ("ch6-6link-100hz-zero", "ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz")


# ----------------------------------------------------------------------------------------- scenario keys
def test_the_seeds_continuous_runs_default_to_model_exchange_and_the_100hz_runs_to_co_simulation():
    for name in CONTINUOUS:
        sc = load_scenario(name)
        assert sc.interface == "me" and sc.solver.method in ("BDF", "LSODA", "Radau"), name
        assert 0 < sc.solver.rtol <= 1e-6 and sc.solver.atol_value <= sc.solver.rtol * 1e-2, name
    for name in SAMPLED:
        assert load_scenario(name).interface == "cs", name


def test_interface_solver_and_tolerances_are_settable():
    sc = load_scenario("twolink-rigid-ctc", ["interface=cs"])
    assert sc.interface == "cs"
    sc = load_scenario("t3776-case1", ["solver=radau", "rtol=1e-7", "atol=1e-11"])
    assert (sc.solver.method, sc.solver.rtol, sc.solver.atol_value) == ("Radau", 1e-7, 1e-11)
    assert load_scenario("ch6-6link-100hz-zero", ["interface=me"]).interface == "me"  # mode A: the law's own hold
    assert load_scenario("ch6-6link-100hz-zero", ["interface=me", "rtol=1e-5"]).solver.atol_value == \
        pytest.approx(1e-8)  # atol not given: rtol / 1000


@pytest.mark.parametrize("override, words", [
    ("interface=fmi3", "interface must be one of cs, me"),
    ("solver=euler", "solver must be one of LSODA, BDF, Radau"),
    ("rtol=0", "rtol must be > 0"),
    ("rtol=2", "rtol must be < 1"),
    ("atol=-1e-9", "atol must be > 0"),
    ("atol=small", "atol must be a finite number"),
    ("update_mode=C", "has no meaning there"),
])
def test_bad_solver_keys_are_one_line_errors_naming_the_override(override, words):
    with pytest.raises(ScenarioError) as exc:
        load_scenario("t3776-case1", [override])
    text = str(exc.value)
    assert "\n" not in text and words in text and override.split("=")[0] in text, text


def test_a_sampled_update_interval_is_refused_on_the_me_path():
    with pytest.raises(ScenarioError, match="sampled controller"):
        load_scenario("twolink-rigid-ctc", ["update_interval=0.01"])


def _cli(*args, cwd=ROOT):
    return subprocess.run([sys.executable, "-m", "harness.cli", *args], cwd=cwd, capture_output=True, text=True,
                          timeout=600)


def test_export_ssp_of_an_me_scenario_is_refused_with_one_line(scenario_fmus, tmp_path):
    proc = _cli("export-ssp", "twolink-rigid-ctc", "--out", str(tmp_path / "x.ssp"), "--build-dir", str(scenario_fmus))
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "Model Exchange" in lines[0] and "--set interface=cs" in lines[0], lines
    assert not (tmp_path / "x.ssp").exists()
    proc = _cli("export-ssp", "twolink-rigid-ctc", "--set", "interface=cs", "--out", str(tmp_path / "x.ssp"),
                "--build-dir", str(scenario_fmus))
    assert proc.returncode == 0 and (tmp_path / "x.ssp").is_file(), proc.stderr


def test_a_third_party_master_is_refused_on_the_me_path(scenario_fmus, tmp_path):
    proc = _cli("run", "twolink-rigid-ctc", "--master", "libcosim", "--set", "duration=0.1", "--out",
                str(tmp_path / "r"), "--build-dir", str(scenario_fmus), "--quiet")
    assert proc.returncode == 2 and "flexarm's own master" in proc.stderr and len(proc.stderr.strip().splitlines()) == 1


# ----------------------------------------------------------------------------------------- the master
def _twolink(scenario_fmus, *sets) -> System:
    return build_system(load_scenario("twolink-rigid-ctc", ["duration=1"] + list(sets)), scenario_fmus).system


def test_feedthrough_order_and_one_call_per_fmu_and_phase(scenario_fmus):
    ex = MeExecution(_twolink(scenario_fmus))
    ex.setup()
    # plant states, the reference, then the law (after its inputs), then the motors (after the voltage)
    assert [p.unit.name for p in ex._phases] == ["plant", "trajectory", "controller", "motors"]
    assert [(p.n_in, p.n_out) for p in ex._phases] == [(0, 4), (0, 6), (10, 2), (6, 2)]
    assert [(p.unit.name, p.n_in) for p in ex._final] == [("plant", 2)]  # the torque, which nothing depends on
    assert ex.nx == 4 + 2  # [theta; theta_dot] of the plant, then the controller's integral states
    ex.terminate()


def test_an_algebraic_loop_is_refused_naming_it(scenario_fmus):
    s = _twolink(scenario_fmus)
    s.connections = [c for c in s.connections if c.dst != "controller.theta[1]"]
    s.connect("motors.torque[1]", "controller.theta[1]")  # torque <- voltage <- theta: a feedthrough cycle
    with pytest.raises(ConfigError) as exc:
        MeExecution(s).setup()
    text = str(exc.value)
    assert "algebraic loop" in text and "controller.voltage[1]" in text and "motors.torque[1]" in text, text


def test_an_invalid_parameter_names_fmu_variable_and_time(scenario_fmus):
    s = _twolink(scenario_fmus)
    s.instances["plant"].parameters["gravity"] = math.nan
    r = simulate_me(s, record_interval=0.01)
    assert r.status == "error" and r.error.phase == "initialization"
    assert "plant" in r.message and "gravity" in r.message and "t=0" in r.message, r.message


def test_a_divergence_is_a_solver_event_at_the_crossing(scenario_fmus):
    """A loop too weak for its payload (gains 1e-2, 5 kg the controller does not know) leaves the tracking bound;
    the run stops where the margin crosses 0, located by the solver between two records, and the message names
    the bound and the time."""
    s = _twolink(scenario_fmus, "controller.Kp=[0.01, 0.01]", "controller.Kv=[0.2, 0.2]", "plant.payload_mass=5")
    lim = math.radians(5.0)
    limit = Limit("a tracking error exceeded 5 deg", ("plant.theta[1]", "trajectory.theta_ref[1]"),
                  lambda v: lim - abs(v[0] - v[1]))
    r = simulate_me(s, record=["plant.theta[1]", "trajectory.theta_ref[1]"], record_interval=0.01, limits=[limit])
    assert r.status == "error" and "diverged: a tracking error exceeded 5 deg at t = " in r.message, r.message
    from harness.runs.monitor import classify

    assert classify(r)[0] == "diverged"
    err = np.abs(r.series["plant.theta[1]"] - r.series["trajectory.theta_ref[1]"])
    assert err.max() < lim and 0 < r.t_end - r.series.times[-1] < 0.01  # stopped between the last record and the next


class _StopAt(Observer):
    def __init__(self, stop: StopRequest, step: int):
        self.stop, self.step = stop, step

    def step_complete(self, execution, step, time):
        if step >= self.step:
            self.stop.set("test")


def test_a_stop_request_ends_the_run_interrupted_with_the_rows_kept(scenario_fmus):
    s = _twolink(scenario_fmus)
    stop = StopRequest()
    r = simulate_me(s, record_interval=0.01, stop=stop, observers=[_StopAt(stop, 300)])
    assert r.status == "interrupted" and isinstance(r.error, Interrupted) and "test" in r.message
    assert len(r.series) == 31 and r.series.times[-1] == pytest.approx(0.3)


def test_sigint_stops_a_run_at_the_next_evaluation(scenario_fmus, tmp_path):
    """``flexarm run`` of an ME scenario, interrupted by SIGINT: exit 130, results.csv and summary.json written."""
    import signal
    import time

    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "harness.cli", "run", "ch6-3link-adaptive", "--out", str(out),
                             "--build-dir", str(scenario_fmus), "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=default_signal_handlers)
    time.sleep(10.0)  # started and integrating (the 10 s run takes minutes)
    assert proc.poll() is None, proc.communicate()[1]
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 130, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["interface"] == "me"
    assert "interrupted at t = " in stderr and (out / "results.csv").is_file()


def test_the_files_and_summary_keys_match_the_co_simulation_run(scenario_fmus, tmp_path):
    from harness.cli import main

    for interface in ("cs", "me"):
        assert main(["run", "twolink-rigid-ctc", "--set", "duration=0.5", "--set", f"interface={interface}",
                     "--out", str(tmp_path / interface), "--build-dir", str(scenario_fmus), "--quiet"]) == 0
    cs, me = (json.loads((tmp_path / i / "summary.json").read_text()) for i in ("cs", "me"))
    assert set(cs) - set(me) == set() and set(me) - set(cs) == {"solver", "rtol", "atol", "solver_stats"}
    assert me["interface"] == "me" and me["solver_stats"]["nfev"] > 0 and me["status"] == "ok"
    assert set(me["files"]) == set(cs["files"]) - {"system.ssp"}
    head = {i: (tmp_path / i / "results.csv").read_text().splitlines()[0].split(",") for i in ("cs", "me")}
    cs_only = {c for c in head["cs"] if "torque_speed_derivative" in c or "torque_angle_derivative" in c}
    assert set(head["cs"]) - set(head["me"]) == cs_only and set(head["me"]) <= set(head["cs"])
    n = {i: len((tmp_path / i / "results.csv").read_text().splitlines()) for i in ("cs", "me")}
    assert n["cs"] == n["me"] == 52  # header + t0 + 50 records of 10 ms
