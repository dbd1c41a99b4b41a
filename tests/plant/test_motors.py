"""DC-motor model (plant/motors.py): eqs 3.52-3.59 of the report, reference models-ch2-4 §2.4."""
from dataclasses import asdict

import numpy as np
import pytest

from plant.errors import DescriptionError
from plant.integrators import integrate
from plant.motors import DCMotor, MotorBank

# Table 5.3 (reference controllers-ch5 §10.3) under reading A of ambiguity A4 (K_t in N m/A, K_v in V s/rad).
T3776_A = dict(
    inertia=np.array([4.2, 2.1, 2.1, 1.3, 1.3, 0.8]) * 1e-3,
    damping=np.array([0.4, 0.4, 0.3, 0.4, 0.3, 0.3]),
    resistance=np.full(6, 0.8),
    torque_constant=np.array([20.0, 20, 14, 11, 8, 8]),
    back_emf_constant=np.array([0.5, 0.5, 0.4, 0.3, 0.3, 0.2]),
    gear_ratio=np.array([100.0, 100, 100, 80, 30, 10]),
)


def make_bank(table=T3776_A, **per_motor):
    """A bank from column arrays; extra keyword arrays (inductance, ...) are per-motor too."""
    cols = {**table, **per_motor}
    n = len(next(iter(cols.values())))
    return MotorBank(DCMotor(**{k: (v[j] if np.ndim(v) else v) for k, v in cols.items()}, name=f"m{j + 1}")
                     for j in range(n))


def mixed_bank():
    """Six motors, some with inductance, shaft springs and a voltage limit: exercises every branch."""
    return make_bank(inductance=np.array([0.0, 2e-3, 0.0, 1e-3, 5e-4, 0.0]),
                     shaft_stiffness=np.array([0.0, 0.0, 3.0, 1.0, 0.0, 0.5]))


# ------------------------------------------------------------------------------------ eq 3.56 matrices
def test_reflected_matrices_reading_A():
    c = T3776_A
    bank = make_bank()
    n2 = c["gear_ratio"] ** 2
    np.testing.assert_allclose(bank.J, n2 * c["inertia"], rtol=1e-14)
    np.testing.assert_allclose(
        bank.D, n2 * c["damping"] + n2 * c["back_emf_constant"] * c["torque_constant"] / c["resistance"],
        rtol=1e-14)
    np.testing.assert_array_equal(bank.Kc, np.zeros(6))
    np.testing.assert_allclose(bank.Kt, c["torque_constant"] * c["gear_ratio"] / c["resistance"], rtol=1e-14)
    # the per-motor properties are the same numbers
    for j, m in enumerate(bank.motors):
        assert m.reflected_inertia == pytest.approx(bank.J[j], rel=1e-14)
        assert m.reflected_damping == pytest.approx(bank.D[j], rel=1e-14)
        assert m.voltage_gain == pytest.approx(bank.Kt[j], rel=1e-14)
        assert m.reflected_stiffness == 0.0


def test_reflected_matrices_against_reference_derived_table():
    """Cross-check with the [derived] table of the reference notes (§10.3), as printed there (rounded)."""
    bank = make_bank()
    np.testing.assert_allclose(bank.J, [42, 21, 21, 8.32, 1.17, 0.08], rtol=1e-12)
    np.testing.assert_allclose(bank.D, [129000, 129000, 73000, 28960, 2970, 230], rtol=1e-12)
    np.testing.assert_allclose(bank.Kt, [2500, 2500, 1750, 1100, 300, 100], rtol=1e-12)


def test_reflected_stiffness_is_n_squared_s():
    s = np.array([0.0, 1.5, 0.0, 2.0, 0.25, 7.0])
    bank = make_bank(shaft_stiffness=s)
    np.testing.assert_allclose(bank.Kc, T3776_A["gear_ratio"] ** 2 * s, rtol=1e-14)
    np.testing.assert_allclose(bank.torque_angle_derivative(), -bank.Kc)


def test_swapped_reading_keeps_damping_and_changes_voltage_scale():
    """Ambiguity A4: D uses K_v K_t only, so reading B (labels as printed) gives the same D; K_t,eff changes."""
    a = make_bank()
    swapped = dict(T3776_A, torque_constant=T3776_A["back_emf_constant"],
                   back_emf_constant=T3776_A["torque_constant"])
    b = make_bank(swapped)
    np.testing.assert_allclose(b.D, a.D, rtol=1e-14)
    np.testing.assert_allclose(b.Kt / a.Kt, T3776_A["back_emf_constant"] / T3776_A["torque_constant"])


def test_voltage_torque_conversion_eq_359():
    bank = make_bank()
    u = np.array([5e3, -2e3, 700.0, 10.0, -3.0, 1.0])
    volts = bank.voltage_from_torque(u)
    np.testing.assert_allclose(volts, u * T3776_A["resistance"] / (T3776_A["torque_constant"] * T3776_A["gear_ratio"]))
    np.testing.assert_allclose(bank.torque_from_voltage(volts), u, rtol=1e-14)


# ------------------------------------------------------------------------- the standalone motor model
def test_reduced_torque_is_eq_354_without_the_inertia_term():
    """L = 0: tau = K_t u' - D theta_dot - K_c theta, the right side of eq 3.54 minus the rotor inertia."""
    bank = make_bank(shaft_stiffness=np.array([0.0, 1.0, 2.0, 0.0, 3.0, 0.5]))
    rng = np.random.default_rng(1)
    volts, theta, theta_dot = rng.normal(0, 20, 6), rng.normal(0, 1, 6), rng.normal(0, 0.5, 6)
    assert bank.n_states == 0
    np.testing.assert_allclose(bank.torque(volts, theta, theta_dot),
                               bank.Kt * volts - bank.D * theta_dot - bank.Kc * theta, rtol=1e-12, atol=1e-9)
    c = T3776_A
    np.testing.assert_allclose(bank.current(volts, theta_dot),
                               (volts - c["back_emf_constant"] * c["gear_ratio"] * theta_dot) / c["resistance"])


def test_inductive_motors_carry_the_current_as_state():
    bank = mixed_bank()
    assert bank.n_states == 3
    np.testing.assert_array_equal(bank.inductive, [1, 3, 4])
    rng = np.random.default_rng(2)
    volts, theta_dot, state = rng.normal(0, 20, 6), rng.normal(0, 0.5, 6), rng.normal(0, 10, 3)
    i = bank.current(volts, theta_dot, state)
    np.testing.assert_array_equal(i[bank.inductive], state)
    c = T3776_A
    L = np.array([2e-3, 1e-3, 5e-4])
    k = bank.inductive
    expected = (volts[k] - c["resistance"][k] * state - c["back_emf_constant"][k] * c["gear_ratio"][k] * theta_dot[k]) / L
    np.testing.assert_allclose(bank.state_derivative(volts, theta_dot, state), expected, rtol=1e-13)
    # steady initial current makes di/dt vanish (eq 3.52 at rest on the slow manifold)
    x0 = bank.initial_state(volts, theta_dot)
    np.testing.assert_allclose(bank.state_derivative(volts, theta_dot, x0), 0.0, atol=1e-9)
    np.testing.assert_array_equal(bank.initial_state(), np.zeros(3))
    with pytest.raises(ValueError, match="3 current state"):
        bank.current(volts, theta_dot)


def test_batched_evaluation_matches_pointwise():
    bank = mixed_bank()
    rng = np.random.default_rng(3)
    volts, theta, theta_dot = rng.normal(0, 20, (5, 6)), rng.normal(0, 1, (5, 6)), rng.normal(0, 1, (5, 6))
    state = rng.normal(0, 5, (5, 3))
    tau = bank.torque(volts, theta, theta_dot, state)
    didt = bank.state_derivative(volts, theta_dot, state)
    for r in range(5):
        np.testing.assert_allclose(tau[r], bank.torque(volts[r], theta[r], theta_dot[r], state[r]))
        np.testing.assert_allclose(didt[r], bank.state_derivative(volts[r], theta_dot[r], state[r]))


def test_power_balance_instantaneous():
    """u' i = R i^2 + K_v N theta_dot i + L i di/dt (eq 3.52 times i), and the mechanical side
    tau theta_dot = N K_t i theta_dot - N^2 D_m theta_dot^2 - N^2 S theta theta_dot (eq 3.53 times N theta_dot,
    rotor inertia excluded), at random states of a bank with inductive and algebraic motors."""
    bank = mixed_bank()
    c = dict(T3776_A, inductance=np.array([0.0, 2e-3, 0.0, 1e-3, 5e-4, 0.0]),
             shaft_stiffness=np.array([0.0, 0.0, 3.0, 1.0, 0.0, 0.5]))
    rng = np.random.default_rng(4)
    for _ in range(20):
        volts, theta, theta_dot = rng.normal(0, 30, 6), rng.normal(0, 1, 6), rng.normal(0, 0.5, 6)
        state = rng.normal(0, 10, 3)
        i = bank.current(volts, theta_dot, state)
        didt = np.zeros(6)
        didt[bank.inductive] = bank.state_derivative(volts, theta_dot, state)
        electrical_in = volts * i
        resistive = c["resistance"] * i**2
        back_emf = c["back_emf_constant"] * c["gear_ratio"] * theta_dot * i
        magnetic = c["inductance"] * i * didt
        np.testing.assert_allclose(electrical_in, resistive + back_emf + magnetic, rtol=1e-10, atol=1e-8)

        tau = bank.torque(volts, theta, theta_dot, state)
        n = c["gear_ratio"]
        mechanical = (n * c["torque_constant"] * i * theta_dot - n**2 * c["damping"] * theta_dot**2
                      - n**2 * c["shaft_stiffness"] * theta * theta_dot)
        np.testing.assert_allclose(tau * theta_dot, mechanical, rtol=1e-10, atol=1e-8)


def test_power_balance_over_a_trajectory():
    """Integrated along a simulated run of an inductive motor driving an inertia: the electrical energy in
    equals resistive heat + back-EMF work + the change of magnetic energy L i^2 / 2. This checks that the
    current state the model integrates is the current whose energy the inductor stores."""
    motor = DCMotor(inertia=2.1e-3, damping=0.4, resistance=0.8, torque_constant=20, back_emf_constant=0.5,
                    gear_ratio=100, inductance=5e-3)
    bank = MotorBank([motor])
    load = 20.0
    jt = load + bank.J[0]

    def volts(t):
        return np.array([40.0 * np.sin(30.0 * t) + 10.0])

    def rhs(t, x):
        theta, w, i = x[0:1], x[1:2], x[2:3]
        u = volts(t)
        cur = bank.current(u, w, i)
        return np.concatenate([w, bank.torque(u, theta, w, i) / jt, bank.state_derivative(u, w, i),
                               u * cur,                                   # electrical energy in
                               motor.resistance * cur**2,                 # resistive heat
                               motor.back_emf_constant * motor.gear_ratio * w * cur])  # back-EMF work

    t, x = integrate(rhs, np.zeros(6), 0.0, 0.2, 1e-4, method="rk4")
    i_end = x[-1, 2]
    stored = 0.5 * motor.inductance * i_end**2
    e_in, heat, emf = x[-1, 3:]
    assert e_in > 1.0  # a real test: energy did flow
    assert e_in == pytest.approx(heat + emf + stored, rel=1e-8)


def test_reduced_form_is_the_zero_inductance_limit():
    """Eq 3.54 (L = 0) is the L -> 0 limit of the third-order model (3.52 + 3.53): one T3-776 joint-1 motor
    driving a pure inertia I_L, (I_L + N^2 J_m) theta_ddot = tau, simulated with the implicit integrator
    (the electrical pole -R/L = -8e6 1/s at h ~ 1e-5 s) against the closed-form first-order speed response.
    The deviation must be below 1e-4 at L = 1e-7 H and shrink in proportion to L."""
    base = {k: v[0] for k, v in T3776_A.items()}
    load, volts = 100.0, 10.0

    def deviation(inductance):
        bank = MotorBank([DCMotor(**base, inductance=inductance)])
        jt = load + bank.J[0]
        tau_m = jt / bank.D[0]                      # mechanical time constant of eq 3.54
        w_inf = bank.Kt[0] * volts / bank.D[0]      # final speed of eq 3.54

        def rhs(t, x):
            theta, w, i = x[0:1], x[1:2], x[2:]
            return np.concatenate([w, bank.torque([volts], theta, w, i) / jt, bank.state_derivative([volts], w, i)])

        h = tau_m / 100
        n = 500
        x0 = np.concatenate([[0.0, 0.0], bank.initial_state([volts], [0.0])])
        t, x = integrate(rhs, x0, 0.0, n * h, h, method="sdirk2")
        w_exact = w_inf * -np.expm1(-t / tau_m)
        theta_exact = w_inf * (t + tau_m * np.expm1(-t / tau_m))
        return (np.max(np.abs(x[:, 1] - w_exact)) / w_inf,
                np.max(np.abs(x[:, 0] - theta_exact)) / theta_exact[-1])

    dev_small = deviation(1e-7)
    dev_large = deviation(1e-6)
    assert max(dev_small) < 1e-4
    # first order in L: ten times the inductance, about ten times the deviation
    for small, large in zip(dev_small, dev_large):
        assert 8.0 < large / small < 12.0


def test_torque_speed_derivative():
    bank = mixed_bank()
    rng = np.random.default_rng(5)
    volts, theta, theta_dot, state = rng.normal(0, 20, 6), rng.normal(0, 1, 6), rng.normal(0, 1, 6), rng.normal(0, 5, 3)
    eps = 1e-6
    fd = (bank.torque(volts, theta, theta_dot + eps, state) - bank.torque(volts, theta, theta_dot - eps, state)) / (2 * eps)
    np.testing.assert_allclose(bank.torque_speed_derivative(), fd, rtol=1e-7)
    c = T3776_A
    n2 = c["gear_ratio"] ** 2
    algebraic = np.setdiff1d(np.arange(6), bank.inductive)
    np.testing.assert_allclose(bank.torque_speed_derivative()[algebraic], -bank.D[algebraic])
    np.testing.assert_allclose(bank.torque_speed_derivative()[bank.inductive], -n2[bank.inductive] * c["damping"][bank.inductive])

    # Over an interval h the current responds to a held speed: compare with the exact solution of eq 3.52.
    h = 1e-3
    k = bank.inductive
    L = np.array([2e-3, 1e-3, 5e-4])
    r, kv, kt, n = c["resistance"][k], c["back_emf_constant"][k], c["torque_constant"][k], c["gear_ratio"][k]

    def torque_after(w):
        i_ss = (volts[k] - kv * n * w) / r
        i_h = i_ss + (state - i_ss) * np.exp(-h * r / L)
        return n * kt * i_h - n**2 * c["damping"][k] * w

    fd_h = (torque_after(theta_dot[k] + eps) - torque_after(theta_dot[k] - eps)) / (2 * eps)
    np.testing.assert_allclose(bank.torque_speed_derivative(h)[k], fd_h, rtol=1e-6)
    # a long interval recovers the L = 0 damping
    np.testing.assert_allclose(bank.torque_speed_derivative(10.0), -bank.D, rtol=1e-12)


def test_voltage_limit_clips_the_input():
    bank = make_bank(voltage_limit=50.0)
    theta, theta_dot = np.zeros(6), np.full(6, 0.1)
    over = np.array([80.0, -200.0, 50.0, 10.0, -49.0, 1e4])
    clipped = bank.clip_voltage(over)
    np.testing.assert_array_equal(clipped, np.clip(over, -50, 50))
    np.testing.assert_allclose(bank.torque(over, theta, theta_dot), bank.torque(clipped, theta, theta_dot))
    assert not np.allclose(bank.torque(over, theta, theta_dot), make_bank().torque(over, theta, theta_dot))
    # unlimited motors leave the voltage alone
    np.testing.assert_array_equal(make_bank().clip_voltage(over), over)


# ---------------------------------------------------------------------------------------- validation
GOOD = dict(inertia=1e-3, damping=0.1, resistance=0.8, torque_constant=2.0, back_emf_constant=0.5,
            gear_ratio=50.0)

BAD_VALUES = [
    ("resistance", 0.0), ("resistance", -1), ("torque_constant", 0.0), ("torque_constant", -2.0),
    ("gear_ratio", 0), ("gear_ratio", -10.0), ("inertia", -1e-3), ("damping", -0.1),
    ("back_emf_constant", -0.5), ("inductance", -1e-3), ("shaft_stiffness", -1.0),
    ("voltage_limit", 0.0), ("voltage_limit", -5.0),
    ("inertia", float("nan")), ("damping", float("inf")), ("resistance", float("-inf")),
    ("inductance", float("nan")), ("voltage_limit", float("nan")), ("gear_ratio", "ten"), ("damping", None),
    ("resistance", True),
]


@pytest.mark.parametrize("field,value", BAD_VALUES)
def test_bad_values_raise_description_error_naming_the_field(field, value):
    with pytest.raises(DescriptionError, match=rf"^j3\.{field} must be"):
        DCMotor(**{**GOOD, field: value}, name="j3")


def test_error_message_format_and_default_name():
    with pytest.raises(DescriptionError) as info:
        DCMotor(**{**GOOD, "resistance": -1})
    assert str(info.value) == "motor.resistance must be > 0, got -1"
    assert isinstance(info.value, ValueError)


def test_valid_values_are_stored_as_floats_and_round_trip():
    m = DCMotor(**{**GOOD, "gear_ratio": 100, "inertia": 0, "voltage_limit": 24}, name="j1")
    assert isinstance(m.gear_ratio, float) and isinstance(m.voltage_limit, float)
    assert DCMotor(**asdict(m)) == m


def test_bank_rejects_empty_and_non_motors():
    with pytest.raises(DescriptionError):
        MotorBank([])
    with pytest.raises(DescriptionError, match=r"motors\[1\]"):
        MotorBank([DCMotor(**GOOD), dict(GOOD)])
