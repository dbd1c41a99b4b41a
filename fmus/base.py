"""FMI 2.0 mechanics shared by every flexarm FMU (design §3.3), on top of pythonfmu 0.7.0.

A concrete slave reads like a Reference FMU: declarations in ``__init__``, then hooks that each call
one plant/ or controllers/ function::

    class Oscillator(FlexarmSlave):
        description = "..."
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_input("force", size=2, unit="N", start=0.0, description="applied force")
            self.add_parameter("stiffness", size=2, unit="N/m", start=40.0, description="spring rate")
            self.add_output("position", size=2, unit="m", start=0.0, description="displacement")
            self.add_state("_x", np.zeros((2, 2)))          # integrator state, saved and restored
        def validate_parameters(self):                       # exit_initialization_mode
            self.require_positive("stiffness")
        def initialize(self): ...                            # after validation
        def step(self, t, h): ...                            # advance [t, t+h], set outputs
        def update_outputs(self): ...                        # direct-feedthrough outputs only

The base class supplies what pythonfmu leaves out: vector variables with 1-based structured names
(``theta[1]``), units (``UnitDefinitions`` + ``unit``), descriptions, ``initial``, a complete
``ModelStructure`` (output dependencies, ``InitialUnknowns``), parameter checks, a guarded ``do_step``
and a full save/restore of the internal state. ``fmus/builder.py`` packs a slave into an FMU.

pythonfmu 0.7.0 / FMPy 0.3.32 behaviour found while building this (checked against the binary in the
wheel, not only the sources; tests/fmus/test_base.py exercises each workaround), and what is done:

1. No fmi2Error from Python. Any exception escaping a callback (do_step, exit_initialization_mode,
   get/set, state functions) becomes **fmi2Fatal**; ``do_step`` returning False gives fmi2Discard
   (``fmi2GetRealStatus(fmi2LastSuccessfulTime)`` = start of the step). -> ``do_step`` never raises:
   a non-finite input, a non-finite result, ``step`` returning False or raising are logged (naming the
   variable, the time and the exception), the instance is rolled back to the start of the step, and
   the step reports fmi2Discard, so a master may retry (``step_failure_status = Fmi2Status.fatal`` on a
   class raises instead). Initialization has no Discard: an invalid parameter is logged, naming the
   parameter, and raised -> fmi2Fatal.
2. The exception text is lost: the wrapper calls into Python (flushing the log queue) before it
   fetches the exception and logs ``Fatal py exception encountered: [doStep] ... unknown error``.
   -> every failure is logged through ``self.log`` first; queued messages do reach the host.
   (An exception in ``__init__`` keeps its text: there is no log queue yet then.)
3. After an exception the wrapper releases its references to the instance, the class and the log
   queue, and ``fmi2FreeInstance`` releases them again (measured with sys.getrefcount). Dead
   instances then stay alive, the class loses a reference per failure, and the process segfaults
   later (reproduced). -> before raising inside an FMU, ``_fatal`` adds one reference to each of the
   three (ctypes ``Py_IncRef``): counts stay balanced, freeing is safe, the host keeps running. Should
   a later pythonfmu stop the double release, this leaks one instance per fatal error, nothing worse.
4. With ``loggingOn = fmi2False`` (FMPy's default ``debug_logging=False``) the wrapper drops *every*
   message, errors and fatals included. -> masters must instantiate with loggingOn=True and filter by
   status themselves; the tests do.
5. After any Discard pythonfmu reports ``fmi2Terminated`` = true, and keeps doing so after later good
   steps; ``fmpy.simulate_fmu`` then ends early and returns a truncated result *without raising*.
   -> the harness master checks each doStep status itself; tests drive FMPy's FMU2Slave directly.
6. pythonfmu writes no units, no output dependencies (an ``Outputs`` entry without ``dependencies``
   means "depends on every input") and no ``InitialUnknowns``; outputs registered without ``initial``
   default to "calculated" and fail ``fmpy validate``. -> ``to_xml`` adds ``UnitDefinitions`` (the units
   used, with SI base exponents and display units), ``unit``/``min``/``max`` on each ``Real``, and rebuilds
   ModelStructure from the declarations (``dependencies``/``dependenciesKind`` per output,
   ``InitialUnknowns`` for calculated outputs). Outputs default to initial="exact" with a start value.
   A vector may carry one unit per element (``unit=["rad", "m"]``: beta mixes joint and link springs).
7. Start values in the XML are read back from the instance the builder creates (``get_real`` after
   ``__init__``). -> declarations take ``start=``; the builder's ``start_values`` (written to
   ``resources/flexarm_fmu.json``) override them at declaration; unknown names or start values that
   fail ``validate_parameters`` fail the build. The manifest's ``settings`` (``self.settings``)
   configure a generic slave at build time (the catalog's robot preset), so one script serves every
   robot; they can change the variables declared, since the XML is written from the same instance.
8. ``canGetAndSetFMUstate``/``canSerializeFMUstate`` default to false; when switched on, the default
   state is the registered variables only, JSON-encoded (integrator state silently lost). -> the
   capabilities follow ``can_save_state``; the state is every variable's storage plus every
   ``add_state`` attribute, copied (arrays restored in place, bit for bit), serialised in a small
   binary format (floats as hex, arrays raw; no pickle, a blob may come from anywhere). ``_fmu_state_*``
   are called on the class, so a bad blob is reported by ``_set_fmu_state``. ``uncovered_attributes()``
   lists instance attributes that are neither variables nor declared state/constants, for tests.
   FMPy 0.3.32 has ``getFMUState``-style aliases but no ``deSerializeFMUState``: use the FMI 2 names
   (``getFMUstate``, ``deSerializeFMUstate``).
9. Module names are process-global (pythonfmu issue #228): the wrapper imports the slave by the name in
   ``resources/slavemodule.txt`` and reuses a module of that name already in ``sys.modules`` (another
   FMU, or the host's own import). The same holds for every package in resources/ (plant, controllers,
   fmus, pythonfmu): the first copy imported in a process serves all FMUs. -> the builder gives each
   FMU a unique module name; at instantiation this class refuses (instantiation error naming #228) a
   slave module of its name loaded elsewhere with different source, and logs a warning when a bundled
   package already imported from elsewhere differs from the bundled copy (sha256 in the manifest).
   Identical copies are fine: ``fmpy.simulate_fmu`` extracts the FMU afresh on every call (and
   deletes the extraction afterwards: each FMU appends its own copy to the ``__path__`` of a bundled
   package imported from elsewhere, so submodules not imported yet are still found).
10. The wrapper puts ``resources/`` at ``sys.path[0]`` on every instantiation (``sys.path`` grows by one
    entry per instance; ``__init__`` drops the repeats) and passes it as ``resources=``
    (``self.resources``); it strips ``file://`` and decodes only ``%20``, so a ``file:/x`` URI or other
    %-escapes break the path (``self.resources`` is normalised here, the wrapper's own import is not).
    At build time ``resources`` is the builder's temporary folder, laid out like the FMU's resources/.
11. The wrapper finds the class by importing the module and then *executing its source a second
    time* in the module's namespace; it takes the class deepest below Fmi2Slave. -> slave scripts have
    no import-time side effects and define (or import) exactly one concrete slave class. That second run
    leaks: the wrapper never releases the MRO lists it builds, so the class the run defines stays alive
    with its functions and code objects (7-38 KiB per fmi2Instantiate, a bare pythonfmu slave too). ->
    ``_SlaveMeta`` hands back the class already defined for a re-run of the same class body (and re-adds
    the module-dict reference the wrapper over-releases); what still leaks is the wrapper's MRO lists and
    class reprs, ~3-5 KiB per instantiation (docs/reliability.md, Memory).
12. Python hosts share their interpreter with the FMU: same GIL, ``sys.modules``, numpy and warning
    filters (numpy overflow warnings inside a step would reach the host, so ``step`` runs under
    ``np.errstate(all="ignore")`` and non-finite results are reported instead). Each FMU's binary is
    loaded separately (by path, though all share the SONAME ``libpythonfmu-export.so``); two FMUs and two
    instances of one FMU work in one process; per-instance state lives on ``self``, never in globals.
13. Fixed parameters set after initialization are accepted by pythonfmu; here they are ignored with a
    warning. Tunable parameters set between steps are validated before the next step (Discard if bad).
14. Every FMU also carries pythonfmu's own sources (builder and CLI included) and a win64 DLL, and
    declares ``needsExecutionTool="true"`` (it needs a Python with numpy). Cost on this machine: a
    trivial FlexarmSlave doStep is 5-7 us under FMPy (bare pythonfmu 1.5-3 us; the difference is the
    rollback snapshot and finiteness checks), set+doStep+get 13 us, instantiation 3-5 ms.
15. At process exit the 0.7.0 library resets its static interpreter-state pointer after the C++ static
    destructors freed it (a use-after-free in ``finalizePythonInterpreter``; now and then glibc aborts the
    exit with "corrupted double-linked list", status 134, after all output). -> the first instantiation
    from each loaded library registers that call with Python's atexit, where it is a plain reset
    (``_release_wrapper_state_at_exit``).
16. Messages still queued when the host calls ``fmi2FreeInstance`` crash the process: the 0.7.0 wrapper's
    slave destructor flushes the queue through a logger that is no longer valid (segfault: a virtual call
    in ``PySlaveInstance::clearLogBuffer`` under fmi2FreeInstance; in the upstream source the component
    declares its logger after the slave, so destroys it first). A bare pythonfmu slave that logs in
    ``__init__`` and is freed right after fmi2Instantiate dies within 200 cycles (reproduced). Every
    callback flushes the queue when it returns, so only what ``__init__`` logs can still be queued (at
    fmi2Instantiate, and at fmi2Reset, which builds a new instance). -> ``log`` holds the messages of
    the construction and the first callback (``setup_experiment``, or ``enter_initialization_mode``)
    queues them; a host that frees the instance before any call loses them instead of crashing. The
    harness also flushes a pythonfmu instance before freeing it (harness/pool.py ``free_instance``).
"""
from __future__ import annotations

import atexit
import ctypes
import functools
import hashlib
import json
import math
import os
import struct
import sys
import traceback
import types
import weakref
from abc import ABCMeta
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, ClassVar, Iterable, Mapping, Sequence
from urllib.parse import unquote, urlparse
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

__all__ = [
    "FlexarmSlave", "ParameterError", "FmuFatalError", "UNITS", "DISPLAY_UNITS", "CONFIG_FILE",
    "encode_state", "decode_state", "package_manifest", "use_bundled_packages",
]

CONFIG_FILE = "flexarm_fmu.json"
"""Build manifest the builder writes into resources/: model and module name, start values, bundle hashes."""

UNITS: dict[str, dict[str, int]] = {
    "1": {},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "s": {"s": 1},
    "Hz": {"s": -1},
    "kg": {"kg": 1},
    "kg.m": {"kg": 1, "m": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N/m": {"kg": 1, "s": -2},
    "N.s/m": {"kg": 1, "s": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m2": {"kg": 1, "m": 3, "s": -2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "J": {"kg": 1, "m": 2, "s": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "A": {"A": 1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "1/s": {"s": -1},
    "1/s2": {"s": -2},
    "1/s3": {"s": -3},
    "N.m/(rad.s)": {"kg": 1, "m": 2, "s": -3, "rad": -1},
    "kg.m2/s": {"kg": 1, "m": 2, "s": -1},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
}
"""SI units a variable may carry, with their base-unit exponents (FMI 2.0 BaseUnit)."""

DISPLAY_UNITS: dict[str, dict[str, float]] = {
    "rad": {"deg": 180.0 / math.pi},
    "rad/s": {"deg/s": 180.0 / math.pi, "rpm": 30.0 / math.pi},
    "rad/s2": {"deg/s2": 180.0 / math.pi},
}
"""Display units offered to tools (display value = factor * value)."""

_CAUSALITY = {c.name: c for c in Fmi2Causality}
_VARIABILITY = {v.name: v for v in Fmi2Variability}
_INITIAL = {i.name: i for i in Fmi2Initial}
_DEPENDENCY_KINDS = {"dependent", "constant", "fixed", "tunable", "discrete"}


class ParameterError(ValueError):
    """A parameter value is invalid; ``name`` is the FMU variable (``stiffness[2]``)."""

    def __init__(self, name: str, value: Any, reason: str):
        self.name, self.value, self.reason = name, value, reason
        super().__init__(f"parameter '{name}' = {value!r} {reason}")


class FmuFatalError(RuntimeError):
    """Raised to the pythonfmu wrapper after the reason was logged; the master sees fmi2Fatal."""


@dataclass
class _Group:
    """One declared variable: a scalar (size None) or a vector of FMU scalars name[1..size]."""

    name: str
    size: int | None
    causality: str
    variability: str
    initial: str | None
    unit: str | list[str]  # one unit for every element, or one per element
    descriptions: list[str]
    minimum: float | None = None
    maximum: float | None = None
    depends_on: dict[str, str] | None = None  # output: input (group or element) name -> kind
    elementwise: bool = False  # output element i depends on element i of each vector input

    def element_names(self) -> list[str]:
        if self.size is None:
            return [self.name]
        return [f"{self.name}[{i + 1}]" for i in range(self.size)]

    def units(self) -> list[str]:
        """The unit of each element."""
        n = 1 if self.size is None else self.size
        return list(self.unit) if isinstance(self.unit, list) else [self.unit] * n


def _describe(exc: BaseException) -> str:
    """Exception type, message and the innermost frame, for one log line."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno} in {tb[-1].name})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"


def _compensate_wrapper_release(slave: "FlexarmSlave") -> None:
    """Balance the double release the pythonfmu 0.7.0 wrapper does after an exception (quirk 3)."""
    try:
        incref = ctypes.pythonapi.Py_IncRef
        incref.argtypes = [ctypes.py_object]
        incref.restype = None
        for obj in (slave, type(slave), slave.log_queue):
            incref(obj)
    except Exception:  # pragma: no cover - only without a usable libpython symbol table
        pass


# ---------------------------------------------------------------------------------------------
# instantiation: what the pythonfmu 0.7.0 wrapper's fmi2Instantiate leaves behind (quirks 10 and 11)
# ---------------------------------------------------------------------------------------------
def _same_member(a: Any, b: Any) -> bool:
    """Whether two class-namespace values come from the same source: functions by code, defaults and
    closure; literals by value; anything else only if it is the very same object."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, types.FunctionType):
        if a.__code__ != b.__code__ or not _same_member(a.__defaults__, b.__defaults__) \
                or not _same_member(a.__kwdefaults__, b.__kwdefaults__):
            return False
        ca, cb = a.__closure__ or (), b.__closure__ or ()
        try:
            return len(ca) == len(cb) and all(_same_member(x.cell_contents, y.cell_contents) for x, y in zip(ca, cb))
        except ValueError:  # an empty cell
            return False
    if isinstance(a, (staticmethod, classmethod)):
        return _same_member(a.__func__, b.__func__)
    if isinstance(a, property):
        return all(_same_member(getattr(a, f), getattr(b, f)) for f in ("fget", "fset", "fdel"))
    if isinstance(a, tuple):
        return len(a) == len(b) and all(map(_same_member, a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_member(a[k], b[k]) for k in a)
    if isinstance(a, (str, bytes, int, float, complex)):
        return a == b
    return False


_NAMESPACE_KEYS: "weakref.WeakKeyDictionary[type, frozenset]" = weakref.WeakKeyDictionary()
"""Slave class -> the names its class body defined (to tell a re-execution of the same source)."""


class _SlaveMeta(ABCMeta):
    """Metaclass of FlexarmSlave: a class statement the pythonfmu wrapper re-executes gives back the class
    already defined (quirk 11, leak).

    On every fmi2Instantiate the 0.7.0 wrapper compiles the slave module's source and executes it with the
    module's dict as globals and a fresh dict as locals, then takes the class from the *module* (not from
    that run). While looking for the class it never releases ``list(cls.__mro__)`` (nor the reprs) of each
    class bound in that run, so the class the run creates stays alive forever, with its functions and code
    objects: 7-30 KiB per instantiation (a bare pythonfmu slave leaks the same way). Here a class statement
    executed that way (globals = the module's dict, separate locals) whose body matches the class the module
    already holds (same names, same code) returns that class instead of building a copy; the body's new
    functions are freed. The wrapper also releases its borrowed reference to the module dict once per
    instantiation (balanced today by the leaked functions, which hold the dict as ``__globals__``), so the
    reuse adds that reference back (one ``Py_IncRef``; should pythonfmu stop the release, the dict merely
    keeps one reference too many per instantiation, which costs nothing).
    """

    def __new__(mcls, name, bases, namespace, **kwargs):
        old = _reexecuted_class(mcls, name, bases, namespace)
        if old is not None:
            return old
        cls = super().__new__(mcls, name, bases, namespace, **kwargs)
        _NAMESPACE_KEYS[cls] = frozenset(k for k in namespace if k != "__classcell__")
        return cls


def _reexecuted_class(mcls, name: str, bases: tuple, namespace: dict):
    """The class to give back for a re-executed class statement (see _SlaveMeta), else None."""
    try:
        frame = sys._getframe(2)  # the class statement's frame (_SlaveMeta.__new__ -> here)
    except ValueError:  # pragma: no cover
        return None
    module = sys.modules.get(namespace.get("__module__"))
    if module is None or frame.f_globals is not vars(module) or frame.f_code.co_name != "<module>" \
            or frame.f_locals is frame.f_globals:
        return None  # an import, or a class statement in a function or class body: build the class
    old = vars(module).get(name)
    keys = _NAMESPACE_KEYS.get(old) if isinstance(old, mcls) else None
    if keys is None or old.__qualname__ != namespace.get("__qualname__") or old.__bases__ != bases \
            or keys != frozenset(k for k in namespace if k != "__classcell__"):
        return None
    cell = namespace.get("__classcell__")
    if cell is not None:
        cell.cell_contents = old  # zero-argument super() in the discarded functions (and __build_class__'s check)
    if not all(_same_member(namespace[k], vars(old).get(k)) for k in keys if k != "__qualname__"):
        if cell is not None:
            del cell.cell_contents
        return None
    try:
        incref = ctypes.pythonapi.Py_IncRef
        incref.argtypes = [ctypes.py_object]
        incref.restype = None
        incref(vars(module))
    except Exception:  # pragma: no cover - no usable libpython symbol table: build the class (leaks, as before)
        if cell is not None:
            del cell.cell_contents
        return None
    return old


def _drop_repeated_path(entry: str | None) -> None:
    """The wrapper inserts the resources folder at sys.path[0] on every instantiation (quirk 10): keep the
    first occurrence only (later duplicates are never reached first, so imports resolve the same)."""
    if entry and sys.path and sys.path[0] == entry:
        sys.path[1:] = [p for p in sys.path[1:] if p != entry]


_EXIT_CALLS: dict[str, bool] = {}
"""FMU shared library path -> whether its exit call is registered (quirk 15)."""


def _release_wrapper_state_at_exit(resources: str | None) -> None:
    """Quirk 15: call the wrapper's ``finalizePythonInterpreter`` of this FMU's library from Python's atexit,
    once per loaded library, so the process exit does not run it on freed memory.

    The 0.7.0 library keeps a static shared pointer to its interpreter state; at process exit the C++
    static destructors free that state first, then the library's ELF destructor resets the (destroyed)
    pointer again: a use-after-free (valgrind: "invalid read ... 8 bytes inside a block of size 128 freed",
    a bare pythonfmu FMU too), which now and then corrupts the heap (glibc "corrupted double-linked list",
    exit status 134 after all output). Called while Python runs, the reset is a legitimate one (in a Python
    host the state owns no interpreter: it only joins its finished thread), and both exit-time calls then
    find an empty pointer. Only for libraries of PythonFMU 0.7.0 (the generationTool of the FMU's
    modelDescription.xml) on Linux; anything unexpected skips it (the exit then behaves as before).
    """
    if not resources or not sys.platform.startswith("linux"):
        return
    root = os.path.dirname(os.path.normpath(resources))
    lib_dir = os.path.join(root, "binaries", "linux64")
    try:
        libs = [f for f in os.listdir(lib_dir) if f.endswith(".so")]
    except OSError:
        return
    if len(libs) != 1:
        return
    path = os.path.join(lib_dir, libs[0])
    if path in _EXIT_CALLS:
        return
    _EXIT_CALLS[path] = False
    try:
        import xml.etree.ElementTree as ET

        if ET.parse(os.path.join(root, "modelDescription.xml")).getroot().get("generationTool") != "PythonFMU 0.7.0":
            return
        release = ctypes.CDLL(path).finalizePythonInterpreter  # the library already loaded by the host
        release.argtypes, release.restype = [], None
    except Exception:  # no such file or symbol: leave the exit as it is
        return
    atexit.register(release)
    _EXIT_CALLS[path] = True


def _fmi_callback(func: Callable) -> Callable:
    """Wrap a method the C++ wrapper calls: any exception is logged, then raised as FmuFatalError."""

    @functools.wraps(func)
    def wrapper(self, *args):
        try:
            return func(self, *args)
        except FmuFatalError:
            raise
        except Exception as exc:
            self._fatal(f"{func.__name__}: {_describe(exc)}")

    return wrapper


def _resource_dir(resources: str | None) -> str | None:
    """The resources folder as a plain path, whatever URI form the host passed (quirk 10)."""
    if not resources:
        return None
    if resources.startswith("file:"):
        resources = unquote(urlparse(resources).path)
    return resources


def _read_config(resources: str | None) -> dict:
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


_SEEN_SOURCES: dict[tuple[str, str], dict[str, str | None]] = {}
"""(top-level module, folder it was loaded from) -> sha256 per file, as first seen in this process."""


def _extend_package_path(module, folder: str) -> None:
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
    of packages of the same name that this process imported from elsewhere (quirk 9).

    Call it at the top of a slave script, before importing plant/ or controllers/: the process may hold
    ``controllers`` from another FMU's extraction that fmpy.simulate_fmu has deleted since, and a module
    that FMU never imported (``controllers.ced_controller``) would then not be found. Idempotent.
    """
    folder = os.path.dirname(os.path.realpath(slave_file))
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        module = sys.modules.get(name)
        if module is not None and os.path.isfile(os.path.join(folder, name, "__init__.py")):
            _extend_package_path(module, os.path.join(folder, name))


def _is_inside(path: str | os.PathLike, folder: str | os.PathLike) -> bool:
    try:
        Path(os.path.realpath(path)).relative_to(os.path.realpath(folder))
        return True
    except ValueError:
        return False


# ---------------------------------------------------------------------------------------------
# state encoding: no pickle (a state blob may come from anywhere), exact for floats and arrays
# ---------------------------------------------------------------------------------------------
_STATE_MAGIC = b"FLXS1"


def _check_state_value(name: str, value: Any) -> None:
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biuf":
            raise TypeError(f"state '{name}': arrays must be numeric, not dtype {value.dtype}")
    elif not (value is None or isinstance(value, (bool, int, float, str, np.generic))):
        raise TypeError(f"state '{name}': {type(value).__name__} cannot be saved; use numpy arrays "
                        "or scalars")


def _copy_value(value: Any) -> Any:
    return value.copy() if isinstance(value, np.ndarray) else value


def encode_state(state: Mapping[str, Any]) -> bytes:
    """Serialise a state dict of scalars and numeric arrays; floats round-trip bit for bit."""
    items: dict[str, Any] = {}
    blobs: list[bytes] = []
    offset = 0
    for name, value in state.items():
        _check_state_value(name, value)
        if isinstance(value, np.ndarray):
            raw = np.ascontiguousarray(value).tobytes()
            items[name] = {"t": "array", "dtype": value.dtype.str, "shape": list(value.shape),
                           "offset": offset, "nbytes": len(raw)}
            blobs.append(raw)
            offset += len(raw)
        elif value is None:
            items[name] = {"t": "none"}
        elif isinstance(value, (bool, np.bool_)):
            items[name] = {"t": "bool", "v": bool(value)}
        elif isinstance(value, (int, np.integer)):
            items[name] = {"t": "int", "v": int(value)}
        elif isinstance(value, (float, np.floating)):
            items[name] = {"t": "float", "v": float(value).hex()}
        else:
            items[name] = {"t": "str", "v": str(value)}
    header = json.dumps(items, separators=(",", ":")).encode("utf-8")
    return _STATE_MAGIC + struct.pack("<Q", len(header)) + header + b"".join(blobs)


def decode_state(data: bytes) -> dict[str, Any]:
    """Inverse of encode_state."""
    data = bytes(data)
    if not data.startswith(_STATE_MAGIC):
        raise ValueError("not a flexarm FMU state (bad magic)")
    n = len(_STATE_MAGIC)
    (hlen,) = struct.unpack("<Q", data[n:n + 8])
    items = json.loads(data[n + 8:n + 8 + hlen].decode("utf-8"))
    body = memoryview(data)[n + 8 + hlen:]
    state: dict[str, Any] = {}
    for name, spec in items.items():
        t = spec["t"]
        if t == "array":
            raw = body[spec["offset"]:spec["offset"] + spec["nbytes"]]
            state[name] = np.frombuffer(raw, dtype=np.dtype(spec["dtype"])).reshape(spec["shape"]).copy()
        elif t == "none":
            state[name] = None
        elif t == "bool":
            state[name] = bool(spec["v"])
        elif t == "int":
            state[name] = int(spec["v"])
        elif t == "float":
            state[name] = float.fromhex(spec["v"])
        elif t == "str":
            state[name] = str(spec["v"])
        else:
            raise ValueError(f"unknown state item type {t!r} for '{name}'")
    return state


_RUNTIME_ATTRS = frozenset({"_hot", "_trial_stale"})
"""Bookkeeping attributes the base class adds after __init__ (neither variables nor state)."""

_ndarray = np.ndarray
_isfinite = math.isfinite
_sum = np.add.reduce


class _HotPath:
    """What do_step, get_real and set_real need per call, built once from the declarations.

    Every vector variable's storage is a view of one float buffer, laid out as [inputs | parameters |
    outputs and locals] (group by group, elements in order), so the per-step work is a few operations on
    that buffer instead of one Python call per scalar: the non-finite input check is one reduction over
    the inputs, the rollback snapshot one copy, a getReal one gather and a setReal of inputs one scatter
    (plans cached per value-reference list). Scalar variables stay plain float attributes. A slave that
    rebinds a vector variable (``self.y = array``) instead of writing into it is repaired by ``sync``
    after each hook (the value is copied into the buffer and the view put back).
    """

    __slots__ = ("buf", "inputs", "scalar_inputs", "views", "out_views", "after_idx", "after_others",
                 "after_names", "after_contiguous", "scratch", "scalar_names", "state_names", "capture_plan", "get_plans", "set_plans",
                 "vr_slot")

    def __init__(self, slave: "FlexarmSlave"):
        d = slave.__dict__
        groups = list(slave._groups.values())
        sections = (("input",), ("parameter",), ("output", "local"))
        vectors = [g for sec in sections for g in groups if g.causality in sec and g.size is not None]
        total = sum(g.size for g in vectors)
        buf = np.zeros(total + 1)  # the last slot stands in for scalars in a gather (see get_plan)
        spans: dict[str, tuple[int, int]] = {}
        views: list[tuple[str, np.ndarray]] = []
        pos = 0
        for g in vectors:
            a, b = pos, pos + g.size
            buf[a:b] = np.asarray(d[g.name], dtype=float).reshape(-1)
            view = buf[a:b]
            d[g.name] = view  # storage becomes a view of the buffer (values unchanged)
            spans[g.name] = (a, b)
            views.append((g.name, view))
            pos = b
        self.buf = buf
        self.scratch = total
        n_in = sum(g.size for g in vectors if g.causality == "input")
        self.inputs = buf[:n_in] if n_in else None
        self.scalar_inputs = [g.name for g in groups if g.causality == "input" and g.size is None]
        self.views = views
        self.out_views = [(n, v) for n, v in views if slave._groups[n].causality in ("output", "local")]
        # the after-step check: vector parts in one gather, the rest (states, scalars) one by one
        self.after_names = list(slave._checked_after_step())
        idx = [i for n in self.after_names if n in spans for i in range(*spans[n])]
        self.after_contiguous = bool(idx) and idx == list(range(idx[0], idx[-1] + 1))
        if self.after_contiguous:  # every output and local: a view of the buffer's last section
            self.after_idx = buf[idx[0]:idx[-1] + 1]
        else:  # a subset: gathered by position
            self.after_idx = np.asarray(idx, dtype=np.intp) if idx else None
        self.after_others = [n for n in self.after_names if n not in spans]
        # the rollback snapshot, in the order (and with the keys) of FlexarmSlave._capture
        names = slave._names("input", "parameter", "output", "local", states=True)
        self.scalar_names = [n for n in names if n in slave._groups and n not in spans]
        self.state_names = [n for n in names if n not in slave._groups]
        sc = {n: k for k, n in enumerate(self.scalar_names)}
        st = {n: k for k, n in enumerate(self.state_names)}
        self.capture_plan = [(n, "v", spans[n]) if n in spans else (n, "s", sc[n]) if n in sc else (n, "t", st[n])
                             for n in names]
        # value reference -> (group, element index or None, buffer position or -1)
        vr_of = {v.name: vr for vr, v in slave.vars.items()}
        slot: dict[int, tuple[_Group, int | None, int]] = {}
        for g in groups:
            if g.size is None:
                slot[vr_of[g.name]] = (g, None, -1)
            else:
                a = spans.get(g.name, (None,))[0]
                for i, elem in enumerate(g.element_names()):
                    slot[vr_of[elem]] = (g, i, a + i)
        self.vr_slot = slot
        self.get_plans: dict[tuple, Any] = {}
        self.set_plans: dict[tuple, Any] = {}

    def sync(self, d: dict, views) -> None:
        """Put the buffer views back where a hook rebound a vector variable (copying its value in)."""
        for name, view in views:
            value = d[name]
            if value is not view:
                view[...] = value
                d[name] = view

    def get_plan(self, vrs: tuple):
        """(positions, [(k, scalar name)], reads a feedthrough output) for a getReal, or False."""
        slot = self.vr_slot
        idx, scalars, ft = [], [], False
        for k, vr in enumerate(vrs):
            entry = slot.get(vr)
            if entry is None:
                return False  # not ours: the generic path raises the proper error
            g, i, p = entry
            ft = ft or bool(g.depends_on)
            if i is None:
                scalars.append((k, g.name))
                idx.append(self.scratch)
            else:
                idx.append(p)
        return np.asarray(idx, dtype=np.intp), scalars, ft

    def set_plan(self, vrs: tuple):
        """(positions, [(k, scalar name)]) for a setReal of inputs only (no repeats), or False."""
        if len(set(vrs)) != len(vrs):
            return False
        slot = self.vr_slot
        idx, ks, scalars = [], [], []
        for k, vr in enumerate(vrs):
            entry = slot.get(vr)
            if entry is None or entry[0].causality != "input":
                return False  # parameters, outputs and foreign references take the generic path
            g, i, p = entry
            if i is None:
                scalars.append((k, g.name))
            else:
                idx.append(p)
                ks.append(k)
        if len(ks) == len(vrs):
            return np.asarray(idx, dtype=np.intp), None, scalars
        return np.asarray(idx, dtype=np.intp), np.asarray(ks, dtype=np.intp), scalars


class FlexarmSlave(Fmi2Slave, metaclass=_SlaveMeta):
    """Base of every flexarm FMU slave. Subclasses declare variables, then override the hooks
    ``validate_parameters``, ``initialize``, ``step`` and, for direct feedthrough, ``update_outputs``."""

    author = "flexarm"
    license = "MIT"
    can_save_state: ClassVar[bool] = True
    """Declare canGetAndSetFMUstate/canSerializeFMUstate (the state is complete by construction)."""
    step_failure_status: ClassVar[Fmi2Status] = Fmi2Status.discard
    """What a failed do_step reports: discard (state rolled back, recoverable) or fatal."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._held_log: list[tuple] | None = []  # messages logged before the first callback (quirk 16)
        self._in_fmu = "logger" in kwargs  # only the C++ wrapper passes a logger
        self.resources = _resource_dir(self.resources)
        self._config = _read_config(self.resources)
        if self._config.get("model_name"):
            self.modelName = self._config["model_name"]
        self._start_overrides: dict[str, Any] = dict(self._config.get("start_values", {}))
        self.settings: dict[str, Any] = dict(self._config.get("settings", {}))
        """Build-time configuration of a generic slave (``build_fmu(settings=...)``)."""
        self._used_overrides: set[str] = set()
        self._groups: dict[str, _Group] = {}
        self._state_names: list[str] = []
        self._constant_names: list[str] = []
        self._feedthrough: list[str] = []
        self._initialized = False
        self._params_dirty = False
        self._outputs_stale = False
        self._current_time = 0.0
        self._name_cache: dict[tuple, list[str]] = {}
        if self._in_fmu:
            _drop_repeated_path(kwargs.get("resources"))
            _release_wrapper_state_at_exit(self.resources)
            self._check_origins()
        self._base_attrs = frozenset(self.__dict__) | {"_base_attrs"}

    # ------------------------------------------------------------------ declarations
    def add_input(self, name: str, *, unit: str | Sequence[str], description: str | Sequence[str], start: Any = 0.0,
                  size: int | None = None, variability: str = "continuous",
                  min: float | None = None, max: float | None = None):
        """Declare an input (continuous by default); returns its storage (float or array)."""
        return self._declare(name, "input", variability, None, size, unit, description, start, min, max)

    def add_parameter(self, name: str, *, unit: str | Sequence[str], description: str | Sequence[str], start: Any,
                      size: int | None = None, variability: str = "fixed",
                      min: float | None = None, max: float | None = None):
        """Declare a parameter (fixed or tunable) with its start value; checked at initialization."""
        if variability not in ("fixed", "tunable"):
            raise ValueError(f"parameter '{name}': variability must be fixed or tunable")
        return self._declare(name, "parameter", variability, None, size, unit, description, start, min, max)

    def add_output(self, name: str, *, unit: str | Sequence[str], description: str | Sequence[str], start: Any = 0.0,
                   size: int | None = None, initial: str = "exact",
                   depends_on: Iterable[str] | Mapping[str, str] = (), elementwise: bool = False,
                   variability: str = "continuous"):
        """Declare an output. ``depends_on`` names the inputs (whole or ``name[i]``) it depends on
        directly at the same communication point (default none: a state-like output); a mapping
        gives the dependenciesKind per input (default "dependent"; "fixed" for a linear dependence
        through fixed parameters...). ``elementwise``: element i depends only on element i of each
        named vector input. Outputs with dependencies are recomputed by ``update_outputs`` when read
        after an input changed."""
        if initial not in ("exact", "calculated", "approx"):
            raise ValueError(f"output '{name}': initial must be exact, calculated or approx")
        deps = dict(depends_on) if isinstance(depends_on, Mapping) else {d: "dependent" for d in depends_on}
        for dep, kind in deps.items():
            if kind not in _DEPENDENCY_KINDS:
                raise ValueError(f"output '{name}': dependenciesKind {kind!r} for '{dep}' is not one of "
                                 f"{sorted(_DEPENDENCY_KINDS)}")
        value = self._declare(name, "output", variability, initial, size, unit, description,
                              0.0 if start is None else start, None, None, deps)
        self._groups[name].elementwise = bool(elementwise)
        if deps:
            self._feedthrough.append(name)
        return value

    def add_local(self, name: str, *, unit: str | Sequence[str], description: str | Sequence[str], start: Any = 0.0,
                  size: int | None = None, variability: str = "continuous"):
        """Declare a local (diagnostic) variable, readable by tools, initial="calculated"."""
        return self._declare(name, "local", variability, "calculated", size, unit, description, start,
                             None, None)

    def add_state(self, name: str, value: Any):
        """Declare an internal attribute (integrator state, estimator, hold buffer...) that is part of
        the FMU state: saved, restored and rolled back. Numeric arrays or scalars only."""
        self._check_new_name(name)
        value = np.array(value) if isinstance(value, (list, tuple)) else value
        _check_state_value(name, value)
        setattr(self, name, value)
        self._state_names.append(name)
        self.__dict__.pop("_hot", None)  # the hot path is rebuilt from the new declarations
        return value

    def add_constant(self, name: str, value: Any):
        """Declare an attribute that never changes after __init__ (model description, tables), so it
        is neither saved nor reported by ``uncovered_attributes``."""
        self._check_new_name(name)
        setattr(self, name, value)
        self._constant_names.append(name)
        return value

    def _check_new_name(self, name: str) -> None:
        if not name.isidentifier():
            raise ValueError(f"'{name}' is not a Python identifier")
        if name in self._groups or name in self._state_names or name in self._constant_names:
            raise ValueError(f"'{name}' is declared twice")
        if name in getattr(self, "_base_attrs", ()) or hasattr(type(self), name):
            raise ValueError(f"'{name}' clashes with an attribute of the slave class")

    def _declare(self, name, causality, variability, initial, size, unit, description, start,
                 minimum, maximum, depends_on=None):
        self._check_new_name(name)
        if name.startswith("_"):
            raise ValueError(f"FMU variable '{name}' must not start with '_'")
        if variability not in _VARIABILITY:
            raise ValueError(f"'{name}': unknown variability {variability!r}")
        if size is not None and (not isinstance(size, (int, np.integer)) or size < 1):
            raise ValueError(f"'{name}': size must be a positive integer or None")
        n = 1 if size is None else int(size)
        if not isinstance(unit, str):  # one unit per element (a vector of mixed coordinates)
            unit = [str(u) for u in unit]
            if len(unit) != n:
                raise ValueError(f"'{name}': {len(unit)} units for {n} elements")
            if len(set(unit)) == 1:
                unit = unit[0]
        for u in ([unit] if isinstance(unit, str) else unit):
            if u not in UNITS:
                raise ValueError(f"'{name}': unit {u!r} is not in fmus.base.UNITS")
        if isinstance(description, str):
            descriptions = [description] * n
        else:
            descriptions = list(description)
            if len(descriptions) != n:
                raise ValueError(f"'{name}': {len(descriptions)} descriptions for {n} elements")
        if not all(isinstance(d, str) and d.strip() for d in descriptions):
            raise ValueError(f"'{name}': every variable needs a description")
        group = _Group(name, None if size is None else n, causality, variability, initial, unit,
                       descriptions, minimum, maximum, depends_on)
        value = self._start_value(group, start)
        setattr(self, name, value)
        self._groups[name] = group
        self._register_group(group)
        self.__dict__.pop("_hot", None)  # the hot path is rebuilt from the new declarations
        return value

    def _start_value(self, group: _Group, start: Any):
        name = group.name
        if name in self._start_overrides:
            start = self._start_overrides[name]
            self._used_overrides.add(name)
        if group.size is None:
            return float(start)
        arr = np.array(np.broadcast_to(np.asarray(start, dtype=float), (group.size,)), dtype=float)
        for i, elem in enumerate(group.element_names()):
            if elem in self._start_overrides:
                arr[i] = float(self._start_overrides[elem])
                self._used_overrides.add(elem)
        return arr

    def _register_group(self, g: _Group) -> None:
        name = g.name
        index: list[int | None] = [None] if g.size is None else list(range(g.size))
        for elem, i, desc in zip(g.element_names(), index, g.descriptions):
            getter = self._make_getter(name, i, bool(g.depends_on))
            setter = self._make_setter(g, i)
            start = None if g.initial == "calculated" else 0.0  # the real start is read back in to_xml
            self.register_variable(Real(
                elem, start=start, causality=_CAUSALITY[g.causality],
                variability=_VARIABILITY[g.variability],
                initial=_INITIAL[g.initial] if g.initial else None,
                description=desc, getter=getter, setter=setter))

    def _make_getter(self, name: str, i: int | None, feedthrough: bool):
        g = self._groups[name]
        if g.causality in ("output", "local") and g.initial in ("calculated", "approx"):
            def initial_unknown():  # FMI 2.0: InitialUnknowns are computable in Initialization Mode
                if not self._initialized:
                    self._trial_initialize()
                    value = getattr(self, name)
                    return value if i is None else value[i]
                if feedthrough:
                    return self._read_feedthrough(name, i)
                value = getattr(self, name)
                return value if i is None else value[i]
            return initial_unknown
        if feedthrough:
            return lambda: self._read_feedthrough(name, i)
        if i is None:
            return lambda: getattr(self, name)
        return lambda: getattr(self, name)[i]

    def _make_setter(self, g: _Group, i: int | None):
        name = g.name
        label = name if i is None else f"{name}[{i + 1}]"
        if g.causality in ("output", "local") or g.variability == "constant":
            def refuse(value):  # FMI forbids it; raising would be fmi2Fatal (quirk 1), so refuse softly
                self.log(f"{g.causality} '{label}' cannot be set; {value!r} ignored", Fmi2Status.error)
            return refuse

        def store(value):
            if i is None:
                setattr(self, name, float(value))
            else:
                getattr(self, name)[i] = value

        if g.causality == "input":
            def set_input(value):
                store(value)
                self._outputs_stale = True
                self._trial_stale = True
            return set_input

        fixed = g.variability == "fixed"

        def set_parameter(value):
            if fixed and self._initialized:
                self.log(f"fixed parameter '{label}' cannot change after initialization; "
                         f"{value!r} ignored", Fmi2Status.warning)
                return
            store(value)
            self._params_dirty = True
            self._outputs_stale = True
            self._trial_stale = True
        return set_parameter

    # ------------------------------------------------------------------ hooks for subclasses
    def validate_parameters(self) -> None:
        """Raise ParameterError (or any ValueError naming the parameter) for an invalid parameter."""

    def initialize(self) -> None:
        """Set the internal state and outputs from validated parameters (end of initialization)."""

    def step(self, current_time: float, step_size: float) -> bool | None:
        """Advance the internal state over [t, t+h] with inputs held, set the outputs at t+h.
        Return False (after logging why) to discard the step."""
        raise NotImplementedError

    def update_outputs(self) -> None:
        """Recompute the direct-feedthrough outputs (those declared with depends_on) from the
        current state and inputs. Called after initialize, after each step, and when such an
        output is read after an input changed."""

    def parameters_changed(self) -> None:
        """Tunable parameters changed between steps and passed validation."""

    # ------------------------------------------------------------------ helpers for subclasses
    def require_positive(self, *names: str) -> None:
        """ParameterError naming the first element of the given parameters that is not > 0."""
        for name in names:
            self._require(name, lambda v: v > 0, "must be > 0")

    def require_nonnegative(self, *names: str) -> None:
        for name in names:
            self._require(name, lambda v: v >= 0, "must be >= 0")

    def _require(self, name: str, ok: Callable[[np.ndarray], np.ndarray], reason: str) -> None:
        g = self._groups[name]
        values = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
        bad = np.flatnonzero(~ok(values))
        if bad.size:
            i = int(bad[0])
            raise ParameterError(g.element_names()[i], float(values[i]), reason)

    def log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    def log_warning(self, message: str) -> None:
        self.log(message, Fmi2Status.warning)

    def uncovered_attributes(self) -> list[str]:
        """Instance attributes that are neither variables, declared state nor declared constants:
        each one is a piece of state that save/restore and rollback would silently miss."""
        known = (self._base_attrs | set(self._groups) | set(self._state_names) | set(self._constant_names)
                 | _RUNTIME_ATTRS)
        return sorted(k for k in self.__dict__ if k not in known)

    # ------------------------------------------------------------------ failure paths
    def _fatal(self, message: str):
        """Log, make the wrapper's double release harmless, raise: the master gets fmi2Fatal."""
        self.log(message, Fmi2Status.error)
        if self._in_fmu:
            _compensate_wrapper_release(self)
        raise FmuFatalError(message)

    def _step_failed(self, t: float, h: float, reason: str, snapshot: dict | None) -> bool:
        """Roll back, log 'do_step(t=..., h=...): reason', report Discard (or Fatal, by policy)."""
        if snapshot is not None:
            self._restore(self._expand(snapshot) if isinstance(snapshot, tuple) else snapshot)
        message = f"do_step(t={t:.9g}, h={h:.9g}): {reason}"
        if self.step_failure_status >= Fmi2Status.fatal:
            self._fatal(message)
        self.log(message, Fmi2Status.error)
        return False

    # ------------------------------------------------------------------ checks
    def _first_nonfinite(self, names: Iterable[str]) -> tuple[str, Any] | None:
        for name in names:
            value = getattr(self, name)
            if isinstance(value, np.ndarray):
                if value.dtype.kind == "f" and not np.isfinite(value).all():
                    flat = np.flatnonzero(~np.isfinite(value))[0]
                    if name in self._groups:
                        return self._groups[name].element_names()[int(flat)], float(value.flat[flat])
                    idx = np.unravel_index(flat, value.shape)
                    return f"{name}{list(map(int, idx))}", float(value.flat[flat])
            elif isinstance(value, float) and not math.isfinite(value):
                return name, value
        return None

    def _names(self, *causalities: str, states: bool = False) -> list[str]:
        """Declared names by causality (plus the declared state), cached: do_step asks every step."""
        key = (len(self._groups), len(self._state_names), causalities, states)
        names = self._name_cache.get(key)
        if names is None:  # declarations only ever grow, so the sizes identify them
            names = [g.name for g in self._groups.values() if g.causality in causalities]
            names += self._state_names if states else []
            self._name_cache[key] = names
        return names

    def _checked_after_step(self) -> list[str]:
        return self._names("output", "local", states=True)

    def _parameter_problem(self) -> str | None:
        bad = self._first_nonfinite(self._names("parameter", "input"))
        if bad:
            kind = self._groups[bad[0].split("[")[0]].causality
            return f"{kind} '{bad[0]}' is {bad[1]} (not finite)"
        for g in self._groups.values():
            if g.minimum is None and g.maximum is None:
                continue
            values = np.atleast_1d(getattr(self, g.name)).astype(float).tolist()
            for elem, v in zip(g.element_names(), values):
                if g.minimum is not None and v < g.minimum:
                    return f"{g.causality} '{elem}' = {v!r} is below its minimum {g.minimum!r}"
                if g.maximum is not None and v > g.maximum:
                    return f"{g.causality} '{elem}' = {v!r} is above its maximum {g.maximum!r}"
        try:
            self.validate_parameters()
        except ValueError as exc:
            return f"invalid parameter: {exc}"
        return None

    # ------------------------------------------------------------------ FMI callbacks
    enter_initialization_mode = _fmi_callback(Fmi2Slave.enter_initialization_mode)
    terminate = _fmi_callback(Fmi2Slave.terminate)
    @_fmi_callback
    def get_real(self, vrs):
        if not self._initialized:  # initialization mode: per-variable getters (trial initialization)
            return Fmi2Slave.get_real(self, vrs)
        hot = self.__dict__.get("_hot") or self._build_hot()
        key = tuple(vrs)
        plan = hot.get_plans.get(key)
        if plan is None:
            plan = hot.get_plans[key] = hot.get_plan(key)
        if plan is False:
            return Fmi2Slave.get_real(self, vrs)
        idx, scalars, ft = plan
        if ft and self._outputs_stale:
            self._refresh_feedthrough()
        out = hot.buf[idx].tolist()
        if scalars:
            d = self.__dict__
            for k, name in scalars:
                out[k] = float(d[name])
        return out

    get_integer = _fmi_callback(Fmi2Slave.get_integer)
    get_boolean = _fmi_callback(Fmi2Slave.get_boolean)
    get_string = _fmi_callback(Fmi2Slave.get_string)
    @_fmi_callback
    def set_real(self, vrs, values):
        hot = self.__dict__.get("_hot")
        if hot is None:
            if not self._initialized:  # declarations may still grow (builder): per-variable setters
                return Fmi2Slave.set_real(self, vrs, values)
            hot = self._build_hot()
        key = tuple(vrs)
        plan = hot.set_plans.get(key)
        if plan is None:
            plan = hot.set_plans[key] = hot.set_plan(key)
        if plan is False or len(values) != len(key):
            return Fmi2Slave.set_real(self, vrs, values)
        idx, ks, scalars = plan
        if ks is None:
            hot.buf[idx] = values
        else:
            if len(ks):
                hot.buf[idx] = np.asarray(values, dtype=float)[ks]
            d = self.__dict__
            for k, name in scalars:
                d[name] = float(values[k])
        self._outputs_stale = True
        self._trial_stale = True

    set_integer = _fmi_callback(Fmi2Slave.set_integer)
    set_boolean = _fmi_callback(Fmi2Slave.set_boolean)
    set_string = _fmi_callback(Fmi2Slave.set_string)

    @_fmi_callback
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._release_held_log()
        self._current_time = float(start_time)

    @_fmi_callback
    def enter_initialization_mode(self):
        self._release_held_log()  # a host that skipped fmi2SetupExperiment

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug=None):
        """pythonfmu's ``log``, except that messages logged while the instance is being built (``__init__``,
        at fmi2Instantiate or fmi2Reset) are held until its first callback (quirk 16)."""
        held = self.__dict__.get("_held_log")
        if held is not None:
            held.append((msg, status, category))
        else:
            super().log(msg, status, category)

    def _release_held_log(self) -> None:
        held = self.__dict__.get("_held_log")
        self._held_log = None
        for msg, status, category in held or ():
            super().log(msg, status, category)

    def _trial_initialize(self):
        if not getattr(self, "_trial_stale", True):
            return
        self._trial_stale = False
        if self._parameter_problem():
            return
        try:
            self.initialize()
            self.update_outputs()
        except Exception:
            # A trial only: the same failure is reported, with its message, by exit_initialization_mode.
            pass

    @_fmi_callback
    def exit_initialization_mode(self):
        problem = self._parameter_problem()
        if problem:
            self._fatal(f"exit_initialization_mode: {problem}")
        try:
            self.initialize()
            self._initialized = True
            self._params_dirty = False
            self.update_outputs()
            self._outputs_stale = False
        except Exception as exc:
            self._fatal(f"exit_initialization_mode: initialize failed: {_describe(exc)}")
        bad = self._first_nonfinite(self._checked_after_step())
        if bad:
            self._fatal(f"exit_initialization_mode: '{bad[0]}' is {bad[1]} after initialization")

    def do_step(self, current_time: float, step_size: float) -> bool:
        snapshot = None
        try:
            if not (math.isfinite(step_size) and step_size > 0.0):
                return self._step_failed(current_time, step_size,
                                         "communication step size must be finite and > 0", None)
            hot = self.__dict__.get("_hot") or self._build_hot()
            d = self.__dict__
            # one reduction over every vector input (NaN or inf make the sum non-finite; an overflowing
            # sum of finite values only costs the per-variable pass, which then finds nothing)
            inputs = hot.inputs
            if ((inputs is not None and not _isfinite(_sum(inputs)))
                    or (hot.scalar_inputs and not all(_isfinite(d[n]) for n in hot.scalar_inputs))):
                bad = self._first_nonfinite(self._names("input"))
                if bad:
                    return self._step_failed(current_time, step_size, f"input '{bad[0]}' is {bad[1]} (not "
                                             "finite); step rejected, state unchanged", None)
            if self._params_dirty:
                problem = self._parameter_problem()
                if problem:
                    return self._step_failed(current_time, step_size,
                                             f"{problem}; step rejected, state unchanged", None)
                self.parameters_changed()
                self._params_dirty = False
            snapshot = self._snapshot(hot)
            with np.errstate(all="ignore"):  # overflow shows up as non-finite results, reported below
                accepted = self.step(current_time, step_size)
                if accepted is not False:
                    self.update_outputs()
            hot.sync(d, hot.out_views)
            if accepted is False:
                return self._step_failed(current_time, step_size,
                                         "step rejected by the model; state rolled back", snapshot)
            self._outputs_stale = False
            idx = hot.after_idx
            if ((idx is not None and not _isfinite(_sum(idx if hot.after_contiguous else hot.buf[idx])))
                    or (hot.after_others and self._first_nonfinite(hot.after_others))):
                bad = self._first_nonfinite(hot.after_names)
                if bad:
                    return self._step_failed(current_time, step_size, f"'{bad[0]}' became {bad[1]} (not "
                                             "finite); step rejected, state rolled back", snapshot)
            self._current_time = current_time + step_size
            return True
        except FmuFatalError:
            raise
        except Exception as exc:
            return self._step_failed(current_time, step_size,
                                     f"{_describe(exc)}; step rejected, state rolled back", snapshot)

    def _build_hot(self) -> _HotPath:
        hot = self.__dict__["_hot"] = _HotPath(self)
        return hot

    def _refresh_feedthrough(self) -> None:
        """Recompute the direct-feedthrough outputs after an input changed (NaN if that fails)."""
        self._outputs_stale = False
        try:
            self.update_outputs()
        except Exception as exc:
            self.log(f"update_outputs failed: {_describe(exc)}; outputs set to NaN", Fmi2Status.error)
            for out in self._feedthrough:
                value = getattr(self, out)
                if isinstance(value, np.ndarray):
                    value[...] = np.nan
                else:
                    setattr(self, out, math.nan)
        hot = self.__dict__.get("_hot")
        if hot is not None:
            hot.sync(self.__dict__, hot.out_views)

    def _read_feedthrough(self, name: str, i: int | None):
        if self._outputs_stale and self._initialized:
            self._refresh_feedthrough()
        value = getattr(self, name)
        return value if i is None else value[i]

    # ------------------------------------------------------------------ state
    _FLAGS = ("_initialized", "_params_dirty", "_outputs_stale", "_current_time")

    def _capture(self) -> dict[str, Any]:
        names = self._names("input", "parameter", "output", "local", states=True)
        state = {n: _copy_value(getattr(self, n)) for n in names}
        for flag in self._FLAGS:
            state[flag] = getattr(self, flag)
        return state

    def _restore(self, state: Mapping[str, Any]) -> None:
        for name, value in state.items():
            current = getattr(self, name, None)
            if (isinstance(current, np.ndarray) and isinstance(value, np.ndarray)
                    and current.shape == value.shape and current.dtype == value.dtype):
                current[...] = value
            else:
                setattr(self, name, _copy_value(value))
        hot = self.__dict__.get("_hot")
        if hot is not None:
            hot.sync(self.__dict__, hot.views)

    def _snapshot(self, hot: _HotPath) -> tuple:
        """What _capture holds, taken cheaply for the rollback of one step (see _expand)."""
        d = self.__dict__
        states = [d[n] for n in hot.state_names]
        return (hot.buf.copy(), [d[n] for n in hot.scalar_names],
                [v.copy() if isinstance(v, _ndarray) else v for v in states],
                (self._initialized, self._params_dirty, self._outputs_stale, self._current_time))

    def _expand(self, snapshot: tuple) -> dict[str, Any]:
        """A rollback snapshot as the dict _capture returns (same keys, same order)."""
        buf, scalars, states, flags = snapshot
        out: dict[str, Any] = {}
        for name, kind, where in self.__dict__["_hot"].capture_plan:
            if kind == "v":
                out[name] = buf[where[0]:where[1]]
            elif kind == "s":
                out[name] = scalars[where]
            else:
                out[name] = states[where]
        out.update(zip(self._FLAGS, flags))
        return out

    @_fmi_callback
    def _get_fmu_state(self):
        if not self.can_save_state:
            raise RuntimeError("this FMU does not declare canGetAndSetFMUstate")
        state = self._capture()
        state["__model__"] = type(self).__name__
        return state

    @_fmi_callback
    def _set_fmu_state(self, state):
        if not isinstance(state, dict):
            raise TypeError(f"FMU state must be a dict, got {type(state).__name__}")
        if "__error__" in state:
            raise ValueError(state["__error__"])
        if state.get("__model__") != type(self).__name__:
            raise ValueError(f"state of model {state.get('__model__')!r} given to {type(self).__name__}")
        expected = set(self._capture())
        got = set(state) - {"__model__"}
        if got != expected:
            raise ValueError(f"state does not match this model: missing {sorted(expected - got)}, "
                             f"unexpected {sorted(got - expected)}")
        self._restore({k: v for k, v in state.items() if k != "__model__"})

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return encode_state(state)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        # Called on the class, so an exception could not be reported properly: defer it to
        # _set_fmu_state, which logs and fails with the reason.
        try:
            return decode_state(data)
        except Exception as exc:
            return {"__error__": f"cannot deserialize FMU state: {_describe(exc)}"}

    # ------------------------------------------------------------------ bundle / module checks
    def _check_origins(self) -> None:
        """Quirk 9: the slave module and every bundled package resolve by name, once per process.

        Fails (instantiation error) when the slave module in ``sys.modules`` was loaded from
        elsewhere with other source (a module name collision); warns when a bundled package was
        loaded from elsewhere and differs from the bundled copy. Identical copies are fine: the
        same FMU extracted twice (fmpy.simulate_fmu extracts afresh each call) shares one module.

        A bundled package already imported from elsewhere also gets this FMU's copy appended to its
        ``__path__``: its submodules not imported yet are then found even when the folder it was
        first imported from is gone (fmpy.simulate_fmu deletes its extraction after the run, and a
        later FMU may need a module of the package that the first one never imported).
        """
        module = type(self).__module__
        checks = [(module, {f"{module}.py": self._config.get("module_sha256")}, True)]
        checks += [(pkg, files, False) for pkg, files in self._config.get("packages", {}).items()]
        for name, files, is_slave in checks:
            origin = getattr(sys.modules.get(name), "__file__", None)
            if origin is None or not self.resources:
                continue
            folder = os.path.realpath(Path(origin).parent)
            key = (name, folder)
            if not is_slave:
                _extend_package_path(sys.modules[name], os.path.join(self.resources, name))
            if _is_inside(origin, self.resources):
                seen = _SEEN_SOURCES.setdefault(key, {})
                for rel, digest in files.items():  # what was loaded is what was bundled
                    seen.setdefault(rel, digest)
                continue
            seen = _SEEN_SOURCES.setdefault(key, {})
            for rel in files:  # per file: FMUs may bundle different files of one package
                if rel not in seen:
                    f = Path(folder) / rel
                    seen[rel] = hashlib.sha256(f.read_bytes()).hexdigest() if f.is_file() else None
            differing = [rel for rel, digest in files.items() if _SEEN_SOURCES[key].get(rel) != digest]
            if not differing:
                continue
            if is_slave:
                raise ImportError(
                    f"module name collision (pythonfmu issue #228): module '{name}' is already loaded "
                    f"from {origin} with other source, so this FMU's own copy in {self.resources} would "
                    "be ignored; rebuild one of the FMUs with a unique module name")
            self.log(f"package '{name}' was already imported in this process from {folder}, and "
                     f"{', '.join(differing[:5])}{' ...' if len(differing) > 5 else ''} differ(s) from the "
                     "copy bundled in this FMU; the already imported copy is used", Fmi2Status.warning)

    # ------------------------------------------------------------------ model description
    def to_xml(self, model_options: dict | None = None) -> Element:
        unknown = set(self._start_overrides) - self._used_overrides
        if unknown:
            raise ValueError(f"start_values name no variable of {type(self).__name__}: {sorted(unknown)}")
        problem = self._parameter_problem()
        if problem:
            raise ValueError(f"{type(self).__name__}: start values are invalid: {problem}")
        root = super().to_xml(model_options or {})

        cosim = root.find("CoSimulation")
        capability = "true" if self.can_save_state else "false"
        cosim.set("canGetAndSetFMUstate", capability)
        cosim.set("canSerializeFMUstate", capability)

        elements: list[tuple[str, _Group]] = []
        unit_of: dict[str, str] = {}
        for g in self._groups.values():
            elements.extend((e, g) for e in g.element_names())
            unit_of.update(zip(g.element_names(), g.units()))
        by_name = dict(elements)
        index = {}
        variables = root.find("ModelVariables")
        for position, sv in enumerate(variables, start=1):
            name = sv.get("name")
            index[name] = position
            g = by_name[name]
            real = sv.find("Real")
            real.set("unit", unit_of[name])
            if g.minimum is not None:
                real.set("min", f"{g.minimum:.16g}")
            if g.maximum is not None:
                real.set("max", f"{g.maximum:.16g}")
            if g.initial == "calculated" and "start" in real.attrib:
                del real.attrib["start"]

        used_units = sorted(set(unit_of.values()))
        if used_units:
            unit_defs = Element("UnitDefinitions")
            for unit in used_units:
                u = SubElement(unit_defs, "Unit", name=unit)
                SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
                for display, factor in DISPLAY_UNITS.get(unit, {}).items():
                    SubElement(u, "DisplayUnit", name=display, factor=f"{factor:.16g}")
            root.insert(list(root).index(cosim) + 1, unit_defs)

        old = root.find("ModelStructure")
        structure = Element("ModelStructure")
        root.insert(list(root).index(old), structure)
        root.remove(old)
        outputs = [(e, g) for e, g in elements if g.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for elem, g in outputs:
                deps, kinds = self._dependencies(g, g.element_names().index(elem), index)
                attrib = {"index": str(index[elem]), "dependencies": " ".join(deps)}
                if kinds:
                    attrib["dependenciesKind"] = " ".join(kinds)
                SubElement(node, "Unknown", attrib)
        initial_unknowns = [e for e, g in outputs if g.initial in ("calculated", "approx")]
        if initial_unknowns:
            node = SubElement(structure, "InitialUnknowns")
            for elem in initial_unknowns:  # no dependencies attribute: depends on all knowns
                SubElement(node, "Unknown", index=str(index[elem]))
        return root

    def _dependencies(self, g: _Group, k: int, index: Mapping[str, int]) -> tuple[list[str], list[str]]:
        """ModelStructure indices and kinds of the inputs that element k of output g depends on."""
        deps: list[tuple[int, str]] = []
        for dep, kind in (g.depends_on or {}).items():
            base = dep.split("[")[0]
            source = self._groups.get(base)
            if source is None or source.causality != "input":
                raise ValueError(f"output '{g.name}' depends on '{dep}', which is not an input")
            names = source.element_names() if dep == base else [dep]
            if g.elementwise and dep == base and source.size is not None:
                if source.size != (g.size or 1):
                    raise ValueError(f"output '{g.name}': elementwise dependence on '{dep}' "
                                     "needs equal sizes")
                names = [names[k]]
            for n in names:
                if n not in index:
                    raise ValueError(f"output '{g.name}' depends on unknown element '{n}'")
                deps.append((index[n], kind))
        deps.sort()
        return [str(i) for i, _ in deps], [k for _, k in deps]
