"""Build the catalog FMUs (``flexarm build``): ``build(robot="all", out=DEFAULT_OUT, interface="all") -> list[Path]``.

Each FMU bundles plant/, controllers/ and the part of fmus/ it runs (a co-simulation FMU: fmus/fmi and
fmus/{runtime,catalog,glue,kinds}.py as ``fmus``; a Model Exchange FMU: fmus/builder_me.py ME_RUNTIME_FILES as
``fmus_me``), so it runs in any Python with numpy and scipy (the wrappers put resources/ first on sys.path).
Builds run in child processes (fmus.builder), ``jobs`` at a time.

The build folder is a cache the runs reuse (harness/runs/fmu_cache.py), so it records what it holds: the
cache manifest ``fmu-cache.json`` has, per FMU file, the sha256 of the file, its GUID, model identifier
and the binaries it carries, written when the FMU is put in place (an FMU is built in a private folder,
then moved in and recorded under the folder's lock, so file and record always agree). :func:`stale_reason`
checks an FMU against it before it is reused: a file changed after the build (two value references
swapped in its modelDescription, a changed GUID), a missing binary or an FMU the manifest does not know is
rebuilt, as one whose sources changed is.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import tempfile
import threading
import time
import zipfile
import xml.etree.ElementTree as ET
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Callable

from .builder import FMUS_DIR, RUNTIME_FILES, BuildError, build_fmu, read_manifest, replace_atomically, verify_fmu
from .builder_me import ME_PACKAGE, me_runtime_sources, verify_me_fmu
from .catalog import RUNTIME_FMUS_FILES, Entry, entries
from .fmi.bundle import package_manifest
from .staging import sha256_file

try:
    import fcntl
except ImportError:  # pragma: no cover - Windows: the threading lock alone
    fcntl = None

__all__ = ["build", "build_entry", "DEFAULT_OUT", "bundled_packages", "stale_reason", "CACHE_MANIFEST",
           "fmu_facts", "cache_problem"]

CACHE_MANIFEST = "fmu-cache.json"
"""The build folder's record of the FMUs it holds (see the module docstring)."""

DEFAULT_OUT = Path(__file__).resolve().parent / "build"
"""Default output folder (fmus/build/, not committed)."""


def bundled_packages() -> list[Path]:
    """The packages every catalog FMU carries in resources/."""
    import controllers
    import plant

    return [Path(plant.__file__).resolve().parent, Path(controllers.__file__).resolve().parent]


def build_entry(e: Entry, out: str | os.PathLike = DEFAULT_OUT) -> Path:
    """Build one catalog FMU into ``out``; returns its path (``<Robot><Kind>.fmu``, ``<Robot><Kind>ME.fmu``). Built in a private
    folder, then moved into ``out`` and recorded in its cache manifest under the folder's lock."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".build-{os.getpid()}-", dir=out))
    try:
        built = build_fmu(e.script, staging, e.module_name, bundled_packages(), model_name=e.model_name,
                          settings=e.settings, fmus_files=RUNTIME_FMUS_FILES if e.interface == "cs" else (),
                          fmi_version=e.fmi_version)
        dest = out / built.name
        facts = fmu_facts(built)
        with _cache_lock(out):
            os.replace(built, dest)
            manifest = _read_cache(out)
            manifest["fmus"][dest.name] = facts
            replace_atomically(out / CACHE_MANIFEST, json.dumps(manifest, indent=1, sort_keys=True).encode())
        return dest
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def build(robot: str = "all", out: str | os.PathLike = DEFAULT_OUT, jobs: int | None = None,
          progress: Callable[[Entry, Path, float], None] | None = None, interface: str = "all") -> list[Path]:
    """Build every catalog FMU of ``robot`` (a preset name or ``"all"``) and ``interface`` (``"cs"``, ``"me"``
    or ``"all"``) into ``out``; returns the paths in catalog order. ``jobs``: parallel builds (default: the
    CPU count, at most 4). ``progress(entry, path, seconds)`` is called as each one finishes. Raises KeyError
    for an unknown robot or interface."""
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ValueError(f"jobs must be an integer >= 1, got {jobs!r}")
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

    pool = ThreadPoolExecutor(max_workers=jobs)
    try:
        paths = list(pool.map(one, todo))
    except BaseException:  # Ctrl-C, a signal, a failed build: the builds not started are not started
        pool.shutdown(wait=True, cancel_futures=True)
        raise
    pool.shutdown()
    return paths


# ------------------------------------------------------------------------------------------------ the cache
_THREAD_LOCK = threading.Lock()


@contextlib.contextmanager
def _cache_lock(out: Path):
    """The build folder's lock (threads of this process, and other processes through flock)."""
    with _THREAD_LOCK:
        fd = os.open(out / f"{CACHE_MANIFEST}.lock", os.O_RDWR | os.O_CREAT, 0o666)
        try:
            if fcntl is not None:
                fcntl.flock(fd, fcntl.LOCK_EX)
            yield
        finally:
            os.close(fd)  # releases the flock


def _read_cache(out: Path) -> dict:
    try:
        data = json.loads((out / CACHE_MANIFEST).read_text(encoding="utf-8"))
        if isinstance(data, dict) and isinstance(data.get("fmus"), dict):
            return data
    except (OSError, ValueError):
        pass
    return {"format": 1, "fmus": {}}


def fmu_facts(path: str | os.PathLike) -> dict:
    """What the cache manifest records of an FMU file: sha256, GUID (FMI 3.0: the instantiation token), model
    identifier, binaries."""
    path = Path(path)
    with zipfile.ZipFile(path) as z:
        md = ET.fromstring(z.read("modelDescription.xml"))
        binaries = sorted(n for n in z.namelist() if n.startswith("binaries/") and not n.endswith("/"))
    cs = md.find("CoSimulation")
    if cs is None:
        cs = md.find("ModelExchange")
    return {"sha256": sha256_file(path), "guid": md.get("guid", md.get("instantiationToken")),
            "model_identifier": cs.get("modelIdentifier") if cs is not None else None, "binaries": binaries}


def cache_problem(path: str | os.PathLike) -> str | None:
    """Why the FMU at ``path`` is not what its build folder's cache manifest recorded (None: it is)."""
    path = Path(path)
    entry = _read_cache(path.parent)["fmus"].get(path.name)
    if not isinstance(entry, dict):
        return f"not recorded in {CACHE_MANIFEST} (built elsewhere, or by an older flexarm)"
    try:
        facts = fmu_facts(path)
    except (OSError, zipfile.BadZipFile, ET.ParseError, KeyError) as exc:
        return f"unreadable ({exc})"
    missing = sorted(set(entry.get("binaries", [])) - set(facts["binaries"]))
    if missing:
        return f"{missing[0]} is missing"
    if facts["guid"] != entry.get("guid"):
        return f"its GUID {facts['guid']} is not the one it was built with ({entry.get('guid')})"
    if facts["sha256"] != entry.get("sha256"):
        return (f"its content changed after the build (sha256 {facts['sha256'][:12]}..., built "
                f"{str(entry.get('sha256'))[:12]}...)")
    return None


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
    its manifest cannot be read, a file it must hold is missing, it is not what the cache manifest recorded
    (content, GUID, binaries), or its slave script, its build settings or a bundled package changed."""
    try:
        manifest = read_manifest(path)
    except Exception as exc:  # unreadable or not ours: rebuild
        return f"cannot read its manifest ({exc})"
    try:
        (verify_me_fmu if e.interface == "me" else verify_fmu)(path)
    except BuildError as exc:  # e.g. a shared library removed: incomplete, not a platform problem
        return f"incomplete: {str(exc).split(': ', 1)[-1]}"
    except Exception as exc:
        return f"unreadable ({exc})"
    problem = cache_problem(path)
    if problem is not None:
        return problem
    if manifest.get("module_sha256") != hashlib.sha256(e.script.read_bytes()).hexdigest():
        return f"slave script {e.script.name} changed"
    if manifest.get("settings") != json.loads(json.dumps(e.settings)):
        return "build settings changed"
    packages = manifest.get("packages", {})
    for name, files in _live_sources(e.interface).items():
        if packages.get(name) != dict(files):
            return f"package {name}/ changed"
    return None
