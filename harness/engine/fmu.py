"""What the master needs from an FMU file: its model description (:func:`fmu_info`, read once per file
content) and its extraction (:func:`extract_fmu`, once per content per process, removed at exit)."""
from __future__ import annotations

import atexit
import hashlib
import math
import numbers
import os
import shutil
import tempfile
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .errors import ConfigError

__all__ = ["VariableInfo", "FmuInfo", "fmu_info", "range_problem", "extract_fmu"]


@dataclass(frozen=True)
class VariableInfo:
    name: str
    value_reference: int
    type: str  # Real, Integer, Boolean, String, Enumeration
    causality: str
    variability: str
    initial: str | None
    start: str | None
    unit: str | None
    description: str | None
    minimum: float | None = None  # the declared min/max (on the variable, else on its declared type)
    maximum: float | None = None


def range_problem(variable: VariableInfo, value: Any) -> str | None:
    """Why ``value`` is outside ``variable``'s declared min/max (None: inside, or nothing declared, or not
    a number). An FMU may refuse such a value, or worse, compute with it (FMI 2.0 §2.2.7)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    if variable.minimum is not None and value < variable.minimum:
        return f"is below its minimum {variable.minimum:g}"
    if variable.maximum is not None and value > variable.maximum:
        return f"is above its maximum {variable.maximum:g}"
    return None


def _bound(v, attr: str) -> float | None:
    """A variable's min or max as a float, from the variable or else its declared type (None if absent)."""
    raw = getattr(v, attr, None)
    if raw is None and v.declaredType is not None:
        raw = getattr(v.declaredType, attr, None)
    try:
        x = float(raw) if raw is not None else None
    except (TypeError, ValueError):
        return None
    return x if x is not None and math.isfinite(x) else None


@dataclass
class FmuInfo:
    """What the master needs from one FMU's modelDescription.xml."""

    path: Path
    sha256: str
    model_name: str
    model_identifier: str
    guid: str
    fmi_version: str
    variables: dict[str, VariableInfo]
    feedthrough: dict[str, tuple[str, ...]]  # output -> inputs it depends on directly
    units: dict[str, dict[str, float]]  # unit name -> base-unit exponents, factor, offset
    can_get_set_state: bool
    default_step: float | None
    interface: str = "cs"  # "cs": FMI 2.0 co-simulation; "me": FMI 3.0 Model Exchange (harness/engine/me.py)
    n_states: int = 0  # continuous states (Model Exchange)
    n_event_indicators: int = 0

    def names(self, causality: str) -> list[str]:
        return [n for n, v in self.variables.items() if v.causality == causality]

    def unit_of(self, name: str) -> str | None:
        return self.variables[name].unit


_INFO_CACHE: dict[tuple[str, int, int], FmuInfo] = {}


def _sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def fmu_info(path: str | os.PathLike) -> FmuInfo:
    """Read (and cache, by path, size and mtime) the parts of an FMU's model description we use."""
    from fmpy import read_model_description

    p = Path(path).resolve()
    st = p.stat()
    key = (str(p), st.st_size, st.st_mtime_ns)
    cached = _INFO_CACHE.get(key)
    if cached is not None:
        return cached
    md = read_model_description(str(p), validate=False)
    fmi3_me = str(md.fmiVersion).startswith("3.") and md.modelExchange is not None and md.coSimulation is None
    if md.coSimulation is None and not fmi3_me:
        raise ConfigError(f"{p.name} is neither a co-simulation FMU nor an FMI 3.0 Model Exchange FMU")
    variables: dict[str, VariableInfo] = {}
    for v in md.modelVariables:
        unit = v.unit
        if unit is None and v.declaredType is not None:
            unit = getattr(v.declaredType, "unit", None)
        variables[v.name] = VariableInfo(  # FMI 3.0 Float64 is FMI 2.0 Real: one name for the master
            name=v.name, value_reference=int(v.valueReference), type="Real" if v.type == "Float64" else v.type,
            causality=v.causality,
            variability=v.variability, initial=v.initial, start=v.start, unit=unit,
            description=v.description, minimum=_bound(v, "min"), maximum=_bound(v, "max"))
    inputs = tuple(n for n, v in variables.items() if v.causality == "input")
    feedthrough: dict[str, tuple[str, ...]] = {n: inputs for n, v in variables.items() if v.causality == "output"}
    for u in md.outputs:  # an output missing from ModelStructure keeps "depends on every input"
        if u.variable is None:
            continue
        if u.dependencies is None:
            feedthrough[u.variable.name] = inputs
        else:
            feedthrough[u.variable.name] = tuple(d.name for d in u.dependencies if d.causality == "input")
    units: dict[str, dict[str, float]] = {}
    for u in md.unitDefinitions:
        b = u.baseUnit
        exps = {} if b is None else {k: getattr(b, k) for k in ("kg", "m", "s", "A", "K", "mol", "cd", "rad")
                                    if getattr(b, k, 0)}
        if b is not None:
            if getattr(b, "factor", 1.0) not in (None, 1.0):
                exps["factor"] = float(b.factor)
            if getattr(b, "offset", 0.0) not in (None, 0.0):
                exps["offset"] = float(b.offset)
        units[u.name] = exps
    de = md.defaultExperiment
    step = None
    if de is not None and de.stepSize is not None:
        try:
            step = float(de.stepSize)
        except (TypeError, ValueError):
            step = None
    interface = md.modelExchange if fmi3_me else md.coSimulation
    can_state = getattr(interface, "canGetAndSetFMUState", None) if fmi3_me else interface.canGetAndSetFMUstate
    info = FmuInfo(
        path=p, sha256=_sha256_file(p), model_name=md.modelName,
        model_identifier=interface.modelIdentifier, guid=md.guid, fmi_version=md.fmiVersion,
        variables=variables, feedthrough=feedthrough, units=units,
        can_get_set_state=bool(can_state), default_step=step, interface="me" if fmi3_me else "cs",
        n_states=int(md.numberOfContinuousStates or 0) if fmi3_me else 0,
        n_event_indicators=int(md.numberOfEventIndicators or 0) if fmi3_me else 0)
    _INFO_CACHE[key] = info
    return info




# ------------------------------------------------------------------------------------------------
# extraction, once per FMU content per process
# ------------------------------------------------------------------------------------------------
_EXTRACTED: dict[str, Path] = {}
_EXTRACT_LOCK = threading.Lock()
_EXTRACT_ROOT: Path | None = None


def _cleanup_extracted() -> None:
    if _EXTRACT_ROOT is not None:
        shutil.rmtree(_EXTRACT_ROOT, ignore_errors=True)


def extract_fmu(info: FmuInfo) -> Path:
    """The folder an FMU is extracted to (one per content hash, kept until the process exits)."""
    global _EXTRACT_ROOT
    from fmpy import extract

    with _EXTRACT_LOCK:
        folder = _EXTRACTED.get(info.sha256)
        if folder is not None and folder.is_dir():
            return folder
        if _EXTRACT_ROOT is None:
            _EXTRACT_ROOT = Path(tempfile.mkdtemp(prefix="flexarm_fmus_"))
            atexit.register(_cleanup_extracted)
        folder = _EXTRACT_ROOT / f"{info.model_identifier}_{info.sha256[:16]}"
        if not folder.is_dir():
            tmp = Path(tempfile.mkdtemp(dir=_EXTRACT_ROOT))
            extract(str(info.path), str(tmp))
            os.replace(tmp, folder)
        _EXTRACTED[info.sha256] = folder
        return folder


