"""The flexible two-link study re-posed (issue 15 item 3, issue 14): the readings the paper leaves open and the
1 ms exchange on the L-stable plant integrator.

* static start (plant parameter ``static_start``, Mishra Sec. IV "The joints start from rest"): the arm held
  at theta0 by the static torque starts with zero acceleration, on the plant FMU too;
* gravity readings (``gravity_reading``): "joints" puts the rigid arm's gravity on the joint rows and none on
  the modal rows, so the arm does not sag; bad codes are refused naming the parameter;
* sdirk2 with the analytic linear-part Jacobian gives the state of the difference-Jacobian iteration;
* through the FMUs at a 1 ms exchange (sdirk2, one step per exchange) the first second agrees with the
  continuous reference (harness.reference.continuous, BDF) and stays bounded; the paper's whole duration is
  the slow tests at the end.
"""
from __future__ import annotations

import numpy as np
import pytest

from plant.analysis import static_equilibrium
from plant.coupling import CoupledArm
from plant.dynamics import Dynamics
from plant.presets import preset
from tests.harness.test_scenarios import scenario_fmus  # noqa: F401  (shared session fixture)

THETA0 = np.radians([30.0, 30.0])  # eq 28 at t = 0
CASES = ("twolink-flexible-ced", "twolink-flexible-ctc")


@pytest.fixture(scope="module")
def dyn():
    return Dynamics(preset("twolink-flexible"))


@pytest.fixture(scope="module")
def joints():
    return Dynamics(preset("twolink-flexible"), gravity_reading="joints")


def test_static_start_has_zero_initial_acceleration(dyn):
    beta, tau = static_equilibrium(dyn, THETA0)
    q = np.concatenate([THETA0, beta])
    qdd = dyn.forward_dynamics(q, np.zeros(dyn.nq), tau=tau)
    assert np.max(np.abs(beta)) > 0.1  # a real sag: the test is not trivial
    assert np.max(np.abs(qdd)) < 1e-8, qdd
    # undeflected, the same torque accelerates the links: what the release swing comes from
    still = dyn.forward_dynamics(np.concatenate([THETA0, 0 * beta]), np.zeros(dyn.nq), tau=tau)
    assert np.max(np.abs(still[2:])) > 1.0


def test_gravity_on_the_joints_only_is_the_rigid_arms_gravity(dyn, joints):
    rng = np.random.default_rng(5)
    q = np.concatenate([THETA0, rng.normal(size=dyn.nb) * 0.05])
    zero = np.zeros(dyn.nq)
    g = joints.nonlinear_effects(q, zero)
    rigid = dyn.nonlinear_effects(np.concatenate([THETA0, np.zeros(dyn.nb)]), zero)
    np.testing.assert_allclose(g[:2], rigid[:2], rtol=1e-12)
    assert np.max(np.abs(g[2:])) < 1e-12
    # the velocity terms are untouched: the difference of the readings is gravity alone
    qd = rng.normal(size=dyn.nq)
    np.testing.assert_allclose(joints.nonlinear_effects(q, qd) - g, dyn.nonlinear_effects(q, qd)
                               - dyn.nonlinear_effects(q, zero), atol=1e-12)
    beta, _ = static_equilibrium(joints, THETA0)
    assert np.max(np.abs(beta)) < 1e-12  # no sag without gravity on the links
    # and it is the gradient of the reading's potential energy (rigid arm's gravity + springs): a conservative
    # field, so energy() is still conserved by the free arm
    K = dyn.model.K
    grad = np.array([(joints.potential_energy(q + e) - joints.potential_energy(q - e)) / 2e-6
                     for e in np.eye(dyn.nq) * 1e-6])
    np.testing.assert_allclose(grad, g + np.concatenate([np.zeros(2), K @ q[2:]]), rtol=1e-6, atol=1e-8)


def test_an_unknown_gravity_reading_is_refused_by_name():
    with pytest.raises(ValueError, match="gravity_reading"):
        Dynamics(preset("twolink-flexible"), gravity_reading="links")


def test_sdirk2_with_the_linear_part_jacobian_gives_the_difference_jacobians_state(dyn):
    beta, tau = static_equilibrium(dyn, THETA0)
    x = np.concatenate([THETA0, beta, np.full(dyn.nq, 0.1)])
    G = -np.array([[13.34, 4.16], [4.17, 5.05]]).ravel()
    arm = CoupledArm(dyn, "sdirk2", 1e-3)
    plain = CoupledArm(dyn, "sdirk2", 1e-3)
    plain._jacobian = lambda *a: None  # the difference Jacobian of plant.integrators
    a, b = x.copy(), x.copy()
    for k in range(50):
        a = arm.advance(k * 1e-3, a, 1e-3, tau, G, np.zeros(2), np.zeros(2))
        b = plain.advance(k * 1e-3, b, 1e-3, tau, G, np.zeros(2), np.zeros(2))
    assert np.max(np.abs(a - x)) > 1e-3  # it moved
    assert np.max(np.abs(a - b)) < 1e-9


# ------------------------------------------------------------------------------------------- FMU path
def test_the_plant_fmu_starts_at_the_static_deflection(scenario_fmus, tmp_path, dyn):
    from harness.runs.run import run_scenario
    from harness.runs.scenarios import load_scenario

    sc = load_scenario("twolink-flexible-ced", ["interface=cs", "duration=0.002", "record_interval=0.001"])
    run_scenario(sc, tmp_path, build_dir=scenario_fmus, quiet=True, plots=False, write_ssp=False)
    with open(tmp_path / "results.csv") as fh:
        head = [h.rsplit(" [", 1)[0] for h in fh.readline().strip().split(",")]
        row = np.array(fh.readline().split(","), dtype=float)
    beta0 = row[[head.index(f"plant.beta[{k}]") for k in range(1, 5)]]
    np.testing.assert_allclose(beta0, static_equilibrium(dyn, THETA0)[0], rtol=0, atol=1e-12)


@pytest.mark.parametrize("name", CASES)
def test_one_second_at_1ms_is_bounded_and_agrees_with_the_continuous_reference(scenario_fmus, name):
    from harness.studies.flexible_study import continuous, cosim, tip_distance

    run = cosim(name, ["duration=1"], scenario_fmus)
    ref = continuous(name, ["duration=1"], scenario_fmus)
    assert run["status"] == "ok" and ref["status"] == "ok", (run["message"], ref["message"])
    assert run["t_end"] == pytest.approx(1.0)
    assert max(run["max_deflection"]) < 0.5
    # the 1 ms sampling of the rest of the law, not the plant's integration (converged in its internal step
    # to < 1e-5 m, docs/flexible-twolink.md): over 2 s 1.7e-5 m (CED) and 4.2e-4 m (CTC) from the continuous loop
    tol = 1e-4 if name.endswith("ced") else 1e-3
    d = tip_distance(run, ref)
    assert d < tol, d
    assert abs(run["max_tip_path_error_m"] - ref["max_tip_path_error_m"]) < tol


# ------------------------------------------------------------------------------------------- the paper's run
@pytest.mark.slow
@pytest.mark.parametrize("name", CASES)
def test_the_papers_duration_at_1ms_and_under_continuous_control_stays_bounded(scenario_fmus, name):
    """The paper's task: t_f = 20 s (Sec. IV, "reach the final orientations at 't = t_f = 20 second'"). The
    scenarios hold 5 s more, in which the CTC loop's flexible fundamental (growing at +0.06 1/s with zero
    structural damping and K_I = Kp Kv) reaches the 0.5 m bound at 23.5 s (docs/flexible-twolink.md)."""
    from harness.studies.flexible_study import continuous, cosim, tip_distance

    run = cosim(name, ["duration=20"], scenario_fmus)
    ref = continuous(name, ["duration=20"], scenario_fmus)
    assert run["status"] == "ok", run["message"]
    assert ref["status"] == "ok", ref["message"]
    assert tip_distance(run, ref) < 1e-3
