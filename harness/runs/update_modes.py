"""An update mode applied to a controller instance of an engine :class:`~harness.engine.system.System`
(design §3.5; the vocabulary: harness/engine/update_modes.py).

With Gauss-Seidel and the controller stepped before the FMUs it feeds, B applies the command computed from
samples at t_k from t_k on; under Jacobi every mode gains one base step.
"""
from __future__ import annotations

from harness.engine.errors import ConfigError
from harness.engine.system import System, steps_of
from harness.engine.update_modes import UpdateMode

__all__ = ["apply_update_mode", "apply_me_update_mode", "MODEL_UPDATE_PARAMETER"]

MODEL_UPDATE_PARAMETER = "model_update_interval"
"""The controller FMU parameter of mode A: the report's parameter hold, kept by the controller itself."""


def apply_update_mode(system: System, controller: str, mode: str | UpdateMode, update_interval: float, *,
                      parameter: str = MODEL_UPDATE_PARAMETER, controller_first: bool = True) -> System:
    """Configure ``controller`` for update mode A, B or C with ``update_interval`` (seconds), in place.

    A: stepped at the plant step (the smallest multiplier among the instances it feeds; 1 if none), its
       parameter ``model_update_interval`` = update_interval (the FMU must declare it: the controller holds
       its model quantities itself), no delay;
    B: multiplier = update_interval / base step (output held between its steps), no delay;
    C: as B, plus delay 1 (one controller sample) on every connection leaving the controller.
    In B and C the parameter is set to the interval too if the FMU declares it (it then refreshes at each
    of its own steps). ``controller_first``: under Gauss-Seidel, move the controller just before the first
    instance it feeds, if the order has it later (so B applies the command from samples at t_k from t_k).
    Call it after the connections are made. ``system.update_modes`` records the choice (SSP annotation).
    """
    mode = UpdateMode.of(mode)
    inst = system._instance(controller)
    n = steps_of(update_interval, system.base_step, f"update interval of '{controller}'")
    if n < 1:
        raise ConfigError(f"update interval {update_interval!r} s of '{controller}' is shorter than the base step")
    declared = parameter in inst.info.variables and inst.info.variables[parameter].causality == "parameter"
    if mode is UpdateMode.A and not declared:
        raise ConfigError(f"update mode A needs parameter '{controller}.{parameter}', which "
                          f"{inst.info.model_name} does not declare")
    if declared:
        inst.parameters[parameter] = float(update_interval)
    fed = {c.dst_instance for c in system.connections_from(controller)} - {controller}
    plant_rate = min((system.instances[d].step_multiplier for d in fed if d in system.instances), default=1)
    inst.step_multiplier = plant_rate if mode is UpdateMode.A else n
    for c in system.connections_from(controller):
        system.set_delay(c, 1 if mode is UpdateMode.C else 0)
    system.update_modes[controller] = {"mode": mode.value, "update_interval": float(update_interval)}
    if controller_first and system.algorithm == "gauss-seidel":
        _step_before_first_fed(system, controller)
    return system


def _step_before_first_fed(system: System, controller: str) -> None:
    """Move ``controller`` just before the first instance it feeds in the Gauss-Seidel order."""
    order = system.gauss_seidel_order()
    targets = {c.dst_instance for c in system.connections_from(controller)} - {controller}
    pos = order.index(controller)
    first = min((order.index(t) for t in targets), default=pos)
    if first < pos:
        order.pop(pos)
        order.insert(first, controller)
        system.order = order


def apply_me_update_mode(system: System, controller: str, mode: str | UpdateMode, update_interval: float, *,
                         parameter: str = MODEL_UPDATE_PARAMETER) -> System:
    """The update mode on the Model Exchange path (``system.interface == "me"``), where the controller is
    evaluated continuously: A sets the controller's own parameter hold ``model_update_interval`` =
    update_interval (its ``on_sample`` events then fall every interval); B at the base step is the continuous
    law itself (nothing to set); a sampled mode (B slower than the base step, C) is refused (the scenario
    check says so first). ``system.update_modes`` records A only (the other runs hold nothing)."""
    mode = UpdateMode.of(mode)
    inst = system._instance(controller)
    if mode is UpdateMode.A:
        if not (parameter in inst.info.variables and inst.info.variables[parameter].causality == "parameter"):
            raise ConfigError(f"update mode A needs parameter '{controller}.{parameter}', which "
                              f"{inst.info.model_name} does not declare")
        inst.parameters[parameter] = float(update_interval)
        system.update_modes[controller] = {"mode": mode.value, "update_interval": float(update_interval)}
    elif mode is UpdateMode.C or abs(update_interval - system.base_step) > 1e-9 * system.base_step:
        raise ConfigError(f"update mode {mode.value} at {update_interval!r} s samples '{controller}'; the Model "
                          "Exchange path evaluates it continuously (use interface \"cs\")")
    return system
