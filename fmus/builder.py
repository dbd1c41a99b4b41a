"""Pack a flexarm slave script into an FMU with pythonfmu's builder, under a unique module name.

``build_fmu`` stages everything in a temporary folder and runs ``pythonfmu.builder.FmuBuilder`` in a
child Python, because pythonfmu's builder imports the slave in the calling process and leaves its
temporary folder on ``sys.path`` and the slave's modules in ``sys.modules`` (which would then shadow
the copies inside every FMU loaded later in that process; see pythonfmu quirk Q9 in fmus/fmi/).

What an FMU built here contains (checked by ``verify_fmu`` after every build)::

    modelDescription.xml                 units, dependencies, InitialUnknowns (fmus/fmi/ to_xml)
    binaries/linux64/<Model>.so          pythonfmu's generic wrapper (also win64/<Model>.dll)
    resources/slavemodule.txt            the module name the wrapper imports
    resources/<module_name>.py           the slave script, renamed (pythonfmu issue #228)
    resources/flexarm_fmu.json           manifest: model/module name, start values, settings, sha256s
    resources/fmus/__init__.py, fmi/*.py the FMI mechanics (plus any ``fmus_files``, e.g. runtime.py)
    resources/<package>/...              each package given in ``resources`` (plant/, controllers/...)
    resources/pythonfmu/...              pythonfmu's own Python sources (added by pythonfmu)

The wrapper puts ``resources/`` first on ``sys.path`` before importing the slave, so the FMU runs in any
Python that has numpy (and scipy if the packages use it); flexarm need not be installed.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Iterable, Mapping

from .builder_me import build_me_fmu
from .fmi.bundle import CONFIG_FILE, package_manifest
from .staging import (FMUS_DIR, IGNORE as _IGNORE, REQUIREMENTS, BuildError, check_module_name as _check_module_name,
                      declare_host_needs,
                      checked_resources as _checked_resources, checked_script as _checked_script, read_manifest,
                      sha256_file as _sha256)

__all__ = ["build_fmu", "verify_fmu", "read_manifest", "BuildError", "RUNTIME_FILES", "replace_atomically"]

RUNTIME_FILES = ("__init__.py",) + tuple(sorted(f"fmi/{p.name}" for p in (FMUS_DIR / "fmi").glob("*.py")))
"""Files of fmus/ that every FMU carries as its package ``fmus``: the FMI mechanics of fmus/fmi/ (keep
fmus/__init__.py import-free)."""

_BUILD_SNIPPET = """
import json, sys
sys.dont_write_bytecode = True
from pythonfmu.builder import FmuBuilder
script, dest, files = sys.argv[1], sys.argv[2], json.loads(sys.argv[3])
print(FmuBuilder.build_FMU(script, dest=dest, project_files=files))
"""


def build_fmu(slave_script: str | os.PathLike, out_dir: str | os.PathLike, module_name: str | None = None,
              resources: Iterable[str | os.PathLike] = (), *, model_name: str | None = None,
              start_values: Mapping[str, Any] | None = None, settings: Mapping[str, Any] | None = None,
              fmus_files: Iterable[str] = (), timeout: float = 600.0, fmi_version: str = "2.0") -> Path:
    """Build ``<model_name>.fmu`` in ``out_dir`` from a slave script; returns its path.

    fmi_version   "2.0": a co-simulation FMU of a FlexarmSlave script (pythonfmu 0.7.0, this module);
                  "3.0": a Model Exchange FMU of an MeModel script (pythonfmu3, fmus/builder_me.py; it carries
                  its own fixed set of fmus/ files, so ``fmus_files`` must be empty).

    slave_script  a file defining one FlexarmSlave subclass (it may import fmus.fmi and ``resources``)
    module_name   the Python module name inside the FMU; must be unique among FMUs loaded in one process,
                  and is refused if importable here (including modules this process already loaded).
                  Default: script stem + a hash of everything bundled, so different builds never share one.
    resources     package folders (or files) copied into the FMU's resources/, e.g. plant/, controllers/.
    model_name    model name and identifier (FMU file name, binary name); default: the class name.
    start_values  start value overrides by variable name (``"stiffness"`` for all elements, or
                  ``"stiffness[2]"``); unknown names or values failing validation fail the build.
    settings      JSON-serialisable build-time configuration for a generic slave (e.g. the robot preset),
                  written to the manifest; the slave reads it as ``self.settings``.
    fmus_files    further files of fmus/ to carry in the FMU's ``fmus`` package besides RUNTIME_FILES.
    """
    if fmi_version == "3.0":
        if list(fmus_files):
            raise ValueError("fmus_files: an FMI 3.0 FMU carries fmus_me (fmus/builder_me.py ME_RUNTIME_FILES)")
        return build_me_fmu(slave_script, out_dir, module_name, resources, model_name=model_name,
                            start_values=start_values, settings=settings, timeout=timeout)
    if fmi_version != "2.0":
        raise ValueError(f"fmi_version {fmi_version!r}: expected '2.0' (co-simulation) or '3.0' (Model Exchange)")
    script = _checked_script(slave_script)
    sources = _checked_resources(resources)
    if model_name is not None and not model_name.isidentifier():
        raise ValueError(f"model name {model_name!r} must be an identifier (it names the binary)")
    start_values = {str(k): ([float(x) for x in v] if isinstance(v, (list, tuple)) or getattr(v, "ndim", 0)
                             else float(v))
                    for k, v in dict(start_values or {}).items()}
    settings = json.loads(json.dumps(dict(settings or {})))  # fails early if not JSON-serialisable
    runtime = _checked_runtime(fmus_files)
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="flexarm_fmu_") as tmp:
        staging = Path(tmp) / "src"
        packages = _stage(staging, runtime, sources)
        script_sha = _sha256(script)
        if module_name is None:
            digest = hashlib.sha256(json.dumps(
                [script_sha, model_name, start_values, settings, packages], sort_keys=True).encode()).hexdigest()
            module_name = f"{script.stem}_{digest[:12]}"
        _check_module_name(module_name, list(packages) + [p.name for p in sources])
        staged_script = staging / f"{module_name}.py"
        shutil.copy2(script, staged_script)
        config = {"format": 1, "model_name": model_name, "module_name": module_name, "module_sha256": script_sha,
                  "source": script.name, "start_values": start_values, "settings": settings, "packages": packages}
        (staging / CONFIG_FILE).write_text(json.dumps(config, indent=1, sort_keys=True), encoding="utf-8")
        (staging / "requirements.txt").write_text(REQUIREMENTS, encoding="utf-8")  # what the host's Python needs
        built = _run_pythonfmu(staged_script, staging, Path(tmp) / "out", timeout, f"{script.name} (module {module_name})")
        declare_host_needs(built, "2.0")  # in the description every importer shows
        verify_fmu(built)
        dest = out_dir / built.name
        replace_atomically(dest, built)  # a build killed while copying leaves no truncated FMU in out_dir
    return dest


def replace_atomically(dest: Path, source: Path | bytes) -> None:
    """Put ``source`` (a file, or bytes) at ``dest`` complete or not at all: written beside it under a
    temporary name, fsynced, renamed over it. (harness/engine/files.py does the same for the harness'
    outputs; fmus/ imports nothing of harness/.)"""
    dest = Path(dest)
    tmp = dest.with_name(f"{dest.name}.{os.getpid()}.part")
    try:
        if isinstance(source, bytes):
            tmp.write_bytes(source)
        else:
            shutil.copyfile(source, tmp)
        fd = os.open(tmp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)


def _checked_runtime(fmus_files) -> list[str]:
    """RUNTIME_FILES plus the further files of fmus/ asked for, each a file of fmus/."""
    runtime = list(RUNTIME_FILES) + [f for f in fmus_files if f not in RUNTIME_FILES]
    for f in runtime:
        if ".." in Path(f).parts or Path(f).is_absolute() or not (FMUS_DIR / f).is_file():
            raise ValueError(f"fmus_files: {f!r} is not a file of {FMUS_DIR}")
    return runtime


def _stage(staging: Path, runtime: list[str], sources: list[Path]) -> dict[str, dict[str, str]]:
    """Lay out resources/ in ``staging`` (the fmus package, then the resources); returns the package manifests."""
    (staging / "fmus").mkdir(parents=True)
    for f in runtime:
        (staging / "fmus" / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(FMUS_DIR / f, staging / "fmus" / f)
    for p in sources:
        if p.is_dir():
            shutil.copytree(p, staging / p.name, ignore=_IGNORE)
        else:
            shutil.copy2(p, staging / p.name)
    return {d.name: package_manifest(d) for d in sorted(staging.iterdir()) if d.is_dir()}


def _run_pythonfmu(staged_script: Path, staging: Path, build_out: Path, timeout: float, what: str) -> Path:
    """pythonfmu's FmuBuilder in a child Python (it leaves its temporary folder on sys.path and the slave's
    modules in sys.modules of the process it runs in); returns the FMU it wrote."""
    project_files = [str(p) for p in sorted(staging.iterdir()) if p != staged_script]
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1")
    proc = subprocess.run([sys.executable, "-c", _BUILD_SNIPPET, str(staged_script), str(build_out),
                           json.dumps(project_files)], cwd=staging, env=env, capture_output=True, text=True,
                          timeout=timeout)
    if proc.returncode != 0:
        tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
        raise BuildError(f"pythonfmu could not build {what}:\n{tail}")
    return Path(proc.stdout.strip().splitlines()[-1])


def verify_fmu(fmu: str | os.PathLike) -> dict:
    """Check that a built FMU holds what it must (see the module docstring); returns the manifest."""
    import xml.etree.ElementTree as ET

    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        manifest = json.loads(z.read(f"resources/{CONFIG_FILE}").decode("utf-8"))
        module = manifest["module_name"]
        md = ET.fromstring(z.read("modelDescription.xml"))
        identifier = md.find("CoSimulation").get("modelIdentifier")
        slavemodule = z.read("resources/slavemodule.txt").decode("utf-8").strip()
        script = z.read(f"resources/{module}.py")
    required = {"modelDescription.xml", f"binaries/linux64/{identifier}.so", f"resources/{module}.py",
                "resources/pythonfmu/fmi2slave.py"}
    required |= {f"resources/fmus/{f}" for f in RUNTIME_FILES}
    for pkg, files in manifest["packages"].items():
        required |= {f"resources/{pkg}/{rel}" for rel in files}
    missing = sorted(required - names)
    problems = [f"missing {m}" for m in missing]
    if slavemodule != module:
        problems.append(f"slavemodule.txt names {slavemodule!r}, manifest {module!r}")
    if manifest.get("model_name") and manifest["model_name"] != identifier:
        problems.append(f"modelIdentifier {identifier!r} is not the requested model name")
    if hashlib.sha256(script).hexdigest() != manifest["module_sha256"]:
        problems.append("the slave module differs from the script it was built from")
    if problems:
        raise BuildError(f"{fmu.name}: " + "; ".join(problems))
    return manifest
