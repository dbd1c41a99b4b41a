"""Export a :class:`~harness.engine.system.System` as SSP 1.0 and load one back (design §3.5).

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
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any
from xml.etree import ElementTree as ET

from harness.engine.errors import ConfigError
from harness.engine.files import atomic_file
from harness.engine.fmu import FmuInfo, fmu_info
from harness.engine.system import ALGORITHMS, System
from harness.engine.update_modes import UPDATE_MODES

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
_READ_VERSIONS = ("1", "2")
"""Annotation versions load_ssp reads."""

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


_PREFIX = {uri: prefix for prefix, uri in NS.items()}


def _label(el: ET.Element, attr: str) -> str:
    """``flx:Component stepMultiplier``: how an error names an attribute."""
    uri, _, local = el.tag[1:].partition("}") if el.tag.startswith("{") else ("", "", el.tag)
    return f"{_PREFIX.get(uri, '')}:{local} {attr}".lstrip(":")


def _number(el: ET.Element, attr: str, where: str, *, integer: bool = False, positive: bool = False,
            minimum: float | None = None, default: str | None = None, finite: bool = True) -> float:
    """An attribute read as a number when the file is read, with one line naming the file, the element
    and the attribute when it is not one (or not in range)."""
    text = el.get(attr, default)
    label = _label(el, attr)
    if text is None:
        raise ConfigError(f"{where}: {label} is missing")
    try:
        value = int(text.strip()) if integer else _parse_double(text)
    except ValueError:
        raise ConfigError(f"{where}: {label} = {text!r} is not {'an integer' if integer else 'a number'}") from None
    if finite and not math.isfinite(value):
        raise ConfigError(f"{where}: {label} = {text!r} is not finite")
    if positive and not value > 0:
        raise ConfigError(f"{where}: {label} = {text!r} must be > 0")
    if minimum is not None and value < minimum:
        raise ConfigError(f"{where}: {label} = {text!r} must be >= {minimum:g}")
    return value


def _inside(root_dir: Path, source: str | None, where: str, what: str) -> Path:
    """The file a ``source`` attribute names, refused unless it is a relative path inside the archive
    (an absolute path, a URI, ``..`` or a symbolic link leading out would load, and so run, a foreign
    FMU's shared library)."""
    if not source:
        raise ConfigError(f"{where}: {what} has no source")
    text = source.strip()
    parts = Path(text.replace("\\", "/")).parts
    if (text.startswith(("/", "\\")) or ":" in text.split("/", 1)[0] or ".." in parts
            or os.path.isabs(text)):
        raise ConfigError(f"{where}: {what} source {source!r} is not a relative path inside the SSP")
    f = root_dir / text
    try:
        f.resolve().relative_to(root_dir.resolve())
    except ValueError:
        raise ConfigError(f"{where}: {what} source {source!r} leads outside the SSP") from None
    return f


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
    """Write ``system`` (validated first) as an SSP 1.0 archive; returns its path. A system of interface
    "me" (FMI 3.0 Model Exchange FMUs coupled into one ODE) is refused: SSP 1.0 references FMI 2.0 FMUs, and
    the tools that run an SSP here (libcosim, Ecos) cannot run FMI 3.0 Model Exchange (docs/interop.md)."""
    if getattr(system, "interface", "cs") == "me":
        raise ConfigError(f"system '{system.name}' runs on the Model Exchange path (interface \"me\"), which SSP "
                          "1.0 and the tools that run it (libcosim, Ecos: co-simulation only) cannot express; "
                          "export its co-simulation form instead (--set interface=cs)", title="cannot export")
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
    with atomic_file(path) as out:  # complete or absent; no part file left after a failure
        with zipfile.ZipFile(out, "w") as z:
            z.writestr("SystemStructure.ssd", xml, compress_type=zipfile.ZIP_DEFLATED)
            for arc, f in files.items():
                z.write(f, arc, compress_type=zipfile.ZIP_STORED)  # an FMU is already compressed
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


def _value_of(el: ET.Element, where: str) -> tuple[str, Any]:
    tag = el.tag.split("}", 1)[1]
    if el.get("value") is None:
        raise ConfigError(f"{where}: ssv:{tag} has no value")
    if tag == "Real":
        return tag, _number(el, "value", where, finite=False)  # the FMU decides on a non-finite value
    if tag in ("Integer", "Enumeration"):
        return tag, int(_number(el, "value", where, integer=True))
    if tag == "Boolean":
        text = el.get("value").strip()
        if text not in ("true", "false", "1", "0"):
            raise ConfigError(f"{where}: ssv:Boolean value = {text!r} is not true, false, 1 or 0")
        return tag, text in ("true", "1")
    return tag, el.get("value")


def _parameter_sets(comp: ET.Element, root_dir: Path, where: str) -> list[ET.Element]:
    sets = []
    for b in comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        if b.get("prefix"):
            raise ConfigError(f"{where}: component '{comp.get('name')}': ParameterBinding prefixes are not supported")
        source = b.get("source")
        if source:
            f = _inside(root_dir, source, where, f"component '{comp.get('name')}': the parameter file")
            if not f.is_file():
                raise ConfigError(f"{where}: component '{comp.get('name')}': parameter file {source} is not in the SSP")
            try:
                sets.append(ET.parse(f).getroot())
            except ET.ParseError as exc:
                raise ConfigError(f"{where}: parameter file {source}: not well-formed XML ({exc})") from None
        for s in b.findall("ssd:ParameterValues/ssv:ParameterSet", NS):
            sets.append(s)
    return sets


def _extract(path: Path, extract_to: str | os.PathLike | None) -> Path:
    """The folder holding SystemStructure.ssd: ``path`` itself, or the archive extracted (safely) there."""
    if path.is_dir():
        return path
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
    return root_dir


def _read_ssd(root_dir: Path, path: Path, validate_schema: bool) -> tuple[ET.Element, ET.Element]:
    """(SystemStructureDescription, its System), checked against the schema when asked."""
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
    return root, sysel


def _annotations(el: ET.Element, prefix: str = "ssd") -> dict[str, ET.Element]:
    """An element's annotations by type (ours, the OSP one)."""
    return {a.get("type"): a for a in el.findall(f"{prefix}:Annotations/ssc:Annotation", NS)}


@dataclass
class _Experiment:
    """What the DefaultExperiment and its annotations say about the master."""

    start: float = 0.0
    stop: float | None = None
    base_step: float | None = None
    algorithm: str | None = None
    order: list[str] | None = None
    update_modes: dict[str, dict[str, Any]] = field(default_factory=dict)


def _update_mode(um: ET.Element, version: str, where: str) -> dict[str, Any]:
    attr = "interval" if version == "1" else "updateInterval"  # format 1 named it interval
    mode = um.get("mode")
    if mode not in UPDATE_MODES:
        raise ConfigError(f"{where}: flx:UpdateMode mode = {mode!r} is not one of {', '.join(UPDATE_MODES)}")
    return {"mode": mode, "update_interval": _number(um, attr, where, positive=True)}


def _experiment(root: ET.Element, path: Path) -> _Experiment:
    """The master settings: our annotation (format 1 or 2), else the OSP one (base step only)."""
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        return _Experiment()
    where = path.name
    e = _Experiment(start=_number(de, "startTime", where, default="0"),
                    stop=_number(de, "stopTime", where) if de.get("stopTime") is not None else None)
    if e.stop is not None and not e.stop > e.start:
        raise ConfigError(f"{where}: ssd:DefaultExperiment stopTime = {e.stop!r} is not after startTime = {e.start!r}")
    notes = _annotations(de)
    master = notes[ANNOTATION_TYPE].find("flx:Master", NS) if ANNOTATION_TYPE in notes else None
    if master is not None:
        version = master.get("version")
        if version not in _READ_VERSIONS:
            raise ConfigError(f"{path.name}: {ANNOTATION_TYPE} annotation version {version!r} is not one of "
                              f"{', '.join(_READ_VERSIONS)}")
        e.base_step = _number(master, "baseStep", where, positive=True)
        e.algorithm = master.get("algorithm", "gauss-seidel")
        o = master.find("flx:Order", NS)
        if o is not None:
            e.order = [i.get("name") for i in o.findall("flx:Instance", NS)]
        e.update_modes = {um.get("instance"): _update_mode(um, version, where)
                          for um in master.findall("flx:UpdateMode", NS)}
    elif OSP_ANNOTATION_TYPE in notes:
        fs = notes[OSP_ANNOTATION_TYPE].find("osp:Algorithm/osp:FixedStepAlgorithm", NS)
        if fs is not None and fs.get("baseStepSize"):
            e.base_step = _number(fs, "baseStepSize", where, positive=True)
    if e.algorithm is not None and e.algorithm not in ALGORITHMS:
        raise ConfigError(f"{path.name}: algorithm {e.algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    return e


@dataclass
class _Component:
    name: str
    fmu: Path
    multiplier: int | None
    required: list[str]
    element: ET.Element
    hint: float | None  # osp:StepSizeHint (s)


def _component(comp: ET.Element, root_dir: Path, problems: list[str], where: str) -> _Component | None:
    name = comp.get("name")
    ctype = comp.get("type", "application/x-fmu-sharedlibrary")
    if ctype != "application/x-fmu-sharedlibrary":
        problems.append(f"component '{name}': type {ctype} is not an FMU")
        return None
    fmu = _inside(root_dir, comp.get("source"), where, f"component '{name}'")
    if not fmu.is_file():
        problems.append(f"component '{name}': {comp.get('source')} is not in the SSP")
        return None
    c = _Component(name, fmu, None, [], comp, None)
    notes = _annotations(comp)
    fc = notes[ANNOTATION_TYPE].find("flx:Component", NS) if ANNOTATION_TYPE in notes else None
    if fc is not None:
        c.multiplier = int(_number(fc, "stepMultiplier", f"{where}: component '{name}'", integer=True,
                                   minimum=1, default="1"))
        c.required = [r.get("name") for r in fc.findall("flx:RequiredInput", NS)]
    hint = notes[OSP_ANNOTATION_TYPE].find("osp:StepSizeHint", NS) if OSP_ANNOTATION_TYPE in notes else None
    if hint is not None and hint.get("value"):
        c.hint = _number(hint, "value", f"{where}: component '{name}'", positive=True)
    return c


def _components(sysel: ET.Element, root_dir: Path, path: Path) -> list[_Component]:
    """The FMU components; ConfigError for what flexarm does not support (nested systems, non-FMUs)."""
    problems: list[str] = []
    if sysel.find("ssd:Elements/ssd:System", NS) is not None:
        problems.append("nested systems are not supported")
    comps = [_component(c, root_dir, problems, path.name) for c in sysel.findall("ssd:Elements/ssd:Component", NS)]
    if problems:
        raise ConfigError(problems, title=f"{path.name}: unsupported SSP")
    return [c for c in comps if c is not None]


def _base_step(e: _Experiment, comps: list[_Component], path: Path) -> float:
    """The annotated base step, else the smallest default step size of the FMUs."""
    if e.base_step is not None:
        return e.base_step
    defaults = [d for d in (fmu_info(c.fmu).default_step for c in comps) if d]
    if not defaults:
        raise ConfigError(f"{path.name}: no base step (no {ANNOTATION_TYPE} or OSP annotation, and no FMU "
                          "default step size)")
    return min(defaults)


def _values(c: _Component, info: FmuInfo, root_dir: Path, problems: list[str], where: str) -> tuple[dict, dict]:
    """(parameters, start values) of a component from its parameter sets (by the FMU variable's causality)."""
    params: dict[str, Any] = {}
    starts: dict[str, Any] = {}
    for pset in _parameter_sets(c.element, root_dir, where):
        for p in pset.findall("ssv:Parameters/ssv:Parameter", NS):
            pname = p.get("name")
            value_el = next((x for x in p if x.tag.split("}", 1)[1] in
                             ("Real", "Integer", "Boolean", "String", "Enumeration")), None)
            if value_el is None:
                problems.append(f"component '{c.name}': parameter '{pname}' has no supported value")
                continue
            _, value = _value_of(value_el, f"{where}: component '{c.name}': parameter '{pname}'")
            v = info.variables.get(pname)
            (params if v is not None and v.causality == "parameter" else starts)[pname] = value
    return params, starts


def _add_connection(system: System, c: ET.Element, problems: list[str], where: str) -> None:
    se, sc, ee, ec = (c.get(k) for k in ("startElement", "startConnector", "endElement", "endConnector"))
    if se is None or ee is None:
        problems.append(f"connection {se}.{sc} -> {ee}.{ec}: connections to system connectors are not supported")
        return
    if c.find("ssc:LinearTransformation", NS) is not None or len(
            [x for x in c if not x.tag.endswith("Annotations") and not x.tag.endswith("ConnectionGeometry")]):
        problems.append(f"connection {se}.{sc} -> {ee}.{ec}: transformations are not supported")
        return
    notes = _annotations(c)
    fc = notes[ANNOTATION_TYPE].find("flx:Connection", NS) if ANNOTATION_TYPE in notes else None
    delay = 0 if fc is None else int(_number(fc, "delay", f"{where}: connection {se}.{sc} -> {ee}.{ec}",
                                             integer=True, minimum=0, default="0"))
    system.connect(f"{se}.{sc}", f"{ee}.{ec}", delay=delay)


def load_ssp(path: str | os.PathLike, *, extract_to: str | os.PathLike | None = None,
             validate_schema: bool = True) -> System:
    """Load an SSP 1.0 archive (or an extracted folder holding SystemStructure.ssd) as a System.

    The archive is extracted to ``extract_to`` (default: a temporary folder removed at exit); the
    System's FMU paths point there. The steps: extract, read (and validate) the ssd, the master settings,
    the components, their parameter values, the connections.
    """
    path = Path(path)
    root_dir = _extract(path, extract_to)
    root, sysel = _read_ssd(root_dir, path, validate_schema)
    e = _experiment(root, path)
    comps = _components(sysel, root_dir, path)
    base_step = _base_step(e, comps, path)
    system = System(sysel.get("name") or root.get("name") or path.stem, base_step=base_step,
                    start_time=e.start, stop_time=e.stop, algorithm=e.algorithm or "gauss-seidel", order=e.order,
                    description=sysel.get("description", ""))
    problems: list[str] = []
    for c in comps:
        multiplier = c.multiplier if c.multiplier is not None else (
            max(1, round(c.hint / base_step)) if c.hint is not None else 1)
        params, starts = _values(c, fmu_info(c.fmu), root_dir, problems, path.name)
        system.add(c.name, c.fmu, parameters=params, start_values=starts, step_multiplier=multiplier,
                   required_inputs=c.required)
    for c in sysel.findall("ssd:Connections/ssd:Connection", NS):
        _add_connection(system, c, problems, path.name)
    if problems:
        raise ConfigError(problems, title=f"{path.name}: unsupported SSP")
    system.update_modes = e.update_modes
    return system
