"""The pythonfmu3 0.3.4 repairs, in one module: each function names the quirk it works around
(docs/pythonfmu3-quirks.md, ids M1-M17). Nothing here is specific to flexarm's models, and nothing imports the
physics; a later pythonfmu3 that fixes a quirk makes its repair a no-op (each docstring says how to tell).

The repairs pythonfmu3 shares with pythonfmu 0.7.0 reuse fmus/fmi/repairs.py (standard library only):
:func:`describe`, :func:`compensate_wrapper_release` (M4 = Q3), :func:`drop_repeated_path` (M13 = Q10).
"""
from __future__ import annotations

import os
import re
import sys
import tempfile
import zipfile
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping

import numpy as np

from ..fmi.errors import FmuFatalError
from ..fmi.repairs import (compensate_wrapper_release, describe, drop_repeated_path, exit_release_candidate,
                           register_exit_release)

if TYPE_CHECKING:
    from .model import MeModel

__all__ = ["CLASS_LINE_REGEX", "class_line", "guarded", "wrapper_list", "fatal", "DiscreteStatesResult",
           "exact_start", "interface_options", "release_wrapper_state_at_exit", "drop_repeated_path",
           "describe", "deflate_fmu", "WRAPPER"]

WRAPPER = "pythonfmu3 0.3.4"
"""The wrapper these repairs were written against (recorded in each ME FMU's build manifest)."""

CLASS_LINE_REGEX = r"^class (\w+)\(([^)]*\bFmi3Slave(?:Base)?\b[^)]*)\)\s*:"
"""The regex pythonfmu3's C++ wrapper applies to each line of the slave module to find the model class."""


def class_line(source: str) -> str | None:
    """M1: the class the pythonfmu3 wrapper will instantiate: the first line matching its regex.

    The wrapper finds the class with a one-line regex, and the first class line naming Fmi3Slave or
    Fmi3SlaveBase wins; a base list split over two lines builds but then deadlocks fmi3Instantiate*. So a
    model is declared ``class X(..., Fmi3SlaveBase):`` on one line at column 0, and the builder refuses a
    script where this finds no class (or finds another one than the model)."""
    for line in source.splitlines():
        m = re.search(CLASS_LINE_REGEX, line)
        if m:
            return m.group(1)
    return None


def guarded(model: "MeModel", hook: Callable[[], Any], what: str) -> Any | None:
    """M2, M4: run a model hook the wrapper reaches through a hot callback (derivatives, outputs) so that no
    exception reaches the wrapper: an exception inside getContinuousStateDerivatives crashes the host
    (PyErr_Print clears the error, then a NULL list is read), any other becomes fmi3Fatal with its text lost.
    The exception is logged (fmi3Error, naming the time and the reason) and None returned: the caller fills
    NaN, which the master detects and reports with this message. Floating-point warnings are silenced: a
    non-finite result is the report."""
    try:
        with np.errstate(all="ignore"):
            return hook()
    except Exception as exc:
        from pythonfmu3 import Fmi3Status

        model.log(f"{what} at t = {model.time!r} failed: {describe(exc)}; set to NaN", Fmi3Status.error)
        return None


def wrapper_list(values: np.ndarray) -> list:
    """M3: what getContinuousStates/Derivatives/Nominals must return: a Python list of floats of the declared
    length (the wrapper reads it with PyList_GetItem; a numpy array, a tuple or a short list leaves a Python
    error set, and the host's call raises SystemError or reads garbage)."""
    return values.tolist()


def fatal(model: "MeModel", message: str):
    """M4: where fmi3Fatal is the honest answer (an invalid parameter at exitInitializationMode, an unknown
    or non-settable value reference), log the reason (the wrapper would lose it), balance the double release
    the wrapper does after an exception (instance, class, log queue: as pythonfmu 0.7.0's Q3), then raise."""
    from pythonfmu3 import Fmi3Status

    model.log(message, Fmi3Status.fatal)
    compensate_wrapper_release(model)
    raise FmuFatalError(message)


class DiscreteStatesResult:
    """M6: what fmi3UpdateDiscreteStates reads, under the attribute names the C++ wrapper uses.

    pythonfmu3's own result dataclass names two of them ``discreteStateNeedsUpdate`` and
    ``nominalsOfContinuousStatesChanged``, which the wrapper never reads: both flags would stay as the host
    initialised them. (Fixed upstream when its dataclass carries ``discreteStatesNeedUpdate``.)"""

    __slots__ = ("discreteStatesNeedUpdate", "terminateSimulation", "nominalContinuousStatesChanged",
                 "valuesOfContinuousStatesChanged", "nextEventTimeDefined", "nextEventTime")

    def __init__(self):
        self.discreteStatesNeedUpdate = False
        self.terminateSimulation = False
        self.nominalContinuousStatesChanged = False
        self.valuesOfContinuousStatesChanged = False
        self.nextEventTimeDefined = False
        self.nextEventTime = 0.0


def exact_start(value: float) -> str:
    """M7: a start value as written in modelDescription.xml, exactly: pythonfmu3 writes ``%.16g``, which does
    not round-trip about a quarter of all doubles (0.1 + 0.2 -> "0.3"); ``repr`` does."""
    return repr(float(value))


def interface_options(root, can_save_state: bool) -> None:
    """M8, M14, M15: the ModelExchange element's capability flags, set explicitly. pythonfmu3 fills the
    interface options from a stale loop variable (M8, latent); it provides no directional derivatives
    (fmi3GetDirectionalDerivative returns fmi3Error, fmi3InstantiateScheduledExecution aborts the host: M15),
    so the FMU says so and masters difference the Jacobian (scipy does). A Model Exchange model only: a
    CoSimulation element is refused."""
    me = root.find("ModelExchange")
    if me is None or root.find("CoSimulation") is not None:
        raise ValueError("a flexarm FMI 3.0 model is Model Exchange only")
    capability = "true" if can_save_state else "false"
    me.set("canGetAndSetFMUState", capability)
    me.set("canSerializeFMUState", capability)
    me.set("needsCompletedIntegratorStep", "false")  # fmi3CompletedIntegratorStep is a stub anyway (M5)
    me.set("providesDirectionalDerivatives", "false")
    me.set("providesAdjointDerivatives", "false")


def release_wrapper_state_at_exit(resources: str | None, config: Mapping[str, Any]) -> None:
    """M12: run this FMU library's ``finalizePythonInterpreter`` from Python's atexit (once per library), as
    fmus/fmi/repairs.py does for pythonfmu 0.7.0 (Q15): at process exit the library's ELF destructor resets
    its static interpreter-state pointer after the C++ static destructors freed it (valgrind: an invalid
    read in finalizePythonInterpreter under _dl_fini), also after FMPy's freeLibrary (the library holds
    GNU-unique symbols and is never unloaded). Called while Python runs, the reset is a plain one.

    Only in a Python host (where the wrapper did not start the interpreter) on Linux, and only for libraries
    of the pythonfmu3 version the build manifest names. The manifest, not modelDescription.xml, says so:
    fmpy.simulate_fmu extracts only binaries/ and resources/."""
    if not resources or not sys.platform.startswith("linux") or not str(config.get("wrapper", "")).startswith("pythonfmu3 "):
        return
    if not (sys.executable and os.path.isfile(sys.executable)) or sys.executable.endswith("PythonFMU"):
        return
    path = exit_release_candidate(resources, "x86_64-linux")
    if path is not None:
        register_exit_release(path)


def deflate_fmu(path: str | os.PathLike) -> None:
    """M17: pythonfmu3 stores the FMU zip uncompressed (1.4 MiB per FMU, most of it the Windows DLL and the
    bundled packages); rewrite it deflated, entry by entry (same names, same bytes, same order), through a
    temporary file replaced at the end (complete or absent)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=path.stem, suffix=".fmu.part", dir=path.parent)
    os.close(fd)
    try:
        with zipfile.ZipFile(path) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
            for item in src.infolist():
                entry = zipfile.ZipInfo(item.filename, item.date_time)
                entry.compress_type, entry.external_attr = zipfile.ZIP_DEFLATED, item.external_attr
                dst.writestr(entry, src.read(item))
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise

