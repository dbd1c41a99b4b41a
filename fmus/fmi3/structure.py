"""The modelDescription.xml of an FMI 3.0 Model Exchange model, from its declarations: pythonfmu3 writes no
units, an ``Output`` without ``dependencies`` (FMI: depends on everything, so every output looks like direct
feedthrough of every input and a master would see algebraic loops everywhere), and no states among the
initial unknowns (docs/pythonfmu3-quirks.md M9); its start values do not round-trip (M7) and its interface
flags come from a stale variable (M8). :func:`rewrite` fixes all of that on the element pythonfmu3 built.

ModelStructure, per FMI 3.0 §2.4.8: an ``Output`` per output (a state published as an output depends on its
own state only; a computed output on the inputs and states it declares), a ``ContinuousStateDerivative``
per derivative (depending on every state and input: the physics couples them all), an ``InitialUnknown``
per calculated output and derivative and per calculated state. Dependencies are value references, the kind
"dependent" (FMI's default reading; nothing here is known to be linear).
"""
from __future__ import annotations

from typing import TYPE_CHECKING, Sequence
from xml.etree.ElementTree import Element, SubElement

from ..fmi.units import DISPLAY_UNITS, UNITS
from .declarations import ALL_INPUTS, ALL_STATES, Group
from .repairs import exact_start, interface_options

if TYPE_CHECKING:
    from .model import MeModel

__all__ = ["rewrite"]


def rewrite(model: "MeModel", root: Element) -> Element:
    """The model description pythonfmu3 built for ``model``, with units, exact starts, bounds, nominals, the
    capability flags and a complete ModelStructure."""
    interface_options(root, model.can_save_state)
    _variables(model, root)
    _units(model, root)
    _structure(model, root)
    return root


def _variables(model: "MeModel", root: Element) -> None:
    by_vr = {vr: (g, k) for g in model._groups.values() for k, vr in enumerate(g.vrs)}
    for sv in root.find("ModelVariables"):
        vr = int(sv.get("valueReference"))
        sv.set("unit", model._units_of[vr])
        if vr == 0:
            continue
        g, k = by_vr[vr]
        if g.initial == "calculated" and "start" in sv.attrib:
            del sv.attrib["start"]
        elif "start" in sv.attrib:  # M7
            sv.set("start", exact_start(model._buf[vr]))
        if g.minimum is not None:
            sv.set("min", exact_start(g.minimum))
        if g.maximum is not None:
            sv.set("max", exact_start(g.maximum))
        if g.nominal is not None:
            sv.set("nominal", exact_start(g.nominal[k]))


def _units(model: "MeModel", root: Element) -> None:
    unit_defs = Element("UnitDefinitions")
    for unit in sorted(set(model._units_of)):
        u = SubElement(unit_defs, "Unit", name=unit)
        SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
        for display, factor in DISPLAY_UNITS.get(unit, {}).items():
            SubElement(u, "DisplayUnit", name=display, factor=repr(factor))
    old = root.find("UnitDefinitions")
    if old is not None:
        root.remove(old)
    root.insert(list(root).index(root.find("ModelExchange")) + 1, unit_defs)


def _structure(model: "MeModel", root: Element) -> None:
    old = root.find("ModelStructure")
    structure = Element("ModelStructure")
    root.insert(list(root).index(old), structure)
    root.remove(old)
    groups = model._groups.values()
    for g in groups:
        if g.kind == "output" or (g.kind == "state" and g.is_output):
            for k, vr in enumerate(g.vrs):
                deps = [vr] if g.kind == "state" else dependencies(model, g, k)
                SubElement(structure, "Output", _dependency_attributes(vr, deps))
    inputs = [vr for g in groups if g.kind == "input" for vr in g.vrs]
    states = [vr for s in model._state_groups for vr in model._groups[s].vrs]
    for s in model._state_groups:
        for vr in model._groups[f"der_{s}"].vrs:
            SubElement(structure, "ContinuousStateDerivative", _dependency_attributes(vr, states + inputs))
    for g in groups:
        if g.kind in ("output", "derivative") or (g.kind == "state" and g.initial == "calculated"):
            for vr in g.vrs:  # no dependencies attribute: may depend on every known value
                SubElement(structure, "InitialUnknown", valueReference=str(vr))


def _dependency_attributes(vr: int, deps: Sequence[int]) -> dict:
    deps = sorted(set(deps))
    attrib = {"valueReference": str(vr), "dependencies": " ".join(map(str, deps))}
    if deps:
        attrib["dependenciesKind"] = " ".join("dependent" for _ in deps)
    return attrib


def dependencies(model: "MeModel", g: Group, k: int) -> list[int]:
    """The VRs element k of output g depends on (the inputs and state groups it declares)."""
    out: list[int] = []
    for dep in g.depends_on:
        if dep == ALL_STATES:
            out.extend(vr for s in model._state_groups for vr in model._groups[s].vrs)
            continue
        if dep == ALL_INPUTS:
            out.extend(vr for x in model._groups.values() if x.kind == "input" for vr in x.vrs)
            continue
        base = dep.split("[")[0]
        src = model._groups.get(base)
        if src is None or src.kind not in ("input", "state"):
            raise ValueError(f"output '{g.name}' depends on '{dep}', which is no input or continuous state")
        if dep != base:
            names = src.element_names()
            if dep not in names:
                raise ValueError(f"output '{g.name}' depends on unknown element '{dep}'")
            out.append(src.first + names.index(dep))
        elif g.elementwise and src.size is not None and src.kind == "input":
            if src.size != g.n:
                raise ValueError(f"output '{g.name}': elementwise dependence on '{dep}' needs equal sizes")
            out.append(src.first + k)
        else:
            out.extend(src.vrs)
    return out
