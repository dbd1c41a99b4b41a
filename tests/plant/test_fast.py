"""Pinocchio as an independent oracle and as the optional ``fast`` backend (design §3.2, §5).

* Oracle: on random rigid chains and on chains with joint springs and link springs (translation and rotation,
  i.e. pseudo-prismatic and pseudo-revolute joints), Pinocchio's CRBA and nonlinear effects equal the
  report's influence-coefficient form (:mod:`plant.lagrange`) to 1e-9 relative.
* Backend: ``Dynamics(model, backend="pinocchio")`` (tree terms from Pinocchio, armature and springs from the
  facade) gives the forward dynamics of the ``lagrange`` backend to 1e-10 relative, and so does the kernel's
  own ABA with the reflected rotor inertia as armature.
"""
import numpy as np
import pytest

pin = pytest.importorskip("pinocchio", reason="pin (Pinocchio) not installed: the optional oracle/backend tests "
                                               "are skipped")

from plant import fast, lagrange  # noqa: E402
from plant.description import Body, FlexibleLink, Link, RobotDescription, Spring, axis_angle  # noqa: E402
from plant.dynamics import Dynamics, available_backends  # noqa: E402
from plant.model import Model  # noqa: E402
from plant.motors import DCMotor  # noqa: E402

ORACLE_RTOL = 1e-9
BACKEND_RTOL = 1e-10
UNIT_AXES = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, -1), (-1, 0, 0)]
LUMPED_PRESETS = ["t3776-case1", "t3776-case2", "t3776-case3", "ch6-3link", "ch6-6link", "twolink-rigid"]


# ------------------------------------------------------------------------------------ random chains
def _axis(rng):
    """Half of the axes are (signed) unit axes, so both aligned and rotated Pinocchio joints are exercised."""
    if rng.random() < 0.5:
        return UNIT_AXES[rng.integers(len(UNIT_AXES))]
    v = rng.normal(size=3)
    return tuple(v / np.linalg.norm(v))


def _rotation(rng):
    if rng.random() < 0.25:
        return np.eye(3)
    return axis_angle(rng.normal(size=3), rng.uniform(-np.pi, np.pi))


def _body(rng, scale=1.0):
    A = rng.normal(size=(3, 3)) * 0.3 * scale
    inertia = A @ A.T + 0.02 * scale * np.eye(3)
    return Body(mass=float(rng.uniform(0.5, 3.0)), com=tuple(rng.normal(size=3) * 0.2), inertia=inertia)


def random_chain(seed, n_joints, springs=False, motors=False):
    """A random serial chain with mixed R/P joints, random placements and inertias (and springs, motors)."""
    rng = np.random.default_rng(seed)
    links = []
    for j in range(n_joints):
        link_springs = ()
        joint_spring = None
        if springs:
            if rng.random() < 0.5:
                joint_spring = float(rng.uniform(1e2, 1e4))
            kinds = rng.choice(["translation", "rotation"], size=rng.integers(0, 3))
            # the second spring of a link gets a generic axis: two parallel translation springs with no mass
            # between them would make I* singular
            axes = [_axis(rng), tuple(rng.normal(size=3))]
            link_springs = tuple(Spring(str(k), axes[i], float(rng.uniform(1e2, 1e4)),
                                        tuple(rng.normal(size=3) * 0.3)) for i, k in enumerate(kinds))
        actuator = None
        if motors:
            actuator = DCMotor(inertia=float(rng.uniform(1e-5, 1e-3)), damping=1e-3, resistance=1.0,
                               torque_constant=0.05, back_emf_constant=0.05, gear_ratio=float(rng.uniform(5, 50)))
        links.append(Link(
            joint_type="R" if j == 0 or rng.random() < 0.7 else "P",
            axis=_axis(rng),
            placement_translation=tuple(rng.normal(size=3) * 0.4) if j else (0.0, 0.0, 0.0),
            placement_rotation=_rotation(rng),
            body=_body(rng),
            joint_spring=joint_spring,
            springs=link_springs,
            actuator=actuator,
            tip=tuple(rng.normal(size=3) * 0.3),
        ))
    # a payload after the last link springs keeps every pseudo-joint's inertia positive
    g = rng.normal(size=3)
    return RobotDescription(f"random-{seed}-{n_joints}{'-springs' if springs else ''}", tuple(links),
                            payload=_body(rng, 0.5), gravity=tuple(9.81 * g / np.linalg.norm(g)))


def rel(a, b):
    return float(np.linalg.norm(np.asarray(a) - np.asarray(b)) / max(np.linalg.norm(b), 1e-300))


def states(model, seed, n=3):
    rng = np.random.default_rng(1000 + seed)
    for _ in range(n):
        yield rng.uniform(-np.pi, np.pi, size=model.nq), rng.normal(size=model.nq) * 2.0


CHAINS = ([(s, 2 + s % 7, False) for s in range(14)]
          + [(100 + s, 2 + s % 7, True) for s in range(14)])


def chain_id(c):
    return f"seed{c[0]}-n{c[1]}{'-springs' if c[2] else '-rigid'}"


# --------------------------------------------------------------------------------------- the oracle
@pytest.mark.parametrize("chain", CHAINS, ids=chain_id)
def test_crba_and_nle_equal_lagrange(chain):
    seed, n, springs = chain
    model = Model(random_chain(seed, n, springs=springs))
    assert fast.supports(model)
    kern = fast.PinocchioKernel(model)
    data = model.create_data()
    for q, qd in states(model, seed):
        M_ref = lagrange.mass_matrix(model, data, q)
        f_ref = lagrange.nonlinear_effects(model, data, q, qd)
        M, f = kern.mass_and_nle(q, qd)
        assert rel(M, M_ref) < ORACLE_RTOL
        assert rel(f, f_ref) < ORACLE_RTOL
        assert rel(kern.mass_matrix(q), M_ref) < ORACLE_RTOL
        assert rel(kern.nonlinear_effects(q, qd), f_ref) < ORACLE_RTOL
        np.testing.assert_array_equal(M, M.T)


@pytest.mark.parametrize("chain", CHAINS, ids=chain_id)
def test_forward_dynamics_backend_equals_lagrange(chain):
    seed, n, springs = chain
    model = Model(random_chain(seed, n, springs=springs, motors=True))
    assert np.all(model.armature > 0)
    ref = Dynamics(model, backend="lagrange")
    dyn = Dynamics(model, backend="pinocchio")
    kern = fast.PinocchioKernel(model)
    rng = np.random.default_rng(seed)
    for q, qd in states(model, seed):
        tau = rng.normal(size=model.n_theta) * 5.0
        qdd_ref = ref.forward_dynamics(q, qd, tau=tau)
        assert rel(dyn.forward_dynamics(q, qd, tau=tau), qdd_ref) < BACKEND_RTOL
        volt = rng.normal(size=model.n_theta)
        assert rel(dyn.forward_dynamics(q, qd, voltage=volt), ref.forward_dynamics(q, qd, voltage=volt)) \
            < BACKEND_RTOL
        # the kernel's ABA with the rotor inertia as armature, given the full generalized force
        tau_full = ref.generalized_input(tau=tau) - ref.passive_forces(q, qd)
        assert rel(kern.forward_dynamics(q, qd, tau_full), qdd_ref) < BACKEND_RTOL
        assert rel(dyn.mass_matrix(q), ref.mass_matrix(q)) < BACKEND_RTOL
        qdd = rng.normal(size=model.nq)
        assert rel(dyn.inverse_dynamics(q, qd, qdd), ref.inverse_dynamics(q, qd, qdd)) < BACKEND_RTOL


def test_armature_override():
    model = Model(random_chain(7, 5, springs=True))
    kern = fast.PinocchioKernel(model)
    q, qd = next(states(model, 7))
    tau = np.random.default_rng(3).normal(size=model.nq)
    for arm in (np.linspace(0.1, 0.5, model.n_theta), np.linspace(0.1, 0.9, model.nq)):
        full = np.zeros(model.nq)
        full[: arm.size] = arm
        M, f = kern.mass_and_nle(q, qd)
        expected = np.linalg.solve(M + np.diag(full), tau - f)
        assert rel(kern.forward_dynamics(q, qd, tau, armature=arm), expected) < BACKEND_RTOL
        np.testing.assert_array_equal(kern.armature, full)
    with pytest.raises(ValueError, match="armature"):
        kern.forward_dynamics(q, qd, tau, armature=np.ones(model.nq + 1))


# ------------------------------------------------------------------------------------- structure
def test_backend_is_listed():
    assert fast.available()
    assert "pinocchio" in available_backends()


def test_coordinate_permutation():
    rigid = fast.PinocchioKernel(Model(random_chain(1, 4)))
    assert rigid.identity
    # joint springs come first in beta, so the tree order differs from ours
    sprung = RobotDescription("sprung", (
        Link(body=Body(1.0, (0.3, 0, 0), (0.01, 0.02, 0.02)), joint_spring=1e3, tip=(0.5, 0, 0)),
        Link(placement_translation=(0.5, 0, 0), body=Body(1.0, (0.3, 0, 0), (0.01, 0.02, 0.02)), joint_spring=1e3,
             springs=(Spring("rotation", (0, 1, 0), 1e3, (0.5, 0, 0)),)),
    ), payload=Body(0.3))
    kern = fast.PinocchioKernel(Model(sprung))
    assert not kern.identity
    # tree order: joint 1, its spring (beta 1 = coordinate 2), joint 2, its spring (3), the link spring (4)
    np.testing.assert_array_equal(kern.perm, [0, 2, 1, 3, 4])
    np.testing.assert_array_equal(kern.perm[kern.pos], np.arange(5))


def test_joints_are_aligned():
    """Every joint is an aligned RX/RY/RZ/PX/PY/PZ: unaligned axes are rotated onto z by the placement."""
    kern = fast.PinocchioKernel(Model(random_chain(5, 8, springs=True)))
    names = {kern.pin_model.joints[i].shortname() for i in range(1, kern.pin_model.njoints)}
    assert names <= {f"JointModel{k}{a}" for k in "RP" for a in "XYZ"}


def test_results_are_fresh_arrays():
    model = Model(random_chain(2, 3))
    kern = fast.PinocchioKernel(model)
    q, qd = next(states(model, 2))
    M, f = kern.mass_and_nle(q, qd)
    M0, f0 = M.copy(), f.copy()
    kern.mass_and_nle(q + 0.3, qd)
    np.testing.assert_array_equal(M, M0)
    np.testing.assert_array_equal(f, f0)


def test_assumed_mode_links_are_not_supported():
    flexible = RobotDescription("flex", (
        Link(body=Body(1.0, (0.25, 0, 0), (1e-3, 0.02, 0.02)), tip=(0.5, 0, 0)),
        Link(placement_translation=(0.5, 0, 0),
             flexible=FlexibleLink(length=0.5, mass_per_length=0.4, EI=3.0, n_modes=2)),
    ))
    model = Model(flexible)
    assert not fast.supports(model)
    assert "assumed-mode" in fast.unsupported_reason(model)
    with pytest.raises(ValueError, match="assumed-mode"):
        fast.PinocchioKernel(model)
    with pytest.raises(ValueError, match="assumed-mode"):
        Dynamics(model, backend="pinocchio")


# --------------------------------------------------------------------------------------- presets
@pytest.mark.parametrize("name", LUMPED_PRESETS)
def test_lumped_presets(name):
    presets = pytest.importorskip("plant.presets", reason="plant.presets not available yet")
    try:
        desc = presets.preset(name)
    except (KeyError, ValueError) as exc:
        pytest.skip(f"preset {name!r} not available: {exc}")
    model = Model(desc)
    assert fast.supports(model), fast.unsupported_reason(model)
    kern = fast.PinocchioKernel(model)
    ref = Dynamics(model, backend="lagrange")
    dyn = Dynamics(model, backend="pinocchio")
    data = model.create_data()
    rng = np.random.default_rng(11)
    for q, qd in states(model, 11):
        q = q * 0.5
        M_ref = lagrange.mass_matrix(model, data, q)
        f_ref = lagrange.nonlinear_effects(model, data, q, qd)
        M, f = kern.mass_and_nle(q, qd)
        assert rel(M, M_ref) < ORACLE_RTOL
        assert rel(f, f_ref) < ORACLE_RTOL
        tau = rng.normal(size=model.n_theta) * 100.0
        qdd_ref = ref.forward_dynamics(q, qd, tau=tau)
        assert rel(dyn.forward_dynamics(q, qd, tau=tau), qdd_ref) < BACKEND_RTOL
        tau_full = ref.generalized_input(tau=tau) - ref.passive_forces(q, qd)
        assert rel(kern.forward_dynamics(q, qd, tau_full), qdd_ref) < BACKEND_RTOL


def test_flexible_preset_is_not_supported():
    presets = pytest.importorskip("plant.presets", reason="plant.presets not available yet")
    try:
        desc = presets.preset("twolink-flexible")
    except (KeyError, ValueError) as exc:
        pytest.skip(f"preset 'twolink-flexible' not available: {exc}")
    model = Model(desc)
    assert not fast.supports(model)
    assert "assumed-mode" in fast.unsupported_reason(model)


def _linear_maps(model):
    """The facade's generalized force as A @ [u; q; qd]: joint torque input, and voltage input (eq 3.59)."""
    nt, nq = model.n_theta, model.nq
    A_tau = np.zeros((nq, nt + 2 * nq))
    A_tau[:nt, :nt] = np.eye(nt)
    A_tau[nt:, nt + nt:nt + nq] = -model.K
    A_tau[nt:, nt + nq + nt:] = -model.structural_damping
    A_volt = A_tau.copy()
    A_volt[:nt, :nt] = np.diag(model.Kt)
    A_volt[:nt, nt:nt + nt] = -np.diag(model.Kc)
    A_volt[:nt, nt + nq:nt + nq + nt] = -np.diag(model.Dm)
    return A_tau, A_volt


@pytest.mark.parametrize("chain", CHAINS[::3], ids=chain_id)
def test_linear_forward_dynamics_equals_lagrange(chain):
    seed, n, springs = chain
    model = Model(random_chain(seed, n, springs=springs, motors=True))
    ref = Dynamics(model, backend="lagrange")
    kern = fast.PinocchioKernel(model)
    A_tau, A_volt = _linear_maps(model)
    fd_tau, fd_volt = kern.linear_forward_dynamics(A_tau), kern.linear_forward_dynamics(A_volt)
    rng = np.random.default_rng(seed)
    for q, qd in states(model, seed):
        u = rng.normal(size=model.n_theta)
        assert rel(fd_tau(q, qd, u), ref.forward_dynamics(q, qd, tau=u)) < BACKEND_RTOL
        assert rel(fd_volt(q, qd, u), ref.forward_dynamics(q, qd, voltage=u)) < BACKEND_RTOL
    with pytest.raises(ValueError, match="A must be"):
        kern.linear_forward_dynamics(np.zeros((model.nq, 3)))


@pytest.mark.parametrize("name", LUMPED_PRESETS)
def test_tool_kinematics_equals_the_numpy_tip(name):
    """The plant FMU's tool point on the Pinocchio backend (PinocchioKernel.tool_kinematics) against
    plant.kinematics.tip_position / tip_velocity, at random states."""
    from plant.kinematics import tip_position, tip_velocity
    from plant.presets import preset

    dyn = Dynamics(preset(name), backend="pinocchio")
    model = dyn.model
    tool = dyn.kernel.tool_kinematics(model.tool_segment, model.tool_point)
    rng = np.random.default_rng(7)
    for _ in range(5):
        q, qd = rng.uniform(-1.5, 1.5, dyn.nq), rng.uniform(-2.0, 2.0, dyn.nq)
        p, v = tool(q, qd)
        p_ref, v_ref = tip_position(model, q), tip_velocity(model, q, qd)
        scale = 1.0 + np.max(np.abs(p_ref))
        assert np.max(np.abs(p - p_ref)) < 1e-12 * scale
        assert np.max(np.abs(v - v_ref)) < 1e-12 * (1.0 + np.max(np.abs(v_ref)))


# --- the lean closures against the straightforward forms (speed, issue 17) -----------------------------
LEAN_RTOL = 1e-13  # the same ABA; only the generalized force's sums may be formed in another order


@pytest.mark.parametrize("chain", CHAINS[::3], ids=chain_id)
def test_lean_closures_equal_aba_on_the_explicit_force(chain):
    # linear_forward_dynamics / linear_state_derivative / affine_state_derivative against ABA on the
    # generalized force formed the plain way (A @ [u; q; qd] in our order, then PinocchioKernel.forward_dynamics)
    seed, n, springs = chain
    model = Model(random_chain(seed, n, springs=springs, motors=True))
    kern = fast.PinocchioKernel(model)
    nt, nq = model.n_theta, model.nq
    rng = np.random.default_rng(seed + 1)
    for A in _linear_maps(model):
        fd, sd = kern.linear_forward_dynamics(A), kern.linear_state_derivative(A)
        for q, qd in states(model, seed):
            u = rng.normal(size=nt)
            plain = kern.forward_dynamics(q, qd, A @ np.concatenate((u, q, qd)))
            assert rel(fd(q, qd, u), plain) < LEAN_RTOL
            x = np.concatenate((q, qd))
            got = sd(x, u)
            np.testing.assert_array_equal(got, np.concatenate((qd, fd(q, qd, u))))
            assert got is not sd(x, u)  # fresh arrays
    Ax, b = rng.normal(size=(nq, 2 * nq)), rng.normal(size=nq)
    f = kern.affine_state_derivative(Ax, b)
    for q, qd in states(model, seed):
        x = np.concatenate((q, qd))
        plain = np.concatenate((qd, kern.forward_dynamics(q, qd, Ax @ x + b)))
        assert rel(f(x), plain) < LEAN_RTOL
    with pytest.raises(ValueError, match="A must be"):
        kern.affine_state_derivative(np.zeros((nq, nq)), b)


@pytest.mark.parametrize("name", LUMPED_PRESETS)
def test_facade_lean_paths_equal_its_assemble_and_solve_path(name):
    # Dynamics[pinocchio]: the lean state derivative (voltage and torque input) and the linear torque law's
    # closure against the facade's general path (a zero tau_ext forces I* and f from CRBA/NLE and a solve)
    from plant.presets import preset

    dyn = Dynamics(preset(name), backend="pinocchio")
    nt, nq = dyn.nt, dyn.nq
    rng = np.random.default_rng(23)
    zero = np.zeros(nq)
    for _ in range(10):
        q = rng.uniform(-2, 2, nq)
        q[nt:] *= 1e-3
        qd = rng.normal(size=nq)
        x = np.concatenate((q, qd))
        u = rng.normal(size=nt) * 10
        for kw in (dict(voltage=u), dict(tau=u), {}):
            assert rel(dyn.state_derivative(x, **kw), dyn.state_derivative(x, tau_ext=zero, **kw)) < 1e-12, kw
        tau0, dthd, dth = rng.normal(size=nt) * 100, -rng.uniform(0, 50, nt), -rng.uniform(0, 1e3, nt)
        law = dyn.torque_law_derivative(tau0, dthd, dth)
        tau = tau0 + dthd * qd[:nt] + dth * q[:nt]
        assert rel(law(x), dyn.state_derivative(x, tau=tau, tau_ext=zero)) < 1e-12
    with pytest.raises(ValueError, match="shape"):
        dyn.forward_dynamics(q[:1], qd[:1], tau=u)


@pytest.mark.parametrize("name", LUMPED_PRESETS)
def test_coupled_arm_lean_step_in_pinocchio_order_equals_the_per_step_law(name):
    # plant.coupling's lean step (the torque law's map kept while its gains do not change, RK4 on the state in
    # Pinocchio's order) against the per-step law of Dynamics.torque_law_derivative integrated in our order:
    # the same products summed in another order, so equal to round-off (measured: bitwise on these presets);
    # and a change of the gains between steps is taken (the kept map is rebuilt)
    from plant.coupling import CoupledArm
    from plant.integrators import IntegrationError, rk4_advance
    from plant.presets import preset

    dyn = Dynamics(preset(name), backend="pinocchio")
    nt, nq = dyn.nt, dyn.nq
    arm = CoupledArm(dyn, "rk4", 5e-4)
    rng = np.random.default_rng(5)
    dist = np.zeros(nt)
    for k in range(6):
        q = rng.uniform(-1, 1, nq)
        q[nt:] *= 1e-4
        x = np.concatenate((q, rng.normal(size=nq) * 0.1))
        torque = rng.normal(size=nt) * 100
        if k % 2 == 0:  # new gains every other step
            dthd, dth = -rng.uniform(0, 50, nt), -rng.uniform(0, 1e3, nt)
        tau0 = torque + dist - dthd * x[nq:nq + nt] - dth * x[:nt]
        per_step = rk4_advance(dyn.torque_law_derivative(tau0, dthd, dth), 0.0, x, 1e-3, 5e-4)
        lean = arm.advance(0.0, x, 1e-3, torque, dthd, dth, dist)
        assert rel(lean, per_step) < 1e-14, (k, rel(lean, per_step))
    x[nt] = np.nan  # a non-finite state is reported with the components in our order
    with pytest.raises(IntegrationError, match=rf"components \[.*\b{nt}\b"):
        arm.advance(0.0, x, 1e-3, torque, dthd, dth, dist)


@pytest.mark.parametrize("backend, method", [("pinocchio", "rk4"), ("lagrange", "rk4"), ("lagrange", "sdirk2")])
def test_coupled_arm_running_integrals_ride_on_the_plant_integration(backend, method):
    # CoupledArm.advance_with_integrals (the Ch. 6 regression integrals of the plant FMU): the state is what
    # advance gives (the integrals are extra components, never fed back), and an integrand that is a state
    # component's rate is integrated to that component's own increment (int theta_dot = theta(t) - theta(0)
    # to round-off: the same stages and weights); a constant integrates to the elapsed time
    from plant.coupling import CoupledArm
    from plant.presets import preset

    if backend == "pinocchio":
        pytest.importorskip("pinocchio")
    dyn = Dynamics(preset("ch6-6link"), backend=backend)
    nt, nq = dyn.nt, dyn.nq
    arm = CoupledArm(dyn, method, 5e-4)
    rng = np.random.default_rng(11)
    q = rng.uniform(-1, 1, nq)
    q[nt:] *= 1e-4
    x0 = np.concatenate((q, rng.normal(size=nq) * 0.1))
    torque, dist = rng.normal(size=nt) * 100, np.zeros(nt)
    dthd, dth = -rng.uniform(0, 5e4, nt), -rng.uniform(0, 1e3, nt)

    def integrand(x):
        return np.concatenate((x[nq:], [1.0]))

    x, I = x0.copy(), np.zeros(nq + 1)
    plain = x0.copy()
    for k in range(5):
        plain = arm.advance(k * 1e-3, plain, 1e-3, torque, dthd, dth, dist)
        x, I = arm.advance_with_integrals(k * 1e-3, x, I, 1e-3, integrand, torque, dthd, dth, dist)
    assert np.array_equal(x, plain) if method == "rk4" else rel(x, plain) < 1e-9
    assert rel(I[:nq], x[:nq] - x0[:nq]) < 1e-12, rel(I[:nq], x[:nq] - x0[:nq])
    assert abs(I[-1] - 5e-3) < 1e-15
