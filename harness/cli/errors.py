"""What the ``flexarm`` command does with errors: one line on stderr and a distinct exit code.

Exit codes: 0 ok; 1 a run ended diverged or error; 2 bad input (a bad scenario or override, an
ill-configured system, a bad robot description, an input file that cannot be read, bad arguments: nothing
was run); 3 an output could not be written (:class:`~harness.engine.files.OutputError`: full disk, file
size limit, no permission, an output folder another run owns; the message names the file); 128 + n a
signal n stopped the command (130 Ctrl-C, 143 SIGTERM, 129 SIGHUP, 131 SIGQUIT).

:class:`UsageError` is the CLI's own; the errors a user can cause elsewhere are turned into it by
:func:`guard`, and argparse's own errors are made one line by :func:`one_line_errors`.
"""
from __future__ import annotations

import argparse
import os
import sys
import types
from pathlib import Path

from fmus.catalog import DescriptionError
from harness.engine.errors import ConfigError
from harness.engine.files import OutputError
from harness.runs.scenario_format import ScenarioError

__all__ = ["UsageError", "USER_ERRORS", "OUTPUT_ERRORS", "EXIT_BAD_INPUT", "EXIT_OUTPUT", "one_line", "guard",
           "writable_dir", "one_line_errors", "say"]

EXIT_BAD_INPUT = 2
EXIT_OUTPUT = 3


class UsageError(Exception):
    """A user error: printed as one line, exit code 2."""


USER_ERRORS = (UsageError, DescriptionError, ScenarioError, ConfigError, OSError)
"""Errors a user can cause: one line ``flexarm: error: ...`` and exit code 2 (``--debug``: the traceback)."""
OUTPUT_ERRORS = (OutputError,)
"""Outputs that cannot be written: one line naming the file, exit code 3 (checked before USER_ERRORS)."""


def one_line(exc: BaseException) -> str:
    """An exception's text on one line (a ConfigError listing several problems: joined with '; ')."""
    problems = getattr(exc, "problems", None)
    if problems and len(problems) > 1:
        text = f"{getattr(exc, 'title', 'error')}: " + "; ".join(problems)
    else:
        text = str(exc)
    return " ".join(text.split())


def guard(fn):
    """Turn the errors a user can cause into the CLI's UsageError (one line, exit 2)."""
    def wrapped(args: argparse.Namespace) -> int:
        try:
            return fn(args)
        except (UsageError,) + OUTPUT_ERRORS:
            raise
        except USER_ERRORS as exc:
            if getattr(args, "debug", False):
                raise
            raise UsageError(one_line(exc)) from exc
    wrapped.__name__ = fn.__name__
    wrapped.__doc__ = fn.__doc__
    return wrapped


def writable_dir(path: Path) -> Path:
    """``path`` created if needed; OutputError (exit 3) when it cannot be created or written."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(path, f"cannot create the output folder: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK):
        raise OutputError(path, "the output folder is not writable")
    return path


def say(text: str, stream=None) -> None:
    """Print a line, ignoring a terminal that went away (SIGHUP, a closed pipe): the exit code still tells."""
    stream = stream if stream is not None else sys.stdout
    try:
        print(text, file=stream, flush=True)
    except (OSError, ValueError):
        pass


def one_line_errors(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """argparse errors of this parser as one line and exit 2 (instead of usage + error)."""
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
    parser.error = types.MethodType(error, parser)
    return parser
