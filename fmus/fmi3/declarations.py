"""Declaring the variables of an FMI 3.0 Model Exchange model (:class:`fmus.fmi3.MeModel`): the same keyword API
as fmus.fmi.FlexarmSlave (``add_parameter(name, *, unit, description, start, size=None, min=None, max=None)``,
``add_input``, ``add_output``, ``add_state``, ``add_constant``), so that the declarations of fmus/kinds.py serve
both twins, plus :meth:`~Declarations.add_continuous_state` for what only Model Exchange has.

Every declaration is scalar FMI variables with 1-based structured names (``theta[1]``; FMI 3 arrays are
unusable with pythonfmu3 0.3.4 and numpy 2: docs/pythonfmu3-quirks.md M16), stored in the model's one
float64 buffer at consecutive value references (time is VR 0). A continuous state ``x`` gets its derivative
``der(x)`` (Python: ``self.der_x``). Start values may be overridden at build time (``start_values`` of the
build manifest, as for the FMI 2.0 slaves).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from ..fmi.codec import check_state_value
from ..fmi.errors import ParameterError
from ..fmi.units import UNITS

__all__ = ["Group", "Declarations", "ALL_STATES", "RATE_UNIT"]

ALL_STATES = "<all states>"
"""An output's ``states`` default: it depends on every continuous state."""
ALL_INPUTS = "<all inputs>"

RATE_UNIT = {"1": "1/s", "1/s": "1/s2", "1/s2": "1/s3", "rad": "rad/s", "rad/s": "rad/s2", "rad.s": "rad",
             "m": "m/s", "m/s": "m/s2", "A": "A/s"}
"""The unit of the time derivative of a state of a given unit."""


@dataclass
class Group:
    """One declaration: a scalar (size None) or a vector of FMI scalars name[1..size], at VRs first..."""

    name: str
    size: int | None
    kind: str  # parameter | input | output | state | derivative
    first: int
    units: list[str]
    descriptions: list[str]
    variability: str
    minimum: float | None = None
    maximum: float | None = None
    nominal: list[float] | None = None
    depends_on: tuple[str, ...] = ()  # outputs: the inputs and state groups (or elements) it depends on
    elementwise: bool = False  # output element i depends on element i of each vector dependency
    state_of: str | None = None  # derivative group: the state group it is the derivative of
    is_output: bool = False  # a state published as an output
    initial: str | None = None

    @property
    def n(self) -> int:
        return 1 if self.size is None else self.size

    def element_names(self, name: str | None = None) -> list[str]:
        base = self.name if name is None else name
        if self.size is None:
            return [base]
        return [f"{base}[{i + 1}]" for i in range(self.size)]

    @property
    def fmi_names(self) -> list[str]:
        if self.kind == "derivative":
            return [f"der({n})" for n in self.element_names(self.state_of)]
        return self.element_names()

    @property
    def vrs(self) -> range:
        return range(self.first, self.first + self.n)


def _broadcast(value, n: int, what: str) -> list:
    if isinstance(value, (list, tuple, np.ndarray)):
        values = list(np.asarray(value).ravel()) if isinstance(value, np.ndarray) else list(value)
        if len(values) != n:
            raise ValueError(f"{what}: {len(values)} values given for {n} elements")
        return values
    return [value] * n


class Declarations:
    """The declaration methods of MeModel and its parameter checks (a mixin: the state lives in MeModel)."""

    # ------------------------------------------------------------------ the FlexarmSlave API
    def add_parameter(self, name: str, *, unit: str | Sequence[str] = "1", description: str | Sequence[str],
                      start: Any = 0.0, size: int | None = None, variability: str = "fixed",
                      min: float | None = None, max: float | None = None) -> None:
        """A parameter (fixed, or tunable: may change in Event Mode); checked at exitInitializationMode."""
        if variability not in ("fixed", "tunable"):
            raise ValueError(f"parameter '{name}': variability must be fixed or tunable")
        self._declare(name, size, "parameter", unit, start, description, "parameter", variability, "exact",
                      minimum=min, maximum=max)

    def add_input(self, name: str, *, unit: str | Sequence[str] = "1", description: str | Sequence[str],
                  start: Any = 0.0, size: int | None = None, variability: str = "continuous",
                  min: float | None = None, max: float | None = None) -> None:
        """A continuous (or discrete) input."""
        self._declare(name, size, "input", unit, start, description, "input", variability, None,
                      minimum=min, maximum=max)

    def add_output(self, name: str, *, unit: str | Sequence[str] = "1", description: str | Sequence[str],
                   size: int | None = None, initial: str = "calculated", depends_on: Iterable[str] | str = (),
                   states: Iterable[str] | str = "all", elementwise: bool = False,
                   variability: str = "continuous", start: Any = None, derived: bool = False) -> None:
        """A computed output (``outputs()`` sets it). ``depends_on``: the inputs it depends on directly (group
        or element names; "inputs": every input; none: no direct feedthrough). ``states``: the continuous
        state groups it depends on ("all", or names). ``elementwise``: element i depends on element i of each
        vector dependency. ``initial`` must be "calculated" and ``start`` None (the FlexarmSlave signature)."""
        if initial != "calculated" or start is not None:
            raise ValueError(f"output '{name}': a computed output is initial='calculated', without a start")
        deps = (ALL_INPUTS,) if depends_on == "inputs" else tuple([depends_on] if isinstance(depends_on, str)
                                                                   else depends_on)
        deps += (ALL_STATES,) if states == "all" else tuple([states] if isinstance(states, str) else states)
        self._declare(name, size, "output", unit, 0.0, description, "output", variability, "calculated",
                      depends_on=deps, elementwise=elementwise)

    def add_state(self, name: str, value: Any) -> Any:
        """An internal attribute that is part of the FMU state (saved and restored; numeric arrays or
        scalars), as FlexarmSlave.add_state. Not an FMI variable: see :meth:`add_continuous_state`."""
        self._check_new_name(name)
        value = np.array(value) if isinstance(value, (list, tuple)) else value
        check_state_value(name, value)
        self._internal[name] = None
        object.__setattr__(self, name, value)
        return value

    def add_constant(self, name: str, value: Any) -> Any:
        """An attribute that is neither an FMI variable nor part of the FMU state (tables, rebuilt objects)."""
        self._check_new_name(name)
        object.__setattr__(self, name, value)
        return value

    # ------------------------------------------------------------------ Model Exchange only
    def add_continuous_state(self, name: str, *, unit: str | Sequence[str] = "1", description: str | Sequence[str],
                             start: Any = 0.0, size: int | None = None, output: bool = False, nominal: Any = 1.0,
                             initial: str = "exact", derivative_unit: str | Sequence[str] | None = None) -> None:
        """A continuous state and its derivative ``der(name)``, reachable from Python as ``self.der_<name>``.
        ``output=True`` also publishes it as an output (theta, theta_dot of the plant: no direct
        feedthrough). ``initial``: "exact" (the start value is the initial state) or "calculated"
        (``initialize()`` sets it from parameters)."""
        if initial not in ("exact", "calculated"):
            raise ValueError(f"state '{name}': initial must be exact or calculated")
        self._declare(name, size, "state", unit, start, description, "output" if output else "local",
                      "continuous", initial, nominal=nominal, is_output=output)
        units = self._groups[name].units
        if derivative_unit is None:
            missing = [u for u in units if u not in RATE_UNIT]
            if missing:
                raise ValueError(f"{name}: give derivative_unit (no rule for the rate of {missing})")
            derivative_unit = [RATE_UNIT[u] for u in units]
        self._declare(f"der_{name}", size, "derivative", derivative_unit, 0.0,
                      [f"time derivative of {d}" for d in self._groups[name].descriptions], "local",
                      "continuous", "calculated", state_of=name)
        self._state_groups.append(name)
        self._rebuild_views()

    # ------------------------------------------------------------------ checks for subclasses
    def require_positive(self, *names: str) -> None:
        """ParameterError naming the first element of the given parameters that is not > 0."""
        self._require(names, lambda v: v > 0.0, "must be > 0")

    def require_nonnegative(self, *names: str) -> None:
        self._require(names, lambda v: v >= 0.0, "must be >= 0")

    def _require(self, names, ok: Callable[[float], bool], reason: str) -> None:
        for name in names:
            g = self._groups[name]
            for el, vr in zip(g.element_names(), g.vrs):
                v = float(self._buf[vr])
                if not (v == v and ok(v)):
                    raise ParameterError(el, v, reason)

    # ------------------------------------------------------------------ the declaration itself
    def _check_new_name(self, name: str) -> None:
        if not name.isidentifier():
            raise ValueError(f"'{name}' is not a Python identifier")
        if name in self._groups or name in self.__dict__ or hasattr(type(self), name):
            raise ValueError(f"{type(self).__name__}: '{name}' is declared twice or clashes with an attribute")

    def _declare(self, name, size, kind, unit, start, description, causality, variability, initial, *,
                 minimum=None, maximum=None, nominal=None, depends_on=(), elementwise=False, state_of=None,
                 is_output=False) -> None:
        from pythonfmu3 import Fmi3Causality, Fmi3Initial, Fmi3Variability, Float64

        self._check_new_name(name)
        if size is not None and (not isinstance(size, (int, np.integer)) or size < 1):
            raise ValueError(f"{name}: size must be a positive integer or None")
        n = 1 if size is None else int(size)
        g = Group(name, None if size is None else n, kind, len(self.vars),
                  [str(u) for u in _broadcast(unit, n, f"{name}: unit")],
                  [str(s) for s in _broadcast(description, n, f"{name}: description")], variability,
                  minimum, maximum, [float(v) for v in _broadcast(nominal, n, f"{name}: nominal")]
                  if nominal is not None else None, tuple(depends_on), elementwise, state_of, is_output, initial)
        for u in g.units:
            if u not in UNITS:
                raise ValueError(f"{name}: unknown unit {u!r} (add it to fmus/fmi/units.py with its SI exponents)")
        if not all(d.strip() for d in g.descriptions):
            raise ValueError(f"{name}: every variable needs a description")
        starts = self._override_starts(g, [float(v) for v in _broadcast(start, n, f"{name}: start")])
        buf = self.__dict__["_buf"]
        for k, fmi_name in enumerate(g.fmi_names):
            vr = g.first + k
            kw = dict(causality=getattr(Fmi3Causality, causality), variability=getattr(Fmi3Variability, variability),
                      description=g.descriptions[k], getter=lambda vr=vr: float(self._buf[vr]))
            if initial is not None:
                kw["initial"] = getattr(Fmi3Initial, initial)
            if state_of is not None:
                kw["derivative"] = self._groups[state_of].first + k
            var = Float64(fmi_name, **kw)
            self.register_variable(var, nested=False)
            if var.value_reference != vr:  # pragma: no cover - pythonfmu3 numbers VRs by registration
                raise RuntimeError("unexpected value reference numbering")
        d = self.__dict__
        d["_buf"] = np.concatenate([buf, starts])
        self._units_of.extend(g.units)
        self._groups[name] = g
        if size is None:
            d["_scalars"][name] = g.first
        else:
            d["_vectors"][name] = (g.first, n)
        self._rebuild_views()

    def _override_starts(self, g: Group, starts: list[float]) -> list[float]:
        """Start values from the build manifest (``start_values``: group or element name)."""
        if g.kind not in ("parameter", "input", "state"):
            return starts
        overrides = self._start_overrides
        if g.name in overrides:
            starts = [float(v) for v in _broadcast(overrides[g.name], g.n, g.name)]
            self._used_overrides.add(g.name)
        for k, el in enumerate(g.element_names()):
            if el != g.name and el in overrides:
                starts[k] = float(overrides[el])
                self._used_overrides.add(el)
        return starts
