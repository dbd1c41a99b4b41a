"""Scenarios: declarative runs of the seed cases, one TOML file each in ``harness/runs/scenarios/``.

A scenario names the robot preset, the FMU kinds of the catalog (plant, motors when the robot has motors,
trajectory, controller), how they are stepped (base step, duration, controller update mode and interval,
algorithm), what is recorded, parameter overrides per FMU instance, initial conditions, an optional step
load and the bounds that declare a run diverged. The standard connections (plant -> controller,
trajectory -> controller, controller -> motors -> plant, or controller -> plant without motors) are made
by ``harness/runs/run.py`` from the FMUs' own variable names; a scenario may add, replace or remove some.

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
    interface = "me"                      # "cs" (default): FMI 2.0 co-simulation, the controller sampled at
                                          # the base step; "me": the FMI 3.0 Model Exchange twins in one ODE,
                                          # the controller evaluated continuously (harness/engine/me.py)
    solver = "BDF"                        # me: LSODA, BDF or Radau (scipy solve_ivp)
    rtol = 1e-6                           # me: relative tolerance
    atol = 1e-9                           # me: absolute tolerance (default rtol / 1000)

    [preset]                              # preset options that are FMU parameters (see PRESET_OPTIONS)
    payload_mass = 227.0

    [parameters.controller]               # FMU parameters per instance: plant, motors, trajectory,
    voltage_limit = 50.0                  # controller; a list sets a vector parameter (Kp = [1, 2]),
    "Kp[2]" = 121.0                       # a number sets every element, "Kp[2]" one element

    [initial]                             # plant initial state: theta | theta_deg, theta_dot |
    theta_deg = [30.0, 30.0]              # theta_dot_deg, beta, beta_dot (SI units but *_deg)

    [disturbance]                         # step load on the plant's disturbance[j] inputs
    time = 0.0                            # s; 0: the inputs' start values (carried by system.ssp);
    torque = [1.0, 1.0]                   # > 0: set by the master at that time (harness.engine.SetAt)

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
Parameter names are checked against the FMUs when the system is built (``harness/runs/run.py``).
"""
from __future__ import annotations

import copy
import os
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping

from harness.engine.errors import did_you_mean

from .overrides import apply_set, mentions, merge, parse_set, parse_value
from harness.engine.system import ALGORITHMS, steps_of
from harness.engine.update_modes import UPDATE_MODES

from .scenario_format import (FIELDS, INSTANCES, PRESET_OPTIONS, Bounds, Checker, ConnectionSpec, Disturbance,
                              ScenarioError, Solver, Variant, catalog_kinds, check_bounds, check_connections,
                              check_disturbance, check_initial, check_parameters, check_preset, check_solver,
                              check_variants, dumps_toml, has_motors)

__all__ = [
    "Scenario", "Variant", "Disturbance", "Bounds", "ConnectionSpec", "ScenarioError", "Solver", "load_scenario",
    "list_scenarios", "scenario_path", "parse_set", "parse_value", "SCENARIO_DIR", "SEED_SCENARIOS",
    "INSTANCES", "PRESET_OPTIONS", "FIELDS", "dumps_toml", "list_scenarios_lines",
]

_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+=-]{0,99}")
"""A scenario name: one path component (it names the run's folder), nothing a shell or a file system reads
specially."""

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
    interface: str = "cs"
    solver: Solver = field(default_factory=Solver)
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
        v = Checker(where)
        unknown = [k for k in raw if k not in FIELDS]
        if unknown:
            k = unknown[0]
            v.fail(f"unknown field {k!r}{did_you_mean(k, FIELDS)}")
        name = v.string(raw, "name", required=True)
        if not _NAME.fullmatch(name) or name in (".", ".."):
            v.fail(f"name {name!r} must be one path component of at most 100 letters, digits and _ - . + = "
                   "(not starting with . or -): it names the output folder runs/NAME")
        if path is not None and path.suffix == ".toml" and path.stem != name and path.parent == SCENARIO_DIR:
            v.fail(f"name {name!r} does not match the file name {path.name}")
        robot = v.string(raw, "robot", required=True)
        catalog_robots, kinds = catalog_kinds()
        if robot not in catalog_robots:
            v.fail(f"robot {robot!r} is not a preset with catalog FMUs{did_you_mean(robot, catalog_robots)}; "
                   f"valid: {', '.join(catalog_robots)}")
        controller = v.string(raw, "controller", required=True)
        if controller not in kinds[robot]:
            v.fail(f"controller {controller!r} has no FMU for {robot}{did_you_mean(controller, kinds[robot])}; "
                   f"valid: {', '.join(kinds[robot])}")
        robot_has_motors = has_motors(robot)
        motors = v.boolean(raw, "motors", default=robot_has_motors)
        if motors and not robot_has_motors:
            v.fail(f"motors = true, but robot {robot} has no motors")
        trajectory = v.boolean(raw, "trajectory", default=True)
        base_step = v.number(raw, "base_step", required=True, positive=True)
        duration = v.number(raw, "duration", required=True, positive=True)
        v.multiple(duration, base_step, "duration")
        # default: the multiple of the base step nearest 10 ms (at least one step)
        record_interval = v.number(raw, "record_interval", default=max(1, round(0.01 / base_step)) * base_step,
                                   positive=True)
        v.multiple(record_interval, base_step, "record_interval")
        if "record_interval" in raw:
            v.within_run(record_interval, duration, "record_interval", "only t = 0 and the final state would be recorded")
        else:
            record_interval = min(record_interval, duration)  # the default, for runs shorter than 10 ms
        update_mode = v.choice(raw, "update_mode", UPDATE_MODES, default="B", upper=True)
        update_interval = v.number(raw, "update_interval", default=base_step, positive=True)
        v.multiple(update_interval, base_step, "update_interval")
        v.within_run(update_interval, duration, "update_interval", "the controller would update at t = 0 only")
        algorithm = v.choice(raw, "algorithm", ALGORITHMS, default="gauss-seidel")
        interface, solver = check_solver(v, raw, base_step, update_mode, update_interval)
        preset_options = check_preset(v, raw.get("preset", {}), robot)
        parameters = check_parameters(v, raw.get("parameters", {}), "parameters")
        for opt, value in preset_options.items():  # preset options are FMU parameters of the true robot
            inst, par = PRESET_OPTIONS[opt]
            parameters.setdefault(inst, {}).setdefault(par, value)
        if "motors" in parameters and not motors:
            v.fail("[parameters.motors] is given, but the scenario has no motors")
        if "trajectory" in parameters and not trajectory:
            v.fail("[parameters.trajectory] is given, but the scenario has no trajectory FMU")
        initial = check_initial(v, raw.get("initial", {}), "initial")
        disturbance = check_disturbance(v, raw.get("disturbance"), "disturbance")
        if disturbance is not None and disturbance.time > 0:
            v.multiple(disturbance.time, base_step, "disturbance.time")
            if disturbance.time >= duration:
                v.fail(f"disturbance.time = {disturbance.time!r} s is not before the end of the run (duration = "
                       f"{duration!r} s): the step load would never act")
        bounds = check_bounds(v, raw.get("bounds", {}))
        if bounds.check_interval is not None:
            v.multiple(bounds.check_interval, base_step, "bounds.check_interval")
            v.within_run(bounds.check_interval, duration, "bounds.check_interval",
                         "the bounds would be checked at t = 0 only")
        connections = check_connections(v, raw.get("connections", []))
        disconnect = v.strings(raw, "disconnect")
        variants = check_variants(v, raw.get("variants", []), robot, kinds[robot])
        return cls(
            name=name, description=v.string(raw, "description", default=""), source=v.string(raw, "source", default=""),
            robot=robot, controller=controller, motors=motors, trajectory=trajectory, base_step=base_step,
            duration=duration, record_interval=record_interval, update_mode=update_mode,
            update_interval=update_interval, algorithm=algorithm, preset_options=preset_options,
            parameters=parameters, initial=initial, disturbance=disturbance, bounds=bounds,
            connections=connections, disconnect=disconnect, variants=variants, interface=interface, solver=solver,
            path=path, raw=raw)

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
                apply_set(raw, key, value)
            except ScenarioError as exc:
                raise ScenarioError(f"--set {text}: {exc}") from None
        marker = "\x00sets"
        try:
            out = Scenario.from_dict(raw, path=self.path, where=marker)
        except ScenarioError as exc:
            msg = str(exc)
            msg = msg[len(marker):].lstrip(": ") if msg.startswith(marker) else msg  # "[variants NAME]: ..." stays whole
            # name the overrides the message is about (those whose key it mentions), else all of them
            culprits = [t for k, _, t in items if mentions(msg, k)]
            label = ", ".join(culprits or [t for _, _, t in items])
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
                    raw[k] = merge(raw.get(k, {}), value)
                else:
                    raw[k] = copy.deepcopy(value)
            for text in self.sets:  # a --set outside variants.* beats what the variant's own table says
                key, value = parse_set(text)
                if not key.startswith("variants"):
                    apply_set(raw, key, value)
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
        return steps_of(self.duration, self.base_step, "duration")

    def summary_line(self) -> str:
        extra = f", variants {', '.join(v.name for v in self.variants)}" if self.variants else ""
        kinds = list(dict.fromkeys(v.raw.get("controller", self.controller) for v in self.variants)) or [self.controller]
        if self.interface == "me":
            return (f"{self.robot} {' vs '.join(kinds)}, {self.duration:g} s, Model Exchange ({self.solver.method} "
                    f"rtol {self.solver.rtol:g}){extra}")
        return (f"{self.robot} {' vs '.join(kinds)}, {self.duration:g} s at {self.base_step * 1e3:g} ms, "
                f"update {self.update_mode} {self.update_interval * 1e3:g} ms{extra}")

    def to_toml(self) -> str:
        """The scenario (with its overrides applied) as TOML text."""
        return dumps_toml(self.raw)


# ------------------------------------------------------------------------------------------------ loading
def scenario_path(name_or_path: str | os.PathLike) -> Path:
    """The file of a scenario name (``harness/runs/scenarios/<name>.toml``) or a path to a .toml file."""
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
        raise ScenarioError(f"unknown scenario {text!r}{did_you_mean(text, names)}; known: {', '.join(names)} "
                            "(or give the path of a .toml file)")
    return f


def load_scenario(name_or_path: str | os.PathLike | Scenario, sets: Iterable[str] = ()) -> Scenario:
    """Load and validate a scenario by name or path, then apply ``sets`` (``"key=value"`` strings)."""
    if isinstance(name_or_path, Scenario):
        sc = name_or_path
    else:
        path = scenario_path(name_or_path)
        try:
            text = path.read_text(encoding="utf-8-sig")  # a byte order mark (Windows editors) is not TOML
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




def list_scenarios_lines() -> list[str]:
    """One line per shipped scenario (name, robot/controller/steps) and one with its description, for
    ``flexarm list``; a file that does not validate is listed as INVALID with the reason."""
    lines = []
    for name in list_scenarios():
        try:
            sc = load_scenario(name)
            lines.append(f"  {name:<28} {sc.summary_line()}")
            lines.append(f"  {'':<28}   {sc.description}")
        except ScenarioError as exc:
            lines.append(f"  {name:<28} INVALID: {exc}")
    return lines
