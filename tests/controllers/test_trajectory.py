"""Quintic reference law (report eq 5.70 / paper eq 28), trajectory tables, 2R kinematics (paper eq 29).

Expected numbers are the sources' printed values, written here as test data; the library computes its
own and never contains them as outputs.
"""

import numpy as np
import pytest

from controllers.trajectory import (
    TRAJECTORY_TABLES,
    Quintic,
    fk_2r,
    ik_2r,
    straight_line_task,
    table_trajectory,
)

DEG = np.pi / 180.0


# --- boundary conditions and hold -----------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(TRAJECTORY_TABLES))
def test_boundary_conditions_exact(name):
    q, _ = table_trajectory(name)
    for t_end, target in ((0.0, q.start), (q.tf, q.end)):
        # Per-joint t_f: evaluate each joint at its own end time.
        t_values = np.broadcast_to(t_end, q.tf.shape)
        for k, tk in enumerate(t_values):
            pos, vel, acc = q.evaluate(float(tk))
            assert pos[k] == target[k]
            assert vel[k] == 0.0
            assert acc[k] == 0.0


def test_hold_before_start_and_after_end():
    q = Quintic.from_endpoints([0.1, -0.2, 0.3], [1.0, 0.5, -0.4], [2.0, 3.0, 5.0])
    pos, vel, acc = q.evaluate(np.array([-1.0, 6.0, 100.0]))
    np.testing.assert_array_equal(pos[0], q.start)
    np.testing.assert_array_equal(pos[1], q.end)
    np.testing.assert_array_equal(pos[2], q.end)
    assert not np.any(vel) and not np.any(acc)
    # Joint 1 (t_f = 2 s) is held at t = 2.5 s while joint 3 (t_f = 5 s) is still moving.
    pos, vel, _ = q.evaluate(2.5)
    assert pos[0] == q.end[0] and vel[0] == 0.0
    assert vel[2] != 0.0


def test_derivatives_are_consistent():
    q = Quintic.from_deltas([0.2, -1.0], [1.3, 0.7], [4.0, 2.5])
    t = np.linspace(0.05, 4.5, 400)
    h = 1e-5
    p_plus, v_plus, _ = q.evaluate(t + h)
    p_minus, v_minus, _ = q.evaluate(t - h)
    _, vel, acc = q.evaluate(t)
    np.testing.assert_allclose((p_plus - p_minus) / (2 * h), vel, atol=1e-8)
    np.testing.assert_allclose((v_plus - v_minus) / (2 * h), acc, atol=1e-7)


def test_report_eq_5_70_normalised_polynomial():
    # Eq 5.70 as printed: f = 6 t^5/tf^5 - 15 t^4/tf^4 + 10 t^3/tf^3 (L2678).
    q = Quintic.from_deltas([0.0], [1.0], [8.0])
    t = np.linspace(0.0, 8.0, 33)
    pos, _, _ = q.evaluate(t)
    f = 6 * t**5 / 8**5 - 15 * t**4 / 8**4 + 10 * t**3 / 8**3
    np.testing.assert_allclose(pos[:, 0], f, atol=1e-15)


def test_scalar_and_vector_shapes():
    q, _ = table_trajectory("t3776")
    assert q.evaluate(1.0)[0].shape == (6,)
    assert q.evaluate(np.linspace(0, 1, 7))[2].shape == (7, 6)


# --- paper Table 2 and eq 28 -----------------------------------------------------------------------


def test_paper_table2_peaks_at_mid_time():
    q, theta0 = table_trajectory("twolink")
    t = np.linspace(0.0, 20.0, 2001)
    _, vel, _ = q.evaluate(t)
    k = np.argmax(np.abs(vel), axis=0)
    np.testing.assert_allclose(t[k], [10.0, 10.0])
    pos, vel10, _ = q.evaluate(10.0)
    # Table 2: maximum speeds -1.40625 and 7.03125 deg/s at t = 10 s, angles 22.5 and 67.5 deg.
    np.testing.assert_allclose(vel10 / DEG, [-1.40625, 7.03125], rtol=0, atol=1e-12)
    np.testing.assert_allclose(pos / DEG, [22.5, 67.5], rtol=0, atol=1e-12)
    # Table 2 boundary rows: 30 -> 15 deg and 30 -> 105 deg; the arm starts on the reference.
    np.testing.assert_allclose(q.end / DEG, [15.0, 105.0], atol=1e-12)
    np.testing.assert_allclose(theta0 / DEG, [30.0, 30.0], atol=1e-12)


def test_paper_eq28_positions_and_velocity_typo():
    q, _ = table_trajectory("twolink")
    tf = 20.0
    t = np.linspace(0.0, tf, 81)
    pos, vel, _ = q.evaluate(t)
    # Eq 28 position lines as printed (degrees).
    th1 = 30 - 150 / tf**3 * t**3 + 225 / tf**4 * t**4 - 90 / tf**5 * t**5
    th2 = 30 + 750 / tf**3 * t**3 - 1125 / tf**4 * t**4 + 450 / tf**5 * t**5
    np.testing.assert_allclose(pos / DEG, np.c_[th1, th2], atol=1e-10)
    # Velocity lines with the last power corrected from t^5 to t^4 match ...
    v1 = -450 / tf**3 * t**2 + 900 / tf**4 * t**3 - 450 / tf**5 * t**4
    v2 = 2250 / tf**3 * t**2 - 4500 / tf**4 * t**3 + 2250 / tf**5 * t**4
    np.testing.assert_allclose(vel / DEG, np.c_[v1, v2], atol=1e-10)
    # ... while the printed t^5 version does not (it is not even zero at t_f).
    v1_printed = -450 / tf**3 * t**2 + 900 / tf**4 * t**3 - 450 / tf**5 * t**5
    assert np.max(np.abs(v1_printed - vel[:, 0] / DEG)) > 1.0


# --- tables -----------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(TRAJECTORY_TABLES))
def test_table_rows_consistent(name):
    row = TRAJECTORY_TABLES[name]
    n = len(row["tf"])
    for key in ("delta", "theta_r0", "theta0", "printed_offset"):
        assert len(row[key]) == n, key
    # The printed theta0 - theta_r0 column must agree with the two columns it is computed from.
    np.testing.assert_array_equal(np.subtract(row["theta0"], row["theta_r0"]), row["printed_offset"])
    q, theta0 = table_trajectory(name)
    np.testing.assert_allclose(q.delta, np.radians(row["delta"]))
    np.testing.assert_allclose(theta0, np.radians(row["theta0"]))


def test_t3776_derived_checks():
    q, theta0 = table_trajectory("t3776")
    # Final reference pose (reference note sec. 10.5): (50, 75, -95, 40, 50, 20) deg.
    np.testing.assert_allclose(q.end / DEG, [50, 75, -95, 40, 50, 20], atol=1e-12)
    # theta2_r + theta3_r = -20 deg at every instant; theta2 + theta3 = -15 deg initially.
    pos, _, _ = q.evaluate(np.linspace(0, 8, 17))
    np.testing.assert_allclose((pos[:, 1] + pos[:, 2]) / DEG, -20.0, atol=1e-12)
    assert (theta0[1] + theta0[2]) / DEG == pytest.approx(-15.0)
    # Peak speed 1.875 * delta / t_f (11.72 deg/s for joint 1).
    _, vel, _ = q.evaluate(4.0)
    assert vel[0] / DEG == pytest.approx(11.71875)


def test_unknown_table_name():
    with pytest.raises(ValueError, match="name"):
        table_trajectory("t3-776")


# --- validation -------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, field",
    [
        (dict(theta_r0=[0, 0], delta=[1, 1], tf=[1, 0]), "tf"),
        (dict(theta_r0=[0, 0], delta=[1, 1], tf=-2.0), "tf"),
        (dict(theta_r0=[0, 0], delta=[1, np.nan], tf=1.0), "delta"),
        (dict(theta_r0=[0, np.inf], delta=[1, 1], tf=1.0), "theta_r0"),
        (dict(theta_r0=[0, 0], delta=[1, 1, 1], tf=1.0), "delta"),
        (dict(theta_r0=[0, 0], delta=[1, 1], tf=[1, 2, 3]), "tf"),
    ],
)
def test_from_deltas_validation(kwargs, field):
    with pytest.raises(ValueError, match=field):
        Quintic.from_deltas(**kwargs)


def test_from_endpoints_validation():
    with pytest.raises(ValueError, match="end"):
        Quintic.from_endpoints([0, 0], [1, 2, 3], 1.0)
    with pytest.raises(ValueError, match="start"):
        Quintic.from_endpoints([0, np.nan], [1, 2], 1.0)


# --- kinematics and the task line ---------------------------------------------------------------------


@pytest.mark.parametrize("elbow", ["positive", "negative"])
def test_ik_fk_round_trip(elbow):
    rng = np.random.default_rng(1)
    L1, L2 = 0.5, 0.4
    r = rng.uniform(0.15, 0.85, 50)
    a = rng.uniform(-np.pi, np.pi, 50)
    x, y = r * np.cos(a), r * np.sin(a)
    t1, t2 = ik_2r(x, y, L1, L2, elbow=elbow)
    assert np.all(t2 >= 0) if elbow == "positive" else np.all(t2 <= 0)
    xf, yf = fk_2r(t1, t2, L1, L2)
    np.testing.assert_allclose(np.c_[xf, yf], np.c_[x, y], atol=1e-12)


def test_ik_recovers_table2_start_and_end():
    for angles in ((30.0, 30.0), (15.0, 105.0)):
        x, y = fk_2r(angles[0] * DEG, angles[1] * DEG, 0.5, 0.5)
        t1, t2 = ik_2r(x, y, 0.5, 0.5)
        np.testing.assert_allclose([t1 / DEG, t2 / DEG], angles, atol=1e-10)


def test_ik_rejects_unreachable_and_bad_elbow():
    with pytest.raises(ValueError, match="x, y"):
        ik_2r(1.2, 0.0, 0.5, 0.5)
    with pytest.raises(ValueError, match="elbow"):
        ik_2r(0.5, 0.2, 0.5, 0.5, elbow="up")


def test_task_line_and_joint_space_tip_path():
    task = straight_line_task()
    assert (task.slope, task.intercept) == (0.268, 0.5)
    # P and Q lie on the line up to the rounding of tan(15 deg) = 0.26795 to 0.268.
    for point in (task.P, task.Q):
        assert abs(task.distance(*point)) < 5e-5
    # The joint-space quintic (eq 28) does not keep the tip on the line: it bows above it by about
    # 65 mm near mid-motion (t ~ 10.1 s), on a 466 mm long segment.
    q, _ = table_trajectory("twolink")
    t = np.linspace(0.0, 20.0, 4001)
    pos, _, _ = q.evaluate(t)
    d = task.distance(*fk_2r(pos[:, 0], pos[:, 1], 0.5, 0.5))
    k = np.argmax(np.abs(d))
    assert 0.060 < d[k] < 0.070
    assert 9.5 < t[k] < 10.5
    assert np.hypot(task.Q[0] - task.P[0], task.Q[1] - task.P[1]) == pytest.approx(0.4659, abs=1e-4)


# --- the scalar-time path (speed, issue 17) ---------------------------------------------------------


@pytest.mark.parametrize("tf", [[10.0, 10.0, 10.0], [4.0, 2.5, 7.0]], ids=["common-tf", "per-joint-tf"])
def test_scalar_time_path_equals_the_vectorised_formula_bitwise(tf):
    # evaluate(float) takes the scalar path (Python floats for tau and the polynomials); evaluate(1-D array)
    # the vectorised numpy formula. They must give the same numbers, not just close ones, inside the motion,
    # in the holds before and after, at the joint end times and for every scalar type a sampler passes.
    q = Quintic.from_deltas([0.2, -1.0, 0.3], [1.3, 0.7, -2.0], tf)
    rng = np.random.default_rng(17)
    times = np.r_[rng.uniform(-2.0, 12.0, 2000), 0.0, -0.0, 2.5, 4.0, 7.0, 10.0]
    pos, vel, acc = q.evaluate(times)
    for k, t in enumerate(times):
        for scalar in (float(t), np.float64(t)):
            p, v, a = q.evaluate(scalar)
            assert p.shape == v.shape == a.shape == (3,)
            np.testing.assert_array_equal(p, pos[k])
            np.testing.assert_array_equal(v, vel[k])
            np.testing.assert_array_equal(a, acc[k])
    p, v, a = q.evaluate(3)  # an int time
    np.testing.assert_array_equal(p, q.evaluate(np.array([3.0]))[0][0])


def test_scalar_time_path_rejects_non_finite_time():
    q, _ = table_trajectory("ch6-6link")
    for bad in (float("nan"), float("inf"), np.float64("-inf")):
        with pytest.raises(ValueError, match="finite"):
            q.evaluate(bad)
