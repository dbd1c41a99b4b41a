"""Helpers shared by tests/reliability: the CLI in this process (fast) or in a child (as a user runs it)."""
from __future__ import annotations

import contextlib
import io
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def cli_inproc(*args) -> tuple[int, str, str]:
    """``harness.cli.main(args)`` here: (exit code, stdout, stderr); an exception escaping main is reported
    as exit code "traceback" with its text in stderr (what a user would see as a traceback)."""
    from harness.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            rc = main([str(a) for a in args])
        except SystemExit as exc:
            rc = exc.code
        except BaseException as exc:  # noqa: BLE001  (what escapes is the bug being looked for)
            rc = "traceback"
            err.write(f"Traceback (most recent call last):\n{type(exc).__name__}: {exc}\n")
    return rc, out.getvalue(), err.getvalue()


def cli_child(*args, cwd=None, timeout=300) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    return subprocess.run([sys.executable, "-m", "harness.cli", *map(str, args)], cwd=cwd or ROOT, env=env,
                          capture_output=True, text=True, timeout=timeout)


def assert_one_line(rc, stderr: str, *fragments: str) -> str:
    """Exit code 2, one non-empty stderr line ``flexarm: error: ...`` holding every fragment, no traceback."""
    lines = [line for line in stderr.splitlines() if line.strip()]
    assert rc == 2, (rc, stderr)
    assert "Traceback" not in stderr and len(lines) == 1 and "error:" in lines[0], stderr
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    return lines[0]


# ----------------------------------------------------------------------------------------- life cycles
def rss_kib() -> int:
    """Resident set size of this process (KiB), from /proc/self/status."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    return 0


def cycle_fmu(fmu_path: Path, cycles: int, steps: int = 5, h: float = 1e-3, sample_every: int = 50,
              probe=None, reset: bool = False):
    """``cycles`` x (load, fmi2Instantiate, setupExperiment, initialization, ``steps`` doSteps, fmi2Terminate,
    fmi2FreeInstance + unload) of one FMU in this process; with ``reset``, one load and instantiation, then
    ``cycles`` x (setupExperiment ... fmi2Terminate, fmi2Reset), what a kept instance goes through
    (harness/engine/pool.py). Returns the samples of ``probe(unzipdir)`` (default: the RSS in KiB) taken every
    ``sample_every`` cycles, the first before any cycle."""
    import shutil

    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu_path))
    unzipdir = extract(str(fmu_path))
    sample = (lambda: probe(unzipdir)) if probe is not None else rss_kib

    def load(name):
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=name)
        fmu.instantiate()
        return fmu

    def run(fmu):
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for _ in range(steps):
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)
            t += h
        fmu.terminate()

    samples = [sample()]
    kept = load("kept") if reset else None
    try:
        for i in range(cycles):
            if reset:
                run(kept)
                kept.reset()
            else:
                fmu = load(f"c{i}")
                run(fmu)
                fmu.freeInstance()
                del fmu
            if (i + 1) % sample_every == 0:
                samples.append(sample())
    finally:
        if kept is not None:
            kept.freeInstance()
        shutil.rmtree(unzipdir, ignore_errors=True)
    return samples


# ----------------------------------------------------------------------------------------- processes (issue 18)
STARTED: list[subprocess.Popen] = []
"""Children started by :func:`start_cli`; tests/reliability/conftest.py ends those still running (and
their descendants, by pid) after each test, whatever the test found."""


def default_signal_handlers() -> None:
    """preexec_fn of a child the tests signal: SIGINT and SIGQUIT as a terminal gives them. A shell without
    job control starts background commands with SIGINT ignored, and the test process passes that on; a
    child that ignores SIGINT rightly keeps ignoring it (harness/engine/signals.py), which is not the case
    under test."""
    import signal

    for s in (signal.SIGINT, signal.SIGQUIT):
        signal.signal(s, signal.SIG_DFL)


def start_cli(*args, cwd=None) -> subprocess.Popen:
    """``flexarm ARGS`` as a child process (stdout/stderr piped), for tests that signal or kill it."""
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen([sys.executable, "-m", "harness.cli", *map(str, args)], cwd=cwd or ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_signal_handlers)
    STARTED.append(proc)
    return proc


def descendants(pid: int) -> list[int]:
    out, todo = [], [pid]
    while todo:
        kids = children(todo.pop())
        out += kids
        todo += kids
    return out


def end_started() -> None:
    """Kill what :func:`start_cli` started and what it started in turn, by pid (the test's own processes)."""
    import signal

    while STARTED:
        proc = STARTED.pop()
        pids = descendants(proc.pid) if proc.poll() is None else []
        for pid in [proc.pid] + pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
        try:
            proc.communicate(timeout=30)
        except (subprocess.TimeoutExpired, ValueError):
            pass


def wait_for(predicate, what: str, timeout: float = 180.0, proc: subprocess.Popen | None = None) -> None:
    """Poll ``predicate`` until it holds (a liveness wait, not a timing assertion); fail naming ``what`` if it
    never does, or if ``proc`` ended first."""
    import time

    import pytest

    deadline = time.monotonic() + timeout
    while not predicate():
        if proc is not None and proc.poll() is not None:
            out, err = proc.communicate()
            pytest.fail(f"the process ended (rc {proc.returncode}) before {what}: {err[-3000:]}")
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def whole_rows(path: Path) -> list[str]:
    """The data rows of a results.csv that end with their newline (what a reader keeps of a cut file)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    lines = text.splitlines(keepends=True)[1:]
    return [line for line in lines if line.endswith("\n")]


def children(pid: int) -> list[int]:
    """The pids of a process's children (Linux /proc)."""
    out = []
    for task in Path(f"/proc/{pid}/task").glob("*"):
        try:
            out += [int(x) for x in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie counts as ended)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def part_files(folder: Path) -> list[Path]:
    """Temporary output files left anywhere below ``folder`` (``NAME.PID.part``, and the old ``NAME.part``)."""
    return sorted(p for p in Path(folder).rglob("*.part"))
