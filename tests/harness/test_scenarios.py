"""Scenario files (harness/runs/scenarios/*.toml, harness/runs/scenarios.py): every seed case exists, loads, validates
and builds a valid system on the catalog FMUs; ``--set`` parsing and its errors; file validation errors name
the file and the field.

The ``scenario_fmus`` fixture builds the catalog FMUs the scenarios use once per session, in a child Python
(the builder refuses module names already loaded in the calling process, pythonfmu issue #228, and other test
modules load catalog FMUs of the same names), into a folder every module of tests/harness shares.
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from harness.runs.scenarios import (INSTANCES, SEED_SCENARIOS, Scenario, ScenarioError, dumps_toml, list_scenarios, load_scenario, parse_set, parse_value, scenario_path)

ROOT = Path(__file__).resolve().parents[2]

_BUILD = """
import json, sys
from concurrent.futures import ThreadPoolExecutor
from harness.runs.fmu_cache import ensure_fmus
out, todo = sys.argv[1], json.loads(sys.argv[2])
with ThreadPoolExecutor(2) as pool:  # both interfaces: a scenario runs on either (--set interface=cs|me)
    list(pool.map(lambda item: ensure_fmus(item[0][0], item[1], out, interface=item[0][1]),
                  [((robot, i), kinds) for robot, kinds in todo.items() for i in ("cs", "me")]))
"""


def needed_fmus() -> dict[str, list[str]]:
    """robot -> catalog kinds every shipped scenario (and variant) needs."""
    need: dict[str, list[str]] = {}
    for name in list_scenarios():
        for part in load_scenario(name).resolved_variants():
            kinds = need.setdefault(part.robot, ["Plant", "Trajectory"] + (["Motors"] if part.motors else []))
            if part.controller not in kinds:
                kinds.append(part.controller)
    return need


@pytest.fixture(scope="session")
def scenario_fmus(tmp_path_factory) -> Path:
    """Folder with every catalog FMU the shipped scenarios use, co-simulation and Model Exchange (built in a
    child process, once)."""
    pytest.importorskip("fmpy")
    out = tmp_path_factory.getbasetemp() / "scenario_fmus"
    out.mkdir(exist_ok=True)
    proc = subprocess.run([sys.executable, "-c", _BUILD, str(out), json.dumps(needed_fmus())], cwd=ROOT,
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


# ----------------------------------------------------------------------------------------- the files
def test_every_seed_scenario_exists_and_loads():
    names = list_scenarios()
    assert set(SEED_SCENARIOS) <= set(names), set(SEED_SCENARIOS) - set(names)
    for name in names:
        sc = load_scenario(name)
        assert sc.name == name == scenario_path(name).stem
        assert sc.description and sc.source, name
        assert sc.n_steps * sc.base_step == pytest.approx(sc.duration)


def test_key_settings_follow_the_references():
    for name in list_scenarios():
        sc = load_scenario(name)
        if sc.robot.startswith("t3776"):  # Ch. 5: 10 s at the report's 0.1 ms, controller every step
            assert (sc.base_step, sc.duration, sc.update_mode, sc.update_interval) == (1e-4, 10.0, "B", 1e-4)
            assert sc.controller == "Lyapunov" and sc.parameters["controller"]["assumed_payload_mass"] == 68.0
        elif sc.robot.startswith("ch6"):  # Ch. 6: 1 ms, 10 s
            assert (sc.base_step, sc.duration) == (1e-3, 10.0)
        elif sc.robot == "twolink-rigid":
            assert (sc.base_step, sc.duration) == (1e-3, 25.0)
    assert load_scenario("t3776-case2-227kg").parameters["plant"]["payload_mass"] == 227.0
    assert load_scenario("t3776-case1-clip50").parameters["controller"]["voltage_limit"] == 50.0
    q1 = load_scenario("t3776-case3-improper-p").parameters["controller"]["Q1"]
    assert q1[:6] == [10000.0] * 6 and q1[6:] == [100.0] * 7
    for name in ("ch6-6link-100hz-zero", "ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz"):
        sc = load_scenario(name)
        assert (sc.update_mode, sc.update_interval) == ("A", 0.01), name
        assert sc.parameters["controller"]["rho"] == 1e-6
    assert load_scenario("ch6-6link-100hz-zero").parameters["controller"]["termination_threshold"] == 0.5
    assert load_scenario("ch6-6link-adaptive-over").parameters["controller"]["initial_estimate"][0] == 120.0
    assert load_scenario("ch6-6link-adaptive-zero").parameters["controller"]["initial_estimate"] == [0.0] * 10
    for name in ("twolink-rigid-step-pd", "twolink-rigid-step-pid"):
        sc = load_scenario(name)
        assert sc.disturbance is not None and sc.disturbance.torque == (1.0, 1.0)
        assert [v.name for v in sc.variants] == ["ced", "ctc"]
        ced, ctc = sc.resolved_variants()
        assert (ced.controller, ctc.controller, ced.variant, ctc.variant) == ("CED", "CTC", "ced", "ctc")
        assert ced.disturbance == sc.disturbance
    pid = load_scenario("twolink-rigid-step-pid").resolved_variants()
    assert pid[0].parameters["controller"]["pid"] == 1.0
    assert pid[1].parameters["controller"]["KI"] == [289.0 * 34.0, 121.0 * 22.0]


def test_every_scenario_builds_a_valid_system(scenario_fmus):
    from harness.runs.assembly import build_system

    for name in list_scenarios():
        for part in load_scenario(name).resolved_variants():
            p = build_system(part, scenario_fmus)
            s = p.system
            assert set(s.instances) == {"plant", "trajectory", "controller"} | ({"motors"} if part.motors else set())
            if part.interface == "me":  # the ME twins: no torque law to pass, the controller not sampled
                assert s.interface == "me" and s.update_modes == ({} if part.update_mode == "B" else
                                                                  {"controller": {"mode": "A", "update_interval": part.update_interval}})
                assert all(i.step_multiplier == 1 for i in s.instances.values())
                continue
            assert s.order[0] == "controller" and s.update_modes["controller"]["mode"] == part.update_mode
            nt, nb = p.n_theta, p.n_beta
            # plant -> controller (theta, theta_dot, beta, beta_dot), trajectory -> controller (3 nt),
            # controller -> motors (nt), plant -> motors (2 nt), motors -> plant (3 nt), the derivative
            # hand-off: controller -> motors and motors -> plant (nt x nt each); the Ch. 6 arms' sampled
            # estimator also gets the plant's regression integrals (Xi: 10 per coordinate, xi, the clock) and
            # tells the plant whether it still reads them (regression_needed)
            extra = 11 * (nt + nb) + 2 if any(c.src_variable == "regression_time" for c in s.connections) else 0
            assert bool(extra) == name.startswith("ch6"), name
            assert len(s.connections) == 2 * nt + 2 * nb + 3 * nt + nt + 2 * nt + 3 * nt + 2 * nt * nt + extra, name
            assert all(f"plant.disturbance[{j + 1}]" not in {c.dst for c in s.connections} for j in range(nt))
            interval = part.update_interval
            ctrl = s.instances["controller"]
            if part.update_mode == "A":
                assert ctrl.step_multiplier == 1 and ctrl.parameters["model_update_interval"] == interval
            else:
                assert ctrl.step_multiplier == round(interval / part.base_step)


def test_overrides_reach_the_fmu_parameters(scenario_fmus):
    from harness.runs.assembly import build_system

    p = build_system(load_scenario("t3776-case2-227kg"), scenario_fmus)
    assert p.value("plant", "payload_mass") == 227.0 and p.value("controller", "assumed_payload_mass") == 68.0
    p = build_system(load_scenario("t3776-case3-improper-p"), scenario_fmus)
    assert p.value("controller", "Q1[7]") == 100.0 and p.value("controller", "Q3[1]") == 100000.0
    p = build_system(load_scenario("twolink-rigid-ctc", ["initial.theta_deg=[10, 20]", "controller.Kp[2]=100",
                                                         "plant.payload_mass=0.5"]), scenario_fmus)
    assert p.value("plant", "theta0[1]") == pytest.approx(math.radians(10))
    assert p.value("plant", "theta0[2]") == pytest.approx(math.radians(20))
    assert p.value("controller", "Kp[1]") == 289.0 and p.value("controller", "Kp[2]") == 100.0
    assert p.value("plant", "payload_mass") == 0.5
    ced = load_scenario("twolink-rigid-step-pd").resolved_variants()[0]
    p = build_system(ced, scenario_fmus)
    assert p.system.instances["plant"].start_values == {"disturbance[1]": 1.0, "disturbance[2]": 1.0}
    assert not p.manipulators
    late = load_scenario("twolink-rigid-step-pd", ["disturbance.time=0.5"]).resolved_variants()[1]
    p = build_system(late, scenario_fmus)
    assert not p.system.instances["plant"].start_values and len(p.manipulators) == 2 and p.notes


def test_ssp_export_of_a_scenario_reads_back(scenario_fmus, tmp_path):
    from harness.runs.assembly import build_system
    from harness.interop.ssp import export_ssp, load_ssp

    p = build_system(load_scenario("ch6-6link-100hz-zero"), scenario_fmus)
    back = load_ssp(export_ssp(p.system, tmp_path / "s.ssp"))
    assert list(back.instances) == list(p.system.instances)
    assert [str(c) for c in back.connections] == [str(c) for c in p.system.connections]
    assert back.update_modes == p.system.update_modes and back.order == p.system.order
    assert back.instances["controller"].parameters == p.system.instances["controller"].parameters


def test_bad_parameter_names_are_named(scenario_fmus):
    from harness.runs.assembly import build_system
    from harness.engine.system import ConfigError

    for sets, text in ((["controller.Kpp=1"], "'Kpp'"), (["controller.Kp=[1, 2, 3]"], "2 elements"),
                       (["plant.theta=1"], "output"), (["motors.voltage_limit=[1, 2]"], "6 elements")):
        name = "t3776-case2" if sets[0].startswith("motors") else "twolink-rigid-ctc"
        with pytest.raises(ConfigError) as err:
            build_system(load_scenario(name, sets), scenario_fmus)
        assert text in str(err.value) and sets[0] in str(err.value), str(err.value)


# ----------------------------------------------------------------------------------------- --set
def test_parse_value_and_set():
    assert parse_value("2") == 2 and parse_value("1e-3") == 1e-3 and parse_value("[1, 2.5]") == [1, 2.5]
    assert parse_value("true") is True and parse_value("B") == "B" and parse_value('"x y"') == "x y"
    assert parse_set("controller.Kp=[300,150]") == ("controller.Kp", [300, 150])
    assert parse_set(" duration = 2 ") == ("duration", 2)
    for bad in ("duration", "=2", "duration=", "controller.Kp=[1,2"):
        with pytest.raises(ScenarioError) as err:
            parse_set(bad)
        assert bad in str(err.value) and "\n" not in str(err.value)


def test_with_sets_changes_fields_parameters_and_tables():
    sc = load_scenario("ch6-6link-adaptive-zero", [
        "duration=2", "update_mode=a", "update_interval=0.02", "controller.model_update_interval=0.02",
        "controller.Kp[1]=8", "preset.gravity=9.8", "bounds.tracking_error_deg=45", "initial.theta_deg=[0,0,0,0,0,0]",
        "algorithm=jacobi"])
    assert (sc.duration, sc.update_mode, sc.update_interval, sc.algorithm) == (2.0, "A", 0.02, "jacobi")
    c = sc.parameters["controller"]
    assert c["model_update_interval"] == 0.02 and c["Kp[1]"] == 8.0 and c["rho"] == 1e-3
    assert sc.parameters["plant"]["gravity"] == 9.8 and sc.bounds.tracking_error_deg == 45.0
    assert sc.initial["theta_deg"] == [0.0] * 6
    assert len(sc.sets) == 9
    base = load_scenario("ch6-6link-adaptive-zero")
    assert base.duration == 10.0 and "Kp[1]" not in base.parameters["controller"]  # unchanged
    # base_step alone moves the controller interval along (update_interval defaults to it)
    assert load_scenario("twolink-rigid-ctc", ["base_step=5e-4"]).update_interval == 5e-4
    # variants: select, and change one
    sc = load_scenario("twolink-rigid-step-pid", ["variants=ctc", "variants.ctc.controller.KI=[0, 0]"])
    (only,) = sc.resolved_variants()
    assert only.variant == "ctc" and only.parameters["controller"]["KI"] == [0.0, 0.0]
    with pytest.raises(ScenarioError, match=r"--set motors=false: .*\[parameters.motors\] is given"):
        load_scenario("t3776-case2", ["preset.voltage_limit=50", "motors=false"])


@pytest.mark.parametrize("text,named", [
    ("foo=1", "unknown key 'foo'"),
    ("durration=1", "did you mean 'duration'"),
    ("duration=abc", "duration must be a finite number"),
    ("duration=-1", "duration must be > 0"),
    ("duration=0.00015", "whole number"),
    ("update_mode=D", "update_mode must be one of A, B, C"),
    ("algorithm=rk4", "algorithm must be one of"),
    ("controller=PID", "controller 'PID' has no FMU for t3776-case2"),
    ("robot=ur5", "robot 'ur5'"),
    ("name=x", "name of a scenario cannot be changed"),
    ("controler.Kp=1", "did you mean 'controller'"),
    ("controller.Kp=abc", "a parameter value must be"),
    ("controller=", "empty value"),
    ("preset.twist_convention=B", "fixed when the catalog FMUs are built"),
    ("preset.payload_mass=-1", "payload_mass"),
    ("preset.nope=1", "not an option of preset"),
    ("initial.theta_degs=[1]", "unknown key 'theta_degs'"),
    ("bounds.tracking_error=1", "unknown key 'tracking_error'"),
    ("disturbance.time=1", "needs torque"),
    ("variants=ced", "has no variants"),
    ("variants.ced.pid=1", "unknown variant"),
    ("controller.Kp.x=1", "INSTANCE.PARAMETER"),
    ("motors=1", "motors must be true or false"),
])
def test_bad_sets_name_the_key(text, named):
    with pytest.raises(ScenarioError) as err:
        load_scenario("t3776-case2", [text])
    msg = str(err.value)
    assert named in msg and f"--set {text}" in msg and "\n" not in msg, msg


def test_unknown_scenario_and_unreadable_files(tmp_path):
    with pytest.raises(ScenarioError, match="unknown scenario 'twolink-rigid-ctx'.*did you mean 'twolink-rigid-ctc'"):
        load_scenario("twolink-rigid-ctx")
    with pytest.raises(ScenarioError, match="does not exist"):
        load_scenario(tmp_path / "none.toml")
    with pytest.raises(ScenarioError, match="is not a file"):
        load_scenario(str(tmp_path) + "/")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n")
    with pytest.raises(ScenarioError, match="bad.toml: not valid TOML"):
        load_scenario(bad)
    bad.write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(bad)


def _file(tmp_path, text: str) -> Path:
    f = tmp_path / "s.toml"
    f.write_text(text)
    return f


MINIMAL = 'name = "s"\nrobot = "twolink-rigid"\ncontroller = "CTC"\nbase_step = 1e-3\nduration = 1.0\n'


@pytest.mark.parametrize("extra,named", [
    ("durtion = 2\n", "unknown field 'durtion' (did you mean 'duration'"),
    ("[parameters.control]\nKp = 1\n", "unknown instance 'control'"),
    ("[parameters.controller]\nKp = 'x'\n", "controller.Kp = 'x'"),
    ("[initial]\ntheta = [1]\ntheta_deg = [1]\n", "not both"),
    ("[disturbance]\ntorque = [1, 'a']\n", "disturbance.torque"),
    ("[bounds]\ndeflection = -1\n", "bounds.deflection must be > 0"),
    ("[[connections]]\nfrom = 'plant.theta[1]'\nto = 'ctrl.theta[1]'\n", "connections[0].to"),
    ("[[connections]]\nfrom = 'plant.theta[1]'\nto = 'controller.theta[1]'\ndelay = -1\n", "delay"),
    ("[[variants]]\nname = 'a b'\n", "variants[0].name"),
    ("[[variants]]\nname = 'a'\n[[variants]]\nname = 'a'\n", "used twice"),
    ("[[variants]]\nname = 'a'\ncontroller = 'Lyapunov'\n", "[variants a]: controller 'Lyapunov'"),
    ("[[variants]]\nname = 'a'\ncolor = 1\n", "unknown key 'color'"),
    ("motors = 1\n", "motors must be true or false"),
    ("record_interval = 0.0015\n", "record_interval = 0.0015"),
])
def test_file_errors_name_the_file_and_field(tmp_path, extra, named):
    f = _file(tmp_path, MINIMAL + extra)
    with pytest.raises(ScenarioError) as err:
        load_scenario(f)
    assert str(f) in str(err.value) and named in str(err.value), str(err.value)


@pytest.mark.parametrize("drop", ["name", "robot", "controller", "base_step", "duration"])
def test_required_fields(tmp_path, drop):
    text = "".join(line + "\n" for line in MINIMAL.splitlines() if not line.startswith(drop))
    with pytest.raises(ScenarioError, match=f"missing field '{drop}'"):
        load_scenario(_file(tmp_path, text))


def test_minimal_file_gets_the_defaults(tmp_path):
    sc = load_scenario(_file(tmp_path, MINIMAL))
    assert (sc.motors, sc.trajectory, sc.update_mode, sc.update_interval, sc.record_interval, sc.algorithm) == \
        (True, True, "B", 1e-3, 0.01, "gauss-seidel")
    assert sc.bounds.tracking_error_deg == 90.0 and sc.disturbance is None and sc.variants == []


def test_toml_round_trip():
    for name in list_scenarios():
        sc = load_scenario(name)
        again = Scenario.from_dict(tomllib.loads(sc.to_toml()))
        assert again.raw == sc.raw, name
    assert set(INSTANCES) == {"plant", "motors", "trajectory", "controller"}
    assert dumps_toml({"a": 1, "t": {"x": [1.5, 2.0]}}) == "a = 1\n\n[t]\nx = [1.5, 2.0]\n"
