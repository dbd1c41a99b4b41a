"""The sampled Ch. 6 estimator on the FMU path (issue "Fidelity II", What to build 1 and the Acceptance).

A sampled Adaptive controller needs running integrals of plant quantities, Z0 and U of the integrated
regression Z0 a = U (report eqs 6.40-6.41, 6.84-6.85). Advanced inside the controller with the measurement held
over each 1 ms sample (``regression_quadrature = 1``, the old rule) they are a left-endpoint rule against forces
the plant applies continuously; with the plant's running integrals (fmus/runtime.py, the default) they carry the
plant's own integration order. Checked here through the catalog FMUs on the FMPy master:

* the identity Z0(t_k) a_true = U(t_k) at every sample to 1e-6 of max |U| (the old rule: ~8e-2);
* trace R and the estimates of the §6.4.6 runs within 5 % of the continuous loop (the Model Exchange path,
  itself within 1 % of the converged reference: tests/harness/test_me_vs_reference.py), with the law's
  cancellation of the motor damping handed to the plant (``derivative_to_plant``, the reason below);
* integrals that do not reach the controller stop the run with a message naming them.

Short forms run in the default suite; the seed's times (1.67 s, 10 s) are marked slow.
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.engine import simulate
from harness.engine.timeseries import TimeSeries
from harness.runs.assembly import build_system
from harness.runs.monitor import classify
from harness.runs.run import run_one
from harness.runs.scenarios import load_scenario
from harness.runs.summary import true_payload
from tests.harness.test_scenarios import scenario_fmus  # noqa: F401  (shared session fixture)

pytest.importorskip("fmpy")

SCENARIO = "ch6-6link-adaptive-zero"


def _identity_residual(build_dir, sets, duration):
    """(max_k |Z0_k a_true - U_k|, max_k |U_k|) over the samples of a co-simulation run."""
    sc = load_scenario(SCENARIO, ["interface=cs", f"duration={duration}"] + list(sets))
    prepared = build_system(sc.resolved_variants()[0], build_dir)
    nq = prepared.n_theta + prepared.n_beta
    z_names = [f"controller.regression_Z0[{k + 1}]" for k in range(10 * nq)]
    u_names = [f"controller.regression_U[{k + 1}]" for k in range(nq)]
    result = simulate(prepared.system, sc.duration, record=z_names + u_names, record_interval=sc.base_step,
                      manipulators=prepared.manipulators)
    assert classify(result)[0] == "ok", classify(result)
    Z = result.series.matrix(z_names).reshape(-1, nq, 10)
    U = result.series.matrix(u_names)
    residual = np.einsum("kij,j->ki", Z, np.asarray(true_payload(prepared), dtype=float)) - U
    return float(np.max(np.abs(residual))), float(np.max(np.abs(U)))


def test_the_sampled_regression_identity_holds_on_the_fmu_path(scenario_fmus):
    res, scale = _identity_residual(scenario_fmus, [], 0.3)
    assert scale > 10.0  # the regression is excited: the comparison says something (N m s)
    assert res <= 1e-6 * scale, (res, scale)


def test_the_held_sample_rule_breaks_the_identity(scenario_fmus):
    """The old rule, still selectable: the left-endpoint bias ~(h/2) D theta_dot per sample."""
    res, scale = _identity_residual(scenario_fmus, ["controller.regression_quadrature=1"], 0.3)
    assert res > 1e-2 * scale, (res, scale)


def test_unconnected_regression_integrals_give_the_held_sample_rule(scenario_fmus):
    """Without the connections (regression_time at its start value -1 at the first sample) the controller
    integrates Z0 and U itself: the same numbers as regression_quadrature = 1."""
    def trace(sets, strip):
        sc = load_scenario(SCENARIO, ["interface=cs", "duration=0.05"] + sets)
        prepared = build_system(sc.resolved_variants()[0], scenario_fmus)
        if strip:
            prepared.system.connections[:] = [c for c in prepared.system.connections
                                              if not c.src_variable.startswith("regression_")]
        result = simulate(prepared.system, sc.duration, record=["controller.trace_R"],
                          manipulators=prepared.manipulators)
        assert classify(result)[0] == "ok", classify(result)
        return np.asarray(result.series["controller.trace_R"])

    np.testing.assert_array_equal(trace([], True), trace(["controller.regression_quadrature=1"], False))


def test_regression_integrals_that_stop_advancing_stop_the_run(scenario_fmus):
    sc = load_scenario(SCENARIO, ["interface=cs", "duration=0.01", "plant.regression_integrals=0"])
    prepared = build_system(sc.resolved_variants()[0], scenario_fmus)
    result = simulate(prepared.system, sc.duration, record=["plant.theta[1]"], manipulators=prepared.manipulators)
    status, message = classify(result)
    assert status == "error" and "regression_time" in message and "do not advance" in message, (status, message)


# ------------------------------------------------------------------------------- against the continuous loop
def _estimates(build_dir, out, name, sets, duration):
    sc = load_scenario(name, [f"duration={duration}"] + list(sets))
    prepared = build_system(sc.resolved_variants()[0], build_dir)
    summary = run_one(prepared, out, plots=False, write_ssp=False)
    assert summary["status"] == "ok", summary["message"]
    s = TimeSeries.from_csv(out / "results.csv")
    a = s.matrix([f"controller.payload_estimate[{k}]" for k in range(1, 11)])
    return prepared, np.asarray(s.times), np.asarray(s["controller.trace_R"]), a


def sampled_vs_continuous(build_dir, out, name, duration, *variants):
    """[(relative difference of trace R, of the estimates)] at ``duration`` between the co-simulation at 1 ms
    (with each of ``variants``, lists of sets; default the scenario as it is) and the continuous loop (ME).
    Estimates are scaled per parameter by max(|a_true|, |a_continuous|)."""
    prepared, t_me, tr_me, a_me = _estimates(build_dir, out / "me", name, ["interface=me"], duration)
    scale = np.maximum(np.abs(np.asarray(true_payload(prepared), dtype=float)), np.abs(a_me[-1]))
    assert abs(t_me[-1] - duration) < 1e-9
    rows = []
    for k, sets in enumerate(variants or ((),)):
        _, t_cs, tr_cs, a_cs = _estimates(build_dir, out / f"cs{k}", name, ["interface=cs"] + list(sets), duration)
        assert abs(t_cs[-1] - duration) < 1e-9
        rows.append((abs(tr_cs[-1] - tr_me[-1]) / tr_me[-1], float(np.max(np.abs(a_cs[-1] - a_me[-1]) / scale))))
    return rows


def test_the_sampled_estimates_agree_with_the_continuous_loop(scenario_fmus, tmp_path):
    """Short form of the acceptance: at 0.5 s the estimates within 5 % and trace R within 3 % of the continuous
    loop (measured at 1 ms: 1.2 % trace R, 0.2 % the worst estimate); without the hand-off of the motor damping
    (derivative_to_plant = 0) trace R is 14.6 % apart (the estimates 2.9 %), which the trace bound catches."""
    (rel_trace, rel_a), (held, _) = sampled_vs_continuous(scenario_fmus, tmp_path, SCENARIO, 0.5, [],
                                                          ["controller.derivative_to_plant=0"])
    assert rel_a < 0.05 and rel_trace < 0.03, (rel_trace, rel_a)
    assert held > 0.1, held


# trace R = trace(Lam^-1), Lam = R0^-1 + int Z0'Z0, depends on the trajectory alone. Sampled at 1 ms with the
# command held, the zero-estimate run's trajectory leaves the continuous one after ~0.3 s (trace R 15 % apart at
# 0.5-1.67 s; 13 / 6 / 3 % at 0.25 / 0.1 / 0.05 ms, first order in the step): the law cancels the motor damping
# (D theta_dot of its u1, eq 6.79) with the speed held over the sample, against a motor pole near -3200 1/s.
# With the cancellation handed to the plant (derivative_to_plant, on in the §6.4.6 scenarios) it acts inside the
# plant's step: 1.8 % at 1.67 s (49.35 against 50.25; over: 0.01 %), the worst estimate 0.15 %.
@pytest.mark.slow
@pytest.mark.parametrize("name", ["ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"])
def test_the_sampled_estimator_agrees_with_the_continuous_loop_at_1_67_s(scenario_fmus, tmp_path, name):
    """Acceptance: trace R at 1.67 s (the seed's Fig. 6.6 time) and the estimates within 5 %."""
    [(rel_trace, rel_a)] = sampled_vs_continuous(scenario_fmus, tmp_path, name, 1.67)
    assert rel_a < 0.05 and rel_trace < 0.05, (rel_trace, rel_a)


def test_the_plant_stops_integrating_when_the_controller_stops_estimating(scenario_fmus):
    """regression_needed: after the §6.6 termination nothing reads the integrals, so the plant holds them (its
    clock stops at the stop time) and the run is the same bit for bit. (Threshold 3000 per update: a stop at
    0.07 s.)"""
    def run(gated):
        sc = load_scenario("ch6-6link-100hz-zero", ["interface=cs", "duration=0.15",
                                                    "controller.termination_threshold=3000"])
        prepared = build_system(sc.resolved_variants()[0], scenario_fmus)
        if not gated:
            prepared.system.connections[:] = [c for c in prepared.system.connections
                                              if c.src_variable != "regression_needed"]
        result = simulate(prepared.system, sc.duration, manipulators=prepared.manipulators,
                          record=["plant.regression_time", "controller.estimation_stop_time", "plant.theta[1]",
                                  "controller.trace_R"])
        assert classify(result)[0] == "ok", classify(result)
        return result.series

    gated, always = run(True), run(False)
    stop = float(np.asarray(gated["controller.estimation_stop_time"])[-1])
    assert 0.0 < stop < 0.1, stop
    clock = np.asarray(gated["plant.regression_time"])
    assert abs(clock[-1] - stop) < 1.5e-3, (clock[-1], stop)  # held from the step after the stop
    assert abs(np.asarray(always["plant.regression_time"])[-1] - 0.15) < 1e-9
    for name in ("plant.theta[1]", "controller.trace_R"):
        np.testing.assert_array_equal(np.asarray(gated[name]), np.asarray(always[name]))
