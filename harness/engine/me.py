"""The Model Exchange master: a :class:`~harness.engine.system.System` of FMI 3.0 Model Exchange FMUs
(``system.interface == "me"``), loaded with FMPy, coupled into ONE ODE and solved by scipy's ``solve_ivp``
with an implicit or stiffness-switching method (design §3.5; issue "Fidelity I", What to build 2).

FMI only: nothing here knows plant/, controllers/ or fmus/; a model is whatever its FMU computes.

**The ODE.** x' = F(t, x), x the concatenation of every FMU's continuous states in the order the instances
were added. One evaluation of F (:meth:`MeExecution.rhs`): fmi3SetTime and fmi3SetContinuousStates on every
FMU; the connected outputs in *feedthrough order* (an output that depends, by its ModelStructure
``dependencies``, on an input is read only after that input was set from its source; a topological order of
the graph output -> connected input -> dependent outputs, consecutive outputs of one FMU whose inputs are all
known forming one *phase*: one fmi3SetFloat64 and one fmi3GetFloat64); then the inputs no connected output
depends on; then fmi3GetContinuousStateDerivatives. Every call goes to FMPy's raw ctypes functions with
preallocated arrays: one call per FMU and phase (the cheapest pattern measured; docs/performance.md). An
algebraic loop (a cycle through direct feedthrough) is refused by ``System.validate`` naming the loop.

**Time events.** The run is integrated piecewise between event instants (the earliest ``nextEventTime`` an FMU
reported, and the times of :class:`~harness.engine.manipulators.SetAt` manipulators), one ``solve_ivp`` call
per segment, never across a jump. At an instant: the states the solver reached are set, every FMU enters
Event Mode, the due SetAt values are set, fmi3UpdateDiscreteStates runs on every FMU (outputs propagated to
inputs before each round) until none asks for another, every FMU enters Continuous-Time Mode, the states are
read back if an FMU changed them, and the solver restarts. An event due at the stop time is not handled (the
run ends there). At the start: initialization mode, the outputs propagated, exitInitializationMode,
fmi3SetTime(t0) in Event Mode (pythonfmu3 drops the start time: docs/pythonfmu3-quirks.md M5), the same
event iteration (so a controller's first sample at t0 sees the plant's initial state), Continuous-Time Mode.

**Recording: dense output.** Observers (the Recorder, the divergence monitor, the progress bar) are told at
t0 + k * record_interval, on the base-step grid of the co-simulation path (``step`` = base steps), so
results.csv, summary.json and the plots come out the same. The states there come from the solver's dense
output (``t_eval``), not from exact stops: restarting an implicit multistep solver at every record instant
would reset its order and step size (hundreds of extra right-hand sides per restart) and make the solution
depend on the recording interval; the interpolant is of the method's order, so a record is as accurate as the
solver's own steps. Each segment end is an exact solver stop (it is where the next segment starts).
Outputs at a record are computed by the FMUs at the interpolated state (one evaluation, like a right-hand side).

**Bounds as solver events.** A :class:`Limit` (a margin function of some variables, > 0 inside) is a terminal
``solve_ivp`` event: the crossing time is located to the solver's accuracy and the run stops there with a
:class:`Divergence` (status "diverged", the time and the limit named). A non-finite derivative stops it the
same way, naming the FMU, the variable the FMU names and the time; a solver failure (step-size collapse) too.

**One BLAS thread.** The implicit solvers factor an n x n iteration matrix (n = 246 on the Ch. 6 six-link
loop); on a busy 2-core machine multithreaded OpenBLAS made one such LU 143 ms instead of 1 ms (its threads
spin against the other processes), so the run holds BLAS to one thread (threadpoolctl) while it integrates.

**Interruption.** A :class:`~harness.engine.execution.StopRequest` (``stop_on_sigint``: Ctrl-C) is checked at
every right-hand side; the run then ends as an :class:`~harness.engine.errors.Interrupted`, every FMU freed,
the rows recorded so far kept (the same contract as the co-simulation master).
"""
from __future__ import annotations

import math
import time as _time
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from .errors import ConfigError, Interrupted, SimulationError
from .execution import RunResult, StopRequest
from .manipulators import Manipulator, Overrides, SetAt
from .me_unit import MeUnit, f64_buffer, vr_array
from .observers import Observer, Recorder, tell_ended
from .slave import FmuLog
from .system import System, split_name, steps_of

__all__ = ["METHODS", "Limit", "Divergence", "MeExecution", "simulate_me"]

METHODS = ("LSODA", "BDF", "Radau")
"""scipy's stiff-capable solvers: the folded motors put poles near -D/J (to -6143 1/s on the T3-776)."""

_EVENT_ROUNDS = 100
_TIME_EPS = 1e-12
"""Relative distance within which two instants are one (records at an event instant belong to the segment
that starts there: the state after the event)."""


@dataclass(frozen=True)
class Limit:
    """A bound the run must stay within: ``margin(values)`` of the ``variables`` (qualified names) is > 0
    inside; the run stops where it crosses 0. ``name`` says what was exceeded ("the plant state left the
    bound 1e+06")."""

    name: str
    variables: tuple[str, ...]
    margin: Callable[[np.ndarray], float]


class Divergence(Exception):
    """The run left a :class:`Limit`, a state or derivative became non-finite, or the solver gave up; the
    SimulationError that ends the run carries this as its cause (harness.runs classifies it "diverged")."""


@dataclass
class _Phase:
    """One step of the feedthrough order: set some inputs of a unit from slots of y, read some outputs."""

    unit: MeUnit
    n_in: int
    in_vrs: object
    in_arr: object
    in_view: np.ndarray
    in_src: np.ndarray
    n_out: int
    out_vrs: object
    out_arr: object
    out_view: np.ndarray
    out_slots: slice


def _topological(deps: dict[tuple, list[tuple]]) -> list[tuple]:
    """Kahn's order of the output nodes, keeping one unit's nodes together where it can (fewer calls). The
    graph is acyclic: System.validate refused the algebraic loops."""
    indeg = {n: len(ds) for n, ds in deps.items()}
    users: dict[tuple, list[tuple]] = {n: [] for n in deps}
    for n, ds in deps.items():
        for d in ds:
            users[d].append(n)
    ready = sorted(n for n, k in indeg.items() if k == 0)
    order: list[tuple] = []
    while ready:
        last = order[-1][0] if order else None
        pick = next((n for n in ready if n[0] == last), ready[0])
        ready.remove(pick)
        order.append(pick)
        for m in users[pick]:
            indeg[m] -= 1
            if indeg[m] == 0:
                ready.append(m)
        ready.sort()
    if len(order) < len(deps):  # pragma: no cover - System.validate refuses algebraic loops first
        raise ConfigError("algebraic loop through direct feedthrough among "
                          + ", ".join(f"{u}.{v}" for u, v in deps if indeg[(u, v)] > 0))
    return order


class MeExecution:
    """A run of a Model Exchange system (see the module docstring); the life cycle of the co-simulation
    :class:`~harness.engine.execution.Execution`: ``setup`` -> ``initialize`` -> ``run`` -> ``terminate``.
    ``simulators`` (instance -> :class:`MeUnit`), ``system``, ``n_steps`` and ``step_count`` are what
    observers read."""

    def __init__(self, system: System, *, method: str = "BDF", rtol: float = 1e-6, atol: float | None = None,
                 stop: StopRequest | None = None, limits: Iterable[Limit] = ()):
        if method not in METHODS:
            raise ConfigError(f"solver {method!r} is not one of {', '.join(METHODS)}")
        if not (isinstance(rtol, (int, float)) and math.isfinite(rtol) and rtol > 0):
            raise ConfigError(f"rtol {rtol!r} must be a finite number > 0")
        atol = rtol * 1e-3 if atol is None else atol
        if not (isinstance(atol, (int, float)) and math.isfinite(atol) and atol > 0):
            raise ConfigError(f"atol {atol!r} must be a finite number > 0")
        self.system, self.method, self.rtol, self.atol = system, method, float(rtol), float(atol)
        self.stop = stop if stop is not None else StopRequest()
        self.limits = list(limits)
        self.observers: list[Observer] = []
        self.manipulators: list[Manipulator] = []
        self.simulators: dict[str, MeUnit] = {}
        self._log = FmuLog()
        self.phase = "building"
        self.error: BaseException | None = None
        self.warnings: list[str] = []
        self.n_steps: int | None = None
        self.step_count = 0
        self.t = self.t_stop = math.nan
        self.x = np.zeros(0)
        self.stats = {"method": method, "rtol": self.rtol, "atol": self.atol, "nfev": 0, "njev": 0, "nlu": 0,
                      "segments": 0, "events": 0}
        self._next_events: dict[str, float | None] = {}

    @property
    def fmu_log(self) -> dict[str, list[str]]:
        return {k: [m for _, m in v] for k, v in self._log.messages.items()}

    def add_observer(self, observer: Observer) -> Observer:
        self.observers.append(observer)
        return observer

    def add_manipulator(self, manipulator: Manipulator) -> Manipulator:
        if not isinstance(manipulator, (Overrides, SetAt)):
            raise ConfigError(f"manipulator {type(manipulator).__name__}: the Model Exchange master takes "
                              "Overrides and SetAt only (values in transit and step actions are sampled notions)")
        self.manipulators.append(manipulator)
        return manipulator

    # ------------------------------------------------------------------ setup
    def setup(self, stop_time: float | None = None, record_interval: float | None = None) -> list[str]:
        """Validate the system, load every FMU, order the connections, set up observers."""
        sysm = self.system
        if getattr(sysm, "interface", "cs") != "me":
            raise ConfigError(f"system '{sysm.name}' has interface {sysm.interface!r}; the Model Exchange master "
                              "runs systems of interface \"me\"")
        stop_time = sysm.stop_time if stop_time is None else stop_time
        if stop_time is None:
            raise ConfigError("no stop time: give one or set system.stop_time")
        self.n_steps = steps_of(stop_time - sysm.start_time, sysm.base_step, "run length (stop - start)")
        self.t_end = sysm.start_time + self.n_steps * sysm.base_step
        self.every = steps_of(record_interval or sysm.base_step, sysm.base_step, "recording interval")
        if self.every < 1:
            raise ConfigError(f"recording interval {record_interval!r} s is shorter than the base step")
        for m in self.manipulators:
            for q, value in dict(m.initial_values(self)).items():
                inst, var = split_name(q)
                instance = sysm._instance(inst)
                v = instance.info.variables.get(var)
                (instance.parameters if v is not None and v.causality == "parameter" else instance.start_values)[var] = value
        self.warnings = sysm.validate()
        delayed = [str(c) for c in sysm.connections if c.delay]
        if delayed:
            raise ConfigError(f"connection {delayed[0]}: a delay counts source samples, which the Model Exchange "
                              "path has none of (the loop is continuous)")
        for m in self.manipulators:
            m.setup(self)
        self._set_at = sorted((m for m in self.manipulators if isinstance(m, SetAt)), key=lambda m: m.at)
        for m in self._set_at:
            inst, var = split_name(m.target)
            if not sysm.start_time < m.at < self.t_end:
                raise ConfigError(f"SetAt {m.target} at t = {m.at!r}: not inside the run (the start value serves t0)")
        for name, inst in sysm.instances.items():
            self.simulators[name] = MeUnit(name, inst.info, self._log)
        self._units = list(self.simulators.values())
        offset = 0
        for u in self._units:
            u.x_slice = slice(offset, offset + u.nx)
            offset += u.nx
        self.nx = offset
        self._state_units = [u for u in self._units if u.nx]
        self._plan()
        for o in self.observers:
            o.setup(self)
        self._events = [self._make_event(limit) for limit in self.limits]
        for u in self._units:
            u.finalize()
        self.phase = "setup"
        return self.warnings

    def _plan(self) -> None:
        """The feedthrough phases (see the module docstring)."""
        conns = {(c.dst_instance, c.dst_variable): (c.src_instance, c.src_variable) for c in self.system.connections}
        self._conns = conns
        nodes = sorted(set(conns.values()))
        deps = {}
        for u, out in nodes:
            ft = self.simulators[u].info.feedthrough.get(out, ())
            deps[(u, out)] = [conns[(u, i)] for i in ft if (u, i) in conns]
        order = _topological(deps)
        phases: list[tuple[str, list[tuple]]] = []
        current: set[tuple] = set()
        for node in order:
            if phases and phases[-1][0] == node[0] and not (set(deps[node]) & current):
                phases[-1][1].append(node)
            else:
                phases.append((node[0], [node]))
                current = set()
            current.add(node)
        self._slot = {node: i for i, node in enumerate(n for _, ns in phases for n in ns)}
        self._y = np.zeros(len(self._slot))
        done: set[tuple] = set()
        self._phases = []
        for u, ns in phases:
            info = self.simulators[u].info
            need = []
            for _, out in ns:
                for i in info.feedthrough.get(out, ()):
                    if (u, i) in conns and (u, i) not in done:
                        need.append(i)
                        done.add((u, i))
            self._phases.append(self._make_phase(self.simulators[u], need, [o for _, o in ns]))
        self._final = []
        for unit in self._units:
            rest = [i for (u, i) in conns if u == unit.name and (u, i) not in done]
            if rest:
                self._final.append(self._make_phase(unit, rest, []))
        self.order = [f"{u}.{o}" for u, o in order]

    def _make_phase(self, unit: MeUnit, inputs: list[str], outputs: list[str]) -> _Phase:
        in_arr, in_view = f64_buffer(len(inputs))
        out_arr, out_view = f64_buffer(len(outputs))
        first = self._slot[(unit.name, outputs[0])] if outputs else 0
        return _Phase(unit, len(inputs), vr_array([unit.vr(i) for i in inputs]), in_arr, in_view,
                      np.array([self._slot[self._conns[(unit.name, i)]] for i in inputs], dtype=np.intp),
                      len(outputs), vr_array([unit.vr(o) for o in outputs]), out_arr, out_view,
                      slice(first, first + len(outputs)))

    # ------------------------------------------------------------------ one evaluation
    def _propagate(self, t: float) -> None:
        """Outputs to inputs in feedthrough order, then the inputs no connected output depends on."""
        y = self._y
        for ph in self._phases:
            unit = ph.unit
            if ph.n_in:
                ph.in_view[:] = y[ph.in_src]
                st = unit.set_f64(unit.inst, ph.in_vrs, ph.n_in, ph.in_arr, ph.n_in)
                if st > 1:
                    raise unit.error("fmi3SetFloat64", st, t)
            st = unit.get_f64(unit.inst, ph.out_vrs, ph.n_out, ph.out_arr, ph.n_out)
            if st > 1:
                raise unit.error("fmi3GetFloat64", st, t)
            y[ph.out_slots] = ph.out_view
        for ph in self._final:
            unit = ph.unit
            ph.in_view[:] = y[ph.in_src]
            st = unit.set_f64(unit.inst, ph.in_vrs, ph.n_in, ph.in_arr, ph.n_in)
            if st > 1:
                raise unit.error("fmi3SetFloat64", st, t)

    def _set_time_and_states(self, t: float, x: np.ndarray) -> None:
        for unit in self._units:
            st = unit.set_time(unit.inst, t)
            if st > 1:
                raise unit.error("fmi3SetTime", st, t)
            if unit.nx:
                unit.x_view[:] = x[unit.x_slice]
                st = unit.set_x(unit.inst, unit.x_arr, unit.nx)
                if st > 1:
                    raise unit.error("fmi3SetContinuousStates", st, t)

    def rhs(self, t: float, x: np.ndarray) -> np.ndarray:
        """F(t, x) of the coupled ODE: one evaluation of every FMU."""
        self.stats["nfev"] += 1
        if self.stop.reason is not None:
            raise Interrupted(t, self._step_of(t), self.stop.reason)
        self._set_time_and_states(t, x)
        self._propagate(t)
        dx = np.empty(self.nx)
        for unit in self._state_units:
            st = unit.get_dx(unit.inst, unit.dx_arr, unit.nx)
            if st > 1:
                raise unit.error("fmi3GetContinuousStateDerivatives", st, t)
            dx[unit.x_slice] = unit.dx_view
        if not np.isfinite(dx).all():
            bad = next(u for u in self._state_units if not np.isfinite(dx[u.x_slice]).all())
            raise bad.error("fmi3GetContinuousStateDerivatives", None, t, " gave non-finite state derivatives") \
                from Divergence(f"non-finite state derivatives of '{bad.name}' at t = {t:.6g} s")
        return dx

    def _step_of(self, t: float) -> int:
        return int(math.floor((t - self.system.start_time) / self.system.base_step + 1e-9))

    # ------------------------------------------------------------------ limits as solver events
    def _make_event(self, limit: Limit):
        refs = []
        for q in limit.variables:
            inst, var = split_name(q)
            unit = self.simulators.get(inst)
            if unit is None or var not in unit.info.variables:
                raise ConfigError(f"limit '{limit.name}': no variable '{q}'")
            refs.append((unit, unit.vr(var), bool(unit.info.feedthrough.get(var))))
        plan = []  # (unit, vrs, arr, view, positions): one GetFloat64 per unit
        for unit in dict.fromkeys(u for u, _, _ in refs):
            pos = [i for i, (u, _, _) in enumerate(refs) if u is unit]
            arr, view = f64_buffer(len(pos))
            plan.append((unit, vr_array([refs[i][1] for i in pos]), arr, view, np.array(pos, dtype=np.intp)))
        propagate = any(ft for _, _, ft in refs)  # an output with feedthrough needs its inputs set first
        values = np.empty(len(refs))

        def event(t, y):
            self._set_time_and_states(t, y)
            if propagate:
                self._propagate(t)
            for unit, vrs, arr, view, pos in plan:
                n = len(pos)
                st = unit.get_f64(unit.inst, vrs, n, arr, n)
                if st > 1:
                    raise unit.error("fmi3GetFloat64", st, t)
                values[pos] = view
            return float(limit.margin(values))

        event.terminal, event.direction = True, -1
        return event

    # ------------------------------------------------------------------ initialization and events
    def initialize(self) -> None:
        """Instantiate, set parameters and start values, initialize in feedthrough order, run the first
        event iteration at t0, enter Continuous-Time Mode; tell the observers (the values at t0)."""
        if self.phase != "setup":
            raise RuntimeError(f"execution is '{self.phase}'; initialize needs setup")
        t0 = self.system.start_time
        try:
            for name, unit in self.simulators.items():
                unit.instantiate()
                inst = self.system.instances[name]
                unit.set_values({**inst.parameters, **inst.start_values}, t0)
                unit.call("fmi3EnterInitializationMode", False, 0.0, t0, True, self.t_end, t=t0)
                unit.state = "initializing"
            self._propagate(t0)  # parameters and start values -> outputs -> inputs, in feedthrough order
            for unit in self._units:
                unit.call("fmi3ExitInitializationMode", t=t0)
                unit.call("fmi3SetTime", t0, t=t0)  # in Event Mode: the start time pythonfmu3 dropped (M5)
            self._event_iteration(t0)
            for unit in self._units:
                unit.call("fmi3EnterContinuousTimeMode", t=t0)
                unit.state = "running"
            self.t, self.x = t0, self._get_states(t0)
        except SimulationError as exc:
            exc.phase = "initialization"
            self._fail(exc)
            raise
        except KeyboardInterrupt as exc:
            err = exc if isinstance(exc, Interrupted) else Interrupted(t0, 0, "KeyboardInterrupt")
            self._fail(err)
            raise err from None
        self.phase = "initialized"
        self._observe(0, t0, self.x, initial=True)

    def _get_states(self, t: float) -> np.ndarray:
        x = np.zeros(self.nx)
        for unit in self._state_units:
            x[unit.x_slice] = unit.get_states(t)
        return x

    def _event_iteration(self, t: float) -> bool:
        """Event Mode at t: discrete updates until every FMU is done; whether continuous states changed."""
        changed = False
        for _ in range(_EVENT_ROUNDS):
            self._propagate(t)
            again = False
            for name, unit in self.simulators.items():
                need, terminate, values_changed, nxt = unit.update_discrete_states(t)
                if terminate:
                    raise unit.error("fmi3UpdateDiscreteStates", None, t, " asked to terminate the simulation")
                again |= need
                changed |= values_changed
                self._next_events[name] = nxt
            if not again:
                self._propagate(t)  # inputs consistent with the new discrete states
                return changed
        raise SimulationError(f"event iteration at t = {t!r} did not converge in {_EVENT_ROUNDS} rounds",
                              call="fmi3UpdateDiscreteStates", time=t)

    def _next_event_time(self, t: float) -> float | None:
        times = [te for te in self._next_events.values() if te is not None and te > t]
        times += [m.at for m in self._set_at if m.at > t + _TIME_EPS * max(1.0, abs(t))]
        return min(times) if times else None

    def _handle_event(self, t: float, x: np.ndarray) -> np.ndarray:
        self._set_time_and_states(t, x)  # the end of the segment, still in Continuous-Time Mode
        for unit in self._units:
            unit.call("fmi3EnterEventMode", t=t)
        for m in self._set_at:
            if abs(m.at - t) <= _TIME_EPS * max(1.0, abs(t)):
                inst, var = split_name(m.target)
                self.simulators[inst].set_values({var: m.value}, t)
        changed = self._event_iteration(t)
        for unit in self._units:
            unit.call("fmi3EnterContinuousTimeMode", t=t)
        self.stats["events"] += 1
        return self._get_states(t) if changed else x

    # ------------------------------------------------------------------ the run
    def run(self) -> None:
        """Integrate to the stop time, piecewise between events; tell the observers at every record instant."""
        if self.phase != "initialized":
            raise RuntimeError(f"execution is '{self.phase}'; run needs initialize")
        with _one_blas_thread():
            self._integrate()

    def _integrate(self) -> None:
        from scipy.integrate import solve_ivp

        h, t0 = self.system.base_step, self.system.start_time
        rec_steps = np.arange(self.every, self.n_steps + 1, self.every)
        rec_times = t0 + rec_steps * h
        t, x = self.t, self.x
        try:
            while True:
                te = self._next_event_time(t)
                tb = te if te is not None and te < self.t_end else self.t_end
                last = tb == self.t_end
                lo = int(np.searchsorted(rec_times, t - _TIME_EPS * max(1.0, abs(t)), side="left"))
                hi = len(rec_times) if last else int(np.searchsorted(rec_times, tb - _TIME_EPS * max(1.0, abs(tb)),
                                                                     side="left"))
                keep = np.clip(rec_times[lo:hi], t, tb)
                t_eval = keep if keep.size and keep[-1] >= tb else np.append(keep, tb)
                sol = solve_ivp(self.rhs, (t, tb), x, method=self.method, t_eval=t_eval, rtol=self.rtol,
                                atol=self.atol, events=self._events or None)
                self.stats["segments"] += 1
                for k in ("njev", "nlu"):
                    self.stats[k] += int(getattr(sol, k, 0) or 0)
                n_keep = min(sol.t.size, keep.size)
                for tk, step, xk in zip(sol.t[:n_keep], rec_steps[lo:lo + n_keep], sol.y.T[:n_keep]):
                    self._observe(int(step), float(tk), xk)
                    if self.stop.reason is not None:  # asked by an observer: end at this record, as the
                        self.t = float(tk)  # co-simulation master ends before its next step
                        raise Interrupted(float(tk), int(step), self.stop.reason)
                if sol.status == 1:
                    k = next(j for j, te_ in enumerate(sol.t_events) if len(te_))
                    t_stop = float(sol.t_events[k][0])
                    self._stopped(t_stop, f"{self.limits[k].name} at t = {t_stop:.6g} s")
                if sol.status < 0 or sol.t.size < t_eval.size:
                    t_stop = float(sol.t[-1]) if sol.t.size else t
                    self._stopped(t_stop, f"the {self.method} solver stopped after t = {t_stop:.6g} s "
                                          f"(rtol {self.rtol:g}, atol {self.atol:g}): {sol.message}")
                x = sol.y[:, -1].copy()
                t = tb
                if not np.isfinite(x).all():
                    self._stopped(t, f"a state became non-finite by t = {t:.6g} s")
                self.t, self.x = t, x
                if last:
                    break
                x = self._handle_event(t, x)
                self.x = x
        except (SimulationError, Interrupted) as exc:
            self._fail(exc)
            raise
        except KeyboardInterrupt as exc:
            err = Interrupted(self.t, self._step_of(self.t), str(exc) or "KeyboardInterrupt")
            self._fail(err)
            raise err from None
        self.t_stop = self.t

    def _stopped(self, t: float, why: str) -> None:
        self.t = self.t_stop = t
        raise SimulationError(f"diverged: {why}", call="solver", time=t, step=self._step_of(t)) from Divergence(why)

    def _observe(self, step: int, t: float, x: np.ndarray, initial: bool = False) -> None:
        """The values at a record instant (the FMUs evaluated at the solver's state there), to observers."""
        self._set_time_and_states(t, x)
        self._propagate(t)
        for unit in self._units:
            unit.read_exposed(t)
        self.step_count = step
        try:
            for o in self.observers:
                if initial:
                    o.simulation_initialized(self, step, t)
                else:
                    o.step_complete(self, step, t)
        except Exception as exc:  # an observer stopped the run (the divergence monitor): keep the data
            raise SimulationError(f"run stopped at t={t:.12g} (step {step}): {type(exc).__name__}: {exc}",
                                  time=t, step=step, call="master") from exc

    def _fail(self, exc: BaseException) -> None:
        self.error = exc
        self.phase = "failed"

    def terminate(self) -> list[str]:
        """Tell observers the run ended, then terminate and free every FMU. Idempotent; returns problems."""
        if self.phase == "terminated":
            return []
        problems = tell_ended(self) if self.phase in ("initialized", "failed") else []
        for unit in self.simulators.values():
            problems.extend(unit.free())
        self.phase = "terminated"
        return problems

    @property
    def time(self) -> float:
        return self.system.start_time + self.step_count * self.system.base_step

    def set_value(self, qualified: str, value) -> None:  # SetAt's interface (applied in _handle_event)
        inst, var = split_name(qualified)
        self.simulators[inst].set_values({var: value}, self.t)


def _one_blas_thread():
    """BLAS held to one thread (see the module docstring); a no-op without threadpoolctl."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - a runtime dependency; without it the run is only slower
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(limits=1, user_api="blas")


def simulate_me(system: System, stop_time: float | None = None, *, record: Iterable[str] | None = None,
                record_interval: float | None = None, csv=None, observers: Iterable[Observer] = (),
                manipulators: Iterable[Manipulator] = (), stop: StopRequest | None = None, method: str = "BDF",
                rtol: float = 1e-6, atol: float | None = None, limits: Sequence[Limit] = (),
                raise_on_error: bool = False) -> RunResult:
    """Run a Model Exchange ``system`` to ``stop_time`` (default ``system.stop_time``) with ``solve_ivp(method,
    rtol, atol)`` (atol default rtol / 1000), recording ``record`` (default every output) every
    ``record_interval``: the co-simulation ``simulate``'s contract (a ConfigError before anything runs; an FMU
    failure, a divergence or an interruption give the status "error" or "interrupted" with the rows kept).
    ``result.stats``: the solver's work (right-hand sides, Jacobians, LU decompositions, segments, events)."""
    ex = MeExecution(system, method=method, rtol=rtol, atol=atol, stop=stop, limits=limits)
    recorder = ex.add_observer(Recorder(record, record_interval=record_interval, csv=csv))
    for o in observers:
        ex.add_observer(o)
    for m in manipulators:
        ex.add_manipulator(m)
    wall0 = _time.perf_counter()
    try:
        ex.setup(stop_time, record_interval)
        ex.initialize()
        ex.run()
    except (SimulationError, Interrupted) as exc:
        if ex.error is None:  # raised outside the integration (initialization's first record): keep it too
            ex._fail(exc)
        # kept in ex.error: the result says what happened
    finally:
        problems = ex.terminate()
    wall = _time.perf_counter() - wall0
    err = ex.error
    t_end = ex.t if math.isfinite(ex.t) else ex.system.start_time
    message = str(err) if err is not None else "ok"
    if problems:
        message += " (cleanup: " + "; ".join(problems) + ")"
    status = "ok" if err is None else "interrupted" if isinstance(err, Interrupted) else "error"
    simulated = t_end - ex.system.start_time
    result = RunResult(status=status, message=message, t_end=t_end, steps=ex._step_of(t_end) if math.isfinite(t_end) else 0,
                       wall_s=wall, rtf=simulated / wall if wall > 0 else math.inf,
                       series=recorder.series if recorder.series is not None else recorder.result(),
                       warnings=list(ex.warnings), error=err, fmu_log=ex.fmu_log, stats=dict(ex.stats, wall_s=wall))
    if err is not None:
        err.result = result
        if raise_on_error:
            raise err
    return result
