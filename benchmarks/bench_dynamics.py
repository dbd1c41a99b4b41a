"""Microseconds per forward-dynamics evaluation: numpy paths vs Pinocchio (design §3.2, §5 "Speed").

For ``t3776-case2`` (13 coordinates) and ``ch6-6link`` (9 coordinates) this times, in one run:

* ``Dynamics.forward_dynamics`` with every available backend (``lagrange``; ``rnea`` when plant/rnea.py
  exists; ``pinocchio`` when the ``fast`` extra is installed), motors not folded (joint-side torque input);
* the kernel's own ABA (:meth:`plant.fast.PinocchioKernel.forward_dynamics`, our coordinate order, the full
  generalized force given), the lean closure :meth:`plant.fast.PinocchioKernel.linear_forward_dynamics`
  (torque input, springs and damping as one linear map: what ``Dynamics[pinocchio]`` can route to), and raw ``pinocchio.aba`` called from Python on the same Pinocchio model with
  pre-permuted arrays (the floor any Python caller pays), plus raw ``crba`` + ``nonLinearEffects``
  (the floor of the facade's M-then-solve path);

and prints each figure with its ratio to raw ABA measured in the same run (speed is reported as ratios, never
asserted in tests). Timing: all paths of a robot in interleaved blocks (A B C ... A B C: a change of machine
load hits every path alike), each block long enough (``--block-ms``) to swamp ``time.perf_counter``
resolution, garbage collection off; per path the median (``us``) and the 10th percentile (``p10``, the better
estimate of the cost itself on a shared machine) over ``--blocks`` blocks of the mean per call in a block.

The robots, the timing and the per-robot table are those of ``flexarm bench`` (harness/reference/kernels.py:
presets, or stand-in chains with the same coordinates where a preset is missing); this script adds the
table printout, the JSON file and the profiles.

    python benchmarks/bench_dynamics.py [--json PATH] [--profile] [--robots NAME,...]

``--profile`` adds cProfile output and per-stage timings of the lagrange path for each robot.
"""
from __future__ import annotations

import argparse
import cProfile
import io
import json
import platform
import pstats
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from harness.reference.kernels import ROBOTS, bench_robot, per_call_us, robot, state  # noqa: E402
from plant.dynamics import Dynamics, available_backends  # noqa: E402
from plant.model import Model  # noqa: E402

def print_table(results: list[dict]) -> None:
    for r in results:
        print(f"\n{r['robot']}: nq = {r['nq']} ({r['n_theta']} theta + {r['n_beta']} beta), {r['bodies']} bodies, "
              f"source: {r['source']}" + ("" if r["permuted"] is None else
                                           f", coordinate permutation {'on' if r['permuted'] else 'identity'}"))
        print(f"  {'path':<50} {'p10 us':>9} {'median':>9} {'x raw ABA (p10)':>16}")
        for row in r["rows"]:
            ratio = "" if row["x_raw_aba_p10"] is None else f"{row['x_raw_aba_p10']:16.2f}"
            print(f"  {row['path']:<50} {row['p10']:9.2f} {row['us']:9.2f} {ratio:>16}")
        agree = ", ".join(f"{k}: {v:.1e}" for k, v in r["agreement_vs_lagrange"].items() if k != "lagrange")
        if agree:
            print(f"  relative difference of qdd vs lagrange: {agree}")


# ----------------------------------------------------------------------------------------- profile
def profile_lagrange(name: str, calls: int = 2000, top: int = 25) -> str:
    """cProfile of Dynamics[lagrange].forward_dynamics plus per-stage timings of its pieces."""
    from plant import kinematics, lagrange

    desc, _ = robot(name)
    model = Model(desc)
    dyn = Dynamics(model, backend="lagrange")
    q, qd, tau = state(model)
    out = io.StringIO()
    prof = cProfile.Profile()
    prof.enable()
    for _ in range(calls):
        dyn.forward_dynamics(q, qd, tau=tau)
    prof.disable()
    out.write(f"\n=== cProfile: Dynamics[lagrange].forward_dynamics on {name}, {calls} calls "
              f"(per-call us = tottime/{calls}*1e6) ===\n")
    pstats.Stats(prof, stream=out).sort_stats("tottime").print_stats(top)

    data = dyn.data
    kinematics.forward_kinematics(model, data, q)
    kinematics.g_functions(model, data)
    stages = {
        "forward_dynamics (whole)": lambda: dyn.forward_dynamics(q, qd, tau=tau),
        "kinematics.forward_kinematics": lambda: kinematics.forward_kinematics(model, data, q),
        "kinematics.g_functions": lambda: kinematics.g_functions(model, data),
        "lagrange._world_inertia": lambda: lagrange._world_inertia(model, data),
        "lagrange._mass_matrix": lambda: lagrange._mass_matrix(model, data),
        "kinematics.bias_accelerations": lambda: kinematics.bias_accelerations(model, data, qd),
        "lagrange._nonlinear_effects": lambda: lagrange._nonlinear_effects(model, data, qd),
        "lagrange.mass_and_nle (kernel total)": lambda: lagrange.mass_and_nle(model, data, q, qd),
        "facade: generalized_input + passive_forces": lambda: (dyn.generalized_input(tau), dyn.passive_forces(q, qd)),
    }
    M = dyn.mass_matrix(q)
    rhs = np.ones(model.nq)
    from scipy.linalg import cho_factor, cho_solve

    stages["scipy cho_factor + cho_solve"] = lambda: cho_solve(cho_factor(M), rhs)
    stages["numpy linalg.solve"] = lambda: np.linalg.solve(M, rhs)
    stages["numpy linalg.cholesky (no solve)"] = lambda: np.linalg.cholesky(M)
    out.write(f"\n=== stage timings on {name} (us/call, median of blocks) ===\n")
    for label, fn in stages.items():
        out.write(f"  {label:<48} {per_call_us(fn, 7, 20.0):10.2f}\n")
    return out.getvalue()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--json", type=Path, help="write the figures to this JSON file")
    ap.add_argument("--robots", default=",".join(ROBOTS), help="comma-separated robot names")
    ap.add_argument("--blocks", type=int, default=15, help="timing blocks per figure (median taken)")
    ap.add_argument("--block-ms", type=float, default=40.0, help="target length of one timing block")
    ap.add_argument("--profile", action="store_true", help="also profile the lagrange path")
    args = ap.parse_args(argv)

    results = [bench_robot(name, args.blocks, args.block_ms) for name in args.robots.split(",")]
    env = dict(python=platform.python_version(), numpy=np.__version__, machine=platform.machine(),
               processor=platform.processor() or platform.machine(), backends=list(available_backends()))
    try:
        import pinocchio

        env["pinocchio"] = pinocchio.__version__
    except ImportError:
        env["pinocchio"] = None
    print(f"forward dynamics, us per evaluation (python {env['python']}, numpy {env['numpy']}, "
          f"pinocchio {env['pinocchio']})")
    print_table(results)
    if args.profile:
        for name in args.robots.split(","):
            print(profile_lagrange(name))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(dict(environment=env, results=results), indent=2))
        print(f"\nwrote {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
