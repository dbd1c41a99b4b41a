"""Interoperability (issue 7): the same systems under libcosim, Ecos and as one container FMU.

- the seed systems ``twolink-rigid-ctc`` and ``ch6-6link-100hz-zero`` in update mode B give the same joint
  trajectories under the fmpy master (Jacobi), libcosim, Ecos and, built into a container FMU, under
  ``fmpy simulate``: max |theta difference| <= 1e-9 rad at equal steps (short runs here, full length with
  ``-m slow``);
- what a tool cannot express is refused with UnsupportedByMaster (Gauss-Seidel, connection delays,
  multi-rate without the FMU's own hold where decimation is refused), mode C runs through the controller's
  output_delay;
- our exported .ssp is read by libcosim's and Ecos's own SSP loaders (names, parameter values);
- libcosim gets time in integer nanoseconds: a 0.01 s base step is 10_000_000 ns, not 0;
- libcosim's decimation factors and Ecos's step-size hints do what harness/interop/thirdparty.py says (a probe FMU
  that reports its doStep arguments).

The tools come from PyPI (libcosimpy, ecospy: needs Debian's libtbb12, fmu-manipulation-toolbox; .ci/run
installs them). A test is skipped only when its tool cannot be loaded on this machine, and says why.

The comparisons with the fmpy master need FMUs that compute their InitialUnknowns in initialization mode:
libcosim and Ecos read the outputs of FMUs still in initialization mode to initialize the others (the
controller's first command, the motors' first torque). fmus/fmi/ does (a trial initialization on the
first read); the comparisons assert it first, so a regression names the cause.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from harness.engine.system import System
from tests.harness.test_scenarios import scenario_fmus  # noqa: F401  (shared session fixture)

TOL = 1e-9  # rad
SHORT = 0.5  # s, default runs


def _need(tool: str) -> None:
    from harness.interop.thirdparty import available

    why = available(tool)
    if why is not None:
        pytest.skip(f"{tool} cannot be loaded on this machine: {why}")


# ------------------------------------------------------------------------------------------- systems
_BUILD_DIR: list[Path] = []  # the session's catalog FMUs (built in a child process, see test_scenarios)


@pytest.fixture(scope="module", autouse=True)
def _fmu_dir(scenario_fmus):
    _BUILD_DIR[:] = [scenario_fmus]
    yield


def _prepared(name: str, sets: list[str]):
    from harness.runs.assembly import build_system
    from harness.runs.scenarios import load_scenario

    return build_system(load_scenario(name, ["interface=cs"] + list(sets)), _BUILD_DIR[0])  # the co-simulation path


@pytest.fixture(scope="module")
def twolink():
    return _prepared("twolink-rigid-ctc", [f"duration={SHORT}", "algorithm=jacobi"])


@pytest.fixture(scope="module")
def ch6_b():
    return _prepared("ch6-6link-100hz-zero", [f"duration={SHORT}", "algorithm=jacobi", "update_mode=B"])


def _theta(prep) -> list[str]:
    return [f"plant.theta[{j + 1}]" for j in range(prep.n_theta)]


def _fmpy(prep, stop=None):
    from harness.engine import simulate

    sc = prep.scenario
    r = simulate(prep.system, stop or sc.duration, record=prep.record, record_interval=sc.record_interval)
    assert r.status == "ok", r.message
    return r


@pytest.fixture(scope="module")
def twolink_fmpy(twolink):
    return _fmpy(twolink)


@pytest.fixture(scope="module")
def ch6_b_fmpy(ch6_b):
    return _fmpy(ch6_b)


def _max_theta_diff(a, b, names) -> float:
    assert np.array_equal(a.times, b.times), "rows at different times"
    return float(max(np.max(np.abs(a[n] - b[n])) for n in names))


def _initial_unknowns(prep) -> str | None:
    """None if the plant FMU returns its initial state from theta0 in initialization mode, else why not."""
    from fmpy.fmi2 import FMU2Slave

    from harness.engine.fmu import extract_fmu

    info = prep.system.instances["plant"].info
    fmu = FMU2Slave(guid=info.guid, unzipDirectory=str(extract_fmu(info)), modelIdentifier=info.model_identifier,
                    instanceName="interop_probe_plant")
    fmu.instantiate(loggingOn=True)
    try:
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        vr = {n: info.variables[n].value_reference for n in ("theta0[1]", "theta[1]")}
        fmu.setReal([vr["theta0[1]"]], [0.123])
        got = fmu.getReal([vr["theta[1]"]])[0]
        fmu.exitInitializationMode()
        fmu.terminate()
    finally:
        fmu.freeInstance()
    if got != 0.123:
        return (f"{info.model_name} returns theta[1] = {got!r} in initialization mode for theta0[1] = 0.123 "
                "(InitialUnknowns not computed before exitInitializationMode, fmus/fmi/); libcosim and Ecos "
                "initialize the controller and motors from such values")
    return None


@pytest.fixture(scope="module")
def init_ok(twolink):
    return _initial_unknowns(twolink)


def _require_initial_unknowns(init_ok):
    # The FMUs compute their InitialUnknowns in initialization mode (fmus/fmi/); a regression fails here.
    assert init_ok is None, init_ok


# ------------------------------------------------------------------------------------------- time
def test_nanoseconds_are_exact_integers():
    from harness.interop.thirdparty import UnsupportedByMaster, nanoseconds

    assert nanoseconds(0.01) == 10_000_000
    assert nanoseconds(1e-3) == 1_000_000
    assert nanoseconds(2.5e-4) == 250_000
    assert nanoseconds(0.3) == 300_000_000
    assert isinstance(nanoseconds(0.01), int)
    for bad in (0.0, -1e-3, 1.5e-9, 1e-10, float("nan")):
        with pytest.raises(UnsupportedByMaster, match="nanoseconds"):
            nanoseconds(bad)


# ------------------------------------------------------------------------------------------- probe FMU
PROBE = textwrap.dedent('''
    from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Real


    class Probe(Fmi2Slave):
        description = "reports its doStep arguments (flexarm interop test FMU)"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.last_t = 0.0
            self.last_h = 0.0
            self.steps = 0.0
            self.y = 0.0
            self.u = 0.0
            for name in ("last_t", "last_h", "steps", "y"):
                self.register_variable(Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
            self.register_variable(Real("u", causality=Fmi2Causality.input))

        def do_step(self, current_time, step_size):
            self.last_t, self.last_h = current_time, step_size
            self.steps += 1.0
            self.y = self.u + 1.0
            return True
''')


@pytest.fixture(scope="module")
def probe_fmu(tmp_path_factory) -> Path:
    from fmus.builder import build_fmu

    d = tmp_path_factory.mktemp("interop_probe")
    (d / "probe.py").write_text(PROBE)
    return build_fmu(d / "probe.py", d, module_name="flexarm_interop_test_probe")


def _probe_system(probe_fmu, base_step=1e-3, m_a=1, algorithm="jacobi") -> System:
    s = System("probe", base_step=base_step, algorithm=algorithm)
    s.add("a", probe_fmu, step_multiplier=m_a)
    s.add("b", probe_fmu)
    s.connect("a.y", "b.u")
    s.connect("b.y", "a.u")
    return s


def test_libcosim_gets_a_10ms_step_as_10_000_000_ns(probe_fmu):
    _need("libcosim")
    from harness.interop.thirdparty import simulate_with

    r = simulate_with(_probe_system(probe_fmu, base_step=0.01), "libcosim", 0.05,
                      record=["a.steps", "a.last_h", "a.last_t"])
    assert r.status == "ok", r.message
    assert r.steps == 5 and r.t_end == pytest.approx(0.05)
    np.testing.assert_allclose(r.series["a.steps"], [0, 1, 2, 3, 4, 5])
    np.testing.assert_allclose(r.series["a.last_h"][1:], 0.01, rtol=1e-12)  # libcosim: t(k+1) - t(k) in double
    np.testing.assert_allclose(r.series["a.last_t"][1:], [0.0, 0.01, 0.02, 0.03, 0.04], atol=1e-15)
    np.testing.assert_allclose(r.series.times, [0.0, 0.01, 0.02, 0.03, 0.04, 0.05], rtol=0, atol=0)


@pytest.mark.parametrize("master", ["libcosim", "ecos"])
def test_decimation_by_the_tools_own_mechanism(probe_fmu, master):
    """a every 10 base steps (libcosim decimation factor from osp:StepSizeHint, Ecos step-size hint): it steps
    with h = 10 ms; b sees a's output from step 1 under Ecos and fmpy, from step 10 under libcosim."""
    _need(master)
    from harness.engine import simulate
    from harness.interop.thirdparty import simulate_with

    s = _probe_system(probe_fmu, m_a=10)
    rec = ["a.steps", "a.last_h", "b.y", "b.steps"]
    r = simulate_with(s, master, 0.02, record=rec)
    assert r.status == "ok", r.message
    assert any("decimation factor 10" in w for w in r.warnings)  # auto: the probe cannot hold itself
    assert r.series["a.steps"][-1] == 2 and r.series["b.steps"][-1] == 20
    assert r.series["a.last_h"][-1] == pytest.approx(0.01, rel=1e-12)
    ref = simulate(s, 0.02, record=rec)
    # b.y = a.y + 1 with a.y = 1 after a's first step: fmpy (Jacobi) and Ecos pass it on after step 1 -> b.y
    # reaches 2 at row 2; libcosim only when a's 10 ms step is over -> row 11
    first = {"fmpy": int(np.argmax(ref.series["b.y"] >= 2)), master: int(np.argmax(r.series["b.y"] >= 2))}
    assert first["fmpy"] == 2
    assert first[master] == (11 if master == "libcosim" else 2)


def test_fmu_hold_needs_the_fmus_own_parameter(probe_fmu):
    from harness.interop.thirdparty import UnsupportedByMaster, plan

    with pytest.raises(UnsupportedByMaster, match="sample_interval"):
        plan(_probe_system(probe_fmu, m_a=10), "libcosim", multirate="fmu-hold")
    with pytest.raises(UnsupportedByMaster, match="container steps every embedded FMU"):
        plan(_probe_system(probe_fmu, m_a=10), "container")


# ------------------------------------------------------------------------------------------- refusals
@pytest.mark.parametrize("master", ["libcosim", "ecos"])
def test_gauss_seidel_is_refused_with_a_clear_error(twolink, master):
    from harness.interop.thirdparty import UnsupportedByMaster, plan

    s = twolink.system.copy()
    s.algorithm = "gauss-seidel"
    with pytest.raises(UnsupportedByMaster) as exc:
        plan(s, master)
    text = str(exc.value)
    assert "Gauss-Seidel" in text and "Jacobi" in text and "algorithm=jacobi" in text
    assert plan(s, master, algorithm="jacobi").system.algorithm == "jacobi"


@pytest.mark.parametrize("master", ["libcosim", "ecos", "container"])
def test_connection_delay_is_refused(probe_fmu, master):
    from harness.interop.thirdparty import UnsupportedByMaster, plan

    s = _probe_system(probe_fmu)
    s.set_delay(s.connections[0], 2)
    with pytest.raises(UnsupportedByMaster, match=r"latency: connection a\.y -> b\.u is delayed by 2"):
        plan(s, master)


def test_mode_c_is_the_controllers_output_delay(twolink):
    from harness.runs.update_modes import apply_update_mode
    from harness.interop.thirdparty import plan

    s = twolink.system.copy()
    apply_update_mode(s, "controller", "C", 0.01)
    p = plan(s, "libcosim")
    c = p.system.instances["controller"]
    assert c.parameters["output_delay"] == 1.0 and c.parameters["sample_interval"] == pytest.approx(0.01)
    assert c.step_multiplier == 1 and not any(x.delay for x in p.system.connections)
    assert not p.decimated


# ------------------------------------------------------------------------------------------- SSP loaders
@pytest.fixture(scope="module")
def twolink_ssp(twolink, tmp_path_factory) -> Path:
    from harness.interop.ssp import export_ssp

    return export_ssp(twolink.system, tmp_path_factory.mktemp("interop_ssp") / "system.ssp")


def test_libcosim_ssp_parser_loads_our_ssp(twolink, twolink_ssp):
    _need("libcosim")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(twolink_ssp), step_size=1_000_000)
    infos = {si.name.decode(): si.index for si in ex.slave_infos()}
    assert set(infos) == set(twolink.system.instances)
    for name, inst in twolink.system.instances.items():
        names = {v.name.decode() for v in ex.slave_variables(infos[name])}
        assert names == set(inst.info.variables)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    assert ex.step(1)
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(infos["controller"])}
    kp = obs.last_real_values(infos["controller"], [refs["Kp[1]"], refs["Kp[2]"]])
    assert kp == pytest.approx([289.0, 121.0])  # the scenario's parameter set, applied by libcosim
    assert ex.status().current_time == 1_000_000
    del ex


def test_ecos_ssp_loader_loads_our_ssp(twolink, twolink_ssp):
    _need("ecos")
    from ecospy import EcosSimulation

    from harness.interop.ssp import PARAMETER_SET_NAME

    sim = EcosSimulation(step_size=1e-3, ssp_path=str(twolink_ssp))
    try:
        assert sim.init(0.0, PARAMETER_SET_NAME)
        assert [sim.get_real(f"controller::Kp[{j}]") for j in (1, 2)] == pytest.approx([289.0, 121.0])
        th0 = twolink.system.instances["plant"].info.variables["theta0[1]"].start
        assert sim.get_real("plant::theta[1]") == pytest.approx(float(th0))
        sim.step(1)
        assert sim.get_time() == pytest.approx(1e-3)
    finally:
        sim.terminate()
        sim.free()


def test_simulate_with_takes_an_ssp_file(twolink_ssp, twolink):
    _need("libcosim")
    from harness.interop.thirdparty import simulate_with

    r = simulate_with(twolink_ssp, "libcosim", 0.01, record=_theta(twolink))
    assert r.status == "ok" and r.steps == 10 and len(r.series) == 11


# ------------------------------------------------------------------------------------------- equal results
def test_twolink_libcosim_and_ecos_agree(twolink):
    _need("libcosim")
    _need("ecos")
    from harness.interop.thirdparty import simulate_with

    sc = twolink.scenario
    a = simulate_with(twolink.system, "libcosim", sc.duration, record=twolink.record, record_interval=sc.record_interval)
    b = simulate_with(twolink.system, "ecos", sc.duration, record=twolink.record, record_interval=sc.record_interval)
    assert a.status == b.status == "ok", (a.message, b.message)
    assert _max_theta_diff(a.series, b.series, _theta(twolink)) <= TOL


@pytest.mark.parametrize("master", ["libcosim", "ecos"])
def test_twolink_rigid_ctc_matches_fmpy(master, twolink, twolink_fmpy, init_ok):
    _need(master)
    from harness.interop.thirdparty import simulate_with

    sc = twolink.scenario
    r = simulate_with(twolink.system, master, sc.duration, record=twolink.record, record_interval=sc.record_interval)
    assert r.status == "ok", r.message
    assert r.series.names == twolink_fmpy.series.names and r.series.units == twolink_fmpy.series.units
    _require_initial_unknowns(init_ok)
    assert _max_theta_diff(r.series, twolink_fmpy.series, _theta(twolink)) <= TOL


@pytest.mark.parametrize("master", ["libcosim", "ecos"])
def test_ch6_100hz_mode_b_matches_fmpy(master, ch6_b, ch6_b_fmpy, init_ok):
    _need(master)
    from harness.interop.thirdparty import simulate_with

    assert ch6_b.system.instances["controller"].step_multiplier == 10  # mode B: the controller at 100 Hz
    sc = ch6_b.scenario
    r = simulate_with(ch6_b.system, master, sc.duration, record=ch6_b.record, record_interval=sc.record_interval)
    assert r.status == "ok", r.message
    assert any("sample_interval = 0.01" in w for w in r.warnings)
    _require_initial_unknowns(init_ok)
    assert _max_theta_diff(r.series, ch6_b_fmpy.series, _theta(ch6_b)) <= TOL


def test_ch6_100hz_decimation_in_ecos_matches_fmpy(ch6_b, ch6_b_fmpy, init_ok):
    _need("ecos")
    from harness.interop.thirdparty import simulate_with

    sc = ch6_b.scenario
    r = simulate_with(ch6_b.system, "ecos", sc.duration, record=_theta(ch6_b), record_interval=sc.record_interval,
                      multirate="decimation")
    assert r.status == "ok", r.message
    _require_initial_unknowns(init_ok)
    assert _max_theta_diff(r.series, ch6_b_fmpy.series, _theta(ch6_b)) <= TOL


def test_mode_c_matches_fmpy(twolink, init_ok):
    _need("libcosim")
    from harness.runs.update_modes import apply_update_mode
    from harness.engine import simulate
    from harness.interop.thirdparty import simulate_with

    s = twolink.system.copy()
    apply_update_mode(s, "controller", "C", 0.005)
    th = _theta(twolink)
    ref = simulate(s, 0.2, record=th, record_interval=0.01)
    r = simulate_with(s, "libcosim", 0.2, record=th, record_interval=0.01)
    assert ref.status == r.status == "ok", (ref.message, r.message)
    assert any("output_delay = 1" in w for w in r.warnings)
    _require_initial_unknowns(init_ok)
    assert _max_theta_diff(r.series, ref.series, th) <= TOL


def test_results_files_from_a_libcosim_run(twolink, tmp_path):
    """results.csv and summary.json written by harness/runs/summary.py from a third-party RunResult."""
    _need("libcosim")
    from harness.runs import summary as results
    from harness.runs.monitor import classify
    from harness.interop.thirdparty import simulate_with

    sc = twolink.scenario
    r = simulate_with(twolink.system, "libcosim", 0.1, record=twolink.record, record_interval=sc.record_interval)
    status, message = classify(r)
    summary = results.summarize(twolink, r.series, r, status, message)
    r.series.to_csv(tmp_path / "results.csv")
    results.write_summary(summary, tmp_path / "summary.json")
    back = results.read_summary(tmp_path / "summary.json")
    assert back["status"] == "ok" and back["steps"] == 100 and len(back["rms_tracking_error_deg"]) == 2
    assert (tmp_path / "results.csv").read_text().splitlines()[0].startswith("time [s],plant.theta[1] [rad]")


def test_libcosim_reports_an_fmu_failure_with_the_data_until_then(tmp_path):
    _need("libcosim")
    from fmus.builder import build_fmu
    from harness.interop.thirdparty import simulate_with

    faulty = build_fmu(Path(__file__).parent / "fmu_sources" / "faulty.py", tmp_path,
                       module_name="flexarm_interop_test_faulty")
    s = System("f", base_step=0.01, algorithm="jacobi")
    s.add("a", faulty, parameters={"t_fail": 0.05})
    r = simulate_with(s, "libcosim", 0.1)
    assert r.status == "error" and r.steps == 5 and "step" in r.message
    assert len(r.series) == 6 and r.series.times[-1] == pytest.approx(0.05)


# ------------------------------------------------------------------------------------------- container
def _run_container(fmu: Path, stop: float, interval: float, out: Path):
    from harness.engine.timeseries import TimeSeries

    # `fmpy simulate`, FMPy's own command line, with this interpreter (the console script may be elsewhere)
    proc = subprocess.run([sys.executable, "-m", "fmpy.cli", "simulate", str(fmu), "--stop-time", str(stop),
                           "--output-interval", str(interval), "--output-file", str(out)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return TimeSeries.from_csv(out)


def _fmpy_cli_available() -> bool:
    try:
        import fmpy.cli  # noqa: F401
    except ImportError:  # pragma: no cover
        return False
    return True


@pytest.mark.parametrize("case", ["twolink-jacobi", "twolink-gauss-seidel", "ch6-100hz-b"])
def test_container_fmu_under_fmpy_simulate_matches_fmpy(case, twolink, twolink_fmpy, ch6_b, ch6_b_fmpy, tmp_path):
    _need("container")
    assert _fmpy_cli_available()
    from harness.interop.container import build_container
    from harness.engine import simulate

    prep, ref = (ch6_b, ch6_b_fmpy) if case.startswith("ch6") else (twolink, twolink_fmpy)
    s = prep.system
    if case.endswith("gauss-seidel"):
        s = s.copy()
        s.algorithm = "gauss-seidel"
        ref = simulate(s, prep.scenario.duration, record=prep.record, record_interval=prep.scenario.record_interval)
    fmu = build_container(s, tmp_path / f"{case}.fmu")
    got = _run_container(fmu, prep.scenario.duration, prep.scenario.record_interval, tmp_path / "out.csv")
    assert set(prep.record) <= set(got.names)
    assert _max_theta_diff(got, ref.series, _theta(prep)) <= TOL


def test_container_exposes_unconnected_inputs_and_passes_fmpy_validate(twolink, tmp_path):
    _need("container")
    from fmpy import read_model_description

    from harness.interop.container import build_container

    fmu = build_container(twolink.system, tmp_path / "twolink.fmu", record=_theta(twolink))
    md = read_model_description(str(fmu))
    by_name = {v.name: v for v in md.modelVariables}
    assert by_name["plant.theta[1]"].causality == "output"
    assert by_name["plant.disturbance[1]"].causality == "input"
    assert md.defaultExperiment.stepSize == "0.001" or float(md.defaultExperiment.stepSize) == pytest.approx(1e-3)
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(fmu)) == []


# ------------------------------------------------------------------------------------------- step-size noise
def _libcosim_steps(t0_ns: int, step_ns: int, n: int) -> list[tuple[float, float]]:
    """(t, h) of n doSteps as libcosim hands them: integer nanoseconds, each time converted to double seconds,
    h = t(k+1) - t(k) (known limit 3 of docs/interop.md)."""
    return [((t0_ns + k * step_ns) / 1e9, (t0_ns + (k + 1) * step_ns) / 1e9 - (t0_ns + k * step_ns) / 1e9)
            for k in range(n)]


def _plant_run(info, steps, torque: float) -> np.ndarray:
    from fmpy.fmi2 import FMU2Slave

    from harness.engine.fmu import extract_fmu

    fmu = FMU2Slave(guid=info.guid, unzipDirectory=str(extract_fmu(info)), modelIdentifier=info.model_identifier,
                    instanceName="noise_probe_plant")
    fmu.instantiate(loggingOn=False)
    try:
        v = info.variables
        fmu.setupExperiment(startTime=steps[0][0])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        n = sum(1 for name in v if name.startswith("theta0["))
        fmu.setReal([v[f"torque[{j + 1}]"].value_reference for j in range(n)], [torque] * n)
        out = [v[f"theta[{j + 1}]"].value_reference for j in range(n)]
        rows = []
        for t, h in steps:
            fmu.doStep(currentCommunicationPoint=t, communicationStepSize=h)  # raises on a failure
            rows.append(fmu.getReal(out))
        fmu.terminate()
    finally:
        fmu.freeInstance()
    return np.asarray(rows)


def test_ch6_plant_fmu_at_libcosims_noisy_steps_matches_exact_steps(ch6_b):
    """The CI form of the 10 s comparison below: the six-link plant FMU (internal step 0.5 ms) stepped from
    t = 8 s with libcosim's (t, h), among them h = 0.0010000000000012221, and with h = 1e-3 exactly. The
    substep count is the same (plant.integrators.substep_count), so the angles agree to round-off; the old
    ceil rule took 3 substeps on those steps (3e-9 rad at 8.01 s in the issue's run)."""
    info = ch6_b.system.instances["plant"].info
    noisy = _libcosim_steps(8_000_000_000, 1_000_000, 100)
    assert any(h == 0.0010000000000012221 for _, h in noisy)
    exact = [(8.0 + k * 1e-3, 1e-3) for k in range(100)]
    a, b = _plant_run(info, noisy, 50.0), _plant_run(info, exact, 50.0)
    assert np.max(np.abs(a - b)) <= 1e-12


# ------------------------------------------------------------------------------------------- full length
@pytest.mark.slow
# ch6-6link-100hz-zero in mode B at 100 Hz diverges under Jacobi at t = 3.334 s under every master, flexarm's
# own included (the plant's RK4 state becomes non-finite): a comparison of diverging runs proves little, so
# the ch6 run is compared over its full 10 s in its own mode A (parameter hold), which is stable; it is the
# comparison that exposes a plant whose substep count follows libcosim's float noise in h (from t = 8 s)
@pytest.mark.parametrize("name,sets", [("twolink-rigid-ctc", []), ("ch6-6link-100hz-zero", ["update_mode=A"])])
def test_full_length_runs_match(name, sets, tmp_path):
    for tool in ("libcosim", "ecos", "container"):
        _need(tool)
    from harness.interop.container import build_container
    from harness.interop.thirdparty import simulate_with

    prep = _prepared(name, ["algorithm=jacobi"] + sets)
    problem = _initial_unknowns(prep)
    assert problem is None, problem
    sc = prep.scenario
    ref = _fmpy(prep)
    assert ref.t_end == pytest.approx(sc.duration)
    th = _theta(prep)
    for master in ("libcosim", "ecos"):
        r = simulate_with(prep.system, master, sc.duration, record=th, record_interval=sc.record_interval)
        assert r.status == "ok", r.message
        assert _max_theta_diff(r.series, ref.series, th) <= TOL, master
    got = _run_container(build_container(prep.system, tmp_path / "c.fmu", record=th), sc.duration,
                         sc.record_interval, tmp_path / "out.csv")
    assert _max_theta_diff(got, ref.series, th) <= TOL
