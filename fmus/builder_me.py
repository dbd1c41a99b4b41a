"""Pack a flexarm Model Exchange slave script into an FMI 3.0 FMU with pythonfmu3's builder, under a unique
module name: the ``fmi_version="3.0"`` of ``fmus.builder.build_fmu`` (same scheme as the FMI 2.0 builder:
everything staged in a temporary folder, pythonfmu3's ``FmuBuilder`` run in a child Python, the result
verified, written complete or not at all).

What an ME FMU built here contains (checked by :func:`verify_me_fmu` after every build)::

    modelDescription.xml                   FMI 3.0, ModelExchange only: units, dependencies, initial unknowns
    binaries/x86_64-linux/<Model>.so       pythonfmu3's generic wrapper (also x86_64-windows/<Model>.dll)
    resources/slavemodule.txt              the module name the wrapper imports
    resources/<module_name>.py             the slave script, renamed (docs/pythonfmu3-quirks.md M13)
    resources/flexarm_fmu.json             manifest: model/module/class name, wrapper, settings, sha256s
    resources/requirements.txt             what the host's Python needs besides the bundled packages
    resources/fmus_me/...                  flexarm's fmus package, the part an ME FMU runs (ME_RUNTIME_FILES)
    resources/<package>/...                each package given in ``resources`` (plant/, controllers/...)
    resources/pythonfmu3/...               pythonfmu3's own Python sources (added by pythonfmu3)

The fmus package is bundled as ``fmus_me``, not ``fmus`` (M13): a process that loaded an FMI 2.0 FMU first
holds that FMU's ``fmus``. The zip is rewritten deflated (M17).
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

from .fmi.bundle import CONFIG_FILE, package_manifest
from .fmi3.repairs import WRAPPER, class_line, deflate_fmu
from .staging import (FMUS_DIR, IGNORE, REQUIREMENTS, BuildError, check_module_name, checked_resources, checked_script,
                      declare_host_needs, read_manifest, sha256_file)

__all__ = ["build_me_fmu", "verify_me_fmu", "read_manifest", "ME_PACKAGE", "ME_RUNTIME_FILES", "REQUIREMENTS",
           "me_runtime_sources"]

ME_PACKAGE = "fmus_me"
"""The top-level name fmus/ is bundled under in an ME FMU."""

ME_RUNTIME_FILES = (("catalog.py", "glue.py", "kinds.py", "runtime_me.py")
                    + tuple(f"fmi/{f}" for f in ("units.py", "codec.py", "bundle.py", "repairs.py", "errors.py"))
                    + tuple(sorted(f"fmi3/{p.name}" for p in (FMUS_DIR / "fmi3").glob("*.py"))))
"""Files of fmus/ an ME FMU carries in its ``fmus_me`` package: the Model Exchange mechanics, the wrapper-free
modules of fmus/fmi they reuse, and the glue and declarations the slaves share with their FMI 2.0 twins."""

GENERATED = {
    "__init__.py": '"""flexarm\'s fmus package as an FMI 3.0 Model Exchange FMU carries it (fmus/builder_me.py): the\n'
                   'Model Exchange mechanics (fmi3), the wrapper-free modules of fmi, the glue and declarations.\n'
                   'Import-free."""\n',
    "fmi/__init__.py": '"""The modules of fmus/fmi an ME FMU carries: those that import no FMU wrapper (units, codec, bundle,\n'
                       'repairs, errors). Import-free: the FMI 2.0 slave machinery is not here."""\n',
}
"""The package markers of ``fmus_me`` (fmus/__init__.py and fmus/fmi/__init__.py import the FMI 2.0 side)."""


_SNIPPET = """
import json, sys
sys.dont_write_bytecode = True
from pythonfmu3 import FmuBuilder
print(FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], project_files=json.loads(sys.argv[3])))
"""


def me_runtime_sources() -> dict[str, str]:
    """sha256 of every file the ``fmus_me`` package of an ME FMU carries, by its path in the package."""
    out = {f: hashlib.sha256((FMUS_DIR / f).read_bytes()).hexdigest() for f in ME_RUNTIME_FILES}
    out.update({f: hashlib.sha256(text.encode("utf-8")).hexdigest() for f, text in GENERATED.items()})
    return dict(sorted(out.items()))


def _stage(staging: Path, sources: list[Path]) -> dict[str, dict[str, str]]:
    pkg = staging / ME_PACKAGE
    for f in ME_RUNTIME_FILES:
        (pkg / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(FMUS_DIR / f, pkg / f)
    for f, text in GENERATED.items():
        (pkg / f).write_text(text, encoding="utf-8")
    for p in sources:
        if p.is_dir():
            shutil.copytree(p, staging / p.name, ignore=IGNORE)
        else:
            shutil.copy2(p, staging / p.name)
    return {d.name: package_manifest(d) for d in sorted(staging.iterdir()) if d.is_dir()}


def build_me_fmu(slave_script: str | os.PathLike, out_dir: str | os.PathLike, module_name: str | None = None,
                 resources: Iterable[str | os.PathLike] = (), *, model_name: str | None = None,
                 start_values: Mapping[str, Any] | None = None, settings: Mapping[str, Any] | None = None,
                 timeout: float = 600.0) -> Path:
    """Build ``<model_name>.fmu`` (FMI 3.0 Model Exchange) in ``out_dir`` from an MeModel slave script; the
    arguments mean what they mean for ``fmus.builder.build_fmu``."""
    script = checked_script(slave_script)
    source = script.read_text(encoding="utf-8")
    cls = class_line(source)
    if cls is None:
        raise BuildError(f"{script.name}: no line 'class X(..., Fmi3SlaveBase):' at column 0 (docs/pythonfmu3-quirks.md "
                         "M1: the wrapper finds the class with a one-line regex)")
    sources = checked_resources(resources)
    if any(p.name == ME_PACKAGE for p in sources):
        raise ValueError(f"resource name {ME_PACKAGE!r} is reserved (the bundled fmus package)")
    if model_name is not None and not model_name.isidentifier():
        raise ValueError(f"model name {model_name!r} must be an identifier (it names the binary)")
    start_values = json.loads(json.dumps(dict(start_values or {})))
    settings = json.loads(json.dumps(dict(settings or {})))
    out_dir = Path(out_dir).resolve()
    out_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="flexarm_me_") as tmp:
        staging = Path(tmp) / "src"
        staging.mkdir()
        packages = _stage(staging, sources)
        script_sha = sha256_file(script)
        if module_name is None:
            digest = hashlib.sha256(json.dumps([script_sha, model_name, start_values, settings, packages],
                                               sort_keys=True).encode()).hexdigest()
            module_name = f"{script.stem}_{digest[:12]}"
        check_module_name(module_name, list(packages) + ["pythonfmu3"])
        staged = staging / f"{module_name}.py"
        shutil.copy2(script, staged)
        config = {"format": 1, "fmi_version": "3.0", "wrapper": WRAPPER, "model_name": model_name,
                  "module_name": module_name, "class_name": cls, "module_sha256": script_sha, "source": script.name,
                  "start_values": start_values, "settings": settings, "packages": packages}
        (staging / CONFIG_FILE).write_text(json.dumps(config, indent=1, sort_keys=True), encoding="utf-8")
        (staging / "requirements.txt").write_text(REQUIREMENTS, encoding="utf-8")
        project = [str(p) for p in sorted(staging.iterdir()) if p != staged]
        proc = subprocess.run([sys.executable, "-c", _SNIPPET, str(staged), str(Path(tmp) / "out"), json.dumps(project)],
                              cwd=staging, env=dict(os.environ, PYTHONDONTWRITEBYTECODE="1"), capture_output=True,
                              text=True, timeout=timeout)
        if proc.returncode != 0:
            tail = "\n".join(proc.stderr.strip().splitlines()[-15:])
            raise BuildError(f"pythonfmu3 could not build {script.name} (module {module_name}):\n{tail}")
        built = Path(proc.stdout.strip().splitlines()[-1])
        if not built.is_absolute():
            built = staging / built
        declare_host_needs(built, "3.0")
        deflate_fmu(built)  # M17
        verify_me_fmu(built)
        dest = out_dir / built.name
        part = dest.with_name(dest.name + ".part")  # complete or absent
        shutil.copyfile(built, part)
        os.replace(part, dest)
    return dest


def verify_me_fmu(fmu: str | os.PathLike) -> dict:
    """Check that a built ME FMU holds what it must (see the module docstring); returns the manifest."""
    import xml.etree.ElementTree as ET

    fmu = Path(fmu)
    with zipfile.ZipFile(fmu) as z:
        names = set(z.namelist())
        manifest = json.loads(z.read(f"resources/{CONFIG_FILE}").decode("utf-8"))
        md = ET.fromstring(z.read("modelDescription.xml"))
        module = manifest["module_name"]
        slavemodule = z.read("resources/slavemodule.txt").decode("utf-8").strip()
        script = z.read(f"resources/{module}.py")
    problems = []
    me = md.find("ModelExchange")
    if md.get("fmiVersion") != "3.0" or me is None or md.find("CoSimulation") is not None:
        problems.append("not an FMI 3.0 Model Exchange FMU")
    else:
        identifier = me.get("modelIdentifier")
        required = {"modelDescription.xml", f"binaries/x86_64-linux/{identifier}.so", f"resources/{module}.py",
                    "resources/requirements.txt", "resources/pythonfmu3/fmi3slave.py"}
        required |= {f"resources/{ME_PACKAGE}/{f}" for f in list(ME_RUNTIME_FILES) + list(GENERATED)}
        for pkg, files in manifest["packages"].items():
            required |= {f"resources/{pkg}/{rel}" for rel in files}
        problems += [f"missing {m}" for m in sorted(required - names)]
        if manifest.get("model_name") and manifest["model_name"] != identifier:
            problems.append(f"modelIdentifier {identifier!r} is not the requested model name")
    if slavemodule != module:
        problems.append(f"slavemodule.txt names {slavemodule!r}, manifest {module!r}")
    if hashlib.sha256(script).hexdigest() != manifest["module_sha256"]:
        problems.append("the slave module differs from the script it was built from")
    if class_line(script.decode("utf-8")) != manifest.get("class_name"):
        problems.append("the wrapper would not find the model class (docs/pythonfmu3-quirks.md M1)")
    if problems:
        raise BuildError(f"{fmu.name}: " + "; ".join(problems))
    return manifest

