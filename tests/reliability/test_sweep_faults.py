"""Issue 18 item 2: sweeps survive process faults. A worker that dies is one row with status error and the
sweep goes on; sweep.csv grows as points finish; a signal cancels the queued points at once and keeps the
finished ones; workers end when their parent dies; ``--resume`` runs only the points not yet finished.

Each case failed on the code before issue 18: a killed worker ended the sweep with a BrokenProcessPool
traceback (exit 1) and no sweep.csv; Ctrl-C let the queued points run; sweep.csv was written at the end
only; workers of a killed parent ran on; there was no --resume.
"""
from __future__ import annotations

import csv
import json
import os
import signal
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import alive, children, start_cli, wait_for, whole_rows  # noqa: E402

SCENARIO = "twolink-rigid-ctc"  # about real time: a point of duration=D takes about D seconds


def _sweep(scenario_fmus, out, values, jobs, *extra):
    return start_cli("sweep", SCENARIO, "--param", "duration", "--values", values, "--jobs", jobs, "--out", out,
                     "--quiet", "--build-dir", scenario_fmus, "--set", "interface=cs", *extra, cwd=out.parent)


def _table(out: Path) -> list[dict]:
    with open(out / "sweep.csv", newline="") as f:
        return list(csv.DictReader(f))


def _point(out: Path, index: int, value: str) -> Path:
    return out / "points" / f"{index:02d}_duration={value}"


def _writing(pid: int, path: Path) -> bool:
    """Whether process ``pid`` holds ``path`` open (the worker running that point)."""
    try:
        return any(os.readlink(fd) == str(path) for fd in Path(f"/proc/{pid}/fd").iterdir())
    except OSError:
        return False


def _end(pids) -> None:
    """End the test's own left-over descendants (by pid), whatever the code under test did."""
    for pid in pids:
        if alive(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def test_a_killed_worker_is_one_error_row_and_the_sweep_goes_on(scenario_fmus, tmp_path):
    out = tmp_path / "sweep"
    proc = _sweep(scenario_fmus, out, "60,0.2,0.3", 2)
    results = _point(out, 0, "60") / "results.csv"
    wait_for(lambda: len(whole_rows(results)) >= 5, "the long point's rows", proc=proc)
    worker = [pid for pid in children(proc.pid) if _writing(pid, results)]
    assert len(worker) == 1, children(proc.pid)
    os.kill(worker[0], signal.SIGKILL)
    stdout, err = proc.communicate(timeout=300)
    assert proc.returncode == 0 and "Traceback" not in err, (proc.returncode, err)
    rows = {r["duration"]: r for r in _table(out)}
    assert set(rows) == {"60", "0.2", "0.3"}
    assert rows["60"]["status"] == "error", rows["60"]
    assert f"worker process {worker[0]} died (killed by SIGKILL)" in rows["60"]["message"], rows["60"]["message"]
    assert rows["0.2"]["status"] == rows["0.3"]["status"] == "ok"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=lambda s: s.name)
def test_a_signal_cancels_the_queue_at_once_and_keeps_the_finished_points(scenario_fmus, tmp_path, sig):
    """sweep.csv holds the finished point while the sweep runs; the signal stops the two running points at
    their next step (their files written, status interrupted), the queued one never starts, exit 128 + n."""
    out = tmp_path / "sweep"
    proc = _sweep(scenario_fmus, out, "0.2,60,60.1,60.2", 2)
    wait_for(lambda: (out / "sweep.csv").is_file() and len(_table(out)) == 1, "sweep.csv with the first row",
             proc=proc)
    assert _table(out)[0]["duration"] == "0.2" and _table(out)[0]["status"] == "ok"
    for i, v in ((1, "60"), (2, "60.1")):
        wait_for(lambda: len(whole_rows(_point(out, i, v) / "results.csv")) >= 5, f"point {i} running", proc=proc)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=300)
    assert proc.returncode == 128 + sig and "Traceback" not in err, (proc.returncode, err)
    ours = [line for line in err.splitlines() if line.startswith("flexarm")]
    assert len(ours) == 1 and f"sweep interrupted by {sig.name}: 1 of 4 points finished" in ours[0], err
    rows = {r["duration"]: r["status"] for r in _table(out)}
    assert rows == {"0.2": "ok", "60": "interrupted", "60.1": "interrupted"}, rows
    for i, v in ((1, "60"), (2, "60.1")):
        s = json.loads((_point(out, i, v) / "summary.json").read_text())
        assert s["status"] == "interrupted" and s["rows"] == len(whole_rows(_point(out, i, v) / "results.csv"))
    assert not _point(out, 3, "60.2").exists()  # queued: never started


def test_resume_runs_only_the_points_not_finished(scenario_fmus, tmp_path):
    out = tmp_path / "sweep"
    proc = _sweep(scenario_fmus, out, "0.2,0.3,8", 1)
    wait_for(lambda: len(whole_rows(_point(out, 2, "8") / "results.csv")) >= 5, "the last point running", proc=proc)
    proc.send_signal(signal.SIGTERM)
    proc.communicate(timeout=300)
    assert proc.returncode == 143
    done = {i: (_point(out, i, v) / "summary.json").stat().st_mtime_ns for i, v in ((0, "0.2"), (1, "0.3"))}
    again = _sweep(scenario_fmus, out, "0.2,0.3,8", 1, "--resume")
    _, err = again.communicate(timeout=600)
    assert again.returncode == 0, err
    assert {r["duration"]: r["status"] for r in _table(out)} == {"0.2": "ok", "0.3": "ok", "8": "ok"}
    assert {i: (_point(out, i, v) / "summary.json").stat().st_mtime_ns for i, v in ((0, "0.2"), (1, "0.3"))} == done
    assert json.loads((_point(out, 2, "8") / "summary.json").read_text())["t_end"] == 8.0


def test_workers_end_when_their_parent_dies(scenario_fmus, tmp_path):
    """SIGKILL to the sweep process: its workers get SIGTERM (prctl PR_SET_PDEATHSIG, and a thread watching
    the parent), stop their runs at the next step, write their files and exit; none is left running."""
    out = tmp_path / "sweep"
    proc = start_cli("sweep", SCENARIO, "--param", "plant.payload_mass", "--values", "0,1", "--jobs", 2,
                     "--out", out, "--quiet", "--build-dir", scenario_fmus, "--set", "interface=cs", "--set", "duration=1e9",
                     cwd=tmp_path)
    points = [out / "points" / f"{i:02d}_plant.payload_mass={v}" for i, v in enumerate("01")]
    for p in points:
        wait_for(lambda: len(whole_rows(p / "results.csv")) >= 5, f"{p.name} running", proc=proc)
    workers = children(proc.pid)
    try:
        proc.kill()
        proc.communicate(timeout=60)
        wait_for(lambda: not any(alive(pid) for pid in workers), "the workers to end", timeout=120)
    finally:
        _end(workers)
    for p in points:
        s = json.loads((p / "summary.json").read_text())
        assert s["status"] == "interrupted" and s["signal"] == "SIGTERM", s
        assert s["rows"] == len(whole_rows(p / "results.csv"))
