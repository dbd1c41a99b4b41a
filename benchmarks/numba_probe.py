"""Would a compiler pay? The adaptive controller's estimating RK4 stage (the held 100 Hz study's hottest
numpy-bound kernel) written for numba, against the package's numpy stage (issue 17 item 1: "where Python
arithmetic is still the limit, choose a well-kept compiler and measure it").

Measures, in one run: the per-call time of the numpy stage (``AdaptiveController.derivative`` inside a step)
and of the compiled stage on the same inputs (p10 / median of interleaved blocks), their agreement, and in
fresh subprocesses the import-plus-first-call time with an empty numba cache (what every FMU instance meets
when its sources are unpacked to a new directory, since numba keys its cache on the source file's path) and
with a warm one. The compiled stage is a probe, not a package path: numba is not a dependency.

    python benchmarks/numba_probe.py [--blocks N] [--block-ms MS] [--json PATH]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from benchmarks.timing import per_call_stats_interleaved  # noqa: E402

KERNEL_SOURCE = '''
import numpy as np
from numba import njit


@njit(cache=True)
def held_stage(xc, e0, ki, E, W, h0, pbn, tmpl, c_eta, rho, c_alpha, guard, nt, i_ie, i_eta, i_lam, i_xi):
    n = e0.shape[0]
    p = 10
    e = np.empty(n)
    for i in range(n):
        e[i] = e0[i] + ki[i] * xc[i_ie + i]
    L = np.empty((p, p))
    for i in range(p):
        for j in range(p):
            L[i, j] = 0.5 * (xc[i_lam + p * i + j] + xc[i_lam + p * j + i])
    a = xc[i_eta:i_eta + p].copy()
    for k in range(p):  # LU with partial pivoting, as dgesv
        piv = k
        big = abs(L[k, k])
        for i in range(k + 1, p):
            if abs(L[i, k]) > big:
                big = abs(L[i, k])
                piv = i
        if piv != k:
            for j in range(p):
                t = L[k, j]
                L[k, j] = L[piv, j]
                L[piv, j] = t
            t = a[k]
            a[k] = a[piv]
            a[piv] = t
        for i in range(k + 1, p):
            f = L[i, k] / L[k, k]
            for j in range(k + 1, p):
                L[i, j] -= f * L[k, j]
            a[i] -= f * a[k]
    for i in range(p - 1, -1, -1):
        s = a[i]
        for j in range(i + 1, p):
            s -= L[i, j] * a[j]
        a[i] = s / L[i, i]
    m = E.shape[0]
    le = np.zeros(m)
    for i in range(m):
        s = 0.0
        for j in range(n):
            s += E[i, j] * e[j]
        le[i] = s
    o = 16 + n
    ap = np.empty(p + 12)
    ap[:p] = a
    for r in range(12):
        s = 0.0
        for j in range(p):
            s += le[o + p * r + j] * a[j]
        ap[p + r] = s
    q1 = np.empty(n)
    for i in range(n):
        s = 0.0
        for j in range(p + 12):
            s += W[i, j] * ap[j]
        q1[i] = h0[i] + le[6 + i] + s
    ee = 0.0
    for i in range(nt):
        ee += e[i] * e[i]
    g = 0.0
    for i in range(nt, n):
        g += e[i] * (pbn[i - nt] - q1[i])
    s = 0.0
    for i in range(n):
        s += e[i] * e[i]
    g += c_alpha * s
    dx = tmpl.copy()
    for i in range(nt):
        u = q1[i] if ee <= guard else q1[i] + (-g / ee) * e[i]
        dx[i_xi + i] += u
    for j in range(p):
        s = 0.0
        for r in range(6):
            s += le[r] * le[o + p * r + j]
        dx[i_eta + j] = c_eta[j] + rho * (s - le[6 + n + j])
    return dx
'''


def _kernel_module(cache_dir: Path):
    path = cache_dir / "flexarm_numba_probe.py"
    path.write_text(KERNEL_SOURCE)
    sys.path.insert(0, str(cache_dir))
    import flexarm_numba_probe

    return flexarm_numba_probe


def _stage_inputs():
    """A mid-convergence held step of the ch6 study: the controller, its prepared (m, r) and a stage point."""
    from controllers.adaptive import ch6_controller
    from controllers.base import Measurement, Reference
    from controllers.trajectory import table_trajectory
    from plant.dynamics import Dynamics
    from plant.integrators import rk4_advance
    from plant.presets import preset

    plant = Dynamics(preset("ch6-6link"))
    ctrl = ch6_controller("ch6-6link", model_update_interval=0.01)
    quintic, theta0 = table_trajectory("ch6-6link")
    x = np.r_[theta0, np.zeros(3), np.zeros(9)]
    for k in range(40):
        t = k * 1e-3
        m, r = Measurement.from_state(x, 6, 3), Reference(*quintic.evaluate(t))
        v = ctrl.step(t, 1e-3, m, r).voltage
        x = rk4_advance(lambda z: plant.state_derivative(z, voltage=v), t, x, 1e-3, 5e-4)
    t = 40e-3
    m, r = Measurement.from_state(x, 6, 3), Reference(*quintic.evaluate(t))
    ctrl.prepare(m, r)
    ctrl.xc = ctrl.on_sample(t, ctrl.xc, m, r)
    ctrl.output(t, ctrl.xc, m, r)
    k1 = ctrl.derivative(t, ctrl.xc, m, r)
    xs = ctrl.xc + 0.5e-3 * k1  # the point of stage 2
    p = ctrl._prep_step
    return ctrl, m, r, t + 0.5e-3, xs, p


def _cold_and_warm(cache_dir: Path) -> dict:
    """Import + first call of the compiled stage in fresh interpreters: empty cache, then warm."""
    code = ("import time, sys, numpy as np; t0 = time.perf_counter(); sys.path.insert(0, {d!r}); "
            "import flexarm_numba_probe as k; n = 9; x = np.zeros(256); x[19:119] = np.eye(10).ravel(); "
            "k.held_stage(x, np.zeros(n), np.ones(n), np.zeros((155, n)), np.zeros((n, 22)), "
            "np.zeros(n), np.zeros(3), np.zeros(256), np.zeros(10), 1e-6, 1.0, 1e-12, 6, 0, 9, 19, 239); "
            "print(time.perf_counter() - t0)").format(d=str(cache_dir))
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir / "subprocess-cache"))  # empty at the first run
    out = {}
    for label in ("cold_s", "warm_s"):
        res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
        out[label] = float(res.stdout.strip().splitlines()[-1])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--blocks", type=int, default=15)
    ap.add_argument("--block-ms", type=float, default=30.0)
    ap.add_argument("--json", type=Path)
    args = ap.parse_args(argv)
    try:
        import numba
    except ImportError:
        print("numba is not installed: nothing to probe")
        return 0
    with tempfile.TemporaryDirectory(prefix="flexarm-numba-") as tmp:
        tmp = Path(tmp)
        os.environ["NUMBA_CACHE_DIR"] = str(tmp / "cache")
        kern = _kernel_module(tmp)
        ctrl, m, r, ts, xs, p = _stage_inputs()
        hp = ctrl._hold_products
        sl = ctrl._sl
        args_k = (xs, p.e0, ctrl.ki, p.E, p.W, p.h0, p.pbn, p.dx0_held, hp[4], ctrl.rho, ctrl._c_alpha,
                  ctrl.u3_guard, ctrl.n_theta, sl["ie"].start, ctrl._sl_eta.start, ctrl._sl_lam.start,
                  sl["xi"].start)
        ref = ctrl.derivative(ts, xs, m, r)
        got = kern.held_stage(*args_k)
        agreement = float(np.max(np.abs(got - ref) / (1.0 + np.abs(ref))))
        stats = per_call_stats_interleaved({"numpy stage": lambda: ctrl.derivative(ts, xs, m, r),
                                            "numba stage": lambda: kern.held_stage(*args_k)},
                                           args.blocks, args.block_ms)
        ctrl.prepare(None, None)
        starts = _cold_and_warm(tmp)
    res = {"numba": numba.__version__, "agreement_max_rel": agreement, "per_call_us": stats, **starts}
    print(f"numba {res['numba']}: estimating held RK4 stage of the ch6 adaptive controller")
    for k, st in stats.items():
        print(f"  {k:<14s} p10 {st['p10']:7.2f} us  median {st['median']:7.2f} us")
    print(f"  speed-up (p10) {stats['numpy stage']['p10'] / stats['numba stage']['p10']:.1f}x; "
          f"max relative difference {agreement:.1e}")
    print(f"  import + first call in a fresh process: empty cache {starts['cold_s']:.2f} s, "
          f"warm cache {starts['warm_s']:.2f} s")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
