"""Issue 18 items 5 and 9 (files): names and paths from files are validated, numbers from SSP files are
checked when read (one line naming the file, element and attribute), and the small refusals of item 9 for
scenario files and the command line.

Each case failed on the code before issue 18: a scenario name with ``..`` or an absolute one wrote its run
outside runs/; an SSP component source that was absolute, climbed out with ``../..`` or was a link leading out
was loaded (and loading an FMU runs its shared library); ``stepMultiplier="abc"`` gave a bare ValueError,
a base step of NaN or 0 a ValueError or ZeroDivisionError; a BOM was "Invalid statement"; a variant error
printed ``variants ced]:``; intervals longer than the run and a step load after its end were accepted
silently; ``build --jobs -3`` printed a traceback.
"""
from __future__ import annotations

import re
import shutil
import zipfile
from pathlib import Path

import pytest

pytest.importorskip("fmpy")

from harness.engine.errors import ConfigError  # noqa: E402
from harness.interop.ssp import export_ssp, load_ssp  # noqa: E402
from harness.runs.assembly import build_system  # noqa: E402
from harness.runs.scenarios import ScenarioError, load_scenario  # noqa: E402
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)
from tests.reliability.common import assert_one_line, cli_child, cli_inproc  # noqa: E402
from tests.reliability.test_bad_input import MINIMAL  # noqa: E402


# ----------------------------------------------------------------------------------------- scenario names
@pytest.mark.parametrize("name", ["ABS", "../../escape", "a/b", "..", ".hidden", "-dash", "a\\\\b", "x" * 101,
                                  "a b"], ids=["absolute", "dotdot", "slash", "parent", "hidden", "dash",
                                               "backslash", "long", "space"])
def test_a_scenario_name_is_one_path_component(scenario_fmus, tmp_path, name):
    """The name is the run's folder (runs/NAME by default): refused unless it is one plain path component,
    and nothing is written, inside runs/ or outside it."""
    work = tmp_path / "a" / "b" / "c"
    work.mkdir(parents=True)
    name = str(tmp_path / "abs") if name == "ABS" else name
    f = tmp_path / "s.toml"
    f.write_text(MINIMAL.replace('name = "s"', f'name = "{name}"'))
    proc = cli_child("run", f, "--quiet", "--build-dir", scenario_fmus, cwd=work)
    assert_one_line(proc.returncode, proc.stderr, "name", "one path component", str(f))
    assert not (tmp_path / "abs").exists() and not (tmp_path / "a" / "escape").exists()
    assert [p.name for p in tmp_path.rglob("*") if p.is_dir()] == ["a", "b", "c"]


# ----------------------------------------------------------------------------------------- SSP files
@pytest.fixture(scope="module")
def ssp(scenario_fmus, tmp_path_factory) -> Path:
    """The exported twolink-rigid-ctc system in mode C (so it has delayed connections and an update mode)."""
    p = build_system(load_scenario("twolink-rigid-ctc", ["interface=cs", "duration=0.1", "update_mode=C",
                                                         "update_interval=0.002"]), scenario_fmus)
    return export_ssp(p.system, tmp_path_factory.mktemp("ssp") / "system.ssp")


def _edited(ssp: Path, dest: Path, pattern: str, repl: str, count: int = 1) -> Path:
    """A copy of ``ssp`` with ``pattern`` replaced in its SystemStructure.ssd (``count`` times)."""
    with zipfile.ZipFile(ssp) as zi, zipfile.ZipFile(dest, "w") as zo:
        for item in zi.infolist():
            data = zi.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                text, n = re.subn(pattern, repl, data.decode(), count=count)
                assert n, pattern
                data = text.encode()
            zo.writestr(item, data)
    return dest


NUMBERS = [
    ('stepMultiplier="1"', 'stepMultiplier="abc"', "flx:Component stepMultiplier = 'abc' is not an integer"),
    ('stepMultiplier="1"', 'stepMultiplier="0"', "flx:Component stepMultiplier = '0' must be >= 1"),
    ('baseStep="[^"]*"', 'baseStep="NaN"', "flx:Master baseStep = 'NaN' is not finite"),
    ('baseStep="[^"]*"', 'baseStep="0"', "flx:Master baseStep = '0' must be > 0"),
    ('baseStep="[^"]*"', 'baseStep="1 ms"', "flx:Master baseStep = '1 ms' is not a number"),
    ('baseStepSize="[^"]*"', 'baseStepSize="abc"', None),  # the OSP fallback, not read when ours is there
    ('delay="1"', 'delay="x"', "flx:Connection delay = 'x' is not an integer"),
    ('delay="1"', 'delay="-1"', "flx:Connection delay = '-1' must be >= 0"),
    ('startTime="[^"]*"', 'startTime="soon"', "ssd:DefaultExperiment startTime = 'soon' is not a number"),
    ('stopTime="[^"]*"', 'stopTime="-1.0"', "stopTime = -1.0 is not after startTime"),
    ('updateInterval="[^"]*"', 'updateInterval="0"', "flx:UpdateMode updateInterval = '0' must be > 0"),
    ('mode="C"', 'mode="D"', "flx:UpdateMode mode = 'D' is not one of A, B, C"),
    ('<osp:StepSizeHint value="[^"]*"', '<osp:StepSizeHint value="fast"', "osp:StepSizeHint value = 'fast' is not a number"),
    ('(<ssv:Parameter name="Kp\\[1\\]">\\s*<ssv:Real value=")[^"]*"', '\\1abc"', "parameter 'Kp[1]'"),
]


@pytest.mark.parametrize("pattern,repl,fragment", NUMBERS, ids=[n[1].split("=")[0].strip("<(\\") + "=" +
                                                                n[1].split('"')[1] for n in NUMBERS])
def test_ssp_numbers_are_checked_when_read(ssp, tmp_path, pattern, repl, fragment):
    bad = _edited(ssp, tmp_path / "bad.ssp", pattern, repl)
    if fragment is None:
        load_ssp(bad, extract_to=tmp_path / "x")
        return
    with pytest.raises(ConfigError) as err:
        load_ssp(bad, extract_to=tmp_path / "x", validate_schema=False)
    text = str(err.value)
    assert "bad.ssp" in text and fragment in text and "\n" not in text, text


def _source_of(ssp: Path, instance: str) -> str:
    with zipfile.ZipFile(ssp) as z:
        ssd = z.read("SystemStructure.ssd").decode()
    return re.search(rf'name="{instance}"[^>]*source="([^"]*)"', ssd).group(1)


@pytest.mark.parametrize("how", ["absolute", "dotdot", "uri"])
def test_ssp_component_sources_stay_inside_the_archive(ssp, scenario_fmus, tmp_path, how):
    """A source naming an FMU outside the archive is refused before anything is loaded from it."""
    outside = tmp_path / "elsewhere.fmu"
    shutil.copy(scenario_fmus / "TwoLinkRigidPlant.fmu", outside)
    source = {"absolute": str(outside), "dotdot": "../../elsewhere.fmu", "uri": f"file://{outside}"}[how]
    old = _source_of(ssp, "plant")
    bad = _edited(ssp, tmp_path / "bad.ssp", f'source="{re.escape(old)}"', f'source="{source}"')
    with pytest.raises(ConfigError) as err:
        load_ssp(bad, extract_to=tmp_path / "x" / "y", validate_schema=False)
    assert "component 'plant'" in str(err.value) and source in str(err.value), str(err.value)
    assert "inside the SSP" in str(err.value)


def test_a_link_in_an_extracted_ssp_leading_out_is_refused(ssp, scenario_fmus, tmp_path):
    folder = tmp_path / "ssp"
    with zipfile.ZipFile(ssp) as z:
        z.extractall(folder)
    source = _source_of(ssp, "plant")
    (folder / source).unlink()
    (folder / source).symlink_to(scenario_fmus / "TwoLinkRigidPlant.fmu")
    with pytest.raises(ConfigError) as err:
        load_ssp(folder, validate_schema=False)
    assert "leads outside the SSP" in str(err.value), str(err.value)


# ----------------------------------------------------------------------------------------- scenario files
def test_a_byte_order_mark_is_read(tmp_path):
    f = tmp_path / "bom.toml"
    f.write_bytes("\ufeff".encode() + MINIMAL.encode())
    assert load_scenario(f).name == "s"


def test_a_variants_error_names_the_variant_whole():
    with pytest.raises(ScenarioError) as err:
        load_scenario("twolink-rigid-step-pd", ["variants.ced.controller=X"])
    assert str(err.value).startswith("--set variants.ced.controller=X: [variants ced]: controller 'X'"), str(err.value)


@pytest.mark.parametrize("text,fragment", [
    (MINIMAL + "record_interval = 0.1\n", "record_interval = 0.1 s is longer than the run"),
    (MINIMAL + "update_interval = 0.1\n", "update_interval = 0.1 s is longer than the run"),
    (MINIMAL + "[disturbance]\ntime = 0.05\ntorque = [1.0, 1.0]\n", "disturbance.time = 0.05 s is not before the end"),
    (MINIMAL + "[bounds]\ncheck_interval = 0.1\n", "bounds.check_interval = 0.1 s is longer than the run"),
], ids=["record_interval", "update_interval", "disturbance.time", "check_interval"])
def test_values_with_no_effect_are_refused(tmp_path, text, fragment):
    f = tmp_path / "s.toml"
    f.write_text(text)
    with pytest.raises(ScenarioError) as err:
        load_scenario(f)
    assert fragment in str(err.value) and str(f) in str(err.value), str(err.value)


def test_build_with_a_negative_job_count_is_one_line(tmp_path):
    rc, _, err = cli_inproc("build", "--robot", "twolink-rigid", "--jobs", "-3", "--out", tmp_path / "b")
    assert_one_line(rc, err, "--jobs must be >= 1", "-3")
    assert not (tmp_path / "b").exists()
