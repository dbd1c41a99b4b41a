"""One FMI 3.0 Model Exchange FMU instance as the Model Exchange master drives it (harness/engine/me.py):
FMPy's FMU3Model for loading, its raw ctypes functions with preallocated arrays for the calls, every status
checked, and the FMU's messages kept per instance. What observers read (``info``, ``expose``, ``values``) is
the same as on a co-simulation :class:`~harness.engine.slave.Simulator`, so the Recorder, the divergence
monitor and the progress bar serve both paths.

pythonfmu3 quirks a host must mind (docs/pythonfmu3-quirks.md): the logMessage callback must never be NULL
(M14: the first message would crash the host), and the start time of fmi3EnterInitializationMode is
dropped (M5: the master sets the time in Event Mode before the first fmi3UpdateDiscreteStates).
"""
from __future__ import annotations

import ctypes
from typing import Any, Mapping, Sequence

import numpy as np

from .errors import ConfigError, SimulationError
from .fmu import FmuInfo, extract_fmu
from .slave import FmuLog

__all__ = ["MeUnit", "FMI3_STATUS"]

FMI3_STATUS = {0: "fmi3OK", 1: "fmi3Warning", 2: "fmi3Discard", 3: "fmi3Error", 4: "fmi3Fatal"}
_DOUBLE, _VR = ctypes.c_double, ctypes.c_uint32


def f64_buffer(n: int) -> tuple[Any, np.ndarray]:
    """A ctypes double array of n entries and a numpy view of it (one allocation, reused by every call)."""
    arr = (_DOUBLE * max(n, 1))()
    return arr, np.ctypeslib.as_array(arr)[:n]


def vr_array(vrs: Sequence[int]):
    return (_VR * max(len(vrs), 1))(*vrs)


class MeUnit:
    """One ME FMU instance and its preallocated call buffers."""

    def __init__(self, name: str, info: FmuInfo, log: FmuLog):
        if info.interface != "me":
            raise ConfigError(f"instance '{name}': {info.model_name} is not an FMI 3.0 Model Exchange FMU")
        if info.n_event_indicators:
            raise ConfigError(f"instance '{name}': {info.model_name} declares {info.n_event_indicators} event "
                              "indicators; state events are not handled by this master (time events are)")
        from fmpy.fmi3 import FMU3Model

        self.name, self.info, self._log = name, info, log
        self.unzipdir = extract_fmu(info)
        try:
            self.fmu = FMU3Model(guid=info.guid, unzipDirectory=str(self.unzipdir),
                                 modelIdentifier=info.model_identifier, instanceName=name)
        except Exception as exc:  # fmpy raises a bare Exception when no binary fits this platform
            raise ConfigError(f"{info.path}: cannot load the FMU binary of instance {name!r} on this platform "
                              f"({' '.join(str(exc).split())})") from None
        self.f = f = self.fmu._functions  # raw ctypes functions, argtypes set by FMPy; statuses checked here
        self.set_time, self.set_x = f["fmi3SetTime"], f["fmi3SetContinuousStates"]
        self.get_dx, self.set_f64, self.get_f64 = (f["fmi3GetContinuousStateDerivatives"], f["fmi3SetFloat64"],
                                                   f["fmi3GetFloat64"])
        self.nx = info.n_states
        self.x_arr, self.x_view = f64_buffer(self.nx)
        self.dx_arr, self.dx_view = f64_buffer(self.nx)
        self.x_slice = slice(0, 0)
        self.inst = None
        self.state = "loaded"  # loaded, instantiated, initializing, running, failed, freed
        self.last_status = 0
        self.index_of: dict[str, int] = {}
        self.exposed: list[str] = []
        self.values = np.zeros(0)
        self._logger = None

    # ------------------------------------------------------------------ observers' view
    def expose(self, variable: str, lazy: bool = False) -> int:
        """Have ``variable`` (Real) read at every observation instant; its index in ``values``. (``lazy``, the
        co-simulation unit's read-on-recording-steps, means nothing here: every exposed value is read at each
        observation instant, which is a recording instant.)"""
        if variable in self.index_of:
            return self.index_of[variable]
        v = self.info.variables.get(variable)
        if v is None:
            raise ConfigError(f"'{self.name}.{variable}' does not exist")
        if v.type != "Real":
            raise ConfigError(f"'{self.name}.{variable}' is {v.type}; only Float64 variables can be recorded")
        self.index_of[variable] = len(self.exposed)
        self.exposed.append(variable)
        return self.index_of[variable]

    def refresh(self, t: float | None = None, step: int | None = None) -> None:
        """Nothing to read (the values are current at each observation instant): the observers' interface."""

    def finalize(self) -> None:
        self._exp_vrs = vr_array([self.vr(v) for v in self.exposed])
        self._exp_arr, self.values = f64_buffer(len(self.exposed))

    def read_exposed(self, t: float) -> None:
        n = len(self.exposed)
        if n:
            self.check(self.get_f64(self.inst, self._exp_vrs, n, self._exp_arr, n), "fmi3GetFloat64", t)

    # ------------------------------------------------------------------ calls
    def vr(self, name: str) -> int:
        return self.info.variables[name].value_reference

    def error(self, call: str, status: int | None, t: float | None, detail: str = "") -> SimulationError:
        self.state = "failed"
        self.last_status = 3 if status is None else status
        label = FMI3_STATUS.get(status, f"status {status}") if status is not None else None
        msgs = [m for s, m in self._log.messages[self.name] if s >= 1]
        when = "" if t is None else f" at t={t:.12g}"
        text = f"FMU instance '{self.name}' ({self.info.model_name}): {call}{when}" + (f" returned {label}" if label else "")
        text += detail
        recent = [m for m in msgs[-4:] if "Fatal py exception" not in m]  # the wrapper's echo adds nothing
        if recent:
            text += "; FMU log: " + " | ".join(recent)
        return SimulationError(text, instance=self.name, call=call, time=t, status=label, fmu_messages=msgs)

    def check(self, status: int, call: str, t: float | None = None) -> None:
        if status > 1:
            raise self.error(call, status, t)
        if status == 1:
            self.last_status = 1

    def call(self, name: str, *args, t: float | None = None) -> None:
        self.check(self.f[name](self.inst, *args), name, t)

    def instantiate(self) -> None:
        """fmi3InstantiateModelExchange with a logger that is never NULL (M14); pythonfmu3 delivers its
        non-debug messages whatever loggingOn says."""
        log, name = self._log, self.name

        def logger(env, status, category, message):
            log.add(name, int(status), message.decode("utf-8", "replace") if message else "")

        try:
            self.fmu.instantiate(loggingOn=False, logMessage=logger)
        except Exception as exc:
            raise self.error("fmi3InstantiateModelExchange", None, None,
                             f" failed: {' '.join(str(exc).split())}") from None
        self._logger = self.fmu.logMessage  # the ctypes callback must outlive the instance
        self.inst = self.fmu.component
        self.state = "instantiated"

    def set_values(self, values: Mapping[str, float], t: float | None = None) -> None:
        if not values:
            return
        names = list(values)
        for n in names:
            if self.info.variables[n].type != "Real":
                raise ConfigError(f"'{self.name}.{n}' is {self.info.variables[n].type}; only Float64 values are set")
        arr = (_DOUBLE * len(names))(*[float(values[n]) for n in names])
        self.check(self.set_f64(self.inst, vr_array([self.vr(n) for n in names]), len(names), arr, len(names)),
                   "fmi3SetFloat64", t)

    def get(self, names: Sequence[str], t: float | None = None) -> np.ndarray:
        arr, view = f64_buffer(len(names))
        self.check(self.get_f64(self.inst, vr_array([self.vr(n) for n in names]), len(names), arr, len(names)),
                   "fmi3GetFloat64", t)
        return view.copy()

    def get_states(self, t: float) -> np.ndarray:
        if self.nx:
            self.check(self.f["fmi3GetContinuousStates"](self.inst, self.x_arr, self.nx), "fmi3GetContinuousStates", t)
        return self.x_view.copy()

    def update_discrete_states(self, t: float) -> tuple[bool, bool, bool, float | None]:
        """(discrete states need another update, terminate, continuous states changed, next event time)."""
        flags = [ctypes.c_bool(False) for _ in range(5)]
        nxt = _DOUBLE(0.0)
        self.check(self.f["fmi3UpdateDiscreteStates"](self.inst, *[ctypes.byref(b) for b in flags], ctypes.byref(nxt)),
                   "fmi3UpdateDiscreteStates", t)
        need, terminate, _, changed, defined = (b.value for b in flags)
        return need, terminate, changed, (nxt.value if defined else None)

    def free(self) -> list[str]:
        """Terminate (unless it failed or never initialized) and free; returns problems."""
        problems = []
        if self.inst is None:
            return problems
        if self.state in ("initializing", "running"):
            try:
                self.f["fmi3Terminate"](self.inst)
            except Exception as exc:  # pragma: no cover - pythonfmu3's terminate does nothing
                problems.append(f"'{self.name}': fmi3Terminate failed: {exc}")
        try:
            self.f["fmi3FreeInstance"](self.inst)
        except Exception as exc:  # pragma: no cover
            problems.append(f"'{self.name}': fmi3FreeInstance failed: {exc}")
        self.inst = None  # the library stays loaded (pythonfmu3's cannot be unloaded), the extraction too
        self.state = "freed"
        return problems
