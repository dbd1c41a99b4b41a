"""The fixed-step co-simulation master on FMPy, structured the libcosim way (design §3.5, §4).

Pieces, as in libcosim (open-simulation-platform/libcosim):

- :class:`Execution` owns the run and its fixed life cycle:
  add simulators -> connect -> ``setup`` (validate, extract, instantiate, setupExperiment) ->
  ``initialize`` (parameters and start values, initialization mode, first exchange) -> ``step`` ... ->
  ``terminate`` (terminate and free every FMU; also run by ``with``/``finally`` on any failure).
- an :class:`Algorithm` connects variables and steps simulators. :class:`JacobiAlgorithm` and
  :class:`GaussSeidelAlgorithm` are fixed-step: base step h, FMU i stepped every m_i base steps
  (``doStep(t_k, m_i*h)`` at each k with k % m_i == 0), time t_k = t_0 + k*h **computed from the
  integer k at every step, never accumulated**, so 1000 steps of 1e-3 end at exactly 1.0.
- :class:`Observer` s (the :class:`Recorder` time-series recorder) are told when the simulation is
  initialized, after each macro step and at the end (also after a failure, so recorded data is kept);
- :class:`Manipulator` s set parameter/start values before initialization, act at the start of a step,
  and may alter values on their way between FMUs (fault injection, extra latency).

Orderings (at macro step k, for the FMUs due at k):

- **Jacobi**: every due FMU's inputs are set from the outputs all FMUs had at t_k; then all step; then
  their outputs are read. Each FMU sees the others' values at t_k.
- **Gauss-Seidel**: the due FMUs go one by one in ``System.gauss_seidel_order()`` (topological order of
  the zero-delay connections, feedback loops opened at the earliest-added instance, or
  ``System.order``; see harness/engine/system.py): set inputs from the current outputs, step, read outputs.
  An FMU later in the order sees the outputs an earlier one produced in this macro step (its values at
  t_k + m*h); an earlier one sees the later one's values at t_k.

Exchange rules common to both: an FMU's inputs are set only when it steps (zero-order hold over its
own step of m_i*h); an FMU's outputs are read after each of its steps and held between them; a
connection with ``delay = d`` delivers the value its source had d source steps earlier (the value after
initialization until d steps exist).

Initialization: parameters and start values are set before ``enterInitializationMode``. The FMUs then
leave initialization mode one by one in ``System.initialization_order()`` (sources first; in a loop, an
instance whose connected outputs are not ``initial="calculated"``, i.e. a plant whose outputs follow from
its parameters, before one whose outputs are computed from its inputs, i.e. a controller), each getting
its connected inputs from its sources' current values just before its ``exitInitializationMode``, so a
controller computes its initial command from the plant's actual initial state. After that every FMU's
outputs are read and every connection is applied once more, in Gauss-Seidel order, re-reading each FMU
so feedthrough chains settle (the values recorded at t_0, and the initial values of delayed connections).

Update modes (design §3.5; harness/engine/update_modes.py names them, harness/runs/update_modes.py
``apply_update_mode`` applies one to a system): A (parameter hold: controller at the plant step, its own
``model_update_interval`` parameter set), B (full hold: controller multiplier = update_interval / h),
C (B + delay 1 on every connection leaving the controller: the command computed from samples at t_k is
applied from t_(k+1)). With Gauss-Seidel and the controller stepped before the FMUs it feeds, B applies
the command computed from samples at t_k from t_k on; under Jacobi every mode gains one base step.

Errors: any FMI call returning Discard, Error or Fatal (or raising) stops the run with a
:class:`SimulationError` naming the instance, the FMI call, the time and step, and the FMU's own log
messages (FMUs are instantiated with loggingOn so pythonfmu passes its messages, docs/pythonfmu-quirks.md Q4);
its ``phase`` says whether it happened in setup, initialization or stepping.
Warnings are kept in ``Execution.fmu_log``. Terminate (skipped after Error/Fatal) and free run for
every instantiated FMU in ``terminate()``, which ``simulate`` calls in a ``finally``.

Interruption: a KeyboardInterrupt raised in the master's loop (Ctrl-C landing in the master's Python, or a
manipulator) and a stop asked through a :class:`StopRequest` (checked before every communication step) end
the run the same way as an FMU failure, as an :class:`Interrupted` (a KeyboardInterrupt): every FMU is
terminated and freed, the rows recorded are kept, and ``simulate`` returns status ``"interrupted"``.
:func:`stop_on_signals` (harness/engine/signals.py) turns SIGINT, SIGTERM, SIGHUP and SIGQUIT into such a
request for the length of a run, so a signal never raises inside an FMU's Python (where pythonfmu would
turn it into fmi2Fatal); the Interrupted then carries the signal's number.

Recording: the :class:`Recorder` streams its rows to ``csv`` as the run goes (harness/engine/observers.py),
in blocks, so memory stays bounded whatever the duration and a killed process keeps every row written;
the state at the end of a run that completes is always recorded, also off the recording grid.

Instance reuse: an Execution given an :class:`InstancePool` (harness/engine/pool.py) takes instances kept by
earlier runs (``fmi2Reset`` instead of ``fmi2Instantiate``) and, at ``terminate``, gives back those that
did not fail instead of freeing them (not after an interruption: then every one is freed).

FMUs are extracted once per file content per process (several instances share one folder, and a
pythonfmu module loaded from there stays valid), and the folders are removed at exit.
"""
from __future__ import annotations

import math
import os
import time as _time
from dataclasses import dataclass, field
from typing import Any, Iterable

from .algorithms import ALGORITHM_CLASSES as _ALGORITHM_CLASSES, Algorithm, Link
from .errors import ConfigError, Interrupted, SimulationError
from .manipulators import Manipulator
from .observers import Observer, Recorder, tell_ended
from .pool import InstancePool
from .signals import StopRequest, stop_on_signals, stop_on_sigint
from .slave import FmuLog, Simulator
from .system import ALGORITHMS, Connection, System, split_name, steps_of
from .timeseries import TimeSeries

__all__ = ["Execution", "StopRequest", "stop_on_signals", "stop_on_sigint", "RunResult", "simulate"]


# ------------------------------------------------------------------------------------------------
# the execution
# ------------------------------------------------------------------------------------------------
_PHASES = ("building", "setup", "initialized", "failed", "terminated")


class Execution:
    """A run of a :class:`System` (built here or given), with a fixed life cycle.

    ::

        ex = Execution(system)                       # or Execution(base_step=1e-3) + add_simulator/connect
        ex.add_observer(Recorder(record_interval=1e-2, csv="results.csv"))
        with ex:                                     # terminate() on leaving, whatever happened
            ex.setup(stop_time=1.0)
            ex.initialize()
            ex.step(1000)
    """

    def __init__(self, system: System | None = None, *, base_step: float | None = None,
                 start_time: float | None = None, algorithm: str | Algorithm | None = None,
                 stop: StopRequest | None = None, pool: InstancePool | None = None):
        if system is None:
            system = System("execution", base_step=1e-3 if base_step is None else base_step,
                            start_time=0.0 if start_time is None else start_time)
        else:
            system = system.copy()
            if base_step is not None:
                system.base_step = base_step
            if start_time is not None:
                system.start_time = start_time
        if isinstance(algorithm, str):
            system.algorithm = algorithm
        self.system = system
        self._algorithm_arg = algorithm if isinstance(algorithm, Algorithm) else None
        self.algorithm: Algorithm | None = None
        self.observers: list[Observer] = []
        self.manipulators: list[Manipulator] = []
        self.simulators: dict[str, Simulator] = {}
        self.warnings: list[str] = []
        self.phase = "building"
        self.step_count = 0
        self.n_steps: int | None = None
        self.error: BaseException | None = None
        self._log = FmuLog()
        self._step_actions: list[Manipulator] = []
        self.stop = stop if stop is not None else StopRequest()  # checked before every communication step
        self.pool = pool  # instances kept across runs (harness/engine/pool.py); None: instantiate and free each
        self._keep = pool is not None  # cleared by an interruption: its instances are freed

    # ------------------------------------------------------------------ building
    def _require(self, *phases: str) -> None:
        if self.phase not in phases:
            raise RuntimeError(f"execution is '{self.phase}'; this needs {' or '.join(phases)}")

    def add_simulator(self, name: str, fmu: str | os.PathLike, **kwargs) -> None:
        self._require("building")
        self.system.add(name, fmu, **kwargs)

    def connect(self, src: str, dst: str, *, delay: int = 0) -> Connection:
        self._require("building")
        return self.system.connect(src, dst, delay=delay)

    def add_observer(self, observer: Observer) -> Observer:
        self._require("building")
        self.observers.append(observer)
        return observer

    def add_manipulator(self, manipulator: Manipulator) -> Manipulator:
        self._require("building")
        self.manipulators.append(manipulator)
        return manipulator

    @property
    def fmu_log(self) -> dict[str, list[str]]:
        return {k: [m for _, m in v] for k, v in self._log.messages.items()}

    def time_of(self, step: int) -> float:
        return self.system.start_time + step * self.system.base_step

    @property
    def time(self) -> float:
        return self.time_of(self.step_count)

    # ------------------------------------------------------------------ life cycle
    def setup(self, stop_time: float | None = None, *, n_steps: int | None = None) -> list[str]:
        """Validate, extract and instantiate every FMU, call setupExperiment. Returns the warnings."""
        self._require("building")
        sysm = self.system
        if getattr(sysm, "interface", "cs") == "me":
            raise ConfigError(f"system '{sysm.name}' is of interface \"me\" (FMI 3.0 Model Exchange): run it with "
                              "harness.engine.me.simulate_me, not the co-simulation master")
        if stop_time is None and n_steps is None and sysm.stop_time is not None:
            stop_time = sysm.stop_time
        if stop_time is not None and n_steps is not None:
            raise ConfigError("give a stop time or a number of steps, not both")
        if stop_time is not None:
            n_steps = steps_of(stop_time - sysm.start_time, sysm.base_step, "run length (stop - start)")
        self.n_steps = n_steps
        for m in self.manipulators:  # parameter/start values from manipulators, by causality
            for q, value in dict(m.initial_values(self)).items():
                inst, var = split_name(q)
                instance = sysm._instance(inst)
                v = instance.info.variables.get(var)
                target = instance.parameters if v is not None and v.causality == "parameter" else instance.start_values
                target[var] = value
        self.warnings = sysm.validate()
        order = sysm.gauss_seidel_order()

        try:
            for name in sysm.instances:  # add simulators
                inst = sysm.instances[name]
                self.simulators[name] = Simulator(name, inst.info, inst.step_multiplier, self._log, self.pool)
            algo = self._algorithm_arg or _ALGORITHM_CLASSES[sysm.algorithm]()
            self.algorithm = algo
            for name in sysm.instances:
                algo.add_simulator(self.simulators[name])
            for c in sysm.connections:  # connect
                src, dst = self.simulators[c.src_instance], self.simulators[c.dst_instance]
                link = Link(c, src, src.expose(c.src_variable), dst, dst.add_input(c.dst_variable))
                algo.connect(link)
            for o in self.observers:
                o.setup(self)
            for m in self.manipulators:
                m.setup(self)
            for link in algo.links:
                link.hooks = [m for m in self.manipulators if m.applies_to(link.connection)]
            self._step_actions = [m for m in self.manipulators
                                  if type(m).step_starting is not Manipulator.step_starting]
            for sim in self.simulators.values():
                sim.finalize()
            algo.setup(sysm.base_step, sysm.start_time, order)
            stop = None
            if n_steps is not None:
                reach = max(-(-n_steps // s.step_multiplier) * s.step_multiplier for s in self.simulators.values())
                stop = self.time_of(reach)
            for sim in self.simulators.values():
                sim.instantiate()
                sim.setup_experiment(sysm.start_time, stop)
        except SimulationError as exc:
            exc.phase = "setup"
            self.error = exc  # the phase stays "building": no observer was told the run started
            self.terminate()
            raise
        except BaseException as exc:
            if isinstance(exc, KeyboardInterrupt):
                self._keep = False
            self.terminate()
            raise
        self.phase = "setup"
        return self.warnings

    def initialize(self) -> None:
        """Parameters and start values, enter/exit initialization mode, first exchange, t_0 observed."""
        self._require("setup")
        t0 = self.system.start_time
        try:
            for name, sim in self.simulators.items():
                inst = self.system.instances[name]
                values = {**inst.parameters, **inst.start_values}
                if values:
                    sim.set_values(values, t0)
                sim.enter_initialization_mode()
            for sim in self.simulators.values():
                sim.read(t0, 0)  # values in initialization mode
            for name in self.system.initialization_order():
                sim = self.simulators[name]
                self.algorithm.initialization_inputs(sim)
                sim.exit_initialization_mode()
                sim.read(t0, 0)
            self.algorithm.initialize()
        except SimulationError as exc:
            exc.phase = "initialization"
            self._fail(exc)
            raise
        except KeyboardInterrupt as exc:
            err = self._interruption(0, exc)
            self._fail(err)
            raise err from None
        self.phase = "initialized"
        self.step_count = 0
        for o in self.observers:
            o.simulation_initialized(self, 0, t0)

    def step(self, n: int = 1) -> None:
        """Take n macro steps of the base step."""
        self._require("initialized")
        algo = self.algorithm
        observers = self.observers
        actions = self._step_actions
        stop = self.stop
        k = self.step_count
        try:
            for _ in range(n):
                if stop.reason is not None:
                    raise Interrupted(self.time_of(k), k, stop.reason, stop.signum)
                if actions:
                    t = self.time_of(k)
                    for m in actions:
                        m.step_starting(self, k, t)
                algo.do_step(k)
                k += 1
                self.step_count = k
                if observers:
                    t = self.time_of(k)
                    for o in observers:
                        o.step_complete(self, k, t)
        except (SimulationError, Interrupted) as exc:
            self._fail(exc)
            raise
        except KeyboardInterrupt as exc:  # not an Exception, but it ends the run the same way: data kept
            err = self._interruption(k, exc)
            self._fail(err)
            raise err from None
        except Exception as exc:  # a manipulator or observer failed: stop the same way, keep the data
            self._keep = False  # and which instance was involved is unknown: free them all
            err = SimulationError(f"run stopped at t={self.time_of(k):.12g} (step {k}): {type(exc).__name__}: "
                                  f"{exc}", time=self.time_of(k), step=k, call="master")
            self._fail(err)
            raise err from exc

    def simulate_until(self, stop_time: float) -> None:
        n = steps_of(stop_time - self.system.start_time, self.system.base_step, "stop time")
        if n < self.step_count:
            raise ConfigError(f"stop time {stop_time!r} is before the current time {self.time!r}")
        self.step(n - self.step_count)

    def run(self) -> None:
        """Step to the stop time given to ``setup``."""
        if self.n_steps is None:
            raise ConfigError("no stop time: give one to setup()")
        self.step(self.n_steps - self.step_count)

    def _fail(self, exc: BaseException) -> None:
        self.error = exc
        self.phase = "failed"
        if isinstance(exc, Interrupted):  # the user stops: free everything, as without a pool
            self._keep = False

    def _interruption(self, step: int, exc: KeyboardInterrupt) -> Interrupted:
        """The :class:`Interrupted` for a KeyboardInterrupt caught at ``step`` (its text kept as the reason)."""
        if isinstance(exc, Interrupted):
            return exc
        text = str(exc)
        return Interrupted(self.time_of(step), step, f"KeyboardInterrupt: {text}" if text else "KeyboardInterrupt")

    def terminate(self) -> list[str]:
        """Tell observers the run ended, then terminate and free every FMU (with a pool: give back those
        that did not fail, unless the run was interrupted). Idempotent; returns problems."""
        if self.phase == "terminated":
            return []
        problems = tell_ended(self) if self.phase in ("initialized", "failed") else []
        for sim in self.simulators.values():
            problems.extend(sim.close(keep=self._keep))
        self.phase = "terminated"
        return problems

    def __enter__(self) -> "Execution":
        return self

    def __exit__(self, *exc) -> None:
        self.terminate()

    # ------------------------------------------------------------------ values
    def get(self, qualified: str) -> float:
        """Current value of a Real variable (exposed: as last read; otherwise read now)."""
        inst, var = split_name(qualified)
        sim = self.simulators[inst]
        if var in sim.index_of:
            sim.refresh(self.time, self.step_count)
            return sim.values[sim.index_of[var]]
        return sim.get_real([var])[0]

    def set_value(self, qualified: str, value: Any) -> None:
        inst, var = split_name(qualified)
        sim = self.simulators[inst]
        if var not in sim.info.variables:
            raise ConfigError(f"'{qualified}' does not exist")
        sim.set_values({var: value}, self.time)



# ------------------------------------------------------------------------------------------------
# one call: run a system
# ------------------------------------------------------------------------------------------------
@dataclass
class RunResult:
    """What a run produced. ``status`` is "ok", "error" (an FMU or the master failed) or "interrupted"
    (:class:`Interrupted`); ``harness.runs.monitor.classify`` adds "diverged" (design §3.6 summary.json)."""

    status: str
    message: str
    t_end: float
    steps: int
    wall_s: float
    rtf: float
    series: TimeSeries | None
    warnings: list[str]
    error: BaseException | None = None
    fmu_log: dict[str, list[str]] = field(default_factory=dict)
    rows: int | None = None  # rows recorded (those in results.csv when the run streamed them there)
    stats: dict[str, Any] = field(default_factory=dict)  # the Model Exchange solver's work (harness/engine/me.py)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def raise_for_status(self) -> "RunResult":
        if self.error is not None:
            raise self.error
        return self

    def summary(self) -> dict[str, Any]:
        return {"status": self.status, "message": self.message, "t_end": self.t_end, "steps": self.steps,
                "wall_s": self.wall_s, "rtf": self.rtf}


def simulate(system: System, stop_time: float | None = None, *, algorithm: str | None = None,
             record: Iterable[str] | None = None, record_interval: float | None = None,
             csv: str | os.PathLike | None = None, observers: Iterable[Observer] = (),
             manipulators: Iterable[Manipulator] = (), raise_on_error: bool = False,
             stop: StopRequest | None = None, pool: InstancePool | None = None) -> RunResult:
    """Run ``system`` to ``stop_time`` (default: ``system.stop_time``), recording ``record`` (default every
    output) every ``record_interval`` (default the base step). A ConfigError is raised before anything runs; an
    FMU failure gives status "error" with the data recorded until then (``raise_on_error``: raise it,
    with the partial result as ``exc.result``). A KeyboardInterrupt during initialization or stepping, or
    ``stop`` set (e.g. by :func:`stop_on_sigint`), gives status "interrupted" the same way (every FMU freed,
    the rows kept; ``raise_on_error`` raises the :class:`Interrupted`). ``pool``: take instances kept by
    earlier runs from it (reset instead of instantiated) and give back those that did not fail
    (harness/engine/pool.py); default: instantiate and free every FMU."""
    if algorithm is not None and algorithm not in ALGORITHMS:
        raise ConfigError(f"algorithm {algorithm!r} is not one of {', '.join(ALGORITHMS)}")
    ex = Execution(system, algorithm=algorithm, stop=stop, pool=pool)
    recorder = ex.add_observer(Recorder(record, record_interval=record_interval, csv=csv))
    for o in observers:
        ex.add_observer(o)
    for m in manipulators:
        ex.add_manipulator(m)
    wall0 = _time.perf_counter()
    try:
        ex.setup(stop_time)
        if ex.n_steps is None:
            raise ConfigError("no stop time: give one or set system.stop_time")
        ex.initialize()
        ex.run()
    except (SimulationError, Interrupted):
        pass  # kept in ex.error: the result says what happened
    finally:
        problems = ex.terminate()
    wall = _time.perf_counter() - wall0
    t_end = ex.time
    simulated = t_end - ex.system.start_time
    err = ex.error
    if err is None and recorder.failure is not None:  # the rows could not all be written: not a result
        err = SimulationError(f"run stopped at t={t_end:.12g}: {recorder.failure}", time=t_end,
                              step=ex.step_count, call="master")
        err.__cause__ = recorder.failure
        problems = [p for p in problems if str(recorder.failure) not in p]
    message = str(err) if err is not None else "ok"
    if problems:
        message += " (cleanup: " + "; ".join(problems) + ")"
    status = "ok" if err is None else "interrupted" if isinstance(err, Interrupted) else "error"
    result = RunResult(status=status, message=message, t_end=t_end,
                       steps=ex.step_count, wall_s=wall, rtf=simulated / wall if wall > 0 else math.inf,
                       series=recorder.series if recorder.series is not None else recorder.result(),
                       rows=recorder.journal.rows if recorder.journal is not None else recorder.rows,
                       warnings=list(ex.warnings), error=err, fmu_log=ex.fmu_log)
    if err is not None:
        err.result = result
        if raise_on_error:
            raise err
    return result


