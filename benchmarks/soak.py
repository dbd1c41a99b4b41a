"""Soak and long-cycle checks of issue 9 part 5 (NOT run in CI).

    python benchmarks/soak.py cycles [--count 1000] [--build-dir DIR]   # every catalog FMU kind, in one process
    python benchmarks/soak.py soak [--minutes 10] [--build-dir DIR]     # the 6-link study in a loop

``cycles``: count x (load, instantiate, setupExperiment, initialize, 5 doSteps, terminate, free) of each FMU
of the build folder, reporting RSS after the 50-cycle warm-up and at the end (KiB per cycle).
``soak``: runs ch6-6link-adaptive-zero (``--set duration=...``, default 0.5 s) into one folder again and again
for the given wall time; every run must be ok and give the same results.csv bytes; prints RSS per run.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from tests.reliability.common import cycle_fmu, rss_kib  # noqa: E402


def cycles(args) -> int:
    build = Path(args.build_dir)
    for f in sorted(build.glob("*.fmu")):
        t0 = time.perf_counter()
        s = cycle_fmu(f, args.count, sample_every=50)
        per = (s[-1] - s[1]) / max(1, args.count - 50)
        print(f"{f.stem:<28} {args.count} cycles {time.perf_counter() - t0:7.1f} s  RSS {s[0] // 1024} -> "
              f"{s[1] // 1024} (after 50) -> {s[-1] // 1024} MiB  {per:6.1f} KiB/cycle", flush=True)
    return 0


def soak(args) -> int:
    import tempfile

    from harness.run import run_scenario

    out = Path(tempfile.mkdtemp(prefix="flexarm_soak_"))
    end = time.monotonic() + 60 * args.minutes
    ref, n, first = None, 0, None
    while time.monotonic() < end:
        s = run_scenario(args.scenario, out, quiet=True, build_dir=args.build_dir, sets=[f"duration={args.duration}"],
                         plots=False, write_ssp=False)
        data = (out / "results.csv").read_bytes()
        ref = ref or data
        n += 1
        rss = rss_kib()
        first = first or rss
        print(f"run {n:4d}: {s['status']}  identical={data == ref}  RSS {rss // 1024} MiB", flush=True)
        if s["status"] != "ok" or data != ref:
            return 1
    print(f"{n} runs in {args.minutes} min; RSS first {first // 1024} MiB, last {rss_kib() // 1024} MiB")
    return 0


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="what", required=True)
    c = sub.add_parser("cycles")
    c.add_argument("--count", type=int, default=1000)
    c.add_argument("--build-dir", default=str(ROOT / "fmus" / "build"))
    s = sub.add_parser("soak")
    s.add_argument("--minutes", type=float, default=10.0)
    s.add_argument("--scenario", default="ch6-6link-adaptive-zero")
    s.add_argument("--duration", type=float, default=0.5)
    s.add_argument("--build-dir", default=str(ROOT / "fmus" / "build"))
    args = p.parse_args()
    return cycles(args) if args.what == "cycles" else soak(args)


if __name__ == "__main__":
    sys.exit(main())
