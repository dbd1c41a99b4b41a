"""The flexible two-link arm exchanged at 1 ms (issue 15 items 1 and 3): a controller's derivative gain handed to
the plant as a full matrix (the ``torque_speed_derivative`` bond, Controller.speed_feedback).

* the linearised sampled loop (harness.reference.flexible): with the command held the loop is unstable at 1 ms
  (the derivative gain acts on the 8e-5 kg m2 hubs explicitly); with the gain integrated by the plant its
  spectral radius is the continuous loop's exp(h max Re lambda) to within 1e-7;
* the plant integrates a full d tau / d theta_dot matrix exactly as a monolithic integration of
  u_k + G (theta_dot - theta_dot_k);
* on the FMU path at 1 ms the co-simulation equals the monolithic reference to round-off (the runs' bounds
  and their agreement with the continuous reference: tests/harness/test_flexible_readings.py).
"""
from __future__ import annotations

import numpy as np
import pytest

from harness.reference.flexible import (link_frequencies, sampled_loop_matrix, sampled_loop_radius, static_equilibrium,
                                      tip_sag)
from plant.coupling import CoupledArm
from plant.dynamics import Dynamics
from plant.integrators import Stepper
from plant.presets import preset
from tests.harness.test_scenarios import scenario_fmus  # noqa: F401  (shared session fixture)

THETA0 = np.radians([30.0, 30.0])  # eq 28 at t = 0
H = 1e-3
CASES = ("twolink-flexible-ced", "twolink-flexible-ctc")


@pytest.fixture(scope="module")
def dyn():
    return Dynamics(preset("twolink-flexible"))


def _controller(name):
    from controllers.constructors import controller_from_parameters

    kind = "CED" if name.endswith("ced") else "CTC"
    if kind == "CED":
        from controllers.trajectory import table_trajectory

        traj, _ = table_trajectory("twolink")
        th, thd, _ = traj.evaluate(0.5 * traj.t_final)
        p = {"Kp_diag": [324.0, 144.0], "theta_2e": 0.0, "convention": 0, "design_theta": th,
             "design_theta_dot": thd, "pid": 1, "feedforward": 0}
    else:
        p = {"Kp": [324.0, 144.0], "Kv": [36.0, 24.0], "KI": [11664.0, 3456.0]}
    p.update({"assumed_payload_mass": 0.2, "assumed_payload_com": np.zeros(3), "assumed_payload_inertia": np.zeros(6),
              "voltage_limit": 0.0, "derivative_to_plant": 1})
    return controller_from_parameters(kind, "twolink-flexible", p)


def _continuous_rate(dyn, ctrl):
    """max Re lambda of the continuous loop: the sampled map with h -> 0 is I + h (that generator)."""
    eps = 1e-6
    T = sampled_loop_matrix(dyn, ctrl, THETA0, eps, handoff=True)
    return float(np.max(np.linalg.eigvals((T - np.eye(len(T))) / eps).real))


def test_static_sag_and_frequencies(dyn):
    """EI = 1 N m2 under gravity in the arm's plane: a ~0.6 Hz fundamental and a sag of tens of cm at the start."""
    beta, tau = static_equilibrium(dyn, THETA0)
    K = dyn.model.K
    zero = np.zeros(dyn.nq)
    resid = dyn.nonlinear_effects(np.concatenate([THETA0, beta]), zero)[2:] + K @ beta
    assert np.max(np.abs(resid)) < 1e-9 * np.max(np.abs(K @ beta))
    f = link_frequencies(dyn, THETA0)
    assert 0.5 < f[0] < 0.7, f
    assert 0.4 < tip_sag(dyn, THETA0) < 0.7


@pytest.mark.parametrize("name", CASES)
def test_held_derivative_diverges_at_1ms_and_the_handoff_is_the_continuous_loop(dyn, name):
    ctrl = _controller(name)
    held = sampled_loop_radius(dyn, ctrl, THETA0, H, handoff=False)
    handed = sampled_loop_radius(dyn, ctrl, THETA0, H, handoff=True)
    continuous = np.exp(H * _continuous_rate(dyn, ctrl))
    assert held > 5.0, held  # zero-order hold on the derivative gain: unstable at 1 ms
    assert abs(handed - continuous) < 1e-7, (handed, continuous)
    assert abs(handed - 1.0) < 1e-4, handed  # the loop's slowest (flexible) mode, barely damped or growing


def test_plant_integrates_a_full_speed_gain_matrix(dyn):
    """CoupledArm with G full: the same as integrating tau = u_k + G (theta_dot - theta_dot_k) directly."""
    rng = np.random.default_rng(3)
    nt, nq = dyn.nt, dyn.nq
    beta, tau = static_equilibrium(dyn, THETA0)
    x = np.concatenate([THETA0, beta, rng.normal(size=nq) * 0.1])
    G = -np.array([[13.34, 4.16], [4.16, 6.0]])
    arm = CoupledArm(dyn, "rk4", 2e-5)
    got = arm.advance(0.0, x, H, tau, G.ravel(), np.zeros(nt), np.zeros(nt))
    thd0 = x[nq:nq + nt].copy()

    def f(t, xx):
        return dyn.state_derivative(xx, tau=tau + G @ (xx[nq:nq + nt] - thd0))

    want = Stepper(f, "rk4", 2e-5).advance(0.0, x, H)
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)
    diag = arm.advance(0.0, x, H, tau, np.diag(G), np.zeros(nt), np.zeros(nt))
    assert np.max(np.abs(diag - got)) > 1e-6  # the off-diagonal gains act


# ------------------------------------------------------------------------------------------- FMU path
@pytest.fixture(scope="module")
def build_dir(scenario_fmus):
    return scenario_fmus


@pytest.mark.parametrize("name", CASES)
def test_cosim_at_1ms_equals_the_reference(build_dir, name):
    from tests.harness.test_cosim_vs_reference import _compare

    prepared, result, ref, dev, motion = _compare(name, 0.1, build_dir)
    assert prepared.scenario.base_step == H
    assert motion > 1e-3
    assert dev < 1e-8, dev


# the runs at 1 ms over 1 s against the continuous reference, and over the paper's duration (slow):
# tests/harness/test_flexible_readings.py


def test_the_desired_tip_path_itself_bows_off_the_line_so_fig3_is_judged_against_it():
    """The eq-28 joint path is a quintic in joint space: its rigid tip leaves the straight line by ~6.5 cm, so
    a perfectly tracking tip is that far from the line and only the error from the desired path measures a
    controller (CED-Fig3, harness.studies.claim_evaluators.ced_fig3)."""
    from controllers.trajectory import table_trajectory
    from fmus.catalog import desired_tip, task_line
    from harness.runs.summary import tip_path_error
    from harness.studies.claim_evaluators import ced_fig3

    traj, _ = table_trajectory("twolink")
    refs = np.array([traj.evaluate(t)[0] for t in np.linspace(0.0, traj.t_final, 401)])
    tip = desired_tip("twolink-rigid", refs)
    bow = float(np.max(np.abs(task_line("twolink-rigid").distance(tip[:, 0], tip[:, 1]))))
    assert 0.05 < bow < 0.08, bow
    assert np.max(tip_path_error("twolink-rigid", refs, tip[:, :2])) < 1e-12

    class Runs:  # perfect tracking for both controllers: as far from the line as the path, zero path error
        def summary(self, name):
            return {"max_tip_path_error_m": 0.0, "rms_tip_path_error_m": 0.0, "max_tip_line_deviation_m": bow}

    assert ced_fig3(Runs()).verdict == "agrees"
