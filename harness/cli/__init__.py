"""harness.cli: the ``flexarm`` command (the console script ``flexarm = harness.cli:main``; also
``python -m harness.cli``). ``main`` builds the parser, ``commands`` holds one handler of a few lines and one
``register_*`` per verb, ``errors`` the one-line error rules (UsageError, exit code 2).

May import: every other room of harness/ (it is the top floor: each verb calls one function of
harness/runs, harness/studies or fmus), and from fmus the catalog and the builder. Not plant/ or
controllers/ (only harness/reference does; the import-linter contracts in pyproject.toml check it).
"""
from .main import build_parser, main

__all__ = ["main", "build_parser"]
