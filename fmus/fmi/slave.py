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

The pythonfmu 0.7.0 / FMPy 0.3.32 behaviour this works around is docs/pythonfmu-quirks.md (Q1-Q17), the
repairs fmus/fmi/repairs.py. The parts: fmus/fmi/variables.py (declarations), fmus/fmi/hotpath.py (the
per-step buffer), fmus/fmi/state.py (save/restore), fmus/fmi/xml.py (the model description),
fmus/fmi/bundle.py (the manifest and the bundled packages).
"""
from __future__ import annotations

import math
from typing import Any, ClassVar, Iterable

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Status

from .bundle import check_origins, read_config
from .hotpath import HotPath
from .repairs import (SlaveMeta, compensate_wrapper_release, describe, drop_repeated_path, fmi_callback,
                      release_wrapper_state_at_exit, resource_dir)
from .state import SavedState
from .errors import FmuFatalError
from .variables import Declarations, Group
from .xml import ModelDescription

__all__ = ["FlexarmSlave"]

RUNTIME_ATTRS = frozenset({"_hot", "_trial_stale"})
"""Bookkeeping attributes the base class adds after __init__ (neither variables nor state)."""

_ndarray = np.ndarray
_isfinite = math.isfinite
_sum = np.add.reduce


class FlexarmSlave(Declarations, SavedState, ModelDescription, Fmi2Slave, metaclass=SlaveMeta):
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
        self._held_log: list[tuple] | None = []  # messages logged before the first callback (pythonfmu quirk Q16)
        self._in_fmu = "logger" in kwargs  # only the C++ wrapper passes a logger
        self.resources = resource_dir(self.resources)
        self._config = read_config(self.resources)
        if self._config.get("model_name"):
            self.modelName = self._config["model_name"]
        self._start_overrides: dict[str, Any] = dict(self._config.get("start_values", {}))
        self.settings: dict[str, Any] = dict(self._config.get("settings", {}))
        """Build-time configuration of a generic slave (``build_fmu(settings=...)``)."""
        self._used_overrides: set[str] = set()
        self._groups: dict[str, Group] = {}
        self._state_names: list[str] = []
        self._constant_names: list[str] = []
        self._feedthrough: list[str] = []
        self._initialized = False
        self._terminated = False
        self._dead: str | None = None  # why the instance failed with fmi2Fatal (then every call is refused)
        self._h_ok = math.nan  # the step size do_step last accepted (nan: check the next one)
        self._t_limit = math.inf  # the stop time given to fmi2SetupExperiment, plus round-off
        self._params_dirty = False
        self._outputs_stale = False
        self._current_time = 0.0
        self._name_cache: dict[tuple, list[str]] = {}
        if self._in_fmu:
            drop_repeated_path(kwargs.get("resources"))
            release_wrapper_state_at_exit(self.resources)
            check_origins(self)
        self._base_attrs = frozenset(self.__dict__) | {"_base_attrs"}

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
    def log_error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    def log_warning(self, message: str) -> None:
        self.log(message, Fmi2Status.warning)

    def uncovered_attributes(self) -> list[str]:
        """Instance attributes that are neither variables, declared state nor declared constants:
        each one is a piece of state that save/restore and rollback would silently miss."""
        known = (self._base_attrs | set(self._groups) | set(self._state_names) | set(self._constant_names)
                 | RUNTIME_ATTRS)
        return sorted(k for k in self.__dict__ if k not in known)

    # ------------------------------------------------------------------ failure paths
    def _fatal(self, message: str):
        """Log, make the wrapper's double release harmless, raise: the master gets fmi2Fatal. From then on
        every call is refused (``_dead``, Q17)."""
        d = self.__dict__
        if d.get("_dead") is None:
            d["_dead"] = message
        d["_h_ok"] = math.nan  # do_step takes its checking path, which refuses
        self.log(message, Fmi2Status.error)
        if self._in_fmu:
            compensate_wrapper_release(self)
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
    @fmi_callback
    def terminate(self):
        self._terminated = True
        self._h_ok = math.nan
    @fmi_callback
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

    get_integer = fmi_callback(Fmi2Slave.get_integer)
    get_boolean = fmi_callback(Fmi2Slave.get_boolean)
    get_string = fmi_callback(Fmi2Slave.get_string)
    @fmi_callback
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

    set_integer = fmi_callback(Fmi2Slave.set_integer)
    set_boolean = fmi_callback(Fmi2Slave.set_boolean)
    set_string = fmi_callback(Fmi2Slave.set_string)

    @fmi_callback
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        self._release_held_log()
        self._current_time = float(start_time)
        if stop_time is not None and math.isfinite(stop_time):  # a step may end there, not beyond
            self._t_limit = float(stop_time) + 1e-6 * max(1.0, abs(float(stop_time)))  # round-off of any master

    @fmi_callback
    def enter_initialization_mode(self):
        self._release_held_log()  # a host that skipped fmi2SetupExperiment

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: str | None = None, debug=None):
        """pythonfmu's ``log``, except that messages logged while the instance is being built (``__init__``,
        at fmi2Instantiate or fmi2Reset) are held until its first callback (pythonfmu quirk Q16)."""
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

    @fmi_callback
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
            self._fatal(f"exit_initialization_mode: initialize failed: {describe(exc)}")
        bad = self._first_nonfinite(self._checked_after_step())
        if bad:
            self._fatal(f"exit_initialization_mode: '{bad[0]}' is {bad[1]} after initialization")

    def do_step(self, current_time: float, step_size: float) -> bool:
        snapshot = None
        try:
            d = self.__dict__
            # one comparison per step; a new step size, or a step past the stop time, takes the checks
            if step_size != d["_h_ok"] or current_time + step_size > d["_t_limit"]:
                problem = self._step_problem(current_time, step_size)
                if problem is not None:
                    return self._step_failed(current_time, step_size, problem, None)
            hot = d.get("_hot") or self._build_hot()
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
                                     f"{describe(exc)}; step rejected, state rolled back", snapshot)

    MAX_SUBSTEPS: ClassVar[int] = 100_000
    """A slave with an ``internal_step`` parameter integrates each doStep in substeps of at most that: more
    than this many in one doStep (minutes of work the master cannot interrupt) is refused."""

    def _step_problem(self, t: float, h: float) -> str | None:
        """Why fmi2DoStep(t, h) cannot be taken (None: it can). Calls out of order fail (fmi2Fatal, Q17: the
        nearest pythonfmu allows to fmi2Error); a step size this FMU cannot take is Discard, FMI's way to ask
        the master for a smaller one."""
        d = self.__dict__
        if d.get("_dead") is not None:
            self._fatal(f"fmi2DoStep(t={t:.9g}) refused: the instance failed earlier ({d['_dead']}); only "
                        "fmi2FreeInstance may follow")
        if not self._initialized or self._terminated:
            self._fatal(f"fmi2DoStep(t={t:.9g}) called {'after fmi2Terminate' if self._terminated else 'before'}"
                        f"{'' if self._terminated else ' the end of initialization (fmi2ExitInitializationMode)'}; "
                        "FMI 2.0 allows it only in the step mode")
        if not (math.isfinite(h) and h > 0.0):
            return "communication step size must be finite and > 0"
        if t + h > d["_t_limit"]:
            return (f"the step would end at t = {t + h:.9g}, beyond the stop time given to fmi2SetupExperiment; "
                    "step rejected, state unchanged")
        internal = d.get("internal_step")
        if isinstance(internal, float) and internal > 0 and h / internal > self.MAX_SUBSTEPS:
            return (f"communication step size h = {h:.9g} s needs {h / internal:.3g} internal steps of "
                    f"internal_step = {internal:g} s (at most {self.MAX_SUBSTEPS} per doStep); take smaller "
                    "communication steps; step rejected, state unchanged")
        d["_h_ok"] = h
        return None

    def _build_hot(self) -> HotPath:
        hot = self.__dict__["_hot"] = HotPath(self)
        return hot

    def _refresh_feedthrough(self) -> None:
        """Recompute the direct-feedthrough outputs after an input changed (NaN if that fails)."""
        self._outputs_stale = False
        try:
            self.update_outputs()
        except Exception as exc:
            self.log(f"update_outputs failed: {describe(exc)}; outputs set to NaN", Fmi2Status.error)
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
