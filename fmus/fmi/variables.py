"""Declaring FMU variables (FMI 2.0 ScalarVariables) on a flexarm slave: vector variables with 1-based
structured names (``theta[1]``), units from :data:`UNITS`, descriptions, ``initial``, min/max, output
dependencies; the getters and setters pythonfmu calls; the parameter checks subclasses use.

:class:`Declarations` is a part of :class:`fmus.fmi.slave.FlexarmSlave` (a mixin: it holds no state of
its own). Start values may be overridden at build time (docs/pythonfmu-quirks.md Q7); a fixed parameter
set after initialization is refused: the call fails, the reason logged (Q13).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Variability, Real
from pythonfmu.enums import Fmi2Status

from .errors import CallOrderError, ParameterError
from .units import DISPLAY_UNITS, UNITS
from .codec import check_state_value

__all__ = ["UNITS", "DISPLAY_UNITS", "Group", "Declarations"]

CAUSALITY = {c.name: c for c in Fmi2Causality}
VARIABILITY = {v.name: v for v in Fmi2Variability}
INITIAL = {i.name: i for i in Fmi2Initial}
DEPENDENCY_KINDS = {"dependent", "constant", "fixed", "tunable", "discrete"}


@dataclass
class Group:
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
    derived: bool = False  # output computed when read (update_derived_outputs), not at every step

    def element_names(self) -> list[str]:
        if self.size is None:
            return [self.name]
        return [f"{self.name}[{i + 1}]" for i in range(self.size)]

    def units(self) -> list[str]:
        """The unit of each element."""
        n = 1 if self.size is None else self.size
        return list(self.unit) if isinstance(self.unit, list) else [self.unit] * n




class Declarations:
    """The declaration methods of FlexarmSlave (``add_input`` ... ``add_constant``) and its parameter checks."""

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
                   variability: str = "continuous", derived: bool = False):
        """Declare an output. ``depends_on`` names the inputs (whole or ``name[i]``) it depends on
        directly at the same communication point (default none: a state-like output); a mapping
        gives the dependenciesKind per input (default "dependent"; "fixed" for a linear dependence
        through fixed parameters...). ``elementwise``: element i depends only on element i of each
        named vector input. Outputs with dependencies are recomputed by ``update_outputs`` when read
        after an input changed. ``derived``: a function of the state only that the model does not need
        itself, computed by ``update_derived_outputs`` when read after a step (a host that reads it at
        recording steps only pays for it there); ``initialize`` sets it like any output."""
        if initial not in ("exact", "calculated", "approx"):
            raise ValueError(f"output '{name}': initial must be exact, calculated or approx")
        if derived and depends_on:
            raise ValueError(f"output '{name}': a derived output depends on the state only (no depends_on)")
        deps = dict(depends_on) if isinstance(depends_on, Mapping) else {d: "dependent" for d in depends_on}
        for dep, kind in deps.items():
            if kind not in DEPENDENCY_KINDS:
                raise ValueError(f"output '{name}': dependenciesKind {kind!r} for '{dep}' is not one of "
                                 f"{sorted(DEPENDENCY_KINDS)}")
        value = self._declare(name, "output", variability, initial, size, unit, description,
                              0.0 if start is None else start, None, None, deps, derived=bool(derived))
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
        the FMU state: saved, restored and rolled back. Numeric arrays or scalars only. A non-empty float
        array keeps its shape: it lives in the hot path's buffer (write into it, ``self._x[:] = ...``; a
        rebinding of the same shape is copied in after the hook)."""
        self._check_new_name(name)
        value = np.array(value) if isinstance(value, (list, tuple)) else value
        check_state_value(name, value)
        setattr(self, name, value)
        self._state_names.append(name)
        if isinstance(value, np.ndarray) and value.dtype == np.float64 and value.size:
            self._fixed_states[name] = value.shape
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
                 minimum, maximum, depends_on=None, derived=False):
        self._check_new_name(name)
        if name.startswith("_"):
            raise ValueError(f"FMU variable '{name}' must not start with '_'")
        if variability not in VARIABILITY:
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
                raise ValueError(f"'{name}': unit {u!r} is not in fmus.fmi.UNITS")
        if isinstance(description, str):
            descriptions = [description] * n
        else:
            descriptions = list(description)
            if len(descriptions) != n:
                raise ValueError(f"'{name}': {len(descriptions)} descriptions for {n} elements")
        if not all(isinstance(d, str) and d.strip() for d in descriptions):
            raise ValueError(f"'{name}': every variable needs a description")
        group = Group(name, None if size is None else n, causality, variability, initial, unit,
                       descriptions, minimum, maximum, depends_on, derived=derived)
        value = self._start_value(group, start)
        setattr(self, name, value)
        self._groups[name] = group
        self._register_group(group)
        self.__dict__.pop("_hot", None)  # the hot path is rebuilt from the new declarations
        return value

    def _start_value(self, group: Group, start: Any):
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

    def _register_group(self, g: Group) -> None:
        name = g.name
        index: list[int | None] = [None] if g.size is None else list(range(g.size))
        for elem, i, desc in zip(g.element_names(), index, g.descriptions):
            getter = self._make_getter(name, i, bool(g.depends_on))
            setter = self._make_setter(g, i)
            start = None if g.initial == "calculated" else 0.0  # the real start is read back in to_xml
            self.register_variable(Real(
                elem, start=start, causality=CAUSALITY[g.causality],
                variability=VARIABILITY[g.variability],
                initial=INITIAL[g.initial] if g.initial else None,
                description=desc, getter=getter, setter=setter))

    def _make_getter(self, name: str, i: int | None, feedthrough: bool):
        g = self._groups[name]
        derived = g.derived
        if g.causality in ("output", "local") and g.initial in ("calculated", "approx"):
            def initial_unknown():  # FMI 2.0: InitialUnknowns are computable in Initialization Mode
                if not self._initialized:
                    self._trial_initialize()
                    value = getattr(self, name)
                    return value if i is None else value[i]
                if feedthrough:
                    return self._read_feedthrough(name, i)
                if derived:
                    return self._read_derived(name, i)
                value = getattr(self, name)
                return value if i is None else value[i]
            return initial_unknown
        if feedthrough:
            return lambda: self._read_feedthrough(name, i)
        if derived:
            return lambda: self._read_derived(name, i)
        if i is None:
            return lambda: getattr(self, name)
        return lambda: getattr(self, name)[i]

    def _make_setter(self, g: Group, i: int | None):
        name = g.name
        label = name if i is None else f"{name}[{i + 1}]"
        if g.causality in ("output", "local") or g.variability == "constant":
            def refuse(value):  # FMI forbids it; raising would be fmi2Fatal (pythonfmu quirk Q1), so refuse softly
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
                self._inputs_checked = False
            return set_input

        fixed = g.variability == "fixed"

        def set_parameter(value):
            if fixed and self._initialized:  # FMI 2.0 §2.2.7: an error; raised, so the call fails (Q13)
                raise CallOrderError(f"fixed parameter '{label}' cannot be set after initialization "
                                     f"(FMI 2.0: only before fmi2ExitInitializationMode); {value!r} refused")
            store(value)
            self._params_dirty = True
            self._outputs_stale = True
            self._trial_stale = True
        return set_parameter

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
