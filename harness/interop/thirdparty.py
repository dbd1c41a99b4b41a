"""Third-party masters on flexarm systems: libcosim (PyPI ``libcosimpy``) and Ecos (PyPI ``ecospy``).

``simulate_with(system_or_ssp, master, stop_time, record=..., record_interval=...)`` runs a :class:`System` (or an
``.ssp`` made by ``harness.interop.ssp.export_ssp``) with that tool and returns the same :class:`RunResult` /
:class:`TimeSeries` as ``harness.engine.simulate``, so ``results.csv`` and ``summary.json`` are written by the
same code. Each tool loads the system through its own SSP parser (``CosimExecution.from_ssp_file``,
``EcosSimulation(ssp_path=...)``); only Ecos with FMUs at several rates is built through its own system
structure (``EcosSimulationStructure``), because its SSP loader ignores step-size hints.

What the tools can express, and how a flexarm system is translated (:func:`plan`; every translation is
listed in ``RunResult.warnings``):

- **ordering**: both are Jacobi-type (every FMU steps from the values of the last communication point).
  A Gauss-Seidel system raises :class:`UnsupportedByMaster`; ``algorithm="jacobi"`` runs it under Jacobi,
  which is what the fmpy master does with the same argument.
- **multi-rate** (an FMU stepped every m base steps), ``multirate=``:

  * ``"fmu-hold"``: an FMU that declares the ``sample_interval`` parameter (every flexarm controller,
    flexarm's ControllerSlave) runs at the base step with ``sample_interval = m h``: it samples at
    t0 + k m h and holds its command in between. That is bit for bit what the fmpy master does with
    multiplier m (its Jacobi: the command from the samples at t_k is applied from t_k + h).
  * ``"decimation"``: the tool's own mechanism: libcosim decimation factors (from the SSP's
    ``osp:StepSizeHint``), Ecos step-size hints (``add_model(..., step_size_hint)``). Ecos then matches the
    fmpy master; libcosim does not: it passes a decimated FMU's outputs on only when its own step of
    m h is over (``fixed_step_algorithm::transfer_variables``), so a controller's command from the samples
    at t_k reaches the motors at t_k + m h, one whole update interval later (mode C-like latency).
  * ``"auto"`` (default): fmu-hold where the FMU supports it, decimation otherwise (with a warning).
- **latency** (connection delays, update mode C): neither tool delays a connection. A controller whose
  every outgoing connection has delay 1 and that declares ``output_delay`` runs with ``output_delay = 1`` (its
  outputs hold the command of the previous sample), with fmu-hold for its rate: identical to the fmpy
  master's mode C. Any other delay raises :class:`UnsupportedByMaster`.
- **time**: libcosim counts time in integer nanoseconds: the base step and every step-size hint are passed
  as exact integers (``nanoseconds(0.01) == 10_000_000``); a step that is not a whole number of ns raises.
  Ecos keeps time as a double accumulated step by step (t += h): the FMUs see t_k to within a few ulps;
  the rows of the result are labelled t_0 + k h from the integer step count, as by the fmpy master.

Recording: the variables ``record`` (default: every Real output of every instance) at t_0 and every
``record_interval`` (a whole number of base steps). libcosim: the row at t_0 from a time-series observer (libcosim
initializes on the first step; libcosimpy's ``time_series_real_samples`` drops step-0 samples, so the C
function is called directly), the others from a last-value observer; Ecos: ``get_real`` between steps.

Both tools load the FMUs in this Python process, so the pythonfmu FMUs find libpython as they do under
FMPy (non-Python hosts need it preloaded, docs/interop.md). FMU log messages go to the tools' own console
loggers, not to ``RunResult.fmu_log``.
"""
from __future__ import annotations

import ctypes
import math
import os
import tempfile
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from harness.engine.errors import ConfigError, SimulationError
from harness.engine.execution import RunResult
from harness.engine.system import System, split_name, steps_of
from harness.engine.timeseries import TimeSeries

from .ssp import PARAMETER_SET_NAME, export_ssp, load_ssp

__all__ = [
    "MASTERS", "MULTIRATE", "UnsupportedByMaster", "MasterUnavailable", "Plan", "plan", "portable", "simulate_with",
    "available", "nanoseconds", "INSTALL_HINT",
]

MASTERS = ("libcosim", "ecos")
"""Third-party masters :func:`simulate_with` runs."""
MULTIRATE = ("auto", "fmu-hold", "decimation")
"""How an FMU stepped every m base steps is run (see the module docstring)."""

INSTALL_HINT = {
    "libcosim": "python -m pip install libcosimpy  (or: pip install 'flexarm[interop]')",
    "ecos": "apt-get install libtbb12 && python -m pip install ecospy  (or: pip install 'flexarm[interop]')",
    "container": "python -m pip install fmu-manipulation-toolbox  (or: pip install 'flexarm[interop]')",
}
_TOOL_NAMES = {"libcosim": "libcosim", "ecos": "Ecos", "container": "the FMU container",
               "portable": "a standard SSP tool (libcosim, Ecos)"}
SAMPLE_PARAMETER = "sample_interval"
"""An FMU's own sample and hold: samples every T, output held in between (flexarm's controller FMUs)."""
DELAY_PARAMETER = "output_delay"
"""An FMU's own output delay: 1 outputs the command of the previous sample (update mode C)."""


class UnsupportedByMaster(ConfigError):
    """The system uses something the chosen master cannot express; ``problems`` says what, one line each."""

    def __init__(self, master: str, problems: str | Sequence[str]):
        self.master = master
        super().__init__(problems, title=f"{_TOOL_NAMES.get(master, master)} cannot run this system as the "
                                         "fmpy master does")


class MasterUnavailable(RuntimeError):
    """The tool's Python package (or a library it needs) cannot be loaded here."""


def available(master: str) -> str | None:
    """None if ``master`` ("libcosim", "ecos" or "container") can be loaded here, else the reason."""
    try:
        if master == "libcosim":
            import libcosimpy.CosimExecution  # noqa: F401
        elif master == "ecos":
            import ecospy  # noqa: F401  (loads libecosc.so, which needs libtbb.so.12)
        elif master == "container":
            import fmu_manipulation_toolbox.container  # noqa: F401
        else:
            return f"unknown master {master!r}"
    except Exception as exc:  # ImportError, or OSError from a missing shared library
        return f"{type(exc).__name__}: {exc} (install: {INSTALL_HINT[master]})"
    return None


def _require(master: str) -> None:
    if master not in MASTERS:
        raise ConfigError(f"unknown master {master!r}; third-party masters: {', '.join(MASTERS)}")
    why = available(master)
    if why is not None:
        raise MasterUnavailable(f"{_TOOL_NAMES[master]} is not available: {why}")


def nanoseconds(seconds: float, what: str = "step", master: str = "libcosim") -> int:
    """``seconds`` as an exact integer count of nanoseconds (libcosim's time unit): 0.01 -> 10_000_000.

    UnsupportedByMaster if it is not a whole number of ns (to 1e-3 ns) or not > 0: a float step handed to
    libcosim as it is would be truncated (0.01 s -> 0 ns)."""
    x = float(seconds) * 1e9
    ns = int(round(x)) if math.isfinite(x) else 0
    if ns < 1 or abs(ns - x) > 1e-3:
        raise UnsupportedByMaster(master, f"{what} {seconds!r} s is not a whole number (>= 1) of nanoseconds, "
                                          "libcosim's time unit")
    return ns


# ------------------------------------------------------------------------------------------------ plan
@dataclass
class Plan:
    """A system as one tool runs it: a modified copy, the FMUs left to the tool's multi-rate mechanism, and
    what was changed (one line each, reported as warnings)."""

    master: str
    system: System
    decimated: dict[str, int] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def _declares(inst, name: str) -> bool:
    v = inst.info.variables.get(name)
    return v is not None and v.causality == "parameter" and v.type == "Real"


def _current(inst, name: str) -> float:
    if name in inst.parameters:
        return float(inst.parameters[name])
    v = inst.info.variables[name]
    return float(v.start) if v.start is not None else 0.0


def plan(system: System, master: str, *, multirate: str = "auto", algorithm: str | None = None) -> Plan:
    """Translate ``system`` for ``master`` ("libcosim", "ecos" or "container"); UnsupportedByMaster lists
    everything it cannot express. ``algorithm`` overrides the system's ordering (as in master.simulate)."""
    if multirate not in MULTIRATE:
        raise ConfigError(f"multirate {multirate!r} is not one of {', '.join(MULTIRATE)}")
    tool = _TOOL_NAMES.get(master, master)
    system.validate(algorithm)  # ConfigError for a broken system, before anything else
    s = system.copy()
    algorithm = algorithm or s.algorithm
    problems: list[str] = []
    notes: list[str] = []
    h = s.base_step
    if algorithm == "gauss-seidel":
        if master == "container":
            notes.append("container: Gauss-Seidel ordering as the container's sequential mode, FMUs stepped in "
                         f"the order {', '.join(s.gauss_seidel_order())}")
        else:
            problems.append(
                f"ordering: the system asks for Gauss-Seidel (order {', '.join(s.gauss_seidel_order())}); {tool}'s "
                "fixed-step algorithm steps every FMU from the values of the last communication point (Jacobi) "
                "and has no sequential mode. Run it with algorithm='jacobi' (flexarm run ... --set "
                "algorithm=jacobi), which the fmpy master then runs the same way, or use --master fmpy")
    s.algorithm = algorithm

    # latency: a controller whose every outgoing connection is delayed by one of its samples (mode C)
    delayed = [c for c in s.connections if c.delay]
    for name in dict.fromkeys(c.src_instance for c in delayed):
        inst = s.instances[name]
        out = s.connections_from(name)
        if (all(c.delay == 1 for c in out) and _declares(inst, DELAY_PARAMETER) and _declares(inst, SAMPLE_PARAMETER)
                and _current(inst, DELAY_PARAMETER) == 0.0 and multirate != "decimation"):
            for c in out:
                s.set_delay(c, 0)
            inst.parameters[DELAY_PARAMETER] = 1.0
            notes.append(f"{name}: the one-sample delay on its outputs (update mode C) runs inside the FMU as "
                         f"{DELAY_PARAMETER} = 1 ({tool} has no connection delays)")
    for c in s.connections:
        if c.delay:
            problems.append(
                f"latency: connection {c.src} -> {c.dst} is delayed by {c.delay} sample(s) of {c.src_instance}; "
                f"{tool} has no connection delays"
                + (" (the FMU's own output_delay could carry a one-sample delay on all of a controller's outputs, "
                   "but not with multirate='decimation')" if multirate == "decimation" else ""))

    # multi-rate
    decimated: dict[str, int] = {}
    for name, inst in s.instances.items():
        m = int(inst.step_multiplier)
        if m == 1:
            continue
        T = m * h
        holds = _declares(inst, SAMPLE_PARAMETER) and _current(inst, SAMPLE_PARAMETER) in (0.0, T)
        if multirate in ("auto", "fmu-hold") and holds:
            inst.parameters[SAMPLE_PARAMETER] = T
            inst.step_multiplier = 1
            notes.append(f"{name}: stepped every {m} base steps by the fmpy master; here at the base step with its "
                         f"own sample and hold, {SAMPLE_PARAMETER} = {T:.12g} s (identical results)")
            continue
        if multirate == "fmu-hold" or master == "container":
            why = (f"it does not declare the Real parameter {SAMPLE_PARAMETER!r}" if not _declares(inst, SAMPLE_PARAMETER)
                   else f"its {SAMPLE_PARAMETER} is already {_current(inst, SAMPLE_PARAMETER):.12g} s")
            problems.append(f"multi-rate: {name} is stepped every {m} base steps and cannot hold its outputs itself "
                            f"({why})" + ("; the container steps every embedded FMU at its one internal step"
                                          if master == "container" else "; use multirate='decimation'"))
            continue
        decimated[name] = m
        if master == "libcosim":
            notes.append(f"{name}: libcosim decimation factor {m} (osp:StepSizeHint {T:.12g} s); libcosim passes its "
                         f"outputs on only at the end of each of its steps, so they reach the others {T:.12g} s after "
                         f"the samples they come from, where the fmpy master applies them after {h:.12g} s")
        else:
            notes.append(f"{name}: Ecos step-size hint {T:.12g} s (decimation factor {m})")
    if problems:
        raise UnsupportedByMaster(master, problems)
    return Plan(master, s, decimated, notes)


def portable(system: System) -> Plan:
    """The system as any standard co-simulation tool will run it (what ``flexarm export-ssp`` writes by
    default): Jacobi ordering (what libcosim's and Ecos's fixed-step algorithms do with an SSP; a note says
    when the system asked for Gauss-Seidel), every FMU at the base step, a controller stepped every m base
    steps (update mode B) given its own ``sample_interval`` = m h, a one-sample delay on its outputs (mode C)
    its own ``output_delay`` = 1, mode A's ``model_update_interval`` being a parameter already. The result has
    neither step multipliers nor connection delays, so the SSP's standard content (components, connections,
    the parameter set, the OSP base step) says all of it. Anything else (an FMU without its own hold, another
    delay) is refused with one ConfigError line naming it."""
    notes = []
    if system.algorithm == "gauss-seidel":
        notes.append(f"ordering: Jacobi, where the scenario runs Gauss-Seidel (order "
                     f"{', '.join(system.gauss_seidel_order())}); SSP tools step every FMU from the values of the "
                     "last communication point")
    try:
        p = plan(system, "portable", multirate="fmu-hold", algorithm="jacobi")
    except UnsupportedByMaster as exc:
        raise ConfigError("cannot export a portable system: " + "; ".join(exc.problems)
                          + " (--as-is writes the system as flexarm's own master runs it)", title="cannot export") from None
    p.notes[:0] = notes
    return p


# ------------------------------------------------------------------------------------------------ running
def _load(system_or_ssp) -> System:
    if isinstance(system_or_ssp, System):
        return system_or_ssp
    return load_ssp(system_or_ssp)


def _record_names(system: System, record: Iterable[str] | None) -> tuple[list[str], list[str | None]]:
    if record is None:
        names = [f"{n}.{v}" for n, inst in system.instances.items()
                 for v, vi in inst.info.variables.items() if vi.causality == "output" and vi.type == "Real"]
    else:
        names = list(record)
    problems, units = [], []
    for q in names:
        try:
            inst, var = split_name(q)
        except ConfigError as exc:
            problems.append(f"recorded variable {q!r}: {exc.problems[0]}")
            continue
        if inst not in system.instances:
            problems.append(f"recorded variable {q!r}: no instance {inst!r}")
            continue
        v = system.instances[inst].info.variables.get(var)
        if v is None:
            model = system.instances[inst].info.model_name
            problems.append(f"recorded variable {q!r}: {model} has no variable {var!r}")
        elif v.type != "Real":
            problems.append(f"recorded variable {q!r} is {v.type}; only Real variables are recorded")
        else:
            units.append(v.unit)
    if problems:
        raise ConfigError(problems, title="invalid recording")
    return names, units


class _Rows:
    """Rows of a run, labelled by integer step count."""

    def __init__(self, names, units, start, h):
        self.names, self.units, self.start, self.h = names, units, start, h
        self.steps: list[int] = []
        self.rows: list[list[float]] = []

    def add(self, k: int, values: Sequence[float]) -> None:
        self.steps.append(int(k))
        self.rows.append([float(x) for x in values])

    def series(self) -> TimeSeries:
        times = np.array([self.start + k * self.h for k in self.steps], dtype=float)
        data = np.array(self.rows, dtype=float).reshape(len(self.rows), len(self.names))
        return TimeSeries(times, list(self.names), data, list(self.units))


class _ToolError(SimulationError):
    """A run stopped by the tool; a harness.engine.SimulationError (what run.classify reads), ``step`` = the
    steps completed."""

    def __init__(self, message: str, step: int, time: float | None = None, instance: str | None = None):
        super().__init__(message, instance=instance, call="doStep", time=time, step=step)


def simulate_with(system_or_ssp, master: str = "libcosim", stop_time: float | None = None, *,
                  record: Iterable[str] | None = None, record_interval: float | None = None,
                  csv: str | os.PathLike | None = None, multirate: str = "auto", algorithm: str | None = None,
                  raise_on_error: bool = False) -> RunResult:
    """Run a System (or an .ssp file) with ``master`` ("libcosim" or "ecos") to ``stop_time`` (default: the
    system's), recording ``record`` (default every Real output) every ``record_interval`` (default the base step).

    ConfigError (UnsupportedByMaster for what the tool cannot express) before anything runs;
    MasterUnavailable when the tool cannot be loaded. A failure during the run gives status "error" with the
    rows recorded until then, ``result.error`` a harness.engine.SimulationError (``raise_on_error``: raise it,
    with ``.result``)."""
    _require(master)
    system = _load(system_or_ssp)
    p = plan(system, master, multirate=multirate, algorithm=algorithm)
    s = p.system
    warnings = list(system.validate(algorithm)) + p.notes
    if master == "ecos":
        warnings.append("Ecos 0.7.2 carries on when an FMU rejects a step (fmi2Discard/fmi2Error) and does not report "
                        "it: check the results (bounds, non-finite values)")
    h, t0 = s.base_step, s.start_time
    stop = stop_time if stop_time is not None else s.stop_time
    if stop is None:
        raise ConfigError("no stop time: give one or set system.stop_time")
    n_steps = steps_of(stop - t0, h, "run length (stop - start)")
    if n_steps < 1:
        raise ConfigError(f"stop time {stop!r} is not after the start time {t0!r}")
    every = 1 if record_interval is None else steps_of(record_interval, h, "recording interval")
    if every < 1:
        raise ConfigError(f"recording interval {record_interval!r} s is shorter than the base step")
    names, units = _record_names(s, record)
    rows = _Rows(names, units, t0, h)
    runner = _run_libcosim if master == "libcosim" else _run_ecos
    err: BaseException | None = None
    wall0 = _time.perf_counter()
    try:
        done = runner(p, n_steps, names, every, rows)
    except _ToolError as exc:
        err, done = exc, exc.step
    wall = _time.perf_counter() - wall0
    series = rows.series()
    if csv is not None:
        series.to_csv(csv)
    t_end = t0 + done * h
    result = RunResult(status="error" if err else "ok", message=str(err) if err else "ok", t_end=t_end, steps=done,
                       wall_s=wall, rtf=(t_end - t0) / wall if wall > 0 else math.inf, series=series,
                       warnings=warnings, error=err, fmu_log={})
    if err is not None:
        err.result = result  # type: ignore[attr-defined]
        if raise_on_error:
            raise err
    return result


def _export(system: System, folder: Path) -> Path:
    return export_ssp(system, folder / "system.ssp")


# ----------------------------------------------------------------------------------------------- libcosim
def _libcosim_error() -> str:
    try:
        from libcosimpy._internal import get_last_error_message

        return str(get_last_error_message() or "").strip()
    except Exception:  # pragma: no cover - older libcosimpy
        return ""


def _libcosim_samples(observer, slave: int, ref: int, step: int) -> float | None:
    """One real sample at an execution step, straight from libcosimc (libcosimpy 0.0.6's
    ``time_series_real_samples`` trims every sample whose step number is 0, the initial one included)."""
    from libcosimpy._internal import libcosimc, wrap_function

    f = wrap_function(lib=libcosimc(), funcname="cosim_observer_slave_get_real_samples",
                      argtypes=[ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64, ctypes.c_size_t,
                                ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int64),
                                ctypes.POINTER(ctypes.c_int64)],
                      restype=ctypes.c_int64)
    values, steps, times = (ctypes.c_double * 1)(), (ctypes.c_int64 * 1)(), (ctypes.c_int64 * 1)()
    got = f(ctypes.cast(observer.ptr(), ctypes.c_void_p), slave, ref, step, 1, values, steps, times)
    if got < 1 or steps[0] != step:
        return None
    return float(values[0])


def _run_libcosim(p: Plan, n_steps: int, names: list[str], every: int, rows: _Rows) -> int:
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    s = p.system
    h_ns = nanoseconds(s.base_step, "base step")
    if s.start_time:
        nanoseconds(abs(s.start_time), "start time")
    for name, m in p.decimated.items():  # the hint the SSP carries must give exactly m
        nanoseconds(m * s.base_step, f"step of {name}")
    log_output_level(CosimLogLevel.WARNING)  # not one info line per FMU loaded
    with tempfile.TemporaryDirectory(prefix="flexarm_libcosim_") as tmp:
        ssp = _export(s, Path(tmp))
        try:
            ex = CosimExecution.from_ssp_file(str(ssp), step_size=h_ns)
        except AssertionError as exc:
            raise ConfigError(f"libcosim could not load {ssp.name}: {_libcosim_error() or exc}") from None
        index = {si.name.decode(): si.index for si in ex.slave_infos()}
        refs: dict[str, dict[str, int]] = {}
        cols: list[tuple[int, int]] = []
        for q in names:
            inst, var = split_name(q)
            if inst not in refs:
                refs[inst] = {v.name.decode(): int(v.reference) for v in ex.slave_variables(index[inst])}
            cols.append((index[inst], refs[inst][var]))
        by_slave: dict[int, list[int]] = {}
        for slave, ref in cols:
            by_slave.setdefault(slave, []).append(ref)
        last = CosimObserver.create_last_value()
        first = CosimObserver.create_time_series()
        ex.add_observer(last)
        ex.add_observer(first)
        for slave, ref in cols:
            first.start_time_series(slave, ref, CosimVariableType.REAL)

        def read() -> list[float]:
            got = {slave: dict(zip(r, last.last_real_values(slave, r))) for slave, r in by_slave.items()}
            return [got[slave][ref] for slave, ref in cols]

        k = 0
        try:
            if not ex.step(1):
                raise _ToolError(f"libcosim: the first step (t={s.start_time:.12g}) failed: {_libcosim_error()}", 0,
                                 s.start_time)
            k = 1
            initial = [_libcosim_samples(first, slave, ref, 0) for slave, ref in cols]
            if any(v is None for v in initial):  # pragma: no cover - libcosim records every value at step 0
                raise _ToolError("libcosim: no sample at step 0", 1, s.start_time + s.base_step)
            rows.add(0, initial)
            for slave, ref in cols:
                first.stop_time_series(slave, ref, CosimVariableType.REAL)
            if every == 1:
                rows.add(1, read())
            while k < n_steps:
                target = min(n_steps, (k // every + 1) * every)
                if not ex.step(target - k):
                    done = int(round(ex.status().current_time / h_ns)) - int(round(s.start_time * 1e9 / h_ns))
                    t = s.start_time + done * s.base_step
                    text = _libcosim_error()
                    culprit = next((n for n in s.instances if f"{n}: " in text), None)
                    raise _ToolError(f"libcosim: the step from t={t:.12g} (step {done}) failed: {text}", done, t,
                                     culprit)
                k = target
                if k % every == 0:
                    rows.add(k, read())
        finally:
            del ex  # frees (and unloads) the FMUs before the folder goes
    return k


# ----------------------------------------------------------------------------------------------- Ecos
def _ecos_value(info, name: str, value: Any):
    vtype = info.variables[name].type
    if vtype == "Real":
        return float(value)
    if vtype in ("Integer", "Enumeration"):
        return int(value)
    if vtype == "Boolean":
        return bool(value)
    return str(value)


def _run_ecos(p: Plan, n_steps: int, names: list[str], every: int, rows: _Rows) -> int:
    from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure

    s = p.system
    h = s.base_step
    has_values = any(inst.parameters or inst.start_values for inst in s.instances.values())
    with tempfile.TemporaryDirectory(prefix="flexarm_ecos_") as tmp:
        structure = None
        try:
            if p.decimated:  # Ecos's SSP loader reads no step-size hints: its own structure
                structure = EcosSimulationStructure()
                for name, inst in s.instances.items():
                    hint = inst.step_multiplier * h if name in p.decimated else None
                    structure.add_model(name, str(Path(inst.fmu).resolve()), hint)
                for c in s.connections:
                    structure.make_real_connection(f"{c.src_instance}::{c.src_variable}",
                                                   f"{c.dst_instance}::{c.dst_variable}")
                values = {f"{n}::{k}": _ecos_value(inst.info, k, v) for n, inst in s.instances.items()
                          for k, v in {**inst.parameters, **inst.start_values}.items()}
                if values:
                    structure.add_parameter_set(PARAMETER_SET_NAME, values)
                sim = EcosSimulation(step_size=h, structure=structure)
            else:
                sim = EcosSimulation(step_size=h, ssp_path=str(_export(s, Path(tmp))))
        except Exception as exc:
            raise ConfigError(f"Ecos could not load the system: {exc}") from None
        ids = [q.replace(".", "::", 1) for q in names]
        k = 0
        try:
            if not sim.init(s.start_time, PARAMETER_SET_NAME if has_values else None):
                raise _ToolError(f"Ecos: initialization failed: {EcosLib.get_last_error()}", 0, s.start_time)

            def read() -> list[float]:
                return [sim.get_real(i) for i in ids]

            rows.add(0, read())
            while k < n_steps:
                target = min(n_steps, (k // every + 1) * every)
                for _ in range(target - k):  # one call per step: a failure is then known to the step
                    before = sim.get_time()
                    after = sim.step(1)
                    if not (after > before):
                        msg = EcosLib.get_last_error()
                        raise _ToolError(f"Ecos: the step from t={s.start_time + k * h:.12g} (step {k}) failed"
                                         + (f": {msg}" if msg else ""), k, s.start_time + k * h)
                    k += 1
                if k % every == 0:
                    rows.add(k, read())
        finally:
            try:
                sim.terminate()
            except Exception:
                pass
            sim.free()
            if structure is not None:
                structure.free()
    return k
