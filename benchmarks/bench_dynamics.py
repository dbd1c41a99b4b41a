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

The robots come from :mod:`plant.presets` when it exists; otherwise from stand-ins below with the same
coordinates (joint and link springs where the reference notes put them, geometry and masses after Tables
5.1-5.3 / 6.7-6.9 under simple frame readings). The stand-ins are benchmark chains, not the presets' readings.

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
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from plant.description import Body, Link, RobotDescription, Spring, rot_x  # noqa: E402
from plant.dynamics import Dynamics, available_backends  # noqa: E402
from plant.model import Model  # noqa: E402
from plant.motors import DCMotor  # noqa: E402
from benchmarks.timing import per_call_stats_interleaved, per_call_us  # noqa: E402,F401  (harness/bench.py uses per_call_us)

ROBOTS = ("t3776-case2", "ch6-6link")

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
                            notes="benchmark stand-in (bench_dynamics.py), not the preset's readings")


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
