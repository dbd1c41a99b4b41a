"""The ``flexarm`` command line (design §3.6): small verbs that each do one thing and print plainly.

Bad input ends with one clear message on stderr and exit code 2; ``--debug`` shows the traceback.
"""
from __future__ import annotations

import argparse
import sys

from plant.errors import DescriptionError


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
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexarm", description="Co-simulation of compliant robot arms via FMI 2.0")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True)
    pl = sub.add_parser("list", help="robots, FMU kinds, scenarios")
    pl.add_argument("-v", "--verbose", action="store_true", help="also print each preset's readings")
    pl.set_defaults(func=cmd_list)
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (UsageError, DescriptionError, FileNotFoundError) as exc:
        if args.debug:
            raise
        print(f"flexarm: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
