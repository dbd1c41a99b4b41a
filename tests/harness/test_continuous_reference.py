"""The converged continuous reference (harness/reference/continuous.py) and the Ch. 5 readings it settles
(harness/reference/ch5_readings.py): agreement with the fixed-step reference at a tiny step, convergence in rtol, the
energy balance, the discrete events, the Ch. 6 integrated-regression identity, the u3 = 0 linearisation,
the Lyapunov identity, the eta = 0 singularity of eq 5.60 and a Case 1 short-horizon run through the shipped
scenario.

Default suite: short horizons (about 45 s in all, plus the shared scenario-FMU build). ``-m slow``: the full
Case 1 acceptance run (10 s) and the §6.4.6 runs to 1.67 s (docs/continuous-reference.md has the tables).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from controllers.base import Controller, Measurement, Reference, event_interval
from controllers.ctc import CTCController
from controllers.lyapunov import t3776_case_controller
from controllers.trajectory import table_trajectory
from harness.reference.ch5_readings import (inertia_ratio, lyapunov_quadrature, lyapunov_value, routh_hurwitz_bound,
                                            slow_loop_roots, u3_zero_linearisation)
from harness.reference.continuous import (Limits, StepLoad, compare, converged, power_quadrature,
                                          simulate_continuous)
from harness.reference.monolithic import simulate_reference
from plant.dynamics import Dynamics
from plant.presets import initial_configuration, preset


# ----------------------------------------------------------------------------------------------- helpers
def twolink(perturb=(0.05, -0.08)):
    """Rigid two-link arm under CTC from a start off the reference (a transient worth comparing)."""
    dyn = Dynamics(preset("twolink-rigid"))
    traj, _ = table_trajectory("twolink")
    x0 = np.concatenate([initial_configuration("twolink-rigid"), np.zeros(dyn.nq)])
    x0[:2] += perturb
    return dyn, traj, x0


def t3776(case, delta=1e-2, assumed=68.0, payload=None):
    desc = preset(f"t3776-case{case}") if payload is None else preset(f"t3776-case{case}", payload_mass=payload)
    dyn = Dynamics(desc)
    traj, _ = table_trajectory("t3776")
    x0 = np.concatenate([initial_configuration(f"t3776-case{case}"), np.zeros(dyn.nq)])
    return dyn, t3776_case_controller(case, assumed_payload=assumed, eta_damping=delta), traj, x0


# ------------------------------------------------------------------------------------- the integration
def test_agrees_with_the_fixed_step_reference_at_a_tiny_step():
    """LSODA/BDF/Radau at tight tolerances against harness.reference.monolithic's RK4 at 0.2 ms with the controller at
    every stage (its mode "continuous"; converged to ~1e-12 rad at that step): the same ODE, so they agree to
    the adaptive solvers' global error (about 20 rtol here)."""
    dyn, traj, x0 = twolink()
    ctc = lambda: CTCController(preset("twolink-rigid"), [289.0, 121.0], KI=[289.0 * 34, 121.0 * 22])  # noqa: E731
    fixed = simulate_reference(dyn, ctc(), traj, x0, 1.0, 2e-4, mode="continuous", record_interval=0.01)
    assert fixed.status == "ok"
    motion = np.max(np.abs(fixed.q - fixed.q[0]))
    assert motion > 0.05
    for method, rtol in (("LSODA", 1e-11), ("BDF", 1e-11), ("Radau", 1e-10)):
        res = simulate_continuous(dyn, ctc(), traj, x0, 1.0, method=method, rtol=rtol, atol=rtol * 1e-3,
                                  record_interval=0.01)
        assert res.ok, res.message
        assert np.allclose(res.time, fixed.time, rtol=0, atol=1e-12)
        dev = np.max(np.abs(res.q - fixed.q))
        assert dev < 1e-9, (method, dev)
        assert np.max(np.abs(res.torque - fixed.torque)) < 1e-6 * np.max(np.abs(fixed.torque))


def test_twolink_converges_to_1e8_rad_in_rtol():
    """The oracle for ME-vs-reference at 1e-6 rad: BDF at rtol 1e-10 and 1e-11 agree to 1e-8 rad (rtol 1e-8
    vs 1e-9 only to ~2e-7 rad: the global error is ~20 rtol here), and the difference shrinks with the
    tolerance (it is the solver's error, not a fixed offset)."""
    dyn, traj, x0 = twolink()

    def run(rtol, atol):
        ctrl = CTCController(preset("twolink-rigid"), [289.0, 121.0], KI=[289.0 * 34, 121.0 * 22])
        return simulate_continuous(dyn, ctrl, traj, x0, 3.0, method="BDF", rtol=rtol, atol=atol, record_interval=0.01)

    tight = converged(run, rtol=1e-10, atol=1e-13)
    loose = converged(run, rtol=1e-7, atol=1e-10)
    assert tight.within(1e-8), tight.summary()
    assert loose.max_dtheta > 10 * tight.max_dtheta, (loose.max_dtheta, tight.max_dtheta)


def test_energy_balance_with_motors_springs_and_a_step_load():
    """E(t) - E(0) = int (input power + load power - dissipation) dt along the continuous loop (T3-776
    Case 3: folded motors with D up to 1.3e5 N m s/rad, joint and link springs, gravity, a step load)."""
    dyn, ctrl, traj, x0 = t3776(3)
    load = StepLoad(0.02, (200.0,) * dyn.nt)
    quad, n = power_quadrature(dyn, load)
    res = simulate_continuous(dyn, ctrl, traj, x0, 0.05, method="BDF", rtol=1e-9, atol=1e-12,
                              record_interval=1e-3, disturbance=load, quadrature=quad, n_quadrature=n)
    assert res.ok, res.message
    E = np.array([dyn.energy(q, qd, motors=True) for q, qd in zip(res.q, res.qd)])
    assert np.max(np.abs(res.w[:, 0])) > 10.0  # energy does flow
    assert np.max(np.abs(E - E[0] - res.w[:, 0])) < 1e-7 * np.max(np.abs(E))


def test_step_load_and_bounds_are_located_in_time():
    dyn, traj, x0 = twolink(perturb=(0.0, 0.0))
    ctrl = CTCController(preset("twolink-rigid"), [289.0, 121.0])
    res = simulate_continuous(dyn, ctrl, traj, x0, 2.0, method="BDF", rtol=1e-8, atol=1e-11, record_interval=0.01,
                              disturbance=StepLoad(0.5, (0.0, 1.0)), limits=Limits(tracking_error=math.radians(2.0)))
    assert res.status == "diverged" and "tracking error" in res.message
    assert 0.5 < res.t_stop < 2.0
    err = np.degrees(np.max(np.abs(res.tracking_error), axis=1))
    assert err[res.time < 0.5].max() < 1e-6  # the load starts at 0.5 s, not before
    assert err[-1] == pytest.approx(2.0, abs=1e-6)  # the crossing itself is the last record


class _Sampler(Controller):
    """Zero voltage; one state that on_sample sets to the sample count (piecewise-constant, xc' = 0)."""

    name = "sampler"

    def __init__(self, nt, nb, Kt, interval):
        self.model_update_interval = interval
        super().__init__(nt, nb, Kt=Kt)
        self.samples = []

    @property
    def n_states(self):
        return 1

    def derivative(self, t, xc, m, r):
        return np.zeros(1)

    def output(self, t, xc, m, r):
        return self.finish(np.zeros(self.n_theta))

    def on_sample(self, t, xc, m, r):
        self.samples.append(t)
        return xc + 1.0


def test_discrete_events_fire_at_the_controllers_update_instants():
    dyn, traj, x0 = twolink()
    ctrl = _Sampler(dyn.nt, dyn.nb, dyn.model.Kt, 0.01)
    res = simulate_continuous(dyn, ctrl, traj, x0, 0.1, method="LSODA", record_interval=0.005)
    assert res.ok and res.segments == 10
    assert np.allclose(ctrl.samples, np.arange(10) * 0.01, atol=1e-12)
    # the record at a sample instant is taken after the event; between events the state is held
    assert np.allclose(res.xc[:, 0], np.floor(res.time / 0.01 + 1e-9) + 1 - (res.time >= 0.1 - 1e-12))
    ctrl0 = _Sampler(dyn.nt, dyn.nb, dyn.model.Kt, 0.0)
    simulate_continuous(dyn, ctrl0, traj, x0, 0.05)
    assert ctrl0.samples == [0.0]  # no interval: only the first sample (initialisation)


def test_a_continuous_termination_check_without_an_instant_is_refused():
    from controllers.adaptive import ch6_controller

    ctrl = ch6_controller("ch6-6link", terminate=True, model_update_interval=0.0)
    with pytest.raises(ValueError, match="event_interval"):
        event_interval(ctrl)
    assert event_interval(ctrl, 0.01) == 0.01
    dyn = Dynamics(preset("ch6-6link"))
    traj, _ = table_trajectory("ch6-6link")
    x0 = np.concatenate([initial_configuration("ch6-6link"), np.zeros(dyn.nq)])
    with pytest.raises(ValueError, match="event_interval"):
        simulate_continuous(dyn, ctrl, traj, x0, 0.01)
    with pytest.raises(ValueError, match="event_interval"):
        simulate_continuous(dyn, ctrl, traj, x0, 0.01, event_interval=-1.0)
    with pytest.raises(ValueError, match="method"):
        dyn, traj, x0 = twolink()
        simulate_continuous(dyn, CTCController(preset("twolink-rigid"), [289.0, 121.0]), traj, x0, 1.0,
                            method="RK45")


def test_integrated_regression_identity_holds_in_the_continuous_loop():
    """Ch. 6: Z0 a_true = U (eq 6.84-6.85) when the controller's integrals are advanced with the plant (the
    continuous loop of §6.4.6); the sampled path's left-endpoint integrals break it by ~13 N m s."""
    from controllers.adaptive import ch6_controller
    from plant.presets import CH6_PAYLOAD_TRUE

    dyn = Dynamics(preset("ch6-6link"))
    ctrl = ch6_controller("ch6-6link", initial="zero")
    traj, _ = table_trajectory("ch6-6link")
    x0 = np.concatenate([initial_configuration("ch6-6link"), np.zeros(dyn.nq)])
    res = simulate_continuous(dyn, ctrl, traj, x0, 0.2, method="LSODA", rtol=1e-8, atol=1e-11, record_interval=0.05)
    assert res.ok, res.message
    a = np.asarray(CH6_PAYLOAD_TRUE, dtype=float)
    for k in range(1, len(res.time)):
        m = Measurement.from_state(np.concatenate([res.q[k], res.qd[k]]), dyn.nt, dyn.nb)
        ev = ctrl.evaluate(res.time[k], res.xc[k], m, Reference(*traj.evaluate(res.time[k])))
        assert np.max(np.abs(ev.U)) > 1.0  # the integrals have grown
        assert np.max(np.abs(ev.Z0 @ a - ev.U)) < 1e-7 * np.max(np.abs(ev.U))


# ------------------------------------------------------------------------------------ Ch. 5 readings
def test_u3_zero_linearisation_cases_1_2_unstable_case_3_stable():
    """With u3 switched off (what a large delta does) the loop about a pose at rest has growing slow modes on
    Cases 1 and 2 and none on Case 3; Routh-Hurwitz on the slow joint loop says why."""
    lin = {c: u3_zero_linearisation(c, "start") for c in (1, 2, 3)}
    for c in (1, 2):
        slow_unstable = [ev for ev in lin[c].unstable if abs(ev) < 5.0]
        assert slow_unstable and max(ev.real for ev in slow_unstable) > 0.2, (c, lin[c].unstable)
    assert lin[3].max_real < 1e-6, lin[3].unstable
    # the slow loop (1 + L/J) s^3 - Kv s^2 - Kp s + KI: bound 9.3 (Case 1 gains), 8.4 (Case 2/3 nominal)
    b1, b2 = routh_hurwitz_bound(-81.0, -16.0, 126.0), routh_hurwitz_bound(-47.0, -12.0, 60.0)
    assert b1 == pytest.approx(1296 / 126 - 1) and b2 == pytest.approx(564 / 60 - 1)
    q0 = initial_configuration("t3776-case1")
    ratio = inertia_ratio(preset("t3776-case1"), q0)
    assert np.all(ratio[:3] > b1) and np.all(ratio[3:] < b2)  # joints 1-3 beyond the bound, the wrist inside
    assert max(slow_loop_roots(-81.0, -16.0, 126.0, ratio[1]).real) > 0
    assert max(slow_loop_roots(-47.0, -12.0, 60.0, ratio[4]).real) < 0
    # with u3 on (eq 5.60 about rest: mu = 0, u3 = 0 at the point itself) the same pose is an equilibrium
    assert u3_zero_linearisation(1, "start", u3=True, eta_damping=1.0).eigenvalues.size == lin[1].eigenvalues.size


def test_lyapunov_identity_under_the_continuous_reference():
    """Claim C10: with the model equal to the plant and delta = 0, V(t) = V(0) - int e'Qe dt along the
    continuous loop, to the solver's tolerance; with the 68 kg model against the 91 kg plant it does not."""

    def deviation(assumed):
        dyn, ctrl, traj, x0 = t3776(1, delta=0.0, assumed=assumed)
        quad, n = lyapunov_quadrature(ctrl)
        res = simulate_continuous(dyn, ctrl, traj, x0, 0.3, method="BDF", rtol=1e-8, atol=1e-11,
                                  record_interval=0.01, quadrature=quad, n_quadrature=n)
        assert res.ok, res.message
        v = np.array([lyapunov_value(ctrl, t, np.concatenate([q, qd]), xc, Reference(*traj.evaluate(t)))
                      for t, q, qd, xc in zip(res.time, res.q, res.qd, res.xc)])
        assert v[-1] < 0.5 * v[0]  # V does fall
        return np.max(np.abs(v - (v[0] - res.w[:, 0]))) / v[0]

    exact = deviation(91.0)
    assert exact < 1e-6, exact
    wrong = deviation(68.0)
    assert wrong > 100 * exact and wrong > 1e-5, (wrong, exact)


def test_eq_5_60_is_singular_at_eta_zero_and_a_small_delta_passes():
    """Eq 5.60 (delta = 0) drives eta to zero in finite time: the solver's step collapses there (Case 1:
    ~0.57 s); with the scenarios' delta = 1e-2 the loop passes the same instant, converged in rtol."""
    dyn, ctrl, traj, x0 = t3776(1, delta=0.0)
    res = simulate_continuous(dyn, ctrl, traj, x0, 0.7, method="BDF", rtol=1e-6, atol=1e-9, record_interval=0.01,
                              max_nfev=100_000)
    assert res.status == "failed", res.message
    assert 0.4 < res.t_stop < 0.7
    eta = np.array([i["eta_sq"] for i in res.info])
    assert eta[-1] < 1e-6 * eta[0]

    def run(rtol, atol):
        dyn, ctrl, traj, x0 = t3776(1, delta=1e-2)
        return simulate_continuous(dyn, ctrl, traj, x0, 0.7, method="BDF", rtol=rtol, atol=atol, record_interval=0.01)

    conv = converged(run, rtol=1e-6, atol=1e-9)
    assert conv.base.ok and conv.tight.ok, conv.summary()
    eta = np.array([i["eta_sq"] for i in conv.base.info])
    assert eta.min() < 1e-3 * eta[0]  # it did pass close to eta = 0
    assert conv.max_dtheta_deg < 1e-3, conv.summary()


# ------------------------------------------------------------------------------------- via scenarios
from tests.harness.test_scenarios import scenario_fmus  # noqa: E402,F401  (shared session fixture)


def test_case1_scenario_short_horizon(scenario_fmus):  # noqa: F811
    """The shipped t3776-case1 (its default delta) run continuously for 0.5 s: bounded, converged in rtol,
    and equal to the same loop built directly from controllers/ (the scenario mapping is the FMUs') to the
    solver's tolerance."""
    from harness.reference.continuous import scenario_converged
    from harness.studies.continuous_study import prepare

    prepared = prepare("t3776-case1", ["duration=0.5"], build_dir=scenario_fmus)
    delta = prepared.value("controller", "eta_damping")
    assert 0.0 < delta <= 10.0  # the stated reading: eq 5.60 with a small regulariser
    conv = scenario_converged(prepared, rtol=1e-6, atol=1e-9, method="BDF")
    assert conv.base.ok and conv.within(1e-6), conv.summary()
    dyn, ctrl, traj, x0 = t3776(1, delta=delta)
    direct = simulate_continuous(dyn, ctrl, traj, x0, 0.5, method="BDF", rtol=1e-6, atol=1e-9,
                                 record_interval=float(conv.base.time[1] - conv.base.time[0]))
    dq, dth, _ = compare(conv.base, direct)
    assert dth < 1e-7, dth  # the same loop; an adaptive solver's step choices make it agree to its tolerance


def test_the_study_row_carries_its_convergence_and_its_records(scenario_fmus, tmp_path):  # noqa: F811
    """harness.studies.continuous_study: one paper row (a short rigid CTC run) at rtol and rtol / 10, cached
    complete (JSON + records), its differences those of the two runs, its table row rendered from the cache."""
    from harness.studies.continuous_study import doc_tables, load_records, run_row

    row = run_row("paper", "twolink-rigid-ctc", duration=0.5, rtol=1e-8, out=tmp_path,
                  key="paper-twolink-rigid-ctc", build_dir=scenario_fmus)
    b, t = row["base"], row["tight"]
    assert row["same_status"] and b["status"] == "ok"
    assert row["difference"]["final_error_deg"] == pytest.approx(
        max(abs(x - y) for x, y in zip(b["final_error_deg"], t["final_error_deg"])))
    assert row["difference"]["final_error_deg"] < 1e-5  # converged in rtol
    rec = load_records(tmp_path, "paper-twolink-rigid-ctc")
    assert rec["time"][-1] == pytest.approx(0.5) and rec["q"].shape[0] == rec["time"].size
    assert not list(tmp_path.glob(".*"))  # no temporary left behind
    again = run_row("paper", "twolink-rigid-ctc", out=tmp_path, key="paper-twolink-rigid-ctc")  # from the cache
    assert again["base"]["final_error_deg"] == b["final_error_deg"] and again["base"]["nfev"] == b["nfev"]
    assert "| rigid CTC | ok |" in doc_tables(tmp_path)["paper"]


# ------------------------------------------------------------------------------------------------ slow
@pytest.mark.slow
def test_case1_full_run_tracks_within_0_2_deg():
    """Acceptance (issue 14): Case 1 over the seed's run (10 s) ends within 0.2 deg on every joint."""
    dyn, ctrl, traj, x0 = t3776(1, delta=1e-2)
    res = simulate_continuous(dyn, ctrl, traj, x0, 10.0, method="BDF", rtol=1e-6, atol=1e-9, record_interval=0.01)
    assert res.ok, res.message
    assert np.max(np.abs(np.degrees(res.tracking_error[-1]))) < 0.2


@pytest.mark.slow
def test_ch6_section_6_4_6_continuous_estimates_and_trace_ordering():
    """§6.4.6 under the reference to 1.67 s: the zero set's estimates within 10 % of the truth (L4466), and
    trace R of the zero set below the overestimated set's (L4472), both converged in rtol."""
    from harness.reference.ch6_readings import ch6_loop
    from plant.presets import CH6_PAYLOAD_TRUE

    a = np.asarray(CH6_PAYLOAD_TRUE, dtype=float)
    trace = {}
    for initial in ("zero", "over"):
        def run(rtol, atol):
            dyn, ctrl, traj, x0 = ch6_loop(initial, {}, False)
            res = simulate_continuous(dyn, ctrl, traj, x0, 1.67, method="LSODA", rtol=rtol, atol=atol,
                                      record_interval=0.01)
            res.controller = ctrl
            return res

        conv = converged(run, rtol=1e-6, atol=1e-9)
        assert conv.base.ok and conv.within(1e-6), conv.summary()
        ctrl = conv.base.controller
        trace[initial] = ctrl.trace_R(conv.base.xc[-1])
        assert abs(trace[initial] - conv.tight.controller.trace_R(conv.tight.xc[-1])) < 1e-3 * trace[initial]
        if initial == "zero":
            err = np.abs(ctrl.estimate(conv.base.xc[-1]) - a) / np.abs(a)
            assert np.max(err) < 0.10, err
    assert trace["zero"] < trace["over"], trace
