"""The ``flexarm`` command line (design §3.6): small verbs that each do one thing and print plainly.

Bad input ends with one clear message on stderr and exit code 2, an output that cannot be written with one
naming the file and exit code 3; ``--debug`` shows the traceback. A terminating signal n (Ctrl-C, SIGTERM,
SIGHUP, SIGQUIT) ends with one line and exit code 128 + n: ``flexarm: interrupted [by SIG...] at t = ... s;
results in DIR`` when a run was stopped and its files written (harness/runs/run.py ``RunInterrupted``),
else ``flexarm: interrupted``.
"""
from __future__ import annotations

import argparse
import signal
import sys

from harness.engine.signals import exit_code, raise_on_signals, signal_name

from .commands import REGISTER
from .errors import EXIT_BAD_INPUT, EXIT_OUTPUT, OUTPUT_ERRORS, USER_ERRORS, one_line, one_line_errors, say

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
    with raise_on_signals():  # SIGTERM, SIGHUP, SIGQUIT outside a run: as Ctrl-C (a run handles them itself)
        try:
            return args.func(args)
        except OUTPUT_ERRORS as exc:
            if args.debug:
                raise
            say(f"flexarm: error: {one_line(exc)}", sys.stderr)
            return EXIT_OUTPUT
        except USER_ERRORS as exc:
            if args.debug:
                raise
            say(f"flexarm: error: {one_line(exc)}", sys.stderr)
            return EXIT_BAD_INPUT
        except KeyboardInterrupt as exc:
            # a stopped run says where it stopped and where its files are; a bare Ctrl-C has nothing to say
            signum = getattr(exc, "signum", None)
            saved = getattr(exc, "out_dir", None) is not None
            by = "" if signum in (None, signal.SIGINT) else f" ({signal_name(signum)})"
            say(f"flexarm: {exc}" if saved else f"flexarm: interrupted{by}", sys.stderr)
            return exit_code(signum)
