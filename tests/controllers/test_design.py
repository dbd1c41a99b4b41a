"""Pole placement, Lyapunov P (report eq 5.43 vs SciPy, Cases 1-3) and computed-torque gains.

Printed values are from the 1990 report (seed 002_28ef8c0aea08b32c.txt), lines given per case, and
from the paper's Tables 3 and 4 (seed 000_ea01299f2bb72db6.txt).
"""

import numpy as np
import pytest

from controllers.design import (
    Ch5Gains,
    Ch6Gains,
    ctc_gains,
    diag_gains,
    error_system_matrix,
    gains_from_poles,
    integral_gains_eq31,
    lyapunov_p,
    lyapunov_p_scipy,
    p_blocks,
)

# --- gains from poles -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "poles, expected",
    [
        ((-3, -6, -7), (-81, -16, 126)),  # Case 1, L2672-L2674
        ((-3, -4, -5), (-47, -12, 60)),  # Case 2 nominal, L2943
        ((-1, -2, -3), (-11, -6, 6)),  # Case 2 vibratory, L2943
    ],
)
def test_ch5_gains_from_poles(poles, expected):
    g = gains_from_poles(poles)
    assert isinstance(g, Ch5Gains)
    assert (g.Kp, g.Kv, g.KI) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize(
    "poles, expected",
    [((-3, -4), (7, 12)), ((-1, -2), (3, 2))],  # Ch. 6, L4239
)
def test_ch6_gains_from_poles(poles, expected):
    g = gains_from_poles(poles)
    assert isinstance(g, Ch6Gains)
    assert (g.Kp, g.KI) == pytest.approx(expected, abs=1e-12)
    # The convention is y'' + Kp y' + KI y = 0: its roots must be the chosen poles.
    np.testing.assert_allclose(np.sort(np.roots([1.0, g.Kp, g.KI])), np.sort(poles), atol=1e-12)


def test_ch5_error_matrix_has_the_chosen_poles():
    g = diag_gains((-3, -4, -5), 2, (-1, -2, -3), 1)
    eig = np.sort(np.linalg.eigvals(error_system_matrix(g.Kp, g.Kv, g.KI)).real)
    np.testing.assert_allclose(eig, np.sort([-3, -4, -5] * 2 + [-1, -2, -3]), atol=1e-6)


def test_complex_conjugate_poles_and_rejections():
    g = gains_from_poles((-2 + 1j, -2 - 1j, -4))
    # (s^2 + 4 s + 5)(s + 4) = s^3 + 8 s^2 + 21 s + 20
    assert (g.Kp, g.Kv, g.KI) == pytest.approx((-21, -8, 20))
    with pytest.raises(ValueError, match="conjugate"):
        gains_from_poles((-2 + 1j, -2 + 1j, -4))
    with pytest.raises(ValueError, match="negative real part"):
        gains_from_poles((-1, 2, -3))
    with pytest.raises(ValueError, match="poles"):
        gains_from_poles((-1, -2, -3, -4))


def test_diag_gains_layout():
    g = diag_gains((-3, -4, -5), 6, (-1, -2, -3), 7)  # Case 2: [(-47)_6 (-11)_7] ...
    np.testing.assert_array_equal(np.diag(g.Kp), [-47] * 6 + [-11] * 7)
    np.testing.assert_array_equal(np.diag(g.Kv), [-12] * 6 + [-6] * 7)
    np.testing.assert_array_equal(np.diag(g.KI), [60] * 6 + [6] * 7)
    assert not np.any(g.Kp - np.diag(np.diag(g.Kp)))
    g6 = diag_gains((-3, -4), 6, (-1, -2), 3)  # Ch. 6 6-link: K_ptheta = 7, K_pbeta = 3, ...
    np.testing.assert_array_equal(np.diag(g6.Kp), [7] * 6 + [3] * 3)
    np.testing.assert_array_equal(np.diag(g6.KI), [12] * 6 + [2] * 3)
    g1 = diag_gains((-3, -6, -7), 6, None, 6)  # Case 1: the same poles on all twelve
    np.testing.assert_array_equal(np.diag(g1.KI), [126] * 12)
    with pytest.raises(ValueError, match="poles_vibratory"):
        diag_gains((-3, -4, -5), 2, (-1, -2), 1)
    with pytest.raises(ValueError, match="n_theta"):
        diag_gains((-3, -4, -5), 0)


# --- Lyapunov P -------------------------------------------------------------------------------------


def _case(name):
    """Gains and Q of the report's Cases (nominal part x6, vibratory part x n_beta)."""
    if name == "case1":  # L2672, L2697
        g = diag_gains((-3, -6, -7), 6, None, 6)
        Q = ([1e5] * 6 + [200] * 6, [1e3] * 6 + [2] * 6, [1e5] * 6 + [100] * 6)
    elif name == "case2":  # L2943-L2947
        g = diag_gains((-3, -4, -5), 6, (-1, -2, -3), 7)
        Q = ([1e4] * 6 + [1] * 7, [5e3] * 6 + [1] * 7, [1e5] * 6 + [1] * 7)
    elif name == "case3b":  # L3213
        g = diag_gains((-3, -4, -5), 6, (-1, -2, -3), 7)
        Q = ([1e4] * 6 + [100] * 7, [5e3] * 6 + [100] * 7, [1e5] * 6 + [100] * 7)
    else:
        raise KeyError(name)
    return g, Q


@pytest.mark.parametrize("name", ["case1", "case2", "case3b"])
def test_eq_5_43_equals_scipy(name):
    g, Q = _case(name)
    P = lyapunov_p(g.Kp, g.Kv, g.KI, Q)
    A = error_system_matrix(g.Kp, g.Kv, g.KI)
    Ps = lyapunov_p_scipy(A, Q)
    scale = np.max(np.abs(Ps))
    assert np.max(np.abs(P - Ps)) <= 1e-9 * scale
    # And both actually solve A^T P + P A = -Q, with P positive definite (Theorem 5.2).
    Qm = np.diag(np.concatenate(Q))
    assert np.max(np.abs(A.T @ P + P @ A + Qm)) <= 1e-9 * scale
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_eq_5_43_equals_scipy_random_diagonal():
    rng = np.random.default_rng(7)
    n = 5
    poles = -rng.uniform(0.5, 8.0, (n, 3))
    gains = [gains_from_poles(p) for p in poles]
    kp, kv, ki = (np.array([getattr(x, f) for x in gains]) for f in ("Kp", "Kv", "KI"))
    Q = tuple(rng.uniform(0.1, 100.0, n) for _ in range(3))
    P = lyapunov_p(kp, kv, ki, Q)
    Ps = lyapunov_p_scipy(error_system_matrix(kp, kv, ki), Q)
    assert np.max(np.abs(P - Ps)) <= 1e-9 * np.max(np.abs(Ps))


def _printed_tol(text: str) -> float:
    """One unit in the last printed digit. The report's rounding is not uniform (136021.49 is printed
    136022, -26.525 as -26.52, 200.83 as 200, 2.008 as 2), so half a unit would be too strict."""
    decimals = len(text.split(".")[1]) if "." in text else 0
    return 10.0**-decimals


# Printed P (report): nominal and vibratory diagonal values per block, as strings to keep the precision.
PRINTED_P = {
    "case1": {  # L2702
        "P1": ("19499", "37.57"), "P2": ("824.4", "1.56"), "P3": ("-16779", "-26.52"),
        "P4": ("82.78", ".16"), "P5": ("-396.8", "-.40"), "P6": ("136022", "299"),
    },
    "case2": {  # L2947
        "P1": ("19380", "2"), "P2": ("654.8", ".15"), "P3": ("-25774", "-1.15"),
        "P4": ("262.9", ".11"), "P5": ("-833.3", "-.08"), "P6": ("78452", "1.82"),
    },
    "case3b": {  # L3217
        "P1": ("19380", "200"), "P2": ("654.8", "15"), "P3": ("-25774", "-115"),
        "P4": ("262.9", "10.83"), "P5": ("-833.3", "-8.33"), "P6": ("78452", "181.67"),
    },
}
# Known misprint (reference controllers-ch5.md sec. 11.1 and C3): Case 1 vibratory P6 is printed 299;
# eq 5.43 gives 228.96 (probably a transposed 229). It is never used online (P6 does not enter v).
KNOWN_TYPOS = {("case1", "P6", "vibratory")}


@pytest.mark.parametrize("name", sorted(PRINTED_P))
def test_printed_p_blocks(name):
    g, Q = _case(name)
    blocks = p_blocks(lyapunov_p(g.Kp, g.Kv, g.KI, Q))._asdict()
    for block, (nominal, vibratory) in PRINTED_P[name].items():
        diag = blocks[block]
        for part, text, values in (("nominal", nominal, diag[:6]), ("vibratory", vibratory, diag[6:])):
            printed = float(text)
            assert np.ptp(values) == 0.0  # every coordinate of a part gets the same value
            if (name, block, part) in KNOWN_TYPOS:
                assert abs(values[0] - printed) > 50.0
                assert values[0] == pytest.approx(228.96, abs=0.005)
            else:
                assert abs(values[0] - printed) <= _printed_tol(text), (block, part, values[0], text)


def test_p_is_linear_in_q():
    # C5: multiplying the vibratory Q by 100 (Case 3b vs Case 2) multiplies the vibratory P by 100.
    g, Q2 = _case("case2")
    _, Q3 = _case("case3b")
    b2 = p_blocks(lyapunov_p(g.Kp, g.Kv, g.KI, Q2))
    b3 = p_blocks(lyapunov_p(g.Kp, g.Kv, g.KI, Q3))
    for x2, x3 in zip(b2, b3):
        np.testing.assert_allclose(x3[6:], 100 * x2[6:], rtol=1e-12)
        np.testing.assert_allclose(x3[:6], x2[:6], rtol=1e-12)


def test_routh_hurwitz_margins():
    # C6: Kp Kv - KI = 1170, 504, 60 for the three pole sets.
    for poles, expected in (((-3, -6, -7), 1170), ((-3, -4, -5), 504), ((-1, -2, -3), 60)):
        g = gains_from_poles(poles)
        assert g.Kp * g.Kv - g.KI == pytest.approx(expected)


def test_p_blocks_round_trip_and_full_blocks():
    rng = np.random.default_rng(3)
    n = 4
    B = rng.normal(size=(3 * n, 3 * n))
    P = B + B.T
    full = p_blocks(P, diagonal=False)
    np.testing.assert_array_equal(full.P5, P[n : 2 * n, 2 * n :])
    np.testing.assert_array_equal(p_blocks(P).P3, np.diag(P[:n, 2 * n :]))


def test_lyapunov_p_rejects_bad_input():
    with pytest.raises(ValueError, match="Kp"):
        lyapunov_p(np.array([[-81.0, 1.0], [0.0, -81.0]]), [-16, -16], [126, 126], ([1, 1],) * 3)
    with pytest.raises(ValueError, match="Kp\\*Kv - KI"):
        lyapunov_p([-1.0], [-1.0], [5.0], ([1.0], [1.0], [1.0]))
    with pytest.raises(ValueError, match="Q2"):
        lyapunov_p([-81.0], [-16.0], [126.0], ([1.0], [-1.0], [1.0]))


# --- computed torque --------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kp, kv_printed",
    [((289, 121), (34, 22)), ((324, 144), (36, 24))],  # paper Table 3 and Table 4, CTC column
)
def test_ctc_gains(kp, kv_printed):
    g = ctc_gains(kp)
    np.testing.assert_allclose(np.diag(g.Kv), kv_printed, rtol=1e-12)
    np.testing.assert_allclose(np.diag(g.KI), np.multiply(kp, kv_printed), rtol=1e-12)  # eq 31
    assert not np.any(g.Kv - np.diag(np.diag(g.Kv)))
    # Eq 26 with these gains is critically damped: double root at -sqrt(kp) per joint.
    for k, v in zip(np.diag(g.Kp), np.diag(g.Kv)):
        assert v**2 - 4 * k == pytest.approx(0.0, abs=1e-9)
    with pytest.raises(ValueError, match="Kp_diag"):
        ctc_gains([289, -1])


def test_integral_gain_modes():
    Kp = np.array([[289.0, 0.1156], [0.1156, 121.0]])
    Kv = np.array([[12.5, 3.9], [3.9, 4.7]])
    np.testing.assert_allclose(integral_gains_eq31(Kp, Kv), np.diag([289 * 12.5, 121 * 4.7]))
    np.testing.assert_allclose(integral_gains_eq31(Kp, Kv, "elementwise"), Kp * Kv)
    np.testing.assert_allclose(integral_gains_eq31(Kp, Kv, "matrix"), Kp @ Kv)
    with pytest.raises(ValueError, match="mode"):
        integral_gains_eq31(Kp, Kv, "hadamard")
