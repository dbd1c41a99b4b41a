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
