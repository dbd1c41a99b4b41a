"""One FMU instance as the master drives it (libcosim's ``slave``/``simulator``): FMPy's FMU2Slave with the
FMI calls checked, the exposed outputs read into a ctypes buffer after every step, and the FMU's log
messages kept per instance through one process-wide logger (:class:`LogChannel`)."""
from __future__ import annotations

import collections
import ctypes
import itertools
import math
import weakref
from typing import Any, Callable, Mapping, Sequence

from .errors import FMI2_STATUS as _STATUS, ConfigError, SimulationError
from .fmu import FmuInfo, extract_fmu
from .pool import InstancePool, PooledInstance, free_instance

__all__ = ["Simulator", "LogChannel", "FmuLog"]

_LOG_KEEP = 200  # FMU log messages kept per instance


class FmuLog:
    """FMU log messages of one execution, kept per instance name (filled by the instances' channels)."""

    def __init__(self) -> None:
        self.messages: dict[str, collections.deque] = collections.defaultdict(
            lambda: collections.deque(maxlen=_LOG_KEEP))
        self.marks: dict[str, int] = collections.defaultdict(int)  # messages seen per instance

    def add(self, name: str, status: int, text: str) -> None:
        label = _STATUS.get(status, str(status)).replace("fmi2", "").upper()
        self.messages[name].append((status, f"[{label}] {text}"))
        self.marks[name] += 1

    def since(self, name: str, mark: int, min_status: int = 1) -> list[str]:
        n_new = self.marks[name] - mark
        msgs = list(self.messages[name])[-n_new:] if n_new > 0 else []
        return [m for s, m in msgs if s >= min_status]


_CHANNELS: "weakref.WeakValueDictionary[int, LogChannel]" = weakref.WeakValueDictionary()
_CHANNEL_IDS = itertools.count(1)


def _dispatch_log(env, instance, status, category, message) -> None:
    """The one FMI logger of the process. FMPy's native proxy (which formats printf-style messages) keeps
    a single target per process, the logger of the last callbacks it was given; so every instance gets
    this same function and the ``componentEnvironment`` the FMU passes back says whose message it is."""
    channel = _CHANNELS.get(env or 0)
    if channel is None and _LAST_CHANNEL is not None:  # an FMU that does not pass the environment back:
        channel = _LAST_CHANNEL()  # the latest instance's, as the proxy alone would have done
    sink = channel.sink if channel is not None else None
    if sink is not None:
        name = instance.decode("utf-8", "replace") if instance else "?"
        sink.add(name, status, message.decode("utf-8", "replace") if message else "")


_DISPATCH = None  # the ctypes function of _dispatch_log, made once (it must outlive every instance)
_LAST_CHANNEL: "weakref.ref[LogChannel] | None" = None


class LogChannel:
    """The FMI callbacks one FMU instance is instantiated with; its messages go to ``sink`` (anything with
    ``add(instance_name, status, text)``: here the :class:`FmuLog` of the execution using the instance
    now; None: dropped). An instance kept for
    another run (harness/engine/pool.py) keeps its channel, since the FMU may hold the callbacks' pointer, and
    the next execution points the sink at its own log."""

    def __init__(self, sink: FmuLog | None) -> None:
        global _DISPATCH, _LAST_CHANNEL
        from fmpy import calloc, free
        from fmpy.fmi2 import (fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

        self.sink = sink
        if _DISPATCH is None:
            _DISPATCH = fmi2CallbackLoggerTYPE(_dispatch_log)
        self.id = next(_CHANNEL_IDS)
        _CHANNELS[self.id] = self
        _LAST_CHANNEL = weakref.ref(self)
        cb = fmi2CallbackFunctions()
        cb.logger = _DISPATCH
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        cb.componentEnvironment = self.id
        try:  # FMPy's native proxy formats printf-style FMU messages
            from fmpy.logging import addLoggerProxy
            addLoggerProxy(ctypes.byref(cb))
        except Exception:  # pragma: no cover - only where FMPy ships no proxy for the platform
            pass
        self.callbacks = cb


class Simulator:
    """One FMU instance driven through FMPy's FMU2Slave (libcosim's ``simulator``).

    Values of *exposed* Real variables are read with one ``fmi2GetReal`` after initialization and after
    every step into ``values`` (a ctypes double array indexed by ``index_of``): that is what connections
    and observers read, and what stays held while the FMU is not stepped. Variables exposed ``lazy`` (what
    only observers read, e.g. recorded outputs) are read by :meth:`refresh`, which an observer calls on the
    steps it reads them: one more ``fmi2GetReal`` then, none on the other steps (an FMU that computes such an
    output when it is read, like a plant's tool point, then computes it on those steps only).
    """

    def __init__(self, name: str, info: FmuInfo, step_multiplier: int, log: FmuLog,
                 pool: InstancePool | None = None):
        self.name = name
        self.info = info
        self.step_multiplier = int(step_multiplier)
        self.step_size = math.nan  # set by the algorithm: m * h
        self._log = log
        self.unzipdir = extract_fmu(info)
        self.pool = pool
        self.key = (info.sha256, info.model_identifier, name)
        # An instance kept from an earlier run (reset in instantiate), or the library loaded for a new one.
        self._pooled: PooledInstance | None = pool.take(self.key) if pool is not None else None
        self.reused = False  # set when instantiate resets a kept instance instead of instantiating
        if self._pooled is not None:
            self.fmu, self.channel = self._pooled.fmu, self._pooled.channel
            self.channel.sink = log
        else:
            self.fmu, self.channel = self._load(), None
        self.state = "loaded"  # loaded, instantiated, initializing, stepping, failed, terminated, freed, kept
        self.last_status = 0
        self.time: float | None = None
        self.index_of: dict[str, int] = {}
        self.exposed: list[str] = []
        self.values = (ctypes.c_double * 0)()
        self._vrs = (ctypes.c_uint * 0)()
        self._lazy: set[str] = set()  # exposed variables read by refresh() only
        self._n_live = 0  # values[:n_live] are read after every step (finalize orders them first when it can)
        self._lazy_read = None  # (vrs, count, destination) of refresh's fmi2GetReal, or None
        self.lazy_stale = False  # the FMU stepped (or its inputs were set) since the lazy values were read
        self.inputs: list[str] = []  # connected inputs, in the order of ``input_values``
        self.input_values = (ctypes.c_double * 0)()
        self._in_vrs = (ctypes.c_uint * 0)()
        self.has_feedthrough = False
        self._c = None

    def _load(self):
        """FMPy's FMU2Slave for this instance (loads the FMU's shared library)."""
        from fmpy.fmi2 import FMU2Slave

        try:
            return FMU2Slave(guid=self.info.guid, unzipDirectory=str(self.unzipdir),
                             modelIdentifier=self.info.model_identifier, instanceName=self.name)
        except Exception as exc:  # fmpy raises a bare Exception when no binary fits this platform
            raise ConfigError(f"{self.info.path}: cannot load the FMU binary of instance {self.name!r} on this "
                              f"platform ({' '.join(str(exc).split())})") from None

    # ------------------------------------------------------------------ exposure
    def expose(self, variable: str, lazy: bool = False) -> int:
        """Have ``variable`` (Real) read after every step (``lazy``: by :meth:`refresh` only, unless it is also
        exposed without); returns its index in ``values``."""
        if variable in self.index_of:
            if not lazy:
                self._lazy.discard(variable)
            return self.index_of[variable]
        v = self.info.variables.get(variable)
        if v is None:
            raise ConfigError(f"'{self.name}.{variable}' does not exist")
        if v.type != "Real":
            raise ConfigError(f"'{self.name}.{variable}' is {v.type}; only Real variables can be exchanged or "
                              "recorded")
        self.index_of[variable] = len(self.exposed)
        self.exposed.append(variable)
        if lazy:
            self._lazy.add(variable)
        if v.causality == "output" and self.info.feedthrough.get(variable):
            self.has_feedthrough = True
        return self.index_of[variable]

    def add_input(self, variable: str) -> int:
        self.inputs.append(variable)
        return len(self.inputs) - 1

    def finalize(self) -> None:
        n = len(self.exposed)
        vr = [self.info.variables[v].value_reference for v in self.exposed]
        self.values = (ctypes.c_double * n)()
        live = [i for i, v in enumerate(self.exposed) if v not in self._lazy]
        lazy = [i for i, v in enumerate(self.exposed) if v in self._lazy]
        n_live = len(live)
        if live != list(range(n_live)):  # a lazy variable exposed before a live one: refresh reads them all
            live, lazy, n_live = list(range(n)), [], n
        self._n_live = n_live
        self._vrs = (ctypes.c_uint * n)(*vr)  # read() asks for the first n_live
        self._lazy_read = None
        if lazy:
            dest = (ctypes.c_double * len(lazy)).from_buffer(self.values, n_live * ctypes.sizeof(ctypes.c_double))
            self._lazy_read = ((ctypes.c_uint * len(lazy))(*[vr[i] for i in lazy]), len(lazy), dest)
        self.lazy_stale = bool(lazy)
        m = len(self.inputs)
        self._in_vrs = (ctypes.c_uint * m)(*[self.info.variables[v].value_reference for v in self.inputs])
        self.input_values = (ctypes.c_double * m)()

    # ------------------------------------------------------------------ errors
    def _error(self, call: str, status: int | None, t: float | None, step: int | None = None,
               exc: BaseException | None = None, mark: int = 0) -> SimulationError:
        self.state = "failed"
        self.last_status = 3 if status is None else status
        label = _STATUS.get(status, f"status {status}") if status is not None else None
        when = "" if t is None else f" at t={t:.12g}"
        if step is not None:
            when += f" (step {step})"
        what = f"returned {label}" if label else f"raised {type(exc).__name__}: {exc}"
        msgs = self._log.since(self.name, mark)
        text = f"FMU instance '{self.name}' ({self.info.model_name}): {call}{when} {what}"
        if msgs:
            text += "; FMU log: " + " | ".join(msgs[-5:])
        return SimulationError(text, instance=self.name, call=call, time=t, step=step, status=label,
                               fmu_messages=msgs)

    def _call(self, call: str, fn: Callable, *args, t: float | None = None) -> None:
        from fmpy.fmi1 import FMICallException

        mark = self._log.marks[self.name]
        try:
            fn(*args)
        except FMICallException as exc:
            raise self._error(call, exc.status, t, mark=mark) from None
        except Exception as exc:
            raise self._error(call, None, t, exc=exc, mark=mark) from exc

    # ------------------------------------------------------------------ life cycle
    def instantiate(self) -> None:
        """fmi2Instantiate; or, for an instance kept from an earlier run, fmi2Reset (which puts it in the
        state fmi2Instantiate leaves: FMI 2.0 §2.1.6). A kept instance whose reset fails is freed and a
        new one instantiated."""
        if self._pooled is not None:
            kept, self._pooled = self._pooled, None
            try:
                status = self.fmu.reset()
            except Exception:
                status = 3
            if status in (0, 1):
                self.reused = True
            else:
                self.pool.discard(kept)
                self.fmu, self.channel = self._load(), None
        if not self.reused:
            self.channel = LogChannel(self._log)
            self._call("fmi2Instantiate", self.fmu.instantiate, False, self.channel.callbacks, True)
        self._c = self.fmu.component
        dll = self.fmu.dll  # the hot path calls these directly
        self._doStep = dll.fmi2DoStep
        self._getReal = dll.fmi2GetReal
        self._setReal = dll.fmi2SetReal
        self.state = "instantiated"

    def setup_experiment(self, start: float, stop: float | None) -> None:
        self._call("fmi2SetupExperiment", self.fmu.setupExperiment, None, start, stop, t=start)
        self.time = start

    def set_values(self, values: Mapping[str, Any], call_time: float | None = None) -> None:
        """Set parameters/start values/inputs by name, by type (Real, Integer, Boolean, String)."""
        groups: dict[str, tuple[list[int], list[Any]]] = {}
        for name, value in values.items():
            v = self.info.variables[name]
            vrs, vals = groups.setdefault(v.type, ([], []))
            vrs.append(v.value_reference)
            vals.append(value)
        setters = {"Real": (self.fmu.setReal, float), "Integer": (self.fmu.setInteger, int),
                   "Enumeration": (self.fmu.setInteger, int), "Boolean": (self.fmu.setBoolean, bool),
                   "String": (self.fmu.setString, str)}
        for vtype, (vrs, vals) in groups.items():
            setter, conv = setters[vtype]
            self._call(f"fmi2Set{'Integer' if vtype == 'Enumeration' else vtype}", setter, vrs,
                       [conv(x) for x in vals], t=call_time)

    def enter_initialization_mode(self) -> None:
        self._call("fmi2EnterInitializationMode", self.fmu.enterInitializationMode, t=self.time)
        self.state = "initializing"

    def exit_initialization_mode(self) -> None:
        self._call("fmi2ExitInitializationMode", self.fmu.exitInitializationMode, t=self.time)
        self.state = "stepping"

    # ------------------------------------------------------------------ hot path (raw ctypes, own checks)
    def read(self, t: float | None = None, step: int | None = None) -> None:
        """Read the values needed at every step (and mark the lazy ones out of date)."""
        n = self._n_live
        if n:
            res = self._getReal(self._c, self._vrs, n, self.values)
            if res > 1:
                raise self._error("fmi2GetReal", res, t, step)
        self.lazy_stale = self._lazy_read is not None

    def refresh(self, t: float | None = None, step: int | None = None) -> None:
        """Read the lazy values, if the FMU stepped since they were last read (observers call this on the
        steps they read them)."""
        if self.lazy_stale:
            vrs, n, dest = self._lazy_read
            res = self._getReal(self._c, vrs, n, dest)
            if res > 1:
                raise self._error("fmi2GetReal", res, t, step)
            self.lazy_stale = False

    def apply_inputs(self, t: float | None = None, step: int | None = None) -> None:
        n = len(self.inputs)
        if n:
            res = self._setReal(self._c, self._in_vrs, n, self.input_values)
            if res > 1:
                raise self._error("fmi2SetReal", res, t, step)
            self.lazy_stale = self._lazy_read is not None  # feedthrough outputs follow the inputs

    def do_step(self, t: float, step: int) -> None:
        mark = self._log.marks[self.name]
        res = self._doStep(self._c, t, self.step_size, 1)
        if res:
            self.last_status = res
            if res > 1:
                raise self._error(f"fmi2DoStep(h={self.step_size:.12g})", res, t, step, mark=mark)
        self.time = t + self.step_size

    def get_real(self, names: Sequence[str]) -> list[float]:
        """Read Real variables now (any causality), outside the exposed set."""
        vrs = [self.info.variables[n].value_reference for n in names]
        out: list[float] = []
        self._call("fmi2GetReal", lambda: out.extend(self.fmu.getReal(vrs)), t=self.time)
        return out

    # ------------------------------------------------------------------ FMU state (if the FMU declares it)
    def get_state(self):
        state = []
        self._call("fmi2GetFMUstate", lambda: state.append(self.fmu.getFMUstate()), t=self.time)
        return state[0]

    def set_state(self, state) -> None:
        self._call("fmi2SetFMUstate", self.fmu.setFMUstate, state, t=self.time)

    def free_state(self, state) -> None:
        self._call("fmi2FreeFMUstate", self.fmu.freeFMUstate, state, t=self.time)

    def close(self, keep: bool = False) -> list[str]:
        """Terminate (unless it failed with Error/Fatal or never initialized), then free, or with ``keep``
        and a pool give the instance to the pool if it did not fail; returns problems."""
        problems = []
        keep = keep and self.state != "failed"  # a failed instance is never reused, even after a Discard
        if self.state in ("initializing", "stepping") or (self.state == "failed" and self.last_status == 2):
            try:
                self.fmu.terminate()
                self.state = "terminated"
            except Exception as exc:
                problems.append(f"'{self.name}': fmi2Terminate failed: {exc}")
                keep = False
        # taken from the pool and never reset (it is as it was kept), or instantiated and not failed
        keepable = self._pooled is not None or self.state in ("instantiated", "terminated")
        if keep and self.pool is not None and keepable:
            self.pool.give(self.key, self._pooled or PooledInstance(self.fmu, self.channel))
            self._pooled, self.state = None, "kept"
        elif self._pooled is not None:
            kept, self._pooled = self._pooled, None
            self.pool.discard(kept)
        elif self.state != "loaded" and self._c is not None:
            try:
                free_instance(self.fmu, flush=self.last_status < 3)  # not after Error/Fatal (pythonfmu quirk Q3)
            except Exception as exc:
                problems.append(f"'{self.name}': fmi2FreeInstance failed: {exc}")
        else:
            try:
                self.fmu.freeLibrary()
            except Exception:
                pass
        self._c = None
        if self.state != "kept":
            self.state = "freed"
        return problems


