"""The checks of :meth:`harness.engine.system.System.validate`, one rule per function (the list is in
harness/engine/system.py's docstring). Every rule appends to the run's problems (errors) and warnings;
:func:`validate` runs them in order and raises one ConfigError listing every problem, each naming the
variables.
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import ConfigError, did_you_mean
from .fmu import FmuInfo

if TYPE_CHECKING:
    from .system import Connection, Instance, System

__all__ = ["validate", "check_type", "ALGORITHMS", "RULES"]

ALGORITHMS = ("gauss-seidel", "jacobi")
"""Orderings the fixed-step master implements (harness/engine/algorithms.py)."""


@dataclass
class _Findings:
    """What the rules found: problems (errors), warnings, the readable FMUs, and the connections."""

    system: "System"
    algorithm: str
    problems: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    infos: dict[str, FmuInfo] = field(default_factory=dict)
    fed: dict[str, list["Connection"]] = field(default_factory=dict)  # destination -> connections into it
    valid: list["Connection"] = field(default_factory=list)  # connections whose both ends check out


def check_settings(f: _Findings) -> None:
    """Base step > 0 and finite, start time finite, stop time after it, a known algorithm, some instance."""
    s = f.system
    if not isinstance(s.base_step, (int, float)) or not math.isfinite(s.base_step) or s.base_step <= 0:
        f.problems.append(f"base step {s.base_step!r} must be a finite number > 0")
    if not isinstance(s.start_time, (int, float)) or not math.isfinite(s.start_time):
        f.problems.append(f"start time {s.start_time!r} must be a finite number")
    if s.stop_time is not None and not (isinstance(s.stop_time, (int, float)) and s.stop_time > s.start_time):
        f.problems.append(f"stop time {s.stop_time!r} must be after the start time {s.start_time!r}")
    if f.algorithm not in ALGORITHMS:
        f.problems.append(f"algorithm {f.algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    if not s.instances:
        f.problems.append("the system has no FMU instances")


def _read(name: str, inst: "Instance", f: _Findings) -> FmuInfo | None:
    """The FMU's model description, or None with the problem noted (missing, unreadable, not FMI 2.0)."""
    if not Path(inst.fmu).is_file():
        f.problems.append(f"instance '{name}': FMU file {inst.fmu} does not exist")
        return None
    try:
        info = inst.info
    except ConfigError as exc:
        f.problems.append(f"instance '{name}': {exc.problems[0]}")
        return None
    except Exception as exc:  # any unreadable file (a bad zip, a broken XML)
        f.problems.append(f"instance '{name}': cannot read {inst.fmu}: {exc}")
        return None
    want = getattr(f.system, "interface", "cs")
    if want == "me" and info.interface != "me":
        f.problems.append(f"instance '{name}': {info.model_name} is not an FMI 3.0 Model Exchange FMU (the system's "
                          "interface is \"me\")")
        return None
    if want != "me" and not str(info.fmi_version).startswith("2."):
        f.problems.append(f"instance '{name}': FMI version {info.fmi_version} (only FMI 2.0 co-simulation is "
                          "supported here; an FMI 3.0 Model Exchange FMU runs in a system of interface \"me\")")
        return None
    return info


def check_instances(f: _Findings) -> None:
    """Every FMU readable and of the system's interface (FMI 2.0 co-simulation, or FMI 3.0 Model Exchange
    for ``interface = "me"``); integer step multipliers >= 1; parameters and start values that the
    variables may take; required inputs that are inputs."""
    for name, inst in f.system.instances.items():
        info = _read(name, inst, f)
        if info is None:
            continue
        f.infos[name] = info
        m = inst.step_multiplier
        if isinstance(m, bool) or not isinstance(m, int) or m < 1:
            f.problems.append(f"instance '{name}': step multiplier {m!r} must be an integer >= 1")
        _check_values(name, inst, info, f.problems)
        for r in sorted(inst.required_inputs):
            v = info.variables.get(r)
            if v is None or v.causality != "input":
                f.problems.append(f"instance '{name}': required input '{name}.{r}' is not an input of "
                                  f"{info.model_name}{did_you_mean(r, info.names('input'))}")


def _value_problem(kind: str, v, value) -> str | None:
    """Why a parameter or start value may not be set on variable ``v`` (None: it may)."""
    if v.variability == "constant":
        return "the variable is a constant"
    if kind == "parameter" and v.causality != "parameter":
        return f"causality is {v.causality}, not parameter (use start_values)"
    if kind == "start value":
        if v.causality == "parameter":
            return "it is a parameter (use parameters)"
        if v.causality != "input" and v.initial not in ("exact", "approx"):
            return f"a {v.causality} with initial={v.initial} takes no start value"
    return check_type(v.type, value)


def _check_values(name: str, inst: "Instance", info: FmuInfo, problems: list[str]) -> None:
    for kind, values in (("parameter", inst.parameters), ("start value", inst.start_values)):
        for var, value in values.items():
            v = info.variables.get(var)
            label = f"instance '{name}': {kind} '{name}.{var}'"
            if v is None:
                pool = info.names("parameter") if kind == "parameter" else [
                    n for n, x in info.variables.items() if x.causality != "parameter"]
                problems.append(f"{label}: no such variable in {info.model_name}{did_you_mean(var, pool)}")
                continue
            why = _value_problem(kind, v, value)
            if why:
                problems.append(f"{label}: {why}")


def _end_problems(c: "Connection", f: _Findings) -> tuple[list[str], bool]:
    """(the problems of a connection's two ends, whether both ends could be checked: an unreadable FMU is
    reported once, as an instance problem)."""
    out: list[str] = []
    readable = True
    for role, inst_name, var, want in (("source", c.src_instance, c.src_variable, "output"),
                                       ("destination", c.dst_instance, c.dst_variable, "input")):
        if inst_name not in f.system.instances:
            out.append(f"connection {c}: {role} instance '{inst_name}' does not exist"
                       f"{did_you_mean(inst_name, f.system.instances)}")
            continue
        info = f.infos.get(inst_name)
        if info is None:
            readable = False
            continue
        v = info.variables.get(var)
        if v is None:
            out.append(f"connection {c}: unknown variable '{inst_name}.{var}': {info.model_name} "
                       f"has no such variable{did_you_mean(var, info.names(want))}")
            continue
        if v.causality != want:
            out.append(f"connection {c}: '{inst_name}.{var}' has causality {v.causality}; a "
                       f"connection {'starts at an output' if want == 'output' else 'ends at an input'}")
        if v.type != "Real":
            out.append(f"connection {c}: '{inst_name}.{var}' is {v.type}; only Real -> Real "
                       "connections are supported")
    return out, readable


def check_connections(f: _Findings) -> None:
    """Both ends exist (with close-match suggestions), output -> input, Real -> Real, an integer delay >= 0,
    an input fed by at most one connection; a unit mismatch is a warning."""
    for c in f.system.connections:
        problems, readable = _end_problems(c, f)
        ok = readable and not problems
        f.problems.extend(problems)
        if isinstance(c.delay, bool) or not isinstance(c.delay, int) or c.delay < 0:
            f.problems.append(f"connection {c}: delay {c.delay!r} must be an integer number of samples >= 0")
            ok = False
        if ok:
            su = f.infos[c.src_instance].unit_of(c.src_variable)
            du = f.infos[c.dst_instance].unit_of(c.dst_variable)
            if su and du and su != du:
                f.warnings.append(f"connection {c}: unit {su} -> {du} (values are passed unconverted)")
            f.valid.append(c)
        f.fed.setdefault(c.dst, []).append(c)
    for dst, conns in f.fed.items():
        if len(conns) > 1:
            f.problems.append(f"input '{dst}' is connected {len(conns)} times (from "
                              f"{', '.join(c.src for c in conns)}); an input takes one connection")


def check_inputs(f: _Findings) -> None:
    """An unconnected input keeps its start value: a warning, an error for a required input."""
    for name, info in f.infos.items():
        required = f.system.instances[name].required_inputs
        unconnected = [v for v in info.names("input") if f"{name}.{v}" not in f.fed]
        for v in (v for v in unconnected if v in required):
            f.problems.append(f"required input '{name}.{v}' is not connected")
        optional = [v for v in unconnected if v not in required]
        if optional:
            shown = ", ".join(optional[:8]) + (" ..." if len(optional) > 8 else "")
            f.warnings.append(f"instance '{name}': {len(optional)} input(s) not connected, kept at their "
                              f"start values: {shown}")


def check_order(f: _Findings) -> None:
    """An explicit Gauss-Seidel order lists every instance once."""
    s = f.system
    if s.order is None:
        return
    order = list(s.order)
    missing = [n for n in s.instances if n not in order]
    unknown = [n for n in order if n not in s.instances]
    twice = sorted({n for n in order if order.count(n) > 1})
    if missing or unknown or twice:
        f.problems.append("Gauss-Seidel order must list every instance once: " + "; ".join(
            text for text in (f"missing {missing}" if missing else "", f"unknown {unknown}" if unknown else "",
                              f"repeated {twice}" if twice else "") if text))


def check_loops(f: _Findings) -> None:
    """An algebraic loop: an error under Gauss-Seidel (no order resolves it) and on the Model Exchange path
    (one ODE: the loop would be an algebraic equation the master does not solve), a warning under Jacobi."""
    if len(f.infos) != len(f.system.instances):
        return  # an FMU could not be read: its feedthrough is unknown
    for cycle in f.system.algebraic_loops(f.valid):
        text = " -> ".join(cycle + [cycle[0]])
        if getattr(f.system, "interface", "cs") == "me":
            f.problems.append(f"algebraic loop through direct feedthrough: {text}; the Model Exchange master "
                              "solves no algebraic equations: break it with an FMU whose output is a state")
        elif f.algorithm == "gauss-seidel":
            f.problems.append(f"algebraic loop (direct feedthrough around a zero-delay cycle): {text}; "
                              "Gauss-Seidel cannot order it: add a delay to one connection or use Jacobi")
        else:
            f.warnings.append(f"algebraic loop {text}: Jacobi breaks it with a one-step delay")


RULES = (check_settings, check_instances, check_connections, check_inputs, check_order, check_loops)
"""The rules, in the order their problems are listed."""


def validate(system: "System", algorithm: str) -> list[str]:
    """Run every rule on ``system``; raise ConfigError listing every problem, else return the warnings."""
    f = _Findings(system, algorithm)
    for rule in RULES:
        rule(f)
    if f.problems:
        raise ConfigError(f.problems, title=f"system '{system.name}' is invalid")
    return f.warnings


def check_type(vtype: str, value: Any) -> str | None:
    """Why ``value`` cannot be set on a variable of FMI type ``vtype`` (None: it can)."""
    if vtype == "Real":
        return None if (not isinstance(value, bool) and isinstance(value, numbers.Real)) else \
            f"value {value!r} is not a number"
    if vtype in ("Integer", "Enumeration"):
        return None if (not isinstance(value, bool) and isinstance(value, int)) else \
            f"value {value!r} is not an integer ({vtype} variable)"
    if vtype == "Boolean":
        return None if isinstance(value, bool) else f"value {value!r} is not a bool (Boolean variable)"
    if vtype == "String":
        return None if isinstance(value, str) else f"value {value!r} is not a string (String variable)"
    return f"variables of type {vtype} are not supported"
