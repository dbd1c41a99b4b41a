"""Run a scenario (``flexarm run``): FMUs, system, SSP, master, recording, summary and plots.

``run_scenario(scenario, out_dir)``:

1. the catalog FMUs the scenario needs are built into a cache folder (default ``fmus/build``) when they
   are missing or stale (slave script or bundled plant/, controllers/, fmus/ sources changed since the
   build: the build manifest's sha256 sums are compared with the sources);
2. the :class:`~harness.system.System` is made (:func:`build_system`): instances ``plant``, ``trajectory``,
   ``controller``, ``motors`` (added in that order, so initialization opens the plant/controller loop at the
   plant and the controller's first command sees the plant's initial state), the standard connections
   generated from the FMUs' variable names (plant -> controller and motors, trajectory -> controller,
   controller -> motors -> plant with the linear torque law of design §3.4, or controller -> plant without
   motors), then the scenario's extra or replacing connections; Gauss-Seidel order controller, motors,
   plant, trajectory (the command computed from the samples at t_k is applied from t_k, and the controller
   reads the reference at t_k); the update mode applied with ``harness.master.apply_update_mode``;
3. ``system.ssp`` is exported (SSP 1.0, harness/ssp.py), the run is made by the FMPy master with a
   :class:`~harness.master.Recorder` (every output of every FMU, plus the plant's disturbance inputs when
   a disturbance is set), a :class:`DivergenceMonitor` and, on a terminal, a :class:`ProgressBar`;
4. ``results.csv``, ``summary.json`` and the plots are written (harness/results.py, harness/plots.py).

A scenario with variants runs each in its own subfolder, one after the other, then writes a combined
``summary.json`` (every key, as a mapping variant -> value) and ``comparison.png``.

The step-load disturbance drives the plant's ``disturbance[j]`` inputs, which no connection feeds: from
t = 0 as their start values (part of the system, so ``system.ssp`` carries it), from a later time through a
:class:`~harness.master.SetAt` manipulator (then system.ssp holds the start values 0 only; the summary says so).

Status: ``ok``; ``diverged`` when the monitor finds a non-finite value or a bound exceeded, or an FMU
rejects a step because its state became non-finite or its integration failed (the time is in the message);
``error`` for any other FMU failure; ``interrupted`` when the run was stopped by Ctrl-C (SIGINT, which
:func:`run_one` turns into a stop at the next communication step, see ``harness.master.stop_on_sigint``) or
a KeyboardInterrupt in the master's loop. The files are written in every case, with every row recorded.
``run_scenario`` then raises :class:`RunInterrupted` (a KeyboardInterrupt: a sweep or reproduction over
runs stops as on any Ctrl-C; ``flexarm run`` prints one line and exits 130).

Bad input is refused before any step: parameter and start values outside the ``min``/``max`` their FMU
declares are a ConfigError of :func:`build_system` naming the value and where it came from (scenario file
or ``--set``); an FMU that still refuses its configuration (fmi2Instantiate to fmi2ExitInitializationMode,
before the first doStep: e.g. a value it checks itself) makes :func:`run_one` raise a ConfigError carrying
the FMU's message, and leaves no output behind (not even the system.ssp written before the run).
"""
from __future__ import annotations

import contextlib
import json
import math
import os
import sys
import time as _time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import numpy as np

from .master import (Interrupted, Manipulator, Observer, RunResult, SetAt, SimulationError, StopRequest, simulate,
                     stop_on_sigint)
from .pool import InstancePool, reuse_enabled, shared_pool
from .scenarios import Scenario, ScenarioError, load_scenario
from .system import ConfigError, FmuInfo, System, range_problem

__all__ = [
    "run_scenario", "run_one", "build_system", "ensure_fmus", "Prepared", "DivergenceMonitor", "ProgressBar",
    "Diverged", "RunInterrupted", "MASTERS", "DEFAULT_BUILD_DIR", "classify",
]

DEFAULT_BUILD_DIR = Path(__file__).resolve().parent.parent / "fmus" / "build"
MASTERS = ("fmpy", "libcosim", "ecos")
"""Masters ``run`` can use now; libcosim and ecos adapters come with a later issue."""

_ROLE_KIND = {"plant": "Plant", "motors": "Motors", "trajectory": "Trajectory"}


class Diverged(Exception):
    """Raised by :class:`DivergenceMonitor` to stop a run (the master wraps it in a SimulationError)."""


class RunInterrupted(KeyboardInterrupt):
    """``run_scenario`` was interrupted; the files of what ran are written. ``summary`` (status
    "interrupted") is the one written to ``out_dir``/summary.json, ``time`` where the run stopped."""

    def __init__(self, summary: Mapping[str, Any], out_dir: str | os.PathLike, time: float | None,
                 variant: str | None = None):
        self.summary, self.out_dir, self.time, self.variant = dict(summary), Path(out_dir), time, variant
        when = "" if time is None else f" at t = {time:.6g} s"
        which = "" if variant is None else f" (variant {variant})"
        super().__init__(f"interrupted{when}{which}; results in {self.out_dir}")

    def __reduce__(self):  # sweep workers send it back to the parent process
        return type(self), (self.summary, str(self.out_dir), self.time, self.variant)


# ------------------------------------------------------------------------------------------------ FMUs
def _live_sources() -> dict[str, dict[str, str]]:
    from fmus.base import package_manifest
    from fmus.build_all import bundled_packages
    from fmus.builder import FMUS_DIR, RUNTIME_FILES
    from fmus.catalog import RUNTIME_FMUS_FILES

    out = {p.name: package_manifest(p) for p in bundled_packages()}
    import hashlib

    out["fmus"] = {f: hashlib.sha256((FMUS_DIR / f).read_bytes()).hexdigest()
                   for f in list(RUNTIME_FILES) + [f for f in RUNTIME_FMUS_FILES if f not in RUNTIME_FILES]}
    return out


def _stale(path: Path, entry, live: Mapping[str, Mapping[str, str]]) -> str | None:
    """Why the FMU at ``path`` does not match the current sources (None: up to date)."""
    import hashlib

    from fmus.builder import read_manifest

    try:
        manifest = read_manifest(path)
    except Exception as exc:  # unreadable or not ours: rebuild
        return f"cannot read its manifest ({exc})"
    if manifest.get("module_sha256") != hashlib.sha256(entry.script.read_bytes()).hexdigest():
        return f"slave script {entry.script.name} changed"
    if manifest.get("settings") != json.loads(json.dumps(entry.settings)):
        return "build settings changed"
    packages = manifest.get("packages", {})
    for name, files in live.items():
        if packages.get(name) != dict(files):
            return f"package {name}/ changed"
    return None


def ensure_fmus(robot: str, kinds: Iterable[str], build_dir: str | os.PathLike | None = None, *,
                log=None) -> dict[str, Path]:
    """Paths of the catalog FMUs ``kinds`` of ``robot`` in ``build_dir``, building those missing or stale.

    Each file is checked once per process. Building needs the FMU's module name not yet loaded in this
    process (pythonfmu issue #228): a stale FMU whose module another FMU file loaded here cannot be rebuilt
    here; that is reported as a ScenarioError."""
    from fmus.build_all import build_entry
    from fmus.builder import BuildError
    from fmus.catalog import entry

    build_dir = Path(build_dir) if build_dir is not None else DEFAULT_BUILD_DIR
    live = None
    out: dict[str, Path] = {}
    for kind in dict.fromkeys(kinds):
        e = entry(robot, kind)
        path = build_dir / e.file_name
        key = str(path.resolve())
        if key in _CHECKED and path.is_file():  # checked (or built) earlier in this process: keep using it
            out[kind] = path
            continue
        why = "missing"
        if path.is_file():
            live = live if live is not None else _live_sources()
            why = _stale(path, e, live)
        if why is not None:
            if e.module_name in sys.modules:
                raise ScenarioError(f"FMU {path} is {why}, but its module {e.module_name} is already loaded in "
                                    "this process: rebuild it in a fresh one (flexarm build)")
            if log is not None:
                log(f"building {e.file_name} ({why}) into {build_dir}")
            try:
                build_dir.mkdir(parents=True, exist_ok=True)
                path = build_entry(e, build_dir)
            except (BuildError, OSError, ValueError) as exc:
                raise ScenarioError(f"cannot build {e.file_name} into {build_dir}: {str(exc).splitlines()[0]}") from None
        _CHECKED.add(key)
        out[kind] = path
    return out


_CHECKED: set[str] = set()
"""FMU files found up to date (or built) in this process: not checked again (a process keeps the FMU modules
it loaded, so sources edited meanwhile could not take effect in it anyway)."""


# ------------------------------------------------------------------------------------------------ system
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
        names = _elements(self.info(instance), base)
        return np.array([self.value(instance, n) for n in names])


def _elements(info: FmuInfo, base: str) -> list[str]:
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
    from .system import _suggest

    names = _elements(info, name)
    if not names:
        pool = sorted({n.split("[")[0] for n, v in info.variables.items() if v.causality in causalities})
        raise ConfigError(f"{where}: {instance}.{name}: {info.model_name} has no {causalities[0]} {name!r}"
                          f"{_suggest(name, pool, ', did you mean ')}")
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
    from fmus.runtime import robot_info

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
    info = robot_info(sc.robot)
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
        names = _elements(infos["plant"], "disturbance")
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
        for s_name in _elements(infos[src_role], src):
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

    from .master import apply_update_mode

    warnings = system.validate()  # names every bad parameter/connection before the update mode is applied
    apply_update_mode(system, "controller", sc.update_mode, sc.update_interval)

    record = [f"{role}.{n}" for role, inf in infos.items() for n, v in inf.variables.items()
              if v.causality == "output" and v.type == "Real"]
    if sc.disturbance is not None:
        record += [f"plant.{n}" for n in _elements(infos["plant"], "disturbance")]
    return Prepared(scenario=sc, system=system, manipulators=manipulators, record=record, fmus=fmus,
                    n_theta=info.n_theta, n_beta=info.n_beta, theta_units=tuple(info.theta_units),
                    beta_units=tuple(info.beta_units), beta_labels=tuple(info.beta_labels), notes=notes,
                    warnings=warnings)


# ------------------------------------------------------------------------------------------------ observers
class DivergenceMonitor(Observer):
    """Stops a run (raises :class:`Diverged`) when a plant or controller output is not finite, or a bound
    of the scenario is exceeded: tracking error |theta - theta_ref| (deg), deflection |beta| (m or rad),
    voltage |u'| (V). Checked at t_0 and every ``check_interval`` (default: the recording interval)."""

    def __init__(self, prepared: Prepared):
        self.p = prepared
        b = prepared.scenario.bounds
        self.bounds = b
        interval = b.check_interval or prepared.scenario.record_interval
        self.every = max(1, int(round(interval / prepared.system.base_step)))
        self._pending: Diverged | None = None

    def setup(self, execution):
        sims = execution.simulators
        self._finite: list[tuple[str, Any, int]] = []
        for role in ("plant", "controller", "motors"):
            if role in sims:
                sim = sims[role]
                for n, v in sim.info.variables.items():
                    if v.causality == "output" and v.type == "Real":
                        self._finite.append((f"{role}.{n}", sim, sim.expose(n)))
        p = self.p
        plant = sims["plant"]
        self._track = []
        if self.bounds.tracking_error_deg is not None and "trajectory" in sims:
            traj = sims["trajectory"]
            for j in range(p.n_theta):
                if p.theta_units[j] == "rad":
                    self._track.append((j + 1, plant, plant.expose(f"theta[{j + 1}]"), traj,
                                        traj.expose(f"theta_ref[{j + 1}]")))
        self._beta = []
        if self.bounds.deflection is not None:
            self._beta = [(i + 1, plant, plant.expose(f"beta[{i + 1}]")) for i in range(p.n_beta)]
        self._volt = []
        if self.bounds.voltage_V is not None and "controller" in sims:
            c = sims["controller"]
            self._volt = [(j + 1, c, c.expose(f"voltage[{j + 1}]")) for j in range(p.n_theta)
                          if f"voltage[{j + 1}]" in c.info.variables]

    def _check(self, t: float) -> None:
        for name, sim, i in self._finite:
            x = sim.values[i]
            if not math.isfinite(x):
                raise Diverged(f"diverged at t = {t:.6g} s: {name} = {x}")
        lim = self.bounds.tracking_error_deg
        for j, ps, pi, ts, ti in self._track:
            err = abs(math.degrees(ps.values[pi] - ts.values[ti]))
            if err > lim:
                raise Diverged(f"diverged at t = {t:.6g} s: tracking error of joint {j} is {err:.4g} deg "
                               f"(bound {lim:g} deg)")
        lim = self.bounds.deflection
        for i, ps, pi in self._beta:
            x = abs(ps.values[pi])
            if x > lim:
                raise Diverged(f"diverged at t = {t:.6g} s: |beta[{i}]| = {x:.4g} {self.p.beta_units[i - 1]} "
                               f"(bound {lim:g})")
        lim = self.bounds.voltage_V
        for j, cs, ci in self._volt:
            x = abs(cs.values[ci])
            if x > lim:
                raise Diverged(f"diverged at t = {t:.6g} s: |voltage[{j}]| = {x:.4g} V (bound {lim:g} V)")

    def simulation_initialized(self, execution, step, time):
        # raising here would escape the master's error handling: report it at the first step instead
        self._pending = None
        try:
            self._check(time)
        except Diverged as exc:
            self._pending = exc

    def step_complete(self, execution, step, time):
        if self._pending is not None:
            raise self._pending
        if step % self.every == 0:
            self._check(time)


class ProgressBar(Observer):
    """A one-line progress bar on ``stream`` (stderr), drawn only once a run has taken ``after`` seconds
    of wall time, at most every ``every`` seconds; cleared at the end."""

    def __init__(self, total_steps: int, label: str = "", stream=None, after: float = 2.0, every: float = 0.2,
                 width: int = 30):
        self.total = max(1, int(total_steps))
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.after, self.every, self.width = after, every, width
        self.drawn = False
        self._check_every = 64

    def setup(self, execution):
        self.t0 = _time.perf_counter()
        self._next = self.t0 + self.after
        self._h = execution.system.base_step

    def step_complete(self, execution, step, time):
        if step % self._check_every:
            return
        now = _time.perf_counter()
        if now < self._next:
            return
        self._next = now + self.every
        frac = min(1.0, step / self.total)
        wall = now - self.t0
        eta = wall * (1.0 - frac) / frac if frac > 0 else math.inf
        filled = int(round(frac * self.width))
        bar = "#" * filled + "-" * (self.width - filled)
        sim = step * self._h
        text = (f"\r{self.label} [{bar}] {100 * frac:5.1f}%  t = {sim:.3f} s  rtf {sim / wall:.3g}  "
                f"eta {eta:.0f} s ")
        self.stream.write(text)
        self.stream.flush()
        self.drawn = True

    def simulation_ended(self, execution, step, time, error):
        if self.drawn:
            self.stream.write("\r" + " " * (self.width + len(self.label) + 60) + "\r")
            self.stream.flush()


def _want_progress(quiet: bool, stream=None) -> bool:
    stream = stream if stream is not None else sys.stderr
    if quiet:
        return False
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


def classify(result: RunResult) -> tuple[str, str]:
    """(status, message) of a run: ok, diverged (monitor, or an FMU whose state became non-finite or whose
    integration failed), interrupted (Ctrl-C or a KeyboardInterrupt in the loop) or error."""
    err = result.error
    if err is None:
        return "ok", "ok"
    if isinstance(err, Interrupted):
        return "interrupted", str(err)
    cause = err.__cause__
    if isinstance(cause, Diverged):
        return "diverged", str(cause)
    text = str(err)
    if getattr(err, "status", None) == "fmi2Discard" and any(
            s in text for s in ("not finite", "non-finite", "IntegrationError", "did not converge", "overflow",
                                "singular", "LinAlgError", "positive definite")):
        t = getattr(err, "time", None)
        when = f" at t = {t:.6g} s" if t is not None else ""
        return "diverged", f"diverged{when}: {text}"
    return "error", text


# ------------------------------------------------------------------------------------------------ running
def run_one(prepared: Prepared, out_dir: str | os.PathLike, *, quiet: bool = True, write_csv: bool = True,
            write_ssp: bool = True, plots: bool = True, progress_label: str | None = None,
            master: str = "fmpy", pool: InstancePool | None = None) -> dict[str, Any]:
    """Run one prepared system into ``out_dir``; returns the summary (also written as summary.json).

    With the fmpy master, Ctrl-C (SIGINT) during the run stops it at the next communication step with
    status "interrupted" (a second Ctrl-C interrupts at once); the files are written as for any status.
    An FMU refusing its configuration before the first step raises a ConfigError and writes nothing.
    ``pool``: reuse FMU instances kept by earlier runs and keep this run's (harness/pool.py; fmpy master)."""
    sc = prepared.scenario
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    stop = StopRequest()
    # Only our master checks the stop request between steps; a third-party one keeps Ctrl-C as it is.
    sigint = stop_on_sigint(stop) if master == "fmpy" else contextlib.nullcontext()
    with sigint:
        if write_ssp:
            from .ssp import export_ssp

            export_ssp(prepared.system, out / "system.ssp")
            files.append("system.ssp")
        try:
            result = _simulate(prepared, master, quiet, progress_label, stop, pool)
            _refused_before_the_first_step(result, sc.where)
        except ConfigError:
            if write_ssp:  # the system it describes cannot run: do not leave it looking like a run's output
                (out / "system.ssp").unlink(missing_ok=True)
            raise
        return _write_outputs(prepared, result, out, files, write_csv=write_csv, plots=plots)


def _simulate(prepared: Prepared, master: str, quiet: bool, progress_label: str | None,
              stop: StopRequest, pool: InstancePool | None) -> RunResult:
    sc = prepared.scenario
    observers: list[Observer] = [DivergenceMonitor(prepared)]
    if _want_progress(quiet):
        observers.append(ProgressBar(sc.n_steps, progress_label or sc.label))
    if master == "fmpy":
        return simulate(prepared.system, sc.duration, record=prepared.record, interval=sc.record_interval,
                        observers=observers, manipulators=prepared.manipulators, stop=stop, pool=pool)
    from .thirdparty import UnsupportedByMaster, simulate_with

    if prepared.manipulators:
        raise UnsupportedByMaster(master, "a step load after t = 0 is applied by the fmpy master (SetAt)")
    return simulate_with(prepared.system, master, sc.duration, record=prepared.record, interval=sc.record_interval)


def _refused_before_the_first_step(result: RunResult, where: str) -> None:
    """An FMU that fails before its first doStep (instantiation, setup, initialization) almost always
    refused a value it was given: bad input, reported as a ConfigError carrying the FMU's own message (which
    names the variable), not as a run that failed. Nothing ran, so there are no results to keep."""
    err = result.error
    if isinstance(err, SimulationError) and err.phase in ("setup", "initialization"):
        raise ConfigError(f"{where}: the system cannot be initialized, nothing was run: {err}") from err


def _write_outputs(prepared: Prepared, result: RunResult, out: Path, files: list[str], *, write_csv: bool,
                   plots: bool) -> dict[str, Any]:
    """results.csv, the plots and summary.json of a run (whatever its status); returns the summary."""
    from . import results

    status, message = classify(result)
    series = result.series
    summary = results.summarize(prepared, series, result, status, message)
    if write_csv and series is not None:
        results.write_results_csv(series, out / "results.csv")
        files.append("results.csv")
    summary["files"] = sorted(files + ["summary.json"])
    results.write_summary(summary, out / "summary.json")  # before the plots (seconds): a Ctrl-C there keeps it
    if plots and series is not None and len(series) > 0:
        from . import plots as plotting

        files += plotting.plot_run(prepared, series, out)
        summary["files"] = sorted(files + ["summary.json"])
        results.write_summary(summary, out / "summary.json")
    return summary


def run_scenario(scenario: Scenario | str | os.PathLike, out_dir: str | os.PathLike, master: str = "fmpy", *,
                 quiet: bool = False, build_dir: str | os.PathLike | None = None, sets: Iterable[str] = (),
                 write_csv: bool = True, write_ssp: bool = True, plots: bool = True, log=None,
                 reuse_instances: bool | None = None) -> dict[str, Any]:
    """Run a scenario (with every variant) into ``out_dir``; returns the summary written to summary.json.

    ``master``: ``"fmpy"`` (ours), ``"libcosim"`` or ``"ecos"`` (harness/thirdparty.py: the exported system
    run by that tool; Jacobi only, and modes a tool cannot express raise a clear error). ``quiet``: no progress bar (there is none anyway when stderr is
    not a terminal). ``build_dir``: the FMU cache (default fmus/build). ``log``: a callable for one-line
    messages (FMU builds), default: none. ``reuse_instances``: run on FMU instances kept from this
    process's earlier runs, and keep this run's for the next (harness/pool.py: ``fmi2Reset`` instead of
    free + instantiate; the results are the same bytes); default: yes unless ``FLEXARM_REUSE_INSTANCES=0``.

    An interrupted run (status "interrupted") raises :class:`RunInterrupted` once its files are written;
    with variants, the variants not yet run are skipped and the combined summary covers those that ran.
    """
    if master not in MASTERS:
        raise ScenarioError(f"unknown master {master!r}; available: {', '.join(MASTERS)}")
    sc = load_scenario(scenario, sets)
    out = Path(out_dir)
    parts = sc.resolved_variants()
    prepared = [build_system(p, build_dir, log=log) for p in parts]  # every error before anything runs
    pool = shared_pool() if (reuse_enabled() if reuse_instances is None else reuse_instances) else None
    if not sc.variants:
        summary = run_one(prepared[0], out, quiet=quiet, write_csv=write_csv, write_ssp=write_ssp, plots=plots,
                          master=master, pool=pool)
        if summary["status"] == "interrupted":
            raise RunInterrupted(summary, out, summary.get("t_end"))
        return summary
    from . import results

    summaries = {}
    for p in prepared:
        summaries[p.scenario.variant] = run_one(p, out / p.scenario.variant, quiet=quiet, write_csv=write_csv,
                                               write_ssp=write_ssp, plots=plots,
                                               progress_label=f"{sc.name} {p.scenario.variant}", master=master,
                                               pool=pool)
        if summaries[p.scenario.variant]["status"] == "interrupted":
            break  # Ctrl-C stops the scenario, not only the variant running
    summary = results.combine(sc, summaries)
    files = []
    if plots:
        from . import plots as plotting

        files = plotting.plot_comparison([p for p in prepared if p.scenario.variant in summaries], out)
    summary["files"] = sorted(files + ["summary.json"]) + [f"{v}/" for v in summaries]
    results.write_summary(summary, out / "summary.json")
    last = list(summaries)[-1]
    if summaries[last]["status"] == "interrupted":
        raise RunInterrupted(summary, out, summaries[last].get("t_end"), last)
    return summary
