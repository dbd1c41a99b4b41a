"""What the ``flexarm`` command does with errors: a user error is one line on stderr and exit code 2.

:class:`UsageError` is the CLI's own; the errors a user can cause elsewhere (a bad scenario or override,
an ill-configured system, a bad robot description, a file that cannot be read or written) are turned into
it by :func:`guard`, and argparse's own errors are made one line by :func:`one_line_errors`.
"""
from __future__ import annotations

import argparse
import os
import types
from pathlib import Path

from fmus.catalog import DescriptionError
from harness.engine.errors import ConfigError
from harness.runs.scenario_format import ScenarioError

__all__ = ["UsageError", "USER_ERRORS", "one_line", "guard", "writable_dir", "one_line_errors"]


class UsageError(Exception):
    """A user error: printed as one line, exit code 2."""


USER_ERRORS = (UsageError, DescriptionError, ScenarioError, ConfigError, OSError)
"""Errors a user can cause: one line ``flexarm: error: ...`` and exit code 2 (``--debug``: the traceback)."""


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
        except UsageError:
            raise
        except USER_ERRORS as exc:
            if getattr(args, "debug", False):
                raise
            raise UsageError(one_line(exc)) from exc
    wrapped.__name__ = fn.__name__
    wrapped.__doc__ = fn.__doc__
    return wrapped


def writable_dir(path: Path) -> Path:
    """``path`` created if needed; UsageError when it cannot be created or written."""
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create output folder {path}: {exc.strerror or exc}") from None
    if not os.access(path, os.W_OK):
        raise UsageError(f"output folder {path} is not writable")
    return path


def one_line_errors(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """argparse errors of this parser as one line and exit 2 (instead of usage + error)."""
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")
    parser.error = types.MethodType(error, parser)
    return parser
