"""What both FMU builders share (fmus/builder.py for FMI 2.0 co-simulation, fmus/builder_me.py for FMI 3.0
Model Exchange): the checks of a slave script, its resources and its module name, the build error, the
manifest reader."""
from __future__ import annotations

import hashlib
import importlib.util
import json
import keyword
import os
import shutil
import sys
import zipfile
from pathlib import Path
from typing import Iterable

from .fmi.bundle import CONFIG_FILE

__all__ = ["FMUS_DIR", "IGNORE", "RESERVED", "BuildError", "sha256_file", "checked_script", "checked_resources",
           "check_module_name", "read_manifest", "REQUIREMENTS", "PYTHON_NEEDED", "host_needs", "declare_host_needs"]

REQUIREMENTS = "numpy>=1.24\nscipy>=1.10\n"
"""What the host's Python must provide, written into every FMU as resources/requirements.txt (issue 19): the
bundled plant/ and controllers/ import numpy and scipy; the wrappers' own Python sources are in the FMU."""

PYTHON_NEEDED = "3.11"
"""The lowest Python the bundled sources run on (plant/description.py imports tomllib, new in 3.11);
pyproject.toml's requires-python says the same (tests/test_contracts.py checks both)."""

# What the Linux x86-64 binaries of the two wrappers need from the system (measured with objdump -T on the
# binaries pythonfmu 0.7.0 and pythonfmu3 0.3.4 ship; tests/fmus/test_host_needs.py measures them again)
BINARY_NEEDS = {
    "2.0": ("glibc >= 2.32", "libstdc++ with GLIBCXX_3.4.30 (GCC 12)"),
    "3.0": ("glibc >= 2.14", "libstdc++ with GLIBCXX_3.4.22 (GCC 6.1)"),
}

FMUS_DIR = Path(__file__).resolve().parent

RESERVED = {"pythonfmu", "pythonfmu3", "fmus", "fmus_me", "slavemodule.txt", "requirements.txt", CONFIG_FILE}
"""Names a module or resource of an FMU may not take (what the builders put into resources/ themselves)."""
IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.pyo", "*.fmu", ".pytest_cache", "*.egg-info", "build")


class BuildError(RuntimeError):
    """An FMU could not be built, or the built FMU lacks something it must contain."""


def sha256_file(path: Path) -> str:
    """The file's sha256, read in 1 MiB chunks (an FMU may be large). harness/engine/fmu.py keeps its own
    copy: the engine imports nothing of fmus (import-linter contract engine-interop-fmi-only)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def inside_extracted_fmu(origin: str | None) -> bool:
    """True for a module found in the resources/ of an extracted flexarm FMU (it carries our manifest):
    pythonfmu puts that folder on sys.path when an FMU is loaded, so an FMU built and run earlier in this
    process makes its module name importable; that is not a foreign module."""
    if not origin:
        return False
    res = Path(origin).resolve().parent
    return res.name == "resources" and (res / "flexarm_fmu.json").is_file()


def check_module_name(name: str, bundled: Iterable[str]) -> None:
    if not name.isidentifier() or keyword.iskeyword(name):
        raise ValueError(f"module name {name!r} is not a valid Python identifier")
    if name in RESERVED or name in set(bundled) or name in sys.stdlib_module_names:
        raise ValueError(f"module name {name!r} collides with a bundled package or the standard library")
    importlib.invalidate_caches()  # a deleted FMU extraction must not look importable from a stale cache
    try:
        spec = importlib.util.find_spec(name)
    except (ImportError, ValueError):
        spec = None
    if spec is not None and spec.origin and Path(spec.origin).exists() and not inside_extracted_fmu(spec.origin):
        raise ValueError(f"module name {name!r} is importable here ({spec.origin}); an FMU with that module "
                         "name would load that module instead of its own (pythonfmu issue #228)")


def checked_script(slave_script) -> Path:
    script = Path(slave_script).resolve()
    if not script.is_file() or script.suffix != ".py":
        raise ValueError(f"slave script {script} is not a .py file")
    return script


def checked_resources(resources) -> list[Path]:
    """The resource folders or files, each existing, none reserved or given twice."""
    sources = [Path(r).resolve() for r in resources]
    bundled = [p.name for p in sources]
    for p, name in zip(sources, bundled):
        if not p.exists():
            raise ValueError(f"resource {p} does not exist")
        if name in RESERVED or bundled.count(name) > 1:
            raise ValueError(f"resource name {name!r} is reserved or given twice")
    return sources


def read_manifest(fmu: str | os.PathLike) -> dict:
    """The build manifest (resources/flexarm_fmu.json) of an FMU built by build_fmu."""
    with zipfile.ZipFile(fmu) as z:
        return json.loads(z.read(f"resources/{CONFIG_FILE}").decode("utf-8"))


def host_needs(fmi_version: str) -> str:
    """The sentence an FMU's description ends with: what an importing host must provide (docs/interop.md)."""
    glibc, cxx = BINARY_NEEDS[fmi_version]
    pkgs = " and ".join(REQUIREMENTS.split())
    return (f"Host needs: Python >= {PYTHON_NEEDED} with {pkgs} importable (resources/requirements.txt); libpython "
            f"loaded in the host process (a non-Python host must preload libpython3.x.so of a Python built with "
            f"--enable-shared); the Linux x86-64 binary needs {glibc} and {cxx}.")


def declare_host_needs(fmu: Path, fmi_version: str) -> None:
    """Append :func:`host_needs` to the description of ``fmu``'s modelDescription.xml, in place (the other
    members are copied unchanged). The description is where every importer shows what a model is."""
    import re
    from xml.sax.saxutils import quoteattr

    with zipfile.ZipFile(fmu) as z:
        members = [(i, z.read(i.filename)) for i in z.infolist()]
    out = []
    for info, data in members:
        if info.filename == "modelDescription.xml":
            text = data.decode("utf-8")
            root = re.search(r"<fmiModelDescription\b[^>]*>", text)
            if root is None:
                raise BuildError(f"{fmu.name}: modelDescription.xml has no fmiModelDescription element")
            tag = root.group(0)
            desc = re.search(r'\sdescription="([^"]*)"', tag)
            needs = host_needs(fmi_version)
            if desc is None:
                new_tag = tag[:-1].rstrip("/") + f" description={quoteattr(needs)}" + tag[-1:]
            else:
                import html

                value = html.unescape(desc.group(1))
                new_tag = tag.replace(desc.group(0), f" description={quoteattr(f'{value}. {needs}' if value else needs)}")
            data = (text[:root.start()] + new_tag + text[root.end():]).encode("utf-8")
        out.append((info, data))
    part = fmu.with_name(fmu.name + ".part")
    with zipfile.ZipFile(part, "w") as z:
        for info, data in out:
            z.writestr(info, data)
    os.replace(part, fmu)
