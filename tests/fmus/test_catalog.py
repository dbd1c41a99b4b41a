"""The catalog FMUs (fmus/catalog.py): built once per session by ``flexarm build`` (conftest.py), then
validated, simulated alone, loaded together, coupled against the monolithic reference (design §3.4), fed
bad inputs and parameters, saved and restored, and run from a clean Python.

Single instances are driven through FMPy's FMU2Slave with loggingOn=True (tests/fmus/cosim.py), because
pythonfmu drops every message when logging is off (docs/pythonfmu-quirks.md Q4); coupled FMUs run on the
harness.engine master.
"""
from __future__ import annotations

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
from fmpy import read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from fmus.builder import read_manifest  # noqa: E402
from fmus.catalog import ROBOTS, entries, entry  # noqa: E402
from tests.fmus.cosim import (FMI_DISCARD, FMI_FATAL, STEPS, Slave, compare, monolithic,  # noqa: E402
                              reference_controller)

ENTRIES = entries()
IDS = [e.model_name for e in ENTRIES]


def slave(catalog_fmus, catalog_dirs, model: str, name: str = "inst") -> Slave:
    f = f"{model}.fmu"
    return Slave(catalog_fmus[f], catalog_dirs[f], name)


# --------------------------------------------------------------------------------------------- catalog
def test_catalog_names_and_build(catalog_build):
    fmus, seconds = catalog_build
    assert len(ENTRIES) == 39
    assert sorted(fmus) == sorted(e.file_name for e in entries(interface="all"))  # each with its ME twin
    assert len({e.module_name for e in ENTRIES}) == len(ENTRIES)
    assert {e.robot for e in ENTRIES} == set(ROBOTS)
    assert entry("t3776-case2", "Plant").file_name == "T3776Case2Plant.fmu"
    assert entry("t3776-case2", "Plant").module_name == "flexarm_t3776case2_plant"
    for e in ENTRIES:
        manifest = read_manifest(fmus[e.file_name])
        assert manifest["module_name"] == e.module_name and manifest["model_name"] == e.model_name
        assert manifest["settings"]["robot"] == e.robot
        assert {"plant", "controllers", "fmus"} <= set(manifest["packages"])
        assert {"fmi/slave.py", "runtime.py", "catalog.py"} <= set(manifest["packages"]["fmus"])
    print(f"\nbuilt {len(fmus)} FMUs in {seconds:.1f} s")


@pytest.mark.parametrize("e", ENTRIES, ids=IDS)
def test_fmpy_validate_reports_no_problems(catalog_fmus, e):
    assert validate_fmu(str(catalog_fmus[e.file_name])) == []


@pytest.mark.parametrize("e", ENTRIES, ids=IDS)
def test_simulates_alone_at_its_default_experiment(catalog_fmus, e):
    messages = []

    def logger(env, instance, status, category, message):
        if status >= 1:
            messages.append(message.decode())

    path = str(catalog_fmus[e.file_name])
    md = read_model_description(path)
    result = fmpy.simulate_fmu(path, debug_logging=True, logger=logger)
    # fmpy ends a run early after a Discard without raising (docs/pythonfmu-quirks.md Q5): check the length
    assert result["time"][-1] == pytest.approx(float(md.defaultExperiment.stopTime))
    assert not messages, messages
    for name in result.dtype.names:
        assert np.all(np.isfinite(result[name])), name


def test_model_descriptions(catalog_fmus):
    md = read_model_description(str(catalog_fmus["T3776Case2Plant.fmu"]))
    v = {x.name: x for x in md.modelVariables}
    units = {u.name for u in md.unitDefinitions}
    for x in md.modelVariables:
        assert x.description and x.unit in units, x.name
    assert [v[f"theta[{j}]"].unit for j in range(1, 7)] == ["rad"] * 6
    assert [v[f"beta[{j}]"].unit for j in range(1, 8)] == ["rad"] * 3 + ["m"] * 4  # joint, then link springs
    assert v["stiffness[1]"].unit == "N.m/rad" and v["stiffness[4]"].unit == "N/m"
    assert float(v["stiffness[1]"].start) == 452000.0 and float(v["stiffness[7]"].start) == 3.5e6
    assert float(v["payload_mass"].start) == 91.0 and float(v["theta0[1]"].start) == pytest.approx(math.radians(-10))
    assert v["torque_speed_derivative[1]"].unit == "N.m.s/rad" and v["tip_position[3]"].unit == "m"
    assert v["theta[1]"].initial == "calculated" and v["theta[1]"].causality == "output"
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps["theta[1]"] == [] and deps["tip_position[1]"] == []

    md = read_model_description(str(catalog_fmus["T3776Case2Motors.fmu"]))
    deps = {u.variable.name: sorted(d.name for d in u.dependencies) for u in md.outputs}
    assert deps["torque[3]"] == ["theta[3]", "theta_dot[3]", "voltage[3]"]
    assert deps["current[3]"] == ["theta_dot[3]", "voltage[3]"]
    assert deps["torque_speed_derivative[1]"] == []

    md = read_model_description(str(catalog_fmus["Ch66LinkAdaptive.fmu"]))
    v = {x.name: x for x in md.modelVariables}
    assert {"voltage[6]", "torque[6]", "beta_dot[3]", "theta_ref_ddot[6]", "payload_estimate[10]", "trace_R",
            "model_update_interval", "sample_interval", "output_delay", "rho", "Kp[9]"} <= set(v)
    assert v["payload_estimate[1]"].unit == "kg" and v["payload_estimate[10]"].unit == "kg.m2"
    deps = {u.variable.name: [d.name for d in u.dependencies] for u in md.outputs}
    assert deps["voltage[1]"] == []  # sampled: the command depends on the inputs of the previous step

    md = read_model_description(str(catalog_fmus["TwoLinkRigidCTC.fmu"]))
    names = {x.name for x in md.modelVariables}
    assert "beta[1]" not in names and {"Kp[2]", "assumed_payload_mass", "voltage[2]", "torque[2]"} <= names


# --------------------------------------------------------------------------------------------- together
def test_two_fmus_and_two_instances_in_one_process(catalog_fmus, catalog_dirs):
    n, h = 50, 1e-3
    alone = slave(catalog_fmus, catalog_dirs, "TwoLinkRigidPlant", "alone").init()
    alone.set("torque", [0.05, 0.02])
    for _ in range(n):
        alone.step(h)
    ref = alone.get("theta")
    alone.free()

    a = slave(catalog_fmus, catalog_dirs, "TwoLinkRigidPlant", "a").init()
    b = slave(catalog_fmus, catalog_dirs, "TwoLinkRigidPlant", "b").init(payload_mass=0.5)
    c = slave(catalog_fmus, catalog_dirs, "Ch66LinkPlant", "c").init()
    d = slave(catalog_fmus, catalog_dirs, "TwoLinkFlexiblePlant", "d").init()
    for s in (a, b):
        s.set("torque", [0.05, 0.02])
    for _ in range(n):  # interleaved, as a master does
        a.step(h), c.step(h), b.step(h), d.step(h)
    assert a.get("theta").tobytes() == ref.tobytes()  # other instances do not disturb it
    assert not np.allclose(b.get("theta"), ref)  # b has its own parameters
    assert np.all(np.isfinite(c.get("beta"))) and np.all(np.isfinite(d.get("beta")))
    modules = {m for m in sys.modules if m.startswith("flexarm_")}
    assert {"flexarm_twolinkrigid_plant", "flexarm_ch66link_plant", "flexarm_twolinkflexible_plant"} <= modules
    for s in (a, b, c, d):
        assert not s.problems(), s.text()
        s.free()


# --------------------------------------------------------------------------------- motor/arm coupling
@pytest.mark.parametrize("robot,kind,t_end", [("twolink-rigid", "CTC", 2.0), ("ch6-6link", "NonAdaptive", 0.2)])
def test_cosim_matches_monolithic_at_the_report_step(catalog_fmus, catalog_dirs, robot, kind, t_end):
    """Plant + Motors + controller (+ Trajectory) FMUs in a minimal loop at H = 1 ms (Ch. 6's step) against
    eq 3.59 integrated in one process with the same controller sampled at the same instants."""
    co, mono, err_theta, err_beta, wall = compare(robot, kind, catalog_fmus, catalog_dirs, 1e-3, t_end)
    assert co["status"] == "ok"
    motion = float(np.max(np.abs(mono["theta"] - mono["theta"][0])))
    assert motion > 1e-3  # the arm does move
    assert err_theta < 1e-10 and err_beta < 1e-10, (err_theta, err_beta)
    np.testing.assert_allclose(co["voltage"], mono["voltage"], rtol=1e-9, atol=1e-9)


def test_naive_torque_exchange_is_unstable_where_the_linear_law_is_exact(catalog_fmus, catalog_dirs):
    """T3-776 Case 2, motors short-circuited (u' = 0): the arm sinks under gravity against the back-EMF
    brake (pole near -6140 1/s). Holding the torque over a 1 ms step diverges; the linear law matches."""
    co, mono, err_theta, err_beta, _ = compare("t3776-case2", None, catalog_fmus, catalog_dirs, 1e-3, 0.1)
    assert co["status"] == "ok" and err_theta < 1e-12 and err_beta < 1e-12
    assert float(np.max(np.abs(mono["theta"] - mono["theta"][0]))) > 1e-3
    naive, _, err, _, _ = compare("t3776-case2", None, catalog_fmus, catalog_dirs, 1e-3, 0.1, linear_law=False)
    assert naive["status"].startswith("discarded") and err == math.inf


@pytest.mark.slow
@pytest.mark.parametrize("robot,kind", [("twolink-rigid", "CTC"), ("ch6-6link", "NonAdaptive"),
                                        ("t3776-case2", "Lyapunov"), ("t3776-case2", None)])
@pytest.mark.parametrize("H", STEPS)
def test_cosim_matches_monolithic_for_every_communication_step(catalog_fmus, catalog_dirs, robot, kind, H):
    """The docs/motor-arm-coupling.md table. The Ch. 5 Lyapunov loop sampled at H <= 2 ms amplifies
    round-off (u3 = -(mu / eta'eta) eta as eta -> 0): a 1e-15 change of theta0 moves the reference itself
    by up to 0.2 rad within 1 s, so there the co-simulation is held to the reference's own sensitivity."""
    co, mono, err_theta, err_beta, _ = compare(robot, kind, catalog_fmus, catalog_dirs, H, 1.0)
    assert co["status"] == "ok"
    tol = 1e-9
    if kind == "Lyapunov":
        other = monolithic(robot, reference_controller(robot, kind, catalog_fmus), H, 1.0, perturbation=1e-15)
        tol += 100.0 * float(np.max(np.abs(other["theta"] - mono["theta"])))
    assert err_theta < tol and err_beta < tol, (err_theta, err_beta, tol)


# --------------------------------------------------------------------------------------------- failures
BAD_INPUTS = [("TwoLinkRigidPlant", "torque[2]"), ("T3776Case2Plant", "torque_speed_derivative[4]"),
              ("Ch66LinkMotors", "voltage[3]"), ("TwoLinkRigidCTC", "theta_dot[1]"), ("TwoLinkFlexiblePID", "beta[2]"),
              ("TwoLinkRigidCED", "theta_ref[2]"), ("T3776Case2Lyapunov", "beta[4]"),
              ("Ch63LinkAdaptive", "theta_ref_ddot[3]"), ("Ch66LinkNonAdaptive", "beta_dot[1]"),
              ("T3776Case1CTC", "theta[6]")]


@pytest.mark.parametrize("bad", [math.nan, math.inf])
@pytest.mark.parametrize("model,var", BAD_INPUTS)
def test_nonfinite_input_discards_the_step_naming_it(catalog_fmus, catalog_dirs, model, var, bad):
    s = slave(catalog_fmus, catalog_dirs, model).init()
    s.step(1e-3)
    outputs = [v.name for v in s.md.modelVariables if v.causality == "output"]
    before = s.get_many(outputs)
    good = s.get(var)[0]
    s.set(var, bad)
    with pytest.raises(FMICallException) as err:
        s.fmu.doStep(s.t, 1e-3)
    assert err.value.status == FMI_DISCARD  # pythonfmu's error status (docs/pythonfmu-quirks.md Q1)
    assert var in s.text() and repr(bad) in s.text()
    s.set(var, good)
    assert s.get_many(outputs).tobytes() == before.tobytes()  # state untouched
    s.step(1e-3)  # the instance, and the host, carry on
    assert np.all(np.isfinite(s.get_many(outputs)))
    s.free()


BAD_PARAMETERS = [("T3776Case2Plant", "stiffness[2]", -1.0, "stiffness[2]"),
                  ("Ch66LinkPlant", "payload_inertia[4]", 50.0, "payload_inertia"),
                  ("TwoLinkFlexiblePlant", "EI", -1.0, "EI"),
                  ("TwoLinkRigidPlant", "armature[1]", -1e-3, "armature[1]"),
                  ("TwoLinkRigidPlant", "internal_step", 0.0, "internal_step"),
                  ("T3776Case1Plant", "integrator", 7.0, "integrator"),
                  ("T3776Case1Motors", "resistance[2]", -0.8, "resistance[2]"),
                  ("Ch66LinkTrajectory", "tf[2]", 0.0, "tf[2]"),
                  ("TwoLinkRigidCTC", "Kp[1]", -1.0, "Kp[1]"),
                  ("T3776Case3Lyapunov", "assumed_payload_inertia[1]", -1.0, "assumed_payload_inertia"),
                  ("Ch63LinkAdaptive", "rho", 0.0, "rho"),
                  ("TwoLinkRigidCED", "Kp_diag[2]", -5.0, "Kp_diag[2]")]


@pytest.mark.parametrize("model,var,value,named", BAD_PARAMETERS)
def test_invalid_parameter_fails_initialization_naming_it(catalog_fmus, catalog_dirs, model, var, value, named):
    s = slave(catalog_fmus, catalog_dirs, model)
    s.fmu.setupExperiment(startTime=0.0)
    s.set(var, value)
    s.fmu.enterInitializationMode()
    with pytest.raises(FMICallException) as err:
        s.fmu.exitInitializationMode()
    assert err.value.status == FMI_FATAL
    assert named in s.text(), s.text()
    s.free()
    ok = slave(catalog_fmus, catalog_dirs, model).init()  # the process is healthy
    ok.step(1e-3)
    ok.free()


# --------------------------------------------------------------------------------------------- state
def _drive(s: Slave, inputs, starts, k0: int, n: int, outputs) -> np.ndarray:
    rows = []
    for k in range(k0, k0 + n):
        for i, (name, start) in enumerate(zip(inputs, starts)):
            s.set(name, start + 1e-3 * math.sin(0.7 * k + i))
        s.step(1e-3)
        rows.append(s.get_many(outputs))
    return np.array(rows)


@pytest.mark.parametrize("e", ENTRIES, ids=IDS)
def test_state_save_restore_is_bitwise(catalog_fmus, catalog_dirs, e):
    s = slave(catalog_fmus, catalog_dirs, e.model_name)
    assert s.md.coSimulation.canGetAndSetFMUstate
    start = {}
    if e.kind in ("Adaptive", "NonAdaptive"):
        start["model_update_interval"] = 3e-3  # the parameter hold is part of the state
    if e.kind not in ("Plant", "Motors", "Trajectory") and e.robot == "twolink-rigid":
        start.update(sample_interval=2e-3, output_delay=1.0)  # sample/hold/latency bookkeeping too
    s.init(**start)
    variables = s.md.modelVariables
    inputs = [v.name for v in variables if v.causality == "input"]
    starts = [float(v.start) for v in variables if v.causality == "input"]
    outputs = [v.name for v in variables if v.causality == "output"]
    _drive(s, inputs, starts, 0, 4, outputs)
    t_saved = s.t
    state = s.fmu.getFMUstate()
    reference = _drive(s, inputs, starts, 4, 6, outputs)
    s.fmu.setFMUstate(state)
    s.t = t_saved
    again = _drive(s, inputs, starts, 4, 6, outputs)
    assert again.tobytes() == reference.tobytes()

    blob = s.fmu.serializeFMUstate(state)
    s.fmu.freeFMUstate(state)
    other = slave(catalog_fmus, catalog_dirs, e.model_name, "other").init(**start)
    _drive(other, inputs, starts, 0, 2, outputs)  # another history
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    other.fmu.freeFMUstate(restored)
    other.t = t_saved
    assert _drive(other, inputs, starts, 4, 6, outputs).tobytes() == reference.tobytes()
    assert not s.problems() and not other.problems(), s.text() + other.text()
    s.free(), other.free()


# --------------------------------------------------------------------------------- controller hold modes
def test_sample_interval_and_output_delay_reproduce_a_slower_controller(catalog_fmus, catalog_dirs):
    """PID stepped at 10 ms == the same FMU stepped at 1 ms with sample_interval = 10 ms (mode B inside the
    FMU); output_delay = 1 outputs the previous sample's command (mode C)."""
    T, h = 1e-2, 1e-3
    coarse = slave(catalog_fmus, catalog_dirs, "TwoLinkRigidPID", "coarse").init()
    fine = slave(catalog_fmus, catalog_dirs, "TwoLinkRigidPID", "fine").init(sample_interval=T)
    late = slave(catalog_fmus, catalog_dirs, "TwoLinkRigidPID", "late").init(sample_interval=T, output_delay=1.0)
    cmds = []
    for k in range(5):
        theta = [0.5 + 0.01 * k, 0.5 - 0.02 * k]
        for s in (coarse, fine, late):
            s.set("theta", theta)
        coarse.step(T, k * T)
        cmds.append(coarse.get("voltage"))
        for i in range(10):
            fine.step(h, k * T + i * h)
            late.step(h, k * T + i * h)
            assert fine.get("voltage").tobytes() == cmds[-1].tobytes()
            assert late.get("voltage").tobytes() == cmds[max(0, k - 1)].tobytes()
    for s in (coarse, fine, late):
        s.free()


def test_inductive_motor_current_and_torque_law(catalog_fmus, catalog_dirs):
    from plant.motors import MotorBank
    from plant.presets import preset

    L, h = 2e-3, 1e-3
    s = slave(catalog_fmus, catalog_dirs, "T3776Case2Motors").init(inductance=L)
    s.set("voltage", 10.0)
    s.set("theta_dot", 0.05)
    bank = MotorBank(preset("t3776-case2", inductance=L).motors)
    for _ in range(100):
        s.step(h)
    np.testing.assert_allclose(s.get("current"), (10.0 - bank.back_emf_constant * bank.gear_ratio * 0.05)
                               / bank.resistance, rtol=1e-9)
    np.testing.assert_allclose(s.get("torque_speed_derivative"), bank.torque_speed_derivative(interval=h), rtol=1e-12)
    s.free()
    r = slave(catalog_fmus, catalog_dirs, "T3776Case2Motors").init()  # L = 0: the exact linear law
    np.testing.assert_allclose(r.get("torque_speed_derivative"), -bank.D, rtol=1e-12)
    r.free()


# --------------------------------------------------------------------------------------------- isolation
CLEAN_HOST = textwrap.dedent("""
    import json, sys
    # the current Python has flexarm installed in editable mode: drop its finder, so that nothing
    # of the repo can be imported and every flexarm module must come out of the FMU
    sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in getattr(f, "__module__", "")]
    for name in ("fmus", "plant", "controllers", "harness"):
        try:
            __import__(name)
        except ImportError:
            pass
        else:
            raise SystemExit(f"{name} is importable in the clean host")
    import fmpy
    report = {}
    for path in sys.argv[1:]:
        messages = []
        result = fmpy.simulate_fmu(path, debug_logging=True,
                                   logger=lambda e, i, s, c, m: messages.append(m.decode()) if s else None)
        mods = {m: getattr(sys.modules[m], "__file__", None) for m in ("plant", "controllers", "fmus.runtime")
                if m in sys.modules}
        report[path] = {"last": [float(v) for v in result[-1]], "rows": len(result), "modules": mods,
                        "messages": messages}
    print(json.dumps(report), flush=True)
    # Leave without the interpreter's shutdown: the pythonfmu 0.7.0 wrapper's unload after it can corrupt
    # the heap (docs/pythonfmu-quirks.md Q19: rc -6 depending on the length of the folder's path, with the
    # code of every earlier stop too). This test is about where the modules come from, not that upstream bug.
    import os
    os._exit(0)
""")


def test_fmus_run_from_a_copy_in_a_clean_python(catalog_fmus, tmp_path):
    names = ["TwoLinkRigidPlant.fmu", "Ch66LinkNonAdaptive.fmu", "T3776Case2Motors.fmu", "TwoLinkFlexibleCED.fmu"]
    copies = []
    for n in names:
        shutil.copy2(catalog_fmus[n], tmp_path / n)
        copies.append(str(tmp_path / n))
    env = {k: v for k, v in os.environ.items() if not k.startswith("PYTHON")}
    proc = subprocess.run([sys.executable, "-I", "-c", CLEAN_HOST, *copies], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    for path in copies:
        r = report[path]
        assert not r["messages"], r["messages"]
        for module, origin in r["modules"].items():
            assert "resources" in Path(origin).parts, (module, origin)  # out of the FMU's resources/
            assert not Path(origin).is_relative_to(Path(__file__).resolve().parents[2]), (module, origin)
        here = fmpy.simulate_fmu(path)
        assert r["last"] == [float(v) for v in here[-1]] and r["rows"] == len(here)


# --------------------------------------------------------------------------------------------- CLI
def test_cli_lists_fmus_and_rejects_unknown_robot(capsys):
    from harness.cli import main

    assert main(["list"]) == 0
    out = capsys.readouterr().out
    assert "FMU kinds:" in out and "TwoLinkRigidCED.fmu" in out and "Ch66LinkNonAdaptive.fmu" in out
    assert main(["build", "--robot", "nope"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown robot 'nope'" in err[0]


# --------------------------------------------------------------------------------------------- cost
def test_per_step_cost_of_each_fmu(catalog_fmus, catalog_dirs):
    """Measured, printed, not asserted (design §5: speed is reported, never a timed assertion)."""
    rows = []
    for e in ENTRIES:
        s = slave(catalog_fmus, catalog_dirs, e.model_name, "cost").init()
        n = 30
        t0 = time.perf_counter()
        for _ in range(n):
            s.step(1e-3)
        rows.append((e.model_name, (time.perf_counter() - t0) / n))
        assert not s.problems(), s.text()
        s.free()
    print("\nper-step cost (doStep of 1 ms, default parameters):")
    for name, sec in rows:
        print(f"  {name:<28} {sec * 1e6:8.0f} us")
