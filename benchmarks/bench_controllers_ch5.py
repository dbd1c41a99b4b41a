"""Microseconds per update of the report's modified Lyapunov law (eq 5.46) on ``t3776-case2``.

One "update" is one ``Controller.output`` call: the §9 algorithm of ``controllers-ch5.md`` (model at the
measured state, A1, C, A2, gamma, v, eta, mu, u3, u, voltages). Also timed in the same run, so the figure can
be read as ratios (design §5, "Speed"): the plant's ``Dynamics.forward_dynamics`` on the same robot (what one
plant derivative costs), the model evaluation alone (``mass_matrix`` + ``nonlinear_effects``) and a sampled
``Controller.step`` (output plus an RK4 advance of the 13 integral states). Each backend of the controller's
model that is available is timed (``lagrange``, ``rnea``, ``pinocchio``).

Timing: the median over ``--blocks`` blocks of the mean per call within a block, each block at least
``--block-ms`` long, garbage collection off. States are random near the Table 5.4 start pose; the calls
cycle through ``STATES`` of them, so nothing computed for one call can serve the next.

``--baseline DIR`` times a second implementation in the same run (DIR: a copy of the ``controllers``
package, e.g. the previous version copied to /tmp), its blocks alternating with the current one's so that
load from other jobs hits both alike; the ratio current / baseline is printed beside.

    python benchmarks/bench_controllers_ch5.py [--json PATH] [--blocks N] [--block-ms MS] [--backends a,b]
                                               [--baseline DIR]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from controllers.base import Measurement, Reference  # noqa: E402
import controllers.lyapunov as current_lyapunov  # noqa: E402
from controllers.trajectory import table_trajectory  # noqa: E402
from plant.dynamics import Dynamics, available_backends  # noqa: E402
from plant.presets import preset  # noqa: E402
from benchmarks.timing import load_baseline as _load_baseline  # noqa: E402
from benchmarks.timing import per_call_us as _time, per_call_us_interleaved as _time_interleaved  # noqa: E402


STATES = 16
TARGET_UPDATE_US = 60.0  # the Pinocchio-backend target of the speed work (quiet machine)


def load_baseline(path: Path):
    """The ``lyapunov`` module of a baseline copy of the controllers package."""
    return _load_baseline(path, "lyapunov")


def _states(count: int):
    quintic, theta0 = table_trajectory("t3776")
    rng = np.random.default_rng(0)
    out = []
    for _ in range(count):
        t = float(rng.uniform(0.5, 4.5))
        r = Reference(*quintic.evaluate(t))
        m = Measurement(theta0 + rng.normal(scale=0.02, size=6), rng.normal(scale=0.05, size=6),
                        rng.normal(scale=1e-3, size=7), rng.normal(scale=1e-2, size=7))
        xc = rng.normal(scale=1e-3, size=13)
        out.append((t, xc, m, r, np.concatenate([m.theta, m.beta]), np.concatenate([m.theta_dot, m.beta_dot])))
    return out


def _cycle(states, fn):
    it = {"i": 0}

    def call():
        it["i"] = (it["i"] + 1) % len(states)
        return fn(*states[it["i"]])
    return call


def run(backends, blocks: int, block_ms: float, baseline=None) -> dict:
    states = _states(STATES)
    impls = {"current": current_lyapunov}
    if baseline is not None:
        impls["baseline"] = baseline
    results: dict = {name: {} for name in impls}
    for be in backends:
        ctrls = {name: mod.t3776_case_controller(2, backend=be) for name, mod in impls.items()}
        plant = Dynamics(preset("t3776-case2", payload_mass=91.0), backend=be)
        volts = [ctrls["current"].output(t, xc, m, r).voltage for t, xc, m, r, _, _ in states]
        iv = {"i": 0}

        def fd(t, xc, m, r, q, qd):
            iv["i"] = (iv["i"] + 1) % len(volts)
            plant.forward_dynamics(q, qd, voltage=volts[iv["i"]])

        figures = {}
        for key, make in (
                ("update_us", lambda c: lambda t, xc, m, r, q, qd: c.output(t, xc, m, r)),
                ("model_eval_us", lambda c: lambda t, xc, m, r, q, qd: (c.dyn.mass_matrix(q),
                                                                       c.dyn.nonlinear_effects(q, qd))),
                ("sampled_step_us", lambda c: lambda t, xc, m, r, q, qd: c.step(t, 1e-4, m, r))):
            timed = _time_interleaved({name: _cycle(states, make(c)) for name, c in ctrls.items()}, blocks, block_ms)
            for name, us in timed.items():
                figures.setdefault(name, {})[key] = us
        fd_us = _time(_cycle(states, fd), blocks, block_ms)
        for name, r in figures.items():
            r["plant_forward_dynamics_us"] = fd_us
            r["update_over_forward_dynamics"] = r["update_us"] / fd_us
            r["model_share_of_update"] = r["model_eval_us"] / r["update_us"]
            results[name][be] = r
    return results


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--json", type=Path, help="write the results to this JSON file")
    ap.add_argument("--blocks", type=int, default=7)
    ap.add_argument("--block-ms", type=float, default=100.0)
    ap.add_argument("--backends", default=",".join(available_backends()),
                    help=f"comma-separated dynamics backends (available: {', '.join(available_backends())})")
    ap.add_argument("--baseline", type=Path, help="a copy of the controllers package to time in the same run")
    args = ap.parse_args(argv)
    backends = [b for b in args.backends.split(",") if b]
    unknown = sorted(set(backends) - set(available_backends()))
    if unknown:
        ap.error(f"unknown or unavailable backend(s) {unknown}; available: {list(available_backends())}")
    baseline = load_baseline(args.baseline) if args.baseline else None
    allres = run(backends, args.blocks, args.block_ms, baseline)
    res, base = allres["current"], allres.get("baseline")
    print("Modified Lyapunov law (eq 5.46), t3776-case2 (13 coordinates, C* = 0), per call:")
    head = f"{'backend':<10} {'update us':>10} {'model us':>10} {'step us':>10} {'plant fd us':>12} {'update/fd':>10}"
    if base:
        head += f" {'base upd us':>12} {'base step us':>13} {'upd ratio':>10} {'step ratio':>11}"
    print(head)
    for be, r in res.items():
        row = (f"{be:<10} {r['update_us']:10.1f} {r['model_eval_us']:10.1f} {r['sampled_step_us']:10.1f} "
               f"{r['plant_forward_dynamics_us']:12.1f} {r['update_over_forward_dynamics']:10.2f}")
        if base:
            b = base[be]
            row += (f" {b['update_us']:12.1f} {b['sampled_step_us']:13.1f} {r['update_us'] / b['update_us']:10.2f}"
                    f" {r['sampled_step_us'] / b['sampled_step_us']:11.2f}")
        print(row)
    if "pinocchio" in res:
        print(f"target (pinocchio update, quiet machine): <= {TARGET_UPDATE_US:.0f} us")
    if args.json:
        out = {"benchmark": "controllers_ch5", "robot": "t3776-case2", "law": "lyapunov-modified",
               "python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
               "blocks": args.blocks, "block_ms": args.block_ms, "states": STATES, "results": res}
        if base:
            out["baseline"] = base
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(out, indent=2))
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
