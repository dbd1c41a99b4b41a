"""Presets: every preset builds a valid arm, and the readings reproduce the numbers of the reference notes.

Oracles: controllers-ch5.md §10.3 (actuator matrices), §12 [derived] (gravity loads, posture), §14 A1/A6;
adaptive-ch6.md §4.3 (Table 6.11 payload), §9 C1; the paper's eq 1a/1c (two-link mass model).
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from plant.dynamics import Dynamics, inverse_blocks
from plant.errors import DescriptionError
from plant.kinematics import tip_position
from plant.model import Model
from plant.presets import (
    CH6_PAYLOAD_TRUE, PRESETS, TWOLINK, initial_configuration, list_presets, payload_from_table, preset,
    preset_notes, preset_options,
)

NAMES = ["t3776-case1", "t3776-case2", "t3776-case3", "ch6-6link", "ch6-3link", "twolink-rigid",
         "twolink-flexible"]


def _point(desc, n_links, q):
    """World position of the distal point of link ``n_links`` (a truncated chain with its default tool)."""
    sub = replace(desc, links=desc.links[:n_links], payload=None, tool=None)
    m = Model(sub)
    return tip_position(m, np.concatenate([q[:n_links], np.zeros(m.n_beta)]))


def _static_deflection(desc, q):
    """-K^-1 f2 at rest: the deflections gravity alone asks of the springs (theta held)."""
    d = Dynamics(desc)
    f = d.nonlinear_effects(q, np.zeros_like(q))
    return -f[d.nt:] / np.diag(d.model.K), f[: d.nt]


# ------------------------------------------------------------------------------------ registry, API
def test_registry_names_and_summaries():
    names = [n for n, _ in list_presets()]
    assert sorted(names) == sorted(NAMES)
    assert set(PRESETS) == set(NAMES)
    assert all(isinstance(s, str) and s and "\n" not in s for _, s in list_presets())


@pytest.mark.parametrize("name", NAMES)
def test_builds_and_mass_matrix_spd_at_initial_pose(name):
    desc = preset(name)
    assert desc.name == name
    dyn = Dynamics(desc)
    for which in ("actual", "reference"):
        q = initial_configuration(name, which)
        assert q.shape == (desc.n_theta + desc.n_beta,)
        M = dyn.mass_matrix(q)
        assert np.allclose(M, M.T, rtol=0, atol=1e-10 * np.abs(M).max())
        assert np.linalg.eigvalsh(M).min() > 0
    np.linalg.cholesky(dyn.mass_matrix(initial_configuration(name)))


@pytest.mark.parametrize("name, n_theta, n_beta", [
    ("t3776-case1", 6, 6), ("t3776-case2", 6, 7), ("t3776-case3", 6, 7), ("ch6-6link", 6, 3),
    ("ch6-3link", 3, 3), ("twolink-rigid", 2, 0), ("twolink-flexible", 2, 4)])
def test_coordinate_counts(name, n_theta, n_beta):
    desc = preset(name)
    assert (desc.n_theta, desc.n_beta) == (n_theta, n_beta)


@pytest.mark.parametrize("name", NAMES)
def test_readings_notes_and_options_agree(name):
    opts = preset_options(name)
    desc = preset(name)
    readings = dict(desc.readings)
    assert set(readings) == set(opts)
    for key, (default, allowed) in opts.items():
        assert readings[key] == str(default if not isinstance(default, float) else float(default))
        assert isinstance(allowed, str) and allowed
    notes = preset_notes(name).splitlines()
    for key in opts:
        line = next(ln for ln in notes if ln.startswith(f"{key} = "))
        assert "alternative" in line
    assert desc.notes and "Readings:" in desc.notes


def test_unknown_preset_and_option_errors_name_them():
    with pytest.raises(DescriptionError, match=r"t3776-case9.*valid presets.*t3776-case1"):
        preset("t3776-case9")
    with pytest.raises(DescriptionError, match=r"bogus.*valid options.*twist_convention"):
        preset("t3776-case2", bogus=1)
    # forearm springs exist only where there are link springs
    with pytest.raises(DescriptionError, match=r"forearm_springs_at"):
        preset("t3776-case1", forearm_springs_at="link4")
    with pytest.raises(DescriptionError, match=r"twist_convention.*'A', 'B'.*'C'"):
        preset("ch6-6link", twist_convention="C")
    with pytest.raises(DescriptionError, match=r"payload_mass"):
        preset("t3776-case3", payload_mass=-1.0)
    for fn in (preset_notes, preset_options, initial_configuration):
        with pytest.raises(DescriptionError, match="nope"):
            fn("nope")


def test_options_change_the_arm():
    base = preset("t3776-case2")
    assert preset("t3776-case2", payload_mass=68.0).payload.mass == 68.0
    assert base.payload.mass == 91.0
    short = preset("t3776-case2", upper_arm_length=1.1176)
    q = initial_configuration("t3776-case2", "reference")
    d = _point(base, 2, q) - _point(short, 2, q)  # elbow moves by 0.06 m along the upper arm (35 deg)
    assert np.allclose(d, 0.06 * np.array([np.cos(np.radians(35)), 0, np.sin(np.radians(35))]), atol=1e-12)
    assert preset("t3776-case1", voltage_limit=50.0).motors[1].voltage_limit == 50.0
    assert not np.any(Model(preset("t3776-case1", rotor_inertia=False)).armature)


# -------------------------------------------------------------------------------- T3-776 (Ch. 5)
def test_t3776_posture_reading_A():
    """A1: at theta_r0 = (0, 35, -55, 0, 0, 0) deg the forearm is at -20 deg elevation and the wrist
    about 2.28 m out at about 1.0 m height; the tool tip is distal to it."""
    for name in ("t3776-case1", "t3776-case2", "t3776-case3", "ch6-6link"):
        desc = preset(name)
        q = np.concatenate([np.radians([0, 35, -55, 0, 0, 0]), np.zeros(desc.n_beta)])
        elbow, wrist = _point(desc, 2, q), _point(desc, 4, q)
        forearm = wrist - elbow
        assert np.linalg.norm(forearm) == pytest.approx(1.397, abs=1e-12)
        assert np.degrees(np.arcsin(forearm[2] / np.linalg.norm(forearm))) == pytest.approx(-20.0, abs=1e-9)
        assert wrist[0] == pytest.approx(2.28, abs=0.01)
        assert wrist[1] == pytest.approx(0.0, abs=1e-12)
        assert wrist[2] == pytest.approx(1.01, abs=0.01)
        assert elbow[2] == pytest.approx(0.8128 + 1.1776 * np.sin(np.radians(35)), abs=1e-12)
        tool = tip_position(Model(desc), q)
        assert np.linalg.norm(tool - wrist) == pytest.approx(0.1524, abs=1e-12)


def test_t3776_posture_reading_B_is_the_implausible_one():
    """A1 option B: the tool ends near the floor (z ~ 0.03 m at theta_r0, ~ -0.09 m at theta0)."""
    desc = preset("t3776-case1", twist_convention="B")
    m = Model(desc)
    assert tip_position(m, initial_configuration("t3776-case1", "reference"))[2] == pytest.approx(0.03, abs=0.01)
    assert tip_position(m, initial_configuration("t3776-case1"))[2] == pytest.approx(-0.09, abs=0.01)


def test_t3776_actuator_matrices():
    D_ref = [129000, 129000, 73000, 28960, 2970, 230]  # controllers-ch5.md §10.3 [derived]
    J_ref = [42, 21, 21, 8.32, 1.17, 0.08]
    for name in ("t3776-case1", "t3776-case2", "t3776-case3", "ch6-6link"):
        for reading, Kt_ref in (("A", [2500, 2500, 1750, 1100, 300, 100]),
                                ("B", [62.5, 62.5, 50, 30, 11.25, 2.5])):
            m = Model(preset(name, actuator_reading=reading))
            assert np.allclose(m.Dm, D_ref, rtol=1e-12)  # D is the same under either reading (A4)
            assert np.allclose(m.J, J_ref, rtol=1e-12)
            assert np.allclose(m.Kt, Kt_ref, rtol=1e-12)
    motors = preset("t3776-case1").motors
    assert [mo.torque_constant for mo in motors] == [20, 20, 14, 11, 8, 8]
    assert [mo.back_emf_constant for mo in motors] == [0.5, 0.5, 0.4, 0.3, 0.3, 0.2]
    assert np.allclose(Model(preset("ch6-3link")).Dm, D_ref[:3])


def test_t3776_stiffness_and_beta_order():
    kj = [452000, 339000, 226000, 8500, 8500, 8500]
    assert np.allclose(np.diag(Model(preset("t3776-case1")).K), kj)
    m2 = Model(preset("t3776-case2"))
    assert np.allclose(np.diag(m2.K), kj[:3] + [3.5e6] * 4)
    assert m2.coordinate_labels[6:] == ("joint 1 spring", "joint 2 spring", "joint 3 spring",
                                        "upper arm in-plane", "upper arm along elbow axis",
                                        "forearm in-plane", "forearm along elbow axis")
    m3 = Model(preset("t3776-case3"))
    assert np.allclose(np.diag(m3.K), kj[3:] + [3.5e6] * 4)
    assert m3.coordinate_labels[6:9] == ("joint 4 spring", "joint 5 spring", "joint 6 spring")


def test_case1_joint_springs_are_collinear():
    """C7: with joint springs only, Lambda2 = Sigma = Lambda1', so A1 = J^-1 and C = -J^-1."""
    name = "t3776-case1"
    dyn = Dynamics(preset(name))
    q = initial_configuration(name) + 0.01 * np.arange(12)
    b = dyn.blocks(q)
    J = np.diag(dyn.model.J)
    assert np.allclose(b.Sigma, b.Lambda2, atol=1e-9)
    assert np.allclose(b.Lambda1 - J, b.Lambda2, atol=1e-9)
    assert np.allclose(b.A1, np.linalg.inv(J), rtol=1e-7, atol=1e-12)
    assert np.allclose(b.C, -np.linalg.inv(J), rtol=1e-7, atol=1e-12)


def test_case2_gravity_loads_only_in_plane_link_springs():
    """A6 / L2955: at rest only beta4 and beta6 (in-plane) carry gravity; beta5, beta7 ~ 0."""
    name = "t3776-case2"
    desc = preset(name)
    final = np.concatenate([np.radians([50, 75, -95, 40, 50, 20]), np.zeros(7)])
    for q in (initial_configuration(name), initial_configuration(name, "reference"), final):
        beta, _ = _static_deflection(desc, q)
        assert abs(beta[3]) > 4e-4 and abs(beta[5]) > 4e-4  # >= 0.4 mm
        assert abs(beta[4]) < 1e-12 and abs(beta[6]) < 1e-12
        assert abs(beta[0]) < 1e-12  # joint 1: vertical axis
    # [derived] magnitudes at theta_r0: upper arm ~1.5 mm, forearm ~0.6 mm; joint 2 ~1.9 deg, joint 3 ~0.49 deg
    beta, tau = _static_deflection(desc, initial_configuration(name, "reference"))
    assert abs(beta[3]) == pytest.approx(1.55e-3, rel=0.03)
    assert abs(beta[5]) == pytest.approx(0.59e-3, rel=0.03)
    assert np.degrees(abs(beta[1])) == pytest.approx(1.9, rel=0.02)
    assert np.degrees(abs(beta[2])) == pytest.approx(0.49, rel=0.02)
    # the rejected alternative (springs rotating with theta4) loads beta7 once theta4 != 0
    beta_alt, _ = _static_deflection(preset(name, forearm_springs_at="link4"), final)
    assert abs(beta_alt[6]) > 1e-4


def test_t3776_gravity_holding_torques_and_com_origin():
    """§12 [derived]: joint-2/3 holding torques ~11 200 / 1 950 N m at the start, ~5 000 / 1 940 and
    joint 4/5 ~51/101 N m at the end; the distal CoM reading raises joint 2 to ~18.6 kN m."""
    name = "t3776-case1"
    q0 = initial_configuration(name, "reference")
    qf = np.concatenate([np.radians([50, 75, -95, 40, 50, 20]), np.zeros(6)])
    _, tau0 = _static_deflection(preset(name), q0)
    _, tauf = _static_deflection(preset(name), qf)
    assert abs(tau0[1]) == pytest.approx(11200, rel=0.01) and abs(tau0[2]) == pytest.approx(1950, rel=0.01)
    assert abs(tauf[1]) == pytest.approx(5000, rel=0.01) and abs(tauf[2]) == pytest.approx(1940, rel=0.01)
    assert abs(tauf[3]) == pytest.approx(51, rel=0.03) and abs(tauf[4]) == pytest.approx(101, rel=0.03)
    assert abs(tau0[0]) < 1e-9 and abs(tau0[3]) < 1e-9
    _, tau_d = _static_deflection(preset(name, com_origin="distal"), q0)
    assert abs(tau_d[1]) == pytest.approx(18600, rel=0.01)


# ------------------------------------------------------------------------------------------ Ch. 6
def test_ch6_payload_parallel_axis():
    body = payload_from_table(CH6_PAYLOAD_TRUE)
    m, r, Ic = body.mass, np.array(body.com), np.array(body.inertia)
    assert m == 90.0 and np.allclose(r, 0.1)
    Ip = Ic + m * (r @ r * np.eye(3) - np.outer(r, r))
    assert np.allclose(Ip, [[10, 5, 5], [5, 10, 5], [5, 5, 10]], atol=1e-12)
    assert np.allclose(np.linalg.eigvalsh(Ic), [2.3, 2.3, 20.0], atol=1e-12)
    for name in ("ch6-6link", "ch6-3link"):
        assert preset(name).payload == body
        assert preset(name, payload="none").payload is None
    # The payload CoM is 0.1 m along each axis of the last frame, from the gripper point.
    desc = preset("ch6-6link")
    assert tuple(desc.links[-1].tip) == (0.0, 0.0, 0.1524)


@pytest.mark.parametrize("name", ["ch6-6link", "ch6-3link"])
def test_ch6_gravity_on_beta1_beta2_not_beta3(name):
    """§9 C1: beta1 (upper arm) and beta2 (forearm in-plane) carry gravity, beta3 does not."""
    desc = preset(name)
    assert np.allclose(np.diag(Model(desc).K), 4e6)
    assert all(link.joint_spring is None for link in desc.links)
    for which in ("actual", "reference"):
        beta, _ = _static_deflection(desc, initial_configuration(name, which))
        assert abs(beta[0]) > 1e-4 and abs(beta[1]) > 1e-4
        assert abs(beta[2]) < 1e-12


def test_ch6_3link_is_the_6link_without_wrist():
    six, three = preset("ch6-6link"), preset("ch6-3link")
    q6 = np.concatenate([np.radians([20, 30, -40, 0, 0, 0]), np.zeros(3)])
    q3 = np.concatenate([q6[:3], np.zeros(3)])
    assert np.allclose(_point(six, 4, q6), tip_position(Model(three), q3), atol=1e-12)  # forearm tip = wrist
    assert three.links[0] == six.links[0]
    assert replace(three.links[1], springs=()) == replace(six.links[1], springs=())
    assert three.links[2].body.mass == pytest.approx(453.6 + 68.0)
    assert preset("ch6-3link", link3_body="elbow").links[2].body.mass == pytest.approx(453.6)


# ------------------------------------------------------------------------------------------ paper
def _paper_eq1(t, mh2=0.0, Mp=TWOLINK["Mp"], g=9.81):
    L1, L2, m1, m2, I1, I2 = (TWOLINK[k] for k in ("L1", "L2", "m1", "m2", "Ih1", "Ih2"))
    c2 = np.cos(t[1])
    M11 = (m1 + m2) * L1**2 + m2 * L2**2 + 2 * m2 * L1 * L2 * c2 + I1 + Mp * (L1**2 + L2**2 + 2 * L1 * L2 * c2) \
        + mh2 * L1**2
    M12 = m2 * L2**2 + m2 * L1 * L2 * c2 + Mp * (L1 * L2 * c2 + L2**2)
    M22 = m2 * L2**2 + I2 + Mp * L2**2
    G2 = (m2 + Mp) * g * L2 * np.cos(t[0] + t[1])
    G1 = (m1 + mh2 + m2 + Mp) * g * L1 * np.cos(t[0]) + G2
    return np.array([[M11, M12], [M12, M22]]), np.array([G1, G2])


def test_twolink_mass_matrix_equals_paper_eq1a():
    rng = np.random.default_rng(7)
    for mh2 in (0.0, 0.05):
        dyn = Dynamics(preset("twolink-rigid", mh2=mh2))
        for _ in range(10):
            t = rng.uniform(-np.pi, np.pi, 2)
            M_ref, G_ref = _paper_eq1(t, mh2)
            assert np.allclose(dyn.mass_matrix(t), M_ref, rtol=1e-13, atol=1e-15)
            assert np.allclose(dyn.nonlinear_effects(t, np.zeros(2)), G_ref, rtol=1e-12, atol=1e-14)  # eq 1c


def test_twolink_hub_body_alternative_differs_by_Ih2():
    t = np.array([0.3, -1.1])
    M_ref, _ = _paper_eq1(t)
    M_body = Dynamics(preset("twolink-rigid", hub_inertia="body")).mass_matrix(t)
    Ih2 = TWOLINK["Ih2"]
    assert np.allclose(M_body - M_ref, [[Ih2, Ih2], [Ih2, 0.0]], atol=1e-15)
    assert not preset("twolink-rigid", hub_inertia="body").has_actuators


def test_twolink_hub_motors_are_ideal_torque_sources():
    m = Model(preset("twolink-rigid"))
    assert np.allclose(m.J, [TWOLINK["Ih1"], TWOLINK["Ih2"]])
    assert np.allclose(m.Dm, 0.0) and np.allclose(m.Kt, 1.0) and np.allclose(m.Kc, 0.0)
    assert preset("twolink-rigid").gravity == (0.0, -9.81, 0.0)


def test_twolink_flexible_model():
    desc = preset("twolink-flexible")
    L1, L2, m1, m2, I1, I2, Mp = (TWOLINK[k] for k in ("L1", "L2", "m1", "m2", "Ih1", "Ih2", "Mp"))
    for link, L, m in zip(desc.links, (L1, L2), (m1, m2)):
        assert link.flexible.EI == 1.0 and link.flexible.mass_per_length == pytest.approx(m / L)
        assert link.flexible.n_modes == 2 and link.flexible.shapes == "polynomial"
    K = Model(desc).K
    k_ref = np.array([[4.0, 6.0], [6.0, 12.0]]) / 0.5**3  # EI/L^3 int phi_i'' phi_j'' ds for s^2, s^3
    assert np.allclose(K, np.kron(np.eye(2), k_ref))
    # At beta = 0 the theta block is the uniform-rod arm with the point masses of the paper.
    t = np.array([0.4, 1.2])
    c2 = np.cos(t[1])
    M11 = m1 * L1**2 / 3 + m2 * (L1**2 + L2**2 / 3 + L1 * L2 * c2) + I1 + Mp * (L1**2 + L2**2 + 2 * L1 * L2 * c2)
    M12 = m2 * (L2**2 / 3 + L1 * L2 * c2 / 2) + Mp * (L1 * L2 * c2 + L2**2)
    M22 = m2 * L2**2 / 3 + I2 + Mp * L2**2
    M = Dynamics(desc).mass_matrix(np.concatenate([t, np.zeros(4)]))
    assert np.allclose(M[:2, :2], [[M11, M12], [M12, M22]], rtol=1e-12)
    assert preset("twolink-flexible", n_modes=3).n_beta == 6
    with pytest.raises(DescriptionError, match="n_modes"):
        preset("twolink-flexible", n_modes=3, shapes="report")
