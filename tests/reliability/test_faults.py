"""Issue 9 part 2: faults injected during a run through a manipulator of the master (harness/engine/faults.py): an
FMU that raises in fmi2DoStep, returns discard or error, produces non-finite outputs, receives a non-finite
input; the process interrupted (KeyboardInterrupt in the loop, and a real SIGINT to the CLI).

Each: the run stops with ``status`` and ``message`` in summary.json, results.csv holds every row recorded up
to the fault (byte for byte the rows of a clean run), and every FMU is terminated (when it may be) and freed.
An interruption (either kind) is status ``interrupted``; from the CLI, exit code 130 and one line.
"""
from __future__ import annotations

import json
import math
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from harness.engine.faults import FaultAt  # noqa: E402
from harness.engine import Interrupted, StopRequest, TransferHook, simulate, stop_on_sigint  # noqa: E402
from harness.runs.run import RunInterrupted, run_one  # noqa: E402
from harness.runs.assembly import build_system
from harness.runs.scenarios import load_scenario  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import ROOT, cli_inproc, default_signal_handlers  # noqa: E402

SCENARIO, SETS = "twolink-rigid-ctc", ["duration=0.2", "interface=cs"]  # faults: the co-simulation path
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
    """The master catches the KeyboardInterrupt like an FMU fault: status interrupted, every FMU
    terminated and freed, the rows up to it kept; ``raise_for_status`` re-raises it as a KeyboardInterrupt."""
    fault = FaultAt(T_FAULT, "plant", "interrupt")
    r = simulate(prepared(scenario_fmus).system, 0.2, manipulators=[fault], record_interval=0.01)
    assert r.status == "interrupted" and isinstance(r.error, Interrupted), (r.status, r.message)
    assert "interrupted at t = 0.105" in r.message and "injected interrupt" in r.message, r.message
    assert r.t_end == pytest.approx(T_FAULT) and len(r.series) == 11  # t = 0, 0.01, ..., 0.10
    assert fault.all_freed(), fault.calls
    assert all(c == ["fmi2Terminate", "fmi2FreeInstance"] for c in fault.calls.values()), fault.calls
    with pytest.raises(KeyboardInterrupt):
        r.raise_for_status()


def test_a_stop_request_ends_the_run_between_steps(scenario_fmus):
    """What the SIGINT handler does: a StopRequest set during a step ends the run before the next one."""
    stop = StopRequest()
    hook = TransferHook(lambda c, k, t, v: (stop.set("test") if k == 105 else None) or v, ["plant.torque[1]"])
    spy = FaultAt(1.0, "plant", "raise")  # never fires in 0.2 s: only watches the life cycle
    r = simulate(prepared(scenario_fmus).system, 0.2, manipulators=[hook, spy], record_interval=0.01, stop=stop)
    assert r.status == "interrupted" and r.steps == 106 and "t = 0.106 s (step 106): test" in r.message, r.message
    assert spy.all_freed() and all(c == ["fmi2Terminate", "fmi2FreeInstance"] for c in spy.calls.values())


def test_interrupt_in_the_loop_writes_summary_and_rows(scenario_fmus, tmp_path, clean_rows):
    fault = FaultAt(T_FAULT, "plant", "interrupt")
    summary, rows = run_with(scenario_fmus, tmp_path, fault)
    assert summary["status"] == "interrupted", summary
    assert "interrupted at t = 0.105" in summary["message"] and summary["t_end"] == pytest.approx(T_FAULT)
    assert rows == clean_rows[:12]
    assert fault.all_freed(), fault.calls


def test_interrupt_stops_run_scenario_after_writing(scenario_fmus, tmp_path, clean_rows, monkeypatch):
    """``run_scenario`` (what sweeps and reproduce loop over) writes the files, then raises RunInterrupted,
    a KeyboardInterrupt, so such a loop stops as on any Ctrl-C; the CLI prints one line, exit 130."""
    import harness.runs.run as run_module

    def build_with_fault(scenario, build_dir=None, *, log=None, _build=run_module.build_system):
        p = _build(scenario, build_dir, log=log)
        p.manipulators.append(FaultAt(T_FAULT, "plant", "interrupt"))
        return p

    monkeypatch.setattr(run_module, "build_system", build_with_fault)
    out = tmp_path / "out"
    rc, stdout, err = cli_inproc("run", SCENARIO, *[a for s in SETS for a in ("--set", s)], "--quiet",
                                 "--build-dir", scenario_fmus, "--out", out)
    assert rc == 130 and err.strip() == f"flexarm: interrupted at t = 0.105 s; results in {out}", (rc, err)
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"
    assert (out / "results.csv").read_text().splitlines() == clean_rows[:12]
    with pytest.raises(KeyboardInterrupt) as info:  # RunInterrupted pickles (a sweep worker sends it back)
        run_module.run_scenario(SCENARIO, tmp_path / "api", sets=SETS, build_dir=scenario_fmus, plots=False)
    back = pickle.loads(pickle.dumps(info.value))
    assert isinstance(back, RunInterrupted) and str(back) == str(info.value) and back.summary["status"] == "interrupted"


def test_stop_on_sigint_sets_the_request_and_restores_the_handler():
    before = signal.getsignal(signal.SIGINT)
    stop = StopRequest()
    with stop_on_sigint(stop):
        assert signal.getsignal(signal.SIGINT) is not before
        signal.raise_signal(signal.SIGINT)  # no KeyboardInterrupt: only the request
        assert stop.reason == "SIGINT"
        assert signal.getsignal(signal.SIGINT) is before  # a second Ctrl-C interrupts at once
    assert signal.getsignal(signal.SIGINT) is before
    with stop_on_sigint(StopRequest()):
        pass
    assert signal.getsignal(signal.SIGINT) is before


def _sigint_run(build_dir, out):
    env = {"PYTHONPATH": str(ROOT)}
    import os

    env = dict(os.environ, **env)
    proc = subprocess.Popen([sys.executable, "-m", "harness.cli", "run", SCENARIO, "--quiet", "--build-dir",
                             str(build_dir), "--out", str(out), "--set", "duration=25", "--set", "interface=cs"],
                            cwd=out.parent, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_signal_handlers)
    deadline = time.monotonic() + 60
    while not (out / "system.ssp").is_file() and time.monotonic() < deadline:  # written just before the run
        time.sleep(0.05)
    time.sleep(0.5)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    return proc.returncode, stdout, stderr


def test_sigint_to_the_cli_no_traceback_and_no_row_lost(scenario_fmus, tmp_path):
    """Wherever SIGINT lands (in the master's Python or an FMU's), it only asks the run to stop: the run
    ends at the next communication step with status interrupted, exit 130, one line on stderr, every file
    written with every row up to t_end. Never a traceback."""
    out = tmp_path / "out"
    rc, stdout, err = _sigint_run(scenario_fmus, out)
    assert "Traceback" not in err and rc == 130, (rc, err)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and "SIGINT" in summary["message"], summary["message"]
    ours = [line for line in err.splitlines() if line.startswith("flexarm")]  # (a library warning may add lines)
    assert ours == [f"flexarm: interrupted at t = {summary['t_end']:.6g} s; results in {out}"], err
    assert 0 <= summary["t_end"] < 25  # 0: the SIGINT came before the first step (setup is slow on a busy machine)
    rows = (out / "results.csv").read_text().splitlines()
    assert len(rows) == 1 + int(summary["t_end"] / 0.01 + 1e-9) + 1  # t = 0, 0.01, ... up to t_end
    assert float(rows[-1].split(",")[0]) <= summary["t_end"]
    assert {"summary.json", "results.csv", "system.ssp"} <= set(summary["files"])


def test_sigint_to_the_cli_is_interrupted_with_summary(scenario_fmus, tmp_path):
    out = tmp_path / "out"
    rc, _, err = _sigint_run(scenario_fmus, out)
    summary = json.loads((out / "summary.json").read_text())
    assert rc == 130 and "interrupt" in summary["message"].lower() and summary["status"] == "interrupted"
