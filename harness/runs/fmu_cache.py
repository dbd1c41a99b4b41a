"""The FMU cache of the scenario runs: the catalog FMUs a scenario needs, built into a folder (default
``fmus/build``) when missing or stale, and checked once per process. Stale (fmus.build_all
``stale_reason``): a file the FMU must hold is missing (a binary), the file is not what the folder's cache
manifest recorded when it was built (content hash, GUID), or the slave script, the build settings or a
bundled source changed since. A reused FMU is thus the one that was built, byte for byte."""
from __future__ import annotations

import os
import sys
from pathlib import Path
from typing import Iterable

from fmus.build_all import DEFAULT_OUT as DEFAULT_BUILD_DIR
from fmus.build_all import build_entry, stale_reason
from fmus.builder import BuildError
from fmus.catalog import entry
from harness.engine.files import OutputError

from .scenario_format import ScenarioError

__all__ = ["ensure_fmus", "DEFAULT_BUILD_DIR"]


def ensure_fmus(robot: str, kinds: Iterable[str], build_dir: str | os.PathLike | None = None, *,
                log=None, interface: str = "cs") -> dict[str, Path]:
    """Paths of the catalog FMUs ``kinds`` of ``robot`` in ``build_dir`` (of ``interface``: the co-simulation
    FMUs, or their Model Exchange twins), building those missing or stale.

    Each file is checked once per process. Building needs the FMU's module name not yet loaded in this
    process (pythonfmu issue #228): a stale FMU whose module another FMU file loaded here cannot be rebuilt
    here; that is reported as a ScenarioError."""
    build_dir = Path(build_dir) if build_dir is not None else DEFAULT_BUILD_DIR
    out: dict[str, Path] = {}
    for kind in dict.fromkeys(kinds):
        e = entry(robot, kind, interface)
        path = build_dir / e.file_name
        key = str(path.resolve())
        if key in _CHECKED and path.is_file():  # checked (or built) earlier in this process: keep using it
            out[kind] = path
            continue
        why = "missing"
        if path.is_file():
            why = stale_reason(path, e)
        if why is not None:
            if e.module_name in sys.modules:
                raise ScenarioError(f"FMU {path} cannot be used ({why}), and its module {e.module_name} is already "
                                    "loaded in this process, so it cannot be rebuilt here: run flexarm build")
            if log is not None:
                log(f"building {e.file_name} ({why}) into {build_dir}")
            try:
                build_dir.mkdir(parents=True, exist_ok=True)
                path = build_entry(e, build_dir)
            except OSError as exc:  # the cache folder cannot be written: an output error (exit 3)
                raise OutputError(build_dir / e.file_name, exc) from None
            except (BuildError, ValueError) as exc:
                raise ScenarioError(f"cannot build {e.file_name} into {build_dir}: {str(exc).splitlines()[0]}") from None
        _CHECKED.add(key)
        out[kind] = path
    return out


_CHECKED: set[str] = set()
"""FMU files found up to date (or built) in this process: not checked again (a process keeps the FMU modules
it loaded, so sources edited meanwhile could not take effect in it anyway)."""


