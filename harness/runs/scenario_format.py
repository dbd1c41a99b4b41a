"""The scenario file format: its fields, the parts a scenario is made of, the checks every field gets
(one ScenarioError naming the file and the field), and the TOML writer. The format itself is described
in harness/runs/scenarios.py; the robot facts a check needs come from the FMU catalog (fmus.catalog), not
from plant/ (harness/runs talks to the physics only through FMUs).
"""
from __future__ import annotations

import copy
import math
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

from fmus.catalog import CONTROLLERS, ROBOTS, DescriptionError, check_preset_options, preset_options, robot_facts
from harness.engine.errors import ConfigError, did_you_mean
from harness.engine.system import steps_of
from harness.engine.update_modes import UPDATE_MODES

__all__ = ["ScenarioError", "Disturbance", "Bounds", "ConnectionSpec", "Variant", "Checker", "INSTANCES",
           "PRESET_OPTIONS", "FIELDS", "SCALAR_FIELDS", "VARIANT_FIELDS", "VARIANT_SCALARS", "dumps_toml",
           "check_preset", "check_parameters", "check_initial", "check_disturbance", "check_bounds",
           "check_connections", "check_variants", "catalog_kinds", "has_motors", "INTERFACES", "SOLVERS",
           "Solver", "check_solver"]

INSTANCES = ("plant", "motors", "trajectory", "controller")
"""FMU instance names of a scenario's system (one per role)."""


PRESET_OPTIONS: dict[str, tuple[str, str]] = {
    "payload_mass": ("plant", "payload_mass"),
    "gravity": ("plant", "gravity"),
    "EI": ("plant", "EI"),
    "voltage_limit": ("motors", "voltage_limit"),
}
"""Preset options a scenario may change, and the FMU parameter each one is: the catalog FMUs are built
from the default preset, so the other options (frame conventions, spring placement...) are fixed at build
time."""

FIELDS = ("name", "description", "source", "robot", "controller", "motors", "trajectory", "base_step",
          "duration", "record_interval", "update_mode", "update_interval", "algorithm", "interface", "solver",
          "rtol", "atol", "preset", "parameters", "initial", "disturbance", "bounds", "connections", "disconnect",
          "variants")
"""Top-level keys of a scenario file."""

SCALAR_FIELDS = ("description", "source", "robot", "controller", "motors", "trajectory", "base_step",
                  "duration", "record_interval", "update_mode", "update_interval", "algorithm", "interface",
                  "solver", "rtol", "atol")

INTERFACES = ("cs", "me")
"""How a scenario runs: ``cs``, the FMI 2.0 co-simulation FMUs stepped by the fixed-step master (the controller
sampled and held); ``me``, their FMI 3.0 Model Exchange twins coupled into one ODE (harness/engine/me.py: the
controller evaluated continuously)."""
SOLVERS = ("LSODA", "BDF", "Radau")
"""scipy solvers of the Model Exchange path (harness.engine.me.METHODS)."""
VARIANT_SCALARS = ("label", "description", "controller", "update_mode", "update_interval")
"""Fields a variant may set by ``--set variants.NAME.KEY=value`` (besides its tables)."""
VARIANT_FIELDS = ("name", "label", "description", "controller", "update_mode", "update_interval",
                   "parameters", "initial", "disturbance")
_INITIAL_KEYS = ("theta", "theta_deg", "theta_dot", "theta_dot_deg", "beta", "beta_dot")
_DISTURBANCE_KEYS = ("time", "torque")
_BOUND_KEYS = ("tracking_error_deg", "deflection", "voltage_V", "check_interval")
_CONNECTION_KEYS = ("from", "to", "delay")



class ScenarioError(ValueError):
    """A scenario file or override is invalid; the message (one line) names the file and the field."""



# ------------------------------------------------------------------------------------------------ parts
@dataclass(frozen=True)
class Disturbance:
    """Step load: ``torque[j]`` (N m or N) on the plant's ``disturbance[j]`` inputs from ``time`` on."""

    time: float
    torque: tuple[float, ...]


@dataclass(frozen=True)
class Bounds:
    """When a run counts as diverged (besides non-finite values, which always do)."""

    tracking_error_deg: float | None = 90.0
    deflection: float | None = None
    voltage_V: float | None = None
    check_interval: float | None = None


@dataclass(frozen=True)
class Solver:
    """How the Model Exchange path integrates (``interface = "me"``): scipy's ``solver`` at ``rtol`` and
    ``atol`` (default rtol / 1000)."""

    method: str = "BDF"
    rtol: float = 1e-6
    atol: float | None = None

    @property
    def atol_value(self) -> float:
        return self.rtol * 1e-3 if self.atol is None else self.atol


@dataclass(frozen=True)
class ConnectionSpec:
    src: str
    dst: str
    delay: int = 0


@dataclass(frozen=True)
class Variant:
    """One run of a scenario with variants: the fields it changes (``raw``, merged over the scenario)."""

    name: str
    label: str
    raw: Mapping[str, Any]




# ------------------------------------------------------------------------------------------------ checks
class Checker:
    """Checks of one scenario's fields; ``fail`` raises ScenarioError naming the file (``where``)."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, msg: str):
        raise ScenarioError(f"{self.where}: {msg}")

    def string(self, raw, key, *, required=False, default=None) -> str:
        if key not in raw:
            if required:
                self.fail(f"missing field {key!r}")
            return default
        value = raw[key]
        if not isinstance(value, str) or (required and not value):
            self.fail(f"{key} must be a non-empty string, got {value!r}")
        return value

    def strings(self, raw, key) -> list[str]:
        value = raw.get(key, [])
        if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
            self.fail(f"{key} must be a list of strings, got {value!r}")
        return list(value)

    def boolean(self, raw, key, *, default: bool) -> bool:
        value = raw.get(key, default)
        if not isinstance(value, bool):
            self.fail(f"{key} must be true or false, got {value!r}")
        return value

    def number(self, raw, key, *, required=False, default=None, positive=False, nonneg=False, label=None):
        label = label or key
        if key not in raw or raw[key] is None:
            if required:
                self.fail(f"missing field {label!r}")
            return default
        value = raw[key]
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(f"{label} must be a finite number{' > 0' if positive else ''}, got {value!r}")
        if positive and value <= 0:
            self.fail(f"{label} must be > 0, got {value!r}")
        if nonneg and value < 0:
            self.fail(f"{label} must be >= 0, got {value!r}")
        return float(value)

    def choice(self, raw, key, choices, *, default, upper=False) -> str:
        value = raw.get(key, default)
        if isinstance(value, str) and upper:
            value = value.upper()
        if value not in choices:
            self.fail(f"{key} must be one of {', '.join(choices)}, got {value!r}")
        return value

    def multiple(self, value: float, step: float, label: str) -> None:
        try:
            n = steps_of(value, step, label)
        except ConfigError:
            n = 0
        if n < 1:
            self.fail(f"{label} = {value!r} s is not a whole number (>= 1) of base steps of {step!r} s")

    def within_run(self, value: float, duration: float, label: str, consequence: str) -> None:
        """An interval longer than the run has no effect: refused, saying what would happen."""
        if value > duration:
            self.fail(f"{label} = {value!r} s is longer than the run (duration = {duration!r} s): {consequence}")

    def numbers(self, value, label, *, length=None) -> list[float]:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if (not isinstance(value, list) or not value
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value)):
            self.fail(f"{label} must be a number or a list of finite numbers, got {value!r}")
        if length is not None and len(value) != length:
            self.fail(f"{label} has {len(value)} values, expected {length}")
        return [float(x) for x in value]


def catalog_kinds() -> tuple[tuple[str, ...], dict[str, tuple[str, ...]]]:
    """(robots with catalog FMUs, controller kinds per robot)."""
    return tuple(ROBOTS), dict(CONTROLLERS)


def has_motors(robot: str) -> bool:
    return robot_facts(robot).has_motors


def check_preset(v: Checker, table, robot: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        v.fail(f"[preset] must be a table, got {table!r}")
    options = preset_options(robot)
    out = {}
    for key, value in table.items():
        if key not in options:
            v.fail(f"[preset] {key!r} is not an option of preset {robot}{did_you_mean(key, options)}; options: "
                   f"{', '.join(options)}")
        if key not in PRESET_OPTIONS:
            v.fail(f"[preset] {key!r}: this option is fixed when the catalog FMUs are built (default "
                   f"{options[key][0]!r}); a scenario may set only {', '.join(k for k in PRESET_OPTIONS if k in options)}")
        out[key] = value
    if out:
        try:
            check_preset_options(robot, out)
        except DescriptionError as exc:
            v.fail(f"[preset] {exc}")
    return out


def _param_value(v: Checker, value, label):
    if isinstance(value, bool):
        return 1.0 if value else 0.0
    if isinstance(value, (int, float)):
        if not math.isfinite(value):
            v.fail(f"{label} = {value!r} is not finite")
        return float(value)
    if isinstance(value, list) and value and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value):
        return [float(x) for x in value]
    v.fail(f"{label} = {value!r}: a parameter value must be a finite number, true/false or a list of numbers")


def check_parameters(v: Checker, table, label) -> dict[str, dict[str, Any]]:
    if not isinstance(table, dict):
        v.fail(f"[{label}] must be a table of instances, got {table!r}")
    out: dict[str, dict[str, Any]] = {}
    for inst, params in table.items():
        if inst not in INSTANCES:
            v.fail(f"[{label}.{inst}]: unknown instance {inst!r}{did_you_mean(inst, INSTANCES)}; instances: "
                   f"{', '.join(INSTANCES)}")
        if not isinstance(params, dict):
            v.fail(f"[{label}.{inst}] must be a table of parameters, got {params!r}")
        out[inst] = {str(k): _param_value(v, x, f"{inst}.{k}") for k, x in params.items()}
    return out


def check_initial(v: Checker, table, label) -> dict[str, list[float]]:
    if not isinstance(table, dict):
        v.fail(f"[{label}] must be a table, got {table!r}")
    out = {}
    for k, value in table.items():
        if k not in _INITIAL_KEYS:
            v.fail(f"[{label}] unknown key {k!r}{did_you_mean(k, _INITIAL_KEYS)}; keys: {', '.join(_INITIAL_KEYS)}")
        out[k] = v.numbers(value, f"{label}.{k}")
    for a, b in (("theta", "theta_deg"), ("theta_dot", "theta_dot_deg")):
        if a in out and b in out:
            v.fail(f"[{label}] give {a} or {b}, not both")
    return out


def check_disturbance(v: Checker, table, label) -> Disturbance | None:
    if table is None:
        return None
    if not isinstance(table, dict):
        v.fail(f"[{label}] must be a table, got {table!r}")
    for k in table:
        if k not in _DISTURBANCE_KEYS:
            v.fail(f"[{label}] unknown key {k!r}{did_you_mean(k, _DISTURBANCE_KEYS)}; keys: {', '.join(_DISTURBANCE_KEYS)}")
    if "torque" not in table:
        v.fail(f"[{label}] needs torque (one value per joint, or one for all)")
    time = v.number(table, "time", default=0.0, nonneg=True, label=f"{label}.time")
    torque = v.numbers(table["torque"], f"{label}.torque")
    return Disturbance(time, tuple(torque))


def check_bounds(v: Checker, table) -> Bounds:
    if not isinstance(table, dict):
        v.fail(f"[bounds] must be a table, got {table!r}")
    for k in table:
        if k not in _BOUND_KEYS:
            v.fail(f"[bounds] unknown key {k!r}{did_you_mean(k, _BOUND_KEYS)}; keys: {', '.join(_BOUND_KEYS)}")
    vals = {k: v.number(table, k, positive=True, label=f"bounds.{k}") for k in table}
    return Bounds(**{**{"tracking_error_deg": 90.0}, **vals})


def check_solver(v: Checker, raw, base_step: float, update_mode: str, update_interval: float) -> tuple[str, Solver]:
    """``interface`` (cs | me), and for me ``solver``, ``rtol``, ``atol``; the ME path evaluates the controller
    continuously, so a sampled update mode (B or C slower than the base step, C at all) is refused there."""
    interface = v.choice(raw, "interface", INTERFACES, default="cs")
    method = raw.get("solver", "BDF")
    if isinstance(method, str):
        method = {s.lower(): s for s in SOLVERS}.get(method.lower(), method)
    if method not in SOLVERS:
        v.fail(f"solver must be one of {', '.join(SOLVERS)}, got {method!r}")
    rtol = v.number(raw, "rtol", default=1e-6, positive=True)
    atol = v.number(raw, "atol", default=None, positive=True)
    if rtol >= 1:
        v.fail(f"rtol must be < 1, got {rtol!r}")
    if interface == "me" and (update_mode == "C" or (update_mode == "B" and abs(update_interval - base_step)
                                                      > 1e-9 * base_step)):
        v.fail(f'interface = "me" evaluates the controller continuously, so update_mode {update_mode} at '
               f"update_interval {update_interval:g} s (a sampled controller) has no meaning there: use "
               'interface = "cs", or update_mode = "A" (the parameter hold, kept by the controller itself)')
    return interface, Solver(method, rtol, atol)


def check_connections(v: Checker, items) -> list[ConnectionSpec]:
    if not isinstance(items, list):
        v.fail(f"connections must be an array of tables ([[connections]]), got {items!r}")
    out = []
    for i, c in enumerate(items):
        if not isinstance(c, dict):
            v.fail(f"connections[{i}] must be a table")
        for k in c:
            if k not in _CONNECTION_KEYS:
                v.fail(f"connections[{i}]: unknown key {k!r}; keys: from, to, delay")
        src, dst = c.get("from"), c.get("to")
        for label, s in (("from", src), ("to", dst)):
            if not isinstance(s, str) or "." not in s or s.split(".", 1)[0] not in INSTANCES:
                v.fail(f"connections[{i}].{label} = {s!r}: expected INSTANCE.VARIABLE with INSTANCE one of "
                       f"{', '.join(INSTANCES)}")
        delay = c.get("delay", 0)
        if isinstance(delay, bool) or not isinstance(delay, int) or delay < 0:
            v.fail(f"connections[{i}].delay must be an integer >= 0, got {delay!r}")
        out.append(ConnectionSpec(src, dst, delay))
    return out


def check_variants(v: Checker, items, robot: str, kinds: Sequence[str]) -> list[Variant]:
    if not isinstance(items, list):
        v.fail(f"variants must be an array of tables ([[variants]]), got {items!r}")
    out, seen = [], set()
    for i, var in enumerate(items):
        if not isinstance(var, dict):
            v.fail(f"variants[{i}] must be a table")
        for k in var:
            if k not in VARIANT_FIELDS:
                v.fail(f"variants[{i}]: unknown key {k!r}{did_you_mean(k, VARIANT_FIELDS)}; keys: {', '.join(VARIANT_FIELDS)}")
        name = var.get("name")
        if not isinstance(name, str) or not name.replace("-", "_").isidentifier():
            v.fail(f"variants[{i}].name must be a short identifier (letters, digits, - or _), got {name!r}")
        if name in seen:
            v.fail(f"variants: name {name!r} is used twice")
        seen.add(name)
        sub = Checker(f"{v.where} [variants {name}]")
        if "controller" in var and var["controller"] not in kinds:
            sub.fail(f"controller {var['controller']!r} has no FMU for {robot}; valid: {', '.join(kinds)}")
        if "update_mode" in var:
            sub.choice(var, "update_mode", UPDATE_MODES, default="B", upper=True)
        if "update_interval" in var:
            sub.number(var, "update_interval", positive=True)
        check_parameters(sub, var.get("parameters", {}), "parameters")
        check_initial(sub, var.get("initial", {}), "initial")
        if "disturbance" in var:
            check_disturbance(sub, var["disturbance"], "disturbance")
        label = var.get("label", name)
        if not isinstance(label, str):
            sub.fail(f"label must be a string, got {label!r}")
        out.append(Variant(name, label, copy.deepcopy(var)))
    return out



# ------------------------------------------------------------------------------------------------ TOML out
def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, float)):
        return repr(value) if math.isfinite(value) else ("inf" if value > 0 else "-inf" if value < 0 else "nan")
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(x) for x in value) + "]"
    raise TypeError(f"cannot write {value!r} as TOML")


def _toml_key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else _toml_value(key)


def dumps_toml(data: Mapping[str, Any]) -> str:
    """Minimal TOML writer for scenario dicts (scalars, lists, nested tables, arrays of tables)."""
    lines: list[str] = []

    def table(d: Mapping[str, Any], prefix: str) -> None:
        simple = {k: x for k, x in d.items() if not isinstance(x, dict) and not (
            isinstance(x, list) and x and all(isinstance(i, dict) for i in x))}
        for k, x in simple.items():
            lines.append(f"{_toml_key(k)} = {_toml_value(x)}")
        for k, x in d.items():
            if isinstance(x, dict):
                name = f"{prefix}{_toml_key(k)}"
                if any(not isinstance(i, dict) for i in x.values()) or not x:
                    lines.append("")
                    lines.append(f"[{name}]")
                table(x, name + ".")
        for k, x in d.items():
            if isinstance(x, list) and x and all(isinstance(i, dict) for i in x):
                for item in x:
                    lines.append("")
                    lines.append(f"[[{prefix}{_toml_key(k)}]]")
                    table(item, f"{prefix}{_toml_key(k)}.")

    table(data, "")
    return "\n".join(lines).lstrip("\n") + "\n"
