"""System validation (harness/engine/system.py) and the SSP 1.0 round trip (harness/interop/ssp.py)."""
from __future__ import annotations

import zipfile

import numpy as np
import pytest

from harness.runs.update_modes import apply_update_mode

from harness.engine import simulate
from harness.interop.ssp import ANNOTATION_TYPE, export_ssp, load_ssp, validate_ssd
from harness.engine.system import ConfigError, System, SystemError_

H = 1e-3


def two(fmus, algorithm="gauss-seidel") -> System:
    s = System("v", base_step=H, algorithm=algorithm)
    s.add("a", fmus["first_order"])
    s.add("b", fmus["first_order"])
    return s


# ------------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------------
def problems_of(system: System, **kw) -> list[str]:
    with pytest.raises(ConfigError) as info:
        system.validate(**kw)
    return info.value.problems


def test_unknown_variable_is_named_with_a_suggestion(fmus):
    s = two(fmus)
    s.connect("a.yy", "b.u")
    (p,) = problems_of(s)
    assert "'a.yy'" in p and "did you mean 'y'" in p
    s = two(fmus)
    s.connect("c.y", "b.u")
    assert "instance 'c' does not exist" in problems_of(s)[0]


def test_causality_mismatch_is_named(fmus):
    s = two(fmus)
    s.connect("a.u", "b.u")  # input -> input
    (p,) = problems_of(s)
    assert "'a.u' has causality input" in p
    s = two(fmus)
    s.connect("a.y", "b.a")  # output -> parameter
    (p,) = problems_of(s)
    assert "'b.a' has causality parameter" in p


def test_type_mismatch_is_named(fmus):
    s = two(fmus)
    s.add("c", fmus["counter"])
    s.connect("c.count", "a.u")
    (p,) = problems_of(s)
    assert "'c.count' is Integer" in p and "Real -> Real" in p


def test_double_connection_names_the_input_and_both_sources(fmus):
    s = two(fmus)
    s.add("c", fmus["first_order"])
    s.connect("a.y", "c.u")
    s.connect("b.y", "c.u")
    (p,) = problems_of(s)
    assert "'c.u' is connected 2 times" in p and "a.y" in p and "b.y" in p


def test_algebraic_loop_is_an_error_under_gauss_seidel_only(fmus):
    s = System("alg", base_step=H)
    s.add("g1", fmus["gain"])
    s.add("g2", fmus["gain"])
    s.connect("g1.y", "g2.u")
    s.connect("g2.y", "g1.u")
    (p,) = problems_of(s)
    assert "algebraic loop" in p
    assert "g1.y -> g2.u -> g2.y -> g1.u -> g1.y" in p
    warnings = s.validate(algorithm="jacobi")
    assert any("algebraic loop" in w for w in warnings)
    s.set_delay(s.connections[1], 1)  # a delayed connection breaks it
    assert not any("algebraic" in w for w in s.validate())
    # a loop through state outputs (FirstOrder has no feedthrough) is not algebraic
    t = two(fmus)
    t.connect("a.y", "b.u")
    t.connect("b.y", "a.u")
    assert t.validate() == []


def test_unconnected_inputs_warn_unless_required(fmus):
    s = two(fmus)
    s.connect("a.y", "b.u")
    (w,) = s.validate()
    assert "instance 'a'" in w and "u" in w and "start values" in w
    s.instances["a"].required_inputs.add("u")
    (p,) = problems_of(s)
    assert "required input 'a.u' is not connected" in p
    s.instances["a"].required_inputs = {"nope"}
    assert "'a.nope' is not an input" in problems_of(s)[0]


def test_every_problem_is_listed_in_one_error(fmus):
    s = two(fmus)
    s.instances["a"].parameters["aa"] = 1.0  # unknown parameter
    s.instances["a"].parameters["y"] = 1.0  # not a parameter
    s.instances["b"].start_values["a"] = 2.0  # a parameter given as a start value
    s.instances["b"].step_multiplier = 0
    s.connect("a.yy", "b.u")
    s.connect("a.u", "b.u")
    s.connect("a.y", "b.u", delay=-1)
    with pytest.raises(SystemError_) as info:
        s.validate()
    text = str(info.value)
    assert len(info.value.problems) == 8, text
    for needle in ("'a.aa'", "'a.y': causality is output", "'b.a': it is a parameter", "step multiplier 0",
                   "'a.yy'", "'a.u' has causality input", "delay -1", "'b.u' is connected 3 times"):
        assert needle in text, needle


def test_system_level_settings_are_checked(fmus):
    s = two(fmus)
    s.base_step = 0.0
    s.order = ["a", "x"]
    s.algorithm = "newton"
    text = "\n".join(problems_of(s))
    assert "base step 0.0" in text and "algorithm 'newton'" in text and "missing ['b']" in text
    assert "unknown ['x']" in text
    with pytest.raises(ConfigError, match="identifier"):
        s.add("a.b", fmus["first_order"])
    with pytest.raises(ConfigError, match="added twice"):
        s.add("a", fmus["first_order"])


# ------------------------------------------------------------------------------------------------
# SSP
# ------------------------------------------------------------------------------------------------
def rich_system(fmus) -> System:
    """Parameters, start values, a multiplier, an explicit order, delays, an update mode."""
    s = System("rich", base_step=H, stop_time=0.05, description="SSP round-trip test")
    s.add("plant", fmus["first_order"], parameters={"a": 1.0, "b": 0.1, "x0": 0.7})
    s.add("ctrl", fmus["hold_controller"], parameters={"gain": 0.3, "kz": 1.0 / 3.0},
          start_values={"u": 0.123456789})
    s.add("obs", fmus["first_order"], parameters={"a": 0.9, "b": 0.1}, step_multiplier=3,
          required_inputs={"u"})
    s.connect("plant.y", "ctrl.u")
    s.connect("ctrl.y", "plant.u")
    s.connect("plant.y", "obs.u", delay=2)
    apply_update_mode(s, "ctrl", "C", 4 * H)
    return s


def test_ssp_export_is_valid_ssp_1_0(fmus, tmp_path):
    s = rich_system(fmus)
    path = export_ssp(s, tmp_path / "rich.ssp")
    with zipfile.ZipFile(path) as z:
        names = sorted(z.namelist())
        ssd = z.read("SystemStructure.ssd")
    # one file per distinct FMU (plant and obs share FirstOrder.fmu)
    assert names == ["SystemStructure.ssd", "resources/FirstOrder.fmu", "resources/HoldController.fmu"]
    assert validate_ssd(ssd) == []
    assert ANNOTATION_TYPE.encode() in ssd and b"osp:FixedStepAlgorithm" in ssd
    # a third-party reader (FMPy's, which validates against the same XSD) sees the structure
    from fmpy.ssp.ssd import read_ssd

    read = read_ssd(str(path))
    comps = {c.name: c for c in read.system.elements}
    assert set(comps) == {"plant", "ctrl", "obs"}
    assert comps["ctrl"].source == "resources/HoldController.fmu"
    assert len(read.system.connections) == 3
    params = {p.name: p.value for b in comps["ctrl"].parameterBindings for ps in b.parameterValues
              for p in ps.parameters}
    assert params["gain"] == "0.3" and params["model_update_interval"] == repr(4 * H)
    assert validate_ssd(ssd.replace(b'kind="input"', b'kind="sideways"', 1))  # the check can fail
    assert validate_ssd(ssd.replace(b"<ssd:Elements>", b"<ssd:Elementz>", 1))


def test_ssp_round_trip_gives_identical_results(fmus, tmp_path):
    s = rich_system(fmus)
    path = export_ssp(s, tmp_path / "rich.ssp")
    loaded = load_ssp(path, extract_to=tmp_path / "extracted")
    assert loaded.to_dict() == s.to_dict()
    assert loaded.instances["ctrl"].fmu.parent == tmp_path / "extracted" / "resources"
    assert loaded.instances["ctrl"].parameters["kz"] == 1.0 / 3.0  # bit for bit
    r1 = simulate(s)
    r2 = simulate(loaded)
    assert r1.ok and r2.ok, (r1.message, r2.message)
    assert r1.series.names == r2.series.names
    assert r1.series.times.tobytes() == r2.series.times.tobytes()
    assert r1.series.data.tobytes() == r2.series.data.tobytes()
    # and a second generation exports the same structure
    again = load_ssp(export_ssp(loaded, tmp_path / "again.ssp"))
    assert again.to_dict() == s.to_dict()
    # the delays and the multiplier did matter: without them the run differs
    plain = s.copy()
    plain.connections = [type(c)(c.src_instance, c.src_variable, c.dst_instance, c.dst_variable)
                         for c in plain.connections]
    plain.instances["obs"].step_multiplier = 1
    r3 = simulate(plain)
    assert not np.array_equal(r3.series.data, r1.series.data)


def test_load_ssp_rejects_what_it_cannot_run(fmus, tmp_path):
    s = rich_system(fmus)
    path = export_ssp(s, tmp_path / "rich.ssp")
    broken = tmp_path / "broken.ssp"
    with zipfile.ZipFile(path) as zin, zipfile.ZipFile(broken, "w") as zout:
        for item in zin.namelist():
            data = zin.read(item)
            if item == "SystemStructure.ssd":
                data = data.replace(b'source="resources/HoldController.fmu"', b'source="resources/Missing.fmu"')
            zout.writestr(item, data)
    with pytest.raises(ConfigError, match="Missing.fmu"):
        load_ssp(broken)
    with pytest.raises(ConfigError):  # export validates the system first
        bad = s.copy()
        bad.connect("plant.nope", "obs.u")
        export_ssp(bad, tmp_path / "bad.ssp")
