"""harness.cli: the ``flexarm`` command (the console script ``flexarm = harness.cli:main``; also
``python -m harness.cli``). ``flexarm`` builds the parser and runs a verb, ``commands`` holds one handler of
a few lines and one ``register_*`` per verb, ``errors`` the one-line error rules (UsageError, exit code 2).

May import: every other room of harness/ (it is the top floor: each verb calls one function of
harness/runs, harness/studies or fmus), and from fmus the catalog and the builder. Not plant/ or
controllers/ (only harness/reference does; the import-linter contracts in pyproject.toml check it).

This file imports nothing at import time, on purpose: a spawned worker process (sweeps, studies) imports the
parent's main module, the console script, before its initializer can drop the FMU resources/ folders that
pythonfmu put on the parent's sys.path (harness/runs/workers.py); an ``import fmus`` then would find an FMU's
bundled copy of the package.
"""

__all__ = ["main"]


def main(argv: list[str] | None = None) -> int:
    """The ``flexarm`` command (harness/cli/flexarm.py)."""
    from .flexarm import main as run

    return run(argv)
