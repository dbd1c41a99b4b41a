"""Export a :class:`~harness.system.System` as SSP 1.0 and load one back (design §3.5).

An ``.ssp`` is a zip holding ``SystemStructure.ssd`` and the FMUs under ``resources/`` (one file per
distinct FMU content, named after its model identifier). The ssd, valid against the SSP 1.0 XSD
(the copy FMPy ships, ``fmpy/ssp/schema``), holds:

- ``ssd:System`` with one ``ssd:Component`` per instance (``source="resources/<Model>.fmu"``) and its
  ``ssd:Connectors``: every input, output and parameter, each typed (``ssc:Real unit=...``, the units
  declared in ``ssd:Units`` from the FMUs' UnitDefinitions);
- one ``ssd:ParameterBinding`` per component with an inline ``ssv:ParameterSet`` named ``flexarm``: the
  parameter overrides, then the start values (values as Python ``repr``, so they read back bit for bit;
  on loading, a name is a parameter if the FMU variable has causality ``parameter``, else a start value;
  one set, because libcosim applies only the first set of a component);
- ``ssd:Connections``, one per connection;
- ``ssd:DefaultExperiment`` with ``startTime`` and ``stopTime`` (if set).

What SSP 1.0 has no element for is stored in annotations of type **``org.flexarm.master``** (elements
in the namespace ``urn:flexarm:ssp-master:1``, prefix ``flx``):

- in ``ssd:DefaultExperiment``: ``<flx:Master version="1" baseStep=".." algorithm="gauss-seidel|jacobi">``
  with optional children ``<flx:Order><flx:Instance name=".."/>...</flx:Order>`` (explicit Gauss-Seidel
  order) and ``<flx:UpdateMode instance=".." mode="A|B|C" updateInterval=".."/>`` (what ``apply_update_mode``
  configured);
- in each ``ssd:Component``: ``<flx:Component stepMultiplier="m">`` with ``<flx:RequiredInput name=".."/>``
  children;
- in a delayed ``ssd:Connection``: ``<flx:Connection delay="d"/>`` (samples of the source).

For libcosim (and other OSP tools) the same ssd also carries the ``com.opensimulationplatform``
annotations it reads: ``osp:FixedStepAlgorithm baseStepSize`` in the DefaultExperiment and
``osp:StepSizeHint value = m*h`` per component. libcosim has no connection delay, so mode C does not
carry over to it. Loading reads the flexarm annotation, else the OSP one (base step, step hints).
"""
from __future__ import annotations

import atexit
import math
import os
import shutil
import tempfile
import zipfile
from datetime import datetime, timezone
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from harness.engine.errors import ConfigError
from harness.engine.fmu import FmuInfo, fmu_info
from harness.engine.system import ALGORITHMS, System

__all__ = ["export_ssp", "load_ssp", "validate_ssd", "ANNOTATION_TYPE", "NS"]

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "flx": "urn:flexarm:ssp-master:1",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
ANNOTATION_TYPE = "org.flexarm.master"
OSP_ANNOTATION_TYPE = "com.opensimulationplatform"
PARAMETER_SET_NAME = "flexarm"
_FORMAT_VERSION = "2"
"""2: ``flx:UpdateMode updateInterval`` (1 named it ``interval``)."""

for _prefix, _uri in NS.items():
    ET.register_namespace(_prefix, _uri)


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _xs_double(x: float) -> str:
    x = float(x)
    if math.isnan(x):
        return "NaN"
    if math.isinf(x):
        return "INF" if x > 0 else "-INF"
    return repr(x)


def _parse_double(text: str) -> float:
    return float({"INF": "inf", "-INF": "-inf", "NaN": "nan"}.get(text.strip(), text))


# ------------------------------------------------------------------------------------------------
# export
# ------------------------------------------------------------------------------------------------
def _typed(parent: ET.Element, prefix: str, vtype: str, value: Any = None, unit: str | None = None) -> ET.Element:
    """ssc:Real/Integer/Boolean/String (connector type) or ssv:... with a value."""
    tag = "Integer" if vtype == "Enumeration" else vtype
    el = ET.SubElement(parent, _q(prefix, tag))
    if value is not None:
        if vtype == "Real":
            el.set("value", _xs_double(value))
        elif vtype == "Boolean":
            el.set("value", "true" if value else "false")
        else:
            el.set("value", str(int(value)) if vtype in ("Integer", "Enumeration") else str(value))
    if unit:
        el.set("unit", unit)
    return el


def _annotation(parent: ET.Element, prefix: str, atype: str) -> ET.Element:
    annotations = parent.find(_q(prefix, "Annotations"))
    if annotations is None:
        annotations = ET.SubElement(parent, _q(prefix, "Annotations"))
    return ET.SubElement(annotations, _q("ssc", "Annotation"), type=atype)


def build_ssd(system: System, sources: dict[str, str]) -> ET.Element:
    """The SystemStructureDescription element of ``system``; ``sources``: instance -> path in the .ssp."""
    root = ET.Element(_q("ssd", "SystemStructureDescription"), {
        "version": "1.0", "name": system.name, "generationTool": "flexarm",
        "generationDateAndTime": datetime.now(timezone.utc).replace(microsecond=0).isoformat()})
    sysel = ET.SubElement(root, _q("ssd", "System"), name=system.name)
    if system.description:
        sysel.set("description", system.description)
    elements = ET.SubElement(sysel, _q("ssd", "Elements"))
    units_used: dict[str, dict[str, float]] = {}
    for name, inst in system.instances.items():
        info = inst.info
        comp = ET.SubElement(elements, _q("ssd", "Component"), {
            "name": name, "type": "application/x-fmu-sharedlibrary", "source": sources[name]})
        connectors = ET.SubElement(comp, _q("ssd", "Connectors"))
        for v in info.variables.values():
            if v.causality not in ("input", "output", "parameter", "calculatedParameter"):
                continue
            con = ET.SubElement(connectors, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            if v.description:
                con.set("description", v.description)
            unit = v.unit if v.type == "Real" else None
            if unit:
                units_used[unit] = info.units.get(unit, {})
            _typed(con, "ssc", v.type if v.type in ("Real", "Integer", "Boolean", "String", "Enumeration")
                   else "Real", unit=unit)
        values = {**inst.parameters, **inst.start_values}
        if values:
            bindings = ET.SubElement(comp, _q("ssd", "ParameterBindings"))
            binding = ET.SubElement(bindings, _q("ssd", "ParameterBinding"))
            pv = ET.SubElement(binding, _q("ssd", "ParameterValues"))
            pset = ET.SubElement(pv, _q("ssv", "ParameterSet"), version="1.0", name=PARAMETER_SET_NAME)
            params = ET.SubElement(pset, _q("ssv", "Parameters"))
            for var, value in values.items():
                p = ET.SubElement(params, _q("ssv", "Parameter"), name=var)
                _typed(p, "ssv", info.variables[var].type, value)
        flx = ET.SubElement(_annotation(comp, "ssd", ANNOTATION_TYPE), _q("flx", "Component"),
                            stepMultiplier=str(int(inst.step_multiplier)))
        for r in sorted(inst.required_inputs):
            ET.SubElement(flx, _q("flx", "RequiredInput"), name=r)
        osp = _annotation(comp, "ssd", OSP_ANNOTATION_TYPE)
        ET.SubElement(osp, _q("osp", "StepSizeHint"), value=_xs_double(inst.step_multiplier * system.base_step))
    if system.connections:
        conns = ET.SubElement(sysel, _q("ssd", "Connections"))
        for c in system.connections:
            el = ET.SubElement(conns, _q("ssd", "Connection"), {
                "startElement": c.src_instance, "startConnector": c.src_variable,
                "endElement": c.dst_instance, "endConnector": c.dst_variable})
            if c.delay:
                ET.SubElement(_annotation(el, "ssd", ANNOTATION_TYPE), _q("flx", "Connection"), delay=str(int(c.delay)))
    if units_used:
        units = ET.SubElement(root, _q("ssd", "Units"))
        for uname, exps in sorted(units_used.items()):
            u = ET.SubElement(units, _q("ssc", "Unit"), name=uname)
            ET.SubElement(u, _q("ssc", "BaseUnit"), {k: (_xs_double(v) if k in ("factor", "offset") else str(int(v)))
                                                      for k, v in exps.items()})
    de = ET.SubElement(root, _q("ssd", "DefaultExperiment"), startTime=_xs_double(system.start_time))
    if system.stop_time is not None:
        de.set("stopTime", _xs_double(system.stop_time))
    master = ET.SubElement(_annotation(de, "ssd", ANNOTATION_TYPE), _q("flx", "Master"), {
        "version": _FORMAT_VERSION, "baseStep": _xs_double(system.base_step), "algorithm": system.algorithm})
    if system.order is not None:
        order = ET.SubElement(master, _q("flx", "Order"))
        for n in system.order:
            ET.SubElement(order, _q("flx", "Instance"), name=n)
    for inst_name, um in system.update_modes.items():
        ET.SubElement(master, _q("flx", "UpdateMode"), instance=inst_name, mode=str(um["mode"]),
                      updateInterval=_xs_double(um["update_interval"]))
    osp = ET.SubElement(_annotation(de, "ssd", OSP_ANNOTATION_TYPE), _q("osp", "Algorithm"))
    ET.SubElement(osp, _q("osp", "FixedStepAlgorithm"), baseStepSize=_xs_double(system.base_step))
    return root


def export_ssp(system: System, path: str | os.PathLike, *, validate: bool = True) -> Path:
    """Write ``system`` (validated first) as an SSP 1.0 archive; returns its path."""
    system.validate()
    path = Path(path)
    sources: dict[str, str] = {}
    files: dict[str, Path] = {}  # path in the archive -> file
    by_hash: dict[str, str] = {}
    for name, inst in system.instances.items():
        info = inst.info
        if info.sha256 not in by_hash:
            stem, i = info.model_identifier, 1
            arc = f"resources/{stem}.fmu"
            while arc in files:
                i += 1
                arc = f"resources/{stem}_{i}.fmu"
            by_hash[info.sha256] = arc
            files[arc] = info.path
        sources[name] = by_hash[info.sha256]
    root = build_ssd(system, sources)
    ET.indent(root)
    xml = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    if validate:
        errors = validate_ssd(xml)
        if errors:
            raise ConfigError(errors, title="the generated SystemStructure.ssd does not validate")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".part")
    with zipfile.ZipFile(tmp, "w") as z:
        z.writestr("SystemStructure.ssd", xml, compress_type=zipfile.ZIP_DEFLATED)
        for arc, f in files.items():
            z.write(f, arc, compress_type=zipfile.ZIP_STORED)  # an FMU is already compressed
    os.replace(tmp, path)
    return path


def validate_ssd(xml: bytes | str) -> list[str]:
    """Errors of an ssd against the SSP 1.0 schema (and its inline ParameterSets against the ssv schema).
    Empty if valid, or if lxml or the schema files (shipped with FMPy) are not available."""
    try:
        from lxml import etree
        import fmpy.ssp as fssp
    except ImportError:  # pragma: no cover
        return []
    schema_dir = Path(fssp.__file__).parent / "schema"
    ssd_xsd = schema_dir / "SystemStructureDescription.xsd"
    ssv_xsd = schema_dir / "SystemStructureParameterValues.xsd"
    if not ssd_xsd.is_file():  # pragma: no cover
        return []
    data = xml.encode("utf-8") if isinstance(xml, str) else xml
    try:
        doc = etree.fromstring(data)
    except etree.XMLSyntaxError as exc:
        return [f"not well-formed XML: {exc}"]
    errors = []
    schema = etree.XMLSchema(etree.parse(str(ssd_xsd)))
    if not schema.validate(doc):
        errors += [f"ssd line {e.line}: {e.message}" for e in schema.error_log]
    if ssv_xsd.is_file():
        ssv = etree.XMLSchema(etree.parse(str(ssv_xsd)))
        for pset in doc.iter(_q("ssv", "ParameterSet")):
            copy = etree.fromstring(etree.tostring(pset))
            if not ssv.validate(copy):
                errors += [f"ssd line {pset.sourceline} (ParameterSet): {e.message}" for e in ssv.error_log]
    return errors


# ------------------------------------------------------------------------------------------------
# load
# ------------------------------------------------------------------------------------------------
_LOAD_DIRS: list[str] = []


def _cleanup_loaded() -> None:
    for d in _LOAD_DIRS:
        shutil.rmtree(d, ignore_errors=True)


atexit.register(_cleanup_loaded)


def _value_of(el: ET.Element) -> tuple[str, Any]:
    tag = el.tag.split("}", 1)[1]
    text = el.get("value")
    if text is None:
        raise ConfigError(f"parameter value element {tag} has no value")
    if tag == "Real":
        return tag, _parse_double(text)
    if tag in ("Integer", "Enumeration"):
        return tag, int(text)
    if tag == "Boolean":
        return tag, text.strip() in ("true", "1")
    return tag, text


def _parameter_sets(comp: ET.Element, root_dir: Path) -> list[ET.Element]:
    sets = []
    for b in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if b.get("prefix"):
            raise ConfigError(f"component '{comp.get('name')}': ParameterBinding prefixes are not supported")
        source = b.get("source")
        if source:
            f = root_dir / source
            if not f.is_file():
                raise ConfigError(f"component '{comp.get('name')}': parameter file {source} is not in the SSP")
            sets.append(ET.parse(f).getroot())
        for s in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
            sets.append(s)
    return sets


def load_ssp(path: str | os.PathLike, *, extract_to: str | os.PathLike | None = None,
             validate_schema: bool = True) -> System:
    """Load an SSP 1.0 archive (or an extracted folder holding SystemStructure.ssd) as a System.

    The archive is extracted to ``extract_to`` (default: a temporary folder removed at exit); the
    System's FMU paths point there.
    """
    path = Path(path)
    if path.is_dir():
        root_dir = path
    else:
        if extract_to is None:
            root_dir = Path(tempfile.mkdtemp(prefix="flexarm_ssp_"))
            _LOAD_DIRS.append(str(root_dir))
        else:
            root_dir = Path(extract_to)
            root_dir.mkdir(parents=True, exist_ok=True)
        if path.exists() and not zipfile.is_zipfile(path):  # a missing file stays an OSError
            raise ConfigError(f"{path}: not an SSP archive (not a zip file, or truncated)")
        with zipfile.ZipFile(path) as z:
            for n in z.namelist():
                if n.startswith("/") or ".." in Path(n).parts:
                    raise ConfigError(f"{path.name}: unsafe path {n!r} in the archive")
            z.extractall(root_dir)
    ssd_file = root_dir / "SystemStructure.ssd"
    if not ssd_file.is_file():
        raise ConfigError(f"{path}: no SystemStructure.ssd")
    data = ssd_file.read_bytes()
    if validate_schema:
        errors = validate_ssd(data)
        if errors:
            raise ConfigError(errors, title=f"{path.name}: SystemStructure.ssd does not validate")
    root = ET.fromstring(data)
    sysel = root.find("ssd:System", NS)
    if sysel is None:
        raise ConfigError(f"{path.name}: the ssd has no System")

    de = root.find("ssd:DefaultExperiment", NS)
    start = _parse_double(de.get("startTime", "0")) if de is not None else 0.0
    stop = _parse_double(de.get("stopTime")) if de is not None and de.get("stopTime") is not None else None
    master = None
    osp_step = None
    if de is not None:
        for a in de.findall("ssd:Annotations/ssc:Annotation", NS):
            if a.get("type") == ANNOTATION_TYPE:
                master = a.find("flx:Master", NS)
            elif a.get("type") == OSP_ANNOTATION_TYPE:
                fs = a.find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
                if fs is not None and fs.get("baseStepSize"):
                    osp_step = _parse_double(fs.get("baseStepSize"))
    base_step = algorithm = None
    order = None
    update_modes: dict[str, dict[str, Any]] = {}
    if master is not None:
        if master.get("version") != _FORMAT_VERSION:
            raise ConfigError(f"{path.name}: {ANNOTATION_TYPE} annotation version {master.get('version')!r} "
                              f"is not {_FORMAT_VERSION}")
        base_step = _parse_double(master.get("baseStep"))
        algorithm = master.get("algorithm", "gauss-seidel")
        o = master.find("flx:Order", NS)
        if o is not None:
            order = [i.get("name") for i in o.findall("flx:Instance", NS)]
        for um in master.findall("flx:UpdateMode", NS):
            update_modes[um.get("instance")] = {"mode": um.get("mode"), "update_interval": _parse_double(um.get("updateInterval"))}
    elif osp_step is not None:
        base_step = osp_step
    if algorithm is not None and algorithm not in ALGORITHMS:
        raise ConfigError(f"{path.name}: algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")

    problems: list[str] = []
    if sysel.find("ssd:Elements/ssd:System", NS) is not None:
        problems.append("nested systems are not supported")
    components = sysel.findall("ssd:Elements/ssd:Component", NS)
    hints: dict[str, float] = {}
    entries = []
    for comp in components:
        name = comp.get("name")
        ctype = comp.get("type", "application/x-fmu-sharedlibrary")
        if ctype != "application/x-fmu-sharedlibrary":
            problems.append(f"component '{name}': type {ctype} is not an FMU")
            continue
        fmu = root_dir / comp.get("source")
        if not fmu.is_file():
            problems.append(f"component '{name}': {comp.get('source')} is not in the SSP")
            continue
        multiplier = None
        required: list[str] = []
        for a in comp.findall("ssd:Annotations/ssc:Annotation", NS):
            if a.get("type") == ANNOTATION_TYPE:
                fc = a.find("flx:Component", NS)
                if fc is not None:
                    multiplier = int(fc.get("stepMultiplier", "1"))
                    required = [r.get("name") for r in fc.findall("flx:RequiredInput", NS)]
            elif a.get("type") == OSP_ANNOTATION_TYPE:
                hint = a.find("osp:StepSizeHint", NS)
                if hint is not None and hint.get("value"):
                    hints[name] = _parse_double(hint.get("value"))
        entries.append((name, fmu, multiplier, required, comp))
    if problems:
        raise ConfigError(problems, title=f"{path.name}: unsupported SSP")

    if base_step is None:
        defaults = [fmu_info(f).default_step for _, f, *_ in entries]
        defaults = [d for d in defaults if d]
        if not defaults:
            raise ConfigError(f"{path.name}: no base step (no {ANNOTATION_TYPE} or OSP annotation, and no FMU "
                              "default step size)")
        base_step = min(defaults)
    system = System(sysel.get("name") or root.get("name") or path.stem, base_step=base_step,
                    start_time=start, stop_time=stop, algorithm=algorithm or "gauss-seidel", order=order,
                    description=sysel.get("description", ""))
    for name, fmu, multiplier, required, comp in entries:
        info: FmuInfo = fmu_info(fmu)
        if multiplier is None:
            multiplier = max(1, round(hints[name] / base_step)) if name in hints else 1
        params: dict[str, Any] = {}
        starts: dict[str, Any] = {}
        for pset in _parameter_sets(comp, root_dir):
            for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
                pname = p.get("name")
                value_el = next((c for c in p if c.tag.split("}", 1)[1] in
                                 ("Real", "Integer", "Boolean", "String", "Enumeration")), None)
                if value_el is None:
                    problems.append(f"component '{name}': parameter '{pname}' has no supported value")
                    continue
                _, value = _value_of(value_el)
                v = info.variables.get(pname)
                (params if v is not None and v.causality == "parameter" else starts)[pname] = value
        system.add(name, fmu, parameters=params, start_values=starts, step_multiplier=multiplier,
                   required_inputs=required)
    for c in sysel.findall("ssd:Connections/ssd:Connection", NS):
        se, sc, ee, ec = (c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector"))
        if se is None or ee is None:
            problems.append(f"connection {se}.{sc} -> {ee}.{ec}: connections to system connectors are not supported")
            continue
        if c.find("ssc:LinearTransformation", NS) is not None or len(
                [x for x in c if not x.tag.endswith("Annotations") and not x.tag.endswith("ConnectionGeometry")]):
            problems.append(f"connection {se}.{sc} -> {ee}.{ec}: transformations are not supported")
            continue
        delay = 0
        for a in c.findall("ssd:Annotations/ssc:Annotation", NS):
            if a.get("type") == ANNOTATION_TYPE:
                fc = a.find("flx:Connection", NS)
                if fc is not None:
                    delay = int(fc.get("delay", "0"))
        system.connect(f"{se}.{sc}", f"{ee}.{ec}", delay=delay)
    if problems:
        raise ConfigError(problems, title=f"{path.name}: unsupported SSP")
    system.update_modes = update_modes
    return system
