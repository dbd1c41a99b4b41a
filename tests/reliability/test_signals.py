"""Issue 18 items 1 and 6: every terminating signal ends a run as Ctrl-C does, and the rows reach the disk as
they are recorded, so neither a signal nor SIGKILL loses them and no duration pre-allocates memory.

Each case failed on the code before issue 18: SIGTERM, SIGHUP and SIGQUIT killed ``flexarm run`` with no
message and only system.ssp written; SIGKILL left no results.csv; ``duration=1e9`` tried to allocate every
row (20 TiB); a progress bar on a terminal that went away failed the run.
"""
from __future__ import annotations

import json
import signal

import numpy as np
import pytest

pytest.importorskip("fmpy")

from harness.engine import Recorder, StopRequest, TransferHook, simulate  # noqa: E402
from harness.engine.observers import ProgressBar  # noqa: E402
from harness.engine.timeseries import TimeSeries  # noqa: E402
from harness.runs.assembly import build_system  # noqa: E402
from harness.runs.run import run_one  # noqa: E402
from harness.runs.scenarios import load_scenario  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import part_files, start_cli, wait_for, whole_rows  # noqa: E402

SCENARIO = "twolink-rigid-ctc"  # 1 ms steps, a row every 10 ms, runs at about real time


def prepared(build_dir, duration):
    return build_system(load_scenario(SCENARIO, ["interface=cs", f"duration={duration}"]), build_dir)


@pytest.fixture(scope="module")
def clean_rows(scenario_fmus, tmp_path_factory):
    """The rows of an undisturbed 1 s run (every run of the scenario starts with these rows)."""
    out = tmp_path_factory.mktemp("clean")
    assert run_one(prepared(scenario_fmus, 1.0), out, plots=False, write_ssp=False)["status"] == "ok"
    return whole_rows(out / "results.csv")


def _start_and_wait(scenario_fmus, tmp_path, duration, rows=20):
    out = tmp_path / "out"
    proc = start_cli("run", SCENARIO, "--quiet", "--build-dir", scenario_fmus, "--out", out,
                     "--set", "interface=cs", "--set", f"duration={duration}", cwd=tmp_path)
    wait_for(lambda: len(whole_rows(out / "results.csv")) >= rows, "rows streamed to results.csv", proc=proc)
    return proc, out


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT], ids=lambda s: s.name)
def test_a_terminating_signal_stops_the_run_and_keeps_every_row(scenario_fmus, tmp_path, clean_rows, sig):
    """kill, timeout, a batch scheduler (SIGTERM), a dropped SSH session (SIGHUP), Ctrl-\\ (SIGQUIT): the run
    stops at its next communication step, status interrupted with the signal named, exit 128 + n, one line,
    results.csv holding every row up to t_end (the rows of an undisturbed run), summary.json saying how many.
    The run asks for 1e9 s: nothing is allocated per row to come."""
    proc, out = _start_and_wait(scenario_fmus, tmp_path, "1e9")
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 128 + sig and "Traceback" not in err, (proc.returncode, err)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["signal"] == sig.name, summary
    assert sig.name in summary["message"], summary["message"]
    ours = [line for line in err.splitlines() if line.startswith("flexarm")]
    assert ours == [f"flexarm: interrupted by {sig.name} at t = {summary['t_end']:.6g} s; results in {out}"], err
    rows = whole_rows(out / "results.csv")
    assert (out / "results.csv").read_text().endswith("\n")
    assert len(rows) == summary["rows"] == int(summary["t_end"] / 0.01 + 1e-9) + 1, (len(rows), summary)
    n = min(len(rows), len(clean_rows))
    assert rows[:n] == clean_rows[:n]
    assert not part_files(out)


def test_sigkill_keeps_every_row_written(scenario_fmus, tmp_path, clean_rows):
    """SIGKILL cannot be caught: results.csv still holds every row written before it, whole (a reader keeps
    the rows ending in a newline), and no summary.json says the run did not finish writing."""
    proc, out = _start_and_wait(scenario_fmus, tmp_path, 25, rows=30)
    proc.kill()
    proc.communicate(timeout=60)
    rows = whole_rows(out / "results.csv")
    n = min(len(rows), len(clean_rows))
    assert len(rows) >= 30 and rows[:n] == clean_rows[:n]
    series = TimeSeries.from_csv(out / "results.csv")  # reads the whole rows, leaves a cut one out
    assert len(series) == len(rows)
    np.testing.assert_allclose(series.times, np.arange(len(rows)) * 0.01, rtol=0, atol=1e-12)
    assert not (out / "summary.json").exists()


def test_a_run_of_1e9_seconds_allocates_nothing_per_row_to_come(scenario_fmus, tmp_path):
    """The recorder used to allocate every row of the run before its first step (duration=1e9: 20 TiB)."""
    stop = StopRequest()
    hook = TransferHook(lambda c, k, t, v: (stop.set("test") if k == 300 else None) or v, ["plant.torque[1]"])
    csv = tmp_path / "results.csv"
    r = simulate(prepared(scenario_fmus, 1.0).system, 1e9, record_interval=0.01, manipulators=[hook], stop=stop,
                 csv=csv)
    assert r.status == "interrupted" and r.steps == 301, r.message
    assert r.rows == 31 == len(whole_rows(csv)) == len(r.series)


def test_memory_stays_bounded_and_the_summary_is_exact(scenario_fmus, tmp_path, monkeypatch, clean_rows):
    """A long run keeps at most Recorder.memory_rows rows in memory (every 2nd, 4th... and the last); the file
    has every row, and the summary (computed from the file piece by piece) is the one of a run kept whole."""
    full = run_one(prepared(scenario_fmus, 1.0), tmp_path / "full", plots=False, write_ssp=False)
    monkeypatch.setattr(Recorder, "memory_rows", 16)
    monkeypatch.setattr(Recorder, "block_bytes", 4096)
    thin = run_one(prepared(scenario_fmus, 1.0), tmp_path / "thin", plots=False, write_ssp=False)
    assert (tmp_path / "thin" / "results.csv").read_bytes() == (tmp_path / "full" / "results.csv").read_bytes()
    assert whole_rows(tmp_path / "thin" / "results.csv") == clean_rows
    for key in ("rms_tracking_error_deg", "max_tracking_error_deg", "final_tracking_error_deg", "max_voltage_V",
                "max_torque", "max_tip_line_deviation_m", "rows", "recorded_until"):
        np.testing.assert_allclose(thin[key], full[key], rtol=1e-12, atol=0, err_msg=key)
    r = simulate(prepared(scenario_fmus, 1.0).system, 1.0, record_interval=0.01, csv=tmp_path / "r.csv")
    assert r.series.stride >= 8 and len(r.series) <= 17 and r.rows == 101
    assert r.series.times[-1] == 1.0 and set(r.series.times) <= set(TimeSeries.from_csv(tmp_path / "r.csv").times)


class _GoneTerminal:
    """A terminal that went away (SIGHUP): every write raises EIO."""

    def write(self, text):
        raise OSError(5, "Input/output error")

    def flush(self):
        raise OSError(5, "Input/output error")


def test_a_progress_bar_on_a_terminal_that_went_away_does_not_stop_the_run(scenario_fmus, tmp_path):
    bar = ProgressBar(1000, "x", stream=_GoneTerminal(), after=0.0, every=0.0)
    bar._check_every = 1
    r = simulate(prepared(scenario_fmus, 0.2).system, 0.2, record_interval=0.01, observers=[bar])
    assert r.status == "ok", r.message


def test_stop_on_signals_sets_the_request_with_the_signal_and_restores_the_handlers():
    from harness.engine.signals import stop_on_signals

    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)}
    stop = StopRequest()
    with stop_on_signals(stop):
        signal.raise_signal(signal.SIGTERM)  # nothing raised: only the request
        assert (stop.reason, stop.signum) == ("SIGTERM", signal.SIGTERM)
        assert {s: signal.getsignal(s) for s in before} == before  # a second signal acts at once
    assert {s: signal.getsignal(s) for s in before} == before


def test_sigterm_during_a_build_cancels_the_queued_builds(tmp_path):
    """Outside a run (here: building FMUs) SIGTERM ends the command as Ctrl-C does: exit 143, one line, the
    builds not started cancelled, no part file or staging folder left, every FMU present complete."""
    from fmus.build_all import CACHE_MANIFEST, fmu_facts

    out = tmp_path / "build"
    proc = start_cli("build", "--robot", "ch6-6link", "--jobs", "1", "--out", out, cwd=tmp_path)
    wait_for(lambda: (out / CACHE_MANIFEST).is_file(), "the first FMU built", timeout=600, proc=proc)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 128 + signal.SIGTERM and "Traceback" not in err, (proc.returncode, err)
    assert [line for line in err.splitlines() if line.startswith("flexarm")] == ["flexarm: interrupted (SIGTERM)"]
    built = sorted(out.glob("*.fmu"))
    assert 1 <= len(built) < 6, built  # ch6-6link has 6 catalog FMUs
    recorded = json.loads((out / CACHE_MANIFEST).read_text())["fmus"]
    assert {p.name for p in built} == set(recorded)
    assert all(fmu_facts(p)["sha256"] == recorded[p.name]["sha256"] for p in built)
    assert not part_files(out) and not list(out.glob(".build-*"))
