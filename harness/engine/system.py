"""A co-simulation system: named FMU instances, their connections and the master settings (design §3.5).

A :class:`System` is plain data built in code (or loaded from an SSP, ``harness/interop/ssp.py``)::

    sys = System("loop", base_step=1e-3)
    sys.add("ctrl", "Ctrl.fmu", parameters={"gain": 2.0}, step_multiplier=10)
    sys.add("plant", "Plant.fmu", start_values={"theta[1]": 0.1})
    sys.connect("plant.theta[1]", "ctrl.theta[1]")
    sys.connect("ctrl.torque[1]", "plant.torque[1]", delay=1)
    warnings = sys.validate()          # raises ConfigError listing every problem

Names: an instance name is a Python identifier (no dots), so ``"inst.var"`` splits at the first dot and
FMU variable names keep their own dots and brackets (``plant.tip_position[3]``).

What ``validate`` checks, before any FMU is instantiated (every problem is collected, then one
:class:`ConfigError` lists them all, each naming the variables):

- the FMU files exist and are FMI 2.0 co-simulation FMUs (FMI 3.0 Model Exchange FMUs for a system of
  ``interface = "me"``, which harness/engine/me.py runs as one ODE); instance names are unique identifiers;
- base step > 0 and finite, integer step multipliers >= 1, integer connection delays >= 0;
- parameters name variables of causality ``parameter`` (not constant); start values name other
  variables that may take one (inputs, or ``initial`` exact/approx, not constant, not calculated);
- connections: both ends exist (with close-match suggestions), output -> input only, Real -> Real
  only, an input fed by at most one connection;
- inputs: an unconnected input keeps its start value. pythonfmu gives every input a start, so that is
  a *warning*, unless the input is listed in ``required_inputs`` of its instance (then an error);
- algebraic loops: a cycle of zero-delay connections and direct-feedthrough dependencies (ModelStructure
  ``Outputs``/``dependencies``; a missing ``dependencies`` attribute means "depends on every input") is
  an error under Gauss-Seidel (no stepping order resolves it) and a warning under Jacobi (which breaks it
  with a one-step delay). A connection delay of >= 1 sample breaks a loop.

Gauss-Seidel order (:meth:`System.gauss_seidel_order`): ``System.order`` if given, else a topological
order of the instance graph of zero-delay connections (source before destination). Among instances
ready at the same time, the one added first goes first. A feedback loop (every remaining instance waits
for another) is opened at the earliest-added instance whose unresolved inputs all come from outputs
without direct feedthrough (state outputs, whose value at t_k is final before anyone steps), or failing
that at the earliest-added remaining instance. So in a plant/controller loop the one added first steps
first; add the controller first (or set ``order``, or let ``apply_update_mode`` move it) to have the
command computed from samples at t_k applied from t_k (mode B).

Initialization order (:meth:`System.initialization_order`): the order in which the master lets the FMUs
leave initialization mode, each just after its connected inputs were set from its sources: topological
over all connections, loops opened at an instance whose connected outputs are not ``initial="calculated"``
(a plant, whose initial outputs follow from its parameters) before one whose outputs are computed from its
inputs (a controller's initial command).
"""
from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .errors import ConfigError, SystemError_, did_you_mean
from .fmu import FmuInfo, VariableInfo, fmu_info, range_problem
from .validation import ALGORITHMS, validate

__all__ = [
    "ConfigError", "SystemError_", "System", "Instance", "Connection", "VariableInfo", "FmuInfo", "range_problem",
    "fmu_info", "split_name", "steps_of", "ALGORITHMS",
]



def split_name(qualified: str) -> tuple[str, str]:
    """``"inst.var[2]"`` -> ``("inst", "var[2]")`` (split at the first dot)."""
    if not isinstance(qualified, str) or "." not in qualified:
        raise ConfigError(f"'{qualified}' is not of the form instance.variable")
    inst, var = qualified.split(".", 1)
    if not inst or not var:
        raise ConfigError(f"'{qualified}' is not of the form instance.variable")
    return inst, var



# ------------------------------------------------------------------------------------------------
# the system
# ------------------------------------------------------------------------------------------------
@dataclass
class Instance:
    """One FMU instance: its file, parameter overrides, start values and step multiplier."""

    name: str
    fmu: Path
    parameters: dict[str, Any] = field(default_factory=dict)
    start_values: dict[str, Any] = field(default_factory=dict)
    step_multiplier: int = 1
    required_inputs: set[str] = field(default_factory=set)

    @property
    def info(self) -> FmuInfo:
        return fmu_info(self.fmu)


@dataclass(frozen=True)
class Connection:
    """``src_instance.src_variable -> dst_instance.dst_variable``, optionally delayed.

    ``delay`` counts samples of the *source*: the destination receives the value the source output
    had ``delay`` source steps earlier (before that many steps exist: its value after initialization).
    With the source stepped every T, ``delay=1`` applies the value computed from samples at t_k from
    t_(k+1) on: update mode C.
    """

    src_instance: str
    src_variable: str
    dst_instance: str
    dst_variable: str
    delay: int = 0

    @property
    def src(self) -> str:
        return f"{self.src_instance}.{self.src_variable}"

    @property
    def dst(self) -> str:
        return f"{self.dst_instance}.{self.dst_variable}"

    def __str__(self) -> str:
        tail = f" (delay {self.delay})" if self.delay else ""
        return f"{self.src} -> {self.dst}{tail}"


class System:
    """Named FMU instances, connections and the master settings (base step, ordering, stop time)."""

    def __init__(self, name: str = "system", *, base_step: float = 1e-3, start_time: float = 0.0,
                 stop_time: float | None = None, algorithm: str = "gauss-seidel",
                 order: Sequence[str] | None = None, description: str = "", interface: str = "cs"):
        self.name = name
        self.interface = interface  # "cs": FMI 2.0 co-simulation (fixed step); "me": FMI 3.0 Model Exchange (one ODE)
        self.description = description
        self.base_step = base_step
        self.start_time = start_time
        self.stop_time = stop_time
        self.algorithm = algorithm
        self.order: list[str] | None = list(order) if order is not None else None
        self.instances: dict[str, Instance] = {}
        self.connections: list[Connection] = []
        self.update_modes: dict[str, dict[str, Any]] = {}  # instance -> {"mode": "B", "update_interval": 0.01}

    # ------------------------------------------------------------------ building
    def add(self, name: str, fmu: str | os.PathLike, *, parameters: Mapping[str, Any] | None = None,
            start_values: Mapping[str, Any] | None = None, step_multiplier: int = 1,
            required_inputs: Iterable[str] = ()) -> Instance:
        """Add an FMU instance. The FMU file is read at validation time, not here."""
        if not isinstance(name, str) or not name.isidentifier():
            raise ConfigError(f"instance name {name!r} must be an identifier (letters, digits, _; no dots)")
        if name in self.instances:
            raise ConfigError(f"instance '{name}' is added twice")
        inst = Instance(name, Path(fmu), dict(parameters or {}), dict(start_values or {}),
                        step_multiplier, set(required_inputs))
        self.instances[name] = inst
        return inst

    def connect(self, src: str, dst: str, *, delay: int = 0) -> Connection:
        """Connect ``"a.output"`` to ``"b.input"``; checked by :meth:`validate`."""
        si, sv = split_name(src)
        di, dv = split_name(dst)
        conn = Connection(si, sv, di, dv, delay)
        self.connections.append(conn)
        return conn

    def set_parameter(self, qualified: str, value: Any) -> None:
        inst, var = split_name(qualified)
        self._instance(inst).parameters[var] = value

    def set_start(self, qualified: str, value: Any) -> None:
        inst, var = split_name(qualified)
        self._instance(inst).start_values[var] = value

    def set_delay(self, connection: Connection, delay: int) -> Connection:
        """Replace a connection by the same one with another delay; returns the new connection."""
        i = self.connections.index(connection)
        new = Connection(connection.src_instance, connection.src_variable, connection.dst_instance,
                         connection.dst_variable, delay)
        self.connections[i] = new
        return new

    def _instance(self, name: str) -> Instance:
        try:
            return self.instances[name]
        except KeyError:
            raise ConfigError(f"no instance '{name}'{did_you_mean(name, self.instances)}") from None

    def copy(self) -> "System":
        return copy.deepcopy(self)

    # ------------------------------------------------------------------ queries
    def connections_from(self, instance: str) -> list[Connection]:
        return [c for c in self.connections if c.src_instance == instance]

    def connections_to(self, instance: str) -> list[Connection]:
        return [c for c in self.connections if c.dst_instance == instance]

    def base_steps(self, duration: float) -> int:
        """``duration`` as an integer number of base steps (it must be one, to 1e-9 relative)."""
        return steps_of(duration, self.base_step, "duration")

    def to_dict(self) -> dict[str, Any]:
        """Everything that defines the system, FMUs by content hash (used to compare round trips)."""
        return {
            "name": self.name, "description": self.description, "base_step": self.base_step,
            "start_time": self.start_time, "stop_time": self.stop_time, "algorithm": self.algorithm,
            "order": self.order, "update_modes": self.update_modes, "interface": self.interface,
            "instances": {
                n: {"fmu_sha256": i.info.sha256, "parameters": i.parameters, "start_values": i.start_values,
                    "step_multiplier": i.step_multiplier, "required_inputs": sorted(i.required_inputs)}
                for n, i in self.instances.items()},
            "connections": [(c.src, c.dst, c.delay) for c in self.connections],
        }

    # ------------------------------------------------------------------ ordering
    def gauss_seidel_order(self) -> list[str]:
        """The order in which Gauss-Seidel steps the instances (see the module docstring)."""
        names = list(self.instances)
        if self.order is not None:
            return list(self.order)
        rank = {n: i for i, n in enumerate(names)}
        preds: dict[str, dict[str, bool]] = {n: {} for n in names}  # dst -> {src: via a feedthrough output}
        for c in self.connections:
            if c.delay or c.src_instance == c.dst_instance:
                continue
            if c.src_instance not in rank or c.dst_instance not in rank:
                continue
            ft = self._is_feedthrough(c.src_instance, c.src_variable)
            preds[c.dst_instance][c.src_instance] = preds[c.dst_instance].get(c.src_instance, False) or ft
        done: list[str] = []
        remaining = set(names)
        while remaining:
            ready = [n for n in remaining if not (set(preds[n]) & remaining)]
            if not ready:  # a feedback loop: open it where only state outputs are waited for
                ready = [n for n in remaining
                         if not any(ft for s, ft in preds[n].items() if s in remaining)] or list(remaining)
            pick = min(ready, key=rank.__getitem__)
            done.append(pick)
            remaining.discard(pick)
        return done

    def initialization_order(self) -> list[str]:
        """The order in which instances leave initialization mode, each after its connected inputs were
        set from its sources: a topological order of all connections (delayed ones too: a delayed
        connection first delivers the source's initial value), ties by add order; a loop is opened at the
        earliest-added instance none of whose outputs feeding the others is ``initial="calculated"``
        (its initial outputs follow from parameters, not inputs), or failing that the earliest-added."""
        names = list(self.instances)
        rank = {n: i for i, n in enumerate(names)}
        preds: dict[str, set[str]] = {n: set() for n in names}
        calculated: dict[str, set[str]] = {n: set() for n in names}  # src -> dsts fed by calculated outputs
        for c in self.connections:
            if c.src_instance == c.dst_instance or c.src_instance not in rank or c.dst_instance not in rank:
                continue
            preds[c.dst_instance].add(c.src_instance)
            try:
                v = self.instances[c.src_instance].info.variables.get(c.src_variable)
            except Exception:
                v = None
            if v is None or v.initial == "calculated":
                calculated[c.src_instance].add(c.dst_instance)
        done: list[str] = []
        remaining = set(names)
        while remaining:
            ready = [n for n in remaining if not (preds[n] & remaining)]
            if not ready:
                ready = [n for n in remaining if not (calculated[n] & remaining)] or list(remaining)
            pick = min(ready, key=rank.__getitem__)
            done.append(pick)
            remaining.discard(pick)
        return done

    def _is_feedthrough(self, instance: str, output: str) -> bool:
        try:
            return bool(self.instances[instance].info.feedthrough.get(output, ()))
        except Exception:
            return True

    # ------------------------------------------------------------------ validation
    def validate(self, algorithm: str | None = None) -> list[str]:
        """Check the whole system; raise :class:`ConfigError` listing every problem, else return warnings
        (the rules: harness/engine/validation.py)."""
        return validate(self, self.algorithm if algorithm is None else algorithm)

    def algebraic_loops(self, connections: Iterable[Connection] | None = None) -> list[list[str]]:
        """Cycles of zero-delay connections and direct feedthrough, each as a list of variable names."""
        graph: dict[str, list[str]] = {}
        for c in (self.connections if connections is None else connections):
            if c.delay:
                continue
            graph.setdefault(c.src, []).append(c.dst)
            info = self.instances[c.dst_instance].info
            for out, deps in info.feedthrough.items():
                if c.dst_variable in deps:
                    graph.setdefault(c.dst, []).append(f"{c.dst_instance}.{out}")
        return _cycles(graph)


def steps_of(duration: float, base_step: float, what: str = "interval") -> int:
    """An interval as a whole number of base steps; ConfigError if it is not one (1e-9 relative)."""
    n = round(duration / base_step)
    if n < 0 or abs(n * base_step - duration) > 1e-9 * max(abs(duration), base_step):
        raise ConfigError(f"{what} {duration!r} s is not a whole number of base steps of {base_step!r} s")
    return int(n)


def _cycles(graph: Mapping[str, Sequence[str]]) -> list[list[str]]:
    """One elementary cycle per strongly connected component that has one (Tarjan, then a walk)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    comps: list[list[str]] = []
    counter = [0]

    nodes = list(dict.fromkeys(list(graph) + [d for ds in graph.values() for d in ds]))
    position = {n: i for i, n in enumerate(nodes)}

    def strong(v: str) -> None:  # iterative Tarjan (graphs of a few thousand variables)
        work = [(v, iter(graph.get(v, ())))]
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        while work:
            node, it = work[-1]
            advanced = False
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(graph.get(w, ()))))
                    advanced = True
                    break
                if w in on:
                    low[node] = min(low[node], index[w])
            if advanced:
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[node])
            if low[node] == index[node]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == node:
                        break
                comps.append(comp)

    for v in nodes:
        if v not in index:
            strong(v)
    cycles = []
    for comp in comps:
        members = set(comp)
        if len(comp) == 1 and comp[0] not in graph.get(comp[0], ()):
            continue
        start = min(comp, key=position.__getitem__)  # the first connection source: reads as a.y -> b.u ...
        # shortest cycle through `start` inside the component (BFS)
        prev: dict[str, str | None] = {start: None}
        queue = [start]
        found = None
        while queue and found is None:
            nxt = []
            for u in queue:
                for w in graph.get(u, ()):
                    if w == start:
                        found = u
                        break
                    if w in members and w not in prev:
                        prev[w] = u
                        nxt.append(w)
                if found is not None:
                    break
            queue = nxt
        path = []
        u = found
        while u is not None:
            path.append(u)
            u = prev[u]
        cycles.append(list(reversed(path)))
    return cycles
