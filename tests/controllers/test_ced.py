"""CED modal gain design against the paper (Mishra 2022, seed 000_ea01299f2bb72db6.txt).

Printed data used as expected values: eq 30 (seed lines 388-390), Table 3 (L394-L404), Table 4 (L475).
"""

import numpy as np
import pytest

from controllers.ced import (
    TWO_LINK_PARAMS,
    ced_coefficients_twolink,
    ced_design_twolink,
    ced_gains,
    ced_matrices_twolink,
    twolink_design_point,
    twolink_params,
)

DEG = np.pi / 180.0

# Eq 30 as printed: M_e = M0 + Mcos cos(th2e) + Msin sin(th2e), C_e = C0 + C1 th2e, G_e.
EQ30 = {
    "M0": [["0.1238", "0.0578"], ["0.0578", "0.0579"]],
    "M_cos": [["0.0442", "0.0221"], ["0.0221", "0"]],
    "M_sin": [["0.1068", "0.0534"], ["0.0534", "0"]],
    "C0": [["0.0096", "-0.0281"], ["-0.0234", "0.0045"]],
    "C1": [["-0.0052", "0.0116"], ["0.0107", "-0.0019"]],
    "G": [["0.1658", "0.1156"], ["0.1156", "0.1156"]],
}
# Entries where eq 30 disagrees with eqs 4a/3/5b evaluated from Table 1 by more than one unit in the
# last printed digit (computed value in the comment). The Table-3 gains are reproduced better by the
# computed values than by the printed ones (test_table3_from_parameters), so these are misprints:
# - M0[0][0]: (m1+m2+mh2+Mp) L1^2 + (m2+Mp) L2^2 + Ih1 = 0.12348, printed 0.1238 (0.1235 intended);
# - C1[0][0], C1[1][0]: the theta_2e slopes of column 1, -0.00396 and 0.00969, printed -0.0052 and
#   0.0107 (column 2 slopes, and all four constants, agree with the same formula).
EQ30_MISPRINTS = {("M0", 0, 0), ("C1", 0, 0), ("C1", 1, 0)}

TABLE3_KP = np.array([[289.0, 0.1156], [0.1156, 121.0]])
TABLE3_KV = {
    0.0: np.array([[12.5539, 3.8761], [3.8809, 4.6529]]),
    0.1: np.array([[12.8466, 4.1178], [4.1223, 4.5648]]),
}


def _eq30(theta_2e):
    c = {k: np.array(v, dtype=float) for k, v in EQ30.items()}
    M = c["M0"] + c["M_cos"] * np.cos(theta_2e) + c["M_sin"] * np.sin(theta_2e)
    return M, c["C0"] + c["C1"] * theta_2e, c["G"]


def _unit_last_digit(text):
    return 10.0 ** -(len(text.split(".")[1]) if "." in text else 4)


# --- design from the printed eq-30 coefficients -------------------------------------------------------


@pytest.mark.parametrize("theta_2e", [0.0, 0.1])
def test_table3_from_printed_eq30(theta_2e):
    M, C, G = _eq30(theta_2e)
    d = ced_gains(M, C, G, [289.0, 121.0])
    np.testing.assert_allclose(d.Kp, TABLE3_KP, rtol=1e-12)
    rel = np.abs(d.Kv - TABLE3_KV[theta_2e]) / np.abs(TABLE3_KV[theta_2e])
    assert np.max(rel) < 0.005, rel
    # The design's own promise: unit damping in both modes, modes decoupled (eq 19 with eq 22a).
    np.testing.assert_allclose(d.W.T @ M @ d.W, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(d.modal_damping, np.diag(2 * d.omega), atol=1e-9)
    np.testing.assert_allclose(d.zeta, [1.0, 1.0], rtol=1e-12)


# --- eq 30 from the parameters ------------------------------------------------------------------------


def test_design_point_is_mid_trajectory():
    theta_d, theta_d_dot = twolink_design_point()
    np.testing.assert_allclose(theta_d / DEG, [22.5, 67.5], atol=1e-12)
    np.testing.assert_allclose(theta_d_dot / DEG, [-1.40625, 7.03125], atol=1e-12)


def test_eq30_from_parameters_paper_convention():
    c = ced_coefficients_twolink(None, *twolink_design_point())
    assert c.include_g is False and c.coriolis == "paper"
    for name, rows in EQ30.items():
        computed = getattr(c, name)
        for i in range(2):
            for j in range(2):
                text = rows[i][j]
                err = abs(computed[i, j] - float(text))
                if (name, i, j) in EQ30_MISPRINTS:
                    assert err > 2 * _unit_last_digit(text), (name, i, j, computed[i, j])
                else:
                    assert err <= _unit_last_digit(text), (name, i, j, computed[i, j], text)
    assert c.M0[0, 0] == pytest.approx(0.12348, abs=1e-12)
    assert c.C1[0, 0] == pytest.approx(-0.003964, abs=1e-6)
    assert c.C1[1, 0] == pytest.approx(0.009686, abs=1e-6)


def test_matrices_evaluate_the_coefficients():
    th, thd = twolink_design_point()
    c = ced_coefficients_twolink(None, th, thd)
    M, C, G = ced_matrices_twolink(None, th, thd, 0.1)
    np.testing.assert_allclose(M, c.M0 + c.M_cos * np.cos(0.1) + c.M_sin * np.sin(0.1))
    np.testing.assert_allclose(C, c.C0 + 0.1 * c.C1)
    # M_e is the eq-1a inertia at the actual theta_2 = theta_2d - theta_2e (eq 4 is exact in theta_2e).
    p = TWO_LINK_PARAMS
    t2 = th[1] - 0.1
    b = (p["m2"] + p["Mp"]) * p["L1"] * p["L2"]
    M11 = (p["m1"] + p["m2"] + p["mh2"] + p["Mp"]) * p["L1"] ** 2 + (p["m2"] + p["Mp"]) * p["L2"] ** 2
    M11 += p["Ih1"] + 2 * b * np.cos(t2)
    assert M[0, 0] == pytest.approx(M11, rel=1e-12)


@pytest.mark.parametrize("theta_2e", [0.0, 0.1])
def test_table3_from_parameters(theta_2e):
    # Designing from unrounded coefficients reproduces Table 3 to < 0.01 %, closer than the printed
    # eq-30 coefficients do (~0.13 %): the paper computed Table 3 before rounding eq 30.
    d = ced_design_twolink((289.0, 121.0), theta_2e=theta_2e)
    rel = np.abs(d.Kv - TABLE3_KV[theta_2e]) / np.abs(TABLE3_KV[theta_2e])
    assert np.max(rel) < 2e-4, rel
    np.testing.assert_allclose(d.Kp, TABLE3_KP, atol=5e-5)


def test_table4_first_row():
    # Table 4 (flexible arm, theta_2e = 0): Kp = [[324, .1156], [.1156, 144]], Kv row 1 = 13.3406,
    # 4.1638; the printed second row is garbled (it repeats 0.1156), so only row 1 is checked.
    d = ced_design_twolink((324.0, 144.0), theta_2e=0.0)
    np.testing.assert_allclose(d.Kp, [[324.0, 0.1156], [0.1156, 144.0]], atol=5e-5)
    np.testing.assert_allclose(d.Kv[0], [13.3406, 4.1638], rtol=2e-4)


# --- the physically consistent options ---------------------------------------------------------------


def _gravity(theta, p):
    """Eq 1c, written independently: gravity torques of the point-mass model."""
    t1, t2 = theta
    G1 = (p["m1"] + p["mh2"] + p["m2"] + p["Mp"]) * p["g"] * p["L1"] * np.cos(t1)
    G1 += (p["m2"] + p["Mp"]) * p["g"] * p["L2"] * np.cos(t1 + t2)
    G2 = (p["m2"] + p["Mp"]) * p["g"] * p["L2"] * np.cos(t1 + t2)
    return np.array([G1, G2])


def test_include_g_is_minus_gravity_jacobian():
    p = twolink_params(mh2=0.01)
    th, thd = twolink_design_point()
    _, _, G = ced_matrices_twolink(p, th, thd, 0.0, include_g=True)
    h = 1e-6
    jac = np.column_stack(
        [(_gravity(th + h * e, p) - _gravity(th - h * e, p)) / (2 * h) for e in np.eye(2)]
    )
    # theta = theta_d - theta_e, so G(theta) ~ G_d + G_e theta_e needs G_e = -dG/dtheta.
    np.testing.assert_allclose(G, -jac, rtol=1e-7)
    _, _, G_paper = ced_matrices_twolink(p, th, thd, 0.0)
    np.testing.assert_allclose(G, p["g"] * G_paper, rtol=1e-12)


def _mass_matrix(theta2, p):
    b = (p["m2"] + p["Mp"]) * p["L1"] * p["L2"]
    M11 = (p["m1"] + p["m2"] + p["mh2"] + p["Mp"]) * p["L1"] ** 2 + (p["m2"] + p["Mp"]) * p["L2"] ** 2
    M12 = (p["m2"] + p["Mp"]) * p["L2"] ** 2
    return np.array(
        [[M11 + p["Ih1"] + 2 * b * np.cos(theta2), M12 + b * np.cos(theta2)],
         [M12 + b * np.cos(theta2), M12 + p["Ih2"]]]
    )


def _coriolis_christoffel(theta2, qd, p, h=1e-6):
    """N_i = sum_jk c_ijk qd_j qd_k with Christoffel symbols from a finite-difference dM/dq."""
    dM = np.zeros((2, 2, 2))  # dM[k] = dM/dq_k; only q_2 matters
    dM[1] = (_mass_matrix(theta2 + h, p) - _mass_matrix(theta2 - h, p)) / (2 * h)
    # c[i, j, k] = 1/2 (dM_ij/dq_k + dM_ik/dq_j - dM_jk/dq_i); dM[k, a, b] = dM_ab/dq_k
    c = 0.5 * (np.einsum("kij->ijk", dM) + np.einsum("jik->ijk", dM) - dM)
    return np.einsum("ijk,j,k->i", c, qd, qd)


def test_standard_coriolis_matches_christoffel():
    p = twolink_params()
    th, thd = twolink_design_point()

    def dN_dqd(theta2):
        h = 1e-5
        return np.column_stack(
            [(_coriolis_christoffel(theta2, thd + h * e, p) - _coriolis_christoffel(theta2, thd - h * e, p)) / (2 * h)
             for e in np.eye(2)]
        )

    c = ced_coefficients_twolink(p, th, thd, coriolis="standard")
    # Eq 7: tau_d - tau contains N_d - N = (dN/dqd) theta_e' = -C_e theta_e'.
    np.testing.assert_allclose(c.C0, -dN_dqd(th[1]), rtol=1e-6, atol=1e-10)
    # theta_2e slope: theta_2 = theta_2d - theta_2e.
    h = 1e-4
    slope = -(dN_dqd(th[1] - h) - dN_dqd(th[1] + h)) / (2 * h)
    np.testing.assert_allclose(c.C1, slope, rtol=1e-5, atol=1e-9)


def test_paper_coriolis_is_eq30_sign_of_eq1b():
    # "paper": C_e = +dN/dqd of the printed, rewritten eq 1b, N = 2 L1 L2 sin(theta_2) [beta; gamma].
    p = twolink_params()
    th, thd = twolink_design_point()

    def N_paper(qd):
        w1, w2 = qd
        beta = (p["Mp"] - p["m2"]) * w1 * w2 - (p["m2"] + p["Mp"]) * w2**2
        gamma = p["m2"] * w1**2 - 2 * p["Mp"] * w1 * w2
        return 2 * p["L1"] * p["L2"] * np.sin(th[1]) * np.array([beta, gamma])

    h = 1e-6
    jac = np.column_stack([(N_paper(thd + h * e) - N_paper(thd - h * e)) / (2 * h) for e in np.eye(2)])
    c = ced_coefficients_twolink(p, th, thd, coriolis="paper")
    np.testing.assert_allclose(c.C0, jac, rtol=1e-7)


# --- design properties --------------------------------------------------------------------------------


def test_closed_loop_poles_are_critically_damped():
    M, C, G = _eq30(0.0)
    d = ced_gains(M, C, G, [289.0, 121.0])
    Minv = np.linalg.inv(M)
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-Minv @ (d.Kp - G), -Minv @ (d.Kv - C)]])
    eig = np.linalg.eigvals(A)
    # A double real pole at -omega_i per mode (eq 9 with zeta = 1); the double root splits by
    # ~sqrt(eps) numerically, so compare real parts.
    np.testing.assert_allclose(np.sort(eig.real), np.sort(np.repeat(-d.omega, 2)), rtol=1e-5)
    assert np.max(np.abs(eig.imag)) < 1e-5 * np.max(d.omega)


def test_offdiag_22b():
    M, C, G = _eq30(0.0)
    a = ced_gains(M, C, G, [289.0, 121.0], offdiag="22a")
    b = ced_gains(M, C, G, [289.0, 121.0], offdiag="22b")
    np.testing.assert_allclose(np.diag(b.Kv), np.diag(a.Kv))
    # 22b: Kv12 = (Rayleigh)12 - Ce21, Kv21 = (Rayleigh)21 - Ce12, so Kv - Ce is symmetric with
    # off-diagonal a1 Me12 - (Ce12 + Ce21).
    R = b.Kv - C
    assert R[0, 1] == pytest.approx(R[1, 0], abs=1e-15)
    assert R[0, 1] == pytest.approx(b.a1 * M[0, 1] - (C[0, 1] + C[1, 0]), rel=1e-12)
    # Not proportional damping: the modes stay (weakly) coupled.
    assert abs(b.modal_damping[0, 1]) > 1e-3
    assert np.all(np.abs(b.zeta - 1.0) < 0.05)


def test_pid_integral_gains():
    M, C, G = _eq30(0.0)
    d = ced_gains(M, C, G, [289.0, 121.0], pid=True)
    np.testing.assert_allclose(d.KI, np.diag(np.diag(d.Kp) * np.diag(d.Kv)))
    assert ced_gains(M, C, G, [289.0, 121.0]).KI is None


def test_n_by_n_design():
    rng = np.random.default_rng(5)
    n = 3
    B = rng.normal(size=(n, n))
    M = B @ B.T + n * np.eye(n)
    C = 0.1 * rng.normal(size=(n, n))
    G = 0.5 * rng.normal(size=(n, n))
    d = ced_gains(M, C, G, [50.0, 80.0, 120.0], zeta=0.8)
    K = d.Kp - G
    assert not np.any(K - np.diag(np.diag(K)))
    np.testing.assert_allclose(d.W.T @ K @ d.W, np.diag(d.omega**2), rtol=1e-9, atol=1e-9)
    # Rayleigh damping hits zeta exactly at the two chosen modes (lowest, highest), less in between.
    assert d.zeta[0] == pytest.approx(0.8) and d.zeta[2] == pytest.approx(0.8)
    assert d.zeta[1] < 0.8


def test_validation():
    M, C, G = _eq30(0.0)
    with pytest.raises(ValueError, match="Kp_diag"):
        ced_gains(M, C, G, [0.1, 121.0])  # Kp - G_e not positive
    with pytest.raises(ValueError, match="M_e"):
        ced_gains(-M, C, G, [289.0, 121.0])
    with pytest.raises(ValueError, match="offdiag"):
        ced_gains(M, C, G, [289.0, 121.0], offdiag="22c")
    with pytest.raises(ValueError, match="C_e"):
        ced_gains(M, np.zeros((3, 3)), G, [289.0, 121.0])
    with pytest.raises(ValueError, match="Mq"):
        twolink_params(Mq=0.2)
    with pytest.raises(ValueError, match="m1"):
        twolink_params(m1=-1.0)
    with pytest.raises(ValueError, match="coriolis"):
        ced_coefficients_twolink(None, [0, 0], [0, 0], coriolis="exact")
