"""Per-call cost of the model kernels of the Ch. 6 study, old against new and Pinocchio raw against facade
(issue 17 item 1: "model kernels that cost what the arithmetic costs").

Every figure is the 10th percentile and the median over interleaved blocks (A B A B ...: a change of machine
load hits old and new alike) of the mean microseconds per call within a block, garbage collection off
(:mod:`benchmarks.timing`). On a shared machine the 10th percentile is the better estimate of the cost
itself, the median of what a run meets. "Old" is the same kernel from another git revision of this
repository (``--baseline-rev``, e.g. the commit before a change), its ``plant`` and ``controllers`` packages
exported to a temporary directory and imported under other names; without it only the current code is timed.

Kernels (ch6-6link: 6 joints, 3 springs, nq = 9; t3776-case2: nq = 13 for the Pinocchio ratios):

* ``trajectory``: ``Quintic.evaluate(t)`` at one time (what the trajectory sampler and the reference call);
* ``pinocchio``: raw ``pinocchio.aba`` from Python on pre-permuted arrays (the floor any Python caller
  pays), against ``Dynamics[pinocchio]``: ``forward_dynamics`` (torque and voltage input),
  ``state_derivative`` (voltage input: the monolithic reference's plant call) and the torque-law closure
  ``torque_law_derivative(...)(x)`` (the plant FMU's call) and its construction (once per step);
* ``numpy``: ``Dynamics[lagrange]`` (the numpy-only path) ``forward_dynamics`` and ``state_derivative``,
  with its ratio to raw ABA;
* ``adaptive``: ``AdaptiveController.step`` over 1 ms (on_sample, output, RK4 of the 256 controller states)
  on recorded closed-loop states, with the 100 Hz parameter hold (the study's mode) and continuous.

    python benchmarks/bench_kernels.py [--baseline-rev REV] [--kernels a,b] [--blocks N] [--block-ms MS]
                                       [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.timing import export_revision, load_package_copy, per_call_stats_interleaved  # noqa: E402

KERNELS = ("trajectory", "pinocchio", "numpy", "adaptive")


class Impl:
    """One implementation's modules: the current tree, or a baseline revision's copies."""

    def __init__(self, root: Path | None):
        if root is None:
            import controllers.adaptive as adaptive
            import controllers.trajectory as trajectory
            import plant.dynamics as dynamics
            import plant.presets as presets
        else:
            dynamics = load_package_copy(root / "plant", "plant", "plant_baseline", "dynamics")
            presets = load_package_copy(root / "plant", "plant", "plant_baseline", "presets")
            trajectory = load_package_copy(root / "controllers", "controllers", "controllers_baseline",
                                           "trajectory")
            adaptive = load_package_copy(root / "controllers", "controllers", "controllers_baseline", "adaptive")
        self.dynamics, self.presets, self.trajectory, self.adaptive = dynamics, presets, trajectory, adaptive


def _state(nq: int, nt: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = np.zeros(nq)
    q[:nt] = rng.uniform(-1.0, 1.0, nt)
    q[nt:] = rng.normal(size=nq - nt) * 1e-4
    return q, rng.normal(size=nq), rng.normal(size=nt) * 10.0


def trajectory_fns(impls: dict) -> dict:
    fns = {}
    for name, impl in impls.items():
        quintic, _ = impl.trajectory.table_trajectory("ch6-6link")
        fns[f"{name}: Quintic.evaluate(t)"] = lambda q=quintic: q.evaluate(0.5)
    return fns


def _raw_aba(dyn, q, qd):
    import pinocchio as pin

    kern = dyn.kernel
    pm, pd = kern.pin_model_armature, kern.pin_data_armature
    qp, vp = np.ascontiguousarray(q[kern.perm]), np.ascontiguousarray(qd[kern.perm])
    tp = np.ascontiguousarray(np.random.default_rng(1).normal(size=dyn.nq))
    aba = pin.aba
    return lambda: aba(pm, pd, qp, vp, tp)


def pinocchio_fns(impls: dict, robot: str) -> dict:
    fns = {}
    first = True
    for name, impl in impls.items():
        dyn = impl.dynamics.Dynamics(impl.presets.preset(robot), backend="pinocchio")
        q, qd, u = _state(dyn.nq, dyn.nt)
        x = np.concatenate((q, qd))
        if first:
            fns["raw pinocchio.aba"] = _raw_aba(dyn, q, qd)
            first = False
        law = dyn.torque_law_derivative(u, -np.abs(u), -np.abs(u))
        fns[f"{name}: forward_dynamics(tau)"] = lambda d=dyn: d.forward_dynamics(q, qd, tau=u)
        fns[f"{name}: forward_dynamics(voltage)"] = lambda d=dyn: d.forward_dynamics(q, qd, voltage=u)
        fns[f"{name}: state_derivative(voltage)"] = lambda d=dyn: d.state_derivative(x, voltage=u)
        fns[f"{name}: torque-law f(x)"] = lambda f=law: f(x)
        fns[f"{name}: torque-law build"] = lambda d=dyn: d.torque_law_derivative(u, u, u)
    return fns


def numpy_fns(impls: dict, robot: str) -> dict:
    fns = {}
    first = True
    for name, impl in impls.items():
        desc = impl.presets.preset(robot)
        dyn = impl.dynamics.Dynamics(desc, backend="lagrange")
        q, qd, u = _state(dyn.nq, dyn.nt)
        x = np.concatenate((q, qd))
        if first:
            try:
                fns["raw pinocchio.aba"] = _raw_aba(impl.dynamics.Dynamics(desc, backend="pinocchio"), q, qd)
            except (ImportError, ValueError):
                pass
            first = False
        fns[f"{name}: lagrange forward_dynamics(voltage)"] = lambda d=dyn: d.forward_dynamics(q, qd, voltage=u)
        fns[f"{name}: lagrange state_derivative(voltage)"] = lambda d=dyn: d.state_derivative(x, voltage=u)
    return fns


def _recorded_cases(t_end: float = 2.0, h: float = 1e-3, keep: int = 60):
    """(t, xc, m, r) of the 100 Hz study's closed loop (current tree): the first ``keep`` steps (estimating)
    and ``keep`` steps after t_end (estimation stopped at t = 1.79 s: the frozen regime of the rest of the
    run); or None for the second set if the estimation has not stopped by then."""
    from controllers.adaptive import ch6_controller
    from controllers.base import Measurement, Reference
    from controllers.trajectory import table_trajectory
    from plant.dynamics import Dynamics
    from plant.integrators import rk4_advance
    from plant.presets import preset

    plant = Dynamics(preset("ch6-6link"))
    ctrl = ch6_controller("ch6-6link", model_update_interval=0.01)
    quintic, theta0 = table_trajectory("ch6-6link")
    nt, nb, n = plant.nt, plant.nb, plant.nq
    x = np.r_[theta0, np.zeros(nb), np.zeros(n)]
    early, late = [], []
    k_end = int(round(t_end / h))
    for k in range(k_end + keep):
        t = k * h
        m, r = Measurement.from_state(x, nt, nb), Reference(*quintic.evaluate(t))
        if k < keep:
            early.append((t, ctrl.xc.copy(), m, r))
        elif k >= k_end:
            late.append((t, ctrl.xc.copy(), m, r, ctrl._hold))
        v = ctrl.step(t, h, m, r).voltage
        x = rk4_advance(lambda z: plant.state_derivative(z, voltage=v), t, x, h, h / 2)
    return early, (late if not ctrl.estimating() else None)


def adaptive_fns(impls: dict) -> dict:
    early, late = _recorded_cases()
    fns = {}
    for name, impl in impls.items():
        sets = [("estimating, held 100 Hz", dict(model_update_interval=0.01), early),
                ("estimating, continuous", {}, early)]
        if late is not None:
            sets.append(("stopped, held 100 Hz", dict(model_update_interval=0.01), late))
        for label, opts, cases in sets:
            ctrl = impl.adaptive.ch6_controller("ch6-6link", **opts)
            it = {"i": 0}

            def step(c=ctrl, it=it, cases=cases):
                # consecutive recorded samples: one hold refresh per 10 steps, as in the study
                i = it["i"] = (it["i"] + 1) % len(cases)
                t, xc, m, r = cases[i][:4]
                if i == 0:
                    c.reset()
                    if len(cases[i]) > 4:  # mid-run: the hold the run had (its model terms are the same)
                        c._hold = cases[i][4]
                c.xc = xc.copy()
                c.step(t, 1e-3, m, r)
            fns[f"{name}: step ({label})"] = step
    return fns


def bench(kernels, blocks: int, block_ms: float, baseline_rev: str | None) -> dict:
    impls = {"new": Impl(None)}
    if baseline_rev:
        impls = {"old": Impl(export_revision(baseline_rev)), "new": impls["new"]}
    out = {"python": platform.python_version(), "numpy": np.__version__, "machine": platform.machine(),
           "baseline_rev": baseline_rev, "kernels": {}}
    try:
        import pinocchio

        out["pinocchio"] = pinocchio.__version__
    except ImportError:
        out["pinocchio"] = None
    groups = {
        "trajectory": lambda: {"ch6-6link": trajectory_fns(impls)},
        "pinocchio": lambda: {r: pinocchio_fns(impls, r) for r in ("ch6-6link", "t3776-case2")},
        "numpy": lambda: {r: numpy_fns(impls, r) for r in ("ch6-6link", "t3776-case2")},
        "adaptive": lambda: {"ch6-6link": adaptive_fns(impls)},
    }
    for kernel in kernels:
        if kernel == "pinocchio" and out["pinocchio"] is None:
            continue
        out["kernels"][kernel] = {}
        for robot, fns in groups[kernel]().items():
            stats = per_call_stats_interleaved(fns, blocks, block_ms)
            raw = stats.get("raw pinocchio.aba")
            for key, st in stats.items():
                if raw:
                    st["x_raw_p10"] = st["p10"] / raw["p10"]
            out["kernels"][kernel][robot] = stats
    return out


def print_table(res: dict) -> None:
    print(f"us per call, p10 / median of interleaved blocks (python {res['python']}, numpy {res['numpy']}, "
          f"pinocchio {res['pinocchio']}; old = {res['baseline_rev'] or '-'})")
    for kernel, robots in res["kernels"].items():
        for robot, stats in robots.items():
            print(f"\n{kernel} on {robot}")
            for key, st in stats.items():
                ratio = f"  x raw ABA {st['x_raw_p10']:5.2f}" if "x_raw_p10" in st else ""
                print(f"  {key:<44s} {st['p10']:9.2f} {st['median']:9.2f}{ratio}")
            for key, st in stats.items():  # old / new ratios of the same kernel
                if key.startswith("old: "):
                    new = stats.get("new: " + key[5:])
                    if new:
                        print(f"  speed-up {key[5:]:<35s} {st['p10'] / new['p10']:6.2f}x (p10) "
                              f"{st['median'] / new['median']:6.2f}x (median)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--baseline-rev", help="git revision whose plant/ and controllers/ are timed as 'old'")
    ap.add_argument("--kernels", default=",".join(KERNELS), help=f"comma-separated subset of {KERNELS}")
    ap.add_argument("--blocks", type=int, default=15, help="interleaved timing blocks per figure")
    ap.add_argument("--block-ms", type=float, default=30.0, help="target length of one timing block")
    ap.add_argument("--json", type=Path, help="write the figures to this JSON file")
    args = ap.parse_args(argv)
    kernels = [k for k in args.kernels.split(",") if k]
    unknown = sorted(set(kernels) - set(KERNELS))
    if unknown:
        ap.error(f"--kernels: unknown {unknown}; known: {KERNELS}")
    res = bench(kernels, args.blocks, args.block_ms, args.baseline_rev)
    print_table(res)
    if args.json:
        tmp = args.json.with_suffix(args.json.suffix + ".tmp")
        tmp.write_text(json.dumps(res, indent=2))
        tmp.replace(args.json)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
