"""Issue 9 part 1, the bad-input catalogue: each case one clear message naming the field, variable or file;
from the CLI exit code 2 and no traceback unless ``--debug``.

Cases already tested elsewhere are not repeated here (docs/reliability.md lists them with their tests):
description dict fields (tests/plant/test_description.py: negative masses, non-positive-definite inertias,
zero-length axes, wrong types), scenario file fields and --set keys (tests/harness/test_scenarios.py),
CLI usage errors and malformed scenario TOML (tests/harness/test_run_cli.py), non-finite FMU inputs at the
FMU level (tests/fmus/test_catalog.py). Here: description *files*, scenario files and ``--set`` values through
the CLI, connections, step multiples, NaN/inf values, SSP archives, corrupt and foreign-platform FMUs.
"""
from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from plant.description import load_description  # noqa: E402
from plant.errors import DescriptionError  # noqa: E402
from harness.engine.system import ConfigError, System  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import assert_one_line, cli_child, cli_inproc  # noqa: E402

# ----------------------------------------------------------------------------------------- descriptions
GOOD_TOML = """name = "arm"
gravity = [0, 0, -9.81]
[[links]]
joint_type = "R"
axis = [0, 0, 1]
tip = [0.5, 0, 0]
[links.body]
mass = 2.0
com = [0.2, 0, 0]
inertia = [0.1, 0.2, 0.2]
"""

DESCRIPTION_FILES = [
    # (id, file text, fragments the message must hold besides the file name)
    pytest.param("good", GOOD_TOML, None, id="good"),
    ("missing-links", 'name = "arm"\ngravity = [0, 0, -9.81]\n', ["links"]),
    ("missing-name", GOOD_TOML.replace('name = "arm"\n', ""), ["name is required"]),  # body fields have defaults
    ("wrong-type-mass", GOOD_TOML.replace("mass = 2.0", 'mass = "heavy"'), ["links[0].body.mass"]),
    ("wrong-type-links", 'name = "arm"\nlinks = 3\n', ["links"]),
    ("negative-mass", GOOD_TOML.replace("mass = 2.0", "mass = -2.0"), ["links[0].body.mass"]),
    ("non-pd-inertia", GOOD_TOML.replace("[0.1, 0.2, 0.2]", "[0.1, -0.2, 0.2]"), ["links[0].body.inertia"]),
    ("triangle-violating-inertia", GOOD_TOML.replace("[0.1, 0.2, 0.2]", "[1.0, 0.1, 0.1]"),
     ["links[0].body.inertia", "triangle inequality", "allow_nonphysical_inertia"]),
    ("opt-out-not-a-bool", "allow_nonphysical_inertia = 1\n" + GOOD_TOML,
     ["allow_nonphysical_inertia", "true or false"]),
    ("zero-axis", GOOD_TOML.replace("axis = [0, 0, 1]", "axis = [0, 0, 0]"), ["links[0].axis"]),
    ("nan-tip", GOOD_TOML.replace("tip = [0.5, 0, 0]", "tip = [nan, 0, 0]"), ["links[0].tip"]),
    ("malformed-toml", GOOD_TOML.replace("mass = 2.0", "mass = "), ["malformed TOML"]),
]


@pytest.mark.parametrize("case,text,fragments", DESCRIPTION_FILES,
                         ids=[getattr(c, "id", None) or c[0] for c in DESCRIPTION_FILES])
def test_description_files(tmp_path, case, text, fragments):
    path = tmp_path / f"{case}.toml"
    path.write_text(text)
    if fragments is None:
        assert len(load_description(path).links) == 1
        return
    with pytest.raises(DescriptionError) as err:
        load_description(path)
    msg = str(err.value)
    assert str(path) in msg and "\n" not in msg.strip(), msg
    for f in fragments:
        assert f in msg, (f, msg)


def test_description_json_and_missing_file(tmp_path):
    bad = tmp_path / "arm.json"
    bad.write_text('{"name": "arm", "links": [')
    with pytest.raises(DescriptionError, match=r"arm\.json: malformed JSON"):
        load_description(bad)
    with pytest.raises(DescriptionError, match=r"none\.toml: no such file"):
        load_description(tmp_path / "none.toml")
    other = tmp_path / "arm.yaml"
    other.write_text("x: 1")
    with pytest.raises(DescriptionError, match=r"arm\.yaml: unknown format"):
        load_description(other)


def test_unknown_preset_is_named():
    from plant.presets import preset

    with pytest.raises(Exception) as err:
        preset("twolink-rigd")
    assert "twolink-rigd" in str(err.value), str(err.value)
    assert isinstance(err.value, (DescriptionError, KeyError, ValueError)), type(err.value)


# ----------------------------------------------------------------------------------------- scenario files (CLI)
MINIMAL = 'name = "s"\nrobot = "twolink-rigid"\ncontroller = "CTC"\nbase_step = 1e-3\nduration = 0.05\n'
LYAP = MINIMAL.replace('"twolink-rigid"', '"t3776-case2"').replace('"CTC"', '"Lyapunov"')

SCENARIO_FILES = [
    ("base_step-wrong-type", MINIMAL.replace("1e-3", '"1ms"'), ["base_step must be a finite number", "'1ms'"]),
    ("duration-negative", MINIMAL.replace("0.05", "-1"), ["duration must be > 0"]),
    ("controller-wrong-type", MINIMAL.replace('"CTC"', "5"), ["controller must be a non-empty string"]),
    ("unknown-preset", MINIMAL.replace('"twolink-rigid"', '"twolink-rigd"'), ["robot 'twolink-rigd'"]),
    ("preset-negative-mass", LYAP + "[preset]\npayload_mass = -1\n", ["payload_mass", ">= 0"]),
    ("preset-inf-mass", LYAP + "[preset]\npayload_mass = inf\n", ["payload_mass"]),
    ("connection-unknown-dst", MINIMAL + "[[connections]]\nfrom = 'plant.theta[1]'\nto = 'controller.nope[1]'\n",
     ["unknown variable 'controller.nope[1]'"]),
    ("connection-unknown-src", MINIMAL + "[[connections]]\nfrom = 'plant.nope'\nto = 'controller.theta[1]'\n",
     ["unknown variable 'plant.nope'"]),
    ("connection-to-an-output", MINIMAL + "[[connections]]\nfrom = 'plant.theta[1]'\nto = 'trajectory.theta_ref[1]'\n",
     ["'trajectory.theta_ref[1]' has causality output"]),
    ("connection-from-a-parameter", MINIMAL + "[[connections]]\nfrom = 'controller.Kp[1]'\nto = 'motors.voltage[1]'\n",
     ["'controller.Kp[1]' has causality parameter"]),
    ("duration-not-a-multiple", MINIMAL.replace("0.05", "0.0505"), ["duration = 0.0505", "base steps"]),
    ("update_interval-not-a-multiple", MINIMAL + "update_interval = 0.0015\n", ["update_interval = 0.0015"]),
    ("record_interval-not-a-multiple", MINIMAL.replace("1e-3", "3e-3").replace("0.05", "0.06")
     + "record_interval = 0.01\n", ["record_interval = 0.01"]),
    ("malformed-toml-array", MINIMAL + "[parameters.controller]\nKp = [1, 2\n", ["not valid TOML"]),
]


@pytest.mark.parametrize("case,text,fragments", SCENARIO_FILES, ids=[c[0] for c in SCENARIO_FILES])
def test_scenario_files_through_the_cli(scenario_fmus, tmp_path, case, text, fragments):
    f = tmp_path / f"{case}.toml"
    f.write_text(text)
    rc, _, err = cli_inproc("run", f, "--quiet", "--build-dir", scenario_fmus, "--out", tmp_path / "out")
    line = assert_one_line(rc, err, *fragments)
    if "connection" not in case:  # file errors name the file; system errors name the connection
        assert str(f) in line, line


def test_negative_mass_fmu_parameter_is_bad_input(scenario_fmus, tmp_path):
    """Refused before any FMU is instantiated, from the min the FMU's modelDescription declares."""
    f = tmp_path / "neg.toml"
    f.write_text(MINIMAL + "[parameters.plant]\npayload_mass = -1\n")
    rc, out, err = cli_inproc("run", f, "--quiet", "--build-dir", scenario_fmus, "--out", tmp_path / "out")
    assert_one_line(rc, err, "payload_mass = -1", "below its minimum 0", "TwoLinkRigidPlant", str(f))
    assert not (tmp_path / "out").exists()  # not even the folder (issue 18: it was left empty behind)
    rc, out, err = cli_inproc("run", "twolink-rigid-ctc", "--set", "plant.payload_mass=-1", "--quiet",
                              "--build-dir", scenario_fmus, "--out", tmp_path / "out2")
    assert_one_line(rc, err, "--set plant.payload_mass=-1", "below its minimum 0")


def test_fmu_refusing_its_configuration_before_the_first_step_is_bad_input(scenario_fmus, tmp_path):
    """The safety net: a value no min/max declares but the FMU refuses (plant.armature >= 0, checked when it
    leaves initialization mode) is a one-line error carrying the FMU's message, exit 2, nothing written."""
    f = tmp_path / "arm.toml"
    f.write_text(MINIMAL + "[parameters.plant]\narmature = [-1, 0]\n")
    out = tmp_path / "out"
    rc, _, err = cli_inproc("run", f, "--quiet", "--build-dir", scenario_fmus, "--out", out)
    assert_one_line(rc, err, str(f), "cannot be initialized", "fmi2ExitInitializationMode", "armature[1]", "-1")
    assert not out.exists(), list(out.iterdir())  # no summary, no results.csv, no system.ssp, no folder


# ----------------------------------------------------------------------------------------- --set values (CLI)
SETS = [
    ("duration=1e", ["--set duration=1e", "finite number"]),
    ("duration=", ["--set duration=", "empty value"]),
    ("=1", ["--set =1", "empty key"]),
    ("duration=nan", ["--set duration=nan", "finite number"]),
    ("duration=inf", ["--set duration=inf", "finite number"]),
    ("base_step=0", ["--set base_step=0", "base_step must be > 0"]),
    ("algorithm=magic", ["--set algorithm=magic", "algorithm must be one of"]),
    ("controller.Kp=[1,,2]", ["--set controller.Kp=[1,,2]", "not a valid TOML value"]),
    ('controller.Kp="a"', ["controller.Kp = 'a'"]),
    ("controller.Kp=[nan,1]", ["controller.Kp = [nan, 1]", "finite"]),
    ("plant.payload_mass=inf", ["plant.payload_mass = inf is not finite"]),
    ("initial.theta=[nan,0]", ["initial.theta", "finite"]),
    ("initial.theta_deg=[inf,0]", ["initial.theta_deg", "finite"]),
    ("disturbance.torque=[nan,0]", ["disturbance.torque", "finite"]),
    ("update_interval=0.0015", ["--set update_interval=0.0015", "whole number"]),
    ("duration=0.0505", ["--set duration=0.0505", "whole number"]),
]


@pytest.mark.parametrize("text,fragments", SETS, ids=[s[0] for s in SETS])
def test_set_values_that_do_not_parse_or_are_not_finite(scenario_fmus, tmp_path, text, fragments):
    rc, _, err = cli_inproc("run", "twolink-rigid-ctc", "--set", text, "--quiet", "--build-dir", scenario_fmus,
                            "--out", tmp_path / "out")
    assert_one_line(rc, err, *fragments)


def test_debug_shows_the_traceback(scenario_fmus, tmp_path):
    plain = cli_child("run", "twolink-rigid-ctc", "--set", "interface=cs", "--set", "duration=nan", cwd=tmp_path)
    assert_one_line(plain.returncode, plain.stderr, "duration")
    debug = cli_child("--debug", "run", "twolink-rigid-ctc", "--set", "interface=cs", "--set", "duration=nan", cwd=tmp_path)
    assert debug.returncode != 0 and "Traceback" in debug.stderr and "ScenarioError" in debug.stderr


# ----------------------------------------------------------------------------------------- SSP archives
def _zip(path: Path, members: dict[str, str]) -> Path:
    with zipfile.ZipFile(path, "w") as z:
        for n, text in members.items():
            z.writestr(n, text)
    return path


def test_ssp_without_ssd_and_with_malformed_xml(tmp_path):
    from harness.interop.ssp import load_ssp

    empty = _zip(tmp_path / "empty.ssp", {"readme.txt": "x"})
    with pytest.raises(ConfigError, match=r"empty\.ssp: no SystemStructure\.ssd"):
        load_ssp(empty)
    bad = _zip(tmp_path / "bad.ssp", {"SystemStructure.ssd": "<ssd:SystemStructureDescription"})
    with pytest.raises(ConfigError, match=r"bad\.ssp: SystemStructure\.ssd does not validate"):
        load_ssp(bad)
    unsafe = _zip(tmp_path / "unsafe.ssp", {"../evil.txt": "x"})
    with pytest.raises(ConfigError, match=r"unsafe\.ssp: unsafe path"):
        load_ssp(unsafe)


def test_ssp_that_is_not_a_zip(tmp_path):
    from harness.interop.ssp import load_ssp

    junk = tmp_path / "junk.ssp"
    junk.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(ConfigError, match="junk.ssp"):
        load_ssp(junk)


def test_ssp_that_does_not_exist(tmp_path):
    from harness.interop.ssp import load_ssp

    with pytest.raises(OSError, match="none.ssp"):  # OSError: a user error of the CLI (one line, exit 2)
        load_ssp(tmp_path / "none.ssp")


# ----------------------------------------------------------------------------------------- FMU files
def _truncated(src: Path, dst: Path) -> Path:
    data = src.read_bytes()
    dst.write_bytes(data[: len(data) // 2])
    return dst


def _other_platform(src: Path, dst: Path) -> Path:
    """The same FMU with its binaries moved to win64 (what an FMU built on Windows holds)."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as zo:
        for item in zi.infolist():
            zo.writestr(item.filename.replace("binaries/linux64", "binaries/win64"), zi.read(item.filename))
    return dst


@pytest.mark.parametrize("how", ["truncated", "garbage", "empty"])
def test_corrupt_fmu_files_name_the_file(scenario_fmus, tmp_path, how):
    f = tmp_path / f"{how}.fmu"
    if how == "truncated":
        _truncated(scenario_fmus / "TwoLinkRigidPlant.fmu", f)
    else:
        f.write_bytes(b"" if how == "empty" else b"not an fmu")
    s = System("s", base_step=1e-3)
    s.add("p", f)
    with pytest.raises(ConfigError) as err:
        s.validate()
    assert str(f) in str(err.value) and "instance 'p'" in str(err.value), str(err.value)


def test_truncated_fmu_in_the_build_folder_is_rebuilt(scenario_fmus, tmp_path):
    """A truncated catalog FMU in the FMU cache is not bad input of the user: ``run`` rebuilds it (its
    manifest cannot be read, so it is stale) and the run succeeds."""
    cache = tmp_path / "cache"
    shutil.copytree(scenario_fmus, cache)
    _truncated(scenario_fmus / "TwoLinkRigidPlant.fmu", cache / "TwoLinkRigidPlant.fmu")
    proc = cli_child("run", "twolink-rigid-ctc", "--set", "interface=cs", "--set", "duration=0.05", "--quiet", "--build-dir", cache,
                     "--out", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert zipfile.is_zipfile(cache / "TwoLinkRigidPlant.fmu")


def test_fmu_for_another_platform_api_error(scenario_fmus, tmp_path):
    """Through the API the foreign FMU is refused before it runs: simulate() raises, nothing is left open."""
    from harness.engine import simulate

    f = _other_platform(scenario_fmus / "TwoLinkRigidTrajectory.fmu", tmp_path / "win.fmu")
    s = System("s", base_step=1e-3)
    s.add("t", f)
    with pytest.raises(Exception) as err:
        simulate(s, 0.01)
    assert "linux64" in str(err.value) or "platform" in str(err.value), str(err.value)


def test_fmu_for_another_platform_in_the_cache_is_rebuilt(scenario_fmus, tmp_path):
    """A catalog FMU in the cache without this platform's binary is incomplete, not a platform problem of the
    user (issue 18 item 8): ``run`` rebuilds it, saying why, and the run succeeds."""
    cache = tmp_path / "cache"
    shutil.copytree(scenario_fmus, cache)
    _other_platform(scenario_fmus / "TwoLinkRigidPlant.fmu", cache / "TwoLinkRigidPlant.fmu")
    proc = cli_child("run", "twolink-rigid-ctc", "--set", "interface=cs", "--set", "duration=0.05", "--build-dir", cache,
                     "--out", tmp_path / "out", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert "building TwoLinkRigidPlant.fmu (incomplete: missing binaries/linux64/TwoLinkRigidPlant.so)" in proc.stderr
