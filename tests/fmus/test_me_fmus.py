"""The FMI 3.0 Model Exchange twins of the catalog FMUs (fmus/slaves_me/, fmus/fmi3/): each passes
``fmpy validate``, FMPy simulates each alone, each declares its co-simulation twin's parameters, the physics
inside is plant/ and controllers/ bit for bit, the on_sample events fall where the law says, the FMU state is
complete, and the FMUs load beside the FMI 2.0 ones and without pythonfmu 0.7.0 (docs/pythonfmu3-quirks.md)."""
from __future__ import annotations

import ctypes
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")

from fmus.builder_me import REQUIREMENTS  # noqa: E402
from fmus.catalog import entries, entry  # noqa: E402
from fmus.kinds import DEFAULT_BACKEND  # noqa: E402
from harness.engine.fmu import fmu_info  # noqa: E402

ME = entries(interface="me")
IDS = [e.model_name for e in ME]
ROOT = Path(__file__).resolve().parents[2]
CS_ONLY = {"sample_interval", "output_delay", "integrator", "internal_step", "regression_integrals",
           "regression_quadrature"}
"""Parameters of a co-simulation twin that mean sampling or an internal integrator (none on Model Exchange;
the Ch. 6 estimator's integrals, which the plant integrates for a sampled controller, are exact in the one ODE)."""
ME_ONLY = {"event_interval"}


def _base(name: str) -> str:
    return name.split("[")[0]


@pytest.mark.parametrize("e", ME, ids=IDS)
def test_validates_with_fmpy_and_declares_what_a_host_needs(catalog_fmus, e):
    from fmpy.validation import validate_fmu

    path = catalog_fmus[e.file_name]
    assert validate_fmu(str(path)) == []
    info = fmu_info(path)
    assert info.interface == "me" and info.fmi_version == "3.0" and info.model_name == e.model_name
    with zipfile.ZipFile(path) as z:
        assert z.read("resources/requirements.txt").decode() == REQUIREMENTS
        manifest = json.loads(z.read("resources/flexarm_fmu.json"))
        assert not any(n.startswith("resources/fmus/") for n in z.namelist())  # fmus_me only (M13)
    assert manifest["wrapper"].startswith("pythonfmu3 ") and manifest["module_name"] == e.module_name


@pytest.mark.parametrize("e", ME, ids=IDS)
def test_declares_the_parameters_of_its_co_simulation_twin(catalog_fmus, e):
    me = fmu_info(catalog_fmus[e.file_name])
    cs = fmu_info(catalog_fmus[entry(e.robot, e.kind).file_name])
    p_me = {n: v for n, v in me.variables.items() if v.causality == "parameter"}
    p_cs = {n: v for n, v in cs.variables.items() if v.causality == "parameter" and _base(n) not in CS_ONLY}
    assert {_base(n) for n in p_me} - {_base(n) for n in p_cs} <= ME_ONLY
    for name, v in p_cs.items():
        w = p_me[name]
        assert (w.unit, float(w.start), w.minimum) == (v.unit, float(v.start), v.minimum), name
        if not name.startswith("inductance"):  # the ME motors take the reduced model (L = 0) only
            assert w.maximum == v.maximum, name
    for name in ("theta", "theta_dot", "theta_ref", "torque", "voltage"):  # inputs and outputs by the same names
        for n, v in cs.variables.items():
            if _base(n) == name and v.causality in ("input", "output"):
                assert me.variables[n].causality == v.causality and me.variables[n].unit == v.unit, n


def _simulate(path: Path, **kw):
    result = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", **kw)
    names = [n for n in result.dtype.names if n != "time"]
    return result, np.column_stack([result[n] for n in names])


@pytest.mark.parametrize("e", ME, ids=IDS)
def test_fmpy_simulates_each_alone(catalog_fmus, e):
    result, data = _simulate(catalog_fmus[e.file_name])
    assert len(result) > 10 and np.all(np.isfinite(data))


class Instance:
    """One ME FMU instance through FMPy's FMU3Model, with ctypes buffers for the state calls."""

    def __init__(self, catalog_dirs, e, name: str = "t"):
        from fmpy.fmi3 import FMU3Model

        folder = str(catalog_dirs[e.file_name])
        md = fmpy.read_model_description(folder)
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.n = md.numberOfContinuousStates
        self.messages: list[str] = []
        self.fmu = FMU3Model(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.modelExchange.modelIdentifier,
                             instanceName=name)
        self.fmu.instantiate(logMessage=lambda env, status, category, msg: self.messages.append(msg.decode()))

    def start(self, values=None):
        if values:
            self.set(values)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        return self

    def set(self, values: dict):
        self.fmu.setFloat64([self.vr[k] for k in values], [float(v) for v in values.values()])

    def get(self, names):
        return np.array(self.fmu.getFloat64([self.vr[n] for n in names]))

    def states(self, x=None):
        arr = (ctypes.c_double * self.n)(*(x if x is not None else [0.0] * self.n))
        if x is not None:
            self.fmu.setContinuousStates(arr, self.n)
            return None
        self.fmu.getContinuousStates(arr, self.n)
        return np.array(arr)

    def derivatives(self):
        arr = (ctypes.c_double * self.n)()
        self.fmu.getContinuousStateDerivatives(arr, self.n)
        return np.array(arr)

    def free(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def _names(base, n):
    return [f"{base}[{k + 1}]" for k in range(n)]


def test_plant_derivatives_are_plant_dynamics_bit_for_bit(catalog_dirs):
    """The ME plant's state derivatives at random states and torques are Dynamics.state_derivative's (the
    same doubles), with the parameters the FMU starts from (fmus/kinds.py)."""
    from plant.dynamics import Dynamics
    from plant.parameters import default_stiffness, payload_defaults, plant_description, robot_info

    info = robot_info("ch6-3link")
    mass, com, six = payload_defaults(info)
    dyn = Dynamics(plant_description(info, gravity=9.81, payload_mass=mass, payload_com=com, payload_inertia=six,
                                     stiffness=default_stiffness(info),
                                     armature=[m.reflected_inertia for m in info.desc.motors]),
                   backend=DEFAULT_BACKEND)  # the FMU's default kernel
    inst = Instance(catalog_dirs, entry("ch6-3link", "Plant", "me")).start()
    inst.fmu.enterContinuousTimeMode()
    rng = np.random.default_rng(3)
    for _ in range(20):
        x, tau = rng.normal(0.0, 0.3, inst.n), rng.normal(0.0, 50.0, info.n_theta)
        inst.states(x)
        inst.set(dict(zip(_names("torque", info.n_theta), tau)))
        np.testing.assert_array_equal(inst.derivatives(), dyn.state_derivative(x, tau=tau))
    np.testing.assert_array_equal(inst.get(_names("theta", info.n_theta)), x[:info.n_theta])  # states as outputs
    inst.free()


def test_controller_is_the_law_evaluated_at_its_inputs(catalog_dirs):
    """torque = CTCController.output(t, z, m, r).u and z' = theta_r - theta, at random inputs and states."""
    from controllers.base import Measurement, Reference
    from controllers.constructors import controller_from_parameters
    from harness.reference.monolithic import parameter_values

    e = entry("twolink-rigid", "CTC", "me")
    inst = Instance(catalog_dirs, e).start({"KI[1]": 50.0, "KI[2]": 20.0})
    inst.fmu.enterContinuousTimeMode()
    md = fmpy.read_model_description(str(catalog_dirs[e.file_name]))
    starts = {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}
    starts.update({"KI[1]": 50.0, "KI[2]": 20.0})

    class _Info:  # parameter_values reads .variables[name].start/.causality
        variables = {n: type("V", (), {"start": v, "causality": "parameter"}) for n, v in starts.items()}

    ctrl = controller_from_parameters("CTC", "twolink-rigid", parameter_values(_Info))
    rng = np.random.default_rng(5)
    for _ in range(10):
        t, z = float(rng.uniform(0, 5)), rng.normal(0, 0.1, 2)
        th, thd, r0, r1, r2 = (rng.normal(0, 0.5, 2) for _ in range(5))
        inst.fmu.setTime(t)
        inst.states(z)
        inst.set({**dict(zip(_names("theta", 2), th)), **dict(zip(_names("theta_dot", 2), thd)),
                  **dict(zip(_names("theta_ref", 2), r0)), **dict(zip(_names("theta_ref_dot", 2), r1)),
                  **dict(zip(_names("theta_ref_ddot", 2), r2))})
        m, r = Measurement(th, thd, np.zeros(0), np.zeros(0)), Reference(r0, r1, r2)
        np.testing.assert_array_equal(inst.get(_names("torque", 2)), ctrl.output(t, z, m, r).u)
        np.testing.assert_array_equal(inst.derivatives(), ctrl.derivative(t, z, m, r))
    inst.free()


def test_on_sample_events_fall_on_the_laws_update_instants(catalog_fmus):
    """The adaptive controller with a 10 ms parameter hold asks for time events at t0 + k * 10 ms (FMPy's own
    ME loop stops there), and with no hold (the §6.4.6 baseline) for the first event only."""
    path = catalog_fmus[entry("ch6-3link", "Adaptive", "me").file_name]
    held, _ = _simulate(path, stop_time=0.05, start_values={"model_update_interval": 0.01}, output_interval=0.05)
    # FMPy's ME loop records a row before and after every event it handles
    events_held = [t for t, n in zip(*np.unique(held["time"], return_counts=True)) if n > 1]
    # t0 + 5 * 10 ms is the stop time itself: an update instant too, which FMPy handles there or not
    expected = [0.01, 0.02, 0.03, 0.04] + ([0.05] if len(events_held) == 5 else [])
    assert np.allclose(events_held, expected, atol=1e-12), events_held
    free, _ = _simulate(path, stop_time=0.05, output_interval=0.05)
    assert len(np.unique(free["time"])) == len(free["time"])  # no event after t0


def test_fmu_state_round_trip_is_bitwise(catalog_dirs):
    """getFMUState / setFMUState and serialize / deserialize give back every state bit for bit, also the
    adaptive controller's parameter hold (an attribute, not an FMI variable: docs/pythonfmu3-quirks.md M10)."""
    e = entry("ch6-3link", "Adaptive", "me")
    inst = Instance(catalog_dirs, e).start({"model_update_interval": 0.01})
    fmu = inst.fmu
    fmu.updateDiscreteStates()  # the first sample at t0
    fmu.enterContinuousTimeMode()
    x0 = inst.states()
    rng = np.random.default_rng(7)
    theta = _names("theta", 3)
    inst.set(dict(zip(theta, rng.normal(0, 0.2, 3))))
    fmu.setTime(0.01)
    fmu.enterEventMode()
    fmu.updateDiscreteStates()  # the hold refreshed at 10 ms
    fmu.enterContinuousTimeMode()
    saved = fmu.getFMUState()
    blob = fmu.serializeFMUState(saved)
    before = (inst.derivatives(), inst.get(_names("voltage", 3) + ["trace_R"]))
    inst.states(x0 + 0.01)
    inst.set(dict(zip(theta, rng.normal(0, 0.2, 3))))
    fmu.setFMUState(saved)
    np.testing.assert_array_equal(inst.derivatives(), before[0])
    np.testing.assert_array_equal(inst.get(_names("voltage", 3) + ["trace_R"]), before[1])
    fmu.setFMUState(fmu.deserializeFMUState(blob))
    np.testing.assert_array_equal(inst.derivatives(), before[0])
    inst.free()


_COEXIST = """
import sys, numpy as np, fmpy
paths = sys.argv[1:]
out = [fmpy.simulate_fmu(p, fmi_type=("ModelExchange" if p.endswith("ME.fmu") else "CoSimulation"),
                         stop_time=0.05) for p in paths]
for p, r in zip(paths, out):
    print(p, float(np.sum([r[n][-1] for n in r.dtype.names[1:]])))
"""


def test_co_simulation_and_model_exchange_fmus_share_a_process_in_any_order(catalog_fmus, tmp_path):
    """An FMI 2.0 FMU (pythonfmu, package ``fmus``) and an FMI 3.0 one (pythonfmu3, ``fmus_me``) in one
    process, each order, give what each gives alone (docs/pythonfmu3-quirks.md M13)."""
    cs = str(catalog_fmus[entry("twolink-rigid", "CTC").file_name])
    me = str(catalog_fmus[entry("twolink-rigid", "CTC", "me").file_name])

    def run(*paths):
        proc = subprocess.run([sys.executable, "-c", _COEXIST, *paths], capture_output=True, text=True, timeout=300,
                              cwd=tmp_path)
        assert proc.returncode == 0, proc.stderr[-2000:]
        return dict(line.rsplit(" ", 1) for line in proc.stdout.strip().splitlines())

    alone = {**run(cs), **run(me)}
    assert run(cs, me) == alone
    assert run(me, cs) == alone


def test_an_me_fmu_needs_no_pythonfmu_and_no_flexarm(catalog_fmus, tmp_path):
    """What an ME FMU carries is enough: it simulates in a process where pythonfmu (0.7.0) and flexarm's fmus
    package cannot be imported (numpy, scipy and FMPy: its requirements.txt)."""
    me = str(catalog_fmus[entry("t3776-case1", "Lyapunov", "me").file_name])
    code = ("import sys; sys.modules['pythonfmu'] = None; sys.modules['fmus'] = None; "
            "import fmpy, numpy as np; r = fmpy.simulate_fmu(sys.argv[1], fmi_type='ModelExchange', stop_time=0.01); "
            "print(bool(np.isfinite(r['voltage[1]']).all()))")
    proc = subprocess.run([sys.executable, "-c", code, me], capture_output=True, text=True, timeout=300,
                          cwd=tmp_path, env={"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)})
    assert proc.returncode == 0 and proc.stdout.strip() == "True", proc.stderr[-2000:]
