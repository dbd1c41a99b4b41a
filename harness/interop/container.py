"""A whole flexarm system as one FMU: a container FMU built with fmu-manipulation-toolbox (PyPI
``fmu-manipulation-toolbox``), which any FMI 2.0 co-simulation importer runs as a single FMU::

    build_container(system, "TwoLinkRigidCTC_system.fmu")
    # fmpy simulate TwoLinkRigidCTC_system.fmu --stop-time 1 --output-interval 0.01

What the container holds: each instance's FMU (copied in as ``<ModelIdentifier>.fmu``, or
``<ModelIdentifier>_<instance>.fmu`` when one FMU serves several instances), the system's connections as
internal links, its parameters and start values as start values, every unconnected input as a container
input ``instance.variable`` (the plant's ``disturbance[j]``, with the system's start value) and the recorded
outputs (default: every Real output of every instance) as container outputs named ``instance.variable``,
the column names of results.csv. The links themselves are also visible as locals named after the
embedded FMU (``TwoLinkRigidPlant.theta[1]``).

How it steps (the toolbox's container runtime, ``container.txt``): one internal step, the system's base
step, for every embedded FMU; an importer's doStep of H runs H / h internal steps. Parallel mode (every FMU
steps from the values of the last internal step) is the fmpy master's Jacobi ordering; sequential mode (one
after the other, in the order of the configuration) its Gauss-Seidel ordering, used with the system's
Gauss-Seidel order. Time is counted in internal steps (t = t0 + n h). Multi-rate and latency are translated
as for the third-party masters (harness/interop/thirdparty.py :func:`~harness.interop.thirdparty.plan`): a controller stepped
every m base steps runs at the base step with its own ``sample_interval`` = m h, mode C as its
``output_delay`` = 1; any other multi-rate FMU or connection delay raises UnsupportedByMaster.

Initialization (the runtime exits the embedded FMUs one by one in a topological order of the links, each
with the values its sources have by then; a loop is cut before its FMU that comes first in the
configuration): in parallel mode the FMUs are configured in the order of :func:`container_order`, which
opens the plant/controller loop at the plant, so the controller's first command sees the plant's initial
state, as in the fmpy master. In sequential mode the configuration order is the stepping order (controller
first); the controller's initial command then sees no plant values, which does not matter there: the
controller steps, and replaces it, before anything reads it.

The embedded pythonfmu FMUs need Python 3 with numpy and scipy on the importing machine, and libpython
preloaded in a non-Python host (docs/interop.md).
"""
from __future__ import annotations

import logging
import os
import re
import shutil
import tempfile
from pathlib import Path
from typing import Iterable, Sequence

from harness.engine.errors import ConfigError
from harness.engine.system import System, split_name

from .thirdparty import UnsupportedByMaster, available, plan

__all__ = ["build_container", "container_order", "container_names"]


def container_names(system: System) -> dict[str, str]:
    """Instance -> file name of its FMU inside the container."""
    by_id: dict[str, list[str]] = {}
    for name, inst in system.instances.items():
        by_id.setdefault(inst.info.model_identifier, []).append(name)
    out = {}
    for name, inst in system.instances.items():
        mid = inst.info.model_identifier
        out[name] = f"{mid}.fmu" if len(by_id[mid]) == 1 else f"{mid}_{name}.fmu"
    return out


def container_order(system: System) -> list[str]:
    """Configuration order for the container's parallel mode: topological over the connections (sources
    first); a loop is opened at a state-output instance, one with no direct feedthrough whose connected
    inputs all come from inside the loop (a plant driven by its actuators, not a controller that also reads a
    reference), else at an instance with no direct feedthrough, else at the earliest added."""
    names = list(system.instances)
    preds: dict[str, set[str]] = {n: set() for n in names}
    for c in system.connections:
        if c.src_instance != c.dst_instance:
            preds[c.dst_instance].add(c.src_instance)

    def feedthrough(n: str) -> bool:
        info = system.instances[n].info
        connected = {c.src_variable for c in system.connections_from(n)}
        return any(info.feedthrough.get(v) for v in connected)

    order: list[str] = []
    remaining = list(names)
    while remaining:
        placed = set(order)
        ready = [n for n in remaining if preds[n] <= placed]
        if ready:
            pick = ready[0]
        else:  # every remaining instance waits for another remaining one: open the loop
            rest = set(remaining)
            state_like = [n for n in remaining if not feedthrough(n) and preds[n] <= rest]
            no_ft = [n for n in remaining if not feedthrough(n)]
            pick = (state_like or no_ft or remaining)[0]
        order.append(pick)
        remaining.remove(pick)
    return order


def _identifier(path: Path) -> str:
    ident = re.sub(r"\W", "_", path.stem)
    return ident if ident and not ident[0].isdigit() else f"fmu_{ident}"


def build_container(system: System, out_fmu: str | os.PathLike, *, record: Iterable[str] | None = None,
                    multirate: str = "fmu-hold", algorithm: str | None = None, order: Sequence[str] | None = None,
                    stop_time: float | None = None, keep_build_dir: bool = False) -> Path:
    """Build ``out_fmu``, a container FMU of the whole ``system``; returns its path.

    ``record``: the outputs exposed (qualified names, default every Real output of every instance);
    ``algorithm``: override the system's ordering (jacobi -> parallel, gauss-seidel -> sequential);
    ``order``: the configuration order (default :func:`container_order`, or the Gauss-Seidel order);
    ``stop_time``: the container's default experiment (default the system's). ConfigError for an invalid
    system; UnsupportedByMaster for what the container cannot express."""
    why = available("container")
    if why is not None:
        raise RuntimeError(f"fmu-manipulation-toolbox is not available: {why}")
    from fmu_manipulation_toolbox.container import FMUContainer

    p = plan(system, "container", multirate="fmu-hold" if multirate == "auto" else multirate, algorithm=algorithm)
    if p.decimated:  # pragma: no cover - plan refuses decimation for the container
        raise UnsupportedByMaster("container", "multi-rate by decimation")
    s = p.system
    sequential = s.algorithm == "gauss-seidel"
    if order is None:
        order = s.gauss_seidel_order() if sequential else container_order(s)
    order = list(order)
    if sorted(order) != sorted(s.instances):
        raise ConfigError(f"container order {order} must list every instance once: {', '.join(s.instances)}")
    files = container_names(s)
    out = Path(out_fmu).resolve()
    out.parent.mkdir(parents=True, exist_ok=True)
    record = _outputs(s, record)

    build = Path(tempfile.mkdtemp(prefix="flexarm_container_"))
    log = logging.getLogger("fmu_manipulation_toolbox")
    level = log.level
    try:
        for name in order:
            shutil.copy(s.instances[name].fmu, build / files[name])
        log.setLevel(logging.ERROR)  # it warns about every unconnected output
        c = FMUContainer(_identifier(out), build, fmi_version=2)
        c.start_time = s.start_time
        stop = stop_time if stop_time is not None else s.stop_time
        if stop is not None:
            c.stop_time = stop
        _configure(c, s, order, files, record)
        c.add_implicit_rule(auto_input=False, auto_output=False, auto_link=False)
        built = c.make_fmu(out.name, step_size=s.base_step, sequential=sequential)
        produced = build / out.name
        if not produced.is_file():  # pragma: no cover - the toolbox writes into its FMU directory
            raise RuntimeError(f"fmu-manipulation-toolbox did not write {out.name} ({built!r})")
        shutil.move(str(produced), out)
    finally:
        log.setLevel(level)
        if not keep_build_dir:
            shutil.rmtree(build, ignore_errors=True)
    return out


def _outputs(s: System, record: Iterable[str] | None) -> list[str]:
    """The container's outputs: ``record`` (default every Real output of every instance), each checked."""
    if record is None:
        record = [f"{n}.{v}" for n, inst in s.instances.items()
                  for v, vi in inst.info.variables.items() if vi.causality == "output" and vi.type == "Real"]
    record = list(record)
    problems = []
    for q in record:
        inst, var = split_name(q)
        v = s.instances[inst].info.variables.get(var) if inst in s.instances else None
        if v is None or v.causality != "output" or v.type != "Real":
            problems.append(f"recorded variable {q!r} is not a Real output of an instance")
    if problems:
        raise ConfigError(problems, title="invalid container outputs")
    return record


def _start_text(vtype: str, value) -> str:
    """A start value as the container's configuration writes it."""
    return repr(float(value)) if vtype == "Real" else (("true" if value else "false") if vtype == "Boolean"
                                                       else str(value))


def _configure(c, s: System, order: Sequence[str], files: dict[str, str], record: list[str]) -> None:
    """The embedded FMUs in ``order``, the links, the start values, the unconnected inputs as container
    inputs and ``record`` as container outputs."""
    for name in order:
        c.get_fmu(files[name])
    fed = set()
    for conn in s.connections:
        c.add_link(files[conn.src_instance], conn.src_variable, files[conn.dst_instance], conn.dst_variable)
        fed.add((conn.dst_instance, conn.dst_variable))
    for name in order:
        inst = s.instances[name]
        for var, value in {**inst.parameters, **inst.start_values}.items():
            c.add_start_value(files[name], var, _start_text(inst.info.variables[var].type, value))
        for var, v in inst.info.variables.items():
            if v.causality == "input" and (name, var) not in fed:
                c.add_input(f"{name}.{var}", files[name], var)
    for q in record:
        inst, var = split_name(q)
        c.add_output(files[inst], var, q)
