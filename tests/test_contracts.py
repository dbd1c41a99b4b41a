"""The house rules of design §2 as import contracts (pyproject.toml ``[tool.importlinter]``), checked with
import-linter: plant <- controllers <- fmus <- harness; inside harness cli > studies > (runs | reference) >
interop > engine; only harness.reference imports plant/ and controllers/; harness.engine and harness.interop
import nothing of fmus/; fmus.fmi imports no physics; no cycles between sibling modules. And the package never
puts a folder on sys.path to make its own imports work."""
from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("plant", "controllers", "fmus", "harness")


def test_import_contracts_are_kept(capsys):
    pytest.importorskip("importlinter")
    from importlinter.cli import lint_imports

    code = lint_imports(config_filename=str(ROOT / "pyproject.toml"), no_cache=True)
    out = capsys.readouterr().out
    assert code == 0, out
    assert "0 broken" in out and "9 kept" in out, out


def test_no_sys_path_insertions_in_the_package():
    """Nothing of the package adds to sys.path (no ``sys.path.insert``/``append``/``extend``, no ``+=``).
    The two places that remove entries undo pythonfmu's own insertion (docs/pythonfmu-quirks.md Q10)."""
    rx = re.compile(r"sys\.path\s*(\.\s*(insert|append|extend)\s*\(|\+=|=\s*\[\s*[^\]]*\]\s*\+)")
    offenders = [f"{p.relative_to(ROOT)}:{i}" for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")
                 for i, line in enumerate(p.read_text(encoding="utf-8").splitlines(), 1) if rx.search(line)]
    assert not offenders, offenders
