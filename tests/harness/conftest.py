"""Test FMUs for the harness, built once per test session (fmus.builder, unique module names)."""
from __future__ import annotations

from pathlib import Path

import pytest

SOURCES = Path(__file__).parent / "fmu_sources"
SLAVES = ("first_order", "gain", "faulty", "hold_controller", "counter")


@pytest.fixture(scope="session")
def fmus(tmp_path_factory) -> dict[str, Path]:
    """{"first_order": Path(.../FirstOrder.fmu), ...}."""
    from fmus.builder import build_fmu

    out = tmp_path_factory.mktemp("harness_fmus")
    return {name: build_fmu(SOURCES / f"{name}.py", out, module_name=f"flexarm_harness_test_{name}")
            for name in SLAVES}
