"""MeModel: the base of flexarm's FMI 3.0 Model Exchange models, on top of pythonfmu3 0.3.4 (design §3.3).

A model reads like a Reference FMU: declarations in ``__init__``, then its equations in two hooks::

    class DampedOscillator(MeModel, Fmi3SlaveBase):        # one line, naming Fmi3SlaveBase (M1)
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_parameter("mass", unit="kg", start=1.0, description="mass m")
            self.add_input("force", unit="N", description="applied force F")
            self.add_continuous_state("x", unit="m", start=1.0, output=True, description="displacement")
            self.add_continuous_state("v", unit="m/s", output=True, description="speed")
            self.add_output("a", unit="m/s2", depends_on=("force",), description="acceleration")
        def derivatives(self):           # from states, inputs, parameters and self.time
            return [self.v, self.force / self.mass]
        def outputs(self):               # the computed outputs (a state output needs nothing)
            self.a = self.force / self.mass

Optional hooks: ``validate_parameters()`` and ``initialize()`` (exitInitializationMode; also before an
evaluation in Initialization Mode), ``parameters_changed()`` (a tunable parameter changed),
``next_event_time(t, at_start)`` and ``on_time_event(t)`` (time events), ``capture_extra()``/``restored()``
(FMU state, :mod:`fmus.fmi3.state`).

The variables live in one float64 buffer indexed by value reference (time is VR 0): a vector is an ndarray
view of it (write in place or assign), a scalar reads as a float. ``fmi3Get/SetFloat64`` and the state and
derivative calls are numpy gathers and scatters on that buffer, with the index plan cached per value-reference
list (a master passes the same lists every time; docs/pythonfmu3-quirks.md M11: pythonfmu3's per-variable
loops cost 6 times more). Outputs and derivatives are evaluated lazily, once per change of time, states,
inputs or parameters.

Errors: an exception in ``derivatives``/``outputs`` is logged (fmi3Error) and the values are NaN (M2: it must
not reach the wrapper); an invalid parameter fails exitInitializationMode (fmi3Fatal, the reason logged: M4).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from pythonfmu3 import Fmi3Causality, Fmi3SlaveBase, Fmi3Status, Fmi3Variability, Float64, ModelExchange

from ..fmi.bundle import CONFIG_FILE, check_origins, read_config
from ..fmi.repairs import resource_dir
from .declarations import Declarations
from .repairs import (DiscreteStatesResult, describe, drop_repeated_path, fatal, guarded,
                      release_wrapper_state_at_exit, wrapper_list)
from .state import SavedState
from .structure import rewrite

__all__ = ["MeModel", "CONFIG_FILE"]

EVENT_RTOL = 1e-9
"""A time event is due when the time is within this relative distance of it (a master steps to it exactly)."""


def _index(vrs):
    """A slice when the VRs are one increasing run (cheaper to gather), else an index array."""
    if vrs and all(b == a + 1 for a, b in zip(vrs, vrs[1:])):
        return slice(vrs[0], vrs[-1] + 1)
    return np.asarray(vrs, dtype=np.intp)


class MeModel(Declarations, SavedState, Fmi3SlaveBase, ModelExchange):
    """Base of flexarm's FMI 3.0 Model Exchange models (see the module docstring)."""

    can_save_state: bool = True
    """Declare canGetAndSetFMUState/canSerializeFMUState (the state is complete: fmus/fmi3/state.py)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        d = self.__dict__
        d["_buf"] = np.zeros(1)
        d["_vectors"] = {}   # vector group name -> (first VR, n)
        d["_scalars"] = {}   # scalar group name -> VR
        d["time"] = 0.0
        d["_stale_init"] = True
        self._groups = {}
        self._internal = {}
        self._state_groups = []
        self._get_plans = {}
        self._set_plans = {}
        self._initialized = False
        self._stale_out = self._stale_der = True
        self._params_dirty = False
        self._next_event = None
        self._events_started = False
        self.resources = resource_dir(self.resources)
        drop_repeated_path(self.resources)  # M13
        self._config = read_config(self.resources)
        if self._config.get("model_name"):
            self.modelName = self._config["model_name"]
        self.settings = dict(self._config.get("settings", {}))
        self._start_overrides = dict(self._config.get("start_values", {}))
        self._used_overrides = set()
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous, description="simulation time",
                                       getter=lambda: self.time), nested=False)
        self._units_of = ["s"]
        if self._config:
            check_origins(self)  # M13: this FMU's module and packages, or a clear refusal
            release_wrapper_state_at_exit(self.resources, self._config)  # M12

    # ----------------------------------------------------------------------------------- attribute access
    def __getattr__(self, name: str):
        # only reached when normal lookup fails: declared scalars live in the buffer, not in __dict__
        scalars = self.__dict__.get("_scalars")
        if scalars is not None and name in scalars:
            return float(self.__dict__["_buf"][scalars[name]])
        raise AttributeError(f"{type(self).__name__} has no attribute {name!r}")

    def __setattr__(self, name: str, value) -> None:
        d = self.__dict__
        scalars = d.get("_scalars")
        if scalars is not None:
            if name in scalars:
                d["_buf"][scalars[name]] = value
                return
            vec = d["_vectors"].get(name)
            if vec is not None:
                d["_buf"][vec[0]:vec[0] + vec[1]] = value
                return
        object.__setattr__(self, name, value)

    def _rebuild_views(self) -> None:
        d = self.__dict__
        buf = d["_buf"]
        for name, (first, n) in d["_vectors"].items():
            d[name] = buf[first:first + n]
        states = [vr for s in self._state_groups for vr in self._groups[s].vrs]
        ders = [vr for s in self._state_groups for vr in self._groups[f"der_{s}"].vrs]
        d["_state_idx"], d["_der_idx"], d["_n_states"] = _index(states), _index(ders), len(states)
        kinds = np.zeros(len(buf), dtype="U10")
        for g in self._groups.values():
            kinds[g.first:g.first + g.n] = g.kind
        kinds[0] = "time"
        d["_kinds"] = kinds
        d["_variability"] = {vr: g.variability for g in self._groups.values() for vr in g.vrs}
        d["_output_groups"] = [g for g in self._groups.values() if g.kind == "output"]

    # ----------------------------------------------------------------------------------- model hooks
    def validate_parameters(self) -> None:
        """Raise ValueError (ParameterError) naming the parameter if a value is invalid."""

    def initialize(self) -> None:
        """At exitInitializationMode after validation: set calculated states from parameters."""

    def parameters_changed(self) -> None:
        """A tunable parameter changed (after validation): rebuild what depends on it."""

    def derivatives(self):
        """Compute the state derivatives: return them in state order, or write ``self.der_<state>``."""
        raise NotImplementedError

    def outputs(self) -> None:
        """Compute the declared (non-state) outputs."""

    def next_event_time(self, t: float, at_start: bool) -> float | None:
        """The next time event: at or after t when at_start (first event iteration), else after t."""
        return None

    def on_time_event(self, t: float) -> bool:
        """A time event is due at t: update what is discrete; return True if continuous states changed."""
        return False

    # ----------------------------------------------------------------------------------- helpers
    def state_vector(self) -> np.ndarray:
        """All continuous states in state order (a view when they are contiguous)."""
        return self._buf[self._state_idx]

    def parameter_values(self) -> dict[str, Any]:
        """Every parameter's value by its declared name (vectors as copies), as controllers.constructors
        takes them (the same mapping as FlexarmSlave.parameter_values)."""
        return {g.name: (self._buf[g.first:g.first + g.n].copy() if g.size is not None else float(self._buf[g.first]))
                for g in self._groups.values() if g.kind == "parameter"}

    def _vr_name(self, vr: int) -> str:
        var = self.vars.get(vr)
        return var.name if var is not None else f"<unknown value reference {vr}>"

    # ----------------------------------------------------------------------------------- lazy evaluation
    def _prepare(self) -> None:
        """Before an evaluation: in Initialization Mode the parameters may have changed since the last one
        (outputs are initial unknowns there), so validate and initialize again; later, a changed tunable
        parameter is validated once."""
        if not self._initialized:
            self.validate_parameters()
            self.initialize()
        elif self._params_dirty:
            self._params_dirty = False
            self.validate_parameters()
            self.parameters_changed()

    def _evaluate_outputs(self) -> None:
        self.__dict__["_stale_out"] = False

        def run():
            self._prepare()
            self.outputs()
            return True

        if guarded(self, run, "outputs") is None:  # M2
            for g in self._output_groups:
                self._buf[g.first:g.first + g.n] = math.nan

    def _evaluate_derivatives(self) -> None:
        self.__dict__["_stale_der"] = False

        def run():
            self._prepare()
            result = self.derivatives()
            if result is not None:
                self._buf[self._der_idx] = result
            return True

        if guarded(self, run, "derivatives") is None:  # M2
            self._buf[self._der_idx] = math.nan
        elif not np.isfinite(self._buf[self._der_idx]).all():
            bad = self._first_nonfinite(("state", "input", "parameter"))
            self.log(f"derivatives at t = {self.time!r} are not finite" + (f" ({bad} is not finite)" if bad else ""),
                     Fmi3Status.error)

    def _first_nonfinite(self, kinds) -> str | None:
        for g in self._groups.values():
            if g.kind in kinds:
                for el, vr in zip(g.element_names(), g.vrs):
                    if not math.isfinite(self._buf[vr]):
                        return f"'{el}' = {float(self._buf[vr])!r}"
        return None

    # ----------------------------------------------------------------------------------- FMI callbacks
    def enter_initialization_mode(self):
        self._initialized = False

    def exit_initialization_mode(self):
        unknown = set(self._start_overrides) - self._used_overrides
        try:
            if unknown:
                raise ValueError(f"start_values name no variable: {sorted(unknown)}")
            self.validate_parameters()
            self.initialize()
        except Exception as exc:
            fatal(self, f"exitInitializationMode: {describe(exc)}")  # M4
        self._initialized = True
        self._params_dirty = False
        self._events_started = False
        self._stale_out = self._stale_der = True
        self._get_plans.clear()
        self._set_plans.clear()

    def set_time(self, time: float):
        d = self.__dict__
        d["time"] = time
        d["_buf"][0] = time
        d["_stale_out"] = d["_stale_der"] = True

    def get_float64(self, vrs):
        d = self.__dict__
        key = tuple(vrs)
        plan = d["_get_plans"].get(key)
        if plan is None:
            plan = self._get_plan(key)
        idx, need_out, need_der = plan
        if not d["_initialized"] and d["_stale_init"]:  # Initialization Mode: calculated states and outputs
            d["_stale_init"] = False  # follow the parameters and start values set so far
            guarded(self, self._prepare, "initialization")
        if need_out and d["_stale_out"]:
            self._evaluate_outputs()
        if need_der and d["_stale_der"]:
            self._evaluate_derivatives()
        return d["_buf"][idx].tolist()

    def _get_plan(self, key: tuple) -> tuple:
        bad = [vr for vr in key if not (0 <= vr < len(self._buf)) or not self._kinds[vr]]
        if bad:
            fatal(self, f"fmi3GetFloat64: value reference(s) {bad} name no Float64 variable of this FMU")
        kinds = set(self._kinds[list(key)].tolist()) if key else set()
        plan = (_index(list(key)), "output" in kinds, "derivative" in kinds)
        if len(self._get_plans) < 256:
            self._get_plans[key] = plan
        return plan

    def set_float64(self, vrs, values):
        key = tuple(vrs)
        d = self.__dict__
        plan = d["_set_plans"].get(key)
        if plan is None:
            plan = self._set_plan(key)
        idx, params = plan
        d["_buf"][idx] = values
        d["_stale_out"] = d["_stale_der"] = d["_stale_init"] = True
        if params:
            d["_params_dirty"] = True

    def _set_plan(self, key: tuple) -> tuple:
        problems = []
        for vr in key:
            kind = self._kinds[vr] if 0 <= vr < len(self._buf) else ""
            var = self._variability.get(vr)
            ok = (kind == "input" or (kind == "parameter" and (not self._initialized or var == "tunable"))
                  or (kind == "state" and not self._initialized))
            if not ok:
                problems.append(f"{self._vr_name(vr)} ({kind or 'not a Float64 variable'}"
                                f"{', after initialization' if self._initialized else ''})")
        if problems:
            fatal(self, "fmi3SetFloat64: cannot set " + ", ".join(problems))
        kinds = set(self._kinds[list(key)].tolist()) if key else set()
        plan = (_index(list(key)), "parameter" in kinds)
        if len(self._set_plans) < 256:
            self._set_plans[key] = plan
        return plan

    def get_number_of_continuous_states(self) -> int:
        return self._n_states

    def get_continuous_states(self):
        return wrapper_list(self._buf[self._state_idx])  # M3

    def set_continuous_states(self, values):
        d = self.__dict__
        d["_buf"][d["_state_idx"]] = values
        d["_stale_out"] = d["_stale_der"] = True

    def get_continuous_state_derivatives(self):
        d = self.__dict__
        if d["_stale_der"]:
            self._evaluate_derivatives()
        return wrapper_list(d["_buf"][d["_der_idx"]])  # M3

    def get_nominals_of_continuous_states(self, size: int):
        nominals = [v for s in self._state_groups for v in (self._groups[s].nominal or [1.0] * self._groups[s].n)]
        return nominals if len(nominals) == size else [1.0] * size

    def get_event_indicators(self):
        return []

    def update_discrete_states(self):
        result = DiscreteStatesResult()  # M6
        t = self.time
        try:
            if not self._events_started:  # the first event iteration after initialization (M5: the time of
                self._events_started = True  # the latest fmi3SetTime, which the master gives in Event Mode)
                self._next_event = self.next_event_time(t, True)
            due = self._next_event
            if due is not None and t >= due - EVENT_RTOL * max(1.0, abs(due)):
                result.valuesOfContinuousStatesChanged = bool(self.on_time_event(t))
                self._stale_out = self._stale_der = True
                nxt = self.next_event_time(t, False)
                if nxt is not None and not nxt > t:
                    raise ValueError(f"next_event_time({t!r}) returned {nxt!r}, not after t")
                self._next_event = nxt
        except Exception as exc:
            fatal(self, f"updateDiscreteStates at t = {t!r}: {describe(exc)}")  # M4
        if self._next_event is not None:
            result.nextEventTimeDefined = True
            result.nextEventTime = float(self._next_event)
        return result

    def terminate(self):
        pass

    # ----------------------------------------------------------------------------------- model description
    def to_xml(self, model_options: dict | None = None):
        unknown = set(self._start_overrides) - self._used_overrides
        if unknown:
            raise ValueError(f"start_values name no variable of {type(self).__name__}: {sorted(unknown)}")
        self.validate_parameters()  # the start values must be a valid parameter set
        return rewrite(self, super().to_xml(model_options or {}))

