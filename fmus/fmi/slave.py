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

The pythonfmu 0.7.0 / FMPy 0.3.32 behaviour this works around is docs/pythonfmu-quirks.md (Q1-Q19), the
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
_dot = np.dot
_INF = math.inf


class FlexarmSlave(Declarations, SavedState, ModelDescription, Fmi2Slave, metaclass=SlaveMeta):
    """Base of every flexarm FMU slave. Subclasses declare variables, then override the hooks
    ``validate_parameters``, ``initialize``, ``step`` and, for direct feedthrough, ``update_outputs``."""

    author = "flexarm"
    license = "MIT"
    can_save_state: ClassVar[bool] = True
    """Declare canGetAndSetFMUstate/canSerializeFMUstate (the state is complete by construction)."""
    step_failure_status: ClassVar[Fmi2Status] = Fmi2Status.discard
    """What a failed do_step reports: discard (recoverable) or fatal."""
    rollback_on_discard: ClassVar[bool] = False
    """Whether a step that fails inside the model (``step`` returns False or raises, or a result is not finite)
    leaves the instance as it was at the step start (one copy of the buffer per step, taken for a host that
    retries a discarded step without restoring a state of its own). Off by default: FMI 2.0 (4.2.3) has the
    host restore an FMU state it saved (fmi2GetFMUstate/fmi2SetFMUstate, bitwise here) to retry, and neither
    this package's master nor libcosim goes on after a discard. A build setting ``rollback_on_discard``
    overrides it per FMU. A step refused before it starts (a non-finite input, an invalid tunable parameter,
    a bad step size) never changes the state."""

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
        self._derived_stale = False  # outputs computed when read (add_output(derived=True)) are out of date
        self._inputs_checked = False  # every input was found finite since it was last set
        self._fixed_states: dict[str, tuple] = {}  # states kept in the hot path's buffer -> their shape
        if "rollback_on_discard" in self.settings:
            self.rollback_on_discard = bool(self.settings["rollback_on_discard"])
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

    def update_derived_outputs(self) -> None:
        """Compute the outputs declared ``derived`` (functions of the state that the model itself does not
        need: a tool point, an estimator's diagnostics) from the current state. Called when one of them is
        read after a step, and before a state is saved; ``initialize`` sets them like any output."""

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
    def _refuse_if_dead(self, call: str) -> None:
        dead = self.__dict__.get("_dead")
        if dead is not None:
            self._fatal(f"{call}: refused: the instance failed earlier ({dead}); only fmi2FreeInstance may follow")

    def _fatal(self, message: str):
        """Log, make the wrapper's double release harmless, raise: the master gets fmi2Fatal. From then on
        every call is refused (``_dead``, Q17)."""
        d = self.__dict__
        if d.get("_dead") is None:
            d["_dead"] = message
        d["_h_ok"] = math.nan  # do_step takes its checking path, which refuses
        hot = d.get("_hot")
        if hot is not None:  # getReal/setReal take their planning path, which refuses
            hot.get_plans.clear()
            hot.set_plans.clear()
        self.log(message, Fmi2Status.error)
        if self._in_fmu:
            compensate_wrapper_release(self)
        raise FmuFatalError(message)

    def _step_failed(self, t: float, h: float, reason: str, snapshot: tuple | None) -> bool:
        """Roll back (with a snapshot), log 'do_step(t=..., h=...): reason', report Discard (or Fatal, by
        policy)."""
        if snapshot is not None:
            self._restore(self._expand(snapshot))
            self._derived_stale = snapshot[4]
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
        """What do_step checks to be finite after the step (derived outputs are checked when computed)."""
        return [n for n in self._names("output", "local", states=True)
                if n not in self._groups or not self._groups[n].derived]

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

    def get_real(self, vrs):
        # fmi_callback's handling written out: the wrapper's Python frame is a tenth of a getReal's own cost
        try:
            d = self.__dict__
            hot = d.get("_hot")
            plan = hot.get_plans.get(tuple(vrs)) if hot is not None and d["_initialized"] else None
            if not plan:  # initialization mode, a first call, or not ours
                return self._get_real_planned(vrs)
            where, scalars, ft, derived = plan
            if ft and d["_outputs_stale"]:
                self._refresh_feedthrough()
            if derived and d["_derived_stale"]:
                self._refresh_derived()
            out = hot.buf[where].tolist()
            for k, name in scalars:
                out[k] = float(d[name])
            return out
        except FmuFatalError:
            raise
        except Exception as exc:
            self._fatal(f"get_real: {describe(exc)}")

    def _get_real_planned(self, vrs):
        """get_real without a cached plan: per-variable getters in initialization mode, else make the plan.
        (An instance that failed has no plans left: ``_fatal``; so the refusal costs the fast path nothing.)"""
        self._refuse_if_dead("get_real")
        if not self._initialized:  # initialization mode: per-variable getters (trial initialization)
            return Fmi2Slave.get_real(self, vrs)
        hot = self.__dict__.get("_hot") or self._build_hot()
        key = tuple(vrs)
        plan = hot.get_plans.get(key)
        if plan is None:
            plan = hot.get_plans[key] = hot.get_plan(key)
        if plan is False:
            return Fmi2Slave.get_real(self, vrs)
        return self.get_real(vrs)

    get_integer = fmi_callback(Fmi2Slave.get_integer)
    get_boolean = fmi_callback(Fmi2Slave.get_boolean)
    get_string = fmi_callback(Fmi2Slave.get_string)
    def set_real(self, vrs, values):
        # fmi_callback's handling written out (see get_real)
        try:
            d = self.__dict__
            hot = d.get("_hot")
            plan = hot.set_plans.get(tuple(vrs)) if hot is not None else None
            if not plan or len(values) != len(vrs):  # a first call, not inputs only, or a malformed call
                return self._set_real_planned(vrs, values)
            if not _isfinite(sum(values)):  # NaN or inf (or a finite sum that overflows): checked at the next step
                d["_inputs_checked"] = False
            where, ks, scalars = plan
            if ks is None:
                hot.buf[where] = values
            else:
                if len(ks):
                    hot.buf[where] = np.asarray(values, dtype=float)[ks]
                for k, name in scalars:
                    d[name] = float(values[k])
            d["_outputs_stale"] = True
            d["_trial_stale"] = True
        except FmuFatalError:
            raise
        except Exception as exc:
            self._fatal(f"set_real: {describe(exc)}")

    def _set_real_planned(self, vrs, values):
        """set_real without a cached plan: per-variable setters where the fast path does not apply."""
        self._refuse_if_dead("set_real")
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
        return self.set_real(vrs, values)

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
            self._derived_stale = False  # initialize sets every output
        except Exception as exc:
            self._fatal(f"exit_initialization_mode: initialize failed: {describe(exc)}")
        bad = self._first_nonfinite(self._checked_after_step())
        if bad:
            self._fatal(f"exit_initialization_mode: '{bad[0]}' is {bad[1]} after initialization")

    def do_step(self, current_time: float, step_size: float) -> bool:
        """Advance over [t, t + h]. What it checks costs what is needed: inputs only after a setReal that
        could have brought a non-finite value (see set_real), tunable parameters only after they changed,
        the results in one sum or dot product over the buffer (see HotPath), the rollback snapshot only where
        asked for (``rollback_on_discard``)."""
        snapshot = None
        try:
            d = self.__dict__
            # one comparison per step; a new step size, or a step past the stop time, takes the checks
            if step_size != d["_h_ok"] or current_time + step_size > d["_t_limit"]:
                problem = self._step_problem(current_time, step_size)
                if problem is not None:
                    return self._step_failed(current_time, step_size, problem, None)
            hot = d.get("_hot") or self._build_hot()
            if not d["_inputs_checked"] or d["_params_dirty"]:
                problem = self._refused_step()
                if problem:
                    return self._step_failed(current_time, step_size, problem, None)
            if hot.rollback:
                snapshot = self._snapshot(hot)
            token = hot.enter_errstate()  # overflow shows up as non-finite results, reported below
            try:
                accepted = self.step(current_time, step_size)
                if accepted is not False:
                    if hot.update_outputs:  # (a slave without feedthrough outputs never reads the flag)
                        self.update_outputs()
                        d["_outputs_stale"] = False
                    for name, view in hot.out_views:
                        if d[name] is not view:  # a hook rebound a vector variable: put it back in the buffer
                            hot.sync(d, hot.out_views)
                            break
                    if hot.check_list is not None:
                        finite = _isfinite(sum(hot.check_list()))
                    else:
                        finite = hot.check_dot is None or _isfinite(hot.check_dot())
                    if finite and hot.check_rest is not None:
                        finite = hot.check_rest()
                    if finite and hot.check_others:
                        finite = not self._first_nonfinite(hot.check_others)
            finally:
                hot.leave_errstate(token)
            if accepted is False:
                hot.sync(d, hot.out_views)
                return self._step_failed(current_time, step_size,
                                         f"step rejected by the model; {self._after_failure}", snapshot)
            if hot.derived:
                d["_derived_stale"] = True
            if not finite:
                bad = self._first_nonfinite(hot.after_names)  # (a sum or dot product of finite values may overflow)
                if bad:
                    return self._step_failed(current_time, step_size, f"'{bad[0]}' became {bad[1]} (not finite); "
                                             f"step rejected, {self._after_failure}", snapshot)
            d["_current_time"] = current_time + step_size
            return True
        except FmuFatalError:
            raise
        except Exception as exc:
            return self._step_failed(current_time, step_size,
                                     f"{describe(exc)}; step rejected, {self._after_failure}", snapshot)

    @property
    def _after_failure(self) -> str:
        return "state rolled back" if self.rollback_on_discard else "state left as the failed step made it"

    def _refused_step(self) -> str | None:
        """Why a step must be refused before it starts (a non-finite input, an invalid tunable parameter), or
        None; runs only after a setReal that could have brought a non-finite input, or a parameter change (the
        step size and the stop time are ``_step_problem``'s)."""
        if not self._inputs_checked:
            bad = self._first_nonfinite(self._names("input"))
            if bad:
                return f"input '{bad[0]}' is {bad[1]} (not finite); step rejected, state unchanged"
            self._inputs_checked = True
        if self._params_dirty:
            problem = self._parameter_problem()
            if problem:
                return f"{problem}; step rejected, state unchanged"
            self.parameters_changed()
            self._params_dirty = False
        return None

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
        hot.update_outputs = type(self).update_outputs is not FlexarmSlave.update_outputs
        hot.rollback = bool(self.rollback_on_discard)
        return hot

    def _refresh_derived(self) -> None:
        """Compute the derived outputs after a step (NaN if that fails)."""
        self._derived_stale = False
        d = self.__dict__
        hot = d.get("_hot") or self._build_hot()
        try:
            self.update_derived_outputs()
        except Exception as exc:
            self.log(f"update_derived_outputs failed: {describe(exc)}; outputs set to NaN", Fmi2Status.error)
            self._set_nan(hot.derived_names)
        hot.sync(d, hot.out_views)
        run = hot.derived_run
        if ((run is not None and not _isfinite(run.dot(run)))
                or not _isfinite(sum(map(d.__getitem__, hot.derived_scalars)))):
            bad = self._first_nonfinite(hot.derived_names)
            if bad:
                self.log(f"t={self._current_time:.9g}: derived output '{bad[0]}' is {bad[1]} (not finite)",
                         Fmi2Status.warning)

    def _complete_outputs(self) -> None:
        if self._derived_stale:
            self._refresh_derived()

    def _set_nan(self, names) -> None:
        for out in names:
            value = getattr(self, out)
            if isinstance(value, np.ndarray):
                value[...] = np.nan
            else:
                setattr(self, out, math.nan)

    def _refresh_feedthrough(self) -> None:
        """Recompute the direct-feedthrough outputs after an input changed (NaN if that fails)."""
        self._outputs_stale = False
        try:
            self.update_outputs()
        except Exception as exc:
            self.log(f"update_outputs failed: {describe(exc)}; outputs set to NaN", Fmi2Status.error)
            self._set_nan(self._feedthrough)
        hot = self.__dict__.get("_hot")
        if hot is not None:
            hot.sync(self.__dict__, hot.out_views)

    def _read_feedthrough(self, name: str, i: int | None):
        if self._outputs_stale and self._initialized:
            self._refresh_feedthrough()
        value = getattr(self, name)
        return value if i is None else value[i]

    def _read_derived(self, name: str, i: int | None):
        if self._derived_stale:
            self._refresh_derived()
        value = getattr(self, name)
        return value if i is None else value[i]
