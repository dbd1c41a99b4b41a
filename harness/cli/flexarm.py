"""The ``flexarm`` command line (design §3.6): small verbs that each do one thing and print plainly.

Bad input ends with one clear message on stderr and exit code 2; ``--debug`` shows the traceback.
Ctrl-C ends with one line and exit code 130: ``flexarm: interrupted at t = ... s; results in DIR`` when a
run was stopped and its files written (harness/runs/run.py ``RunInterrupted``), else ``flexarm: interrupted``.
"""
from __future__ import annotations

import argparse
import sys

from .commands import REGISTER
from .errors import USER_ERRORS, one_line, one_line_errors

__all__ = ["build_parser", "main"]


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexarm", description="Co-simulation of compliant robot arms via FMI 2.0")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True)
    for register in REGISTER:
        register(sub)
    return one_line_errors(p)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except USER_ERRORS as exc:
        if args.debug:
            raise
        print(f"flexarm: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        # a stopped run says where it stopped and where its files are; a bare Ctrl-C has nothing to say
        saved = getattr(exc, "out_dir", None) is not None
        print(f"flexarm: {exc}" if saved else "flexarm: interrupted", file=sys.stderr)
        return 130
