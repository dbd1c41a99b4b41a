"""The ``flexarm`` command line (design §3.6): small verbs that each do one thing and print plainly.

Bad input ends with one clear message on stderr and exit code 2; ``--debug`` shows the traceback.
Ctrl-C ends with one line and exit code 130: ``flexarm: interrupted at t = ... s; results in DIR`` when a
run was stopped and its files written (harness/run.py ``RunInterrupted``), else ``flexarm: interrupted``.
"""
from __future__ import annotations

import argparse
import sys

from plant.errors import DescriptionError

from .scenarios import ScenarioError
from .system import ConfigError


class UsageError(Exception):
    """A user error: printed as one line, exit code 2."""


def cmd_list(args: argparse.Namespace) -> int:
    from plant.presets import list_presets, preset_notes

    print("robots (presets):")
    for name, summary in list_presets():
        print(f"  {name:<20} {summary}")
        if args.verbose:
            for line in preset_notes(name).splitlines():
                print(f"  {'':<20}   {line}")
    _list_fmus(args)
    from . import commands

    commands.print_scenarios()
    return 0


def _list_fmus(args: argparse.Namespace) -> None:
    """The FMU kinds of the catalog (fmus/catalog.py), per robot."""
    from fmus.catalog import KINDS, ROBOTS, entries

    print("FMU kinds:")
    for kind, (_, _, summary) in KINDS.items():
        print(f"  {kind:<20} {summary}")
    print("FMUs (flexarm build):")
    for robot in ROBOTS:
        print(f"  {robot:<20} {', '.join(e.file_name for e in entries(robot))}")


def cmd_build(args: argparse.Namespace) -> int:
    import time

    from fmus.build_all import DEFAULT_OUT, build
    from fmus.builder import BuildError
    from fmus.catalog import ROBOTS

    robot = args.robot
    if robot != "all" and robot not in ROBOTS:
        raise UsageError(f"unknown robot {robot!r}; valid: all, {', '.join(ROBOTS)}")
    out = args.out or DEFAULT_OUT

    def progress(entry, path, seconds):
        print(f"  {path}  ({seconds:.1f} s)", flush=True)

    t0 = time.perf_counter()
    try:
        paths = build(robot, out, jobs=args.jobs, progress=progress)
    except BuildError as exc:
        raise UsageError(f"build failed: {str(exc).splitlines()[0]}") from exc
    print(f"built {len(paths)} FMU(s) in {out} in {time.perf_counter() - t0:.1f} s")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexarm", description="Co-simulation of compliant robot arms via FMI 2.0")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True)
    pl = sub.add_parser("list", help="robots, FMU kinds, scenarios")
    pl.add_argument("-v", "--verbose", action="store_true", help="also print each preset's readings")
    pl.set_defaults(func=cmd_list)
    pb = sub.add_parser("build", help="build FMUs (default out: fmus/build)")
    pb.add_argument("--robot", default="all", metavar="NAME|all", help="preset whose FMUs to build (default: all)")
    pb.add_argument("--out", default=None, metavar="DIR", help="output folder (default: fmus/build)")
    pb.add_argument("--jobs", type=int, default=None, metavar="N", help="parallel builds (default: CPUs, max 4)")
    pb.set_defaults(func=cmd_build)
    from . import commands, reproduce

    commands.register(sub)  # run, sweep, export-ssp
    from . import bench; bench.register(sub)  # bench (issue 8)
    reproduce.register(sub)
    from . import update_study; update_study.register(sub)  # study (issue 6: the update-rate study alone)
    commands._one_line_errors(p)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, DescriptionError, ScenarioError, ConfigError, OSError) as exc:
        if args.debug:
            raise
        from .commands import one_line

        print(f"flexarm: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        # a stopped run says where it stopped and where its files are; a bare Ctrl-C has nothing to say
        saved = getattr(exc, "out_dir", None) is not None
        print(f"flexarm: {exc}" if saved else "flexarm: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    # Run the imported module, not this __main__ copy: harness.commands raises harness.cli.UsageError.
    from harness.cli import main as _main

    sys.exit(_main())
