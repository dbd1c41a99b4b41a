"""The acceptance of the Model Exchange path (issue "Fidelity I", What to build 2 and the Acceptance): the ME
FMUs coupled by harness/engine/me.py reproduce the continuous loop the references integrate.

The oracle is the continuous reference, harness/reference/continuous.py: plant + folded motors + controller in
one ODE written with plant/ and controllers/, on_sample events at the controller's own update instants
(controllers.base.event_interval, the rule the ME controllers use too), the same solver settings. Both are
built from the same prepared ME run, by parameter names (the twins share them), so they integrate the same
equations with the same numbers:

* twolink: ME against the oracle within 1e-6 rad (bit for bit where the state vectors coincide: a law with
  its integral states), and the co-simulation path at small steps converging to the ME result at first order
  in the step (the controller sampled and held);
* ch6-6link-adaptive-zero and -over: trace R and the payload estimates within 1 %;
* t3776-case1: ME against the oracle over its first instants (within 1e-6 rad), and the full run converging
  (final tracking error below 0.2 deg on every joint; slow).

Short forms run in the default suite; the full-length runs are marked slow.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from harness.engine.timeseries import TimeSeries
from harness.reference.continuous import scenario_run
from harness.reference.monolithic import reference_controller
from harness.runs.assembly import build_system
from harness.runs.run import run_one
from harness.runs.scenarios import load_scenario
from tests.harness.test_scenarios import scenario_fmus  # noqa: F401  (shared session fixture)

pytest.importorskip("fmpy")


def _both(name, sets, build_dir, out):
    """(prepared ME run, its results as a TimeSeries, the summary, the continuous reference's result) of one
    scenario."""
    sc = load_scenario(name, ["interface=me"] + list(sets))
    prepared = build_system(sc.resolved_variants()[0], build_dir)
    summary = run_one(prepared, out, plots=False)
    series = TimeSeries.from_csv(out / "results.csv")
    ref = scenario_run(prepared, method=sc.solver.method, rtol=sc.solver.rtol, atol=sc.solver.atol_value)
    assert ref.ok, ref.message
    return prepared, series, summary, ref


def _theta(prepared, series) -> np.ndarray:
    return series.matrix([f"plant.theta[{j + 1}]" for j in range(prepared.n_theta)])


# ----------------------------------------------------------------------------------------- twolink
@pytest.mark.parametrize("sets, tol", [
    (["controller.KI=[100, 50]"], 0.0),  # x = [q; qd; z] on both sides: the same doubles through the FMUs
    ([], 1e-6),  # PD: the ME controller keeps its (unused) integral states; the solver's steps differ
])
def test_twolink_me_reproduces_the_continuous_loop(scenario_fmus, tmp_path, sets, tol):
    prepared, series, summary, ref = _both("twolink-rigid-ctc", ["duration=5"] + sets, scenario_fmus, tmp_path)
    assert summary["status"] == "ok"
    np.testing.assert_allclose(series.times, ref.time, rtol=0, atol=1e-12)
    d = np.max(np.abs(_theta(prepared, series) - ref.q[:, :2]))
    assert d <= tol, d


@pytest.mark.slow
def test_twolink_me_reproduces_the_continuous_loop_over_the_papers_run(scenario_fmus, tmp_path):
    """The flexible CTC run leaves its 0.5 m deflection bound at 4.25 s under the reference
    (docs/continuous-reference.md, "Mishra"): the ME path must stop there too, and agree up to it."""
    for name in ("twolink-rigid-ctc", "twolink-rigid-ced", "twolink-flexible-ctc"):
        prepared, series, summary, ref = _both(name, [], scenario_fmus, tmp_path / name)
        if ref.ok:
            assert summary["status"] == "ok", summary["message"]
        else:  # the reference's stop is a bound crossing located by a solver event; the ME master's too
            assert ref.status == "diverged" and summary["status"] == "diverged", (ref.message, summary["message"])
            assert abs(summary["t_end"] - ref.t_stop) < prepared.scenario.record_interval, (summary, ref.t_stop)
        theta = _theta(prepared, series)
        n = min(len(theta), int(np.sum(ref.time < ref.t_stop - 1e-12)) if not ref.ok else len(ref.time))
        assert n > 100
        assert np.max(np.abs(theta[:n] - ref.q[:n, :2])) < 1e-6, name


def test_the_co_simulation_path_converges_to_the_me_result_at_first_order(scenario_fmus, tmp_path):
    """The CS path samples the law at its step h (and holds it): its distance to the continuous loop (ME) over
    1 s halves with h; at h = 0.1 ms it is below 1e-4 rad."""
    me_sc = load_scenario("twolink-rigid-ctc", ["duration=1", "controller.KI=[100, 50]"])
    me = run_one(build_system(me_sc, scenario_fmus), tmp_path / "me", plots=False)
    assert me["status"] == "ok"
    theta_me = TimeSeries.from_csv(tmp_path / "me" / "results.csv").matrix(["plant.theta[1]", "plant.theta[2]"])
    errors = {}
    for h in (2e-4, 1e-4):
        sc = load_scenario("twolink-rigid-ctc", ["duration=1", "controller.KI=[100, 50]", "interface=cs",
                                                 f"base_step={h!r}", "record_interval=0.01",
                                                 f"plant.internal_step={h!r}"])
        out = tmp_path / f"cs{h:g}"
        assert run_one(build_system(sc, scenario_fmus), out, plots=False, write_ssp=False)["status"] == "ok"
        theta = TimeSeries.from_csv(out / "results.csv").matrix(["plant.theta[1]", "plant.theta[2]"])
        errors[h] = float(np.max(np.abs(theta - theta_me)))
    ratio = errors[2e-4] / errors[1e-4]
    assert 1.7 < ratio < 2.3 and errors[1e-4] < 1e-4, errors


# ----------------------------------------------------------------------------------------- ch6 §6.4.6
def _estimates(prepared, ref) -> tuple[np.ndarray, np.ndarray]:
    """(trace R, payload estimates) of the oracle's records, from the law's own estimator functions."""
    ctrl = reference_controller(prepared)
    traces, estimates = [], []
    for xc in ref.xc:
        Lam, eta = ctrl.ls.unpack(xc[ctrl._sl["est"]])
        traces.append(ctrl.ls.trace_R(Lam))
        estimates.append(ctrl.ls.estimate(Lam, eta))
    return np.array(traces), np.array(estimates)


def _check_ch6(name, duration, build_dir, out):
    from harness.runs.summary import true_payload

    prepared, series, summary, ref = _both(name, [f"duration={duration}"], build_dir, out)
    assert summary["status"] == "ok", summary["message"]
    trace_ref, a_ref = _estimates(prepared, ref)
    trace_me = series["controller.trace_R"]
    a_me = series.matrix([f"controller.payload_estimate[{k}]" for k in range(1, 11)])
    rel_trace = float(np.max(np.abs(trace_me - trace_ref) / trace_ref))
    scale = np.maximum(np.abs(true_payload(prepared)), np.max(np.abs(a_ref), axis=0))
    rel_a = float(np.max(np.abs(a_me - a_ref) / scale))
    assert rel_trace < 0.01 and rel_a < 0.01, (rel_trace, rel_a)
    assert trace_me[-1] < 0.5 * trace_me[0]  # the estimation is under way: the comparison says something
    return rel_trace, rel_a


@pytest.mark.parametrize("name", ["ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"])
def test_ch6_me_agrees_with_the_continuous_loop_in_trace_r_and_the_estimates(scenario_fmus, tmp_path, name):
    _check_ch6(name, 0.5, scenario_fmus, tmp_path)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"])
def test_ch6_me_agrees_with_the_continuous_loop_over_the_seed_run(scenario_fmus, tmp_path, name):
    _check_ch6(name, 10.0, scenario_fmus, tmp_path)


# ----------------------------------------------------------------------------------------- t3776 Case 1
def test_t3776_case1_me_reproduces_the_continuous_loop_at_the_start(scenario_fmus, tmp_path):
    prepared, series, summary, ref = _both("t3776-case1", ["duration=0.1"], scenario_fmus, tmp_path)
    assert summary["status"] == "ok"
    assert np.max(np.abs(_theta(prepared, series) - ref.q[:, :6])) < 1e-6


@pytest.mark.slow
def test_t3776_case1_converges_on_the_me_path(scenario_fmus, tmp_path):
    """Acceptance: ``flexarm run t3776-case1`` (ME) ends within 0.2 deg of the reference on every joint."""
    sc = load_scenario("t3776-case1")
    summary = run_one(build_system(sc, scenario_fmus), tmp_path, plots=False)
    assert summary["status"] == "ok", summary["message"]
    final = np.abs(np.asarray(summary["final_tracking_error_deg"], dtype=float))
    assert np.all(final < 0.2), final
    assert math.isclose(summary["t_end"], sc.duration)
