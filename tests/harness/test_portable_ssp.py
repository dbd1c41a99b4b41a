"""`flexarm export-ssp` writes a portable system (issue 19): Jacobi, every FMU at the base step, update modes B
and C carried by the controller FMU's own ``sample_interval`` / ``output_delay`` parameters (mode A's
``model_update_interval`` is one already), so the SSP's standard content says everything; what cannot be said
so is refused in one line. Every update mode of ch6-6link-100hz-zero (A, B, C at 10 ms) and of
twolink-rigid-ctc (B, C at 5 ms; its CTC has no parameter hold, so mode A is refused when the scenario is
built) is exported by the CLI and run through libcosimpy's and ecospy's own APIs (not flexarm's adapters in
harness/interop/thirdparty.py), matching flexarm's master on the same SSP (harness.interop.ssp.load_ssp) within
1e-9 rad: over 0.5 s here, over the full durations with ``-m slow``, where ch6 in modes B and C is compared
before it diverges: at 100 Hz mode B diverges under every master, flexarm's own included, at 3.334 s, and
mode C (a further 10 ms of latency) at 0.343 s (its plant's RK4 state non-finite), so C is compared over
0.3 s everywhere; a comparison of diverged runs would prove nothing."""
from __future__ import annotations

import zipfile
from pathlib import Path

import numpy as np
import pytest

from tests.harness.test_scenarios import scenario_fmus  # noqa: F401  (shared session fixture)

TOL = 1e-9  # rad
SHORT = 0.5  # s
ROW = 0.01  # s between compared rows
FULL = {"ch6-6link-100hz-zero": {"A": 10.0, "B": 3.0, "C": 0.3}, "twolink-rigid-ctc": {"B": 25.0, "C": 25.0}}
"""Compared durations (s) with -m slow: the scenarios' own, except ch6 in the sampled modes at 100 Hz, which
diverge under flexarm's own master too (B at 3.334 s, C at 0.343 s) and are compared before that."""
CASES = [("ch6-6link-100hz-zero", "A", 0.01), ("ch6-6link-100hz-zero", "B", 0.01), ("ch6-6link-100hz-zero", "C", 0.01),
         ("twolink-rigid-ctc", "B", 0.005), ("twolink-rigid-ctc", "C", 0.005)]
IDS = [f"{n.split('-')[0]}-{m}" for n, m, _ in CASES]


def _need(tool: str) -> None:
    from harness.interop.thirdparty import available

    why = available(tool)
    if why is not None:
        pytest.skip(f"{tool} cannot be loaded on this machine: {why}")


def _export(scenario_fmus, tmp_path, name, mode, interval, extra=()) -> Path:
    from harness.cli import main

    out = tmp_path / f"{name}-{mode}.ssp"
    args = ["export-ssp", name, "--out", str(out), "--build-dir", str(scenario_fmus), "--set", "interface=cs",
            "--set", f"update_mode={mode}", "--set", f"update_interval={interval}", *extra]
    assert main(args) == 0
    return out


def _names(ssp: Path) -> list[str]:
    from harness.interop.ssp import load_ssp

    s = load_ssp(ssp)
    return [n for n in s.instances["plant"].info.variables if n.startswith("theta[")]


def _flexarm(ssp: Path, stop: float, names) -> np.ndarray:
    """flexarm's own master on the SSP as loaded back: rows at ROW, t0 excluded."""
    from harness.engine import simulate
    from harness.interop.ssp import load_ssp

    s = load_ssp(ssp)
    r = simulate(s, stop, record=[f"plant.{n}" for n in names], record_interval=ROW)
    assert r.status == "ok", r.message
    return np.column_stack([r.series[f"plant.{n}"] for n in names])[1:]


def _libcosim(ssp: Path, stop: float, names, h_ns: int = 1_000_000) -> np.ndarray:
    """libcosimpy's own API: its SSP parser, its fixed-step algorithm, a last-value observer."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=h_ns)
    obs = CosimObserver.create_last_value()
    ex.add_observer(obs)
    plant = {si.name.decode(): si.index for si in ex.slave_infos()}["plant"]
    refs = {v.name.decode(): v.reference for v in ex.slave_variables(plant)}
    per_row = round(ROW * 1e9) // h_ns
    rows = []
    for _ in range(round(stop / ROW)):
        assert ex.step(per_row)
        rows.append(obs.last_real_values(plant, [refs[n] for n in names]))
    del ex
    return np.asarray(rows)


def _ecos(ssp: Path, stop: float, names, h: float = 1e-3) -> np.ndarray:
    """ecospy's own API: its SSP loader, told the SSP's parameter set (else it silently keeps FMU defaults)."""
    from ecospy import EcosSimulation

    from harness.interop.ssp import PARAMETER_SET_NAME

    sim = EcosSimulation(step_size=h, ssp_path=str(ssp))
    try:
        assert sim.init(0.0, PARAMETER_SET_NAME)
        rows = []
        for _ in range(round(stop / ROW)):
            sim.step(round(ROW / h))
            rows.append([sim.get_real(f"plant::{n}") for n in names])
    finally:
        sim.terminate()
        sim.free()
    return np.asarray(rows)


def _compare(ssp: Path, stop: float) -> dict[str, float]:
    names = _names(ssp)
    ref = _flexarm(ssp, stop, names)
    return {tool: float(np.max(np.abs(run(ssp, stop, names) - ref))) for tool, run in (("libcosim", _libcosim),
                                                                                       ("ecos", _ecos))}


def test_the_portable_ssp_has_no_multipliers_delays_or_gauss_seidel(scenario_fmus, tmp_path):
    from harness.interop.ssp import load_ssp

    ssp = _export(scenario_fmus, tmp_path, "ch6-6link-100hz-zero", "C", 0.01)
    s = load_ssp(ssp)
    assert s.algorithm == "jacobi"
    assert {i.step_multiplier for i in s.instances.values()} == {1}
    assert not any(c.delay for c in s.connections)
    c = s.instances["controller"].parameters
    assert c["sample_interval"] == pytest.approx(0.01) and c["output_delay"] == 1.0
    ssd = zipfile.ZipFile(ssp).read("SystemStructure.ssd").decode()
    assert 'baseStepSize="0.001"' in ssd or "baseStepSize=\"0.001" in ssd


def test_as_is_keeps_flexarms_own_form(scenario_fmus, tmp_path):
    from harness.interop.ssp import load_ssp

    ssp = _export(scenario_fmus, tmp_path, "ch6-6link-100hz-zero", "B", 0.01, extra=["--as-is"])
    s = load_ssp(ssp)
    assert s.algorithm == "gauss-seidel" and s.instances["controller"].step_multiplier == 10


def test_what_cannot_be_expressed_is_refused_in_one_line(scenario_fmus):
    from harness.engine.errors import ConfigError
    from harness.interop.thirdparty import portable
    from harness.runs.assembly import build_system
    from harness.runs.scenarios import load_scenario

    prep = build_system(load_scenario("twolink-rigid-ctc", ["interface=cs"]), scenario_fmus)
    s = prep.system.copy()
    s.instances["motors"].step_multiplier = 2  # an FMU without its own sample and hold, every 2 base steps
    with pytest.raises(ConfigError) as exc:
        portable(s)
    text = str(exc.value)
    assert "\n" not in text and "motors" in text and "sample_interval" in text and "--as-is" in text


@pytest.mark.parametrize("name,mode,interval", CASES, ids=IDS)
def test_every_update_mode_runs_the_same_in_libcosim_and_ecos(scenario_fmus, tmp_path, name, mode, interval):
    _need("libcosim")
    _need("ecos")
    diffs = _compare(_export(scenario_fmus, tmp_path, name, mode, interval), min(SHORT, FULL[name][mode]))
    assert max(diffs.values()) <= TOL, diffs




@pytest.mark.slow
@pytest.mark.parametrize("name,mode,interval", CASES, ids=IDS)
def test_every_update_mode_full_length(scenario_fmus, tmp_path, name, mode, interval):
    _need("libcosim")
    _need("ecos")
    diffs = _compare(_export(scenario_fmus, tmp_path, name, mode, interval), FULL[name][mode])
    assert max(diffs.values()) <= TOL, diffs
