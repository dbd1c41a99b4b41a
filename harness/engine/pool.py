"""FMU instances kept across runs: ``fmi2Reset`` instead of ``fmi2FreeInstance`` + ``fmi2Instantiate``.

Why: a pythonfmu 0.7.0 FMU leaks ~3 KiB in every ``fmi2Instantiate`` (its wrapper re-runs the slave module's
source and never releases the MRO lists and reprs it builds; docs/reliability.md, Memory), so a process
running the 6-link study again and again grew 12.6 KiB per run. Its ``fmi2Reset`` only builds a new instance
of the class already found (no module run), and leaves next to nothing behind: 0.1-0.3 Python blocks per
reset cycle over 1000 cycles of each of the 39 catalog FMUs, against 37-49 per instantiation
(tests/reliability/test_long_runs.py checks 400 cycles of three kinds; docs/reliability.md, Memory). A
run that reuses an instance starts from the same state as a fresh one (FMI 2.0 §2.1.6: after
``fmi2Reset`` the FMU is as after ``fmi2Instantiate``); tests/reliability/test_instance_reuse.py checks
results.csv byte for byte.

What is kept: an instance whose run ended with it terminated, or never initialized (another instance failed
during setup). An instance that failed (Discard, Error, Fatal, an exception), any instance of an
interrupted run, and every instance of a run stopped by an exception in the master's loop (the culprit is
unknown) are freed as before. Kept instances wait in the state they ended in; ``take`` resets them
(the FMU's own reset, so any FMU, ours or not, gets the call the standard defines) and a reset that fails
frees the instance and lets the caller instantiate a fresh one.

Key: the FMU's content hash, model identifier and instance name (an FMU keeps the name it was instantiated
with). ``max_idle`` bounds what waits (least recently used freed first).

The process-wide pool (:func:`shared_pool`) is what ``harness.runs.run.run_scenario`` uses, so variants, sweeps,
the update-rate study and reproduce reuse instances within each process (workers included). Setting the
environment variable ``FLEXARM_REUSE_INSTANCES=0`` turns it off (every run instantiates and frees, as
before). Idle instances are freed at interpreter exit by an atexit hook registered again at every
``give``, so it runs before the exit-time hooks of the FMU libraries (docs/pythonfmu-quirks.md Q15), which atexit
runs in reverse order of registration.
"""
from __future__ import annotations

import atexit
import collections
import ctypes
import os
import threading
from dataclasses import dataclass
from typing import Any, Hashable

__all__ = ["InstancePool", "PooledInstance", "shared_pool", "reuse_enabled", "free_instance"]

ENV = "FLEXARM_REUSE_INSTANCES"


def free_instance(fmu: Any, flush: bool = True) -> None:
    """fmi2FreeInstance of FMPy's FMU2Slave ``fmu`` (FMPy then releases the library). For an FMU built
    with pythonfmu (its library exports ``finalizePythonInterpreter``), ``flush`` first makes a call that
    empties the instance's log queue (fmi2GetReal of no variables): pythonfmu 0.7.0 crashes freeing an
    instance with queued messages, e.g. what its ``__init__`` logged at fmi2Instantiate or fmi2Reset
    (docs/pythonfmu-quirks.md Q16). Not for an instance that failed with Error or Fatal (the wrapper has let go
    of it, pythonfmu quirk Q3; its queue was flushed before the exception was reported)."""
    if flush:
        try:
            fmu.dll.finalizePythonInterpreter  # noqa: B018  (a pythonfmu library: the symbol exists)
        except AttributeError:
            pass
        else:
            try:
                fmu.fmi2GetReal(fmu.component, (ctypes.c_uint * 0)(), 0, (ctypes.c_double * 0)())
            except Exception:  # the free below is still the right thing to do
                pass
    fmu.freeInstance()


@dataclass
class PooledInstance:
    """An instantiated FMU waiting for its next run: FMPy's FMU2Slave (library loaded, component live) and
    the logger channel its callbacks were given at fmi2Instantiate (they must live as long as the
    component: the FMU may keep the pointer)."""

    fmu: Any
    channel: Any


class InstancePool:
    """Idle FMU instances by key; ``take`` hands one out (reset by the caller), ``give`` keeps one."""

    def __init__(self, max_idle: int = 32, *, exit_hook: bool = False):
        if max_idle < 0:
            raise ValueError(f"max_idle must be >= 0, got {max_idle}")
        self.max_idle = int(max_idle)
        self._idle: collections.OrderedDict[tuple, PooledInstance] = collections.OrderedDict()
        self._lock = threading.Lock()
        self._exit_hook = exit_hook
        self._serial = 0
        self.taken = 0  # instances handed out again
        self.given = 0  # instances kept
        self.freed = 0  # instances this pool freed (evicted, closed, or a failed reset reported by the caller)

    def __len__(self) -> int:
        return len(self._idle)

    def take(self, key: Hashable) -> PooledInstance | None:
        """The least recently kept instance under ``key``, removed from the pool; None if there is none."""
        with self._lock:
            for k in self._idle:
                if k[0] == key:
                    self.taken += 1
                    return self._idle.pop(k)
        return None

    def give(self, key: Hashable, instance: PooledInstance) -> None:
        """Keep ``instance`` under ``key`` (an instance may be kept once); frees the least recently used
        beyond ``max_idle``."""
        instance.channel.sink = None  # silent until the next run points it at its log
        evicted = []
        with self._lock:
            self._serial += 1
            self._idle[(key, self._serial)] = instance
            self.given += 1
            while len(self._idle) > self.max_idle:
                evicted.append(self._idle.popitem(last=False)[1])
        for inst in evicted:
            self._free(inst)
        if self._exit_hook:  # keep it the last registered: atexit runs it before the libraries' exit calls
            atexit.unregister(self.close)
            atexit.register(self.close)

    def _free(self, instance: PooledInstance, flush: bool = True) -> None:
        self.freed += 1
        try:
            free_instance(instance.fmu, flush)
        except Exception:  # an instance that cannot be freed cannot be used either: forget it
            pass
        instance.channel.sink = None

    def discard(self, instance: PooledInstance) -> None:
        """Free an instance taken from this pool that cannot be used (its reset failed: not flushed, the
        wrapper may have let go of it)."""
        self._free(instance, flush=False)

    def close(self) -> None:
        """Free every idle instance (the pool stays usable)."""
        with self._lock:
            idle = list(self._idle.values())
            self._idle.clear()
        for inst in idle:
            self._free(inst)

    def __enter__(self) -> "InstancePool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


_SHARED: InstancePool | None = None
_SHARED_LOCK = threading.Lock()


def reuse_enabled() -> bool:
    """Whether runs reuse instances: not when ``FLEXARM_REUSE_INSTANCES`` is 0, false, no or off."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


def shared_pool() -> InstancePool:
    """This process's pool (created on first use; its idle instances are freed at exit)."""
    global _SHARED
    with _SHARED_LOCK:
        if _SHARED is None:
            _SHARED = InstancePool(exit_hook=True)
        return _SHARED
