"""Computed torque, independent-joint PD/PID and the CED modal controller on the paper's two-link arm.

Source numbers used as expected values: paper (seed 000_ea01299f2bb72db6.txt) Table 1 (L212-L222),
Table 3 (L394-L404), eq 27 (L200). Each closed loop integrates the plant's Dynamics and the controller's
continuous states in one RK4 ODE (the monolithic form, controllers/base.py).
"""
from dataclasses import replace

import numpy as np
import pytest

from controllers.base import Measurement, Reference
from controllers.ced import ced_design_twolink
from controllers.ced_controller import CEDController, twolink_params_from_description
from controllers.ctc import CTCController, rigid_part
from controllers.pid import PDController, PIDController
from controllers.trajectory import Quintic, table_trajectory
from plant.dynamics import Dynamics
from plant.integrators import rk4_step
from plant.motors import DCMotor
from plant.presets import preset

DEG = np.pi / 180.0


def simulate(plant: Dynamics, ctrl, reference, q0, t_end, h, qd0=None, tau_ext=None, every=1):
    """Plant and controller in one RK4 ODE; returns times, plant states, controller states (sampled)."""
    nt, nb, nq = plant.nt, plant.nb, plant.nq
    ns = ctrl.n_states

    def rhs(t, x):
        m = Measurement.from_state(x[: 2 * nq], nt, nb)
        r = reference(t)
        xc = x[2 * nq:]
        out = ctrl.output(t, xc, m, r)
        if out.voltage is not None:
            qdd = plant.forward_dynamics(x[:nq], x[nq:2 * nq], voltage=out.voltage, tau_ext=tau_ext)
        else:
            qdd = plant.forward_dynamics(x[:nq], x[nq:2 * nq], tau=out.u, tau_ext=tau_ext)
        return np.concatenate([x[nq:2 * nq], qdd, ctrl.derivative(t, xc, m, r)])

    x = np.concatenate([q0, np.zeros(nq) if qd0 is None else qd0, ctrl.initial_state()])
    n = int(round(t_end / h))
    ts, xs = [0.0], [x.copy()]
    for k in range(n):
        x = rk4_step(rhs, k * h, x, h)
        assert np.all(np.isfinite(x)), f"closed loop diverged at t = {(k + 1) * h}"
        if (k + 1) % every == 0:
            ts.append((k + 1) * h)
            xs.append(x.copy())
    xs = np.array(xs)
    return np.array(ts), xs[:, : 2 * nq], xs[:, 2 * nq: 2 * nq + ns]


def quintic_reference(quintic: Quintic):
    return lambda t: Reference(*quintic.evaluate(t))


def hold_reference(theta):
    z = np.zeros_like(theta)
    return lambda t: Reference(theta, z, z)


# --------------------------------------------------------------------------------------------- CTC
def _with_real_motors(desc):
    """The two-link arm with lossy motors (D, Kc != 0, K_t != 1): the CTC must cancel D theta' + Kc theta."""
    links = tuple(
        replace(link, actuator=DCMotor(inertia=8e-5, damping=2e-3, resistance=2.0, torque_constant=0.05,
                                       back_emf_constant=0.04, gear_ratio=3.0, shaft_stiffness=0.01))
        for link in desc.links)
    return replace(desc, links=links)


@pytest.mark.parametrize("motors", ["ideal", "lossy"])
def test_ctc_error_is_the_designed_critically_damped_response(motors):
    desc = preset("twolink-rigid")
    if motors == "lossy":
        desc = _with_real_motors(desc)
        assert np.all(Dynamics(desc).model.Dm > 0) and np.all(Dynamics(desc).model.Kc > 0)
    quintic, _ = table_trajectory("twolink")
    kp = np.array([289.0, 121.0])
    ctrl = CTCController(desc, kp)  # Kv = 2 sqrt(Kp) by default (eq 27)
    np.testing.assert_allclose(ctrl.kv, [34.0, 22.0], rtol=1e-12)  # Table 3, CTC column
    e0 = np.array([2.0, -3.0]) * DEG  # e = theta_r - theta at t = 0, e'(0) = 0
    q0 = quintic.start - e0
    ts, xs, _ = simulate(Dynamics(desc), ctrl, quintic_reference(quintic), q0, 1.0, 1e-3, every=10)
    theta_r = quintic.evaluate(ts)[0]
    e = theta_r - xs[:, :2]
    w = np.sqrt(kp)
    expected = e0 * (1.0 + w * ts[:, None]) * np.exp(-w * ts[:, None])  # critically damped, e'(0) = 0
    np.testing.assert_allclose(e, expected, atol=1e-9)
    assert np.max(np.abs(e[-1])) < 2e-5  # 3 deg x 12 exp(-11) on joint 2 at 1 s


def test_ctc_voltage_and_motor_compensation_terms():
    desc = _with_real_motors(preset("twolink-rigid"))
    ctrl = CTCController(desc, [289.0, 121.0])
    dyn = Dynamics(desc)
    th, thd = np.array([0.3, 0.7]), np.array([0.2, -0.4])
    r = Reference(th, thd, np.zeros(2))  # no error: u is the inverse dynamics of the folded model
    out = ctrl.output(0.0, ctrl.xc, Measurement(th, thd, np.zeros(0), np.zeros(0)), r)
    np.testing.assert_allclose(out.u, dyn.inverse_dynamics(th, thd, np.zeros(2), motors=True), rtol=1e-12)
    np.testing.assert_allclose(out.voltage, out.u / dyn.model.Kt, rtol=1e-12)
    no_motor = CTCController(desc, [289.0, 121.0], motors="none")
    out2 = no_motor.output(0.0, no_motor.xc, Measurement(th, thd, np.zeros(0), np.zeros(0)), r)
    assert out2.voltage is None
    np.testing.assert_allclose(out.u - out2.u, dyn.model.Dm * thd + dyn.model.Kc * th, rtol=1e-12)


def test_ctc_uses_the_rigid_part_of_a_compliant_model():
    flex = preset("twolink-flexible")
    ctrl = CTCController(flex, [324.0, 144.0])
    assert ctrl.model_description.n_beta == 0
    # Rigid limit of the assumed-mode links: uniform rods of the same mass (Table 1: 0.0312 kg, 0.5 m).
    rods = [link.body for link in ctrl.model_description.links]
    assert [b.mass for b in rods] == pytest.approx([0.0312, 0.0312], rel=1e-12)
    assert rods[0].com == pytest.approx((0.25, 0.0, 0.0))
    assert rods[0].inertia[2][2] == pytest.approx(0.0312 * 0.5**2 / 12.0, rel=1e-12)
    m = Measurement(np.array([0.5, 0.5]), np.zeros(2), np.full(4, 1e-3), np.zeros(4))
    out = ctrl.output(0.0, ctrl.xc, m, Reference(np.array([0.5, 0.5]), np.zeros(2), np.zeros(2)))
    g = Dynamics(rigid_part(flex)).nonlinear_effects(np.array([0.5, 0.5]), np.zeros(2))
    np.testing.assert_allclose(out.u, g, rtol=1e-12)  # beta is not fed back


def test_ctc_integral_eq31_is_marginal():
    ctrl = CTCController(preset("twolink-rigid"), [289.0, 121.0], KI="eq31")
    assert ctrl.n_states == 2
    poles = ctrl.error_poles()
    # (s + Kv)(s^2 + Kp): one real pole -Kv and an undamped pair +-j sqrt(Kp).
    assert np.max(poles.real) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(np.sort(np.abs(poles.imag).max(axis=1)), np.sort(np.sqrt([289.0, 121.0])))


def test_ctc_validation():
    desc = preset("twolink-rigid")
    with pytest.raises(ValueError, match="Kp"):
        CTCController(desc, [289.0, -1.0])
    with pytest.raises(ValueError, match="KI"):
        CTCController(desc, [289.0, 121.0], KI="eq32")
    with pytest.raises(ValueError, match="motors"):
        CTCController(desc, [289.0, 121.0], motors="split")


# --------------------------------------------------------------------------------------------- PID
def test_pid_rejects_a_step_load_pd_keeps_tau_over_kp():
    desc = preset("twolink-rigid")
    plant = Dynamics(desc)
    # Kv = sqrt(Kp) / 2 makes eq 31's PID (K_I = Kp Kv) critically damped in the massless limit
    # (Kv s^2 + Kp s + Kp Kv); the paper's CTC Kv = 2 sqrt(Kp) would leave a zeta = 1/4 pair here.
    kp, kv = np.array([289.0, 121.0]), np.array([8.5, 5.5])
    theta_r = np.array([30.0, 90.0]) * DEG
    tau_load = np.array([0.4, -0.25])  # constant load torque on both joints from t = 0 (a step)
    ref = hold_reference(theta_r)
    q0 = theta_r.copy()

    pd = PDController(desc, kp, kv, gravity_feedforward="measured")
    assert pd.n_states == 0
    _, xs, _ = simulate(plant, pd, ref, q0, 3.0, 2e-3, tau_ext=tau_load, every=100)
    # At rest: Kp (theta_r - theta) + g(theta) = g(theta) - tau_load  =>  theta - theta_r = tau_load / Kp.
    np.testing.assert_allclose(xs[-1, :2] - theta_r, tau_load / kp, rtol=1e-6)
    assert np.max(np.abs(xs[-1, 2:])) < 1e-8

    pid = PIDController(desc, kp, kv)  # K_I = Kp Kv per joint (eq 31), no gravity feed-forward
    np.testing.assert_allclose(pid.ki, kp * kv)
    _, xs, z = simulate(plant, pid, ref, q0, 3.0, 2e-3, tau_ext=tau_load, every=100)
    assert np.max(np.abs(xs[-1, :2] - theta_r)) < 1e-8  # load and gravity both rejected
    # The integral state holds the whole static load: KI z = g(theta_r) - tau_load.
    g = plant.nonlinear_effects(theta_r, np.zeros(2))
    np.testing.assert_allclose(pid.ki * z[-1], g - tau_load, rtol=1e-6)


def test_pid_voltage_clipping():
    desc = _with_real_motors(preset("twolink-rigid"))
    pid = PIDController(desc, [289.0, 121.0], [34.0, 22.0], voltage_limit=2.0)
    m = Measurement(np.zeros(2), np.zeros(2), np.zeros(0), np.zeros(0))
    out = pid.output(0.0, pid.xc, m, Reference(np.array([1.0, -1.0]), np.zeros(2), np.zeros(2)))
    raw = out.u / Dynamics(desc).model.Kt
    assert np.all(np.abs(raw) > 2.0)  # the law asks for more than the limit ...
    np.testing.assert_allclose(out.voltage, 2.0 * np.sign(raw))  # ... and the output is clipped


# --------------------------------------------------------------------------------------------- CED
TABLE3_KP = np.array([[289.0, 0.1156], [0.1156, 121.0]])
TABLE3_KV = {0.0: np.array([[12.5539, 3.8761], [3.8809, 4.6529]]),
             0.1: np.array([[12.8466, 4.1178], [4.1223, 4.5648]])}


def test_ced_parameters_read_from_the_description():
    p = twolink_params_from_description(preset("twolink-rigid"))
    table1 = dict(L1=0.5, L2=0.5, m1=0.0312, m2=0.0312, Ih1=8e-5, Ih2=8e-5, Mp=0.2, mh2=0.0)
    for key, value in table1.items():
        assert p[key] == pytest.approx(value, rel=1e-12), key
    pf = twolink_params_from_description(preset("twolink-flexible"))
    for key, value in table1.items():
        assert pf[key] == pytest.approx(value, rel=1e-12), key
    with pytest.raises(ValueError, match="inertia"):
        twolink_params_from_description(preset("twolink-rigid", hub_inertia="body"))


@pytest.mark.parametrize("theta_2e", [0.0, 0.1])
def test_ced_gains_match_the_design_and_table3(theta_2e):
    ctrl = CEDController(preset("twolink-rigid"), theta_2e=theta_2e)
    design = ced_design_twolink((289.0, 121.0), theta_2e=theta_2e)
    np.testing.assert_allclose(ctrl.Kp, design.Kp, rtol=1e-12)
    np.testing.assert_allclose(ctrl.Kv, design.Kv, rtol=1e-12)
    assert ctrl.t_design == pytest.approx(10.0)
    np.testing.assert_allclose(ctrl.Kp, TABLE3_KP, rtol=1e-3)
    np.testing.assert_allclose(ctrl.Kv, TABLE3_KV[theta_2e], rtol=5e-3)
    phys = CEDController(preset("twolink-rigid"), theta_2e=theta_2e, convention="physical")
    np.testing.assert_allclose(phys.G_e, 9.81 * ctrl.G_e, rtol=1e-12)
    assert phys.coriolis == "standard"


def test_ced_gains_of_the_flexible_arm_table4():
    # Paper Sec. V designs the flexible arm with the Table-1 parameters: Table 4, first row of Kv.
    ctrl = CEDController(preset("twolink-flexible"), Kp_diag=(324.0, 144.0))
    np.testing.assert_allclose(ctrl.Kp, [[324.0, 0.1156], [0.1156, 144.0]], rtol=1e-3)
    np.testing.assert_allclose(ctrl.Kv[0], [13.3406, 4.1638], rtol=1e-3)


def test_ced_output_is_eq8():
    ctrl = CEDController(preset("twolink-rigid"), pid=True)
    e, ed, z = np.array([0.01, -0.02]), np.array([0.1, 0.05]), np.array([1e-3, 2e-3])
    th = np.array([0.5, 1.0])
    m = Measurement(th - e, -ed, np.zeros(0), np.zeros(0))
    out = ctrl.output(0.0, z, m, Reference(th, np.zeros(2), np.zeros(2)))
    np.testing.assert_allclose(out.u, ctrl.Kv @ ed + ctrl.Kp @ e + ctrl.KI @ z, rtol=1e-12)
    np.testing.assert_allclose(np.diag(ctrl.KI), np.diag(ctrl.Kp) * np.diag(ctrl.Kv))  # eq 31 per joint
    np.testing.assert_allclose(out.voltage, out.u)  # ideal direct-drive motors, K_t = 1


@pytest.mark.parametrize("pid", [False, True])
def test_ced_closed_loop_is_stable_on_the_rigid_arm(pid):
    desc = preset("twolink-rigid")
    quintic, theta0 = table_trajectory("twolink")
    ctrl = CEDController(desc, quintic, pid=pid)
    plant = Dynamics(desc)
    q0 = theta0 + np.array([1.0, -1.0]) * DEG  # start off the reference
    # RK4 needs h < 4.5 ms: at the start pose the loop has a real pole near -607 1/s.
    ts, xs, z = simulate(plant, ctrl, quintic_reference(quintic), q0, 24.0, 4e-3, every=25)
    e = quintic.evaluate(ts)[0] - xs[:, :2]
    assert np.max(np.abs(e)) < 2.0 * DEG  # bounded tracking error over the whole motion
    assert np.max(np.abs(xs[-1, 2:])) < 1e-6  # at rest at the end
    if pid:
        assert np.max(np.abs(e[-1])) < 1e-6  # integral action removes the static error
    else:
        # Paper eq 8 has no feed-forward: at rest Kp e = g(theta_f - e). Solve it and compare.
        theta_f = quintic.end
        e_ss = np.zeros(2)
        for _ in range(50):
            e_ss = np.linalg.solve(ctrl.Kp, plant.nonlinear_effects(theta_f - e_ss, np.zeros(2)))
        np.testing.assert_allclose(e[-1], e_ss, rtol=1e-5)
        assert np.max(np.abs(e_ss)) > 0.1 * DEG  # a visible lag: gravity is not fed forward


def test_ced_inverse_dynamics_feedforward_cancels_the_forcing():
    desc = preset("twolink-rigid")
    quintic, theta0 = table_trajectory("twolink")
    ctrl = CEDController(desc, quintic, feedforward="inverse_dynamics")
    # On the reference, with no error, the law outputs exactly tau_d (eq 6b), so the arm stays on it.
    t = 7.0
    r = Reference(*quintic.evaluate(t))
    out = ctrl.output(t, ctrl.xc, Measurement(r.theta, r.theta_dot, np.zeros(0), np.zeros(0)), r)
    np.testing.assert_allclose(out.u, Dynamics(desc).inverse_dynamics(r.theta, r.theta_dot, r.theta_ddot),
                               rtol=1e-12)
    ts, xs, _ = simulate(Dynamics(desc), ctrl, quintic_reference(quintic), theta0, 4.0, 4e-3, every=25)
    e = quintic.evaluate(ts)[0] - xs[:, :2]
    assert np.max(np.abs(e)) < 1e-5
