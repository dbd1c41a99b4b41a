"""Issue 18 items 8 and 9 (FMUs): the FMU cache verifies what it reuses, and a catalog FMU refuses calls out
of order and values no model has, with the reason logged.

FMI 2.0 wants fmi2Error for a call out of order; pythonfmu 0.7.0 reports only fmi2OK, fmi2Discard (a
do_step returning False) or fmi2Fatal (any exception), checked in its binary (docs/pythonfmu-quirks.md Q17).
So: a step size the FMU cannot take is Discard (FMI's way to ask for a smaller step), every other refusal is
fmi2Fatal with the reason logged, and after a fatal error the instance refuses every call.

Each case failed on the code before issue 18: a cached plant with two value references swapped ran "ok"
with a 2.3 deg tracking error; a changed GUID was accepted; a missing shared library was not rebuilt; a
fixed parameter set after initialization returned fmi2OK and was ignored; doStep before initialization
returned Discard without a message; after an unknown value reference (fmi2Fatal) the instance kept working;
doStep took any h; a payload inertia no rigid body has was accepted.
"""
from __future__ import annotations

import json
import re
import shutil
import zipfile
from pathlib import Path

import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402

from harness.runs.run import run_scenario  # noqa: E402
from tests.fmus.cosim import Slave  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import assert_one_line, cli_child, cli_inproc  # noqa: E402

SCENARIO = "twolink-rigid-ctc"
FMI_DISCARD, FMI_FATAL = 2, 4


def _rewrite(fmu: Path, edit) -> None:
    """Rewrite ``fmu`` in place: ``edit(name, data)`` returns the new bytes of a member, or None to drop it."""
    tmp = fmu.with_suffix(".tmp")
    with zipfile.ZipFile(fmu) as zi, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            data = edit(item.filename, zi.read(item.filename))
            if data is not None:
                zo.writestr(item, data)
    tmp.replace(fmu)


def _swap_value_references(name, data):
    if name != "modelDescription.xml":
        return data
    text = data.decode()
    a = re.search(r'name="theta\[1\]" valueReference="(\d+)"', text).group(1)
    b = re.search(r'name="theta\[2\]" valueReference="(\d+)"', text).group(1)
    text = text.replace(f'name="theta[1]" valueReference="{a}"', 'name="theta[1]" valueReference="@"')
    text = text.replace(f'name="theta[2]" valueReference="{b}"', f'name="theta[2]" valueReference="{a}"')
    return text.replace('valueReference="@"', f'valueReference="{b}"').encode()


def _new_guid(name, data):
    return re.sub(rb'guid="[^"]*"', b'guid="{00000000-0000-0000-0000-000000000000}"', data) \
        if name == "modelDescription.xml" else data


def _tampered_cache(scenario_fmus, cache: Path) -> Path:
    shutil.copytree(scenario_fmus, cache)
    _rewrite(cache / "TwoLinkRigidPlant.fmu", _swap_value_references)
    _rewrite(cache / "TwoLinkRigidCTC.fmu", _new_guid)
    _rewrite(cache / "TwoLinkRigidTrajectory.fmu", lambda n, d: None if n.endswith(".so") else d)
    return cache


def test_the_cache_rebuilds_what_changed_after_the_build(scenario_fmus, tmp_path):
    """Two value references swapped, a GUID changed, a shared library removed: each FMU is rebuilt, the log
    saying why, and the run gives the clean run's rows (2e-5 deg, not 2.3)."""
    clean = tmp_path / "clean"
    assert cli_inproc("run", SCENARIO, "--set", "interface=cs", "--set", "duration=0.3", "--quiet", "--build-dir", scenario_fmus,
                      "--out", clean)[0] == 0
    cache = _tampered_cache(scenario_fmus, tmp_path / "cache")
    out = tmp_path / "out"
    proc = cli_child("run", SCENARIO, "--set", "interface=cs", "--set", "duration=0.3", "--build-dir", cache, "--out", out, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    log = proc.stderr
    assert "building TwoLinkRigidPlant.fmu (its content changed after the build" in log, log
    assert "building TwoLinkRigidCTC.fmu (its GUID {00000000-0000-0000-0000-000000000000} is not the one" in log, log
    assert "building TwoLinkRigidTrajectory.fmu (incomplete: missing binaries/linux64/TwoLinkRigidTrajectory.so)" in log
    assert "TwoLinkRigidMotors" not in log  # untouched: reused
    assert (out / "results.csv").read_bytes() == (clean / "results.csv").read_bytes()
    assert max(json.loads((out / "summary.json").read_text())["max_tracking_error_deg"]) < 1e-3


def test_a_changed_fmu_that_cannot_be_rebuilt_here_is_refused_with_one_line(scenario_fmus, tmp_path):
    """This process already runs the plant's module (pythonfmu issue #228: it cannot build that module name
    again), so the changed plant is refused, naming the FMU and why, instead of run."""
    run_scenario(SCENARIO, tmp_path / "first", quiet=True, build_dir=scenario_fmus, sets=["interface=cs", "duration=0.01"],
                 plots=False)
    cache = tmp_path / "cache"
    shutil.copytree(scenario_fmus, cache)
    _rewrite(cache / "TwoLinkRigidPlant.fmu", _swap_value_references)
    rc, _, err = cli_inproc("run", SCENARIO, "--set", "interface=cs", "--set", "duration=0.01", "--quiet", "--build-dir", cache,
                            "--out", tmp_path / "out")
    assert_one_line(rc, err, "TwoLinkRigidPlant.fmu", "its content changed after the build", "run flexarm build")
    assert not (tmp_path / "out").exists()


# ----------------------------------------------------------------------------------------- calls out of order
@pytest.fixture
def plant(scenario_fmus, tmp_path):
    fmu = scenario_fmus / "TwoLinkRigidPlant.fmu"
    unzipped = Path(extract(str(fmu), unzipdir=str(tmp_path / "plant")))
    made = []

    def new(name="p"):
        s = Slave(fmu, unzipped, name)
        made.append(s)
        return s

    yield new
    for s in made:
        s.free()


def test_do_step_before_initialization_fails_saying_why(plant):
    p = plant()
    p.fmu.setupExperiment(startTime=0.0)
    with pytest.raises(FMICallException) as err:
        p.fmu.doStep(0.0, 1e-3)
    assert err.value.status == FMI_FATAL
    assert "fmi2DoStep(t=0) called before the end of initialization" in p.text(), p.text()


def test_a_fixed_parameter_set_after_initialization_fails_saying_why(plant):
    p = plant().init()
    with pytest.raises(FMICallException) as err:
        p.set("payload_mass", 5.0)
    assert err.value.status == FMI_FATAL
    assert "fixed parameter 'payload_mass' cannot be set after initialization" in p.text(), p.text()


def test_after_a_fatal_error_every_call_is_refused(plant):
    """An unknown value reference is fmi2Fatal; the instance then refuses every call, saying why (it used to
    go on stepping as if nothing had happened)."""
    p = plant().init()
    with pytest.raises(FMICallException) as err:
        p.fmu.getReal([987654])
    assert err.value.status == FMI_FATAL
    for call in (lambda: p.fmu.doStep(0.0, 1e-3), lambda: p.get("theta"), lambda: p.set("torque", 0.0)):
        with pytest.raises(FMICallException) as err:
            call()
        assert err.value.status == FMI_FATAL
    assert p.text().count("refused: the instance failed earlier") == 3, p.text()


def test_a_step_the_fmu_cannot_take_is_discarded_saying_why(plant):
    """More internal steps than one doStep may take (minutes the master cannot interrupt), and a step past
    the stop time given to fmi2SetupExperiment: Discard (ask for a smaller step), state unchanged."""
    p = plant().init()
    theta = p.get("theta")
    with pytest.raises(FMICallException) as err:
        p.fmu.doStep(0.0, 200.0)  # 200000 internal steps of 1 ms
    assert err.value.status == FMI_DISCARD and "internal steps of internal_step" in p.text(), p.text()
    assert (p.get("theta") == theta).all()
    q = plant("q")
    q.fmu.setupExperiment(startTime=0.0, stopTime=0.01)
    q.fmu.enterInitializationMode()
    q.fmu.exitInitializationMode()
    q.fmu.doStep(0.0, 0.005)
    with pytest.raises(FMICallException) as err:
        q.fmu.doStep(0.005, 0.01)
    assert err.value.status == FMI_DISCARD and "beyond the stop time" in q.text(), q.text()
    q.fmu.doStep(0.005, 0.005)  # up to the stop time: fine


def test_a_payload_inertia_no_rigid_body_has_is_refused(plant, scenario_fmus, tmp_path):
    """Principal moments 1, 0.1, 0.1: positive definite, but 1 > 0.1 + 0.1. The Ch. 6 plant still takes
    the Table 6.11 payload (its preset's own reading, D3)."""
    p = plant()
    p.fmu.setupExperiment(startTime=0.0)
    p.fmu.enterInitializationMode()
    p.set("payload_mass", 1.0)
    p.set("payload_inertia", [1.0, 0.1, 0.1, 0.0, 0.0, 0.0])
    with pytest.raises(FMICallException):
        p.fmu.exitInitializationMode()
    assert "'payload_inertia' = [1.0, 0.1, 0.1, 0.0, 0.0, 0.0] is not the inertia of a rigid body" in p.text()
    ch6 = scenario_fmus / "Ch66LinkPlant.fmu"
    c = Slave(ch6, Path(extract(str(ch6), unzipdir=str(tmp_path / "ch6"))), "c").init()
    c.step(1e-3)
    c.free()
