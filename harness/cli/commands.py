"""The verbs of the ``flexarm`` command (design §3.6): a handler of a few lines each, calling one function of
harness/runs, harness/studies or fmus, and the ``register_*`` functions that add them to the parser
(harness/cli/flexarm.py).

::

    flexarm list [-v]
    flexarm build [--robot NAME|all] [--interface cs|me|all] [--out DIR] [--jobs N]
    flexarm run SCENARIO [--out DIR] [--set k=v]... [--master fmpy|libcosim|ecos] [--quiet] [--build-dir DIR]
    flexarm sweep SCENARIO --param NAME --values a,b,c [--jobs N] [--out DIR] [--set k=v]... [--build-dir DIR]
                  [--executor local|dask --scheduler ADDRESS]
    flexarm export-ssp SCENARIO --out FILE.ssp [--set k=v]... [--as-is] [--build-dir DIR]
    flexarm reproduce [--quick] [--out DIR] [--jobs N] [--runs DIR] [--fresh] [--cap NAME=S]... [--skip NAME]...
                      [--no-experiments] [--no-study]
    flexarm study [--quick] [--out DIR] [--jobs N] [--fresh] [--ranges [--factorial]]
    flexarm bench [--quick] [--out DIR] [--markdown FILE] [--quiet] [--build-dir DIR]

Errors a user can cause (unknown scenario, bad --set, unreadable or invalid scenario file, unknown
parameter, a parameter outside the min/max its FMU declares or refused by the FMU before the first step, a
master that is not available, bad arguments) print one line ``flexarm: error: ...`` on stderr and exit with
code 2; an output that cannot be written (full disk, no permission, an output folder another run owns) one
line naming the file and exit code 3 (harness/cli/errors.py). ``run`` exits 0 when the run's status is
``ok``, 1 when it is ``diverged`` or ``error``, and 128 + n when a signal n interrupted it (130 Ctrl-C, 143
SIGTERM, 129 SIGHUP, 131 SIGQUIT: the run stops at its next communication step; one line ``flexarm:
interrupted ... at t = ... s; results in DIR`` on stderr). The files are written in every one of these
cases. ``sweep`` exits 128 + n the same way, with the finished points in sweep.csv (``--resume`` runs the
others).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from fmus.build_all import DEFAULT_OUT, build
from fmus.builder import BuildError
from fmus.catalog import KINDS, ROBOTS, entries, preset_notes, presets
from harness.interop.ssp import export_ssp
from harness.interop.thirdparty import portable
from harness.runs.assembly import build_system
from harness.runs.run import fmt, run_scenario, summary_lines
from harness.runs.scenarios import list_scenarios, list_scenarios_lines, load_scenario
from harness.runs.sweep import split_values, sweep
from harness.studies.bench import bench, markdown, table_lines
from harness.studies.reproduce import reproduce
from harness.studies.update_study import study

from .errors import UsageError, guard, one_line_errors, say, writable_dir

__all__ = ["REGISTER", "cmd_list", "cmd_build", "cmd_run", "cmd_sweep", "cmd_export_ssp", "cmd_reproduce",
           "cmd_study", "cmd_bench"]

_RAW = dict(formatter_class=argparse.RawDescriptionHelpFormatter)


# ------------------------------------------------------------------------------------------------ handlers
def cmd_list(args: argparse.Namespace) -> int:
    """Robots (presets), FMU kinds, the FMUs of each robot, and the shipped scenarios."""
    print("robots (presets):")
    for name, summary in presets():
        print(f"  {name:<20} {summary}")
        for line in (preset_notes(name).splitlines() if args.verbose else ()):
            print(f"  {'':<20}   {line}")
    print("FMU kinds:")
    for kind, (_, _, summary) in KINDS.items():
        print(f"  {kind:<20} {summary}")
    print("FMUs (flexarm build): FMI 2.0 co-simulation | their FMI 3.0 Model Exchange twins (interface = \"me\")")
    for robot in ROBOTS:
        print(f"  {robot:<20} {', '.join(e.file_name for e in entries(robot))}")
        print(f"  {'':<20} {', '.join(e.file_name for e in entries(robot, 'me'))}")
    print("scenarios (flexarm run NAME):")
    print("\n".join(list_scenarios_lines()))
    return 0


def cmd_build(args: argparse.Namespace) -> int:
    """Build the catalog FMUs of one robot, or of all: the FMI 2.0 co-simulation FMUs, their FMI 3.0 Model
    Exchange twins, or both (default)."""
    if args.robot != "all" and args.robot not in ROBOTS:
        raise UsageError(f"unknown robot {args.robot!r}; valid: all, {', '.join(ROBOTS)}")
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    out, t0 = args.out or DEFAULT_OUT, time.perf_counter()
    try:
        paths = build(args.robot, out, jobs=args.jobs, interface=args.interface,
                      progress=lambda entry, path, seconds: print(f"  {path}  ({seconds:.1f} s)", flush=True))
    except BuildError as exc:
        raise UsageError(f"build failed: {str(exc).splitlines()[0]}") from exc
    print(f"built {len(paths)} FMU(s) in {out} in {time.perf_counter() - t0:.1f} s")
    return 0


@guard
def cmd_run(args: argparse.Namespace) -> int:
    """Run a scenario; print its status and the main metrics; exit 0 if ok, 1 if diverged or error, 130 if
    interrupted (Ctrl-C; the files are written with every row recorded)."""
    sc = load_scenario(args.scenario, args.set or [])  # errors before any folder is made
    out = Path(args.out) if args.out else Path("runs") / sc.name  # made and owned by run_scenario, after its checks
    log = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    summary = run_scenario(sc, out, master=args.master, quiet=args.quiet, build_dir=args.build_dir, log=log)
    print("\n".join(summary_lines(sc.name, summary, out)))
    return 0 if summary["status"] == "ok" else 1


@guard
def cmd_sweep(args: argparse.Namespace) -> int:
    """Run a scenario once per value of a parameter, in parallel; write sweep.csv and sweep.png."""
    sc = load_scenario(args.scenario, args.set or [])
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs must be >= 1, got {args.jobs}")
    values = split_values(args.values)
    out = Path(args.out) if args.out else Path("sweeps") / f"{sc.name}-{args.param}"
    progress = None if args.quiet else (lambda text, s: say(
        f"  {args.param}={text}: {s.get('status')}, max tracking error (deg) {fmt(s.get('max_tracking_error_deg'))}"))
    rows = sweep(sc, args.param, values, args.jobs, out, build_dir=args.build_dir, sets=args.set or [],
                 progress=progress, executor=args.executor, scheduler=args.scheduler, resume=args.resume)
    bad = sum(1 for r in rows if r.get("status") != "ok")
    print(f"{sc.name}: {len(values)} value(s) of {args.param}, {bad} not ok; wrote {out}/sweep.csv, {out}/sweep.png")
    return 0


@guard
def cmd_export_ssp(args: argparse.Namespace) -> int:
    """Write the system a scenario runs as an SSP 1.0 archive."""
    parts = load_scenario(args.scenario, args.set or []).resolved_variants()
    prepared, out = build_system(parts[0], args.build_dir), Path(args.out)
    if out.is_dir():
        raise UsageError(f"--out {out} is a folder; give a file name ending in .ssp")
    writable_dir(out.parent if str(out.parent) else Path("."))
    system, changes = prepared.system, []
    # what libcosim, Ecos and any SSP tool run the same way (or one line saying why not); export_ssp itself
    # refuses a Model Exchange system with its own one line
    if not args.as_is and getattr(system, "interface", "cs") != "me":
        p = portable(system)
        system, changes = p.system, p.notes
    export_ssp(system, out)
    note = "" if len(parts) == 1 else (f" (variant {parts[0].variant} of {', '.join(p.variant for p in parts)}; "
                                       "choose one with --set variants=NAME)")
    form = "as flexarm's master runs it" if args.as_is else "portable: Jacobi, every FMU at the base step"
    print(f"wrote {out} ({form}): {len(system.instances)} FMUs, {len(system.connections)} connections{note}")
    notes = list(prepared.notes) + changes
    print("\n".join(f"  note: {n}" for n in notes), end="\n" if notes else "")
    return 0


def _caps(items) -> dict[str, float]:
    """``--cap NAME=SECONDS`` (NAME a scenario or a prefix of scenario names) -> {NAME: seconds}."""
    caps = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        try:
            seconds = float(value)
        except ValueError:
            seconds = float("nan")
        if not sep or not name or not seconds > 0:
            raise UsageError(f"--cap wants NAME=SECONDS with SECONDS > 0, got {item!r}")
        caps[name] = seconds
    return caps


def cmd_reproduce(args: argparse.Namespace) -> int:
    """Run every case of both sources through the FMUs and write REPORT.md."""
    caps, skip = _caps(args.cap), list(args.skip or ())
    known = list_scenarios()
    for name in list(caps) + skip:
        if not any(n == name or n.startswith(name) for n in known):
            raise UsageError(f"--cap/--skip: no scenario is or starts with {name!r}")
    reproduce(args.out, quick=args.quick, jobs=args.jobs, runs_dir=args.runs, reuse=not args.fresh, caps=caps,
              skip=skip, experiments=not args.no_experiments, with_study=not args.no_study)
    return 0


def cmd_study(args: argparse.Namespace) -> int:
    """The update-rate study alone (report §6.6 and beyond): STUDY.md."""
    if args.ranges:  # the slow study of what the seed cannot pin (harness.studies.ch6_ranges)
        from harness.studies.ch6_ranges import study_ranges

        res = study_ranges(Path(args.out) / "ranges", jobs=args.jobs, factorial=args.factorial, reuse=not args.fresh)
        print(f"ranges: wrote {', '.join(str(f) for f in res['files'])}")
        return 0
    study(args.out, quick=args.quick, jobs=args.jobs, reuse=not args.fresh)
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    """Speed benchmarks (issues 8 and 17): dynamics kernel, the empty FMU step, co-simulation against the
    monolithic reference, libcosim and Ecos (interleaved runs, per-step p10 and median, where a step goes per
    FMU and layer), scaling, the study's real-time factor, sweep speed-up; prints a table and writes bench.json
    (and, with --markdown, docs/performance.md's body)."""
    out = Path(args.out or "bench")
    log = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    r = bench(out, quick=args.quick, build_dir=args.build_dir, log=log)
    print("\n".join(table_lines(r)) + f"\n\nwrote {out / 'bench.json'}")
    if args.markdown:
        Path(args.markdown).write_text(markdown(r), encoding="utf-8")
        print(f"wrote {args.markdown}")
    return 0


# ------------------------------------------------------------------------------------------------ parsers
def _add(subparsers, name: str, func, help_text: str, **kwargs) -> argparse.ArgumentParser:
    p = subparsers.add_parser(name, help=help_text, description=func.__doc__, **kwargs)
    p.set_defaults(func=func)
    return one_line_errors(p)


def _build_dir(p: argparse.ArgumentParser) -> None:
    p.add_argument("--build-dir", metavar="DIR", default=None, help="FMU cache (default: fmus/build)")


def register_list(sub) -> None:
    p = _add(sub, "list", cmd_list, "robots, FMU kinds, scenarios")
    p.add_argument("-v", "--verbose", action="store_true", help="also print each preset's readings")


def register_build(sub) -> None:
    p = _add(sub, "build", cmd_build, "build FMUs (default out: fmus/build)")
    p.add_argument("--robot", default="all", metavar="NAME|all", help="preset whose FMUs to build (default: all)")
    p.add_argument("--interface", default="all", choices=("cs", "me", "all"),
                   help="cs: FMI 2.0 co-simulation, me: FMI 3.0 Model Exchange twins, all: both (default)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: fmus/build)")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="parallel builds (default: CPUs, max 4)")


def register_run(sub) -> None:
    p = _add(sub, "run", cmd_run, "run a scenario: results.csv, summary.json, plots, system.ssp", **_RAW)
    p.add_argument("scenario", metavar="SCENARIO", help="scenario name (flexarm list) or path of a .toml file")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default: runs/SCENARIO)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                   help="override a field or parameter (duration=2, controller.Kp=[300,150], update_mode=A); repeatable")
    p.add_argument("--master", default="fmpy", metavar="fmpy|libcosim|ecos",
                   help="co-simulation master: fmpy (ours), libcosim or ecos (Jacobi only)")
    p.add_argument("--quiet", action="store_true", help="no progress bar, no build messages")
    _build_dir(p)


def register_sweep(sub) -> None:
    p = _add(sub, "sweep", cmd_sweep, "run a scenario for several values of one parameter, in parallel", **_RAW)
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--param", required=True, metavar="NAME",
                   help="any --set key (update_interval, controller.Kp, plant.payload_mass, ...)")
    p.add_argument("--values", required=True, metavar="a,b,c", help="comma-separated values (lists in brackets)")
    p.add_argument("--jobs", type=int, default=None, metavar="N", help="parallel processes (default: CPUs)")
    p.add_argument("--executor", default="local", choices=("local", "dask"),
                   help="local processes (default) or an existing Dask distributed cluster (extra: dask)")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="Dask scheduler address for --executor dask (tcp://host:port)")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default: sweeps/SCENARIO-PARAM)")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], help="override for every point")
    p.add_argument("--quiet", action="store_true", help="no line per finished point")
    p.add_argument("--resume", action="store_true",
                   help="keep the points an earlier sweep into --out finished; run only the others")
    _build_dir(p)


def register_export_ssp(sub) -> None:
    p = _add(sub, "export-ssp", cmd_export_ssp, "write a scenario's system as SSP 1.0", **_RAW)
    p.add_argument("scenario", metavar="SCENARIO")
    p.add_argument("--out", required=True, metavar="FILE.ssp", help="the .ssp file to write")
    p.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], help="override (see run)")
    p.add_argument("--as-is", action="store_true",
                   help="the system as flexarm's own master runs it (Gauss-Seidel, step multipliers, connection "
                        "delays, kept in flexarm annotations that other tools ignore) instead of the portable form")
    _build_dir(p)


def register_reproduce(sub) -> None:
    p = _add(sub, "reproduce", cmd_reproduce, "run every case of both sources and write REPORT.md")
    p.add_argument("--out", default="reproduce", metavar="DIR", help="output folder (default: reproduce)")
    p.add_argument("--quick", action="store_true", help="one short scenario per section, reduced sweep (CI)")
    p.add_argument("--jobs", type=int, default=2, metavar="N", help="parallel runs (default 2)")
    p.add_argument("--runs", default=None, metavar="DIR", help="scenario run folder (default: OUT/runs)")
    p.add_argument("--fresh", action="store_true", help="re-run even when a run folder can be reused")
    p.add_argument("--cap", action="append", metavar="NAME=S",
                   help="run scenario NAME (or every scenario starting with NAME) for S seconds only (repeatable)")
    p.add_argument("--skip", action="append", metavar="NAME",
                   help="leave scenario NAME (or every scenario starting with NAME) out (repeatable)")
    p.add_argument("--no-experiments", action="store_true",
                   help="do not run the experiments of the differing claims (cached ones are still shown)")
    p.add_argument("--no-study", action="store_true", help="leave the update-rate study out (flexarm study runs it)")


def register_study(sub) -> None:
    p = _add(sub, "study", cmd_study, "the update-rate study alone (report §6.6 and beyond): STUDY.md")
    p.add_argument("--out", default="study", metavar="DIR", help="output folder (default: study)")
    p.add_argument("--quick", action="store_true", help="the 100 Hz reproductions, 3 s sweep at 1/10/100 ms")
    p.add_argument("--jobs", type=int, default=2, metavar="N", help="parallel runs (default 2)")
    p.add_argument("--fresh", action="store_true", help="re-run even when a run folder can be reused")
    p.add_argument("--ranges", action="store_true", help="instead: the Ch. 6 quantities the seed cannot pin, as "
                   "ranges over its unknowns (threshold, start deflection, springs, twist; slow): OUT/ranges")
    p.add_argument("--factorial", action="store_true", help="with --ranges: every combination of the unknowns")


def register_bench(sub) -> None:
    p = _add(sub, "bench", cmd_bench, "speed benchmarks: writes bench.json")
    p.add_argument("--quick", action="store_true", help="short runs, one round, few sizes (a few minutes; indicative figures)")
    p.add_argument("--out", metavar="DIR", default=None, help="output folder (default: bench)")
    p.add_argument("--markdown", metavar="FILE", default=None,
                   help="also write the table and the targets as Markdown (docs/performance.md)")
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    _build_dir(p)


REGISTER = (register_list, register_build, register_run, register_sweep, register_export_ssp, register_reproduce,
            register_study, register_bench)
"""Every verb, in the order ``flexarm --help`` lists them."""
