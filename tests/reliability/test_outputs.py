"""Issue 18 items 3 and 4: every output is complete or absent, an I/O error names its file and exits 3 (not
2, bad input), and a run owns its output folder: one writer at a time, a dead owner's lock taken over, what
an earlier run wrote cleared (or kept when the new run is refused), no empty folder left behind.

Each case failed on the code before issue 18: a full disk cut results.csv mid-row and exited 2 with a bare
``[Errno 28]``; a failed export left ``system.ssp.part``; two runs into one folder mixed their files; a killed
rerun left the old results beside the new system.ssp; old variant folders stayed; a run refused after its
folder was made left it empty behind.
"""
from __future__ import annotations

import errno
import json
import os
import resource
import shutil
import signal
import subprocess
import sys

import pytest

pytest.importorskip("fmpy")

from harness.engine import Recorder  # noqa: E402
from harness.runs.assembly import build_system  # noqa: E402
from harness.runs.run import run_one, run_scenario  # noqa: E402
from harness.runs.scenarios import load_scenario  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import (ROOT, cli_child, cli_inproc, part_files, start_cli, wait_for,  # noqa: E402
                                      whole_rows)

SCENARIO = "twolink-rigid-ctc"
LOCK_NAME = ".flexarm.lock"  # a run's lock file in its folder (harness/runs/outputs.py)
VARIANTS = "twolink-rigid-step-pd"  # variants ced, ctc


def _quiet(scenario_fmus, *sets):
    # the co-simulation path (twolink-rigid-ctc defaults to the Model Exchange path, which streams no rows)
    return ["--quiet", "--build-dir", scenario_fmus] + [a for s in ("interface=cs",) + sets for a in ("--set", s)]


# ----------------------------------------------------------------------------------------- full disk, I/O errors
class _DiskFull:
    """os.write that accepts ``budget`` bytes, then fails like a full disk (one short write first)."""

    def __init__(self, budget: int):
        self.budget = budget

    def __call__(self, fd, data):
        if self.budget <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        n = min(len(data), self.budget)
        self.budget -= n
        return os.write(fd, bytes(data[:n]))


def test_a_full_disk_cuts_results_at_a_row_boundary_and_names_the_file(scenario_fmus, tmp_path, monkeypatch):
    """The disk fills in the middle of a block of rows: the partial block is cut off (results.csv ends with a
    whole row), the run stops with an OutputError naming results.csv, no summary.json claims the rows are
    complete (it could not be written either), no part file stays."""
    import harness.engine.files as files
    from harness.engine.files import OutputError

    p = build_system(load_scenario(SCENARIO, ["interface=cs", "duration=2"]), scenario_fmus)
    monkeypatch.setattr(files, "os_write", _DiskFull(60_000))  # results.csv rows are ~500 bytes
    monkeypatch.setattr(Recorder, "block_bytes", 4096)  # a write every few rows
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(OutputError) as err:
        run_one(p, out, plots=False, write_ssp=False)
    assert str(out) in str(err.value) and "No space left on device" in str(err.value), str(err.value)
    text = (out / "results.csv").read_text()
    assert text.endswith("\n") and 10 < len(whole_rows(out / "results.csv")) < 201
    assert not (out / "summary.json").exists() and not part_files(out)


def _small_disk_run(tmp_path, size_kib: int, args: list[str]) -> tuple[subprocess.CompletedProcess, object]:
    """``flexarm ARGS`` with its --out on a tmpfs of ``size_kib`` (a real full disk, in a private mount
    namespace: unshare -rm); the folder is copied out afterwards. Skipped where that is not allowed."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare")
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", f"mount -t tmpfs -o size=64k tmpfs {tmp_path}"],
                           capture_output=True)
    if probe.returncode != 0:
        pytest.skip(f"no private tmpfs here: {probe.stderr.decode()[-200:]}")
    disk, copy = tmp_path / "disk", tmp_path / "copy"
    disk.mkdir()
    copy.mkdir()
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    script = (f'mount -t tmpfs -o size={size_kib}k tmpfs "$0" && cd "$0" && "$@"; rc=$?; cp -a "$0"/. {copy}/; '
              "exit $rc")
    cmd = ["unshare", "-rm", "sh", "-c", script, str(disk), sys.executable, "-m", "harness.cli", *map(str, args)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env, cwd=ROOT), copy


def test_a_real_full_disk_exits_3_naming_the_file(scenario_fmus, tmp_path):
    """ENOSPC from a real file system (a tmpfs just big enough for system.ssp): exit 3, one line naming the
    file, results.csv (if begun) cut at a row boundary, no part file."""
    ssp = tmp_path / "probe.ssp"
    assert cli_inproc("export-ssp", SCENARIO, "--set", "interface=cs", "--out", ssp, "--build-dir", scenario_fmus)[0] == 0
    size = (ssp.stat().st_size + 40_000) // 1024
    proc, copy = _small_disk_run(tmp_path, size, ["run", SCENARIO, "--out", "out"] +
                                 _quiet(scenario_fmus, "duration=20"))
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 3, (proc.returncode, proc.stderr)
    assert len(lines) == 1 and "No space left on device" in lines[0] and "out/results.csv" in lines[0], lines
    out = copy / "out"
    if (out / "results.csv").exists():
        assert (out / "results.csv").read_text().endswith("\n")
    assert not part_files(copy)


def test_a_failed_export_leaves_no_part_file_and_no_folder(scenario_fmus, tmp_path):
    """system.ssp larger than the file size limit (RLIMIT_FSIZE, EFBIG): exit 3 naming system.ssp, neither
    system.ssp nor system.ssp.part left, and the folder the run made removed again."""
    ssp = tmp_path / "probe.ssp"
    assert cli_inproc("export-ssp", SCENARIO, "--set", "interface=cs", "--out", ssp, "--build-dir", scenario_fmus)[0] == 0
    limit = ssp.stat().st_size // 2
    out = tmp_path / "made" / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.run([sys.executable, "-m", "harness.cli", "run", SCENARIO, "--out", str(out),
                           *map(str, _quiet(scenario_fmus, "duration=0.1"))], capture_output=True, text=True,
                          env=env, cwd=tmp_path, timeout=600,
                          preexec_fn=lambda: resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit)))
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert proc.returncode == 3 and len(lines) == 1, (proc.returncode, proc.stderr)
    assert str(out / "system.ssp") in lines[0] and "File too large" in lines[0], lines
    assert not (tmp_path / "made").exists() and not part_files(tmp_path)


# ----------------------------------------------------------------------------------------- one writer per folder
def test_a_second_run_into_the_same_folder_is_refused(scenario_fmus, tmp_path):
    """While a run owns its folder (its lock file names its pid), a second run there is refused with one
    line and exit 3, and touches nothing; the first run's files are its own."""
    out = tmp_path / "out"
    first = start_cli("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=60"), cwd=tmp_path)
    wait_for(lambda: len(whole_rows(out / "results.csv")) >= 5, "the first run's rows", proc=first)
    rc, _, err = cli_inproc("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=0.2"))
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 3 and len(lines) == 1 and f"process {first.pid}" in lines[0] and "in use" in lines[0], (rc, err)
    first.send_signal(signal.SIGTERM)
    first.communicate(timeout=120)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and summary["duration"] == 60.0
    assert summary["rows"] == len(whole_rows(out / "results.csv"))
    assert not (out / LOCK_NAME).exists()


def test_a_dead_owners_lock_is_taken_over(scenario_fmus, tmp_path):
    """A lock file left by a process that died (SIGKILL, power loss) does not block the folder."""
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    (out / LOCK_NAME).write_text(json.dumps({"pid": int(dead.stdout), "since": "earlier"}))
    rc, _, err = cli_inproc("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=0.1"))
    assert rc == 0, err
    assert json.loads((out / "summary.json").read_text())["status"] == "ok"
    assert not (out / LOCK_NAME).exists()  # given back at the end


# ----------------------------------------------------------------------------------------- reruns
def test_a_rerun_removes_the_variant_folders_it_no_longer_writes(scenario_fmus, tmp_path):
    out = tmp_path / "out"
    assert cli_inproc("run", VARIANTS, "--out", out, *_quiet(scenario_fmus, "duration=0.1"))[0] == 0
    assert (out / "ced").is_dir() and (out / "ctc").is_dir()
    (out / "notes.txt").write_text("mine")  # not a run's: stays
    assert cli_inproc("run", VARIANTS, "--out", out, *_quiet(scenario_fmus, "duration=0.1", "variants=ced"))[0] == 0
    assert (out / "ced" / "summary.json").is_file() and not (out / "ctc").exists()
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "summary.json").read_text())["variants"] == ["ced"]


def test_a_killed_rerun_leaves_no_earlier_result_beside_its_own(scenario_fmus, tmp_path):
    """The rerun is killed (SIGKILL) during its run: the folder holds its system.ssp and its rows so far,
    and nothing of the earlier run (no summary.json a reader could take for this run's)."""
    out = tmp_path / "out"
    assert cli_inproc("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=0.3"))[0] == 0
    old_rows = len(whole_rows(out / "results.csv"))
    proc = start_cli("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=60"), cwd=tmp_path)
    wait_for(lambda: len(whole_rows(out / "results.csv")) > old_rows + 5, "the rerun's rows", proc=proc)
    proc.kill()
    proc.communicate(timeout=60)
    assert not (out / "summary.json").exists() and not list(out.glob("*.png"))
    assert (out / "system.ssp").is_file()
    assert cli_inproc("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=0.1"))[0] == 0
    assert not [p.name for p in out.iterdir() if p.name.startswith(".")]  # the killed run's left-overs went too


def test_a_refused_rerun_keeps_the_earlier_results(scenario_fmus, tmp_path):
    """A rerun the FMUs refuse at initialization (bad input, exit 2, nothing run) leaves the earlier run's
    files as they were (system.ssp included)."""
    out = tmp_path / "out"
    assert cli_inproc("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=0.1"))[0] == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    rc, _, err = cli_inproc("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=0.1",
                                                                   "plant.armature=[-1,0]"))
    assert rc == 2 and "armature[1]" in err, err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before


def test_an_error_after_the_folder_is_made_leaves_no_folder(scenario_fmus, tmp_path):
    """Refused by the FMU after the run made its folder (and its parent): both removed again."""
    out = tmp_path / "runs" / "new"
    rc, _, err = cli_inproc("run", SCENARIO, "--out", out, *_quiet(scenario_fmus, "duration=0.1",
                                                                   "plant.armature=[-1,0]"))
    assert rc == 2, err
    assert not (tmp_path / "runs").exists()


def test_outputs_written_through_the_api_are_atomic(scenario_fmus, tmp_path, monkeypatch):
    """summary.json, the plots and system.ssp go through a part file and a rename: a write failing half-way
    leaves the earlier file whole and no part file."""
    import harness.engine.files as files
    from harness.engine.files import OutputError

    out = tmp_path / "out"
    run_scenario(SCENARIO, out, quiet=True, build_dir=scenario_fmus, sets=["interface=cs", "duration=0.1"])
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    monkeypatch.setattr(files, "os_write", _DiskFull(100))
    p = build_system(load_scenario(SCENARIO, ["interface=cs", "duration=0.1"]), scenario_fmus)
    with pytest.raises(OutputError) as err:
        run_one(p, out)  # system.ssp is the first file written
    assert "system.ssp" in str(err.value)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before and not part_files(out)
