"""The fixed-step co-simulation master on FMPy, structured the libcosim way (design §3.5, §4).

Pieces, as in libcosim (open-simulation-platform/libcosim):

- :class:`Execution` owns the run and its fixed life cycle:
  add simulators -> connect -> ``setup`` (validate, extract, instantiate, setupExperiment) ->
  ``initialize`` (parameters and start values, initialization mode, first exchange) -> ``step`` ... ->
  ``terminate`` (terminate and free every FMU; also run by ``with``/``finally`` on any failure).
- an :class:`Algorithm` connects variables and steps simulators. :class:`JacobiAlgorithm` and
  :class:`GaussSeidelAlgorithm` are fixed-step: base step h, FMU i stepped every m_i base steps
  (``doStep(t_k, m_i*h)`` at each k with k % m_i == 0), time t_k = t_0 + k*h **computed from the
  integer k at every step, never accumulated**, so 1000 steps of 1e-3 end at exactly 1.0.
- :class:`Observer` s (the :class:`Recorder` time-series recorder) are told when the simulation is
  initialized, after each macro step and at the end (also after a failure, so recorded data is kept);
- :class:`Manipulator` s set parameter/start values before initialization, act at the start of a step,
  and may alter values on their way between FMUs (fault injection, extra latency).

Orderings (at macro step k, for the FMUs due at k):

- **Jacobi**: every due FMU's inputs are set from the outputs all FMUs had at t_k; then all step; then
  their outputs are read. Each FMU sees the others' values at t_k.
- **Gauss-Seidel**: the due FMUs go one by one in ``System.gauss_seidel_order()`` (topological order of
  the zero-delay connections, feedback loops opened at the earliest-added instance, or
  ``System.order``; see harness/system.py): set inputs from the current outputs, step, read outputs.
  An FMU later in the order sees the outputs an earlier one produced in this macro step (its values at
  t_k + m*h); an earlier one sees the later one's values at t_k.

Exchange rules common to both: an FMU's inputs are set only when it steps (zero-order hold over its
own step of m_i*h); an FMU's outputs are read after each of its steps and held between them; a
connection with ``delay = d`` delivers the value its source had d source steps earlier (the value after
initialization until d steps exist).

Initialization: parameters and start values are set before ``enterInitializationMode``. The FMUs then
leave initialization mode one by one in ``System.initialization_order()`` (sources first; in a loop, an
instance whose connected outputs are not ``initial="calculated"``, i.e. a plant whose outputs follow from
its parameters, before one whose outputs are computed from its inputs, i.e. a controller), each getting
its connected inputs from its sources' current values just before its ``exitInitializationMode``, so a
controller computes its initial command from the plant's actual initial state. After that every FMU's
outputs are read and every connection is applied once more, in Gauss-Seidel order, re-reading each FMU
so feedthrough chains settle (the values recorded at t_0, and the initial values of delayed connections).

Update modes (design §3.5, :func:`apply_update_mode`): A (parameter hold: controller at the plant step,
its own ``model_update_interval`` parameter set), B (full hold: controller multiplier = interval / h),
C (B + delay 1 on every connection leaving the controller: the command computed from samples at t_k is
applied from t_(k+1)). With Gauss-Seidel and the controller stepped before the FMUs it feeds, B applies
the command computed from samples at t_k from t_k on; under Jacobi every mode gains one base step.

Errors: any FMI call returning Discard, Error or Fatal (or raising) stops the run with a
:class:`SimulationError` naming the instance, the FMI call, the time and step, and the FMU's own log
messages (FMUs are instantiated with loggingOn so pythonfmu passes its messages, fmus/base.py quirk 4);
its ``phase`` says whether it happened in setup, initialization or stepping.
Warnings are kept in ``Execution.fmu_log``. Terminate (skipped after Error/Fatal) and free run for
every instantiated FMU in ``terminate()``, which ``simulate`` calls in a ``finally``.

Interruption: a KeyboardInterrupt raised in the master's loop (Ctrl-C landing in the master's Python, or a
manipulator) and a stop asked through a :class:`StopRequest` (checked before every communication step) end
the run the same way as an FMU failure, as an :class:`Interrupted` (a KeyboardInterrupt): every FMU is
terminated and freed, the rows recorded are kept, and ``simulate`` returns status ``"interrupted"``.
:func:`stop_on_sigint` turns SIGINT into such a request for the length of a run, so Ctrl-C never raises
inside an FMU's Python (where pythonfmu would turn it into fmi2Fatal).

Instance reuse: an Execution given an :class:`InstancePool` (harness/pool.py) takes instances kept by
earlier runs (``fmi2Reset`` instead of ``fmi2Instantiate``) and, at ``terminate``, gives back those that
did not fail instead of freeing them (not after an interruption: then every one is freed).

FMUs are extracted once per file content per process (several instances share one folder, and a
pythonfmu module loaded from there stays valid), and the folders are removed at exit.
"""
from __future__ import annotations

import atexit
import collections
import contextlib
import ctypes
import itertools
import math
import os
import shutil
import signal
import tempfile
import threading
import time as _time
import weakref
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np

from .pool import InstancePool, PooledInstance, free_instance
from .system import ALGORITHMS, ConfigError, Connection, FmuInfo, System, split_name, steps_of

__all__ = [
    "Execution", "Simulator", "Algorithm", "FixedStepAlgorithm", "JacobiAlgorithm", "GaussSeidelAlgorithm",
    "Link", "Observer", "Recorder", "TimeSeries", "Manipulator", "Overrides", "TransferHook", "SetAt",
    "SimulationError", "Interrupted", "StopRequest", "stop_on_sigint", "RunResult", "simulate",
    "apply_update_mode", "UPDATE_MODES", "InstancePool",
]

_STATUS = {0: "fmi2OK", 1: "fmi2Warning", 2: "fmi2Discard", 3: "fmi2Error", 4: "fmi2Fatal", 5: "fmi2Pending"}
_LOG_KEEP = 200  # FMU log messages kept per instance


class SimulationError(RuntimeError):
    """An FMU failed during a run. ``result`` holds the partial :class:`RunResult` when ``simulate`` made it;
    ``phase`` is where it failed: "setup" (instantiate, setupExperiment), "initialization" (values, the
    initialization mode, the first exchange) or "stepping"."""

    def __init__(self, message: str, *, instance: str | None = None, call: str | None = None,
                 time: float | None = None, step: int | None = None, status: str | None = None,
                 fmu_messages: Sequence[str] = (), phase: str = "stepping"):
        self.instance, self.call, self.time, self.step, self.status = instance, call, time, step, status
        self.fmu_messages = list(fmu_messages)
        self.phase = phase
        self.result: RunResult | None = None
        super().__init__(message)


class Interrupted(KeyboardInterrupt):
    """The run was interrupted at ``time`` (step ``step``): a KeyboardInterrupt in the master's loop or a
    :class:`StopRequest`. A KeyboardInterrupt itself, so code that re-raises it (``raise_for_status``,
    ``raise_on_error``) stops its caller as Ctrl-C always did. ``result``: the partial :class:`RunResult`."""

    def __init__(self, time: float, step: int, reason: str = ""):
        self.time, self.step, self.reason = time, step, reason
        self.result: RunResult | None = None
        super().__init__(f"interrupted at t = {time:.12g} s (step {step})" + (f": {reason}" if reason else ""))

    def __reduce__(self):  # the message is not the constructor's argument list
        return type(self), (self.time, self.step, self.reason)


class StopRequest:
    """Ask a run to stop before its next communication step, from a signal handler or another thread.

    Only an attribute is set (atomic under the GIL): nothing is raised where the run happens to be, and the
    master reads it once per step at the cost of one attribute lookup."""

    def __init__(self) -> None:
        self.reason: str | None = None

    def set(self, reason: str = "stop requested") -> None:
        if self.reason is None:  # the first reason is the one reported
            self.reason = reason

    def is_set(self) -> bool:
        return self.reason is not None


@contextlib.contextmanager
def stop_on_sigint(stop: StopRequest):
    """While inside, SIGINT (Ctrl-C) only sets ``stop`` ("SIGINT"); the run then ends at its next
    communication step with status "interrupted" and its rows kept. Without this, the KeyboardInterrupt is
    raised wherever the main thread is, usually inside an FMU's Python (pythonfmu: fmi2Fatal, status error).

    The first SIGINT puts the previous handler back, so a second one interrupts at once (a run that does
    not reach its next step is not waited for). The previous handler is restored on leaving. A no-op
    outside the main thread (only it may set handlers), and when SIGINT is ignored or was set outside
    Python (then there is nothing to restore)."""
    previous = signal.getsignal(signal.SIGINT)
    if (threading.current_thread() is not threading.main_thread() or previous is None
            or previous is signal.SIG_IGN):
        yield stop
        return

    def handler(signum, frame):
        stop.set("SIGINT")
        signal.signal(signal.SIGINT, previous)

    signal.signal(signal.SIGINT, handler)
    try:
        yield stop
    finally:
        signal.signal(signal.SIGINT, previous)


# ------------------------------------------------------------------------------------------------
# extraction, once per FMU content per process
# ------------------------------------------------------------------------------------------------
_EXTRACTED: dict[str, Path] = {}
_EXTRACT_LOCK = threading.Lock()
_EXTRACT_ROOT: Path | None = None


def _cleanup_extracted() -> None:
    if _EXTRACT_ROOT is not None:
        shutil.rmtree(_EXTRACT_ROOT, ignore_errors=True)


def extract_fmu(info: FmuInfo) -> Path:
    """The folder an FMU is extracted to (one per content hash, kept until the process exits)."""
    global _EXTRACT_ROOT
    from fmpy import extract

    with _EXTRACT_LOCK:
        folder = _EXTRACTED.get(info.sha256)
        if folder is not None and folder.is_dir():
            return folder
        if _EXTRACT_ROOT is None:
            _EXTRACT_ROOT = Path(tempfile.mkdtemp(prefix="flexarm_fmus_"))
            atexit.register(_cleanup_extracted)
        folder = _EXTRACT_ROOT / f"{info.model_identifier}_{info.sha256[:16]}"
        if not folder.is_dir():
            tmp = Path(tempfile.mkdtemp(dir=_EXTRACT_ROOT))
            extract(str(info.path), str(tmp))
            os.replace(tmp, folder)
        _EXTRACTED[info.sha256] = folder
        return folder


# ------------------------------------------------------------------------------------------------
# one FMU instance
# ------------------------------------------------------------------------------------------------
class _FmuLog:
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
    ``add(instance_name, status, text)``: here the :class:`_FmuLog` of the execution using the instance
    now; None: dropped). An instance kept for
    another run (harness/pool.py) keeps its channel, since the FMU may hold the callbacks' pointer, and
    the next execution points the sink at its own log."""

    def __init__(self, sink: _FmuLog | None) -> None:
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
    and observers read, and what stays held while the FMU is not stepped.
    """

    def __init__(self, name: str, info: FmuInfo, step_multiplier: int, log: _FmuLog,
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
    def expose(self, variable: str) -> int:
        """Have ``variable`` (Real) read after every step; returns its index in ``values``."""
        if variable in self.index_of:
            return self.index_of[variable]
        v = self.info.variables.get(variable)
        if v is None:
            raise ConfigError(f"'{self.name}.{variable}' does not exist")
        if v.type != "Real":
            raise ConfigError(f"'{self.name}.{variable}' is {v.type}; only Real variables can be exchanged or "
                              "recorded")
        self.index_of[variable] = len(self.exposed)
        self.exposed.append(variable)
        if v.causality == "output" and self.info.feedthrough.get(variable):
            self.has_feedthrough = True
        return self.index_of[variable]

    def add_input(self, variable: str) -> int:
        self.inputs.append(variable)
        return len(self.inputs) - 1

    def finalize(self) -> None:
        n = len(self.exposed)
        self._vrs = (ctypes.c_uint * n)(*[self.info.variables[v].value_reference for v in self.exposed])
        self.values = (ctypes.c_double * n)()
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
        n = len(self.exposed)
        if n:
            res = self._getReal(self._c, self._vrs, n, self.values)
            if res > 1:
                raise self._error("fmi2GetReal", res, t, step)

    def apply_inputs(self, t: float | None = None, step: int | None = None) -> None:
        n = len(self.inputs)
        if n:
            res = self._setReal(self._c, self._in_vrs, n, self.input_values)
            if res > 1:
                raise self._error("fmi2SetReal", res, t, step)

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
                free_instance(self.fmu, flush=self.last_status < 3)  # not after Error/Fatal (quirk 3)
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


# ------------------------------------------------------------------------------------------------
# connections as the algorithm sees them
# ------------------------------------------------------------------------------------------------
class Link:
    """One connection between two simulators: where to read, where to write, delay and hooks."""

    __slots__ = ("connection", "src", "src_index", "dst", "dst_index", "delay", "buffer", "hooks")

    def __init__(self, connection: Connection, src: Simulator, src_index: int, dst: Simulator, dst_index: int):
        self.connection = connection
        self.src, self.src_index = src, src_index
        self.dst, self.dst_index = dst, dst_index
        self.delay = int(connection.delay)
        self.buffer: collections.deque = collections.deque(maxlen=self.delay + 1)
        self.hooks: list[Manipulator] = []

    def reset(self) -> None:
        self.buffer.clear()
        v = self.src.values[self.src_index]
        self.buffer.extend([v] * (self.delay + 1))

    def push(self) -> None:
        self.buffer.append(self.src.values[self.src_index])

    def value(self, step: int, t: float) -> float:
        v = self.buffer[0] if self.delay else self.src.values[self.src_index]
        for hook in self.hooks:
            v = hook.transform(self.connection, step, t, v)
        return v


# ------------------------------------------------------------------------------------------------
# algorithms
# ------------------------------------------------------------------------------------------------
class Algorithm(ABC):
    """libcosim's ``algorithm``: connects variables and steps simulators. Called in this order:
    ``add_simulator``/``connect`` ..., ``setup``, ``initialize``, ``do_step`` (repeatedly)."""

    name = "algorithm"

    def __init__(self) -> None:
        self.simulators: list[Simulator] = []
        self.links: list[Link] = []
        self.base_step = math.nan
        self.start_time = 0.0

    def add_simulator(self, sim: Simulator) -> None:
        self.simulators.append(sim)

    def connect(self, link: Link) -> None:
        self.links.append(link)

    def setup(self, base_step: float, start_time: float, order: Sequence[str]) -> None:
        self.base_step, self.start_time = float(base_step), float(start_time)
        self.order = list(order)

    def time(self, step: int) -> float:
        """t_k = t_0 + k*h from the integer k (never accumulated)."""
        return self.start_time + step * self.base_step

    def initialization_inputs(self, sim: Simulator) -> None:
        """In initialization mode, just before ``sim`` leaves it: set its connected inputs from the
        values its sources have now (default: nothing)."""

    @abstractmethod
    def initialize(self) -> None:
        """After every FMU left initialization mode: first exchange of values."""

    @abstractmethod
    def do_step(self, step: int) -> list[Simulator]:
        """Advance from t_step to t_(step+1); returns the simulators that stepped."""


class FixedStepAlgorithm(Algorithm):
    """Base step h, FMU i stepped every m_i base steps with doStep(t_k, m_i*h). Subclasses order the steps."""

    name = "fixed-step"

    def setup(self, base_step: float, start_time: float, order: Sequence[str]) -> None:
        super().setup(base_step, start_time, order)
        by_name = {s.name: s for s in self.simulators}
        self._ordered = [by_name[n] for n in self.order]
        self._incoming: dict[str, list[Link]] = {s.name: [] for s in self.simulators}
        self._delayed_out: dict[str, list[Link]] = {s.name: [] for s in self.simulators}
        for link in self.links:
            self._incoming[link.dst.name].append(link)
            if link.delay:
                self._delayed_out[link.src.name].append(link)
        for s in self.simulators:
            s.step_size = s.step_multiplier * self.base_step
            links = sorted(self._incoming[s.name], key=lambda l: l.dst_index)
            self._incoming[s.name] = links
        # fast path: (input buffer, index, source buffer, source index) of plain links per simulator
        self._plain: dict[str, list[tuple]] = {}
        self._special: dict[str, list[Link]] = {}
        for s in self.simulators:
            self._plain[s.name] = [(s.input_values, l.dst_index, l.src.values, l.src_index)
                                   for l in self._incoming[s.name] if not l.delay and not l.hooks]
            self._special[s.name] = [l for l in self._incoming[s.name] if l.delay or l.hooks]
        self._all_rate_one = all(s.step_multiplier == 1 for s in self.simulators)

    def _set_inputs(self, sim: Simulator, step: int, t: float) -> None:
        name = sim.name
        for buf, i, src, j in self._plain[name]:
            buf[i] = src[j]
        special = self._special[name]
        if special:
            buf = sim.input_values
            for link in special:
                buf[link.dst_index] = link.value(step, t)
        sim.apply_inputs(t, step)

    def _after_step(self, sim: Simulator, step: int, t: float) -> None:
        sim.read(t, step)
        for link in self._delayed_out[sim.name]:
            link.push()

    def initialization_inputs(self, sim: Simulator) -> None:
        t0 = self.time(0)
        buf = sim.input_values
        for link in self._incoming[sim.name]:  # no delay yet: every link passes its source's value
            v = link.src.values[link.src_index]
            for hook in link.hooks:
                v = hook.transform(link.connection, 0, t0, v)
            buf[link.dst_index] = v
        sim.apply_inputs(t0, 0)

    def initialize(self) -> None:
        t0 = self.time(0)
        for s in self._ordered:
            s.read(t0, 0)
        for link in self.links:  # delayed links deliver the initial values (again reset below)
            link.reset()
        for s in self._ordered:
            if s.inputs:  # then re-read: feedthrough outputs, and inputs that are recorded
                self._set_inputs(s, 0, t0)
                s.read(t0, 0)
        for link in self.links:
            link.reset()

    def due(self, step: int) -> list[Simulator]:
        if self._all_rate_one:
            return self._ordered
        return [s for s in self._ordered if step % s.step_multiplier == 0]


class JacobiAlgorithm(FixedStepAlgorithm):
    """All due FMUs take their inputs from the values at t_k, then all step, then all are read."""

    name = "jacobi"

    def do_step(self, step: int) -> list[Simulator]:
        t = self.time(step)
        due = self.due(step)
        for s in due:
            self._set_inputs(s, step, t)
        for s in due:
            s.do_step(t, step)
        for s in due:
            self._after_step(s, step, t)
        return due


class GaussSeidelAlgorithm(FixedStepAlgorithm):
    """Due FMUs one by one in Gauss-Seidel order: set inputs from the latest outputs, step, read."""

    name = "gauss-seidel"

    def do_step(self, step: int) -> list[Simulator]:
        t = self.time(step)
        due = self.due(step)
        for s in due:
            self._set_inputs(s, step, t)
            s.do_step(t, step)
            self._after_step(s, step, t)
        return due


_ALGORITHM_CLASSES = {"jacobi": JacobiAlgorithm, "gauss-seidel": GaussSeidelAlgorithm}


# ------------------------------------------------------------------------------------------------
# observers
# ------------------------------------------------------------------------------------------------
class Observer:
    """Told about the run's events; may expose variables in ``setup`` and read ``Simulator.values``."""

    def setup(self, execution: "Execution") -> None:
        pass

    def simulation_initialized(self, execution: "Execution", step: int, time: float) -> None:
        pass

    def step_complete(self, execution: "Execution", step: int, time: float) -> None:
        """Communication point ``step`` (time t_step) was reached by every FMU due."""

    def simulation_ended(self, execution: "Execution", step: int, time: float,
                         error: BaseException | None) -> None:
        pass


@dataclass
class TimeSeries:
    """Recorded values: ``times`` (n,), ``data`` (n, m) with columns ``names`` ("inst.var")."""

    times: np.ndarray
    names: list[str]
    data: np.ndarray
    units: list[str | None] = field(default_factory=list)

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.times
        try:
            return self.data[:, self.names.index(name)]
        except ValueError:
            raise KeyError(f"'{name}' was not recorded") from None

    def __len__(self) -> int:
        return len(self.times)

    def to_csv(self, path: str | os.PathLike) -> Path:
        """``time`` then one column per variable; 17 significant digits, so values read back exactly."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        table = np.column_stack([self.times, self.data]) if len(self.times) else np.zeros((0, 1 + len(self.names)))
        np.savetxt(path, table, delimiter=",", fmt="%.17g", header=",".join(["time"] + self.names), comments="")
        return path

    @classmethod
    def from_csv(cls, path: str | os.PathLike) -> "TimeSeries":
        path = Path(path)
        with open(path, encoding="utf-8") as f:
            header = f.readline().strip().split(",")
        table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
        if table.size == 0:
            table = np.zeros((0, len(header)))
        return cls(table[:, 0].copy(), header[1:], table[:, 1:].copy())


class Recorder(Observer):
    """Record chosen Real variables (default: every output of every instance) every ``interval``.

    ``interval`` (seconds) or ``every`` (base steps) must be a whole number of base steps; rows are
    taken at t_0 and at every k*h with k a multiple of it (times computed from k). The data is held in
    memory (``series``) and, if ``csv`` is given, written there when the run ends, also after a failure.
    """

    def __init__(self, variables: Iterable[str] | None = None, *, interval: float | None = None,
                 every: int | None = None, csv: str | os.PathLike | None = None):
        self.variables = None if variables is None else list(variables)
        self.interval, self.every_steps = interval, every
        self.csv = None if csv is None else Path(csv)
        self.series: TimeSeries | None = None
        self._cols: list[tuple[Simulator, int]] = []
        self.names: list[str] = []
        self.units: list[str | None] = []
        self._data = np.empty((0, 0))
        self._steps = np.empty(0, dtype=np.int64)
        self._n = 0
        self._start, self._h = 0.0, 1.0

    def setup(self, execution: "Execution") -> None:
        h = execution.system.base_step
        if self.every_steps is not None and self.interval is not None:
            raise ConfigError("give a recording interval or a step count, not both")
        if self.every_steps is not None:
            every = self.every_steps
            if isinstance(every, bool) or not isinstance(every, int) or every < 1:
                raise ConfigError(f"recording every {every!r} steps: must be an integer >= 1")
        elif self.interval is not None:
            every = steps_of(self.interval, h, "recording interval")
            if every < 1:
                raise ConfigError(f"recording interval {self.interval!r} s is shorter than the base step")
        else:
            every = 1
        self.every = every
        names = self.variables
        if names is None:
            names = [f"{n}.{v}" for n, sim in execution.simulators.items()
                     for v, vi in sim.info.variables.items() if vi.causality == "output" and vi.type == "Real"]
        problems, cols, units = [], [], []
        for q in names:
            try:
                inst, var = split_name(q)
                sim = execution.simulators[inst]
                cols.append((sim, sim.expose(var)))
                units.append(sim.info.variables[var].unit)
            except KeyError:
                problems.append(f"recorded variable '{q}': no instance '{q.split('.', 1)[0]}'")
            except ConfigError as exc:
                problems.append(f"recorded variable '{q}': {exc.problems[0]}")
        if problems:
            raise ConfigError(problems, title="invalid recording")
        self.names, self.units, self._cols = list(names), units, cols
        rows = 1024 if execution.n_steps is None else execution.n_steps // every + 1
        self._data = np.empty((rows, len(cols)))
        self._steps = np.empty(rows, dtype=np.int64)
        self._n = 0
        self._start, self._h = execution.system.start_time, execution.system.base_step

    def _record(self, execution: "Execution", step: int) -> None:
        n = self._n
        if n == len(self._steps):  # open-ended stepping: grow
            self._data = np.concatenate([self._data, np.empty_like(self._data)])
            self._steps = np.concatenate([self._steps, np.empty_like(self._steps)])
        self._data[n] = [sim.values[i] for sim, i in self._cols]
        self._steps[n] = step
        self._n = n + 1

    def simulation_initialized(self, execution, step, time):
        self._record(execution, step)

    def step_complete(self, execution, step, time):
        if step % self.every == 0:
            self._record(execution, step)

    def simulation_ended(self, execution, step, time, error):
        self.series = self.result()
        if self.csv is not None:
            self.series.to_csv(self.csv)

    def result(self) -> TimeSeries:
        n = self._n
        # t_k = t_0 + k*h from the integer k, elementwise as in Execution.time_of
        times = np.array([self._start + int(k) * self._h for k in self._steps[:n]], dtype=float)
        return TimeSeries(times, list(self.names), self._data[:n].copy(), list(self.units))


# ------------------------------------------------------------------------------------------------
# manipulators
# ------------------------------------------------------------------------------------------------
class Manipulator:
    """Acts on the run: initial values before initialization, actions at step starts, values in transit.

    ``transform`` is applied to the connections for which ``applies_to`` is true (by default: every
    connection, if the subclass overrides ``transform``); it gets the value the destination would receive
    at step k (time t_k, when the destination steps) and returns the value it does receive.
    """

    def initial_values(self, execution: "Execution") -> Mapping[str, Any]:
        """``{"inst.var": value}``: parameters and start values, set before initialization."""
        return {}

    def setup(self, execution: "Execution") -> None:
        pass

    def step_starting(self, execution: "Execution", step: int, time: float) -> None:
        pass

    def applies_to(self, connection: Connection) -> bool:
        return type(self).transform is not Manipulator.transform

    def transform(self, connection: Connection, step: int, time: float, value: float) -> float:
        return value


class Overrides(Manipulator):
    """Parameter overrides and start values by qualified name (validated like the system's own)."""

    def __init__(self, values: Mapping[str, Any]):
        self.values = dict(values)

    def initial_values(self, execution):
        return self.values


class TransferHook(Manipulator):
    """``func(connection, step, time, value) -> value`` on the given connections (``"a.y -> b.u"`` strings,
    destination names ``"b.u"``, or Connection objects; None: all)."""

    def __init__(self, func: Callable[[Connection, int, float, float], float],
                 connections: Iterable[str | Connection] | None = None):
        self.func = func
        self.targets = None if connections is None else {
            (c if isinstance(c, str) else f"{c.src} -> {c.dst}").replace(" ", "") for c in connections}

    def applies_to(self, connection):
        if self.targets is None:
            return True
        return (f"{connection.src}->{connection.dst}" in self.targets) or (connection.dst in self.targets)

    def transform(self, connection, step, time, value):
        return self.func(connection, step, time, value)


class SetAt(Manipulator):
    """Set a variable (a tunable parameter, an unconnected input) to ``value`` at the start of the step
    at ``time`` (a whole number of base steps after the start)."""

    def __init__(self, time: float, target: str, value: Any):
        self.at, self.target, self.value = time, target, value
        self._step: int | None = None

    def setup(self, execution):
        self._step = steps_of(self.at - execution.system.start_time, execution.system.base_step, "SetAt time")
        split_name(self.target)

    def step_starting(self, execution, step, time):
        if step == self._step:
            execution.set_value(self.target, self.value)


# ------------------------------------------------------------------------------------------------
# the execution
# ------------------------------------------------------------------------------------------------
_PHASES = ("building", "setup", "initialized", "failed", "terminated")


class Execution:
    """A run of a :class:`System` (built here or given), with a fixed life cycle.

    ::

        ex = Execution(system)                       # or Execution(base_step=1e-3) + add_simulator/connect
        ex.add_observer(Recorder(interval=1e-2, csv="results.csv"))
        with ex:                                     # terminate() on leaving, whatever happened
            ex.setup(stop_time=1.0)
            ex.initialize()
            ex.step(1000)
    """

    def __init__(self, system: System | None = None, *, base_step: float | None = None,
                 start_time: float | None = None, algorithm: str | Algorithm | None = None,
                 stop: StopRequest | None = None, pool: InstancePool | None = None):
        if system is None:
            system = System("execution", base_step=1e-3 if base_step is None else base_step,
                            start_time=0.0 if start_time is None else start_time)
        else:
            system = system.copy()
            if base_step is not None:
                system.base_step = base_step
            if start_time is not None:
                system.start_time = start_time
        if isinstance(algorithm, str):
            system.algorithm = algorithm
        self.system = system
        self._algorithm_arg = algorithm if isinstance(algorithm, Algorithm) else None
        self.algorithm: Algorithm | None = None
        self.observers: list[Observer] = []
        self.manipulators: list[Manipulator] = []
        self.simulators: dict[str, Simulator] = {}
        self.warnings: list[str] = []
        self.phase = "building"
        self.step_count = 0
        self.n_steps: int | None = None
        self.error: BaseException | None = None
        self._log = _FmuLog()
        self._step_actions: list[Manipulator] = []
        self.stop = stop if stop is not None else StopRequest()  # checked before every communication step
        self.pool = pool  # instances kept across runs (harness/pool.py); None: instantiate and free each
        self._keep = pool is not None  # cleared by an interruption: its instances are freed

    # ------------------------------------------------------------------ building
    def _require(self, *phases: str) -> None:
        if self.phase not in phases:
            raise RuntimeError(f"execution is '{self.phase}'; this needs {' or '.join(phases)}")

    def add_simulator(self, name: str, fmu: str | os.PathLike, **kwargs) -> None:
        self._require("building")
        self.system.add(name, fmu, **kwargs)

    def connect(self, src: str, dst: str, *, delay: int = 0) -> Connection:
        self._require("building")
        return self.system.connect(src, dst, delay=delay)

    def add_observer(self, observer: Observer) -> Observer:
        self._require("building")
        self.observers.append(observer)
        return observer

    def add_manipulator(self, manipulator: Manipulator) -> Manipulator:
        self._require("building")
        self.manipulators.append(manipulator)
        return manipulator

    @property
    def fmu_log(self) -> dict[str, list[str]]:
        return {k: [m for _, m in v] for k, v in self._log.messages.items()}

    def time_of(self, step: int) -> float:
        return self.system.start_time + step * self.system.base_step

    @property
    def time(self) -> float:
        return self.time_of(self.step_count)

    # ------------------------------------------------------------------ life cycle
    def setup(self, stop_time: float | None = None, *, n_steps: int | None = None) -> list[str]:
        """Validate, extract and instantiate every FMU, call setupExperiment. Returns the warnings."""
        self._require("building")
        sysm = self.system
        if stop_time is None and n_steps is None and sysm.stop_time is not None:
            stop_time = sysm.stop_time
        if stop_time is not None and n_steps is not None:
            raise ConfigError("give a stop time or a number of steps, not both")
        if stop_time is not None:
            n_steps = steps_of(stop_time - sysm.start_time, sysm.base_step, "run length (stop - start)")
        self.n_steps = n_steps
        for m in self.manipulators:  # parameter/start values from manipulators, by causality
            for q, value in dict(m.initial_values(self)).items():
                inst, var = split_name(q)
                instance = sysm._instance(inst)
                v = instance.info.variables.get(var)
                target = instance.parameters if v is not None and v.causality == "parameter" else instance.start_values
                target[var] = value
        self.warnings = sysm.validate()
        order = sysm.gauss_seidel_order()

        try:
            for name in sysm.instances:  # add simulators
                inst = sysm.instances[name]
                self.simulators[name] = Simulator(name, inst.info, inst.step_multiplier, self._log, self.pool)
            algo = self._algorithm_arg or _ALGORITHM_CLASSES[sysm.algorithm]()
            self.algorithm = algo
            for name in sysm.instances:
                algo.add_simulator(self.simulators[name])
            for c in sysm.connections:  # connect
                src, dst = self.simulators[c.src_instance], self.simulators[c.dst_instance]
                link = Link(c, src, src.expose(c.src_variable), dst, dst.add_input(c.dst_variable))
                algo.connect(link)
            for o in self.observers:
                o.setup(self)
            for m in self.manipulators:
                m.setup(self)
            for link in algo.links:
                link.hooks = [m for m in self.manipulators if m.applies_to(link.connection)]
            self._step_actions = [m for m in self.manipulators
                                  if type(m).step_starting is not Manipulator.step_starting]
            for sim in self.simulators.values():
                sim.finalize()
            algo.setup(sysm.base_step, sysm.start_time, order)
            stop = None
            if n_steps is not None:
                reach = max(-(-n_steps // s.step_multiplier) * s.step_multiplier for s in self.simulators.values())
                stop = self.time_of(reach)
            for sim in self.simulators.values():
                sim.instantiate()
                sim.setup_experiment(sysm.start_time, stop)
        except SimulationError as exc:
            exc.phase = "setup"
            self.error = exc  # the phase stays "building": no observer was told the run started
            self.terminate()
            raise
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                self._keep = False
            self.terminate()
            raise
        self.phase = "setup"
        return self.warnings

    def initialize(self) -> None:
        """Parameters and start values, enter/exit initialization mode, first exchange, t_0 observed."""
        self._require("setup")
        t0 = self.system.start_time
        try:
            for name, sim in self.simulators.items():
                inst = self.system.instances[name]
                values = {**inst.parameters, **inst.start_values}
                if values:
                    sim.set_values(values, t0)
                sim.enter_initialization_mode()
            for sim in self.simulators.values():
                sim.read(t0, 0)  # values in initialization mode
            for name in self.system.initialization_order():
                sim = self.simulators[name]
                self.algorithm.initialization_inputs(sim)
                sim.exit_initialization_mode()
                sim.read(t0, 0)
            self.algorithm.initialize()
        except SimulationError as exc:
            exc.phase = "initialization"
            self._fail(exc)
            raise
        except KeyboardInterrupt as exc:
            err = self._interruption(0, exc)
            self._fail(err)
            raise err from None
        self.phase = "initialized"
        self.step_count = 0
        for o in self.observers:
            o.simulation_initialized(self, 0, t0)

    def step(self, n: int = 1) -> None:
        """Take n macro steps of the base step."""
        self._require("initialized")
        algo = self.algorithm
        observers = self.observers
        actions = self._step_actions
        stop = self.stop
        k = self.step_count
        try:
            for _ in range(n):
                if stop.reason is not None:
                    raise Interrupted(self.time_of(k), k, stop.reason)
                if actions:
                    t = self.time_of(k)
                    for m in actions:
                        m.step_starting(self, k, t)
                algo.do_step(k)
                k += 1
                self.step_count = k
                if observers:
                    t = self.time_of(k)
                    for o in observers:
                        o.step_complete(self, k, t)
        except (SimulationError, Interrupted) as exc:
            self._fail(exc)
            raise
        except KeyboardInterrupt as exc:  # not an Exception, but it ends the run the same way: data kept
            err = self._interruption(k, exc)
            self._fail(err)
            raise err from None
        except Exception as exc:  # a manipulator or observer failed: stop the same way, keep the data
            self._keep = False  # and which instance was involved is unknown: free them all
            err = SimulationError(f"run stopped at t={self.time_of(k):.12g} (step {k}): {type(exc).__name__}: "
                                  f"{exc}", time=self.time_of(k), step=k, call="master")
            self._fail(err)
            raise err from exc

    def simulate_until(self, stop_time: float) -> None:
        n = steps_of(stop_time - self.system.start_time, self.system.base_step, "stop time")
        if n < self.step_count:
            raise ConfigError(f"stop time {stop_time!r} is before the current time {self.time!r}")
        self.step(n - self.step_count)

    def run(self) -> None:
        """Step to the stop time given to ``setup``."""
        if self.n_steps is None:
            raise ConfigError("no stop time: give one to setup()")
        self.step(self.n_steps - self.step_count)

    def _fail(self, exc: BaseException) -> None:
        self.error = exc
        self.phase = "failed"
        if isinstance(exc, Interrupted):  # the user stops: free everything, as without a pool
            self._keep = False

    def _interruption(self, step: int, exc: KeyboardInterrupt) -> Interrupted:
        """The :class:`Interrupted` for a KeyboardInterrupt caught at ``step`` (its text kept as the reason)."""
        if isinstance(exc, Interrupted):
            return exc
        text = str(exc)
        return Interrupted(self.time_of(step), step, f"KeyboardInterrupt: {text}" if text else "KeyboardInterrupt")

    def terminate(self) -> list[str]:
        """Tell observers the run ended, then terminate and free every FMU (with a pool: give back those
        that did not fail, unless the run was interrupted). Idempotent; returns problems."""
        if self.phase == "terminated":
            return []
        problems: list[str] = []
        if self.phase in ("initialized", "failed"):
            for o in self.observers:
                try:
                    o.simulation_ended(self, self.step_count, self.time, self.error)
                except Exception as exc:  # an observer must not keep FMUs alive
                    problems.append(f"observer {type(o).__name__}: {exc}")
        for sim in self.simulators.values():
            problems.extend(sim.close(keep=self._keep))
        self.phase = "terminated"
        return problems

    def __enter__(self) -> "Execution":
        return self

    def __exit__(self, *exc) -> None:
        self.terminate()

    # ------------------------------------------------------------------ values
    def get(self, qualified: str) -> float:
        """Current value of a Real variable (exposed: as last read; otherwise read now)."""
        inst, var = split_name(qualified)
        sim = self.simulators[inst]
        if var in sim.index_of:
            return sim.values[sim.index_of[var]]
        return sim.get_real([var])[0]

    def set_value(self, qualified: str, value: Any) -> None:
        inst, var = split_name(qualified)
        sim = self.simulators[inst]
        if var not in sim.info.variables:
            raise ConfigError(f"'{qualified}' does not exist")
        sim.set_values({var: value}, self.time)


# ------------------------------------------------------------------------------------------------
# one call: run a system
# ------------------------------------------------------------------------------------------------
@dataclass
class RunResult:
    """What a run produced. ``status`` is "ok", "error" (an FMU or the master failed) or "interrupted"
    (:class:`Interrupted`); ``harness.run.classify`` adds "diverged" (design §3.6 summary.json)."""

    status: str
    message: str
    t_end: float
    steps: int
    wall_s: float
    rtf: float
    series: TimeSeries | None
    warnings: list[str]
    error: BaseException | None = None
    fmu_log: dict[str, list[str]] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def raise_for_status(self) -> "RunResult":
        if self.error is not None:
            raise self.error
        return self

    def summary(self) -> dict[str, Any]:
        return {"status": self.status, "message": self.message, "t_end": self.t_end, "steps": self.steps,
                "wall_s": self.wall_s, "rtf": self.rtf}


def simulate(system: System, stop_time: float | None = None, *, algorithm: str | None = None,
             record: Iterable[str] | None = None, interval: float | None = None,
             csv: str | os.PathLike | None = None, observers: Iterable[Observer] = (),
             manipulators: Iterable[Manipulator] = (), raise_on_error: bool = False,
             stop: StopRequest | None = None, pool: InstancePool | None = None) -> RunResult:
    """Run ``system`` to ``stop_time`` (default: ``system.stop_time``), recording ``record`` (default every
    output) every ``interval`` (default the base step). A ConfigError is raised before anything runs; an
    FMU failure gives status "error" with the data recorded until then (``raise_on_error``: raise it,
    with the partial result as ``exc.result``). A KeyboardInterrupt during initialization or stepping, or
    ``stop`` set (e.g. by :func:`stop_on_sigint`), gives status "interrupted" the same way (every FMU freed,
    the rows kept; ``raise_on_error`` raises the :class:`Interrupted`). ``pool``: take instances kept by
    earlier runs from it (reset instead of instantiated) and give back those that did not fail
    (harness/pool.py); default: instantiate and free every FMU."""
    if algorithm is not None and algorithm not in ALGORITHMS:
        raise ConfigError(f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    ex = Execution(system, algorithm=algorithm, stop=stop, pool=pool)
    recorder = ex.add_observer(Recorder(record, interval=interval, csv=csv))
    for o in observers:
        ex.add_observer(o)
    for m in manipulators:
        ex.add_manipulator(m)
    wall0 = _time.perf_counter()
    try:
        ex.setup(stop_time)
        if ex.n_steps is None:
            raise ConfigError("no stop time: give one or set system.stop_time")
        ex.initialize()
        ex.run()
    except (SimulationError, Interrupted):
        pass  # kept in ex.error: the result says what happened
    finally:
        problems = ex.terminate()
    wall = _time.perf_counter() - wall0
    t_end = ex.time
    simulated = t_end - ex.system.start_time
    err = ex.error
    message = str(err) if err is not None else "ok"
    if problems:
        message += " (cleanup: " + "; ".join(problems) + ")"
    status = "ok" if err is None else "interrupted" if isinstance(err, Interrupted) else "error"
    result = RunResult(status=status, message=message, t_end=t_end,
                       steps=ex.step_count, wall_s=wall, rtf=simulated / wall if wall > 0 else math.inf,
                       series=recorder.series if recorder.series is not None else recorder.result(),
                       warnings=list(ex.warnings), error=err, fmu_log=ex.fmu_log)
    if err is not None:
        err.result = result
        if raise_on_error:
            raise err
    return result


# ------------------------------------------------------------------------------------------------
# controller update modes (design §3.5)
# ------------------------------------------------------------------------------------------------
UPDATE_MODES = ("A", "B", "C")


def apply_update_mode(system: System, controller: str, mode: str, interval: float, *,
                      parameter: str = "model_update_interval", controller_first: bool = True) -> System:
    """Configure ``controller`` for update mode A, B or C with update ``interval`` (seconds), in place.

    A: stepped at the plant step (the smallest multiplier among the instances it feeds; 1 if none), its
       parameter ``model_update_interval`` = interval (the FMU must declare it: the controller holds
       its model quantities itself), no delay;
    B: multiplier = interval / base step (output held between its steps), no delay;
    C: as B, plus delay 1 (one controller sample) on every connection leaving the controller.
    In B and C the parameter is set to the interval too if the FMU declares it (it then refreshes at each
    of its own steps). ``controller_first``: under Gauss-Seidel, move the controller just before the first
    instance it feeds, if the order has it later (so B applies the command from samples at t_k from t_k).
    Call it after the connections are made. ``system.update_modes`` records the choice (SSP annotation).
    """
    mode = str(mode).upper()
    if mode not in UPDATE_MODES:
        raise ConfigError(f"update mode {mode!r} is not one of {', '.join(UPDATE_MODES)}")
    inst = system._instance(controller)
    n = steps_of(interval, system.base_step, f"update interval of '{controller}'")
    if n < 1:
        raise ConfigError(f"update interval {interval!r} s of '{controller}' is shorter than the base step")
    declared = parameter in inst.info.variables and inst.info.variables[parameter].causality == "parameter"
    if mode == "A" and not declared:
        raise ConfigError(f"update mode A needs parameter '{controller}.{parameter}', which "
                          f"{inst.info.model_name} does not declare")
    if declared:
        inst.parameters[parameter] = float(interval)
    fed = {c.dst_instance for c in system.connections_from(controller)} - {controller}
    plant_rate = min((system.instances[d].step_multiplier for d in fed if d in system.instances), default=1)
    inst.step_multiplier = plant_rate if mode == "A" else n
    for c in system.connections_from(controller):
        system.set_delay(c, 1 if mode == "C" else 0)
    system.update_modes[controller] = {"mode": mode, "interval": float(interval)}
    if controller_first and system.algorithm == "gauss-seidel":
        order = system.gauss_seidel_order()
        targets = {c.dst_instance for c in system.connections_from(controller)} - {controller}
        pos = order.index(controller)
        first = min((order.index(t) for t in targets), default=pos)
        if first < pos:
            order.pop(pos)
            order.insert(first, controller)
            system.order = order
    return system
