"""The shared FMI mechanics (fmus/fmi/, fmus/builder.py), proven on the demo oscillator FMU.

Every FMU here is built once per module into a temporary folder; the slow part is pythonfmu's build
(well under a second each). Instances are driven through FMPy's FMU2Slave with loggingOn=True and
a capturing logger, because pythonfmu drops every message when logging is off (docs/pythonfmu-quirks.md Q4).
"""
from __future__ import annotations

import gc
import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave, fmi2LastSuccessfulTime  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from fmus.fmi import decode_state, encode_state  # noqa: E402
from tests.fmus.cosim import Slave  # noqa: E402
from fmus.builder import RUNTIME_FILES, BuildError, build_fmu, read_manifest, verify_fmu  # noqa: E402

REPO = Path(__file__).resolve().parents[2]
SLAVE = REPO / "fmus" / "slaves" / "demo_oscillator.py"
DEMO_PKG = REPO / "fmus" / "_demo_pkg"
OUTPUTS = ["position[1]", "position[2]", "velocity[1]", "velocity[2]", "acceleration[1]", "acceleration[2]"]
H = 0.01

FMI_DISCARD, FMI_FATAL = 2, 4


# --------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """All FMUs of this module, built before any is loaded: module names already loaded in this
    process are refused by the builder (they would collide, pythonfmu issue #228)."""
    root = tmp_path_factory.mktemp("fmus")
    out: dict[str, Path] = {}
    timings = {}

    def build(key, *args, **kwargs):
        t0 = time.perf_counter()
        out[key] = build_fmu(*args, **kwargs)
        timings[key] = time.perf_counter() - t0

    build("a", SLAVE, root / "a", "demo_osc_a", [DEMO_PKG], model_name="DemoOscillatorA")
    build("b", SLAVE, root / "b", "demo_osc_b", [DEMO_PKG], model_name="DemoOscillatorB",
          start_values={"stiffness": [10.0, 90.0], "mass[2]": 2.0})
    # same module name as "a" but other source: must be refused when loaded after "a"
    other_script = root / "demo_oscillator_edited.py"
    other_script.write_text(SLAVE.read_text() + "\n# edited after A was built\n")
    build("collide", other_script, root / "collide", "demo_osc_a", [DEMO_PKG], model_name="Collide")
    # unique module name, but a bundled _demo_pkg that differs from the one "a" ships
    pkg_copy = root / "pkg" / "_demo_pkg"
    shutil.copytree(DEMO_PKG, pkg_copy, ignore=shutil.ignore_patterns("__pycache__"))
    (pkg_copy / "oscillator.py").write_text((pkg_copy / "oscillator.py").read_text() + "\n# edited\n")
    build("pkgdiff", SLAVE, root / "pkgdiff", "demo_osc_pkgdiff", [pkg_copy], model_name="PkgDiff")
    raiser = root / "raiser.py"
    raiser.write_text(RAISER)
    build("raiser", raiser, root / "raiser", "flexarm_test_raiser", [], model_name="Raiser",
          settings={"rollback_on_discard": True})
    build("raiser_lean", raiser, root / "raiser_lean", "flexarm_test_raiser_lean", [], model_name="RaiserLean")
    nanout = root / "nanout.py"
    nanout.write_text(NANOUT)
    build("nanout", nanout, root / "nanout", "flexarm_test_nanout", [], model_name="NanOut")
    initlog = root / "initlog.py"
    initlog.write_text(RAISER + INIT_LOGGER)
    build("initlog", initlog, root / "initlog", "flexarm_test_initlog", [], model_name="InitLogger")
    out["_timings"] = timings
    return out


RAISER = textwrap.dedent("""
    from pythonfmu.enums import Fmi2Status
    from fmus.fmi import FlexarmSlave

    class Raiser(FlexarmSlave):
        description = "y = gain * u; its step raises when u > 1"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_input("u", unit="1", description="input copied to y")
            self.add_parameter("fatal", unit="1", start=0.0, description="1: report failed steps as fatal")
            self.add_parameter("gain", unit="1", start=1.0, variability="tunable", min=0.0, max=10.0,
                               description="factor from u to y")
            self.add_output("y", unit="1", description="gain * u at the end of the last step")

        def initialize(self):
            self.step_failure_status = Fmi2Status.fatal if self.fatal else Fmi2Status.discard

        def step(self, t, h):
            self.y = self.gain * self.u
            if self.u > 1:
                raise ZeroDivisionError("u > 1 is not allowed here")
""")


NANOUT = textwrap.dedent("""
    import math
    import numpy as np
    from fmus.fmi import FlexarmSlave

    class NanOut(FlexarmSlave):
        description = "a long output vector, a scalar output and a float state; u selects which turns NaN"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_input("u", unit="1", description="0: all finite; 1, 2, 3: big[7], s or _level NaN")
            self.add_output("big", size=16, unit="1", description="u + k")
            self.add_output("s", unit="1", description="2 u")
            self.add_output("tip", size=2, unit="1", derived=True, description="computed when read")
            self.add_state("_level", 0.0)

        def step(self, t, h):
            self.big[:] = self.u + np.arange(16.0)
            self.s = 2.0 * self.u
            self._level = self.u
            which = int(self.u)
            if which == 1:
                self.big[6] = math.nan
            elif which == 2:
                self.s = math.inf
            elif which == 3:
                self._level = math.nan

        def update_derived_outputs(self):
            self.tip[:] = (self.s, -self.s)
""")
INIT_LOGGER = textwrap.dedent("""

    class InitLogger(Raiser):
        description = "a Raiser that logs a warning while it is built (at fmi2Instantiate and fmi2Reset)"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.log("built while the host waits: held until the first callback", Fmi2Status.warning)
""")


@pytest.fixture(scope="module")
def unzipped(built, tmp_path_factory):
    root = tmp_path_factory.mktemp("unzipped")
    return {k: Path(extract(str(p), unzipdir=str(root / k))) for k, p in built.items() if k != "_timings"}


class Instance(Slave):
    """One FMU2Slave instance with logging on and every log message captured (tests.fmus.cosim.Slave), with
    scalar set/get and start values set before initialization mode."""

    def init(self, **start):
        self.fmu.setupExperiment(startTime=0.0)
        for k, v in start.items():
            self.set(k, v)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def set(self, name, value):
        self.fmu.setReal([self.vr[name]], [float(value)])

    def get(self, names=OUTPUTS) -> np.ndarray:
        return self.get_many(names)

    def step(self, h=H):
        super().step(h)


def analytic_position(t, force, k, m, c):
    """Step response of m x'' + c x' + k x = F from rest (underdamped)."""
    wn = math.sqrt(k / m)
    zeta = c / (2.0 * math.sqrt(k * m))
    wd = wn * math.sqrt(1.0 - zeta**2)
    return force / k * (1.0 - np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))


# --------------------------------------------------------------------------------------------- build
def test_build_contents_and_manifest(built):
    manifest = verify_fmu(built["a"])
    assert manifest["module_name"] == "demo_osc_a"
    assert manifest["model_name"] == "DemoOscillatorA"
    assert set(manifest["packages"]) == {"_demo_pkg", "fmus"}
    assert set(manifest["packages"]["fmus"]) == set(RUNTIME_FILES) and "fmi/slave.py" in RUNTIME_FILES
    import zipfile
    names = set(zipfile.ZipFile(built["a"]).namelist())
    for required in ["binaries/linux64/DemoOscillatorA.so", "resources/demo_osc_a.py",
                     "resources/_demo_pkg/oscillator.py", "resources/fmus/fmi/slave.py",
                     "resources/slavemodule.txt", "resources/flexarm_fmu.json"]:
        assert required in names
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    assert read_manifest(built["b"])["start_values"] == {"stiffness": [10.0, 90.0], "mass[2]": 2.0}
    print("build times [s]:", {k: round(v, 2) for k, v in built["_timings"].items()})


def test_builder_rejects_bad_input(tmp_path):
    with pytest.raises(ValueError, match="standard library|importable"):
        build_fmu(SLAVE, tmp_path, "json", [DEMO_PKG])
    with pytest.raises(ValueError, match="identifier"):
        build_fmu(SLAVE, tmp_path, "not-a-name", [DEMO_PKG])
    with pytest.raises(BuildError, match="no_such_parameter"):
        build_fmu(SLAVE, tmp_path, "demo_osc_badstart", [DEMO_PKG], start_values={"no_such_parameter": 1.0})
    with pytest.raises(BuildError, match=r"stiffness\[1\]"):
        build_fmu(SLAVE, tmp_path, "demo_osc_badvalue", [DEMO_PKG], start_values={"stiffness[1]": -1.0})


# ------------------------------------------------------------------------------------ model description
@pytest.mark.parametrize("key", ["a", "b"])
def test_fmpy_validate_reports_no_problems(built, key):
    assert validate_fmu(str(built[key])) == []


def test_model_description_units_descriptions_structure(built):
    md = read_model_description(str(built["b"]))
    units = {u.name for u in md.unitDefinitions}
    by_name = {v.name: v for v in md.modelVariables}
    for v in md.modelVariables:
        assert v.description, v.name
        assert v.unit in units, v.name
    assert by_name["position[1]"].unit == "m" and by_name["stiffness[2]"].unit == "N/m"
    assert by_name["position[1]"].initial == "exact" and by_name["position[1]"].start == "0"
    assert by_name["acceleration[2]"].initial == "calculated" and by_name["acceleration[2]"].start is None
    # start values from the build
    assert float(by_name["stiffness[1]"].start) == 10.0 and float(by_name["stiffness[2]"].start) == 90.0
    assert float(by_name["mass[2]"].start) == 2.0 and float(by_name["mass[1]"].start) == 1.0
    deps = {u.variable.name: ([d.name for d in u.dependencies], u.dependenciesKind) for u in md.outputs}
    assert deps["position[1]"] == ([], None)
    assert deps["acceleration[2]"] == (["force[2]"], ["fixed"])
    assert sorted(u.variable.name for u in md.initialUnknowns) == ["acceleration[1]", "acceleration[2]"]
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate


# --------------------------------------------------------------------------------------------- running
def test_simulate_default_experiment_matches_analytic(built):
    result = fmpy.simulate_fmu(str(built["a"]), debug_logging=True)
    t = result["time"]
    assert t[0] == 0.0 and t[-1] == pytest.approx(2.0) and len(t) == 201
    expected = analytic_position(t, 1.0, 40.0, 1.0, 0.8)
    np.testing.assert_allclose(result["position[1]"], expected, atol=1e-9)
    np.testing.assert_array_equal(result["position[1]"], result["position[2]"])
    # acceleration is computed at the force of the current point: a = (F - c v - k x) / m
    a = 1.0 - 0.8 * result["velocity[1]"] - 40.0 * result["position[1]"]
    np.testing.assert_allclose(result["acceleration[1]"], a, rtol=0, atol=1e-12)


def test_two_fmus_and_two_instances_in_one_process(built, unzipped):
    a1 = Instance(built["a"], unzipped["a"], "a1").init()
    a2 = Instance(built["a"], unzipped["a"], "a2").init(**{"force[1]": 3.0, "force[2]": 3.0})
    b = Instance(built["b"], unzipped["b"], "b").init()
    n = 150
    for _ in range(n):  # interleaved, as a master does
        a1.step(), b.step(), a2.step()
    t = n * H
    np.testing.assert_allclose(a2.get(), 3.0 * a1.get(), rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(a1.get(["position[1]"]), analytic_position(t, 1.0, 40.0, 1.0, 0.8), atol=1e-9)
    xb = b.get(["position[1]", "position[2]"])
    np.testing.assert_allclose(xb[0], analytic_position(t, 1.0, 10.0, 1.0, 0.8), atol=1e-9)
    np.testing.assert_allclose(xb[1], analytic_position(t, 1.0, 90.0, 2.0, 0.8), atol=1e-9)
    # each slave module came from the resources/ of an extraction of its own FMU (for "a" possibly
    # an earlier one: a module is imported once per process); no warnings
    origin_a = Path(sys.modules["demo_osc_a"].__file__)
    origin_b = Path(sys.modules["demo_osc_b"].__file__)
    assert origin_a.parent.name == origin_b.parent.name == "resources"
    assert origin_b.is_relative_to(unzipped["b"]) and origin_a.parent != origin_b.parent
    for inst in (a1, a2, b):
        assert not inst.messages, inst.text()
    # a message of the first instance lands in its own log, not in the last one set up (FMPy's printf
    # proxy has one target per process; tests.fmus.cosim dispatches by componentEnvironment)
    a1.set("force[2]", math.nan)
    with pytest.raises(FMICallException):
        a1.fmu.doStep(a1.t, H)
    assert "force[2]" in a1.text() and not a2.messages and not b.messages, (a1.text(), b.text())
    for inst in (a1, a2, b):
        inst.fmu.terminate()
        inst.free()


def test_direct_feedthrough_output_follows_input(built, unzipped):
    inst = Instance(built["a"], unzipped["a"]).init()
    inst.step()
    before = inst.get()
    inst.set("force[1]", 5.0)  # no step: acceleration[1] must see the new force at once
    after = inst.get()
    assert after[4] == pytest.approx(before[4] + 4.0, abs=1e-12)
    np.testing.assert_array_equal(after[[0, 1, 2, 3, 5]], before[[0, 1, 2, 3, 5]])
    inst.free()


# --------------------------------------------------------------------------------------------- failures
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_nonfinite_input_discards_step_with_message(built, unzipped, bad):
    inst = Instance(built["a"], unzipped["a"]).init()
    for _ in range(5):
        inst.step()
    before = inst.get()
    inst.set("force[2]", bad)
    with pytest.raises(FMICallException) as err:
        inst.fmu.doStep(inst.t, H)
    assert err.value.status == FMI_DISCARD
    assert "force[2]" in inst.text() and repr(bad) in inst.text()
    assert inst.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(inst.t)
    inst.set("force[2]", 1.0)
    after = inst.get()
    np.testing.assert_array_equal(after[:4], before[:4])  # state untouched by the rejected step
    inst.step()  # and the instance carries on
    assert np.isfinite(inst.get()).all()
    inst.free()


def test_diverging_integration_is_rolled_back(built, unzipped):
    # RK4 with one sub-step of 10 ms on a 1e8 N/m spring is violently unstable
    inst = Instance(built["a"], unzipped["a"]).init(**{"stiffness[1]": 1e8, "max_step": 1.0})
    last = None
    for _ in range(500):
        last = inst.get()
        try:
            inst.step()
        except FMICallException as exc:
            assert exc.status == FMI_DISCARD
            break
    else:
        pytest.fail("the unstable integration never failed")
    assert "became" in inst.text() and "[1]" in inst.text() and "rolled back" in inst.text()
    np.testing.assert_array_equal(inst.get()[:4], last[:4])
    assert np.isfinite(inst.get()).all()
    inst.free()


@pytest.mark.parametrize("name,value", [("stiffness[2]", -5.0), ("mass[1]", 0.0), ("damping[1]", math.nan)])
def test_invalid_parameter_fails_initialization_naming_it(built, unzipped, name, value):
    Instance(built["a"], unzipped["a"]).free()
    cls = sys.modules["demo_osc_a"].DemoOscillator

    def live():
        gc.collect()
        return sum(type(o) is cls for o in gc.get_objects())

    alive = live()  # collects first: dead instances from earlier tests still hold the class
    refs = sys.getrefcount(cls)
    for _ in range(3):  # repeatedly: the fatal path must leave the process healthy (pythonfmu quirk Q3)
        inst = Instance(built["a"], unzipped["a"])
        inst.fmu.setupExperiment(startTime=0.0)
        inst.set(name, value)
        inst.fmu.enterInitializationMode()
        with pytest.raises(FMICallException) as err:
            inst.fmu.exitInitializationMode()
        assert err.value.status == FMI_FATAL
        assert name in inst.text() and repr(value) in inst.text(), inst.text()
        inst.free()
    # without the compensation in FlexarmSlave._fatal the class loses a reference per fatal
    # error, dead instances stay alive, and the process later segfaults
    assert live() == alive and sys.getrefcount(cls) == refs
    ok = Instance(built["a"], unzipped["a"]).init()
    ok.step()
    assert np.isfinite(ok.get()).all() and not ok.messages
    ok.free()


@pytest.mark.parametrize("fatal", [False, True])
def test_exception_in_step_is_reported_with_its_text(built, unzipped, fatal):
    inst = Instance(built["raiser"], unzipped["raiser"]).init(fatal=float(fatal))
    inst.set("u", 0.5)
    inst.step()
    inst.set("u", 2.0)
    with pytest.raises(FMICallException) as err:
        inst.step()
    assert err.value.status == (FMI_FATAL if fatal else FMI_DISCARD)
    assert "ZeroDivisionError: u > 1 is not allowed here" in inst.text()
    assert "in step)" in inst.text() and "rolled back" in inst.text()
    if fatal:  # FMI 2.0: after fmi2Fatal only fmi2FreeInstance; every other call fails, saying why (Q17)
        with pytest.raises(FMICallException) as err:
            inst.get(["y"])
        assert err.value.status == FMI_FATAL and "refused: the instance failed earlier" in inst.text()
    else:
        assert inst.get(["y"])[0] == 0.5  # rolled back to the start of the failed step
        inst.set("u", 0.7)
        inst.step()
        assert inst.get(["y"])[0] == 0.7
    inst.free()
    gc.collect()


def test_failed_step_without_rollback_says_so_and_a_saved_state_restores_it(built, unzipped):
    """The default (no rollback snapshot): a step that fails inside the model leaves the state as it made it
    and says so; the FMI 2.0 way to retry, restoring a state saved before the step, gives it back bitwise."""
    inst = Instance(built["raiser_lean"], unzipped["raiser_lean"]).init()
    inst.set("u", 0.5)
    inst.step()
    saved = inst.fmu.getFMUstate()
    inst.set("u", 2.0)
    with pytest.raises(FMICallException) as err:
        inst.step()
    assert err.value.status == FMI_DISCARD
    assert "ZeroDivisionError" in inst.text() and "state left as the failed step made it" in inst.text()
    assert inst.get(["y"])[0] == 2.0  # what the failed step wrote
    inst.fmu.setFMUstate(saved)
    assert inst.get(["y"])[0] == 0.5 and inst.get(["u"])[0] == 0.5
    inst.set("u", 0.7)
    inst.step()
    assert inst.get(["y"])[0] == 0.7
    inst.fmu.freeFMUstate(saved)
    inst.free()
    gc.collect()


@pytest.mark.parametrize("u,named", [(1.0, "'big[7]' became nan"), (2.0, "'s' became inf"),
                                     (3.0, "'_level' became nan")])
def test_each_part_of_the_after_step_check_finds_a_non_finite_result(built, unzipped, u, named):
    """do_step's one check covers a long run of the buffer (a dot product), a float scalar output and a float
    state (one sum): each non-finite result is found and named; a derived output is computed when read."""
    inst = Instance(built["nanout"], unzipped["nanout"]).init()
    inst.set("u", 0.5)
    inst.step()
    assert inst.get(["tip[1]", "tip[2]", "s"]).tolist() == [1.0, -1.0, 1.0]
    inst.set("u", u)
    with pytest.raises(FMICallException) as err:
        inst.step()
    assert err.value.status == FMI_DISCARD and named in inst.text(), inst.text()
    inst.free()


def test_tunable_parameter_is_revalidated_between_steps(built, unzipped):
    md = read_model_description(str(built["raiser"]))
    gain = next(v for v in md.modelVariables if v.name == "gain")
    assert (gain.variability, gain.min, gain.max) == ("tunable", "0", "10")
    inst = Instance(built["raiser"], unzipped["raiser"]).init(u=0.5)
    inst.set("gain", 3.0)
    inst.step()
    assert inst.get(["y"])[0] == 1.5
    inst.set("gain", -1.0)
    with pytest.raises(FMICallException) as err:
        inst.step()
    assert err.value.status == FMI_DISCARD
    assert "'gain' = -1.0 is below its minimum 0.0" in inst.text()
    inst.set("gain", 2.0)
    inst.step()
    assert inst.get(["y"])[0] == 1.0
    inst.free()


def test_fixed_parameter_change_after_initialization_is_refused(built, unzipped):
    """FMI 2.0 §2.2.7: a fixed parameter cannot be set after initialization. The call fails with the reason
    logged (fmi2Fatal: the status pythonfmu 0.7.0 gives a failed call, docs/pythonfmu-quirks.md Q13, Q17),
    and the instance refuses every call after it; it used to return fmi2OK and ignore the value."""
    inst = Instance(built["a"], unzipped["a"]).init()
    before = inst.get()
    inst.set("position[1]", 1.0)  # setting an output: refused softly (an exact start value may be set), not fatal
    np.testing.assert_array_equal(inst.get(), before)
    assert "output 'position[1]' cannot be set" in inst.text()
    with pytest.raises(FMICallException) as err:
        inst.set("stiffness[1]", 1.0)
    assert err.value.status == FMI_FATAL
    assert "fixed parameter 'stiffness[1]' cannot be set after initialization" in inst.text(), inst.text()
    with pytest.raises(FMICallException):
        inst.step()
    assert "refused: the instance failed earlier" in inst.text()
    inst.free()


def test_module_name_collision_is_refused(built, unzipped):
    first = Instance(built["a"], unzipped["a"]).init()  # makes sure demo_osc_a is loaded from "a"
    with pytest.raises(RuntimeError, match=r"(?s)instantiate.*module name collision.*#228"):
        Instance(built["collide"], unzipped["collide"])
    first.free()


def test_fmus_of_two_builds_in_one_process_are_refused(built, unzipped):
    """Issue 18 item 8: an FMU whose bundled package differs from the copy another FMU already loaded in the
    process would run that copy's code (one module per name, Q9): fmi2Instantiate fails, naming both FMUs and
    the differing file (it was a warning, and the run went on with the first build's code)."""
    first = Instance(built["a"], unzipped["a"]).init()  # _demo_pkg already loaded from "a"
    with pytest.raises(Exception) as err:
        Instance(built["pkgdiff"], unzipped["pkgdiff"])
    text = str(err.value)
    assert "two different builds" in text and "FMU PkgDiff" in text and "already loaded in this process" in text, text
    assert "package '_demo_pkg'" in text and "oscillator.py" in text and "__init__.py" not in text, text
    first.free()


FREE_AFTER_INSTANTIATE = textwrap.dedent("""
    import sys
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave
    second = sys.argv[1]  # every InitLogger instance logs a warning in __init__
    md = read_model_description(second)
    for i in range(200):
        f = FMU2Slave(guid=md.guid, unzipDirectory=second, modelIdentifier="InitLogger", instanceName=f"p{i}")
        f.instantiate(loggingOn=True)
        f.freeInstance()  # no call in between: nothing may be left in the wrapper's log queue
    print("survived")
""")


def test_messages_logged_while_building_wait_for_the_first_callback(built, unzipped):
    """Quirk 16: an instance whose __init__ logs, freed right after fmi2Instantiate, must not crash the host
    (pythonfmu 0.7.0 flushes a non-empty queue through a destroyed logger); the message still reaches a
    host that goes on, at its first call."""
    proc = subprocess.run([sys.executable, "-c", FREE_AFTER_INSTANTIATE, str(unzipped["initlog"])],
                          capture_output=True, text=True, timeout=300, env=dict(os.environ, PYTHONPATH=str(REPO)))
    assert proc.returncode == 0 and "survived" in proc.stdout, (proc.returncode, proc.stderr[-2000:])
    second = Instance(built["initlog"], unzipped["initlog"])
    assert "held until the first callback" not in second.text()  # held while the instance is built
    second.fmu.setupExperiment(startTime=0.0)
    assert second.text().count("held until the first callback") == 1
    second.free()


# --------------------------------------------------------------------------------------------- state
def _trajectory(inst, n):
    rows = []
    for _ in range(n):
        inst.step()
        rows.append(inst.get())
    return np.array(rows)


def test_state_save_restore_is_bitwise(built, unzipped):
    inst = Instance(built["a"], unzipped["a"]).init()
    _trajectory(inst, 10)
    t_saved = inst.t
    state = inst.fmu.getFMUstate()
    reference = _trajectory(inst, 25)

    inst.fmu.setFMUstate(state)
    inst.t = t_saved
    again = _trajectory(inst, 25)
    assert again.tobytes() == reference.tobytes()

    blob = inst.fmu.serializeFMUstate(state)
    inst.fmu.freeFMUstate(state)
    other = Instance(built["a"], unzipped["a"], "other").init()  # a fresh instance, other history
    _trajectory(other, 3)
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    other.fmu.freeFMUstate(restored)
    other.t = t_saved
    assert _trajectory(other, 25).tobytes() == reference.tobytes()
    assert not inst.messages and not other.messages
    inst.free(), other.free()


def test_state_of_other_model_is_rejected(built, unzipped):
    a = Instance(built["a"], unzipped["a"]).init()
    blob = bytearray(a.fmu.serializeFMUstate(a.fmu.getFMUstate()))
    state = decode_state(bytes(blob))
    state["__model__"] = "SomethingElse"
    b = Instance(built["b"], unzipped["b"]).init()
    with pytest.raises(FMICallException):
        b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(encode_state(state)))
    assert "SomethingElse" in b.text()
    a.free(), b.free()


def test_state_encoding_round_trips_exactly():
    state = {"a": np.array([[0.1, -0.0], [np.nan, np.inf]]), "f": 1 / 3, "i": 7, "b": True, "s": "x",
             "n": None, "k": np.arange(3, dtype=np.int32)}
    back = decode_state(encode_state(state))
    assert back["a"].tobytes() == state["a"].tobytes() and back["a"].shape == (2, 2)
    assert back["f"] == state["f"] and back["i"] == 7 and back["b"] is True and back["n"] is None
    assert back["k"].dtype == np.int32
    with pytest.raises(TypeError):
        encode_state({"o": np.array([object()])})


def test_demo_slave_declares_all_its_state(built, unzipped):
    Instance(built["a"], unzipped["a"]).free()  # loads demo_osc_a from the FMU
    cls = sys.modules["demo_osc_a"].DemoOscillator
    slave = cls(instance_name="direct")
    assert slave.uncovered_attributes() == []
    slave.extra = 1.0
    assert slave.uncovered_attributes() == ["extra"]


# --------------------------------------------------------------------------------------------- isolation
CLEAN_HOST = textwrap.dedent("""
    import json, sys
    # the current Python has flexarm installed in editable mode: drop its finder, so that nothing
    # of the repo can be imported and every flexarm module must come out of the FMU
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in getattr(f, "__module__", "")]
    for name in ("fmus", "plant", "controllers", "harness", "_demo_pkg"):
        try:
            __import__(name)
        except ImportError:
            pass
        else:
            raise SystemExit(f"{name} is importable in the clean host")
    import fmpy
    unzipdir = sys.argv[1]
    result = fmpy.simulate_fmu(unzipdir, debug_logging=True)
    mods = {m: sys.modules[m].__file__ for m in ("demo_osc_a", "_demo_pkg", "fmus.fmi.slave", "pythonfmu")}
    print(json.dumps({"modules": mods, "last": [float(v) for v in result[-1]]}))
""")


def test_fmu_runs_in_a_clean_python(built, unzipped, tmp_path):
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([sys.executable, "-I", "-c", CLEAN_HOST, str(unzipped["a"])], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    for module, origin in report["modules"].items():
        assert Path(origin).is_relative_to(unzipped["a"] / "resources"), (module, origin)
    here = fmpy.simulate_fmu(str(unzipped["a"]))
    assert report["last"] == [float(v) for v in here[-1]]
