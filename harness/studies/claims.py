"""Registry of every checkable claim of the four reference notes, each with an evaluator that measures it.

Ids: ``M-C<n>`` (models-ch2-4.md §4), ``C5-C<n>`` / ``C5-S<n>`` (controllers-ch5.md §13), ``A6-<n>``
(adaptive-ch6.md §8), ``CED-...`` (ced-modal-2link.md §4-7). Each claim has the source statement (with its
line reference in the report or paper) and, where the source gives one, its value; the evaluator computes
our value from plant/ and controllers/ (design claims) or from the scenario runs (simulation claims) and
returns a :class:`Verdict`. The measured column is always computed: an evaluator never returns the source's
number. A claim that cannot be evaluated says why (``verdict = "cannot be evaluated"``).

Structural claims that an existing unit test measures (to a stated tolerance) are evaluated by running that
test node (:func:`run_test_nodes`, one pytest process for all of them); the quick form skips them with that
reason.
"""
from __future__ import annotations

from . import claim_evaluators as ev
from .claim_experiments import (CONVERGED_ME, CONVERGED_PAPER, DELTA, HALF_STEP, HALF_STEP_100HZ,
                                NO_DEFLECTION_BOUND, SAMPLED, THRESHOLD)
from .claim_tools import CannotEvaluate, Claim, Context, Runs, Verdict, cannot, run_test_nodes, safe, tests

__all__ = ["Claim", "Verdict", "Runs", "Context", "CannotEvaluate", "CLAIMS", "claims_by_id", "evaluate_all",
           "run_test_nodes", "test_nodes"]


# ------------------------------------------------------------------------------------------- the registry
M, C5, A6, CED = "models-ch2-4.md", "controllers-ch5.md", "adaptive-ch6.md", "ced-modal-2link.md"


def _c(id, note, lines, statement, value, evaluate, kind="design", scenarios=(), section=""):
    judged_on, experiments = RUNS.get(id, ("", ()))
    return Claim(id, note, lines, statement, value, safe(evaluate), kind, tuple(scenarios), section, judged_on,
                 tuple(experiments))


def _t(id, note, lines, statement, value, *nodes, section=""):
    return _c(id, note, lines, statement, value, tests(*nodes), "test", section=section)


# Which run each simulation claim is judged on, and the experiments its row shows when it differs. The seeds'
# continuous loops (T3-776, §6.4.6, the paper) on the Model Exchange path; the 100 Hz study on the sampled path.
_CH5 = ("me", (DELTA,))
_CH6_CONT = ("me", (SAMPLED,))
_CH6_100HZ = ("cs", (THRESHOLD, HALF_STEP))
_PAPER = ("me", (CONVERGED_PAPER, SAMPLED))
RUNS: dict[str, tuple[str, tuple]] = {
    **{f"C5-S{k}": _CH5 for k in range(1, 16)}, "A6-19": _CH5,
    "A6-5": _CH6_CONT, "A6-6": _CH6_CONT, "A6-7": _CH6_CONT,
    "A6-8": ("me", (SAMPLED, CONVERGED_ME)), "A6-9": ("me", (SAMPLED, CONVERGED_ME)),
    "A6-10": _CH6_CONT, "A6-11": _CH6_CONT, "A6-12": ("me", (SAMPLED, CONVERGED_ME)), "A6-13": _CH6_CONT,
    "A6-14": ("cs", (HALF_STEP_100HZ,)), "A6-15": _CH6_100HZ, "A6-16": _CH6_100HZ, "A6-17": _CH6_100HZ,
    "A6-18": ("cs", (HALF_STEP,)),
    "CED-Fig3": _PAPER, "CED-Fig4": _PAPER, "CED-Fig5": _PAPER, "CED-SecV": ("me", (NO_DEFLECTION_BOUND,)),
}
"""claim id -> (judged_on, experiments)."""

TA = "tests/plant/test_analysis.py::"
TP = "tests/plant/test_physics.py::"
TD = "tests/plant/test_dynamics_paths.py::"
TL = "tests/controllers/test_lyapunov.py::"
TAD = "tests/controllers/test_adaptive.py::"

CLAIMS: list[Claim] = [
    # ---------------------------------------------------------------- models-ch2-4.md §4
    _c("M-C1", M, "349-377", "T'T = I; Rot(X/Y/Z) as in 2.4", "identity", ev.m_c1, section="ch2"),
    _t("M-C2", M, "414-435", "Fig. 2.3 arm G functions", "dP/dtheta = [z1 x P, z2, z3 x l3 y3]",
       TD + "test_rnea_crba_match_lagrange", section="ch2"),
    _t("M-C3", M, "426-445", "Tables 2.1-2.2 give the velocity Jacobian columns", "FD ~1e-10",
       TD + "test_rnea_crba_match_lagrange", TD + "test_crba_columns_are_unit_acceleration_rnea", section="ch2"),
    _t("M-C4", M, "507, 529", "Eq 2.19 H entries; T_H symmetric", "identity", TP + "test_mdot_minus_2c_is_skew",
       section="ch2"),
    _t("M-C5", M, "537, 551-553", "Eq 2.21 R_H_p single entry; R_H not symmetric", "identity",
       TP + "test_mdot_minus_2c_is_skew", section="ch2"),
    _t("M-C6", M, "511-549", "Tables 2.3-2.4 equal dG/dtheta (mixed R/P chain)", "FD ~2e-10",
       TD + "test_random_cases_cover_the_features", TD + "test_rnea_crba_match_lagrange", section="ch2"),
    _t("M-C7", M, "585-587", "I* symmetric positive definite", "SPD", TP + "test_mass_matrix_spd_and_symmetric",
       section="ch2"),
    _t("M-C8", M, "755", "Eq 2.49 equals the Lagrange equations", "1.7e-8 on a random 5-DOF chain",
       TD + "test_rnea_crba_match_lagrange", TD + "test_double_pendulum_closed_form", section="ch2"),
    _t("M-C9", M, "845-847", "Newton-Euler form 2.60 identical to 2.48", "identity",
       TD + "test_rnea_crba_match_lagrange", TD + "test_dynamics_facade_backends_agree", section="ch2"),
    _t("M-C10", M, "643, 805", "dT'w = 0; gyroscopic identity", "identity", TP + "test_mdot_minus_2c_is_skew",
       TP + "test_free_undamped_arm_keeps_energy", section="ch2"),
    _t("M-C11", M, "721-733", "gravity g = [0,0,g], PE = m P'g, g(theta) = sum m G'g", "Z up",
       TD + "test_gravity_forces_are_the_potential_gradient", section="ch2"),
    _c("M-C12", M, "1050-1133", "lumped model: 8 DOF per link, n_beta = 7 n_theta; Fig. 3.4 q in R^24", "24",
       cannot("our lumped links carry only the springs a description lists (plant/description.py); the "
               "all-six-pseudo-joints-per-link counting is a property of the report's notation, not of a model we "
               "run (the 3-link Ch. 4 arm uses up to 8 lumped modes, checked in M-C24/C25)"), section="ch3"),
    _c("M-C13", M, "964-980", "first-order tip rotation W = I + [alpha]x, order independent", "first order",
       cannot("our pseudo-joints compose exact rotations (plant/kinematics.py screw_exp); the first-order "
               "statement is about the report's linearisation and is not a quantity of our model"), section="ch3"),
    _t("M-C14", M, "1014-1022", "modal stiffness integrals constant", "constant",
       TA + "test_clamped_free_link_first_frequency", section="ch3"),
    _t("M-C15", M, "1181-1207", "L = 0 reduction of the DC motor to 3.54; 3.56; 3.59", "algebra",
       "tests/plant/test_motors.py::test_reduced_form_is_the_zero_inductance_limit",
       "tests/plant/test_motors.py::test_voltage_torque_conversion_eq_359", section="ch3"),
    _t("M-C16", M, "1231-1235", "rigid limit K -> inf", "rigid dynamics + rotor inertia",
       TP + "test_stiff_springs_converge_to_rigid_arm_with_rotor_inertia", section="ch4"),
    _t("M-C17", M, "1241-1251", "locked-joint frequencies eig(Lambda2^-1 K), n_beta, configuration dependent",
       "n_beta values", TA + "test_natural_frequencies_three_link_generalized_eigenproblem",
       TA + "test_compliant_joint_two_inertia_frequencies", section="ch4"),
    _t("M-C18", M, "1257", "quasi-static deflection beta = -K^-1(Sigma thetadd + f2)", "formula",
       TA + "test_quasi_static_deflection_matches_full_equilibrium", section="ch4"),
    _t("M-C19", M, "1269", "block inverse 4.7 (Schur complement)", "identity",
       TA + "test_joint_springs_only_inverse_blocks", section="ch4"),
    _t("M-C20", M, "1287-1299", "row j of C zero <=> row j of Lambda2^-1 Sigma zero", "equivalence",
       TA + "test_rows_of_C_and_D_vanish_together", section="ch4"),
    _t("M-C21", M, "1341-1343", "inaccessible to u <=> inaccessible to thetadd", "follows from C20",
       TA + "test_rows_of_C_and_D_vanish_together", section="ch4"),
    _t("M-C22", M, "1349-1368", "Fig. 4.1 accessibility pattern at theta2 = 0 and 90 deg; D as printed", "pattern",
       TA + "test_fig_4_1_lumped_two_link", section="ch4"),
    _t("M-C23", M, "1372-1380", "Fig. 4.2: orthogonal shapes, Sigma as printed, inaccessible iff cos theta2 = 0",
       "pattern", TA + "test_fig_4_2_distributed_two_link", section="ch4"),
    _c("M-C24", M, "1430", "y2 and y3 always accessible in the 3-link arm", "never inaccessible", ev.m_c24,
       section="ch4"),
    _c("M-C25", M, "1432-1476", "Table 4.1 (a)-(f) inaccessible positions", "28 rows", ev.m_c25, section="ch4"),
    _t("M-C26", M, "1486-2022", "Table 4.2 expressions", "26 of 28 blocks", TA + "test_table_4_2_factored_rows",
       TA + "test_three_link_D_matches_reference_vectors", section="ch4"),
    _t("M-C27", M, "1480", "Table 4.2 elements zero for every configuration", "pattern",
       TA + "test_table_4_2_factored_rows", section="ch4"),
    _t("M-C28", M, "1484, 2641-2649", "joint-spring modes always accessible; inverse blocks with joint springs only",
       "identities", TA + "test_joint_springs_always_accessible", TA + "test_joint_springs_only_inverse_blocks",
       section="ch4"),
    _t("M-C29", M, "2100-2114", "Example 1: C = 0, Psi rank 2 of 4, uncontrollable", "rank 2",
       TA + "test_example1_inaccessible_and_uncontrollable", section="ch4"),
    _t("M-C30", M, "2121-2168", "Example 2: I*, f, C, Delta as printed; A, B, determinants; locally controllable",
       "as printed", TA + "test_example2_inertia_nonlinear_terms_and_C", TA + "test_example2_linearisation_at_theta2_90",
       TA + "test_example2_rank_table", section="ch4"),
    # ---------------------------------------------------------------- controllers-ch5.md §13
    _c("C5-C1", C5, "L2672-L2674", "poles (-3,-6,-7) give Kp, Kv, KI", "(-81, -16, 126)", ev.c5_gains([(-3, -6, -7)]),
       section="ch5"),
    _c("C5-C2", C5, "L2943", "poles (-3,-4,-5) and (-1,-2,-3)", "(-47, -12, 60), (-11, -6, 6)",
       ev.c5_gains([(-3, -4, -5), (-1, -2, -3)]), section="ch5"),
    _c("C5-C3", C5, "L2456-L2460, L2702", "eq 5.43 reproduces Case 1 P1-P6 (vibratory P6 printed 299 is wrong)",
       "P1 = 19499 / 37.57 ... P6 = 136022 / 299", ev.c5_p("case1", "Case 1"), section="ch5"),
    _c("C5-C4", C5, "L2947", "eq 5.43 reproduces all Case 2 P values", "P1 = 19380 / 2 ...", ev.c5_p("case2", "Case 2"),
       section="ch5"),
    _c("C5-C5", C5, "L3213-L3217", "P linear in Q: vibratory Q x 100 gives vibratory P x 100", "x 100", ev.c5_c5,
       section="ch5"),
    _c("C5-C6", C5, "L2466", "Kp Kv - KI > 0 in all cases (1170, 504, 60), P positive definite", "1170, 504, 60",
       ev.c5_c6, section="ch5"),
    _t("C5-C7", C5, "L2641-L2664", "Case 1: A1 = J^-1, C = -J^-1, A2 = Lambda1'^-1 + J^-1, C+ = -J", "identities",
       TL + "test_case1_identities_used_by_the_controller", section="ch5"),
    _t("C5-C8", C5, "L2666", "with J = 0 the Case 1 inertia matrix is singular", "singular",
       "tests/plant/test_description.py::test_case1_inverse_block_identities_and_singular_without_rotor_inertia",
       section="ch5"),
    _t("C5-C9", C5, "L2548-L2556", "S^2 = S, v'(I - S) = 0, closed loop [u1; u2] + (I - S) gamma", "identities",
       TL + "test_exact_model_gives_the_ideal_rate_and_the_s_projector", section="ch5"),
    _t("C5-C10", C5, "L2516-L2542", "d(e'Pe)/dt = -e'Qe along the simulated trajectory (exact model)", "identity",
       TL + "test_lyapunov_identity_along_a_closed_loop_run", section="ch5"),
    _t("C5-C11", C5, "L2402-L2408", "projection method impossible for Cases 2 and 3", "B3 singular",
       TL + "test_projection_law_refuses_cases_2_and_3", section="ch5"),
    _t("C5-C12", C5, "L2676-L2682", "f(0) = 0, f(tf) = 1, first two derivatives vanish at both ends", "exact",
       "tests/controllers/test_trajectory.py::test_report_eq_5_70_normalised_polynomial",
       "tests/controllers/test_trajectory.py::test_boundary_conditions_exact", section="ch5"),
    _c("C5-S1", C5, "L2635", "0.1 ms step stable; a larger (unstated) step unstable", "unstated step",
       cannot("not a property of our runs: the seed's runs are continuous, so ours are (the Model Exchange path, "
               "an adaptive implicit solver); and under eq 5.60 the loop has a mode near -5e6 1/s that no explicit "
               "0.1 ms step resolves (fixed-step RK4 agrees with the converged reference only at h = 2e-7 s: "
               "docs/continuous-reference.md, convergence evidence 2), so the seed's step remark cannot be "
               "reproduced as stated; the seed gives no larger step to compare"), kind="sim", section="ch5"),
    _c("C5-S2", C5, "L2704, Fig. 5.5 a-f", "Case 1 joints converge to the references", "qualitative",
       ev.sim(ev.conv("t3776-case1"), "t3776-case1"), "sim", ("t3776-case1",), "ch5"),
    _c("C5-S3", C5, "L2704, Fig. 5.5 g-l", "Case 1 deflections settle to static gravity values, small residual "
       "oscillation", "qualitative", ev.sim(ev.s3, "t3776-case1"), "sim", ("t3776-case1",), "ch5"),
    _c("C5-S4", C5, "L2704, Fig. 5.5 n", "large voltage spike at t ~ 0 on actuator 2", "qualitative",
       ev.sim(ev.s4, "t3776-case1", early=True), "sim", ("t3776-case1",), "ch5"),
    _c("C5-S5", C5, "L2704, Figs. 5.5-5.6 m-r", "small high-frequency voltage ripple at steady state", "qualitative",
       ev.sim(ev.ripple("t3776-case1"), "t3776-case1"), "sim", ("t3776-case1",), "ch5"),
    _c("C5-S6", C5, "L2704, Fig. 5.6", "with +-50 V clipping the response is almost identical", "qualitative",
       ev.sim(ev.s6, "t3776-case1", "t3776-case1-clip50"), "sim", ("t3776-case1", "t3776-case1-clip50"), "ch5"),
    _c("C5-S7", C5, "L2955, Fig. 5.8 a-f", "Case 2 tracking converges despite 30 % payload error", "qualitative",
       ev.sim(ev.conv("t3776-case2"), "t3776-case2"), "sim", ("t3776-case2",), "ch5"),
    _c("C5-S8", C5, "L2955, Fig. 5.8 j-m", "link deflections in decaying envelopes, negligible residual", "qualitative",
       ev.sim(ev.s8, "t3776-case2"), "sim", ("t3776-case2",), "ch5"),
    _c("C5-S9", C5, "L2955", "nonzero static deflection in joint 2, joint 3, beta4, beta6; ~0 in joint 1, beta5, beta7",
       "qualitative", ev.sim(ev.s9, "t3776-case2"), "sim", ("t3776-case2",), "ch5"),
    _c("C5-S10", C5, "L2957, Fig. 5.9", "227 kg vs 68 kg assumed: stable, joints 1-3 visibly degraded", "qualitative",
       ev.sim(ev.s10, "t3776-case2", "t3776-case2-227kg"), "sim", ("t3776-case2", "t3776-case2-227kg"), "ch5"),
    _c("C5-S11", C5, "L2959, Fig. 5.9 d-f", "same run: wrist joints 4-6 barely affected", "qualitative",
       ev.sim(ev.payload_ratio((3, 4, 5), False), "t3776-case2", "t3776-case2-227kg"), "sim",
       ("t3776-case2", "t3776-case2-227kg"), "ch5"),
    _c("C5-S12", C5, "L3219, Fig. 5.12", "Case 3 with the Case 2 P performs satisfactorily", "qualitative",
       ev.sim(ev.s12, "t3776-case3"), "sim", ("t3776-case3",), "ch5"),
    _c("C5-S13", C5, "L3219, Fig. 5.13", "vibratory Q x 100: stable, drastically worse", "qualitative",
       ev.sim(ev.s13, "t3776-case3", "t3776-case3-improper-p"), "sim", ("t3776-case3", "t3776-case3-improper-p"), "ch5"),
    _c("C5-S14", C5, "L2544-L2556, L2580, L3219", "large nominal/vibratory ratio in P2, P4, P5 gives better response",
       "qualitative", ev.sim(ev.s14, "t3776-case3", "t3776-case3-improper-p"), "sim",
       ("t3776-case3", "t3776-case3-improper-p"), "ch5"),
    _c("C5-S15", C5, "L5074", "stable under wrong payload and initial errors, degrades when uncertainty dominates",
       "qualitative", ev.sim(ev.s15, "t3776-case2", "t3776-case2-227kg"), "sim", ("t3776-case2", "t3776-case2-227kg"),
       "ch5"),
    # ---------------------------------------------------------------- adaptive-ch6.md §8
    _t("A6-1", A6, "3541-3595, 3697-3759", "Newton-Euler and Lagrange regressors identical", "identity",
       TAD + "test_regressor_equals_payload_dynamics_both_forms", TAD + "test_regressor_blocks_table_6_1",
       section="ch6"),
    _t("A6-2", A6, "3872, 3904, 3916", "LS closed form a~(t) = e^-st R(t) R(0)^-1 a~(0)", "identity",
       TAD + "test_least_squares_closed_form_on_recorded_trajectory", section="ch6"),
    _t("A6-3", A6, "4136", "V' = -alpha1 e'e - eps'eps/2 - sigma a~'R^-1 a~/2 with continuous updating", "identity",
       TAD + "test_adaptive_lyapunov_identity", section="ch6"),
    _c("A6-4", A6, "4239", "(-3,-4) gives Kp = 7, KI = 12; (-1,-2) gives 3, 2", "7, 12; 3, 2", ev.a6_4, section="ch6"),
    _c("A6-5", A6, "4276, 4466", "3-link trace(R) plateaus at 706.7", "706.7",
       ev.sim(ev.a6_5, "ch6-3link-adaptive"), "sim", ("ch6-3link-adaptive",), "ch6"),
    _c("A6-6", A6, "4276", "3-link: m, m r converge; inertias do not", "qualitative",
       ev.sim(ev.a6_6, "ch6-3link-adaptive"), "sim", ("ch6-3link-adaptive",), "ch6"),
    _c("A6-7", A6, "4274", "3-link: beta1, beta2 settle at gravity offsets (~1-2 mm), beta3 none", "~1-2 mm",
       ev.sim(ev.a6_7, "ch6-3link-adaptive"), "sim", ("ch6-3link-adaptive",), "ch6"),
    _c("A6-8", A6, "4466", "6-link continuous: all 10 estimate errors ~0 within 1.67 s, both sets", "1.67 s",
       ev.sim(ev.a6_8, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-9", A6, "4466", "trace(R) by 1.67 s < 32 (zero) and < 220 (over); later ~4 and ~16", "< 32, < 220; 4, 16",
       ev.sim(ev.a6_9, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-10", A6, "4472", "mass and CoM converge much faster than inertias", "qualitative",
       ev.sim(ev.a6_10, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-11", A6, "4468", "joints 1-3 alike for both sets; zero set: larger wrist overshoot (first 2 s), different "
       "voltages at joints 4 and 6", "qualitative",
       ev.sim(ev.a6_11, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-12", A6, "4472", "zero-initial ends with smaller trace(R) than overestimated", "qualitative",
       ev.sim(ev.a6_12, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-13", A6, "4472", "beta1, beta2 offsets from structural weight; deflections similar for both sets",
       "qualitative", ev.sim(ev.a6_13, "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"), "ch6"),
    _c("A6-14", A6, "4792", "100 Hz (remedies): response similar to continuous", "qualitative",
       ev.sim(ev.a6_14, "ch6-6link-adaptive-zero", "ch6-6link-100hz-zero", "ch6-6link-adaptive-over",
            "ch6-6link-100hz-over"), "sim",
       ("ch6-6link-adaptive-zero", "ch6-6link-100hz-zero", "ch6-6link-adaptive-over", "ch6-6link-100hz-over"), "ch6"),
    _c("A6-15", A6, "4792", "100 Hz zero-initial: estimation stops at 1.07 s with trace R = 41.9", "1.07 s, 41.9",
       ev.sim(ev.stop("ch6-6link-100hz-zero", 1.07, 41.9), "ch6-6link-100hz-zero"), "sim", ("ch6-6link-100hz-zero",),
       "ch6"),
    _c("A6-16", A6, "4792", "100 Hz overestimated: stops at 1.89 s with trace R = 147; inertias not converged",
       "1.89 s, 147", ev.sim(ev.stop("ch6-6link-100hz-over", 1.89, 147.0, ev.inertia_at_stop), "ch6-6link-100hz-over"),
       "sim", ("ch6-6link-100hz-over",), "ch6"),
    _c("A6-17", A6, "4792", "100 Hz: zero-initial again larger wrist overshoot and better excitation", "qualitative",
       ev.sim(ev.a6_17, "ch6-6link-100hz-zero", "ch6-6link-100hz-over"), "sim",
       ("ch6-6link-100hz-zero", "ch6-6link-100hz-over"), "ch6"),
    _c("A6-18", A6, "4951", "non-adaptive at 100 Hz clearly worse: wrist overshoot, beta3 oscillation, wrist voltages",
       "qualitative", ev.sim(ev.a6_18, "ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz"), "sim",
       ("ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz"), "ch6"),
    _c("A6-19", A6, "3442, 2693, 2957", "known-parameter controller stable with payload errors, degrades as the error "
       "grows (68 kg assumed vs 91 / 227 kg)", "qualitative", ev.sim(ev.s15, "t3776-case2", "t3776-case2-227kg"), "sim",
       ("t3776-case2", "t3776-case2-227kg"), "ch6"),
    # ---------------------------------------------------------------- ced-modal-2link.md §4-7
    _c("CED-Table3", CED, "§4, Table 3", "the modal design lands within 0.5 % of every Table 3 entry",
       "Kp = [289, .1156; .1156, 121], Kv(0) = [12.5539, 3.8761; 3.8809, 4.6529], Kv(0.1) = ...", ev.ced_t3,
       section="ced"),
    _c("CED-Table4", CED, "§6, Table 4", "flexible-arm CED gains (Kv row 2 garbled: recompute)",
       "Kp = [324, .1156; .1156, 144], Kv row 1 = [13.3406, 4.1638]", ev.ced_t4, section="ced"),
    _c("CED-Fig3", CED, "§6, Fig. 3", "tip paths of CED and CTC both close to the line; CED a few small fluctuations",
       "qualitative", ev.sim(ev.ced_fig3, "twolink-rigid-ced", "twolink-rigid-ctc"), "sim",
       ("twolink-rigid-ced", "twolink-rigid-ctc"), "ced"),
    _c("CED-Fig4", CED, "§6, Fig. 4", "torques: joint 1 about the same, joint 2 slightly lower with CED", "qualitative",
       ev.sim(ev.ced_fig4, "twolink-rigid-ced", "twolink-rigid-ctc"), "sim", ("twolink-rigid-ced", "twolink-rigid-ctc"),
       "ced"),
    _c("CED-Fig5", CED, "§6, Fig. 5", "step load: PD: CTC better steady state; PID: CED errors to zero with large "
       "overshoot, CTC small decaying", "qualitative",
       ev.sim(ev.ced_fig5, "twolink-rigid-step-pd", "twolink-rigid-step-pid"), "sim",
       ("twolink-rigid-step-pd", "twolink-rigid-step-pid"), "ced"),
    _c("CED-SecV", CED, "§6, Sec. V, Figs. 8-9", "flexible: CED tip accuracy degrades somewhat, CTC only slightly; "
       "CED needs lower torques", "qualitative",
       ev.sim(ev.ced_secv, "twolink-rigid-ced", "twolink-rigid-ctc", "twolink-flexible-ced", "twolink-flexible-ctc"),
       "sim", ("twolink-rigid-ced", "twolink-rigid-ctc", "twolink-flexible-ced", "twolink-flexible-ctc"), "ced"),
]


def claims_by_id() -> dict[str, Claim]:
    return {c.id: c for c in CLAIMS}


def test_nodes() -> list[str]:
    out: list[str] = []
    for c in CLAIMS:
        if c.kind == "test":
            nodes = _NODES.get(c.id, ())
            out += [n for n in nodes if n not in out]
    return out


_NODES: dict[str, tuple[str, ...]] = {}


def _collect_nodes() -> None:
    # the evaluator closures carry their node ids; keep a map for run_test_nodes
    for c in CLAIMS:
        if c.kind == "test":
            fn = c.evaluate.__closure__[0].cell_contents  # the tests(...) function wrapped by _safe
            _NODES[c.id] = tuple(getattr(fn, "nodes", ()))


_collect_nodes()


def evaluate_all(runs: Runs, quick: bool = False, tests: dict | None = None) -> list[tuple[Claim, Verdict]]:
    """Evaluate every claim; the structural test nodes are run once unless ``quick`` (or given)."""
    if tests is None and not quick:
        tests = run_test_nodes(test_nodes())
    ctx = Context(runs=runs, tests=tests, quick=quick)
    return [(c, c.evaluate(ctx)) for c in CLAIMS]
