"""The System of one scenario (design §3.5): the catalog FMUs as instances ``plant``, ``trajectory``,
``controller``, ``motors``, the scenario's parameter values and initial state, the standard connections, the
step load and the update mode; :class:`Prepared` keeps what recording, monitoring and the summary need.

A scenario of ``interface = "me"`` gets the same instances, parameters and connections made of the FMUs'
Model Exchange twins (same parameter names; the standard connections the twins do not declare, the linear
torque law of design §3.4, simply do not arise), in a System of interface "me" that harness/engine/me.py
integrates as one ODE.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fmus.catalog import BACKENDS, robot_facts
from harness.engine.errors import ConfigError, did_you_mean
from harness.engine.fmu import FmuInfo, range_problem
from harness.engine.manipulators import Manipulator, SetAt
from harness.engine.system import System

from .fmu_cache import ensure_fmus
from .scenarios import Scenario
from .update_modes import apply_me_update_mode, apply_update_mode

__all__ = ["Prepared", "build_system", "elements"]


@dataclass
class Prepared:
    """A scenario made into a System, with what recording, monitoring and the summary need."""

    scenario: Scenario
    system: System
    manipulators: list[Manipulator]
    record: list[str]
    fmus: dict[str, Path]
    n_theta: int
    n_beta: int
    theta_units: tuple[str, ...]
    beta_units: tuple[str, ...]
    beta_labels: tuple[str, ...]
    notes: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    @property
    def has_motors(self) -> bool:
        return "motors" in self.system.instances

    @property
    def adaptive(self) -> bool:
        return self.scenario.controller in ("Adaptive", "NonAdaptive")

    def info(self, instance: str) -> FmuInfo:
        return self.system.instances[instance].info

    def value(self, instance: str, name: str) -> float:
        """The value a parameter has in the run: the override, else the FMU's start value."""
        inst = self.system.instances[instance]
        if name in inst.parameters:
            return float(inst.parameters[name])
        if name in inst.start_values:
            return float(inst.start_values[name])
        v = inst.info.variables[name]
        return float(v.start) if v.start is not None else 0.0

    def vector(self, instance: str, base: str) -> np.ndarray:
        names = elements(self.info(instance), base)
        return np.array([self.value(instance, n) for n in names])


def elements(info: FmuInfo, base: str) -> list[str]:
    """``base`` -> [base] if a scalar variable, else [base[1], base[2], ...] as declared."""
    if base in info.variables:
        return [base]
    out = []
    k = 1
    while f"{base}[{k}]" in info.variables:
        out.append(f"{base}[{k}]")
        k += 1
    return out


def _expand(info: FmuInfo, instance: str, name: str, value: Any, where: str,
            causalities: Sequence[str] = ("parameter",)) -> dict[str, Any]:
    """A scenario value for ``name`` (scalar, vector base name or element) as FMU variable values."""
    names = elements(info, name)
    if not names:
        pool = sorted({n.split("[")[0] for n, v in info.variables.items() if v.causality in causalities})
        raise ConfigError(f"{where}: {instance}.{name}: {info.model_name} has no {causalities[0]} {name!r}"
                          f"{did_you_mean(name, pool)}")
    bad = [n for n in names if info.variables[n].causality not in causalities]
    if bad:
        raise ConfigError(f"{where}: {instance}.{bad[0]} is a{'n' if info.variables[bad[0]].causality[0] in 'aeiou' else ''} "
                          f"{info.variables[bad[0]].causality} of {info.model_name}, not a {causalities[0]}")
    if isinstance(value, list):
        if len(names) == 1 and names[0] == name:
            if len(value) != 1:
                raise ConfigError(f"{where}: {instance}.{name} is a scalar, got {len(value)} values")
            value = value[0]
        elif len(value) != len(names):
            raise ConfigError(f"{where}: {instance}.{name} has {len(names)} elements, got {len(value)} values")
        else:
            return {n: float(x) for n, x in zip(names, value)}
    return {n: float(value) for n in names}


def _in_range(info: FmuInfo, instance: str, values: dict[str, Any], where: str) -> dict[str, Any]:
    """``values`` if each is within the min/max its FMU declares; else a ConfigError naming the first.

    Checked here, before any FMU is instantiated, because the FMU itself only refuses such a value when it
    leaves initialization mode, after the run has started (and as an FMU failure, not bad input)."""
    for name, value in values.items():
        problem = range_problem(info.variables[name], value)
        if problem:
            raise ConfigError(f"{where}: {instance}.{name} = {value!r} {problem} (declared by {info.model_name})")
    return values


ADD_ORDER = ("plant", "trajectory", "controller", "motors")
"""Instances in the order they are added: the initialization tie-break opens the plant/controller loop at the
plant, so the controller's first command sees the plant's initial state."""
GAUSS_SEIDEL_ORDER = ("controller", "motors", "plant", "trajectory")
"""Stepping order: the command computed from the samples at t_k is applied from t_k (mode B), and the
controller reads the reference at t_k."""

STANDARD_CONNECTIONS: tuple[tuple[str, str, str, str | None], ...] = (
    # (from instance, variable, to instance, only when the system has / has not motors)
    ("plant", "theta", "controller", None), ("plant", "theta_dot", "controller", None),
    ("plant", "beta", "controller", None), ("plant", "beta_dot", "controller", None),
    ("trajectory", "theta_ref", "controller", None), ("trajectory", "theta_ref_dot", "controller", None),
    ("trajectory", "theta_ref_ddot", "controller", None),
    ("controller", "voltage", "motors", "motors"), ("plant", "theta", "motors", "motors"),
    ("plant", "theta_dot", "motors", "motors"),
    ("motors", "torque", "plant", "motors"),  # the linear torque law of design §3.4: torque and its derivatives
    ("motors", "torque_speed_derivative", "plant", "motors"), ("motors", "torque_angle_derivative", "plant", "motors"),
    # a controller's handed-over derivative gain (derivative_to_plant): through the motors, or straight on
    ("controller", "voltage_speed_derivative", "motors", "motors"),
    ("motors", "handed_speed_derivative", "plant", "motors"),
    ("controller", "torque", "plant", "no motors"),  # without motors the controller's u drives the arm
    ("controller", "handed_speed_derivative", "plant", "no motors"),
    # the Ch. 6 regression integrals the plant integrates for a sampled Adaptive controller (fmus/runtime.py)
    ("plant", "regression_Xi", "controller", None), ("plant", "regression_xi", "controller", None),
    ("plant", "regression_time", "controller", None),
    ("controller", "regression_needed", "plant", None),  # the plant integrates them while they are read
)
"""The connections every scenario gets, element by element where both ends declare the variable."""


def _instances(sc: Scenario, build_dir, log) -> tuple[System, dict[str, Path]]:
    """The System with one instance per role of the scenario (the catalog FMUs, built when needed)."""
    kinds = {"plant": "Plant", "controller": sc.controller}
    if sc.trajectory:
        kinds["trajectory"] = "Trajectory"
    if sc.motors:
        kinds["motors"] = "Motors"
    paths = ensure_fmus(sc.robot, kinds.values(), build_dir, log=log, interface=sc.interface)
    system = System(sc.name if sc.variant is None else f"{sc.name}-{sc.variant}", base_step=sc.base_step,
                    stop_time=sc.duration, algorithm=sc.algorithm,
                    description=f"{sc.description} [{sc.source}]" if sc.source else sc.description,
                    interface=sc.interface)
    fmus = {role: paths[kinds[role]] for role in ADD_ORDER if role in kinds}
    for role, path in fmus.items():
        system.add(role, path)
    return system, fmus


SCENARIO_BACKEND = BACKENDS.index("auto")
"""The plant kernel code a scenario runs unless it sets ``plant.backend``."""


CS_INTEGRATION = ("integrator", "internal_step")
"""Plant parameters of the co-simulation FMU's own integration, which its Model Exchange twin does not have: a
scenario may set them for its CS run and still run on the ME path."""


def _set_parameters(sc: Scenario, system: System) -> None:
    """The scenario's parameter values (preset options were merged into plant/motors parameters by the
    scenario), each checked against the FMU's variables and declared range; a bad one is named by the
    --set that gave it, else by the scenario file."""
    plant = system.instances.get("plant")
    if plant is not None and "backend" in plant.info.variables:
        # The plant FMU's own default is the portable lagrange kernel (what another tool gets); a scenario
        # asks for "auto" (Pinocchio where installed: the ch6 run takes 5.6 s instead of 70 s), unless it
        # sets plant.backend itself. Which kernel ran is the FMU's backend_used output (summary.json:
        # plant_backend), so a result says what made it.
        plant.parameters["backend"] = float(SCENARIO_BACKEND)
    set_origin = {}
    for text in sc.sets:
        key = text.split("=", 1)[0].strip()
        set_origin[key.removeprefix("parameters.")] = f"--set {text}"
    for role, params in sc.parameters.items():
        if role not in system.instances:
            raise ConfigError(f"{sc.where}: parameters for instance {role!r}, which this scenario does not have")
        inst = system.instances[role]
        for name, value in params.items():
            if role == "plant" and name in CS_INTEGRATION and name not in inst.info.variables \
                    and sc.interface == "me":
                continue  # how the CS plant integrates its step; the ME master integrates its twin itself
            origin = set_origin.get(f"{role}.{name}", sc.where)
            inst.parameters.update(_in_range(inst.info, role, _expand(inst.info, role, name, value, origin), origin))


def _set_initial_state(sc: Scenario, system: System, n_beta: int) -> None:
    """``[initial]`` as the plant's theta0, theta_dot0, beta0, beta_dot0 parameters (``*_deg`` converted)."""
    plant = system.instances["plant"]
    where = f"{sc.where} [initial]"
    for key, value in sc.initial.items():
        base = key.removesuffix("_deg")
        vals = [math.radians(x) for x in value] if key.endswith("_deg") else list(value)
        if base in ("beta", "beta_dot") and not n_beta:
            raise ConfigError(f"{sc.where}: initial.{key}: robot {sc.robot} has no vibratory coordinates")
        values = _expand(plant.info, "plant", base + "0", vals if len(vals) > 1 else vals[0], where)
        plant.parameters.update(_in_range(plant.info, "plant", values, where))


def _step_load(sc: Scenario, system: System) -> tuple[list[Manipulator], list[str]]:
    """The step load on the plant's disturbance inputs: their start values from t = 0 (carried by
    system.ssp), or SetAt manipulators from a later time; returns (manipulators, notes)."""
    if sc.disturbance is None:
        return [], []
    plant = system.instances["plant"]
    d = sc.disturbance
    torque = list(d.torque)
    names = elements(plant.info, "disturbance")
    if len(torque) == 1:
        torque = torque * len(names)
    if len(torque) != len(names):
        raise ConfigError(f"{sc.where}: disturbance.torque has {len(torque)} values; the plant has {len(names)} joints")
    if d.time == 0.0:
        plant.start_values.update({n: float(x) for n, x in zip(names, torque)})
        _in_range(plant.info, "plant", plant.start_values, f"{sc.where} [disturbance]")
        return [], []
    return ([SetAt(d.time, f"plant.{n}", float(x)) for n, x in zip(names, torque)],
            [f"the step load at t = {d.time:g} s is applied by the master (SetAt); system.ssp carries the "
             "disturbance inputs' start values (0) only"])


def standard_connections(system: System) -> list[tuple[str, str]]:
    """(source, destination) of every standard connection the system's FMUs allow (STANDARD_CONNECTIONS)."""
    infos = {role: inst.info for role, inst in system.instances.items()}
    motors = "motors" if "motors" in infos else "no motors"
    out = []
    for src_role, var, dst_role, when in STANDARD_CONNECTIONS:
        if src_role not in infos or dst_role not in infos or when not in (None, motors):
            continue
        for s_name in elements(infos[src_role], var):
            if s_name in infos[dst_role].variables:  # theta[j] -> theta[j]: the names match element by element
                out.append((f"{src_role}.{s_name}", f"{dst_role}.{s_name}"))
    return out


HANDOFF_SIGNALS = ("voltage_speed_derivative", "handed_speed_derivative")
"""The derivative hand-off's wires (a gain matrix per exchange, constant for the CED law): not recorded."""


def _check_handoff(sc: Scenario, system: System) -> None:
    """A controller that hands its derivative gain to the plant (``derivative_to_plant``) must send a fresh
    command at every exchange, undelayed: the plant linearises the torque law about its own step start, so
    a command held over several plant steps would restart the derivative part at each of them."""
    inst = system.instances["controller"]
    if not float(inst.parameters.get("derivative_to_plant", 0.0)):
        return
    delayed = any(c.delay for c in system.connections_from("controller"))
    if inst.step_multiplier != 1 or delayed:
        raise ConfigError(f"{sc.where}: controller.derivative_to_plant = 1 needs the controller stepped at the base "
                          f"step without delay (update mode {sc.update_mode}, update_interval "
                          f"{sc.update_interval:g} s, base_step {sc.base_step:g} s)")


def _connect(sc: Scenario, system: System) -> None:
    """The standard connections less those the scenario removes or replaces, then the scenario's own."""
    conns = standard_connections(system)
    removed = set(sc.disconnect)
    standard_dsts = {d for _, d in conns}
    for d in removed:
        if d not in standard_dsts:
            raise ConfigError(f"{sc.where}: disconnect {d!r}: no standard connection ends there")
    extra = {c.dst for c in sc.connections}
    for src, dst in conns:
        if dst not in removed and dst not in extra:
            system.connect(src, dst)
    for c in sc.connections:
        system.connect(c.src, c.dst, delay=c.delay)
    _regression_switch(sc, system)


REGRESSION_OUTPUTS = ("regression_Xi", "regression_xi", "regression_time")
"""The plant's regression integrals (fmus/runtime.py): plumbing between plant and controller, not recorded."""


def _regression_switch(sc: Scenario, system: System) -> None:
    """Switch the plant's regression integrals off when nothing reads them (a ch6 arm under CTC, or an
    Adaptive controller on its own quadrature), so such runs do not pay for them; a scenario's own value wins."""
    plant = system.instances.get("plant")
    if plant is None or "regression_integrals" not in plant.info.variables:
        return
    if "regression_integrals" in sc.parameters.get("plant", {}):
        return
    readers = {c.dst_instance for c in system.connections
               if c.src_instance == "plant" and c.src_variable.split("[")[0] in REGRESSION_OUTPUTS}
    own = [r for r in readers if float(sc.parameters.get(r, {}).get("regression_quadrature", 0.0)) == 1.0]
    if not readers - set(own):
        plant.parameters["regression_integrals"] = 0.0


def build_system(scenario: Scenario, build_dir: str | os.PathLike | None = None, *, log=None) -> Prepared:
    """The System of one scenario (without variants: pass one of ``scenario.resolved_variants()``): the
    instances, their parameter values and initial state, the step load, the connections and the stepping
    order, validated, then the update mode; with what recording, monitoring and the summary need."""
    sc = scenario
    if sc.variants:
        raise ConfigError(f"scenario {sc.name} has variants ({', '.join(v.name for v in sc.variants)}): "
                          "build one of scenario.resolved_variants()")
    facts = robot_facts(sc.robot)
    system, fmus = _instances(sc, build_dir, log)
    _set_parameters(sc, system)
    _set_initial_state(sc, system, facts.n_beta)
    manipulators, notes = _step_load(sc, system)
    _connect(sc, system)
    system.order = [r for r in GAUSS_SEIDEL_ORDER if r in system.instances]
    warnings = system.validate()  # names every bad parameter/connection before the update mode is applied
    if sc.interface == "me":  # the Model Exchange twins in one ODE: the controller evaluated continuously
        apply_me_update_mode(system, "controller", sc.update_mode, sc.update_interval)
    else:
        apply_update_mode(system, "controller", sc.update_mode, sc.update_interval)
        _check_handoff(sc, system)
    record = [f"{role}.{n}" for role, inst in system.instances.items() for n, v in inst.info.variables.items()
              if v.causality == "output" and v.type == "Real" and n.split("[")[0] not in HANDOFF_SIGNALS
              and not n.startswith("regression_")]
    if "plant.backend_used" in record:  # a fact of the run, not a signal: the last column of results.csv
        record.remove("plant.backend_used")
        record.append("plant.backend_used")
    if sc.disturbance is not None:
        record += [f"plant.{n}" for n in elements(system.instances["plant"].info, "disturbance")]
    return Prepared(scenario=sc, system=system, manipulators=manipulators, record=record, fmus=fmus,
                    n_theta=facts.n_theta, n_beta=facts.n_beta, theta_units=facts.theta_units,
                    beta_units=facts.beta_units, beta_labels=facts.beta_labels, notes=notes, warnings=warnings)
