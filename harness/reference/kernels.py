"""Kernel timings: microseconds per forward-dynamics evaluation of the plant/ paths against Pinocchio (design
§3.2, §5 "Speed"), what ``flexarm bench`` reports as ``dynamics`` and ``scaling``. Speed is reported as
ratios measured in the same run, never asserted in tests.

Timing: the median over blocks of the mean per call within a block, each block long enough to swamp
``time.perf_counter`` resolution, garbage collection off (:func:`per_call_us`). The robots come from
:mod:`plant.presets`; a stand-in chain with the same coordinates is used where a preset is missing (the
stand-ins are benchmark chains, not the presets' readings). The command-line benchmark
(``python benchmarks/bench_dynamics.py``, profiles included) uses the functions here.
"""
from __future__ import annotations

import gc
import statistics
import time
from typing import Any

import numpy as np

from plant.description import Body, Link, RobotDescription, Spring, rot_x
from plant.dynamics import Dynamics, available_backends
from plant.model import Model
from plant.motors import DCMotor

__all__ = ["per_call_us", "per_call_us_interleaved", "per_call_stats_interleaved", "per_call_samples_interleaved",
           "percentile", "calls_per_block", "ROBOTS", "robot", "stand_in", "state",
           "bench_robot", "chain", "dynamics_table", "scaling_dynamics", "fit_exponent"]

ROBOTS = ("t3776-case2", "ch6-6link")
"""The robots the kernel is timed on: 13 and 9 coordinates."""


# ------------------------------------------------------------------------------------------ timing
def calls_per_block(fn, block_ms: float) -> int:
    """Calls per block so that one block lasts about ``block_ms`` (after one warm-up call)."""
    fn()
    n = 1
    while True:
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        dt = time.perf_counter() - t0
        if dt > block_ms * 1e-3 / 4 or n > 1 << 22:
            break
        n *= 2
    return max(1, int(n * (block_ms * 1e-3) / max(dt, 1e-9)))


def per_call_samples_interleaved(fns: dict, blocks: int = 15, block_ms: float = 40.0) -> dict:
    """Per function, the mean microseconds per call of each block, the functions' blocks alternating
    (A B C A B C ...), so that a change of machine load hits every function alike."""
    ns = {k: calls_per_block(f, block_ms) for k, f in fns.items()}
    samples: dict = {k: [] for k in fns}
    gc_was = gc.isenabled()
    gc.disable()  # a collection inside a block would be charged to whichever function ran then
    try:
        for _ in range(blocks):
            for k, fn in fns.items():
                n = ns[k]
                t0 = time.perf_counter()
                for _ in range(n):
                    fn()
                samples[k].append((time.perf_counter() - t0) / n * 1e6)
    finally:
        if gc_was:
            gc.enable()
    return samples


def percentile(values, p: float) -> float:
    """The p-th percentile (0..100) of ``values`` by linear interpolation between order statistics."""
    v = sorted(values)
    if not v:
        raise ValueError("percentile of no values")
    x = (len(v) - 1) * p / 100.0
    lo = int(x)
    hi = min(lo + 1, len(v) - 1)
    return v[lo] + (v[hi] - v[lo]) * (x - lo)


def per_call_stats_interleaved(fns: dict, blocks: int = 15, block_ms: float = 40.0) -> dict:
    """{name: {"p10": us, "median": us}} per call over interleaved blocks (see per_call_samples_interleaved)."""
    samples = per_call_samples_interleaved(fns, blocks, block_ms)
    return {k: {"p10": percentile(v, 10.0), "median": statistics.median(v)} for k, v in samples.items()}


def per_call_us_interleaved(fns: dict, blocks: int = 15, block_ms: float = 40.0) -> dict:
    """Median over blocks of the mean microseconds per call of each function, their blocks alternating."""
    samples = per_call_samples_interleaved(fns, blocks, block_ms)
    return {k: statistics.median(v) for k, v in samples.items()}


def per_call_us(fn, blocks: int = 15, block_ms: float = 40.0) -> float:
    """Median over blocks of the mean microseconds per call."""
    return per_call_us_interleaved({"f": fn}, blocks, block_ms)["f"]


# ------------------------------------------------------------------------------------------ stand-ins
# Table 6.7 / 6.8 (= Table 5.1 / 5.2): link length vector, CoM, offset angle (deg), mass, principal inertia.
_LENGTH = [(0, 0, 0.8128), (1.1776, 0, 0), (0, 0, 0), (0, 0, 1.397), (0, 0, 0), (0, 0, 0.1524)]
_COM = [(0, 0, -0.4318), (0.508, -0.0254, 0), (0.1016, -0.1778, 0), (0, 0, -0.508), (0, 0, 0), (0, 0, -0.1016)]
_OFFSET = [0, 90, 0, 90, -60, 60]
_MASS = [317.5, 680.4, 453.6, 68, 36.3, 27.2]
_INERTIA = [(0, 0, 29.3), (5.9, 52.7, 43.9), (49.7, 7.61, 49.7), (0.59, 0.59, 0.35), (0.23, 0.23, 0.06),
            (0.12, 0.12, 0.06)]
# Table 5.3 / 6.9, reading A of the swapped unit labels (K_t in N m/A, K_v in V s/rad)
_MOTORS = dict(inertia=[4.2e-3, 2.1e-3, 2.1e-3, 1.3e-3, 1.3e-3, 0.8e-3], damping=[0.4, 0.4, 0.3, 0.4, 0.3, 0.3],
               resistance=[0.8] * 6, torque_constant=[20, 20, 14, 11, 8, 8],
               back_emf_constant=[0.5, 0.5, 0.4, 0.3, 0.3, 0.2], gear_ratio=[100, 100, 100, 80, 30, 10])


def _stand_in(name: str, joint_springs: dict, link_springs: dict, payload: Body) -> RobotDescription:
    """T3-776-like 6R chain: frame j rotates about its z; link j+1 is placed at link j's length vector and
    twisted about x by its offset angle; bodies principal and centroidal in the link frame."""
    links = []
    for j in range(6):
        motor = DCMotor(**{k: float(v[j]) for k, v in _MOTORS.items()}, name=f"motor {j + 1}")
        links.append(Link(
            name=f"link {j + 1}", axis=(0, 0, 1),
            placement_translation=_LENGTH[j - 1] if j else (0.0, 0.0, 0.0),
            placement_rotation=rot_x(np.radians(_OFFSET[j])),
            body=Body(_MASS[j], _COM[j], _INERTIA[j]), tip=_LENGTH[j], actuator=motor,
            joint_spring=joint_springs.get(j), springs=link_springs.get(j, ()),
        ))
    return RobotDescription(name, tuple(links), payload=payload, gravity=(0, 0, -9.81),
                            notes="benchmark stand-in (harness/reference/kernels.py), not the preset's readings")


def stand_in(name: str) -> RobotDescription:
    if name == "t3776-case2":  # controllers-ch5.md §11.2: joints 1-3 torsional, 2 + 2 lateral link springs
        k = 3.5e6
        return _stand_in(
            "t3776-case2 (stand-in)",
            {0: 452000.0, 1: 339000.0, 2: 226000.0},
            {1: (Spring("translation", (0, 1, 0), k, (1.1776, 0, 0)), Spring("translation", (0, 0, 1), k, (1.1776, 0, 0))),
             2: (Spring("translation", (1, 0, 0), k, (0, 0, 1.397)), Spring("translation", (0, 0, 1), k, (0, 0, 1.397)))},
            Body(91.0, (0, 0, 0.0254), (0.06, 0.06, 0.06)))
    if name == "ch6-6link":  # adaptive-ch6.md §4.3, §9 C1: one spring at the link-2 tip, two at the elbow
        k = 4e6
        return _stand_in(
            "ch6-6link (stand-in)", {},
            {1: (Spring("translation", (0, 1, 0), k, (1.1776, 0, 0)),),
             2: (Spring("translation", (1, 0, 0), k), Spring("translation", (0, 0, 1), k))},
            Body(90.0, (0, 0, 0.0254), (0.06, 0.06, 0.06)))
    raise KeyError(name)


def robot(name: str) -> tuple[RobotDescription, str]:
    try:
        from plant import presets
    except ImportError:
        return stand_in(name), "stand-in (plant.presets absent)"
    try:
        return presets.preset(name), "plant.presets"
    except (KeyError, ValueError) as exc:
        return stand_in(name), f"stand-in (preset missing: {exc})"


# ------------------------------------------------------------------------------------------- states
def state(model: Model, seed: int = 0):
    rng = np.random.default_rng(seed)
    q = np.zeros(model.nq)
    q[: model.n_theta] = rng.uniform(-1.0, 1.0, model.n_theta)
    q[model.n_theta:] = rng.normal(size=model.n_beta) * 1e-4
    qd = rng.normal(size=model.nq)
    tau = rng.normal(size=model.n_theta) * 100.0
    return q, qd, tau


def bench_robot(name: str, blocks: int, block_ms: float) -> dict:
    desc, source = robot(name)
    model = Model(desc)
    q, qd, tau = state(model)
    fns: dict = {}  # path -> timed function (all timed together, interleaved)
    unavailable: list[str] = []
    backends = available_backends()
    dyns = {}
    for backend in ("lagrange", "rnea", "pinocchio"):
        if backend not in backends:
            continue
        try:
            dyn = Dynamics(model, backend=backend)
            dyn.forward_dynamics(q, qd, tau=tau)
        except (ImportError, ValueError, NotImplementedError) as exc:
            unavailable.append(f"Dynamics[{backend}] (unavailable: {exc})")
            continue
        dyns[backend] = dyn
        fns[f"Dynamics[{backend}].forward_dynamics"] = lambda d=dyn: d.forward_dynamics(q, qd, tau=tau)
    agreement = {}
    ref = dyns["lagrange"].forward_dynamics(q, qd, tau=tau)
    for backend, dyn in dyns.items():
        agreement[backend] = float(np.linalg.norm(dyn.forward_dynamics(q, qd, tau=tau) - ref) / np.linalg.norm(ref))

    raw_aba = None
    try:
        from plant import fast
    except ImportError:
        fast = None
    if fast is not None and fast.available() and fast.supports(model):
        import pinocchio as pin

        kern = fast.PinocchioKernel(model)
        lag = dyns["lagrange"]
        tau_full = lag.generalized_input(tau=tau) - lag.passive_forces(q, qd)
        agreement["fast.PinocchioKernel.forward_dynamics"] = float(
            np.linalg.norm(kern.forward_dynamics(q, qd, tau_full) - ref) / np.linalg.norm(ref))
        fns["fast.PinocchioKernel.forward_dynamics (ABA)"] = lambda: kern.forward_dynamics(q, qd, tau_full)
        # the lean path proposed for Dynamics[pinocchio]: generalized force as one linear map, then ABA
        nt, nq = model.n_theta, model.nq
        A = np.zeros((nq, nt + 2 * nq))
        A[:nt, :nt] = np.eye(nt)
        A[nt:, 2 * nt:nt + nq] = -model.K
        A[nt:, nt + nq + nt:] = -model.structural_damping
        fd = kern.linear_forward_dynamics(A)
        agreement["fast.PinocchioKernel.linear_forward_dynamics"] = float(
            np.linalg.norm(fd(q, qd, tau) - ref) / np.linalg.norm(ref))
        fns["fast.PinocchioKernel.linear_forward_dynamics"] = lambda: fd(q, qd, tau)
        pm, pd = kern.pin_model_armature, kern.pin_data_armature
        qp, vp, tp = (np.ascontiguousarray(x[kern.perm]) for x in (q, qd, tau_full))
        aba = pin.aba
        fns["raw pinocchio.aba from Python"] = lambda: aba(pm, pd, qp, vp, tp)
        pm0, pd0 = kern.pin_model, kern.pin_data
        crba, nle = pin.crba, pin.nonLinearEffects
        fns["raw pinocchio.crba + nonLinearEffects"] = lambda: (crba(pm0, pd0, qp), nle(pm0, pd0, qp, vp))
        permuted = not kern.identity
    else:
        permuted = None
    stats = per_call_stats_interleaved(fns, blocks, block_ms)
    raw = stats.get("raw pinocchio.aba from Python")
    raw_aba, raw_p10 = (raw["median"], raw["p10"]) if raw else (None, None)
    rows = [dict(path=p, us=st["median"], p10=st["p10"], x_raw_aba=(st["median"] / raw_aba if raw_aba else None),
                 x_raw_aba_p10=(st["p10"] / raw_p10 if raw_p10 else None)) for p, st in stats.items()]
    rows += [dict(path=p, us=float("nan"), p10=float("nan"), x_raw_aba=None, x_raw_aba_p10=None) for p in unavailable]
    return dict(robot=name, source=source, nq=model.nq, n_theta=model.n_theta, n_beta=model.n_beta,
                bodies=len(model.bodies), permuted=permuted, rows=rows,
                raw_aba_us=raw_aba, raw_aba_p10_us=raw_p10, agreement_vs_lagrange=agreement)


# ------------------------------------------------------------------------------------------ flexarm bench
def fit_exponent(x, y) -> float:
    """Slope of log y against log x (least squares)."""
    lx, ly = np.log(np.asarray(x, float)), np.log(np.asarray(y, float))
    return float(np.polyfit(lx, ly, 1)[0])


def dynamics_table(quick: bool, robots=("ch6-6link", "t3776-case2")) -> dict:
    """Forward-dynamics timings per robot: numpy path, accelerated backend, raw Pinocchio ABA, their ratios."""
    blocks, block_ms = (3, 10.0) if quick else (15, 40.0)
    out = {}
    for name in robots:
        r = bench_robot(name, blocks, block_ms)
        us = {row["path"]: row["us"] for row in r["rows"]}
        numpy_us = us.get("Dynamics[lagrange].forward_dynamics", float("nan"))
        acc_us = us.get("Dynamics[pinocchio].forward_dynamics", float("nan"))
        raw = r["raw_aba_us"]
        out[name] = dict(nq=r["nq"], n_theta=r["n_theta"], n_beta=r["n_beta"], source=r["source"],
                         numpy_us=numpy_us, accelerated_us=acc_us, rnea_us=us.get("Dynamics[rnea].forward_dynamics"),
                         pinocchio_raw_aba_us=raw,
                         numpy_over_pinocchio=(numpy_us / raw) if raw else None,
                         accelerated_over_pinocchio=(acc_us / raw) if raw else None,
                         agreement_vs_numpy=r["agreement_vs_lagrange"])
    return out


def chain(n: int):
    """A generated n-joint revolute chain (axes alternating z, y; 0.3 m links; no springs, no motors)."""
    links = []
    for j in range(n):
        axis = (0.0, 0.0, 1.0) if j % 2 == 0 else (0.0, 1.0, 0.0)
        links.append(Link(name=f"l{j + 1}", axis=axis, placement_translation=(0.3, 0.0, 0.0) if j else (0.0, 0.0, 0.0),
                          body=Body(2.0 / (1 + 0.05 * j), (0.15, 0.0, 0.0), (0.01, 0.02, 0.02)), tip=(0.3, 0.0, 0.0)))
    return RobotDescription(f"chain{n}", tuple(links), gravity=(0, 0, -9.81))


def scaling_dynamics(quick: bool) -> dict:
    sizes = (2, 8, 24, 48) if quick else (2, 4, 8, 12, 16, 24, 32, 48)
    blocks, block_ms = (3, 10.0) if quick else (9, 30.0)
    res: dict[str, Any] = {"nq": list(sizes)}
    for label, backend in (("numpy", "lagrange"), ("accelerated", "pinocchio")):
        if backend not in available_backends():
            res[f"{label}_us"] = None
            res[f"{label}_exponent"] = None
            continue
        times = []
        for n in sizes:
            model = Model(chain(n))
            dyn = Dynamics(model, backend=backend)
            rng = np.random.default_rng(n)
            q, qd, tau = rng.uniform(-1, 1, n), rng.normal(size=n), rng.normal(size=n)
            times.append(per_call_us(lambda: dyn.forward_dynamics(q, qd, tau=tau), blocks, block_ms))
        res[f"{label}_us"] = times
        res[f"{label}_exponent"] = fit_exponent(sizes, times)
    return res
