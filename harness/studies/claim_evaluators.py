"""The evaluators of the claims (harness/studies/claims.py): design claims computed from the recomputed
tables of harness/reference, simulation claims measured on the scenario runs. Each returns a
:class:`~harness.studies.claim_tools.Verdict`; the measured value is always computed, never the source's."""
from __future__ import annotations

import numpy as np

from harness.reference.tables import (CH6_PAYLOAD_TRUE, ced_tables, ch5_tables, rotation_check, table_4_1,
                                      y2_y3_inaccessible)

from .claim_tools import CannotEvaluate, Context, Runs, Verdict, agree, at, beta, err, est, f, nt, rms, volt, win


# ---------------------------------------------------------------------------------------- design claims
def m_c1(ctx):
    worst, ok_sign = rotation_check()
    return agree(worst < 1e-14 and ok_sign, f"max |T'T - I| = {worst:.1e} over 60 rotations; Rot(Z) column 1 = "
                  f"[c, s, 0]: {ok_sign}")


def m_c24(ctx):
    n2, n3 = y2_y3_inaccessible()
    return agree(n2 == 0 and n3 == 0, f"grid points where inaccessible: y2 {n2}, y3 {n3} (of 49, all 8 springs)")


def m_c25(ctx):
    rows = table_4_1()
    bad = [f"({r['mode']} of {r['subset']})" for r in rows if not r["agrees"]]
    expected_bad = {"(z2 of x2z2)", "(x3 of x3)", "(x3 of x3z3)"}
    return Verdict(f"{len(rows) - len(bad)} of {len(rows)} printed rows equal the scanned sets; differ: "
                   f"{', '.join(bad) or 'none'}",
                   "agrees" if set(bad) <= expected_bad else "differs",
                   "the differing rows are exactly the ones the reference marks [X] ((d) row 2, (e) rows 1-2): "
                   "see the Table 4.1 section" if set(bad) <= expected_bad else "rows beyond the known [X] ones differ")


def c5_gains(poles_list):
    def ev(ctx):
        g = ch5_tables()["gains"]
        parts, ok = [], True
        for p in poles_list:
            comp = tuple(float(x) for x in g[p]["computed"])
            parts.append(f"{p} -> {tuple(round(x, 9) for x in comp)}")
            ok &= np.allclose(comp, g[p]["printed"], atol=1e-9)
        return agree(ok, "; ".join(parts))
    return ev


def c5_p(case, label):
    def ev(ctx):
        rows = ch5_tables()["P"][case]["rows"]
        bad = [r for r in rows if not r["within_last_digit"]]
        meas = f"{len(rows) - len(bad)} of {len(rows)} printed values within one unit of the last digit"
        if bad:
            meas += "; off: " + ", ".join(f"{r['block']} {r['part']} printed {r['printed']} computed "
                                          f"{r['computed']:.5g}" for r in bad)
        if case == "case1":
            known = all(r["block"] == "P6" and r["part"] == "vibratory" for r in bad)
            return Verdict(meas, "agrees" if known else "differs",
                           "only the vibratory P6 differs, as the reference derives (printed 299 vs 228.96)" if known
                           else "P blocks other than the known misprint differ")
        return agree(not bad, meas, "", "printed values differ from eq 5.43")
    return ev


def c5_c5(ctx):
    P = ch5_tables()["P"]
    r2 = {(r["block"], r["part"]): r["computed"] for r in P["case2"]["rows"]}
    r3 = {(r["block"], r["part"]): r["computed"] for r in P["case3b"]["rows"]}
    ratios = [r3[(b, "vibratory")] / r2[(b, "vibratory")] for b in ("P1", "P2", "P3", "P4", "P5", "P6")]
    nom = max(abs(r3[(b, "nominal")] / r2[(b, "nominal")] - 1) for b in ("P1", "P2", "P3", "P4", "P5", "P6"))
    return agree(np.allclose(ratios, 100, rtol=1e-9) and nom < 1e-12,
                  f"vibratory P ratio case3b/case2: {f(ratios, 6)}; nominal unchanged to {nom:.1e}")


def c5_c6(ctx):
    g = ch5_tables()
    m = [g["gains"][p]["KpKv_minus_KI"] for p in ((-3, -6, -7), (-3, -4, -5), (-1, -2, -3))]
    eig = [g["P"][c]["min_eig"] for c in ("case1", "case2", "case3b")]
    return agree(np.allclose(m, (1170, 504, 60)) and min(eig) > 0,
                  f"Kp Kv - KI = {f(m, 6)}; smallest eigenvalue of P per case {f(eig, 3)}")


def a6_4(ctx):
    return c5_gains([(-3, -4), (-1, -2)])(ctx)


def ced_t3(ctx):
    c = ced_tables()
    r0, r1 = c[("table3", 0.0)], c[("table3", 0.1)]
    worst = max(r0["rel_Kv"], r1["rel_Kv"], r0["rel_Kp"], r1["rel_Kp"])
    return agree(worst < 0.005, f"max relative deviation over Kp and Kv, theta_2e = 0 and 0.1: {100 * worst:.4f} %")


def ced_t4(ctx):
    r = ced_tables()["table4"]
    return agree(max(r["rel_Kp"], r["rel_Kv_row1"]) < 0.005,
                  f"Kp max rel. dev. {100 * r['rel_Kp']:.4f} %, Kv row 1 {100 * r['rel_Kv_row1']:.4f} %; "
                  f"recomputed Kv row 2 = {f(r['Kv'][1], 6)} (printed row garbled)")


# -------------------------------------------------------------------------------------- simulation claims
def status_line(runs: Runs, name: str, variant=None) -> str:
    s = runs.summary(name, variant)
    return f"{name}{'/' + variant if variant else ''}: {s.get('status')} at t = {f(s.get('t_end'))} s"


def require_ok(runs: Runs, *names) -> None:
    for n in names:
        s = runs.summary(n)
        if s.get("status") != "ok":
            raise Diverged(f"{n} ended {s.get('status')} at t = {f(s.get('t_end'))} s: {str(s.get('message'))[:160]}")


class Diverged(Exception):
    pass


def sim(fn, *names, early: bool = False):
    """A simulation claim on the runs ``names``. When a run did not end ok, the claim is still measured on the
    recorded part, and the verdict is "differs" unless ``early`` (the claim is about the start of the run)."""
    def ev(ctx: Context) -> Verdict:
        try:
            require_ok(ctx.runs, *names)
        except Diverged as exc:
            try:
                part = fn(ctx.runs)
                inner = f"on the recorded part: {part.measured} ({part.verdict})"
            except Exception as e2:  # the measure itself may need the whole run
                part, inner = None, f"not measurable on the recorded part ({type(e2).__name__})"
            if early and part is not None:
                return Verdict(f"{inner}; note: {exc}", part.verdict, "the claim concerns the start of the run")
            why = "our run did not complete (a divergence bound was exceeded): see the experiment column"
            return Verdict(f"{exc}; {inner}", "differs", why)
        return fn(ctx.runs)
    return ev


def conv(name):
    def ev(runs):
        s = runs.series(name)
        e = err(s, nt(s))
        return agree(bool(np.max(np.abs(e[-1])) < 0.05 * max(np.max(np.abs(e[0])), 1e-3) or np.max(np.abs(e[-1])) < 0.05),
                      f"|e(t_end)| = {f(np.abs(e[-1]))} deg vs |e(0)| = {f(np.abs(e[0]))} deg",
                      "final errors below 5 % of the initial ones", "errors not converged by the end of the run")
    return ev


def s3(runs):
    s = runs.series("t3776-case1")
    b = beta(s)
    late = win(s, s.times[-1] - 2.0)
    mean, std = np.mean(b[late], 0), np.std(b[late], 0)
    ok = bool(np.all(std <= 0.2 * np.maximum(np.abs(mean), 1e-12) + 1e-7))
    return agree(ok, f"last 2 s: mean beta (rad) {f(mean)}; std {f(std, 2)}",
                  "deflections settle to static values with small residual oscillation",
                  "residual oscillation not small against the static value")


def s4(runs):
    s = runs.series("t3776-case1")
    v = volt(s)
    early = win(s, None, 0.1)
    late = win(s, 0.5)
    pk = np.max(np.abs(v[early]), 0)
    rest = np.max(np.abs(v[late]), 0)
    j = int(np.argmax(pk / np.maximum(rest, 1e-9)))
    return agree(j == 1 and pk[1] > 2 * rest[1],
                  f"peak |V| for t < 0.1 s: {f(pk)} V; after 0.5 s: {f(rest)} V; largest spike ratio on actuator {j + 1}")


def ripple(name):
    def ev(runs):
        s = runs.series(name)
        v = volt(s)
        late = win(s, s.times[-1] - 2.0)
        dt = float(np.mean(np.diff(s.times)))
        k = max(int(round(0.1 / dt)), 1)
        vv = v[late]
        smooth = np.array([np.convolve(vv[:, j], np.ones(k) / k, mode="same") for j in range(vv.shape[1])]).T
        rip = np.std((vv - smooth)[k:-k], 0) if len(vv) > 3 * k else np.std(vv, 0)
        peak = np.max(np.abs(v), 0)
        rel = rip / np.maximum(peak, 1e-9)
        return agree(bool(np.max(rel) < 0.05) and bool(np.max(rip) > 0),
                      f"ripple (std of V minus its 0.1 s moving mean, last 2 s) {f(rip, 2)} V = {f(100 * rel, 2)} % of peak |V|",
                      "small, nonzero high-frequency ripple at steady state", "ripple absent or not small")
    return ev


def s6(runs):
    a, b = runs.series("t3776-case1"), runs.series("t3776-case1-clip50")
    n = min(len(a), len(b))
    d = np.max(np.abs(err(a, 6)[:n] - err(b, 6)[:n]))
    ra, rb = rms(err(a, 6)), rms(err(b, 6))
    return agree(d < 1.0, f"max |theta_clip - theta_unclipped| = {f(d)} deg; RMS error ratio clip/unclipped "
                  f"{f(rb / np.maximum(ra, 1e-12))}", "almost identical (< 1 deg everywhere)", "the clipped run differs")


def s8(runs):
    s = runs.series("t3776-case2")
    b = beta(s)[:, 3:]
    t_end = s.times[-1]
    first, last = win(s, 0.0, 2.0), win(s, t_end - 2.0)
    a1 = np.std(b[first], 0)
    a2 = np.std(b[last], 0)
    return agree(bool(np.all(a2 < 0.2 * np.maximum(a1, 1e-12))),
                  f"link deflections beta4-7: oscillation std first 2 s {f(a1, 2)} m, last 2 s {f(a2, 2)} m",
                  "decaying to negligible residual oscillation", "residual oscillation not negligible")


def s9(runs):
    s = runs.series("t3776-case2")
    b = beta(s)
    mean = np.abs(np.mean(b[win(s, s.times[-1] - 1.0)], 0))
    mx = np.max(np.abs(b), 0)
    rel = mean / np.maximum(mx, 1e-15)
    nonzero = [1, 2, 3, 5]  # joint 2, joint 3, beta4, beta6 (0-based indices of beta)
    zero = [0, 4, 6]
    ok = all(rel[i] > 0.2 for i in nonzero) and all(rel[i] < 0.2 or mean[i] < 1e-2 * np.max(mean) for i in zero)
    return agree(ok, f"|mean beta| last 1 s: {f(mean, 2)}; as fraction of peak |beta|: {f(rel, 2)}",
                  "nonzero static offset in joints 2, 3, beta4, beta6; about zero in joint 1, beta5, beta7",
                  "the pattern of static offsets differs")


def payload_ratio(joints, expect_degraded):
    def ev(runs):
        a, b = runs.series("t3776-case2"), runs.series("t3776-case2-227kg")
        ra, rb = rms(err(a, 6)), rms(err(b, 6))
        r = rb / np.maximum(ra, 1e-12)
        sel = r[list(joints)]
        ok = bool(np.all(sel > 1.5)) if expect_degraded else bool(np.all(sel < 1.5))
        return agree(ok, f"RMS tracking error ratio 227 kg / 91 kg per joint: {f(r)} (joints "
                      f"{[j + 1 for j in joints]}: {f(sel)})",
                      "", "threshold used: ratio > 1.5 means visibly degraded, < 1.5 barely affected")
    return ev


def s12(runs):
    s = runs.series("t3776-case3")
    e = err(s, 6)
    return agree(bool(np.max(np.abs(e[-1])) < 0.5), f"final |e| {f(np.abs(e[-1]))} deg; RMS {f(rms(e))} deg",
                  "satisfactory: final errors below 0.5 deg", "final errors above 0.5 deg")


def improper_ratio(runs, suffix: str = "") -> float:
    a, b = runs.series("t3776-case3" + suffix), runs.series("t3776-case3-improper-p" + suffix)
    return float(np.sqrt(np.mean(rms(err(b, 6)) ** 2)) / max(np.sqrt(np.mean(rms(err(a, 6)) ** 2)), 1e-12))


def s13(runs):
    r = improper_ratio(runs)
    measured = f"RMS tracking error ratio improper P / proper P: {f(r, 6)}"
    why_bad = ("not drastically worse (threshold 2x): P acts only through u3 (v = P2 e1 + P4 e2 + P5 e3) and the "
               "minimum-norm u3 enforces eta'u3 + mu = 0 whatever P is, so in a continuous loop both P give "
               "nearly the same motion")
    return agree(r > 2.0, measured, "stable and drastically worse (> 2x)", why_bad)


def s14(runs):
    P = ch5_tables()["P"]
    def ratio(case, blk):
        rows = {(r["block"], r["part"]): r["computed"] for r in P[case]["rows"]}
        return abs(rows[(blk, "nominal")] / rows[(blk, "vibratory")])
    r2 = [ratio("case2", b) for b in ("P2", "P4", "P5")]
    r3 = [ratio("case3b", b) for b in ("P2", "P4", "P5")]
    v = s13(runs)
    return Verdict(f"nominal/vibratory ratio of P2, P4, P5: Case 2 {f(r2)}, Case 3b {f(r3)}; {v.measured}",
                   v.verdict, "the larger ratio (Case 2 P) gives the better response" if v.verdict == "agrees"
                   else v.why)


def s15(runs):
    ok, line = runs.ok("t3776-case2-227kg")
    v = payload_ratio((0, 1, 2), True)(runs)
    return Verdict(f"227 kg run {line}; {v.measured}", "agrees" if ok and v.verdict == "agrees" else "differs",
                   v.why)


def s10(runs):
    ok, line = runs.ok("t3776-case2-227kg")
    v = payload_ratio((0, 1, 2), True)(runs)
    return Verdict(f"{line}; {v.measured}", "agrees" if ok and v.verdict == "agrees" else "differs", v.why)


# ---- Ch. 6


def est_err(runs, name):
    s = runs.series(name)
    true = np.asarray(runs.summary(name).get("true_payload") or CH6_PAYLOAD_TRUE, float)
    return s, est(s) - true, true


def a6_5(runs):
    s = runs.summary("ch6-3link-adaptive")
    tr = s.get("final_trace_R")
    series = runs.series("ch6-3link-adaptive")
    trc = series["controller.trace_R"]
    half = trc[at(series, series.times[-1] / 2)]
    dev = (tr - 706.7) / 706.7
    return agree(abs(dev) < 0.05, f"trace R at t_end = {f(tr, 5)} (at t_end/2: {f(half, 5)}); {100 * dev:+.1f} % "
                  "from the source", "plateau within 5 %",
                  "the plateau level depends on the excitation, i.e. on the reconstructed 3-link geometry and "
                  "trajectory (adaptive-ch6.md §4.2: Tables 6.2-6.5 are lost) and R(0) = 1e3 I")


def a6_6(runs):
    s, err, true = est_err(runs, "ch6-3link-adaptive")
    rel = np.abs(err[-1]) / np.abs(true)
    ok = bool(np.all(rel[:4] < 0.1) and np.any(rel[4:] > 0.1))
    return agree(ok, f"final |error|/true: m, m r: {f(rel[:4], 2)}; inertias: {f(rel[4:], 2)}",
                  "", "threshold: 10 % of the true value")


def a6_7(runs):
    s = runs.series("ch6-3link-adaptive")
    b = beta(s)
    mean = np.mean(b[win(s, s.times[-1] - 1.0)], 0) * 1000
    ok = abs(mean[0]) > 0.1 and abs(mean[1]) > 0.1 and abs(mean[2]) < 0.1 * max(abs(mean[0]), abs(mean[1]))
    return agree(bool(ok), f"mean beta over the last 1 s: {f(mean)} mm", "",
                  "expected beta1, beta2 nonzero (~1-2 mm) and beta3 near zero")


def a6_8(runs):
    parts, ok = [], True
    for n in ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"):
        s, err, true = est_err(runs, n)
        i = at(s, 1.67)
        r = np.linalg.norm(err[i]) / max(np.linalg.norm(err[0]), 1e-12)
        rel = np.max(np.abs(err[i]) / np.abs(true))
        parts.append(f"{n.split('-')[-1]}: |a~(1.67)|/|a~(0)| = {f(r, 3)}, max per-parameter error {100 * rel:.2g} %")
        ok &= rel < 0.05
    return agree(bool(ok), "; ".join(parts), "all ten estimates within 5 % of the truth at 1.67 s",
                  "threshold 5 % per parameter at 1.67 s")


def a6_9(runs):
    vals, ok = [], True
    for n, lim, late in (("ch6-6link-adaptive-zero", 32, 4), ("ch6-6link-adaptive-over", 220, 16)):
        s = runs.series(n)
        tr = s["controller.trace_R"]
        a, b = tr[at(s, 1.67)], tr[-1]
        vals.append(f"{n.split('-')[-1]}: trace R(1.67 s) = {f(a, 4)} (source < {lim}), at t_end = {f(b, 3)} "
                    f"(source ~{late}), still falling: {bool(tr[-1] < tr[at(s, s.times[-1] - 1.0)])}")
        ok &= a < lim
    return agree(bool(ok), "; ".join(vals), "",
                  "trace R falls with the excitation the motion gives, i.e. with readings the seed leaves open "
                  "(spring placement of the lost Fig. 6.5, twist convention, start deflection: "
                  "docs/continuous-reference.md); the experiments show it is not the numerics")


def t_conv(s, err, true, idx, tol=0.05):
    rel = np.abs(err[:, idx]) / np.abs(true[idx])
    bad = np.where(np.any(rel > tol, axis=1))[0]
    return float(s.times[bad[-1] + 1]) if len(bad) and bad[-1] + 1 < len(s.times) else (
        float("inf") if len(bad) else float(s.times[0]))


def a6_10(runs):
    parts, ok = [], True
    for n in ("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over"):
        s, err, true = est_err(runs, n)
        t1 = t_conv(s, err, true, slice(0, 4))
        t2 = t_conv(s, err, true, slice(4, 10))
        parts.append(f"{n.split('-')[-1]}: mass/CoM within 5 % from {f(t1)} s, inertias from {f(t2)} s")
        ok &= t1 < t2
    return agree(bool(ok), "; ".join(parts))


def a6_11(runs, pair=("ch6-6link-adaptive-zero", "ch6-6link-adaptive-over")):
    a, b = runs.series(pair[0]), runs.series(pair[1])
    n = min(len(a), len(b))
    ea, eb = err(a, 6)[:n], err(b, 6)[:n]
    d13 = np.max(np.abs(ea[:, :3] - eb[:, :3]))
    w = win(a, None, 2.0)[:n]
    wa, wb = np.max(np.abs(ea[w, 3:])), np.max(np.abs(eb[w, 3:]))
    va, vb = volt(a)[:n], volt(b)[:n]
    dv = [float(np.max(np.abs(va[:, j] - vb[:, j])) / max(np.max(np.abs(va[:, j])), 1e-9)) for j in range(6)]
    ok = d13 < 0.2 * max(np.max(np.abs(ea[:, :3])), 1e-9) and wa > wb and max(dv[3], dv[5]) > max(dv[:3])
    return agree(bool(ok), f"max |e_zero - e_over| joints 1-3 = {f(d13)} deg; wrist peak |e| t < 2 s: zero "
                  f"{f(wa)} deg vs over {f(wb)} deg; relative voltage difference per joint {f(dv, 2)}")


def a6_12(runs):
    a = runs.summary("ch6-6link-adaptive-zero").get("final_trace_R")
    b = runs.summary("ch6-6link-adaptive-over").get("final_trace_R")
    return agree(a < b, f"final trace R: zero {f(a, 4)}, over {f(b, 4)}")


def a6_13(runs):
    a, b = runs.series("ch6-6link-adaptive-zero"), runs.series("ch6-6link-adaptive-over")
    n = min(len(a), len(b))
    ba, bb = beta(a)[:n], beta(b)[:n]
    mean = np.mean(ba[win(a, a.times[-1] - 1.0)[:n]], 0) * 1000
    diff = np.max(np.abs(ba - bb), 0) / np.maximum(np.max(np.abs(ba), 0), 1e-12)
    ok = abs(mean[0]) > 0.1 and abs(mean[1]) > 0.1 and np.all(diff[:2] < 0.3)
    return agree(bool(ok), f"static beta (last 1 s) {f(mean)} mm; max |beta_zero - beta_over| / max |beta| {f(diff, 2)}")


def a6_14(runs):
    parts, ok = [], True
    for c, h in (("ch6-6link-adaptive-zero", "ch6-6link-100hz-zero"), ("ch6-6link-adaptive-over", "ch6-6link-100hz-over")):
        rc = rms(err(runs.series(c), 6))
        rh = rms(err(runs.series(h), 6))
        r = np.sqrt(np.mean(rh ** 2)) / max(np.sqrt(np.mean(rc ** 2)), 1e-12)
        parts.append(f"{c.split('-')[-1]}: RMS error 100 Hz / continuous = {f(r)}")
        ok &= 0.5 < r < 2.0
    return agree(bool(ok), "; ".join(parts), "similar (ratio within 0.5-2)", "ratio outside 0.5-2")


def stop(name, t_src, tr_src, extra=None):
    def ev(runs):
        s = runs.summary(name)
        t, tr = s.get("estimation_stop_time_s"), s.get("trace_R_at_stop")
        if t is None:
            return Verdict(f"estimation never stopped (final trace R {f(s.get('final_trace_R'), 4)})", "differs",
                           "the termination rule (drop < 0.5 per 10 ms update) never fired")
        meas = f"stops at {t:.3f} s (source {t_src}: {t - t_src:+.2f} s), trace R = {f(tr, 4)} (source {tr_src}: " \
               f"{100 * (tr - tr_src) / tr_src:+.0f} %)"
        if extra:
            meas += "; " + extra(runs, t)
        ok = abs(t - t_src) <= 0.1 * t_src and abs(tr - tr_src) <= 0.1 * tr_src
        return agree(ok, meas, "within 10 %",
                      "the stop is the instant trace R's drop per 10 ms update crosses the threshold, where the "
                      "excitation weakens: a threshold crossing that moves with the threshold itself (experiment) "
                      "and, by ~1 s each, with the spring placement, start deflection and twist convention the "
                      "seed leaves open (issue 15); the seed's value cannot be pinned by its text")
    return ev


def inertia_at_stop(runs, t):
    s, err, true = est_err(runs, "ch6-6link-100hz-over")
    i = at(s, t)
    rel = np.abs(err[i, 4:]) / np.abs(true[4:])
    return f"inertia errors at the stop {f(100 * rel, 2)} % (not converged: {bool(np.max(rel) > 0.05)})"


def a6_17(runs):
    z, o = runs.summary("ch6-6link-100hz-zero"), runs.summary("ch6-6link-100hz-over")
    a, b = runs.series("ch6-6link-100hz-zero"), runs.series("ch6-6link-100hz-over")
    n = min(len(a), len(b))
    w = win(a, None, 2.0)[:n]
    wa, wb = np.max(np.abs(err(a, 6)[:n][w, 3:])), np.max(np.abs(err(b, 6)[:n][w, 3:]))
    ta = z.get("trace_R_at_stop") or z.get("final_trace_R")
    tb = o.get("trace_R_at_stop") or o.get("final_trace_R")
    return agree(bool(wa > wb and ta < tb), f"wrist peak |e| t < 2 s: zero {f(wa)} vs over {f(wb)} deg; trace R at "
                  f"stop: zero {f(ta, 4)} vs over {f(tb, 4)}")


def a6_18(runs):
    ad, na = runs.series("ch6-6link-100hz-over"), runs.series("ch6-6link-nonadaptive-100hz")
    ea, en = err(ad, 6), err(na, 6)
    wa, wn = np.max(np.abs(ea[:, 3:])), np.max(np.abs(en[:, 3:]))
    la, ln = win(ad, ad.times[-1] - 3.0), win(na, na.times[-1] - 3.0)
    b3a, b3n = np.std(beta(ad)[la, 2]), np.std(beta(na)[ln, 2])
    va, vn = np.max(np.abs(volt(ad)[:, 3:])), np.max(np.abs(volt(na)[:, 3:]))
    ok = wn > 1.2 * wa and b3n > 1.2 * b3a and vn > 1.2 * va
    return agree(bool(ok), f"non-adaptive / adaptive: wrist peak |e| {f(wn)} / {f(wa)} deg; beta3 std last 3 s "
                  f"{f(b3n, 2)} / {f(b3a, 2)} m; wrist peak |V| {f(vn)} / {f(va)} V",
                  "clearly worse on all three (> 1.2x)", "threshold 1.2x on each")


# ---- CED paper
def ced_fig3(runs):
    """Fig. 3's "close to the line" judged where it can be: against the desired tip path. The eq-28 joint path
    is a quintic in joint space, so the desired tip itself bows off the straight line (by 0.065 m); a tip
    perfectly tracking it is as far from the line, and only the error from the desired path measures the
    controller (issue 15 item 5)."""
    s = {c: runs.summary(f"twolink-rigid-{c}") for c in ("ced", "ctc")}
    err = {c: s[c].get("max_tip_path_error_m") for c in s}
    rms = {c: s[c].get("rms_tip_path_error_m") for c in s}
    line = {c: s[c].get("max_tip_line_deviation_m") for c in s}
    if any(v is None for v in err.values()):
        raise CannotEvaluate("no tip path error in the summaries (theta_ref not recorded)")
    return agree(bool(err["ced"] < 0.01 and err["ctc"] < 0.01),
                 f"max / RMS tip distance from the desired path: CED {f(err['ced'])} / {f(rms['ced'])} m, CTC "
                 f"{f(err['ctc'])} / {f(rms['ctc'])} m (from the straight line: CED {f(line['ced'])}, CTC "
                 f"{f(line['ctc'])} m, the desired path's own bow)",
                 "both within 1 cm of the desired path", "threshold 1 cm on the desired tip path (eq 28)")


def ced_fig4(runs):
    a = np.asarray(runs.summary("twolink-rigid-ced").get("max_torque"), float)
    b = np.asarray(runs.summary("twolink-rigid-ctc").get("max_torque"), float)
    r = a / b
    return agree(bool(0.8 < r[0] < 1.25 and r[1] < 1.0), f"peak |torque| CED/CTC: joint 1 {f(r[0])}, joint 2 {f(r[1])} "
                  f"(CED {f(a)}, CTC {f(b)} N m)")


def ced_fig5(runs):
    parts, ok = [], True
    for sc in ("twolink-rigid-step-pd", "twolink-rigid-step-pid"):
        fin = {}
        pk = {}
        for v in ("ced", "ctc"):
            s = runs.series(sc, v)
            e = err(s, 2)
            fin[v] = np.abs(e[-1])
            pk[v] = np.max(np.abs(e), 0)
        parts.append(f"{sc.split('-')[-1].upper()}: final |e| CED {f(fin['ced'])}, CTC {f(fin['ctc'])} deg; "
                     f"peak |e| CED {f(pk['ced'])}, CTC {f(pk['ctc'])} deg")
        if sc.endswith("pd"):
            ok &= bool(np.all(fin["ctc"] < fin["ced"]))
        else:
            ok &= bool(np.all(fin["ced"] < 0.05 * pk["ced"] + 1e-3) and np.all(pk["ced"] > pk["ctc"]))
    return agree(ok, "; ".join(parts))


def ced_secv(runs):
    dr = {c: runs.summary(f"twolink-rigid-{c}").get("max_tip_line_deviation_m") for c in ("ced", "ctc")}
    df = {c: runs.summary(f"twolink-flexible-{c}").get("max_tip_line_deviation_m") for c in ("ced", "ctc")}
    tf = {c: np.asarray(runs.summary(f"twolink-flexible-{c}").get("max_torque"), float) for c in ("ced", "ctc")}
    dur = runs.summary("twolink-flexible-ced").get("t_end")
    ok = df["ced"] / dr["ced"] > df["ctc"] / dr["ctc"] and bool(np.all(tf["ced"] <= tf["ctc"]))
    return agree(bool(ok), f"tip deviation flexible/rigid: CED {f(df['ced'] / dr['ced'])}, CTC "
                  f"{f(df['ctc'] / dr['ctc'])}; flexible peak |torque| CED {f(tf['ced'])} vs CTC {f(tf['ctc'])} N m "
                  f"(flexible runs end at {f(dur)} s)")
