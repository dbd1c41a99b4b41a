"""What a flexarm FMU carries and how it finds it (docs/pythonfmu-quirks.md Q9): the build manifest in
resources/ (:data:`CONFIG_FILE`, :func:`package_manifest`), and the checks that the slave module and the
bundled packages (plant/, controllers/, fmus/) resolve to this FMU's copies in a process that may hold others.
Standard library only: the FMI 3.0 Model
Exchange FMUs carry this module too (fmus/fmi3, docs/pythonfmu3-quirks.md M13)."""
from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .slave import FlexarmSlave

__all__ = ["CONFIG_FILE", "read_config", "package_manifest", "use_bundled_packages", "check_requirements", "check_origins"]

CONFIG_FILE = "flexarm_fmu.json"
"""Build manifest the builder writes into resources/: model and module name, start values, bundle hashes."""


def read_config(resources: str | None) -> dict:
    if resources is None:
        return {}
    path = Path(resources) / CONFIG_FILE
    if not path.is_file():
        return {}
    return json.loads(path.read_text(encoding="utf-8"))


def package_manifest(root: Path) -> dict[str, str]:
    """sha256 of every file below a package folder, keyed by its relative POSIX path."""
    root = Path(root)
    out = {}
    for f in sorted(root.rglob("*")):
        if f.is_file() and "__pycache__" not in f.parts and f.suffix != ".pyc":
            out[f.relative_to(root).as_posix()] = hashlib.sha256(f.read_bytes()).hexdigest()
    return out


SOURCES_ATTRIBUTE = "__flexarm_sources__"
"""Where a loaded top-level module keeps the sha256 of its files as first seen in this process, per folder it
was loaded from. On the module object, not in this module: FMUs carry their own copies of this module (the
co-simulation ones as ``fmus.fmi.bundle``, the Model Exchange ones as ``fmus_me.fmi.bundle``), and what one
FMU loaded must be known to every other (its extraction may be gone by then: fmpy.simulate_fmu deletes it)."""


def seen_sources(module, folder: str) -> dict[str, str | None]:
    """The file digests recorded for ``module`` as loaded from ``folder`` (created empty)."""
    return module.__dict__.setdefault(SOURCES_ATTRIBUTE, {}).setdefault(folder, {})


def extend_package_path(module, folder: str) -> None:
    """Append ``folder`` to a package's ``__path__`` (last: the copy already imported keeps precedence)."""
    path = getattr(module, "__path__", None)
    if path is None or not os.path.isdir(folder):
        return
    real = os.path.realpath(folder)
    if all(os.path.realpath(p) != real for p in list(path)):
        try:
            path.append(folder)
        except AttributeError:  # pragma: no cover - a namespace package's _NamespacePath
            pass


def use_bundled_packages(slave_file: str) -> None:
    """Make the packages bundled beside a slave script (the FMU's resources/) findable for submodules
    of packages of the same name that this process imported from elsewhere (Q9).

    Call it at the top of a slave script, before importing plant/ or controllers/: the process may hold
    ``controllers`` from another FMU's extraction that fmpy.simulate_fmu has deleted since, and a module
    that FMU never imported (``controllers.ced_controller``) would then not be found. Idempotent.
    """
    folder = os.path.dirname(os.path.realpath(slave_file))
    try:
        names = os.listdir(folder)
    except OSError:
        return
    check_requirements(folder)
    for name in names:
        module = sys.modules.get(name)
        if module is not None and os.path.isfile(os.path.join(folder, name, "__init__.py")):
            extend_package_path(module, os.path.join(folder, name))


def check_requirements(folder: str | os.PathLike) -> None:
    """Import each package of the FMU's ``requirements.txt`` (in ``folder``, its resources/); on a missing
    one print one line naming it to the process's stderr and raise ImportError. Why stderr: pythonfmu 0.7.0's
    binary passes a failed instantiation's exception to the FMI logger only with loggingOn (debug logging),
    and prints nothing itself, so an importer would otherwise say only "Failed to instantiate model"."""
    req = os.path.join(folder, "requirements.txt")
    try:
        with open(req, encoding="utf-8") as f:
            lines = [ln.strip() for ln in f if ln.strip() and not ln.startswith("#")]
    except OSError:
        return
    import importlib
    import re

    for line in lines:
        name = re.split(r"[<>=!~ ;\[]", line, maxsplit=1)[0]
        try:
            importlib.import_module(name)
        except ImportError as exc:
            text = (f"{_who(folder)} cannot start: the host's Python ({sys.executable}, {sys.version.split()[0]}) "
                    f"cannot import {name!r}, which the FMU needs ({line}, resources/requirements.txt): {exc}")
            print(text, file=sys.stderr, flush=True)
            raise ImportError(text) from None


def is_inside(path: str | os.PathLike, folder: str | os.PathLike) -> bool:
    try:
        Path(os.path.realpath(path)).relative_to(os.path.realpath(folder))
        return True
    except ValueError:
        return False



def _who(folder: str | os.PathLike) -> str:
    """An FMU's resources folder named by its model (``FMU TwoLinkRigidPlant (FOLDER)``), else the folder."""
    folder = Path(folder)
    root = folder.parent if folder.name == "resources" else folder.parent.parent
    try:
        import xml.etree.ElementTree as ET

        model = ET.parse(root / "modelDescription.xml").getroot().get("modelName")
        return f"FMU {model} ({folder})"
    except Exception:  # not an FMU's folder (the host's own package), or an extraction removed since
        return str(folder) if folder.exists() else f"{folder}, removed since"


def check_origins(self: "FlexarmSlave") -> None:
    """Q9: the slave module and every bundled package resolve by name, once per process.

    Fails (instantiation error) when the slave module in ``sys.modules`` was loaded from
    elsewhere with other source (a module name collision), and when a bundled package was
    loaded from elsewhere and differs from the bundled copy (FMUs of two builds in one process:
    this one would run the other build's code; the message names both). Identical copies are
    fine: the same FMU extracted twice (fmpy.simulate_fmu extracts afresh each call) shares one module.

    A bundled package already imported from elsewhere also gets this FMU's copy appended to its
    ``__path__``: its submodules not imported yet are then found even when the folder it was
    first imported from is gone (fmpy.simulate_fmu deletes its extraction after the run, and a
    later FMU may need a module of the package that the first one never imported).

    ``self`` needs ``resources`` and ``_config`` (an FMI 3.0 model passes itself too).
    """
    module = type(self).__module__
    checks = [(module, {f"{module}.py": self._config.get("module_sha256")}, True)]
    checks += [(pkg, files, False) for pkg, files in self._config.get("packages", {}).items()]
    for name, files, is_slave in checks:
        origin = getattr(sys.modules.get(name), "__file__", None)
        if origin is None or not self.resources:
            continue
        folder = os.path.realpath(Path(origin).parent)
        if not is_slave:
            extend_package_path(sys.modules[name], os.path.join(self.resources, name))
        seen = seen_sources(sys.modules[name], folder)
        if is_inside(origin, self.resources):
            for rel, digest in files.items():  # what was loaded is what was bundled
                seen.setdefault(rel, digest)
            continue
        for rel in files:  # per file: FMUs may bundle different files of one package
            if rel not in seen:
                f = Path(folder) / rel
                seen[rel] = hashlib.sha256(f.read_bytes()).hexdigest() if f.is_file() else None
        differing = [rel for rel, digest in files.items() if seen.get(rel) != digest]
        if not differing:
            continue
        if is_slave:
            raise ImportError(
                f"module name collision (pythonfmu issue #228): module '{name}' is already loaded "
                f"from {origin} with other source, so this FMU's own copy in {self.resources} would "
                "be ignored; rebuild one of the FMUs with a unique module name")
        # A process runs one copy of a package: this FMU would silently run another build's code.
        raise ImportError(
            f"FMUs of two different builds in one process: {_who(self.resources)} bundles package '{name}', "
            f"but the copy already loaded in this process (from {_who(folder)}) differs in "
            f"{', '.join(differing[:5])}{' ...' if len(differing) > 5 else ''}; this FMU would run that "
            "copy's code (pythonfmu issue #228): rebuild the FMUs from one source tree (flexarm build), or run "
            "them in separate processes")
