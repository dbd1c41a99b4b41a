"""The pythonfmu 0.7.0 repairs, in one module: each function names the quirk it works around
(docs/pythonfmu-quirks.md, ids Q1-Q19). Nothing here is specific to flexarm's models; a later pythonfmu that
fixes a quirk makes its repair a no-op (each docstring says how).
"""
from __future__ import annotations

import atexit
import ctypes
import functools
import os
import sys
import traceback
import types
import weakref
from abc import ABCMeta
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable
from urllib.parse import unquote, urlparse

from .errors import FmuFatalError

if TYPE_CHECKING:
    from .slave import FlexarmSlave

__all__ = ["describe", "fmi_callback", "compensate_wrapper_release", "SlaveMeta", "drop_repeated_path",
           "resource_dir", "release_wrapper_state_at_exit"]


def describe(exc: BaseException) -> str:
    """Exception type, message and the innermost frame, for one log line (Q2: the wrapper loses the text)."""
    tb = traceback.extract_tb(exc.__traceback__)
    where = f" (at {Path(tb[-1].filename).name}:{tb[-1].lineno} in {tb[-1].name})" if tb else ""
    return f"{type(exc).__name__}: {exc}{where}"



def fmi_callback(func: Callable) -> Callable:
    """Q1, Q2, Q17: wrap a method the C++ wrapper calls: any exception is logged (the wrapper would lose its
    text), then raised as FmuFatalError (which the wrapper reports as fmi2Fatal). After a fatal error every
    call is refused the same way (FMI 2.0: after fmi2Fatal only fmi2FreeInstance may follow), so an
    instance that failed does not go on working as if nothing happened."""

    @functools.wraps(func)
    def wrapper(self, *args):
        dead = self.__dict__.get("_dead")
        if dead is not None:
            self._fatal(f"{func.__name__}: refused: the instance failed earlier ({dead}); only "
                        "fmi2FreeInstance may follow")
        try:
            return func(self, *args)
        except FmuFatalError:
            raise
        except Exception as exc:
            self._fatal(f"{func.__name__}: {describe(exc)}")

    return wrapper



def compensate_wrapper_release(slave: "FlexarmSlave") -> None:
    """Balance the double release the pythonfmu 0.7.0 wrapper does after an exception (Q3)."""
    try:
        incref = ctypes.pythonapi.Py_IncRef
        incref.argtypes = [ctypes.py_object]
        incref.restype = None
        for obj in (slave, type(slave), slave.log_queue):
            incref(obj)
    except Exception:  # pragma: no cover - only without a usable libpython symbol table
        pass



# ---------------------------------------------------------------------------------------------
# instantiation: what the pythonfmu 0.7.0 wrapper's fmi2Instantiate leaves behind (Q10, Q11, Q15)
# ---------------------------------------------------------------------------------------------
def same_member(a: Any, b: Any) -> bool:
    """Whether two class-namespace values come from the same source: functions by code, defaults and
    closure; literals by value; anything else only if it is the very same object."""
    if a is b:
        return True
    if type(a) is not type(b):
        return False
    if isinstance(a, types.FunctionType):
        if a.__code__ != b.__code__ or not same_member(a.__defaults__, b.__defaults__) \
                or not same_member(a.__kwdefaults__, b.__kwdefaults__):
            return False
        ca, cb = a.__closure__ or (), b.__closure__ or ()
        try:
            return len(ca) == len(cb) and all(same_member(x.cell_contents, y.cell_contents) for x, y in zip(ca, cb))
        except ValueError:  # an empty cell
            return False
    if isinstance(a, (staticmethod, classmethod)):
        return same_member(a.__func__, b.__func__)
    if isinstance(a, property):
        return all(same_member(getattr(a, f), getattr(b, f)) for f in ("fget", "fset", "fdel"))
    if isinstance(a, tuple):
        return len(a) == len(b) and all(map(same_member, a, b))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_member(a[k], b[k]) for k in a)
    if isinstance(a, (str, bytes, int, float, complex)):
        return a == b
    return False


NAMESPACE_KEYS: "weakref.WeakKeyDictionary[type, frozenset]" = weakref.WeakKeyDictionary()
"""Slave class -> the names its class body defined (to tell a re-execution of the same source)."""


class SlaveMeta(ABCMeta):
    """Metaclass of FlexarmSlave: a class statement the pythonfmu wrapper re-executes gives back the class
    already defined (Q11, leak).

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
        old = reexecuted_class(mcls, name, bases, namespace)
        if old is not None:
            return old
        cls = super().__new__(mcls, name, bases, namespace, **kwargs)
        NAMESPACE_KEYS[cls] = frozenset(k for k in namespace if k != "__classcell__")
        return cls


def reexecuted_class(mcls, name: str, bases: tuple, namespace: dict):
    """The class to give back for a re-executed class statement (see SlaveMeta), else None."""
    try:
        frame = sys._getframe(2)  # the class statement's frame (SlaveMeta.__new__ -> here)
    except ValueError:  # pragma: no cover
        return None
    module = sys.modules.get(namespace.get("__module__"))
    if module is None or frame.f_globals is not vars(module) or frame.f_code.co_name != "<module>" \
            or frame.f_locals is frame.f_globals:
        return None  # an import, or a class statement in a function or class body: build the class
    old = vars(module).get(name)
    keys = NAMESPACE_KEYS.get(old) if isinstance(old, mcls) else None
    if keys is None or old.__qualname__ != namespace.get("__qualname__") or old.__bases__ != bases \
            or keys != frozenset(k for k in namespace if k != "__classcell__"):
        return None
    cell = namespace.get("__classcell__")
    if cell is not None:
        cell.cell_contents = old  # zero-argument super() in the discarded functions (and __build_class__'s check)
    if not all(same_member(namespace[k], vars(old).get(k)) for k in keys if k != "__qualname__"):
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


def drop_repeated_path(entry: str | None) -> None:
    """The wrapper inserts the resources folder at sys.path[0] on every instantiation (Q10): keep the
    first occurrence only (later duplicates are never reached first, so imports resolve the same)."""
    if entry and sys.path and sys.path[0] == entry:
        sys.path[1:] = [p for p in sys.path[1:] if p != entry]


EXIT_CALLS: dict[str, bool] = {}
"""FMU shared library path -> whether its exit call is registered (Q15)."""


def release_wrapper_state_at_exit(resources: str | None) -> None:
    """Q15: call the wrapper's ``finalizePythonInterpreter`` of this FMU's library from Python's atexit,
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
    path = exit_release_candidate(resources, "linux64")
    if path is None:
        return
    try:
        import xml.etree.ElementTree as ET

        root = os.path.dirname(os.path.dirname(os.path.dirname(path)))
        if ET.parse(os.path.join(root, "modelDescription.xml")).getroot().get("generationTool") != "PythonFMU 0.7.0":
            return
    except Exception:  # no model description: leave the exit as it is
        return
    register_exit_release(path)


def exit_release_candidate(resources: str, platform: str) -> str | None:
    """The FMU's one wrapper library under binaries/``platform`` (beside ``resources``), if its exit call has
    not been considered yet in this process (then it is marked considered); else None (Q15, M12)."""
    lib_dir = os.path.join(os.path.dirname(os.path.normpath(resources)), "binaries", platform)
    try:
        libs = [f for f in os.listdir(lib_dir) if f.endswith(".so")]
    except OSError:
        return None
    if len(libs) != 1:
        return None
    path = os.path.join(lib_dir, libs[0])
    if path in EXIT_CALLS:
        return None
    EXIT_CALLS[path] = False
    return path


def register_exit_release(path: str) -> None:
    """Run the library's ``finalizePythonInterpreter`` from Python's atexit (Q15, M12)."""
    try:
        release = ctypes.CDLL(path).finalizePythonInterpreter  # the library already loaded by the host
        release.argtypes, release.restype = [], None
    except Exception:  # no such file or symbol: leave the exit as it is
        return
    atexit.register(release)
    EXIT_CALLS[path] = True


def resource_dir(resources: str | None) -> str | None:
    """The resources folder as a plain path, whatever URI form the host passed (Q10)."""
    if not resources:
        return None
    if resources.startswith("file:"):
        resources = unquote(urlparse(resources).path)
    return resources
