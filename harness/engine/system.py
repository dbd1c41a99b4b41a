"""A co-simulation system: named FMU instances, their connections and the master settings (design §3.5).

A :class:`System` is plain data built in code (or loaded from an SSP, ``harness/ssp.py``)::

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

- the FMU files exist and are FMI 2.0 co-simulation FMUs; instance names are unique identifiers;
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
import math
import numbers
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from .errors import ConfigError, SystemError_, did_you_mean
from .fmu import FmuInfo, VariableInfo, fmu_info, range_problem

__all__ = [
    "ConfigError", "SystemError_", "System", "Instance", "Connection", "VariableInfo", "FmuInfo", "range_problem",
    "fmu_info", "split_name", "steps_of", "ALGORITHMS",
]

ALGORITHMS = ("gauss-seidel", "jacobi")
"""Orderings the fixed-step master implements (harness/engine/algorithms.py)."""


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
                 order: Sequence[str] | None = None, description: str = ""):
        self.name = name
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
            "order": self.order, "update_modes": self.update_modes,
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
        """Check the whole system; raise :class:`ConfigError` listing every problem, else return warnings."""
        algorithm = self.algorithm if algorithm is None else algorithm
        problems: list[str] = []
        warnings: list[str] = []

        if not isinstance(self.base_step, (int, float)) or not math.isfinite(self.base_step) or self.base_step <= 0:
            problems.append(f"base step {self.base_step!r} must be a finite number > 0")
        if not isinstance(self.start_time, (int, float)) or not math.isfinite(self.start_time):
            problems.append(f"start time {self.start_time!r} must be a finite number")
        if self.stop_time is not None and not (isinstance(self.stop_time, (int, float))
                                               and self.stop_time > self.start_time):
            problems.append(f"stop time {self.stop_time!r} must be after the start time {self.start_time!r}")
        if algorithm not in ALGORITHMS:
            problems.append(f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
        if not self.instances:
            problems.append("the system has no FMU instances")

        infos: dict[str, FmuInfo] = {}
        for name, inst in self.instances.items():
            if not Path(inst.fmu).is_file():
                problems.append(f"instance '{name}': FMU file {inst.fmu} does not exist")
                continue
            try:
                info = inst.info
            except ConfigError as exc:
                problems.append(f"instance '{name}': {exc.problems[0]}")
                continue
            except Exception as exc:  # any unreadable file (a bad zip, a broken XML)
                problems.append(f"instance '{name}': cannot read {inst.fmu}: {exc}")
                continue
            if not str(info.fmi_version).startswith("2."):
                problems.append(f"instance '{name}': FMI version {info.fmi_version} (only FMI 2.0 is supported)")
                continue
            infos[name] = info
            m = inst.step_multiplier
            if isinstance(m, bool) or not isinstance(m, int) or m < 1:
                problems.append(f"instance '{name}': step multiplier {m!r} must be an integer >= 1")
            self._check_values(name, inst, info, problems)
            for r in sorted(inst.required_inputs):
                v = info.variables.get(r)
                if v is None or v.causality != "input":
                    problems.append(f"instance '{name}': required input '{name}.{r}' is not an input of "
                                    f"{info.model_name}{did_you_mean(r, info.names('input'))}")

        fed: dict[str, list[Connection]] = {}
        valid: list[Connection] = []
        for c in self.connections:
            ok = True
            for role, inst_name, var, want in (("source", c.src_instance, c.src_variable, "output"),
                                               ("destination", c.dst_instance, c.dst_variable, "input")):
                if inst_name not in self.instances:
                    problems.append(f"connection {c}: {role} instance '{inst_name}' does not exist"
                                    f"{did_you_mean(inst_name, self.instances)}")
                    ok = False
                    continue
                info = infos.get(inst_name)
                if info is None:
                    ok = False
                    continue
                v = info.variables.get(var)
                if v is None:
                    problems.append(f"connection {c}: unknown variable '{inst_name}.{var}': {info.model_name} "
                                    f"has no such variable{did_you_mean(var, info.names(want))}")
                    ok = False
                    continue
                if v.causality != want:
                    problems.append(f"connection {c}: '{inst_name}.{var}' has causality {v.causality}; a "
                                    f"connection {'starts at an output' if want == 'output' else 'ends at an input'}")
                    ok = False
                if v.type != "Real":
                    problems.append(f"connection {c}: '{inst_name}.{var}' is {v.type}; only Real -> Real "
                                    "connections are supported")
                    ok = False
            if isinstance(c.delay, bool) or not isinstance(c.delay, int) or c.delay < 0:
                problems.append(f"connection {c}: delay {c.delay!r} must be an integer number of samples >= 0")
                ok = False
            if ok:
                su = infos[c.src_instance].unit_of(c.src_variable)
                du = infos[c.dst_instance].unit_of(c.dst_variable)
                if su and du and su != du:
                    warnings.append(f"connection {c}: unit {su} -> {du} (values are passed unconverted)")
                valid.append(c)
            fed.setdefault(c.dst, []).append(c)
        for dst, conns in fed.items():
            if len(conns) > 1:
                problems.append(f"input '{dst}' is connected {len(conns)} times (from "
                                f"{', '.join(c.src for c in conns)}); an input takes one connection")

        for name, info in infos.items():
            unconnected = [v for v in info.names("input") if f"{name}.{v}" not in fed]
            required = [v for v in unconnected if v in self.instances[name].required_inputs]
            for v in required:
                problems.append(f"required input '{name}.{v}' is not connected")
            optional = [v for v in unconnected if v not in self.instances[name].required_inputs]
            if optional:
                shown = ", ".join(optional[:8]) + (" ..." if len(optional) > 8 else "")
                warnings.append(f"instance '{name}': {len(optional)} input(s) not connected, kept at their "
                                f"start values: {shown}")

        if self.order is not None:
            order = list(self.order)
            missing = [n for n in self.instances if n not in order]
            unknown = [n for n in order if n not in self.instances]
            twice = sorted({n for n in order if order.count(n) > 1})
            if missing or unknown or twice:
                problems.append("Gauss-Seidel order must list every instance once: "
                                + "; ".join(s for s in (
                                    f"missing {missing}" if missing else "",
                                    f"unknown {unknown}" if unknown else "",
                                    f"repeated {twice}" if twice else "") if s))

        if len(infos) == len(self.instances):
            for cycle in self.algebraic_loops(valid):
                text = " -> ".join(cycle + [cycle[0]])
                if algorithm == "gauss-seidel":
                    problems.append(f"algebraic loop (direct feedthrough around a zero-delay cycle): {text}; "
                                    "Gauss-Seidel cannot order it: add a delay to one connection or use Jacobi")
                else:
                    warnings.append(f"algebraic loop {text}: Jacobi breaks it with a one-step delay")
        if problems:
            raise ConfigError(problems, title=f"system '{self.name}' is invalid")
        return warnings

    def _check_values(self, name: str, inst: Instance, info: FmuInfo, problems: list[str]) -> None:
        for kind, values in (("parameter", inst.parameters), ("start value", inst.start_values)):
            for var, value in values.items():
                v = info.variables.get(var)
                label = f"instance '{name}': {kind} '{name}.{var}'"
                if v is None:
                    pool = info.names("parameter") if kind == "parameter" else [
                        n for n, x in info.variables.items() if x.causality != "parameter"]
                    problems.append(f"{label}: no such variable in {info.model_name}"
                                    f"{did_you_mean(var, pool)}")
                    continue
                if v.variability == "constant":
                    problems.append(f"{label}: the variable is a constant")
                    continue
                if kind == "parameter" and v.causality != "parameter":
                    problems.append(f"{label}: causality is {v.causality}, not parameter (use start_values)")
                    continue
                if kind == "start value":
                    if v.causality == "parameter":
                        problems.append(f"{label}: it is a parameter (use parameters)")
                        continue
                    if v.causality != "input" and v.initial not in ("exact", "approx"):
                        problems.append(f"{label}: a {v.causality} with initial={v.initial} takes no start value")
                        continue
                err = _check_type(v.type, value)
                if err:
                    problems.append(f"{label}: {err}")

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


def _check_type(vtype: str, value: Any) -> str | None:
    if vtype == "Real":
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            return f"value {value!r} is not a number"
        return None
    if vtype in ("Integer", "Enumeration"):
        if isinstance(value, bool) or not isinstance(value, int):
            return f"value {value!r} is not an integer ({vtype} variable)"
        return None
    if vtype == "Boolean":
        if not isinstance(value, bool):
            return f"value {value!r} is not a bool (Boolean variable)"
        return None
    if vtype == "String":
        if not isinstance(value, str):
            return f"value {value!r} is not a string (String variable)"
        return None
    return f"variables of type {vtype} are not supported"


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
