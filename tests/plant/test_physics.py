"""Physics oracles for plant/ (design §5): power balance, energy drift, SPD inertia, skew symmetry,
rigid limit of stiff springs. Each compares two independently computed quantities."""
import numpy as np
import pytest

from plant.description import Body, FlexibleLink, Link, RobotDescription, Spring, rot_x, rot_y
from plant.dynamics import Dynamics
from plant.lagrange import coriolis_matrix
from plant.motors import DCMotor

MOTOR = dict(inertia=2e-4, damping=1e-3, resistance=1.0, torque_constant=0.05, back_emf_constant=0.05,
             gear_ratio=20.0)


def spatial_arm(springs=True, motors=True, damping=0.0, payload=True, third="P"):
    """A 3-joint spatial R-R-P (or R-R-R) arm with joint, link (translation and rotation) springs."""
    act = DCMotor(**MOTOR) if motors else None
    l1 = Link(axis=(0, 0, 1), body=Body(2.0, (0.05, 0.02, 0.3), (0.05, 0.06, 0.02)), tip=(0, 0, 0.6),
              joint_spring=800.0 if springs else None, joint_spring_damping=damping, actuator=act)
    l2 = Link(axis=(0, 0, 1), placement_translation=(0, 0, 0.6), placement_rotation=rot_x(np.pi / 2),
              body=Body(1.5, (0.35, 0.01, 0.0), ((0.01, 0.001, 0), (0.001, 0.04, 0.002), (0, 0.002, 0.045))),
              tip=(0.7, 0, 0), actuator=act,
              springs=(Spring("translation", (0, 1, 0), 1e3, (0.7, 0, 0), damping),
                       Spring("rotation", (1, 0, 0), 60.0, (0.7, 0, 0), damping)) if springs else ())
    l3 = Link(joint_type=third, axis=(1, 0, 0), placement_translation=(0.7, 0, 0), placement_rotation=rot_y(0.3),
              body=Body(0.8, (0.2, 0, 0.01), (0.002, 0.01, 0.01)), tip=(0.4, 0, 0), actuator=act,
              springs=(Spring("translation", (0, 0, 1), 1e3, (0.4, 0, 0), damping),) if springs else ())
    return RobotDescription("spatial-3", (l1, l2, l3),
                            payload=Body(0.5, (0.02, 0, 0), (1e-3, 1e-3, 1e-3)) if payload else None)


def flexible_arm(damping=0.0):
    """Planar 2R arm, second link assumed-mode flexible, tip mass; gravity in the plane."""
    l1 = Link(axis=(0, 0, 1), body=Body(1.0, (0.25, 0, 0), (1e-3, 0.02, 0.02)), tip=(0.5, 0, 0))
    l2 = Link(axis=(0, 0, 1), placement_translation=(0.5, 0, 0), tip=(0.5, 0, 0),
              flexible=FlexibleLink(length=0.5, mass_per_length=0.4, EI=3.0, n_modes=2, bending=("y", "z"),
                                    damping=damping))
    return RobotDescription("flex-2", (l1, l2), payload=Body(0.2), gravity=(0, -9.81, 0))


CASES = {
    "spatial": spatial_arm,
    "spatial-rrr": lambda **kw: spatial_arm(third="R", **kw),
    "spatial-rigid": lambda **kw: spatial_arm(springs=False, **kw),
    "flexible": flexible_arm,
}


def random_state(dyn, rng, scale=0.5):
    return rng.normal(size=dyn.nq) * scale, rng.normal(size=dyn.nq)


def energy_rate_along(dyn, q, qd, qdd, motors, h=1e-6):
    """dE/dt = qd' M qdd + 1/2 qd' (dM/dt) qd + dPE/dt, the derivatives along qd by central differences.

    Returns the rate and the size of its largest term (the terms cancel; the check is relative to them).
    Differencing E along (qd, qdd) directly would mix in qdd^2 dM terms whose truncation error swamps the
    test for stiff springs.
    """
    M = dyn.mass_matrix(q)
    Mdot = (dyn.mass_matrix(q + h * qd) - dyn.mass_matrix(q - h * qd)) / (2 * h)
    pe_rate = (dyn.potential_energy(q + h * qd, motors) - dyn.potential_energy(q - h * qd, motors)) / (2 * h)
    terms = np.array([qd @ M @ qdd, 0.5 * qd @ Mdot @ qd, pe_rate])
    return terms.sum(), np.abs(terms).max()


@pytest.mark.parametrize("case", list(CASES))
def test_mass_matrix_spd_and_symmetric(case):
    dyn = Dynamics(CASES[case]())
    rng = np.random.default_rng(1)
    for _ in range(20):
        q, _ = random_state(dyn, rng, scale=1.0)
        M = dyn.mass_matrix(q)
        assert np.allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max())
        assert np.linalg.eigvalsh(M)[0] > 0


@pytest.mark.parametrize("case", list(CASES))
def test_mdot_minus_2c_is_skew(case):
    # the Coriolis factorisation is the Lagrange form's (plant.lagrange.coriolis_matrix): same kernel throughout
    dyn = Dynamics(CASES[case](), backend="lagrange")
    model = dyn.model
    rng = np.random.default_rng(2)
    h = 1e-6
    for _ in range(5):
        q, qd = random_state(dyn, rng)
        Mdot = (dyn.mass_matrix(q + h * qd) - dyn.mass_matrix(q - h * qd)) / (2 * h)
        C = coriolis_matrix(model, model.create_data(), q, qd)
        S = Mdot - 2 * C
        assert np.abs(S + S.T).max() < 1e-6 * max(1.0, np.abs(Mdot).max())
        # and C qd is the velocity part of the nonlinear effects
        f = dyn.nonlinear_effects(q, qd) - dyn.nonlinear_effects(q, np.zeros_like(qd))
        assert np.allclose(C @ qd, f, atol=1e-10 * max(1.0, np.abs(f).max()))


@pytest.mark.parametrize("case,damping", [("spatial", 0.0), ("spatial", 3.0), ("flexible", 0.0), ("flexible", 0.01)])
def test_power_balance_joint_torques(case, damping):
    """dE/dt = qd_theta . v + qd . tau_ext - dissipation (design §5), input = joint-side torques."""
    dyn = Dynamics(CASES[case](damping=damping))
    rng = np.random.default_rng(3)
    for _ in range(10):
        q, qd = random_state(dyn, rng)
        tau = rng.normal(size=dyn.nt) * 5
        ext = rng.normal(size=dyn.nq)
        qdd = dyn.forward_dynamics(q, qd, tau=tau, tau_ext=ext)
        rate, size = energy_rate_along(dyn, q, qd, qdd, motors=False)
        expected = qd[: dyn.nt] @ tau + qd @ ext - dyn.dissipation(qd, motors=False)
        assert abs(rate - expected) < 1e-8 * max(size, 1.0), (rate, expected)


def test_power_balance_folded_motors():
    """With the motors folded in (eq 3.59) the input power is qd_theta . Kt u' and D, Kc act on theta."""
    dyn = Dynamics(spatial_arm())
    rng = np.random.default_rng(4)
    for _ in range(10):
        q, qd = random_state(dyn, rng)
        volts = rng.normal(size=dyn.nt) * 10
        qdd = dyn.forward_dynamics(q, qd, voltage=volts)
        rate, size = energy_rate_along(dyn, q, qd, qdd, motors=True)
        expected = qd[: dyn.nt] @ (dyn.model.Kt * volts) - dyn.dissipation(qd, motors=True)
        assert abs(rate - expected) < 1e-8 * max(size, 1.0)


# Revolute-only arms: a free prismatic joint would slide away under gravity and the test would measure
# the integrator far outside the arm's workspace.
@pytest.mark.parametrize("case,h", [("spatial-rrr", 2.5e-4), ("flexible", 2e-4)])
def test_free_undamped_arm_keeps_energy(case, h):
    """The free undamped compliant arm under gravity keeps its energy to 1e-6 relative over 2 s (RK4)."""
    from plant.integrators import integrate

    dyn = Dynamics(CASES[case]())
    rng = np.random.default_rng(5)
    q0, qd0 = random_state(dyn, rng, scale=0.3)
    # small deflections and rates, the regime the compliant models are written for (report §3.1 item 2)
    q0[dyn.nt:] *= 0.05
    qd0[dyn.nt:] *= 0.05
    qd0 *= 0.5
    x0 = np.concatenate([q0, qd0])
    zero = np.zeros(dyn.nt)
    f = lambda t, x: dyn.state_derivative(x, tau=zero)  # noqa: E731
    ts, xs = integrate(f, x0, 0.0, 2.0, h, method="rk4")
    nq = dyn.nq
    E = np.array([dyn.energy(x[:nq], x[nq:], motors=False) for x in xs[::50]])
    KE = np.array([dyn.kinetic_energy(x[:nq], x[nq:]) for x in xs[::50]])
    scale = max(abs(E[0]), KE.max())
    assert KE.max() > 1e-2 * scale  # it really moved
    assert np.abs(E - E[0]).max() < 1e-6 * scale


def test_stiff_springs_converge_to_rigid_arm_with_rotor_inertia():
    """K -> infinity: theta(t) of the compliant arm approaches the rigid arm with reflected rotor inertia
    (report §4.1, claim C16); the error falls roughly in proportion to 1/K."""
    from plant.integrators import integrate

    def planar(springs_scale=None):
        act = DCMotor(**MOTOR)
        links = (
            Link(axis=(0, 0, 1), body=Body(1.0, (0.3, 0, 0), (1e-3, 0.01, 0.01)), tip=(0.6, 0, 0), actuator=act,
                 joint_spring=None if springs_scale is None else 60.0 * springs_scale),
            Link(axis=(0, 0, 1), placement_translation=(0.6, 0, 0), body=Body(0.6, (0.25, 0, 0), (1e-3, 5e-3, 5e-3)),
                 tip=(0.5, 0, 0), actuator=act, joint_spring=None if springs_scale is None else 40.0 * springs_scale),
        )
        return RobotDescription("planar", links, gravity=(0, -9.81, 0))

    T, h = 0.3, 1e-4
    volts = np.array([2.0, -1.0])

    def run(desc):
        dyn = Dynamics(desc)
        x0 = np.zeros(2 * dyn.nq)
        _, xs = integrate(lambda t, x: dyn.state_derivative(x, voltage=volts), x0, 0.0, T, h, method="rk4")
        return xs[:, :2]

    rigid = run(planar(None))
    errs = [np.abs(run(planar(s)) - rigid).max() for s in (10.0, 100.0, 1000.0)]
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] < 0.05 * errs[0]
    assert np.abs(rigid).max() > 0.05  # the arm moved
