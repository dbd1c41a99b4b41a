"""The System of one scenario (design §3.5): the catalog FMUs as instances ``plant``, ``trajectory``,
``controller``, ``motors``, the scenario's parameter values and initial state, the standard connections, the
step load and the update mode; :class:`Prepared` keeps what recording, monitoring and the summary need.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from fmus.catalog import robot_facts
from harness.engine.errors import ConfigError, did_you_mean
from harness.engine.fmu import FmuInfo, range_problem
from harness.engine.manipulators import Manipulator, SetAt
from harness.engine.system import System

from .fmu_cache import ensure_fmus
from .scenarios import Scenario
from .update_modes import apply_update_mode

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


def build_system(scenario: Scenario, build_dir: str | os.PathLike | None = None, *, log=None) -> Prepared:
    """The System of one scenario (without variants: pass one of ``scenario.resolved_variants()``)."""
    if scenario.variants:
        raise ConfigError(f"scenario {scenario.name} has variants ({', '.join(v.name for v in scenario.variants)}): "
                          "build one of scenario.resolved_variants()")
    sc = scenario
    kinds = {"plant": "Plant", "controller": sc.controller}
    if sc.trajectory:
        kinds["trajectory"] = "Trajectory"
    if sc.motors:
        kinds["motors"] = "Motors"
    paths = ensure_fmus(sc.robot, kinds.values(), build_dir, log=log)
    info = robot_facts(sc.robot)
    system = System(sc.name if sc.variant is None else f"{sc.name}-{sc.variant}", base_step=sc.base_step,
                    stop_time=sc.duration, algorithm=sc.algorithm,
                    description=f"{sc.description} [{sc.source}]" if sc.source else sc.description)
    fmus: dict[str, Path] = {}
    for role in ("plant", "trajectory", "controller", "motors"):  # add order = initialization tie-break
        if role in kinds:
            system.add(role, paths[kinds[role]])
            fmus[role] = paths[kinds[role]]
    infos = {role: system.instances[role].info for role in system.instances}

    # parameters (preset options were merged into plant/motors parameters by the scenario)
    where = sc.where
    set_origin = {}
    for text in sc.sets:  # name a bad parameter by the --set that gave it
        key = text.split("=", 1)[0].strip()
        set_origin[key.removeprefix("parameters.")] = f"--set {text}"
    for role, params in sc.parameters.items():
        if role not in system.instances:
            raise ConfigError(f"{where}: parameters for instance {role!r}, which this scenario does not have")
        inst = system.instances[role]
        for name, value in params.items():
            origin = set_origin.get(f"{role}.{name}", where)
            inst.parameters.update(_in_range(infos[role], role, _expand(infos[role], role, name, value, origin),
                                             origin))
    plant = system.instances["plant"]
    for key, value in sc.initial.items():
        base = key.removesuffix("_deg")
        vals = [math.radians(x) for x in value] if key.endswith("_deg") else list(value)
        if base in ("beta", "beta_dot") and not info.n_beta:
            raise ConfigError(f"{where}: initial.{key}: robot {sc.robot} has no vibratory coordinates")
        values = _expand(infos["plant"], "plant", base + "0", vals if len(vals) > 1 else vals[0], f"{where} [initial]")
        plant.parameters.update(_in_range(infos["plant"], "plant", values, f"{where} [initial]"))
    manipulators: list[Manipulator] = []
    notes: list[str] = []
    if sc.disturbance is not None:
        d = sc.disturbance
        torque = list(d.torque)
        names = elements(infos["plant"], "disturbance")
        if len(torque) == 1:
            torque = torque * len(names)
        if len(torque) != len(names):
            raise ConfigError(f"{where}: disturbance.torque has {len(torque)} values; the plant has {len(names)} joints")
        if d.time == 0.0:
            for n, x in zip(names, torque):
                plant.start_values[n] = float(x)
            _in_range(infos["plant"], "plant", plant.start_values, f"{where} [disturbance]")
        else:
            for n, x in zip(names, torque):
                manipulators.append(SetAt(d.time, f"plant.{n}", float(x)))
            notes.append(f"the step load at t = {d.time:g} s is applied by the master (SetAt); system.ssp "
                         "carries the disturbance inputs' start values (0) only")

    # standard connections
    conns: list[tuple[str, str, int]] = []

    def link(src_role, src, dst_role, dst=None):
        dst = src if dst is None else dst
        if src_role not in infos or dst_role not in infos:
            return
        for s_name in elements(infos[src_role], src):
            d_name = dst + s_name[len(src):]
            if d_name in infos[dst_role].variables:
                conns.append((f"{src_role}.{s_name}", f"{dst_role}.{d_name}", 0))

    for v in ("theta", "theta_dot", "beta", "beta_dot"):
        link("plant", v, "controller")
    for v in ("theta_ref", "theta_ref_dot", "theta_ref_ddot"):
        link("trajectory", v, "controller")
    if "motors" in infos:
        link("controller", "voltage", "motors")
        link("plant", "theta", "motors")
        link("plant", "theta_dot", "motors")
        for v in ("torque", "torque_speed_derivative", "torque_angle_derivative"):
            link("motors", v, "plant")
    else:
        link("controller", "torque", "plant")
    removed = set(sc.disconnect)
    standard_dsts = {d for _, d, _ in conns}
    for d in removed:
        if d not in standard_dsts:
            raise ConfigError(f"{where}: disconnect {d!r}: no standard connection ends there")
    extra = {c.dst: c for c in sc.connections}
    for src, dst, delay in conns:
        if dst in removed or dst in extra:
            continue
        system.connect(src, dst, delay=delay)
    for c in sc.connections:
        system.connect(c.src, c.dst, delay=c.delay)
    system.order = [r for r in ("controller", "motors", "plant", "trajectory") if r in system.instances]

    warnings = system.validate()  # names every bad parameter/connection before the update mode is applied
    apply_update_mode(system, "controller", sc.update_mode, sc.update_interval)

    record = [f"{role}.{n}" for role, inf in infos.items() for n, v in inf.variables.items()
              if v.causality == "output" and v.type == "Real"]
    if sc.disturbance is not None:
        record += [f"plant.{n}" for n in elements(infos["plant"], "disturbance")]
    return Prepared(scenario=sc, system=system, manipulators=manipulators, record=record, fmus=fmus,
                    n_theta=info.n_theta, n_beta=info.n_beta, theta_units=tuple(info.theta_units),
                    beta_units=tuple(info.beta_units), beta_labels=tuple(info.beta_labels), notes=notes,
                    warnings=warnings)


