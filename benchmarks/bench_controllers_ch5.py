"""Microseconds per update of the report's modified Lyapunov law (eq 5.46) on ``t3776-case2``.

One "update" is one ``Controller.output`` call: the §9 algorithm of ``controllers-ch5.md`` (model at the
measured state, A1, C, A2, gamma, v, eta, mu, u3, u, voltages). Also timed in the same run, so the figure can
be read as ratios (design §5, "Speed"): the plant's ``Dynamics.forward_dynamics`` on the same robot (what one
plant derivative costs), the model evaluation alone (``mass_matrix`` + ``nonlinear_effects``) and a sampled
``Controller.step`` (output plus an RK4 advance of the 13 integral states). Each backend of the controller's
model that is available is timed (``lagrange``, ``rnea``, ``pinocchio``).

Timing: the median over ``--blocks`` blocks of the mean per call within a block, each block at least
``--block-ms`` long, garbage collection off. States are random near the Table 5.4 start pose.

    python benchmarks/bench_controllers_ch5.py [--json PATH] [--blocks N] [--block-ms MS] [--backends a,b]
"""
from __future__ import annotations

import argparse
import gc
import json
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.base import Measurement, Reference  # noqa: E402
from controllers.lyapunov import t3776_case_controller  # noqa: E402
from controllers.trajectory import table_trajectory  # noqa: E402
from plant.dynamics import Dynamics, available_backends  # noqa: E402
from plant.presets import preset  # noqa: E402


def _time(fn, blocks: int, block_ms: float) -> float:
    """Median over blocks of the mean microseconds per call."""
    fn()  # warm-up
    n = 1
    while True:  # calls per block so a block lasts >= block_ms
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        if (time.perf_counter() - t0) * 1e3 >= block_ms:
            break
        n *= 2
    per_call = []
    gc_was = gc.isenabled()
    gc.disable()
    try:
        for _ in range(blocks):
            t0 = time.perf_counter()
            for _ in range(n):
                fn()
            per_call.append((time.perf_counter() - t0) / n * 1e6)
    finally:
        if gc_was:
            gc.enable()
    return statistics.median(per_call)


def run(backends, blocks: int, block_ms: float) -> dict:
    quintic, theta0 = table_trajectory("t3776")
    rng = np.random.default_rng(0)
    t = 1.0
    r = Reference(*quintic.evaluate(t))
    m = Measurement(theta0 + rng.normal(scale=0.02, size=6), rng.normal(scale=0.05, size=6),
                    rng.normal(scale=1e-3, size=7), rng.normal(scale=1e-2, size=7))
    q = np.concatenate([m.theta, m.beta])
    qd = np.concatenate([m.theta_dot, m.beta_dot])
    results = {}
    for be in backends:
        ctrl = t3776_case_controller(2, backend=be)
        xc = rng.normal(scale=1e-3, size=ctrl.n_states)
        plant = Dynamics(preset("t3776-case2", payload_mass=91.0), backend=be)
        volts = ctrl.output(t, xc, m, r).voltage
        update = _time(lambda: ctrl.output(t, xc, m, r), blocks, block_ms)
        model = _time(lambda: (ctrl.dyn.mass_matrix(q), ctrl.dyn.nonlinear_effects(q, qd)), blocks, block_ms)
        step = _time(lambda: ctrl.step(t, 1e-4, m, r), blocks, block_ms)
        fd = _time(lambda: plant.forward_dynamics(q, qd, voltage=volts), blocks, block_ms)
        results[be] = {
            "update_us": update,
            "model_eval_us": model,
            "sampled_step_us": step,
            "plant_forward_dynamics_us": fd,
            "update_over_forward_dynamics": update / fd,
            "model_share_of_update": model / update,
        }
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path, help="write the results to this JSON file")
    ap.add_argument("--blocks", type=int, default=7)
    ap.add_argument("--block-ms", type=float, default=100.0)
    ap.add_argument("--backends", default=",".join(available_backends()),
                    help=f"comma-separated dynamics backends (available: {', '.join(available_backends())})")
    args = ap.parse_args(argv)
    backends = [b for b in args.backends.split(",") if b]
    unknown = sorted(set(backends) - set(available_backends()))
    if unknown:
        ap.error(f"unknown or unavailable backend(s) {unknown}; available: {list(available_backends())}")
    res = run(backends, args.blocks, args.block_ms)
    print("Modified Lyapunov law (eq 5.46), t3776-case2 (13 coordinates, C* = 0), per call:")
    print(f"{'backend':<10} {'update us':>10} {'model us':>10} {'step us':>10} {'plant fd us':>12} "
          f"{'update/fd':>10}")
    for be, r in res.items():
        print(f"{be:<10} {r['update_us']:10.1f} {r['model_eval_us']:10.1f} {r['sampled_step_us']:10.1f} "
              f"{r['plant_forward_dynamics_us']:12.1f} {r['update_over_forward_dynamics']:10.2f}")
    if args.json:
        out = {"benchmark": "controllers_ch5", "robot": "t3776-case2", "law": "lyapunov-modified",
               "python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
               "blocks": args.blocks, "block_ms": args.block_ms, "results": res}
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
