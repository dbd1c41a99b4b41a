"""The model description of a flexarm FMU (docs/pythonfmu-quirks.md Q6): pythonfmu writes no units, no output
dependencies and no InitialUnknowns; :meth:`ModelDescription.to_xml` adds UnitDefinitions (the units used,
with SI base exponents and display units), ``unit``/``min``/``max`` on each Real, and rebuilds ModelStructure
from the declarations."""
from __future__ import annotations

from typing import Mapping
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave

from .variables import DISPLAY_UNITS, UNITS, Group

__all__ = ["ModelDescription"]


class ModelDescription:
    """``to_xml`` of FlexarmSlave (a mixin over pythonfmu's Fmi2Slave.to_xml)."""

    def to_xml(self, model_options: dict | None = None) -> Element:
        unknown = set(self._start_overrides) - self._used_overrides
        if unknown:
            raise ValueError(f"start_values name no variable of {type(self).__name__}: {sorted(unknown)}")
        problem = self._parameter_problem()
        if problem:
            raise ValueError(f"{type(self).__name__}: start values are invalid: {problem}")
        root = Fmi2Slave.to_xml(self, model_options or {})

        cosim = root.find("CoSimulation")
        capability = "true" if self.can_save_state else "false"
        cosim.set("canGetAndSetFMUstate", capability)
        cosim.set("canSerializeFMUstate", capability)

        elements: list[tuple[str, Group]] = []
        unit_of: dict[str, str] = {}
        element_of: dict[str, int | None] = {}  # element name -> its index in the group's array (None: scalar)
        for g in self._groups.values():
            elements.extend((e, g) for e in g.element_names())
            unit_of.update(zip(g.element_names(), g.units()))
            element_of.update(zip(g.element_names(), [None] if g.size is None else range(g.size)))
        by_name = dict(elements)
        index = {}
        variables = root.find("ModelVariables")
        for position, sv in enumerate(variables, start=1):
            name = sv.get("name")
            index[name] = position
            g = by_name[name]
            real = sv.find("Real")
            real.set("unit", unit_of[name])
            if g.minimum is not None:
                real.set("min", f"{g.minimum:.16g}")
            if g.maximum is not None:
                real.set("max", f"{g.maximum:.16g}")
            if g.initial == "calculated" and "start" in real.attrib:
                del real.attrib["start"]
            elif "start" in real.attrib:  # Q18: pythonfmu writes %.16g, which changes about a quarter of all
                value = getattr(self, g.name)  # doubles: then the shortest repr, which reads back the same
                k = element_of[name]
                real.set("start", exact_text(float(value if k is None else value[k])))

        used_units = sorted(set(unit_of.values()))
        if used_units:
            unit_defs = Element("UnitDefinitions")
            for unit in used_units:
                u = SubElement(unit_defs, "Unit", name=unit)
                SubElement(u, "BaseUnit", {k: str(v) for k, v in UNITS[unit].items()})
                for display, factor in DISPLAY_UNITS.get(unit, {}).items():
                    SubElement(u, "DisplayUnit", name=display, factor=f"{factor:.16g}")
            root.insert(list(root).index(cosim) + 1, unit_defs)

        old = root.find("ModelStructure")
        structure = Element("ModelStructure")
        root.insert(list(root).index(old), structure)
        root.remove(old)
        outputs = [(e, g) for e, g in elements if g.causality == "output"]
        if outputs:
            node = SubElement(structure, "Outputs")
            for elem, g in outputs:
                deps, kinds = self._dependencies(g, g.element_names().index(elem), index)
                attrib = {"index": str(index[elem]), "dependencies": " ".join(deps)}
                if kinds:
                    attrib["dependenciesKind"] = " ".join(kinds)
                SubElement(node, "Unknown", attrib)
        initial_unknowns = [e for e, g in outputs if g.initial in ("calculated", "approx")]
        if initial_unknowns:
            node = SubElement(structure, "InitialUnknowns")
            for elem in initial_unknowns:  # no dependencies attribute: depends on all knowns
                SubElement(node, "Unknown", index=str(index[elem]))
        return root

    def _dependencies(self, g: Group, k: int, index: Mapping[str, int]) -> tuple[list[str], list[str]]:
        """ModelStructure indices and kinds of the inputs that element k of output g depends on."""
        deps: list[tuple[int, str]] = []
        for dep, kind in (g.depends_on or {}).items():
            base = dep.split("[")[0]
            source = self._groups.get(base)
            if source is None or source.causality != "input":
                raise ValueError(f"output '{g.name}' depends on '{dep}', which is not an input")
            names = source.element_names() if dep == base else [dep]
            if g.elementwise and dep == base and source.size is not None:
                if source.size != (g.size or 1):
                    raise ValueError(f"output '{g.name}': elementwise dependence on '{dep}' "
                                     "needs equal sizes")
                names = [names[k]]
            for n in names:
                if n not in index:
                    raise ValueError(f"output '{g.name}' depends on unknown element '{n}'")
                deps.append((index[n], kind))
        deps.sort()
        return [str(i) for i, _ in deps], [k for _, k in deps]


def exact_text(x: float) -> str:
    """``x`` as pythonfmu writes it (``%.16g``) when that reads back to the same double, else its shortest
    ``repr`` (Q18)."""
    text = f"{x:.16g}"
    return text if float(text) == x else repr(x)
