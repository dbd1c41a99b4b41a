"""Session fixtures: every catalog FMU built once (through ``flexarm build``) and extracted once."""
from __future__ import annotations

import importlib
import pkgutil
import time
from pathlib import Path

import pytest


def _import_all(package: str) -> None:
    pkg = importlib.import_module(package)
    for info in pkgutil.iter_modules(pkg.__path__):
        if info.name != "fast":  # optional backend, imported on demand
            importlib.import_module(f"{package}.{info.name}")


# The FMUs bundle plant/ and controllers/, but a process imports each package once (docs/pythonfmu-quirks.md Q9):
# import the repository's copies first, so that no package is served from an FMU extraction that
# fmpy.simulate_fmu deletes after its run (a lazy import from such a package would then fail).
for _package in ("plant", "controllers"):
    _import_all(_package)
importlib.import_module("fmus.runtime")


@pytest.fixture(scope="session")
def catalog_build(tmp_path_factory):
    """Build all catalog FMUs with the CLI (before any of them is loaded: module names already loaded in
    a process are refused by the builder, pythonfmu issue #228). Returns (paths by file name, seconds)."""
    pytest.importorskip("fmpy")
    from harness.cli import main

    out = tmp_path_factory.mktemp("catalog")
    t0 = time.perf_counter()
    assert main(["build", "--robot", "all", "--out", str(out)]) == 0
    seconds = time.perf_counter() - t0
    return {p.name: p for p in sorted(out.glob("*.fmu"))}, seconds


@pytest.fixture(scope="session")
def catalog_fmus(catalog_build) -> dict[str, Path]:
    return catalog_build[0]


@pytest.fixture(scope="session")
def catalog_dirs(catalog_fmus, tmp_path_factory) -> dict[str, Path]:
    from fmpy import extract

    root = tmp_path_factory.mktemp("catalog_unzipped")
    return {name: Path(extract(str(p), unzipdir=str(root / p.stem))) for name, p in catalog_fmus.items()}
