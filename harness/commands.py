"""The scenario commands of the ``flexarm`` CLI (design §3.6): ``run``, ``sweep``, ``export-ssp``, and the
scenario part of ``list``.

``register(subparsers)`` adds ``run``, ``sweep`` and ``export-ssp`` to the CLI's subparsers (harness/cli.py);
``list_scenarios_lines()`` / ``print_scenarios()`` give the scenario table for ``flexarm list``.
``python -m harness.commands ...`` (:func:`main`) is the whole CLI of harness/cli.py with these commands
added, for use before they are wired there.

::

    flexarm run SCENARIO [--out DIR] [--set k=v]... [--master fmpy|libcosim|ecos] [--quiet] [--build-dir DIR]
    flexarm sweep SCENARIO --param NAME --values a,b,c [--jobs N] [--out DIR] [--set k=v]... [--build-dir DIR]
                  [--executor local|dask --scheduler ADDRESS]
    flexarm export-ssp SCENARIO --out FILE.ssp [--set k=v]... [--build-dir DIR]

Errors a user can cause (unknown scenario, bad --set, unreadable or invalid scenario file, unknown
parameter, a parameter outside the min/max its FMU declares or refused by the FMU before the first step, a
master that is not available, an output that cannot be written, bad arguments) print one line
``flexarm: error: ...`` on stderr and exit with code 2. ``run`` exits 0 when the run's status is ``ok``, 1
when it is ``diverged`` or ``error``, and 130 when it is ``interrupted`` (Ctrl-C: the run stops at its next
communication step; one line ``flexarm: interrupted at t = ... s; results in DIR`` on stderr). The files are
written in every one of these cases.
"""
from __future__ import annotations

import argparse
import os
import sys
import types
from pathlib import Path

__all__ = ["register", "cmd_run", "cmd_sweep", "cmd_export_ssp", "list_scenarios_lines", "print_scenarios",
           "main", "one_line"]


def _usage_error():
    from harness.cli import UsageError

    return UsageError


def one_line(exc: BaseException) -> str:
    """An exception's text on one line (a ConfigError listing several problems: joined with '; ')."""
    problems = getattr(exc, "problems", None)
    if problems and len(problems) > 1:
        text = f"{getattr(exc, 'title', 'error')}: " + "; ".join(problems)
    else:
        text = str(exc)
    return " ".join(text.split())


def _user_errors():
    from plant.errors import DescriptionError

    from .scenarios import ScenarioError
    from .system import ConfigError

    return (ScenarioError, ConfigError, DescriptionError, OSError)


def _guard(fn):
    """Turn the errors a user can cause into the CLI's UsageError (one line, exit 2)."""
    def wrapped(args: argparse.Namespace) -> int:
        UsageError = _usage_error()
        try:
            return fn(args)
        except UsageError:
            raise
        except _user_errors() as exc:
            if getattr(args, "debug", False):
                raise
            raise UsageError(one_line(exc)) from exc
    wrapped.__name__ = fn.__name__
    wrapped.__doc__ = fn.__doc__
    return wrapped


def _writable_dir(path: Path) -> Path:
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _usage_error()(f"cannot create output folder {path}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK):
        raise _usage_error()(f"output folder {path} is not writable")
    return path


def _fmt(values, digits: int = 3) -> str:
    if values is None:
        return "-"
    if isinstance(values, dict):
        return "; ".join(f"{k}: {_fmt(v, digits)}" for k, v in values.items())
    if isinstance(values, (list, tuple)):
        return "[" + ", ".join("-" if v is None else f"{v:.{digits}g}" for v in values) + "]"
    return f"{values:.{digits}g}" if isinstance(values, float) else str(values)


# ------------------------------------------------------------------------------------------------ run
@_guard
def cmd_run(args: argparse.Namespace) -> int:
    """Run a scenario; print its status and the main metrics; exit 0 if ok, 1 if diverged or error, 130 if
    interrupted (Ctrl-C; the files are written with every row recorded)."""
    from .run import run_scenario
    from .scenarios import load_scenario

    sc = load_scenario(args.scenario, args.set or [])  # errors before any folder is made
    out = _writable_dir(Path(args.out) if args.out else Path("runs") / sc.name)
    log = None if args.quiet else (lambda m: print(m, file=sys.stderr, flush=True))
    summary = run_scenario(sc, out, master=args.master, quiet=args.quiet, build_dir=args.build_dir, log=log)
    status = summary["status"]
    print(f"{sc.name}: {status}" + ("" if status == "ok" else f" ({summary['message']})"))
    print(f"  t_end = {_fmt(summary.get('t_end'), 6)} s, wall {_fmt(summary.get('wall_s'))} s, "
          f"rtf {_fmt(summary.get('rtf'))}")
    print(f"  max tracking error (deg): {_fmt(summary.get('max_tracking_error_deg'))}")
    if summary.get("estimation_stop_time_s") is not None or "final_estimate_error" in summary:
        print(f"  estimation stopped at (s): {_fmt(summary.get('estimation_stop_time_s'))}, trace R there: "
              f"{_fmt(summary.get('trace_R_at_stop'))}")
    print(f"  wrote {out}/: {', '.join(summary.get('files', []))}")
    return 0 if status == "ok" else 1


# ------------------------------------------------------------------------------------------------ sweep
@_guard
def cmd_sweep(args: argparse.Namespace) -> int:
    """Run a scenario once per value of a parameter, in parallel; write sweep.csv and sweep.png."""
    from .scenarios import load_scenario
    from .sweep import split_values, sweep

    sc = load_scenario(args.scenario, args.set or [])
    if args.jobs is not None and args.jobs < 1:
        raise _usage_error()(f"--jobs must be >= 1, got {args.jobs}")
    values = split_values(args.values)
    out = _writable_dir(Path(args.out) if args.out else Path("sweeps") / f"{sc.name}-{args.param}")

    def progress(text, summary):
        if not args.quiet:
            err = summary.get("max_tracking_error_deg")
            print(f"  {args.param}={text}: {summary.get('status')}, max tracking error (deg) {_fmt(err)}",
                  flush=True)

    rows = sweep(sc, args.param, values, args.jobs, out, build_dir=args.build_dir, sets=args.set or [],
                 progress=progress, executor=args.executor, scheduler=args.scheduler)
    bad = sum(1 for r in rows if r.get("status") != "ok")
    print(f"{sc.name}: {len(values)} value(s) of {args.param}, {bad} not ok; wrote {out}/sweep.csv, {out}/sweep.png")
    return 0


# ------------------------------------------------------------------------------------------------ export-ssp
@_guard
def cmd_export_ssp(args: argparse.Namespace) -> int:
    """Write the system a scenario runs as an SSP 1.0 archive."""
    from .run import build_system
    from .scenarios import load_scenario
    from .ssp import export_ssp

    sc = load_scenario(args.scenario, args.set or [])
    parts = sc.resolved_variants()
    part = parts[0]
    prepared = build_system(part, args.build_dir)
    out = Path(args.out)
    if out.is_dir():
        raise _usage_error()(f"--out {out} is a folder; give a file name ending in .ssp")
    _writable_dir(out.parent if str(out.parent) else Path("."))
    export_ssp(prepared.system, out)
    note = ""
    if len(parts) > 1:
        note = (f" (variant {part.variant} of {', '.join(p.variant for p in parts)}; choose one with "
                "--set variants=NAME)")
    print(f"wrote {out}: {len(prepared.system.instances)} FMUs, {len(prepared.system.connections)} connections{note}")
    for n in prepared.notes:
        print(f"  note: {n}")
    return 0


# ------------------------------------------------------------------------------------------------ list
def list_scenarios_lines() -> list[str]:
    """One line per shipped scenario: name, robot/controller/steps, description."""
    from .scenarios import ScenarioError, list_scenarios, load_scenario

    lines = []
    for name in list_scenarios():
        try:
            sc = load_scenario(name)
            lines.append(f"  {name:<28} {sc.summary_line()}")
            lines.append(f"  {'':<28}   {sc.description}")
        except ScenarioError as exc:
            lines.append(f"  {name:<28} INVALID: {exc}")
    return lines


def print_scenarios(file=None) -> None:
    file = file or sys.stdout
    print("scenarios (flexarm run NAME):", file=file)
    for line in list_scenarios_lines():
        print(line, file=file)


# ------------------------------------------------------------------------------------------------ parsers
def _one_line_errors(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """argparse errors of this parser as one line and exit 2 (instead of usage + error)."""
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
    parser.error = types.MethodType(error, parser)
    return parser


def register(subparsers) -> None:
    """Add ``run``, ``sweep`` and ``export-ssp`` to a CLI's subparsers (``parser.add_subparsers()``)."""
    common = dict(formatter_class=argparse.RawDescriptionHelpFormatter)
    pr = subparsers.add_parser("run", help="run a scenario: results.csv, summary.json, plots, system.ssp",
                               description=cmd_run.__doc__, **common)
    pr.add_argument("scenario", metavar="SCENARIO", help="scenario name (flexarm list) or path of a .toml file")
    pr.add_argument("--out", metavar="DIR", default=None, help="output folder (default: runs/SCENARIO)")
    pr.add_argument("--set", metavar="KEY=VALUE", action="append", default=[],
                    help="override a field or parameter (duration=2, controller.Kp=[300,150], update_mode=A); repeatable")
    pr.add_argument("--master", default="fmpy", metavar="fmpy|libcosim|ecos",
                    help="co-simulation master: fmpy (ours), libcosim or ecos (Jacobi only)")
    pr.add_argument("--quiet", action="store_true", help="no progress bar, no build messages")
    pr.add_argument("--build-dir", metavar="DIR", default=None, help="FMU cache (default: fmus/build)")
    pr.set_defaults(func=cmd_run)
    _one_line_errors(pr)

    ps = subparsers.add_parser("sweep", help="run a scenario for several values of one parameter, in parallel",
                               description=cmd_sweep.__doc__, **common)
    ps.add_argument("scenario", metavar="SCENARIO")
    ps.add_argument("--param", required=True, metavar="NAME",
                    help="any --set key (update_interval, controller.Kp, plant.payload_mass, ...)")
    ps.add_argument("--values", required=True, metavar="a,b,c", help="comma-separated values (lists in brackets)")
    ps.add_argument("--jobs", type=int, default=None, metavar="N", help="parallel processes (default: CPUs)")
    ps.add_argument("--executor", default="local", choices=("local", "dask"),
                    help="local processes (default) or an existing Dask distributed cluster (extra: dask)")
    ps.add_argument("--scheduler", metavar="ADDRESS", default=None,
                    help="Dask scheduler address for --executor dask (tcp://host:port)")
    ps.add_argument("--out", metavar="DIR", default=None, help="output folder (default: sweeps/SCENARIO-PARAM)")
    ps.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], help="override for every point")
    ps.add_argument("--quiet", action="store_true", help="no line per finished point")
    ps.add_argument("--build-dir", metavar="DIR", default=None, help="FMU cache (default: fmus/build)")
    ps.set_defaults(func=cmd_sweep)
    _one_line_errors(ps)

    pe = subparsers.add_parser("export-ssp", help="write a scenario's system as SSP 1.0",
                               description=cmd_export_ssp.__doc__, **common)
    pe.add_argument("scenario", metavar="SCENARIO")
    pe.add_argument("--out", required=True, metavar="FILE.ssp", help="the .ssp file to write")
    pe.add_argument("--set", metavar="KEY=VALUE", action="append", default=[], help="override (see run)")
    pe.add_argument("--build-dir", metavar="DIR", default=None, help="FMU cache (default: fmus/build)")
    pe.set_defaults(func=cmd_export_ssp)
    _one_line_errors(pe)


def main(argv: list[str] | None = None) -> int:
    """The flexarm CLI (``python -m harness.commands`` is ``flexarm``)."""
    from harness import cli

    return cli.main(argv)


if __name__ == "__main__":
    sys.exit(main())
