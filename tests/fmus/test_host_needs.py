"""What an importing host needs (issue 19), said by every FMU and true: resources/requirements.txt, the host
needs at the end of the model description (Python, packages, libpython in the process, the binary's glibc and
libstdc++, measured here again with objdump), requires-python matching the code, and an instantiation without
scipy that fails with the reason on the host's stderr."""
from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

fmpy = pytest.importorskip("fmpy")

from fmus.catalog import entries, entry  # noqa: E402
from fmus.staging import BINARY_NEEDS, PYTHON_NEEDED, REQUIREMENTS, host_needs  # noqa: E402
from harness.engine.fmu import fmu_info  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
ALL = entries(interface="cs") + entries(interface="me")


@pytest.mark.parametrize("e", ALL, ids=[e.model_name for e in ALL])
def test_every_fmu_carries_its_requirements_and_says_what_a_host_needs(catalog_fmus, e):
    path = catalog_fmus[e.file_name]
    version = "3.0" if e.file_name.endswith("ME.fmu") else "2.0"
    with zipfile.ZipFile(path) as z:
        assert z.read("resources/requirements.txt").decode() == REQUIREMENTS
    desc = fmpy.read_model_description(str(path)).description
    assert desc.endswith(host_needs(version)) and len(desc) > len(host_needs(version)), desc
    assert fmu_info(path).fmi_version == version


def _versions(symbols: str, prefix: str) -> tuple[int, ...]:
    found = {tuple(int(x) for x in m.split(".")) for m in re.findall(prefix + r"_([0-9.]+[0-9])", symbols)}
    return max(found)


@pytest.mark.parametrize("interface", ["cs", "me"])
def test_the_binarys_stated_glibc_and_libstdcxx_are_what_it_needs(catalog_fmus, interface, tmp_path):
    if shutil.which("objdump") is None:
        pytest.skip("objdump (binutils) is not installed")
    path = catalog_fmus[entry("twolink-rigid", "Plant", interface).file_name]
    with zipfile.ZipFile(path) as z:
        so = [n for n in z.namelist() if n.endswith(".so")]
        assert len(so) == 1, so
        binary = tmp_path / "fmu.so"
        binary.write_bytes(z.read(so[0]))
    symbols = subprocess.run(["objdump", "-T", str(binary)], capture_output=True, text=True, check=True).stdout
    needed = subprocess.run(["objdump", "-p", str(binary)], capture_output=True, text=True, check=True).stdout
    # it uses the host process's Python symbols: hence the preload (its own SONAME is libpythonfmu-export.so)
    assert not re.search(r"NEEDED\s+libpython3", needed), needed
    glibc, cxx = BINARY_NEEDS["3.0" if interface == "me" else "2.0"]
    assert ".".join(map(str, _versions(symbols, "GLIBC"))) == glibc.split(">= ")[1]
    assert "GLIBCXX_" + ".".join(map(str, _versions(symbols, "GLIBCXX"))) in cxx


def test_requires_python_matches_the_code():
    """tomllib (3.11) is imported by plant/ (bundled into every FMU) and harness/runs: requires-python says
    so, and so does every FMU's description (PYTHON_NEEDED)."""
    spec = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["requires-python"]
    assert spec == f">={PYTHON_NEEDED}"
    new_in = {"tomllib": (3, 11)}  # stdlib modules the code imports that older Pythons lack
    lowest = (3, 0)
    for pkg in ("plant", "controllers", "fmus", "harness"):
        for f in (ROOT / pkg).rglob("*.py"):
            for mod, ver in new_in.items():
                if re.search(rf"^\s*(import|from) {mod}\b", f.read_text(), re.M):
                    lowest = max(lowest, ver)
    assert lowest == tuple(int(x) for x in PYTHON_NEEDED.split("."))


_NO_SCIPY = """
import sys
sys.modules["scipy"] = None  # as on a host with FMPy (and so numpy) but without scipy
import fmpy
try:
    fmpy.simulate_fmu(sys.argv[1], stop_time=0.01, fmi_type=sys.argv[2])
except Exception as exc:
    print("FAILED:", exc)
"""


def _no_scipy(path, fmi_type, tmp_path):
    env = {"PATH": "/usr/bin:/bin", "HOME": str(tmp_path)}  # no PYTHONPATH: nothing of flexarm importable
    return subprocess.run([sys.executable, "-c", _NO_SCIPY, str(path), fmi_type], capture_output=True, text=True,
                          timeout=300, cwd=tmp_path, env=env)


def test_a_missing_package_is_named_on_the_hosts_stderr_without_debug_logging(catalog_fmus, tmp_path):
    """pythonfmu 0.7.0's binary passes the Python exception to the FMI logger only with loggingOn (measured:
    nothing reaches the logger otherwise, nothing logged by a slave's constructor at all, and it prints
    nothing), so a plain `fmpy simulate` says "Failed to instantiate model"; the FMU's own check
    (fmus.fmi.bundle.check_requirements) prints one line naming the package on the process's stderr."""
    path = catalog_fmus[entry("twolink-rigid", "Plant").file_name]
    proc = _no_scipy(path, "CoSimulation", tmp_path)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "FAILED: Failed to instantiate model" in proc.stdout
    assert "cannot import 'scipy'" in proc.stderr and "requirements.txt" in proc.stderr, proc.stderr


def test_an_me_fmu_names_a_missing_package_on_stderr(catalog_fmus, tmp_path):
    """The ME twin prints the reason on stderr too; pythonfmu3 0.3.4 then crashes the host (measured: FMPy's
    process ends with SIGSEGV after the traceback; docs/interop.md), which this test does not hide: it asserts
    the reason only."""
    path = catalog_fmus[entry("twolink-rigid", "Plant", "me").file_name]
    proc = _no_scipy(path, "ModelExchange", tmp_path)
    assert "cannot import 'scipy'" in proc.stderr, (proc.returncode, proc.stderr[-2000:])
