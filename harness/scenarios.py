"""Scenarios: declarative runs of the seed cases, one TOML file each in ``harness/scenarios/``.

A scenario names the robot preset, the FMU kinds of the catalog (plant, motors when the robot has motors,
trajectory, controller), how they are stepped (base step, duration, controller update mode and interval,
algorithm), what is recorded, parameter overrides per FMU instance, initial conditions, an optional step
load and the bounds that declare a run diverged. The standard connections (plant -> controller,
trajectory -> controller, controller -> motors -> plant, or controller -> plant without motors) are made
by ``harness/run.py`` from the FMUs' own variable names; a scenario may add, replace or remove some.

File format (every key but ``name``, ``robot``, ``controller``, ``base_step`` and ``duration`` optional)::

    name = "t3776-case2"                 # must match the file name
    description = "..."                   # one line
    source = "report Sec. 5.9.2, Fig. 5.8"
    robot = "t3776-case2"                 # a preset of plant/presets.py
    controller = "Lyapunov"               # a controller kind of fmus/catalog.py for that robot
    motors = true                         # default: whether the robot has motors
    trajectory = true                     # default true
    base_step = 1e-4                      # s, the master's communication step
    duration = 10.0                       # s, a whole number of base steps
    record_interval = 0.01                # s (default: the multiple of base_step nearest 0.01)
    update_mode = "B"                     # A (parameter hold), B (full hold), C (hold + latency)
    update_interval = 1e-4                # s (default: the base step)
    algorithm = "gauss-seidel"            # or "jacobi"

    [preset]                              # preset options that are FMU parameters (see PRESET_OPTIONS)
    payload_mass = 227.0

    [parameters.controller]               # FMU parameters per instance: plant, motors, trajectory,
    voltage_limit = 50.0                  # controller; a list sets a vector parameter (Kp = [1, 2]),
    "Kp[2]" = 121.0                       # a number sets every element, "Kp[2]" one element

    [initial]                             # plant initial state: theta | theta_deg, theta_dot |
    theta_deg = [30.0, 30.0]              # theta_dot_deg, beta, beta_dot (SI units but *_deg)

    [disturbance]                         # step load on the plant's disturbance[j] inputs
    time = 0.0                            # s; 0: the inputs' start values (carried by system.ssp);
    torque = [1.0, 1.0]                   # > 0: set by the master at that time (harness.master.SetAt)

    [bounds]                              # divergence: the run stops with status "diverged"
    tracking_error_deg = 90.0             # |theta - theta_ref| of any joint (deg)
    deflection = 0.1                      # |beta| of any vibratory coordinate (m or rad)
    voltage_V = 1e4                       # |voltage| of any motor (V); absent: not checked
    check_interval = 0.01                 # s between checks (default: record_interval)

    [[connections]]                       # extra connections; one to an input already fed replaces it
    from = "plant.theta[1]"
    to = "controller.theta[1]"
    delay = 0                             # samples of the source
    disconnect = ["controller.beta[1]"]   # (top level) standard connections removed, by destination

    [[variants]]                          # runs of one scenario, one after the other, each in its own
    name = "ced"                          # output folder, compared in one plot; a variant may set
    controller = "CED"                    # label, description, controller, update_mode,
    [variants.parameters.controller]      # update_interval, and tables parameters, initial,
    pid = 0                               # disturbance (merged over the scenario's)

Overrides (``flexarm run SCENARIO --set key=value``, :meth:`Scenario.with_sets`): ``key`` is a field
(``duration=2``, ``update_mode=A``), ``INSTANCE.PARAMETER`` (``controller.model_update_interval=0.02``,
``plant.payload_mass=227``, ``controller.Kp=[300,150]``, ``controller.Kp[1]=300``), a table entry
(``preset.payload_mass=227``, ``initial.theta_deg=[0,0]``, ``disturbance.time=1``,
``bounds.tracking_error_deg=45``), ``variants=ced,ctc`` (run only those variants) or
``variants.NAME.KEY=value`` (inside one variant; any other override applies to every variant, over the
variant's own values). The value is read as a TOML value (numbers, lists, true/false); anything else is a
string. All overrides are applied, then the result is validated once (their order does not matter); a bad
key or value raises :class:`ScenarioError` naming the override.
Parameter names are checked against the FMUs when the system is built (``harness/run.py``).
"""
from __future__ import annotations

import copy
import difflib
import math
import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

__all__ = [
    "Scenario", "Variant", "Disturbance", "Bounds", "ConnectionSpec", "ScenarioError", "load_scenario",
    "list_scenarios", "scenario_path", "parse_set", "parse_value", "SCENARIO_DIR", "SEED_SCENARIOS",
    "INSTANCES", "PRESET_OPTIONS", "FIELDS",
]

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
"""Where the shipped scenario files live (``<name>.toml``)."""

SEED_SCENARIOS = (
    "twolink-rigid-ctc", "twolink-rigid-ced", "twolink-rigid-step-pd", "twolink-rigid-step-pid",
    "twolink-flexible-ctc", "twolink-flexible-ced",
    "t3776-case1", "t3776-case1-clip50", "t3776-case2", "t3776-case2-227kg", "t3776-case3",
    "t3776-case3-improper-p",
    "ch6-3link-adaptive", "ch6-6link-adaptive-zero", "ch6-6link-adaptive-over", "ch6-6link-100hz-zero",
    "ch6-6link-100hz-over", "ch6-6link-nonadaptive-100hz",
)
"""The seed cases every release must carry (issue 5)."""

INSTANCES = ("plant", "motors", "trajectory", "controller")
"""FMU instance names of a scenario's system (one per role)."""

UPDATE_MODES = ("A", "B", "C")
ALGORITHMS = ("gauss-seidel", "jacobi")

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
          "duration", "record_interval", "update_mode", "update_interval", "algorithm", "preset",
          "parameters", "initial", "disturbance", "bounds", "connections", "disconnect", "variants")
"""Top-level keys of a scenario file."""

_SCALAR_FIELDS = ("description", "source", "robot", "controller", "motors", "trajectory", "base_step",
                  "duration", "record_interval", "update_mode", "update_interval", "algorithm")
_VARIANT_FIELDS = ("name", "label", "description", "controller", "update_mode", "update_interval",
                   "parameters", "initial", "disturbance")
_INITIAL_KEYS = ("theta", "theta_deg", "theta_dot", "theta_dot_deg", "beta", "beta_dot")
_DISTURBANCE_KEYS = ("time", "torque")
_BOUND_KEYS = ("tracking_error_deg", "deflection", "voltage_V", "check_interval")
_CONNECTION_KEYS = ("from", "to", "delay")


class ScenarioError(ValueError):
    """A scenario file or override is invalid; the message (one line) names the file and the field."""


def _suggest(name: str, pool: Iterable[str]) -> str:
    close = difflib.get_close_matches(str(name), list(pool), n=2, cutoff=0.6)
    return f" (did you mean {' or '.join(repr(c) for c in close)}?)" if close else ""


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


@dataclass
class Scenario:
    """A validated scenario (see the module docstring for the file format)."""

    name: str
    description: str
    source: str
    robot: str
    controller: str
    motors: bool
    trajectory: bool
    base_step: float
    duration: float
    record_interval: float
    update_mode: str
    update_interval: float
    algorithm: str
    preset_options: dict[str, Any]
    parameters: dict[str, dict[str, Any]]
    initial: dict[str, list[float]]
    disturbance: Disturbance | None
    bounds: Bounds
    connections: list[ConnectionSpec]
    disconnect: list[str]
    variants: list[Variant]
    path: Path | None = None
    raw: dict[str, Any] = field(default_factory=dict, repr=False)
    sets: list[str] = field(default_factory=list)
    variant: str | None = None  # set on the scenarios :meth:`resolved_variants` returns
    variant_label: str | None = None

    # ------------------------------------------------------------------ building
    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, path: Path | None = None, where: str | None = None) -> "Scenario":
        """Validate a scenario given as the dict a TOML file parses to; ScenarioError names the field."""
        where = where or (str(path) if path is not None else "scenario")
        raw = copy.deepcopy(dict(data))
        v = _Checker(where)
        unknown = [k for k in raw if k not in FIELDS]
        if unknown:
            k = unknown[0]
            v.fail(f"unknown field {k!r}{_suggest(k, FIELDS)}")
        name = v.string(raw, "name", required=True)
        if path is not None and path.suffix == ".toml" and path.stem != name and path.parent == SCENARIO_DIR:
            v.fail(f"name {name!r} does not match the file name {path.name}")
        robot = v.string(raw, "robot", required=True)
        catalog_robots, kinds = _catalog()
        if robot not in catalog_robots:
            v.fail(f"robot {robot!r} is not a preset with catalog FMUs{_suggest(robot, catalog_robots)}; "
                   f"valid: {', '.join(catalog_robots)}")
        controller = v.string(raw, "controller", required=True)
        if controller not in kinds[robot]:
            v.fail(f"controller {controller!r} has no FMU for {robot}{_suggest(controller, kinds[robot])}; "
                   f"valid: {', '.join(kinds[robot])}")
        has_motors = _has_motors(robot)
        motors = v.boolean(raw, "motors", default=has_motors)
        if motors and not has_motors:
            v.fail(f"motors = true, but robot {robot} has no motors")
        trajectory = v.boolean(raw, "trajectory", default=True)
        base_step = v.number(raw, "base_step", required=True, positive=True)
        duration = v.number(raw, "duration", required=True, positive=True)
        v.multiple(duration, base_step, "duration")
        # default: the multiple of the base step nearest 10 ms (at least one step)
        record_interval = v.number(raw, "record_interval", default=max(1, round(0.01 / base_step)) * base_step,
                                   positive=True)
        v.multiple(record_interval, base_step, "record_interval")
        update_mode = v.choice(raw, "update_mode", UPDATE_MODES, default="B", upper=True)
        update_interval = v.number(raw, "update_interval", default=base_step, positive=True)
        v.multiple(update_interval, base_step, "update_interval")
        algorithm = v.choice(raw, "algorithm", ALGORITHMS, default="gauss-seidel")
        preset_options = _check_preset(v, raw.get("preset", {}), robot)
        parameters = _check_parameters(v, raw.get("parameters", {}), "parameters")
        for opt, value in preset_options.items():  # preset options are FMU parameters of the true robot
            inst, par = PRESET_OPTIONS[opt]
            parameters.setdefault(inst, {}).setdefault(par, value)
        if "motors" in parameters and not motors:
            v.fail("[parameters.motors] is given, but the scenario has no motors")
        if "trajectory" in parameters and not trajectory:
            v.fail("[parameters.trajectory] is given, but the scenario has no trajectory FMU")
        initial = _check_initial(v, raw.get("initial", {}), "initial")
        disturbance = _check_disturbance(v, raw.get("disturbance"), "disturbance")
        if disturbance is not None and disturbance.time > 0:
            v.multiple(disturbance.time, base_step, "disturbance.time")
        bounds = _check_bounds(v, raw.get("bounds", {}))
        if bounds.check_interval is not None:
            v.multiple(bounds.check_interval, base_step, "bounds.check_interval")
        connections = _check_connections(v, raw.get("connections", []))
        disconnect = v.strings(raw, "disconnect")
        variants = _check_variants(v, raw.get("variants", []), robot, kinds[robot])
        return cls(
            name=name, description=v.string(raw, "description", default=""), source=v.string(raw, "source", default=""),
            robot=robot, controller=controller, motors=motors, trajectory=trajectory, base_step=base_step,
            duration=duration, record_interval=record_interval, update_mode=update_mode,
            update_interval=update_interval, algorithm=algorithm, preset_options=preset_options,
            parameters=parameters, initial=initial, disturbance=disturbance, bounds=bounds,
            connections=connections, disconnect=disconnect, variants=variants, path=path, raw=raw)

    # ------------------------------------------------------------------ overrides
    def with_sets(self, sets: Iterable[str] | Mapping[str, Any]) -> "Scenario":
        """A new scenario with ``--set key=value`` overrides applied (strings ``"k=v"`` or a mapping of
        key -> already parsed value). ScenarioError names the override that is wrong."""
        items: list[tuple[str, Any, str]] = []
        if isinstance(sets, Mapping):
            items = [(str(k), v, f"{k}={v}") for k, v in sets.items()]
        else:
            for text in sets:
                k, value = parse_set(text)
                items.append((k, value, text))
        raw = copy.deepcopy(self.raw)
        for key, value, text in items:  # all applied first: their order does not matter
            try:
                _apply_set(raw, key, value)
            except ScenarioError as exc:
                raise ScenarioError(f"--set {text}: {exc}") from None
        marker = "\x00sets"
        try:
            out = Scenario.from_dict(raw, path=self.path, where=marker)
        except ScenarioError as exc:
            msg = str(exc)
            msg = msg[len(marker) + 2:] if msg.startswith(marker) else msg
            # name the override the message is about (the last one whose key it mentions), else all of them
            culprits = [t for k, _, t in items if _mentions(msg, k)]
            label = culprits[-1] if culprits else ", ".join(t for _, _, t in items)
            raise ScenarioError(f"--set {label}: {msg}") from None
        out.sets = list(self.sets) + [t for _, _, t in items]
        return out

    # ------------------------------------------------------------------ variants
    def resolved_variants(self) -> list["Scenario"]:
        """One scenario per variant (the variant's fields merged over this one's; ``variant`` set), or
        ``[self]`` when there are none."""
        if not self.variants:
            return [self]
        out = []
        for var in self.variants:
            raw = copy.deepcopy(self.raw)
            raw.pop("variants", None)
            for k, value in var.raw.items():
                if k in ("name", "label"):
                    continue
                if k in ("parameters", "initial", "disturbance"):
                    raw[k] = _merge(raw.get(k, {}), value)
                else:
                    raw[k] = copy.deepcopy(value)
            for text in self.sets:  # a --set outside variants.* beats what the variant's own table says
                key, value = parse_set(text)
                if not key.startswith("variants"):
                    _apply_set(raw, key, value)
            sc = Scenario.from_dict(raw, path=self.path, where=f"{self.where} [variants {var.name}]")
            sc.variant, sc.variant_label = var.name, var.label
            sc.sets = list(self.sets)
            if var.raw.get("description"):
                sc.description = var.raw["description"]
            out.append(sc)
        return out

    @property
    def where(self) -> str:
        return str(self.path) if self.path is not None else self.name

    @property
    def label(self) -> str:
        return self.variant_label or self.variant or self.name

    @property
    def n_steps(self) -> int:
        return int(round(self.duration / self.base_step))

    def summary_line(self) -> str:
        extra = f", variants {', '.join(v.name for v in self.variants)}" if self.variants else ""
        kinds = list(dict.fromkeys(v.raw.get("controller", self.controller) for v in self.variants)) or [self.controller]
        return (f"{self.robot} {' vs '.join(kinds)}, {self.duration:g} s at {self.base_step * 1e3:g} ms, "
                f"update {self.update_mode} {self.update_interval * 1e3:g} ms{extra}")

    def to_toml(self) -> str:
        """The scenario (with its overrides applied) as TOML text."""
        return dumps_toml(self.raw)


# ------------------------------------------------------------------------------------------------ loading
def scenario_path(name_or_path: str | os.PathLike) -> Path:
    """The file of a scenario name (``harness/scenarios/<name>.toml``) or a path to a .toml file."""
    text = str(name_or_path)
    p = Path(text)
    if text.endswith(".toml") or os.sep in text or p.is_file():
        if not p.exists():
            raise ScenarioError(f"scenario file {text} does not exist")
        if not p.is_file():
            raise ScenarioError(f"scenario file {text} is not a file")
        return p
    f = SCENARIO_DIR / f"{text}.toml"
    if not f.is_file():
        names = list_scenarios()
        raise ScenarioError(f"unknown scenario {text!r}{_suggest(text, names)}; known: {', '.join(names)} "
                            "(or give the path of a .toml file)")
    return f


def load_scenario(name_or_path: str | os.PathLike | Scenario, sets: Iterable[str] = ()) -> Scenario:
    """Load and validate a scenario by name or path, then apply ``sets`` (``"key=value"`` strings)."""
    if isinstance(name_or_path, Scenario):
        sc = name_or_path
    else:
        path = scenario_path(name_or_path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as exc:
            raise ScenarioError(f"cannot read scenario file {path}: {exc}") from None
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise ScenarioError(f"{path}: not valid TOML: {exc}") from None
        sc = Scenario.from_dict(data, path=path.resolve() if path.parent.resolve() == SCENARIO_DIR else path)
    sets = list(sets)
    return sc.with_sets(sets) if sets else sc


def list_scenarios() -> list[str]:
    """Names of the shipped scenarios, sorted."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml"))


# ------------------------------------------------------------------------------------------------ --set
def parse_value(text: str) -> Any:
    """A ``--set`` value: a TOML value (``2``, ``1e-3``, ``[1, 2]``, ``true``, ``"x"``), else the text."""
    text = text.strip()
    if not text:
        raise ScenarioError("empty value")
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        pass
    if text.startswith("[") or text.startswith("{") or text.startswith('"') or text.startswith("'"):
        raise ScenarioError(f"value {text!r} is not a valid TOML value")
    return text


def parse_set(text: str) -> tuple[str, Any]:
    """``"key=value"`` -> (key, parsed value); ScenarioError naming it if it is not of that form."""
    if not isinstance(text, str) or "=" not in text:
        raise ScenarioError(f"--set {text}: expected KEY=VALUE")
    key, value = text.split("=", 1)
    key = key.strip()
    if not key:
        raise ScenarioError(f"--set {text}: empty key")
    try:
        return key, parse_value(value)
    except ScenarioError as exc:
        raise ScenarioError(f"--set {text}: {exc}") from None


def _split_key(key: str) -> list[str]:
    """``controller.Kp[1]`` -> ["controller", "Kp[1]"]; dots inside brackets are kept."""
    parts, cur, depth = [], "", 0
    for ch in key:
        if ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        if ch == "." and depth == 0:
            parts.append(cur)
            cur = ""
        else:
            cur += ch
    parts.append(cur)
    if any(not p for p in parts):
        raise ScenarioError(f"key {key!r} has an empty part")
    return parts


def _apply_set(raw: dict, key: str, value: Any) -> None:
    parts = _split_key(key)
    head = parts[0]
    if head == "name":
        raise ScenarioError("the name of a scenario cannot be changed")
    if head in _SCALAR_FIELDS and len(parts) == 1:
        raw[head] = value
        return
    if head == "disconnect" and len(parts) == 1:
        raw["disconnect"] = value if isinstance(value, list) else [v for v in str(value).split(",") if v]
        return
    if head == "variants":
        variants = raw.get("variants") or []
        names = [v.get("name") for v in variants if isinstance(v, dict)]
        if len(parts) == 1:  # select variants
            wanted = value if isinstance(value, list) else [v.strip() for v in str(value).split(",") if v.strip()]
            unknown = [w for w in wanted if w not in names]
            if not names:
                raise ScenarioError("the scenario has no variants")
            if unknown or not wanted:
                raise ScenarioError(f"unknown variant {unknown[0] if unknown else ''!r}; variants: {', '.join(names)}")
            raw["variants"] = [v for v in variants if v.get("name") in wanted]
            return
        name = parts[1]
        if name not in names:
            raise ScenarioError(f"unknown variant {name!r}; variants: {', '.join(names) or '(none)'}")
        target = next(v for v in variants if v.get("name") == name)
        if len(parts) < 3:
            raise ScenarioError(f"variants.{name}: give a field, e.g. variants.{name}.controller.Kp=...")
        _apply_set_to(target, parts[2:], value, variant=True)
        return
    _apply_set_to(raw, parts, value, variant=False)


def _apply_set_to(raw: dict, parts: list[str], value: Any, variant: bool) -> None:
    head = parts[0]
    scalars = ("label", "description", "controller", "update_mode", "update_interval") if variant else _SCALAR_FIELDS
    if head in scalars and len(parts) == 1:
        raw[head] = value
        return
    if head in INSTANCES:
        parts = ["parameters"] + parts
        head = "parameters"
    tables = {"parameters": 3, "initial": 2, "disturbance": 2}
    if not variant:
        tables.update({"preset": 2, "bounds": 2})
    if head in tables:
        if len(parts) != tables[head]:
            form = {"parameters": "INSTANCE.PARAMETER"}.get(head, f"{head}.KEY")
            raise ScenarioError(f"key {'.'.join(parts)!r}: expected {form}")
        table = raw.setdefault(head, {})
        if not isinstance(table, dict):
            raise ScenarioError(f"[{head}] is not a table")
        if head == "parameters":
            inst = table.setdefault(parts[1], {})
            if not isinstance(inst, dict):
                raise ScenarioError(f"[parameters.{parts[1]}] is not a table")
            inst[parts[2]] = value
        else:
            table[parts[1]] = value
        return
    pool = list(scalars) + list(tables) + list(INSTANCES) + ([] if variant else ["variants", "disconnect"])
    raise ScenarioError(f"unknown key {'.'.join(parts)!r}{_suggest(head, pool)}; keys: fields "
                        f"({', '.join(scalars)}), INSTANCE.PARAMETER with INSTANCE one of {', '.join(INSTANCES)}, "
                        f"or {', '.join(t + '.KEY' for t in tables if t != 'parameters')}"
                        + ("" if variant else ", variants=NAMES, variants.NAME.KEY"))


def _mentions(message: str, key: str) -> bool:
    parts = _split_key(key) if key else [key]
    names = {key, parts[-1], parts[0]} - {"parameters", "variants"}
    return any(n and n in message for n in names)


def _merge(base: Any, over: Any) -> Any:
    if isinstance(base, dict) and isinstance(over, dict):
        out = copy.deepcopy(base)
        for k, v in over.items():
            out[k] = _merge(out.get(k), v) if k in out else copy.deepcopy(v)
        return out
    return copy.deepcopy(over)


# ------------------------------------------------------------------------------------------------ checks
class _Checker:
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
        n = round(value / step)
        if n < 1 or abs(n * step - value) > 1e-9 * max(value, step):
            self.fail(f"{label} = {value!r} s is not a whole number (>= 1) of base steps of {step!r} s")

    def numbers(self, value, label, *, length=None) -> list[float]:
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            value = [value]
        if (not isinstance(value, list) or not value
                or not all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in value)):
            self.fail(f"{label} must be a number or a list of finite numbers, got {value!r}")
        if length is not None and len(value) != length:
            self.fail(f"{label} has {len(value)} values, expected {length}")
        return [float(x) for x in value]


def _catalog() -> tuple[tuple[str, ...], dict[str, tuple[str, ...]]]:
    from fmus.catalog import CONTROLLERS, ROBOTS

    return tuple(ROBOTS), dict(CONTROLLERS)


_MOTORS: dict[str, bool] = {}


def _has_motors(robot: str) -> bool:
    if robot not in _MOTORS:
        from plant.presets import preset

        _MOTORS[robot] = bool(preset(robot).has_actuators)
    return _MOTORS[robot]


def _n_theta(robot: str) -> int:
    from plant.presets import preset

    return preset(robot).n_theta


def _check_preset(v: _Checker, table, robot: str) -> dict[str, Any]:
    if not isinstance(table, dict):
        v.fail(f"[preset] must be a table, got {table!r}")
    from plant.errors import DescriptionError
    from plant.presets import preset_options

    options = preset_options(robot)
    out = {}
    for key, value in table.items():
        if key not in options:
            v.fail(f"[preset] {key!r} is not an option of preset {robot}{_suggest(key, options)}; options: "
                   f"{', '.join(options)}")
        if key not in PRESET_OPTIONS:
            v.fail(f"[preset] {key!r}: this option is fixed when the catalog FMUs are built (default "
                   f"{options[key][0]!r}); a scenario may set only {', '.join(k for k in PRESET_OPTIONS if k in options)}")
        out[key] = value
    if out:
        try:
            from plant.presets import preset

            preset(robot, **out)
        except DescriptionError as exc:
            v.fail(f"[preset] {exc}")
    return out


def _param_value(v: _Checker, value, label):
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


def _check_parameters(v: _Checker, table, label) -> dict[str, dict[str, Any]]:
    if not isinstance(table, dict):
        v.fail(f"[{label}] must be a table of instances, got {table!r}")
    out: dict[str, dict[str, Any]] = {}
    for inst, params in table.items():
        if inst not in INSTANCES:
            v.fail(f"[{label}.{inst}]: unknown instance {inst!r}{_suggest(inst, INSTANCES)}; instances: "
                   f"{', '.join(INSTANCES)}")
        if not isinstance(params, dict):
            v.fail(f"[{label}.{inst}] must be a table of parameters, got {params!r}")
        out[inst] = {str(k): _param_value(v, x, f"{inst}.{k}") for k, x in params.items()}
    return out


def _check_initial(v: _Checker, table, label) -> dict[str, list[float]]:
    if not isinstance(table, dict):
        v.fail(f"[{label}] must be a table, got {table!r}")
    out = {}
    for k, value in table.items():
        if k not in _INITIAL_KEYS:
            v.fail(f"[{label}] unknown key {k!r}{_suggest(k, _INITIAL_KEYS)}; keys: {', '.join(_INITIAL_KEYS)}")
        out[k] = v.numbers(value, f"{label}.{k}")
    for a, b in (("theta", "theta_deg"), ("theta_dot", "theta_dot_deg")):
        if a in out and b in out:
            v.fail(f"[{label}] give {a} or {b}, not both")
    return out


def _check_disturbance(v: _Checker, table, label) -> Disturbance | None:
    if table is None:
        return None
    if not isinstance(table, dict):
        v.fail(f"[{label}] must be a table, got {table!r}")
    for k in table:
        if k not in _DISTURBANCE_KEYS:
            v.fail(f"[{label}] unknown key {k!r}{_suggest(k, _DISTURBANCE_KEYS)}; keys: {', '.join(_DISTURBANCE_KEYS)}")
    if "torque" not in table:
        v.fail(f"[{label}] needs torque (one value per joint, or one for all)")
    time = v.number(table, "time", default=0.0, nonneg=True, label=f"{label}.time")
    torque = v.numbers(table["torque"], f"{label}.torque")
    return Disturbance(time, tuple(torque))


def _check_bounds(v: _Checker, table) -> Bounds:
    if not isinstance(table, dict):
        v.fail(f"[bounds] must be a table, got {table!r}")
    for k in table:
        if k not in _BOUND_KEYS:
            v.fail(f"[bounds] unknown key {k!r}{_suggest(k, _BOUND_KEYS)}; keys: {', '.join(_BOUND_KEYS)}")
    vals = {k: v.number(table, k, positive=True, label=f"bounds.{k}") for k in table}
    return Bounds(**{**{"tracking_error_deg": 90.0}, **vals})


def _check_connections(v: _Checker, items) -> list[ConnectionSpec]:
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


def _check_variants(v: _Checker, items, robot: str, kinds: Sequence[str]) -> list[Variant]:
    if not isinstance(items, list):
        v.fail(f"variants must be an array of tables ([[variants]]), got {items!r}")
    out, seen = [], set()
    for i, var in enumerate(items):
        if not isinstance(var, dict):
            v.fail(f"variants[{i}] must be a table")
        for k in var:
            if k not in _VARIANT_FIELDS:
                v.fail(f"variants[{i}]: unknown key {k!r}{_suggest(k, _VARIANT_FIELDS)}; keys: {', '.join(_VARIANT_FIELDS)}")
        name = var.get("name")
        if not isinstance(name, str) or not name.replace("-", "_").isidentifier():
            v.fail(f"variants[{i}].name must be a short identifier (letters, digits, - or _), got {name!r}")
        if name in seen:
            v.fail(f"variants: name {name!r} is used twice")
        seen.add(name)
        sub = _Checker(f"{v.where} [variants {name}]")
        if "controller" in var and var["controller"] not in kinds:
            sub.fail(f"controller {var['controller']!r} has no FMU for {robot}; valid: {', '.join(kinds)}")
        if "update_mode" in var:
            sub.choice(var, "update_mode", UPDATE_MODES, default="B", upper=True)
        if "update_interval" in var:
            sub.number(var, "update_interval", positive=True)
        _check_parameters(sub, var.get("parameters", {}), "parameters")
        _check_initial(sub, var.get("initial", {}), "initial")
        if "disturbance" in var:
            _check_disturbance(sub, var["disturbance"], "disturbance")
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
