"""Soak and long-cycle checks of issue 9 part 5 (NOT run in CI).

    python benchmarks/soak.py cycles [--count 1000] [--build-dir DIR] [--only GLOB] [--reset]  # every FMU kind
    python benchmarks/soak.py soak [--minutes 10 | --runs N] [--fresh] [--build-dir DIR] [--csv FILE]  # 6-link study

``cycles``: count x (load, instantiate, setupExperiment, initialize, 5 doSteps, terminate, free) of each FMU
of the build folder, one FMU after the other in this process (tests/reliability/test_long_runs.py
``probe_cycles``); per FMU: time, RSS after the 50-cycle warm-up and at the end, KiB per cycle and Python
memory blocks per cycle after the warm-up, sys.path growth and copies of the slave class left alive.
``--reset``: one instantiation, then count x (setupExperiment ... terminate, fmi2Reset), the cycle of a kept
instance (harness/engine/pool.py), growth counted after 100 cycles.
``soak``: runs ch6-6link-adaptive-zero (``--set duration=...``, default 0.5 s) into one folder again and again
for the given wall time (or ``--runs`` runs); every run must be ok and give the same results.csv bytes;
prints (and with ``--csv`` writes) RSS and Python memory blocks (after a gc) per run, and at the end the
slopes of both over the last two thirds of the runs (least squares, per run). ``--trim`` calls glibc
``malloc_trim(0)`` before each RSS sample (what of the growth is free memory the allocator keeps). The runs
reuse FMU instances (harness/engine/pool.py) as ``run_scenario`` does by default; ``--fresh`` instantiates and
frees every FMU in every run instead.
"""
from __future__ import annotations

import argparse
import array
import ctypes
import gc
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.reliability.common import rss_kib  # noqa: E402


def _trim() -> None:
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except OSError:  # not glibc
        pass


def slope(ys: list[float]) -> float:
    """Least-squares slope of ys against 0, 1, 2, ... (per sample)."""
    n = len(ys)
    if n < 2:
        return 0.0
    mx, my = (n - 1) / 2, sum(ys) / n
    return sum((i - mx) * (y - my) for i, y in enumerate(ys)) / sum((i - mx) ** 2 for i in range(n))


def cycles(args) -> int:
    from tests.reliability.test_long_runs import WARMUP, probe_cycles

    build = Path(args.build_dir)
    files = sorted(build.glob(args.only if args.only.endswith(".fmu") else args.only + ".fmu"))
    print(f"{'FMU':<28} {'cycles':>6} {'time':>8}  RSS start -> after warm-up -> end     KiB/cycle  blocks/cycle"
          "  sys.path  classes", flush=True)
    for f in files:
        warmup = 2 * WARMUP if args.reset else WARMUP  # a kept instance's caches fill over ~100 cycles
        r = probe_cycles(f, args.count, warmup=warmup, sample_every=WARMUP, reset=args.reset)
        s, w, e = r["samples"][0], r["warm"], r["end"]
        print(f"{f.stem:<28} {args.count:>6} {r['seconds']:7.1f}s  {s['rss'] / 1024:6.1f} -> {w['rss'] / 1024:6.1f} -> "
              f"{e['rss'] / 1024:6.1f} MiB  {r['kib_per_cycle']:9.2f}  {r['blocks_per_cycle']:12.1f}"
              f"  {w['path']:>3}->{e['path']:<4}  {w['classes']}->{e['classes']}", flush=True)
    return 0


def soak(args) -> int:
    import tempfile

    from harness.runs.run import run_scenario

    out = Path(tempfile.mkdtemp(prefix="flexarm_soak_"))
    csv = open(args.csv, "w", encoding="utf-8") if args.csv else None
    if csv:
        csv.write("run,seconds,rss_kib,blocks\n")
    t0 = time.monotonic()
    end = t0 + 60 * args.minutes
    # machine-integer arrays: a list of ints would itself add two Python blocks per run to what is measured
    ref, n, rss, blocks = None, 0, array.array("q"), array.array("q")
    try:
        while time.monotonic() < end and (args.runs is None or n < args.runs):
            s = run_scenario(args.scenario, out, quiet=True, build_dir=args.build_dir,
                             sets=[f"duration={args.duration}"], plots=False, write_ssp=False,
                             reuse_instances=not args.fresh)
            data = (out / "results.csv").read_bytes()
            ref = ref or data
            n += 1
            if args.trim:
                _trim()
            gc.collect()
            blocks.append(sys.getallocatedblocks())
            rss.append(rss_kib())
            elapsed = time.monotonic() - t0
            if csv:
                csv.write(f"{n},{elapsed:.1f},{rss[-1]},{blocks[-1]}\n")
                csv.flush()
            print(f"run {n:4d} {elapsed:7.1f} s: {s['status']}  identical={data == ref}  RSS {rss[-1] / 1024:.1f} MiB"
                  f"  blocks {blocks[-1]}", flush=True)
            if s["status"] != "ok" or data != ref:
                return 1
    finally:
        if csv:
            csv.close()
    tail, tail_blocks = rss[n // 3:], blocks[n // 3:]
    print(f"{n} runs in {(time.monotonic() - t0) / 60:.1f} min ({args.scenario}, duration {args.duration} s, "
          f"{'fresh instances' if args.fresh else 'instances reused'}); "
          f"RSS run 1 {rss[0] / 1024:.1f} MiB, run {n // 3 + 1} {tail[0] / 1024:.1f} MiB, "
          f"last {rss[-1] / 1024:.1f} MiB; slope over the last {len(tail)} runs {slope(tail):.2f} KiB/run, "
          f"{slope(tail_blocks):.2f} Python blocks/run (blocks {tail_blocks[0]} -> {tail_blocks[-1]})")
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    c = sub.add_parser("cycles")
    c.add_argument("--count", type=int, default=1000)
    c.add_argument("--build-dir", default=str(ROOT / "fmus" / "build"))
    c.add_argument("--only", default="*", help="file name pattern of the FMUs to cycle (default: all)")
    c.add_argument("--reset", action="store_true",
                   help="one instantiation, then cycles of a kept instance (fmi2Reset; harness/engine/pool.py)")
    s = sub.add_parser("soak")
    s.add_argument("--minutes", type=float, default=10.0)
    s.add_argument("--runs", type=int, default=None, help="stop after this many runs (default: run for --minutes)")
    s.add_argument("--scenario", default="ch6-6link-adaptive-zero")
    s.add_argument("--duration", type=float, default=0.5)
    s.add_argument("--build-dir", default=str(ROOT / "fmus" / "build"))
    s.add_argument("--csv", default=None, help="write run, seconds, RSS (KiB) per run to this file")
    s.add_argument("--trim", action="store_true", help="malloc_trim(0) before each RSS sample")
    s.add_argument("--fresh", action="store_true",
                   help="instantiate and free every FMU in every run (no instance reuse, harness/engine/pool.py)")
    args = p.parse_args()
    return cycles(args) if args.what == "cycles" else soak(args)


if __name__ == "__main__":
    sys.exit(main())
