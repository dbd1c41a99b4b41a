"""Build the catalog FMUs (``flexarm build``): ``build(robot="all", out=DEFAULT_OUT, interface="all") -> list[Path]``.

Each FMU bundles plant/, controllers/ and the part of fmus/ it runs (a co-simulation FMU: fmus/fmi and
fmus/{runtime,catalog,glue,kinds}.py as ``fmus``; a Model Exchange FMU: fmus/builder_me.py ME_RUNTIME_FILES as
``fmus_me``), so it runs in any Python with numpy and scipy (the wrappers put resources/ first on sys.path).
Builds run in child processes (fmus.builder), ``jobs`` at a time.
"""
from __future__ import annotations

import hashlib
import json
import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable

from .builder import FMUS_DIR, RUNTIME_FILES, build_fmu, read_manifest
from .builder_me import ME_PACKAGE, me_runtime_sources
from .catalog import RUNTIME_FMUS_FILES, Entry, entries
from .fmi.bundle import package_manifest

__all__ = ["build", "build_entry", "DEFAULT_OUT", "bundled_packages", "stale_reason"]

DEFAULT_OUT = Path(__file__).resolve().parent / "build"
"""Default output folder (fmus/build/, not committed)."""


def bundled_packages() -> list[Path]:
    """The packages every catalog FMU carries in resources/."""
    import controllers
    import plant

    return [Path(plant.__file__).resolve().parent, Path(controllers.__file__).resolve().parent]


def build_entry(e: Entry, out: str | os.PathLike = DEFAULT_OUT) -> Path:
    """Build one catalog FMU into ``out``; returns its path (``<Robot><Kind>.fmu``, ``<Robot><Kind>ME.fmu``)."""
    return build_fmu(e.script, out, e.module_name, bundled_packages(), model_name=e.model_name,
                     settings=e.settings, fmus_files=RUNTIME_FMUS_FILES if e.interface == "cs" else (),
                     fmi_version=e.fmi_version)


def build(robot: str = "all", out: str | os.PathLike = DEFAULT_OUT, jobs: int | None = None,
          progress: Callable[[Entry, Path, float], None] | None = None, interface: str = "all") -> list[Path]:
    """Build every catalog FMU of ``robot`` (a preset name or ``"all"``) and ``interface`` (``"cs"``, ``"me"``
    or ``"all"``) into ``out``; returns the paths in catalog order. ``jobs``: parallel builds (default: the
    CPU count, at most 4). ``progress(entry, path, seconds)`` is called as each one finishes. Raises KeyError
    for an unknown robot or interface."""
    todo = entries(robot, interface)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = jobs or min(4, os.cpu_count() or 1)

    def one(e: Entry) -> Path:
        t0 = time.perf_counter()
        path = build_entry(e, out)
        if progress is not None:
            progress(e, path, time.perf_counter() - t0)
        return path

    with ThreadPoolExecutor(max_workers=jobs) as pool:
        return list(pool.map(one, todo))


def _live_sources(interface: str = "cs") -> dict[str, dict[str, str]]:
    """The sha256 of every source a catalog FMU of ``interface`` bundles, as the build manifest records them."""
    out = {p.name: package_manifest(p) for p in bundled_packages()}
    if interface == "me":
        out[ME_PACKAGE] = me_runtime_sources()
        return out
    out["fmus"] = {f: hashlib.sha256((FMUS_DIR / f).read_bytes()).hexdigest()
                   for f in list(RUNTIME_FILES) + [f for f in RUNTIME_FMUS_FILES if f not in RUNTIME_FILES]}
    return out


def stale_reason(path: str | os.PathLike, e: Entry) -> str | None:
    """Why the FMU at ``path`` does not match the current sources of catalog entry ``e`` (None: up to date):
    its manifest cannot be read, or its slave script, its build settings or a bundled package changed."""
    try:
        manifest = read_manifest(path)
    except Exception as exc:  # unreadable or not ours: rebuild
        return f"cannot read its manifest ({exc})"
    if manifest.get("module_sha256") != hashlib.sha256(e.script.read_bytes()).hexdigest():
        return f"slave script {e.script.name} changed"
    if manifest.get("settings") != json.loads(json.dumps(e.settings)):
        return "build settings changed"
    packages = manifest.get("packages", {})
    for name, files in _live_sources(e.interface).items():
        if packages.get(name) != dict(files):
            return f"package {name}/ changed"
    return None
