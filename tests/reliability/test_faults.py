"""Issue 9 part 2: faults injected during a run through a manipulator of the master (harness/faults.py): an
FMU that raises in fmi2DoStep, returns discard or error, produces non-finite outputs, receives a non-finite
input; the process interrupted (KeyboardInterrupt in the loop, and a real SIGINT to the CLI).

Each: the run stops with ``status`` and ``message`` in summary.json, results.csv holds every row recorded up
to the fault (byte for byte the rows of a clean run), and every FMU is terminated (when it may be) and freed.
"""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from harness.faults import FaultAt  # noqa: E402
from harness.master import TransferHook, simulate  # noqa: E402
from harness.run import build_system, run_one  # noqa: E402
from harness.scenarios import load_scenario  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import ROOT  # noqa: E402

SCENARIO, SETS = "twolink-rigid-ctc", ["duration=0.2"]
T_FAULT = 0.105  # between two recorded rows (record interval 0.01 s)


def prepared(build_dir, *manipulators):
    p = build_system(load_scenario(SCENARIO, SETS), build_dir)
    p.manipulators.extend(manipulators)
    return p


@pytest.fixture(scope="module")
def clean_rows(scenario_fmus, tmp_path_factory):
    out = tmp_path_factory.mktemp("clean")
    s = run_one(prepared(scenario_fmus), out, plots=False, write_ssp=False)
    assert s["status"] == "ok"
    return (out / "results.csv").read_text().splitlines()


def run_with(build_dir, out, *manipulators):
    summary = run_one(prepared(build_dir, *manipulators), out, plots=False, write_ssp=False)
    on_disk = json.loads((out / "summary.json").read_text())
    assert on_disk["status"] == summary["status"] and on_disk["message"] == summary["message"]
    return summary, (out / "results.csv").read_text().splitlines()


@pytest.mark.parametrize("kind,instance,status,named", [
    ("raise", "plant", "error", "InjectedFault"),
    ("raise", "controller", "error", "InjectedFault"),
    ("discard", "plant", "error", "fmi2Discard"),
    ("discard", "motors", "error", "fmi2Discard"),
    ("error", "trajectory", "error", "fmi2Error"),
])
def test_failing_do_step_stops_the_run_and_keeps_the_rows(scenario_fmus, tmp_path, clean_rows, kind, instance,
                                                          status, named):
    fault = FaultAt(T_FAULT, instance, kind)
    summary, rows = run_with(scenario_fmus, tmp_path, fault)
    assert summary["status"] == status and named in summary["message"], summary["message"]
    assert "0.105" in summary["message"] and (instance in summary["message"] or kind == "raise")
    # header + t = 0, 0.01, ..., 0.10: every row recorded before the fault, identical to the clean run's
    assert len(rows) == 1 + 11 and rows == clean_rows[:12]
    assert fault.all_freed(), fault.calls
    for name, calls in fault.calls.items():  # the others terminated; the failed one too unless it said Error
        if name != instance or kind == "discard":
            assert calls == ["fmi2Terminate", "fmi2FreeInstance"], (name, calls)
        else:
            assert calls[-1] == "fmi2FreeInstance", (name, calls)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf], ids=["nan", "inf", "-inf"])
def test_non_finite_output_is_diverged_with_the_variable(scenario_fmus, tmp_path, clean_rows, value):
    """The controller refuses the non-finite plant output at its next step (fmi2Discard, 'not finite'):
    status diverged, the time and the variable in the message."""
    fault = FaultAt(T_FAULT, "plant", "nonfinite", variable="theta[2]", value=value)
    summary, rows = run_with(scenario_fmus, tmp_path, fault)
    assert summary["status"] == "diverged", summary
    msg = summary["message"]
    assert "theta[2]" in msg and "not finite" in msg and "t = 0.106" in msg, msg
    assert rows == clean_rows[:12]
    assert fault.all_freed()


def test_non_finite_input_is_refused_by_the_fmu_and_named(scenario_fmus, tmp_path, clean_rows):
    hook = TransferHook(lambda c, k, t, v: math.nan if t >= T_FAULT else v, ["plant.torque[1]"])
    spy = FaultAt(1.0, "plant", "raise")  # never fires in 0.2 s: only watches the life cycle
    summary, rows = run_with(scenario_fmus, tmp_path, hook, spy)
    assert summary["status"] in ("diverged", "error"), summary
    assert "plant" in summary["message"] and "torque[1]" in summary["message"], summary["message"]
    assert rows == clean_rows[:len(rows)] and len(rows) >= 12
    assert spy.all_freed()


def test_interrupt_in_the_loop_frees_every_fmu(scenario_fmus):
    fault = FaultAt(T_FAULT, "plant", "interrupt")
    with pytest.raises(KeyboardInterrupt):
        simulate(prepared(scenario_fmus).system, 0.2, manipulators=[fault])
    assert fault.all_freed(), fault.calls
    assert all(c == ["fmi2Terminate", "fmi2FreeInstance"] for c in fault.calls.values()), fault.calls


@pytest.mark.xfail(strict=True, reason="bug: KeyboardInterrupt is not an Exception: Execution.step and run_one let "
                   "it through, so no summary.json and no results.csv are written (the rows recorded are lost)")
def test_interrupt_in_the_loop_writes_summary_and_rows(scenario_fmus, tmp_path, clean_rows):
    fault = FaultAt(T_FAULT, "plant", "interrupt")
    try:
        run_one(prepared(scenario_fmus, fault), tmp_path, plots=False, write_ssp=False)
    except KeyboardInterrupt:
        pass
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] != "ok" and "interrupt" in summary["message"].lower()
    assert (tmp_path / "results.csv").read_text().splitlines() == clean_rows[:12]


def _sigint_run(build_dir, out):
    env = {"PYTHONPATH": str(ROOT)}
    import os

    env = dict(os.environ, **env)
    proc = subprocess.Popen([sys.executable, "-m", "harness.cli", "run", SCENARIO, "--quiet", "--build-dir",
                             str(build_dir), "--out", str(out), "--set", "duration=25"], cwd=out.parent, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (out / "system.ssp").is_file() and time.monotonic() < deadline:  # written just before the run
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    return proc.returncode, stdout, stderr


def test_sigint_to_the_cli_no_traceback_and_no_row_lost(scenario_fmus, tmp_path):
    """Where SIGINT lands decides what happens: in an FMU's Python (most of the wall time) pythonfmu turns the
    KeyboardInterrupt into fmi2Fatal, the run ends with status error (message: KeyboardInterrupt), exit 1,
    every file written; in the master's Python, `flexarm: interrupted`, exit 130 (and nothing written: see
    the xfail below). Never a traceback."""
    out = tmp_path / "out"
    rc, stdout, err = _sigint_run(scenario_fmus, out)
    assert "Traceback" not in err and rc in (1, 130), (rc, err)
    if rc == 130:
        assert err.strip() == "flexarm: interrupted"
        return
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "error" and "KeyboardInterrupt" in summary["message"], summary["message"]
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + int(summary["t_end"] / 0.01 + 1e-9) + 1  # t = 0, 0.01, ... up to t_end
    assert float(rows[-1].split(",")[0]) <= summary["t_end"]


@pytest.mark.xfail(strict=True, reason="bug: SIGINT never gives both exit 130 and a summary.json: in the master "
                   "loop no summary.json/results.csv are written (KeyboardInterrupt escapes run_one); inside an FMU "
                   "it becomes fmi2Fatal -> status 'error', exit 1")
def test_sigint_to_the_cli_is_interrupted_with_summary(scenario_fmus, tmp_path):
    out = tmp_path / "out"
    rc, _, err = _sigint_run(scenario_fmus, out)
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 130 and "interrupt" in summary["message"].lower() and summary["status"] != "error"
