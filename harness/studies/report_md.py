"""The Markdown pieces the reproduction report (harness/studies/reproduce.py, REPORT.md) and the update-rate
study (harness/studies/update_study.py, STUDY.md) share: the key numbers against the report's, and the
update-rate study's section."""
from __future__ import annotations

from typing import Any

import numpy as np

from .claim_tools import CannotEvaluate

__all__ = ["md", "key_numbers", "study_md"]


def md(text: Any) -> str:
    """Text for a Markdown table cell."""
    return str(text).replace("|", "\\|").replace("\n", " ")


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
    L = ["## Key numbers: source vs measured", "", "| quantity | source | measured | deviation |", "|---|---|---|---|"]

    def add(q, src, fn):
        try:
            val = fn()
        except (CannotEvaluate, KeyError, TypeError, IndexError) as exc:
            L.append(f"| {q} | {src} | not measured ({md(exc)}) | — |")
            return
        if val is None:
            L.append(f"| {q} | {src} | none (never happened in our run) | — |")
            return
        dev = f"{val - src:+.3g} ({100 * (val - src) / src:+.0f} %)" if isinstance(src, (int, float)) else "—"
        L.append(f"| {q} | {src} | {val:.4g} | {dev} |")

    def tr_at(name, t):
        s = runs.series(name)
        return float(s["controller.trace_R"][int(np.argmin(np.abs(s.times - t)))])

    add("100 Hz zero-initial: estimation stop time (s)", 1.07,
        lambda: runs.summary("ch6-6link-100hz-zero").get("estimation_stop_time_s"))
    add("100 Hz zero-initial: trace R at stop", 41.9, lambda: runs.summary("ch6-6link-100hz-zero").get("trace_R_at_stop"))
    add("100 Hz overestimated: estimation stop time (s)", 1.89,
        lambda: runs.summary("ch6-6link-100hz-over").get("estimation_stop_time_s"))
    add("100 Hz overestimated: trace R at stop", 147.0, lambda: runs.summary("ch6-6link-100hz-over").get("trace_R_at_stop"))
    add("continuous, zero-initial: trace R at 1.67 s (source: below)", 32.0, lambda: tr_at("ch6-6link-adaptive-zero", 1.67))
    add("continuous, overestimated: trace R at 1.67 s (source: below)", 220.0,
        lambda: tr_at("ch6-6link-adaptive-over", 1.67))
    add("continuous, zero-initial: final trace R (source: about)", 4.0,
        lambda: runs.summary("ch6-6link-adaptive-zero").get("final_trace_R"))
    add("continuous, overestimated: final trace R (source: about)", 16.0,
        lambda: runs.summary("ch6-6link-adaptive-over").get("final_trace_R"))
    add("3-link: trace R plateau", 706.7, lambda: runs.summary("ch6-3link-adaptive").get("final_trace_R"))
    L += ["", "Where these differ, the modelling readings that move them: the Table 6.10 trajectory timing and the "
          "6-link link-spring stiffness set the excitation (how fast trace R falls); R(0) and rho are read from "
          "L4265-L4270 and L4790; in the 100 Hz runs the regressor is sampled at the update instants (mode A) and "
          "the 0.5 threshold is per 10 ms update; the 3-link arm (Tables 6.2-6.5) is a reconstruction because "
          "its tables are lost. No parameter was tuned to hit these numbers."]
    return L
