"""Microseconds per update of the Ch. 6 adaptive controller on ch6-6link (design §5 "Speed").

The 6-link study integrates 10 s at 1 ms (report L4270): 10,000 plant steps, so one controller update must
cost well under 1 ms. Figures, each the median (and the 10th percentile) over ``--blocks`` blocks of the mean
per call, garbage collection off, on states taken from a short closed-loop run (so the estimator is
mid-convergence):

* ``continuous``: one full evaluation with fresh model terms (what the monolithic reference does at every
  RK stage of the §6.4.6 baseline): output and derivative (one shared evaluation);
* ``  model terms``: the known-arm and payload-basis part of it alone (Lagrange M, f, Mdot, payload Jacobians);
* ``held step``: one evaluation with the model terms held (mode A between updates, §6.6);
* ``hold refresh``: ``on_sample`` at an update instant (model terms + Z0/U sampled + termination check);
* ``sampled step``: ``Controller.step`` over 1 ms (mode B, FMU use: on_sample, output, RK4 of the states);
* ``plant forward dynamics``: the true plant's forward dynamics, for scale (ratios printed beside).

``--baseline DIR`` times a second implementation in the same run: DIR is a copy of the ``controllers``
package (e.g. the previous version, ``git show``-ed or copied to /tmp), imported under another name. The two
are timed in alternating blocks, so load from other jobs on the machine hits both alike; the ratio
current / baseline is printed beside. ``--backend`` chooses the kernels of the current controller's model
terms (``auto``: Pinocchio when installed, ``lagrange``: the numpy path).

    python benchmarks/bench_adaptive.py [--json PATH] [--blocks N] [--block-ms MS] [--baseline DIR]
                                        [--backend auto|pinocchio|lagrange]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import controllers.adaptive as current_adaptive  # noqa: E402
from controllers.base import Measurement, Reference  # noqa: E402
from controllers.trajectory import table_trajectory  # noqa: E402
from plant.dynamics import Dynamics  # noqa: E402
from plant.integrators import rk4_step  # noqa: E402
from plant.presets import preset  # noqa: E402
from benchmarks.timing import load_baseline as _load_baseline, per_call_stats_interleaved  # noqa: E402

ROBOT = "ch6-6link"


def load_baseline(path: Path):
    """The ``adaptive`` module of a baseline copy of the controllers package."""
    return _load_baseline(path, "adaptive")


def _drop_caches(ctrl) -> None:
    """Forget every cached evaluation and model term (works for old and new implementations)."""
    for attr in ("_terms_cache", "_eval_cache", "_prep_last"):
        if hasattr(ctrl, attr):
            setattr(ctrl, attr, None)


def recorded_states(t_end: float = 0.06, h: float = 1e-3):
    """(t, z) samples of a short closed loop of the §6.4.6 baseline (plant state then controller state)."""
    ctrl = current_adaptive.ch6_controller(ROBOT)
    plant = Dynamics(preset(ROBOT))
    quintic, theta0 = table_trajectory(ROBOT)
    nt, nb, n = plant.nt, plant.nb, plant.nq
    z = np.r_[theta0, np.zeros(nb), np.zeros(n), ctrl.initial_state()]

    def split(t, z):
        return Measurement.from_state(z[:2 * n], nt, nb), Reference(*quintic.evaluate(t))

    def rhs(t, z):
        m, r = split(t, z)
        ev = ctrl.evaluate(t, z[2 * n:], m, r, with_derivative=True)
        return np.concatenate([z[n:2 * n], plant.forward_dynamics(z[:n], z[n:2 * n], voltage=ev.voltage),
                               ev.derivative])

    out = []
    steps = int(round(t_end / h))
    for k in range(steps):
        t = k * h
        m, r = split(t, z)
        z[2 * n:] = ctrl.on_sample(t, z[2 * n:], m, r)
        out.append((t, z.copy()))
        z = rk4_step(rhs, t, z, h)
    return out[steps // 2:], plant, quintic


def _figures(module, cases, plant, options: dict) -> dict:
    """The timed functions of one implementation (``module``: an ``adaptive`` module)."""
    it = {"i": 0}

    def nxt():
        # cycle through distinct states so no cache of the controller can serve a call
        it["i"] = (it["i"] + 1) % len(cases)
        return cases[it["i"]]

    cont = module.ch6_controller(ROBOT, **options)
    held = module.ch6_controller(ROBOT, model_update_interval=0.01, **options)
    sampled = module.ch6_controller(ROBOT, **options)
    t0, xc0, m0, r0, _, _ = cases[0]
    held.on_sample(t0, xc0, m0, r0)

    def f_continuous():
        t, xc, m, r, _, _ = nxt()
        _drop_caches(cont)
        cont.output(t, xc, m, r)
        cont.derivative(t, xc, m, r)

    def f_terms():
        _, _, _, _, q, qd = nxt()
        cont.ireg.terms(q, qd)

    def f_held():
        t, xc, m, r, _, _ = nxt()
        held.output(t, xc, m, r)
        held.derivative(t, xc, m, r)

    def f_refresh():
        t, xc, m, r, _, _ = nxt()
        held._hold = None
        _drop_caches(held)
        held.on_sample(t, xc, m, r)

    def f_step():
        t, xc, m, r, _, _ = nxt()
        sampled.xc = xc.copy()
        _drop_caches(sampled)
        sampled.step(t, 1e-3, m, r)

    return {"continuous": f_continuous, "model_terms": f_terms, "held_step": f_held, "hold_refresh": f_refresh,
            "sampled_step": f_step}


def bench(blocks: int, block_ms: float, baseline=None, backend: str = "auto") -> dict:
    samples, plant, quintic = recorded_states()
    nt, nb, n = plant.nt, plant.nb, plant.nq
    cases = []
    for t, z in samples:
        m = Measurement.from_state(z[:2 * n], nt, nb)
        cases.append((t, z[2 * n:].copy(), m, Reference(*quintic.evaluate(t)), z[:n].copy(), z[n:2 * n].copy()))
    impls = {"current": _figures(current_adaptive, cases, plant, {"backend": backend})}
    if baseline is not None:
        impls["baseline"] = _figures(baseline, cases, plant, {})
    it = {"i": 0}
    volt = np.ones(nt)

    def f_plant():
        it["i"] = (it["i"] + 1) % len(cases)
        _, _, _, _, q, qd = cases[it["i"]]
        plant.forward_dynamics(q, qd, voltage=volt)

    results = {name: {} for name in impls}
    p10 = {name: {} for name in impls}
    for key in impls["current"]:
        timed = per_call_stats_interleaved({name: figs[key] for name, figs in impls.items()}, blocks, block_ms)
        for name, st in timed.items():
            results[name][key] = st["median"]
            p10[name][key] = st["p10"]
    pf_stats = per_call_stats_interleaved({"plant": f_plant}, blocks, block_ms)["plant"]
    pf = pf_stats["median"]
    out = {"robot": ROBOT, "python": platform.python_version(), "numpy": np.__version__,
           "machine": platform.machine(), "backend": backend}
    for name, figures in results.items():
        figures["plant_forward_dynamics"] = pf
        p10[name]["plant_forward_dynamics"] = pf_stats["p10"]
        # One 10 s study at 1 ms with RK4: 4 controller evaluations per step, continuous or held.
        study = {
            "continuous_10s_controller_s": 4e4 * figures["continuous"] * 1e-6,
            "held_100Hz_10s_controller_s": (4e4 * figures["held_step"] + 1e3 * figures["hold_refresh"]) * 1e-6,
        }
        block = {"us_per_call": figures, "us_per_call_p10": p10[name],
                 "ratio_to_plant": {k: v / pf for k, v in figures.items()}, "study_estimates": study}
        if name == "current":
            out.update(block)
        else:
            out[name] = block
    return out


LABELS = {
    "continuous": "continuous update (output + derivative)",
    "model_terms": "  of which model terms",
    "held_step": "held step (mode A, between updates)",
    "hold_refresh": "hold refresh (on_sample at an update)",
    "sampled_step": "sampled step (Controller.step, 1 ms)",
    "plant_forward_dynamics": "plant forward dynamics (scale)",
}


#: Targets of the speed work (quiet machine), microseconds per call.
TARGETS = {"continuous": 300.0, "sampled_step": 250.0}


def print_table(res: dict) -> None:
    base = res.get("baseline")
    print(f"adaptive controller on {res['robot']}: microseconds per call (median of blocks, p10 in brackets; "
          f"model terms: backend {res['backend']!r})")
    head = f"  {'':<42s} {'current':>10s} {'(p10)':>9s}"
    if base:
        head += f" {'baseline':>10s} {'ratio':>7s}"
    print(head + f" {'x plant':>8s} {'target':>7s}")
    for key, label in LABELS.items():
        us = res["us_per_call"][key]
        row = f"  {label:<42s} {us:7.1f} us ({res['us_per_call_p10'][key]:6.1f})"
        if base:
            b = base["us_per_call"][key]
            row += f" {b:7.1f} us {us / b:7.2f}" if key != "plant_forward_dynamics" else f" {'':>10s} {'':>7s}"
        row += f" {res['ratio_to_plant'][key]:8.2f}"
        if key in TARGETS:
            row += f" {'<=':>3s}{TARGETS[key]:4.0f}"
        print(row)
    s = res["study_estimates"]
    line = (f"  controller share of a 10 s / 1 ms RK4 study: continuous {s['continuous_10s_controller_s']:.1f} s, "
            f"100 Hz hold {s['held_100Hz_10s_controller_s']:.1f} s")
    if base:
        sb = base["study_estimates"]
        line += (f" (baseline {sb['continuous_10s_controller_s']:.1f} s, "
                 f"{sb['held_100Hz_10s_controller_s']:.1f} s)")
    print(line)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="write the figures to this JSON file")
    ap.add_argument("--blocks", type=int, default=15, help="timing blocks per figure (median taken)")
    ap.add_argument("--block-ms", type=float, default=40.0, help="target length of one timing block")
    ap.add_argument("--baseline", type=Path, help="a copy of the controllers package to time in the same run")
    ap.add_argument("--backend", default="auto", choices=("auto", "pinocchio", "lagrange"),
                    help="kernels of the current controller's model terms")
    args = ap.parse_args(argv)
    baseline = load_baseline(args.baseline) if args.baseline else None
    res = bench(args.blocks, args.block_ms, baseline, args.backend)
    print_table(res)
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
