"""The Markdown pieces the reproduction report (harness/studies/reproduce.py, REPORT.md) and the update-rate
study (harness/studies/update_study.py, STUDY.md) share: the key numbers against the report's, and the
update-rate study's section."""
from __future__ import annotations

from typing import Any

import numpy as np

from .claim_tools import CannotEvaluate

__all__ = ["md", "key_numbers", "study_md", "settings_text", "summary_settings"]


def md(text: Any) -> str:
    """Text for a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


def _first(v):
    return next(iter(v.values()), None) if isinstance(v, dict) else v


def _seconds(x) -> str:
    x = float(x)
    return f"{x * 1e3:g} ms" if x < 1 else f"{x:g} s"


def settings_text(interface, solver=None, rtol=None, base_step=None, update_mode=None, update_interval=None) -> str:
    """How a run integrates its loop, in a few words: "ME, BDF rtol 1e-06" or "CS, step 1 ms, mode A every 10 ms"."""
    if interface == "me":
        return f"ME, {solver} rtol {float(rtol):g}"
    out = f"CS, step {_seconds(base_step)}" if base_step else "CS"
    if update_interval and base_step and abs(float(update_interval) - float(base_step)) > 1e-12:
        out += f", mode {update_mode} every {_seconds(update_interval)}"
    return out


def summary_settings(summary: dict) -> str:
    """:func:`settings_text` of a run's summary.json (with variants: the first variant's, they share them)."""
    g = lambda k: _first(summary.get(k))
    return settings_text(g("interface") or "cs", g("solver"), g("rtol"), g("base_step"), g("update_mode"),
                         g("update_interval"))


def study_md(study: dict, fig_rel: str, runs, stable_error_deg: float) -> list[str]:
    """The update-rate study's section: settings, figure, sweep table, stability limits, ablation."""
    L = ["## Update-rate study (adaptive-ch6.md §5)", "",
         "Settings: ch6-6link, base step 1 ms; adaptive controller at the §6.6 settings (rho = alpha1 = 1e-6, "
         "R(0) = 1e4 I, termination when trace R drops by < 0.5 per *update*, zero initial estimate); CTC baseline "
         "with the controller FMU's default gains. Modes: A = model terms held over the interval (state feedback "
         "every step), B = whole control output held, C = held and applied one interval late. "
         f"Stable = status ok (errors inside the divergence bounds all run long) and every final tracking error < "
         f"{stable_error_deg:g} deg. CTC has no mode A (no model terms to hold: its FMU declares no "
         "model_update_interval).", "",
         f"![tracking error against update interval]({fig_rel})", "",
         "| controller | mode | interval (ms) | status | RMS err (deg) | peak err (deg) | peak deflection | "
         "peak \\|V\\| (V) | final max \\|e\\| (deg) | final estimate error | stop time (s) | trace R at stop | "
         "final trace R |", "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    f = lambda x, d=4: "—" if x is None else (f"{x:.{d}g}" if isinstance(x, (int, float)) else str(x))
    for r in study["rows"]:
        L.append(f"| {r['controller']} | {r['mode']} | {r['interval_ms']} | {r['status']} | {f(r['rms_err_deg'])} | "
                 f"{f(r['peak_err_deg'])} | {f(r['peak_deflection'])} | {f(r['peak_voltage_V'])} | {f(r['final_err_deg'])} | "
                 f"{f(r['final_estimate_error_norm'])} | {f(r['estimation_stop_time_s'])} | {f(r['trace_R_at_stop'])} | "
                 f"{f(r['final_trace_R'])} |")
    L += ["", "Largest interval that stays stable (every shorter interval stable too):", "",
          "| controller | mode | limit (ms) |", "|---|---|---|"]
    for (ctrl, mode), lim in sorted(study["limits"].items()):
        L.append(f"| {ctrl} | {mode} | {lim if lim is not None else 'none of the tried'} |")
    L += ["", "Ablation: 100 Hz parameter hold with and without the §6.6 remedies", "",
          "| run | remedies | status | RMS err (deg, per joint) | peak \\|V\\| (V) | stop time (s) | trace R at stop | "
          "final trace R | final estimate error |", "|---|---|---|---|---|---|---|---|---|"]
    pairs = [("ch6-6link-100hz-zero", "rho 1e-6, R0 1e4 I, termination 0.5"),
             ("ch6-6link-100hz-over", "rho 1e-6, R0 1e4 I, termination 0.5")]
    pairs += [(k, "none: rho 1e-3, R0 1e3 I, no termination") for k in study["ablation"]]
    for name, rem in pairs:
        try:
            s = study["ablation"][name] if name in study["ablation"] else runs.summary(name)
        except CannotEvaluate:
            L.append(f"| {name} | {rem} | not run in this form | | | | | | |")
            continue
        g = lambda k: s.get(k)
        vmax = g("max_voltage_V")
        L.append(f"| {name} | {rem} | {g('status')} | {md(np.round(g('rms_tracking_error_deg') or [], 3).tolist())} | "
                 f"{f(max(vmax) if vmax else None)} | {f(g('estimation_stop_time_s'))} | {f(g('trace_R_at_stop'))} | "
                 f"{f(g('final_trace_R'))} | {f(g('final_estimate_error_norm'))} |")
    return L


def key_numbers(runs) -> list[str]:
    """The key numbers of the 100 Hz and continuous Ch. 6 runs against the report's."""
    L = ["## Key numbers: source vs measured", "", "| quantity | run | source | measured | deviation |",
         "|---|---|---|---|---|"]

    def add(q, name, src, fn):
        try:
            run = f"{name} ({summary_settings(runs.summary(name))})"
        except CannotEvaluate:
            run = f"{name} (not run)"
        try:
            val = fn()
        except (CannotEvaluate, KeyError, TypeError, IndexError) as exc:
            L.append(f"| {q} | {run} | {src} | not measured ({md(exc)}) | — |")
            return
        if val is None:
            L.append(f"| {q} | {run} | {src} | none (never happened in our run) | — |")
            return
        dev = f"{val - src:+.3g} ({100 * (val - src) / src:+.0f} %)" if isinstance(src, (int, float)) else "—"
        L.append(f"| {q} | {run} | {src} | {val:.4g} | {dev} |")

    def tr_at(name, t):
        s = runs.series(name)
        return float(s["controller.trace_R"][int(np.argmin(np.abs(s.times - t)))])

    z100, o100, zc, oc = ("ch6-6link-100hz-zero", "ch6-6link-100hz-over", "ch6-6link-adaptive-zero",
                          "ch6-6link-adaptive-over")
    add("100 Hz zero-initial: estimation stop time (s)", z100, 1.07,
        lambda: runs.summary(z100).get("estimation_stop_time_s"))
    add("100 Hz zero-initial: trace R at stop", z100, 41.9, lambda: runs.summary(z100).get("trace_R_at_stop"))
    add("100 Hz overestimated: estimation stop time (s)", o100, 1.89,
        lambda: runs.summary(o100).get("estimation_stop_time_s"))
    add("100 Hz overestimated: trace R at stop", o100, 147.0, lambda: runs.summary(o100).get("trace_R_at_stop"))
    add("continuous, zero-initial: trace R at 1.67 s (source: below)", zc, 32.0, lambda: tr_at(zc, 1.67))
    add("continuous, overestimated: trace R at 1.67 s (source: below)", oc, 220.0, lambda: tr_at(oc, 1.67))
    add("continuous, zero-initial: final trace R (source: about)", zc, 4.0, lambda: runs.summary(zc).get("final_trace_R"))
    add("continuous, overestimated: final trace R (source: about)", oc, 16.0,
        lambda: runs.summary(oc).get("final_trace_R"))
    add("3-link: trace R plateau", "ch6-3link-adaptive", 706.7,
        lambda: runs.summary("ch6-3link-adaptive").get("final_trace_R"))
    L += ["", "The continuous runs are the seed's §6.4.6 loops on the Model Exchange path; the 100 Hz runs the sampled "
          "path with the estimator's integrals from the plant. Why they differ is shown by the experiments of claims "
          "A6-5, A6-9 and A6-15/16 below: a 100 Hz stop is the instant trace R's drop per 10 ms update crosses the "
          "0.5 threshold, so it moves with the threshold and with the readings the seed leaves open (spring "
          "placement of the lost Fig. 6.5, start deflection, twist convention: about 1 s each, issue 15); the "
          "continuous traces are set by the excitation under those readings, and A6-9's experiments give them "
          "on the sampled path and at rtol / 10, i.e. how far the numerics move them. The 3-link arm (Tables 6.2-6.5 lost) is a reconstruction. No parameter was tuned "
          "to hit these numbers."]
    return L
