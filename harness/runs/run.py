"""Run a scenario (``flexarm run``): FMUs, system, SSP, master, recording, summary and plots.

``run_scenario(scenario, out_dir)``:

1. the catalog FMUs the scenario needs are built into a cache folder (default ``fmus/build``) when they
   are missing or stale (slave script or bundled plant/, controllers/, fmus/ sources changed since the
   build: the build manifest's sha256 sums are compared with the sources);
2. the :class:`~harness.engine.system.System` is made (:func:`build_system`): instances ``plant``, ``trajectory``,
   ``controller``, ``motors`` (added in that order, so initialization opens the plant/controller loop at the
   plant and the controller's first command sees the plant's initial state), the standard connections
   generated from the FMUs' variable names (plant -> controller and motors, trajectory -> controller,
   controller -> motors -> plant with the linear torque law of design §3.4, or controller -> plant without
   motors), then the scenario's extra or replacing connections; Gauss-Seidel order controller, motors,
   plant, trajectory (the command computed from the samples at t_k is applied from t_k, and the controller
   reads the reference at t_k); the update mode applied with ``harness.runs.update_modes.apply_update_mode``;
3. ``system.ssp`` is exported (SSP 1.0, harness/interop/ssp.py; not for ``interface = "me"``, which SSP 1.0
   cannot express), the run is made by the FMPy master (``interface = "me"``: the Model Exchange master,
   harness/engine/me.py, with the scenario's bounds as solver events, ``me_limits``) with a
   :class:`~harness.engine.Recorder` (every output of every FMU, plus the plant's disturbance inputs when
   a disturbance is set), a :class:`DivergenceMonitor` and, on a terminal, a :class:`ProgressBar`;
4. ``results.csv`` grows as rows are recorded (the recorder streams them), then ``summary.json`` (written last,
   atomically: its ``rows`` says the results.csv beside it is complete) and the plots (harness/runs/summary.py,
   harness/runs/plots.py). Every file is written complete or not at all (harness/engine/files.py); one that
   cannot be written raises an OutputError naming it (``flexarm`` exit code 3).

A scenario with variants runs each in its own subfolder, one after the other, then writes a combined
``summary.json`` (every key, as a mapping variant -> value) and ``comparison.png``.

The step-load disturbance drives the plant's ``disturbance[j]`` inputs, which no connection feeds: from
t = 0 as their start values (part of the system, so ``system.ssp`` carries it), from a later time through a
:class:`~harness.engine.SetAt` manipulator (then system.ssp holds the start values 0 only; the summary says so).

Status: ``ok``; ``diverged`` when the monitor finds a non-finite value or a bound exceeded, or an FMU
rejects a step because its state became non-finite or its integration failed (the time is in the message);
``error`` for any other FMU failure; ``interrupted`` when the run was stopped by a terminating signal
(SIGINT, SIGTERM, SIGHUP, SIGQUIT, which :func:`run_one` turns into a stop at the next communication step,
harness/engine/signals.py; summary.json names it as ``signal``) or a KeyboardInterrupt in the master's loop.
The files are written in every case, with every row recorded. ``run_scenario`` then raises
:class:`RunInterrupted` (a KeyboardInterrupt: a sweep or reproduction over runs stops as on any Ctrl-C;
``flexarm run`` prints one line and exits 128 + the signal's number).

The output folder: ``run_scenario`` owns it while it runs (harness/runs/outputs.py: a lock file with the
pid; a second run there is refused), moves what an earlier run wrote there aside first (put back if the new
run is refused before its first step), and removes the folders it made if it fails before writing.

Bad input is refused before any step: parameter and start values outside the ``min``/``max`` their FMU
declares are a ConfigError of :func:`build_system` naming the value and where it came from (scenario file
or ``--set``); an FMU that still refuses its configuration (fmi2Instantiate to fmi2ExitInitializationMode,
before the first doStep: e.g. a value it checks itself) makes :func:`run_one` raise a ConfigError carrying
the FMU's message, and leaves no output behind (not even the system.ssp written before the run).
"""
from __future__ import annotations

import contextlib
import os
import signal
from pathlib import Path
from typing import Any, Iterable, Mapping

from harness.engine.errors import ConfigError, SimulationError
from harness.engine.execution import RunResult, simulate
from harness.engine.files import OutputError
from harness.engine.me import simulate_me
from harness.engine.signals import StopRequest, signal_name, stop_on_signals
from harness.engine.observers import Observer, ProgressBar, want_progress
from harness.engine.pool import InstancePool, reuse_enabled, shared_pool
from harness.interop.ssp import export_ssp
from harness.interop.thirdparty import UnsupportedByMaster, simulate_with

from . import plots as plotting
from . import summary as summaries_mod
from .assembly import Prepared, build_system
from .monitor import DivergenceMonitor, classify, me_limits
from .outputs import own_folder, set_aside
from .scenarios import Scenario, ScenarioError, load_scenario

__all__ = ["run_scenario", "run_one", "RunInterrupted", "MASTERS", "summary_lines", "fmt"]

MASTERS = ("fmpy", "libcosim", "ecos")
"""Masters ``run`` can use: ours (FMPy) and the third-party ones of harness/interop/thirdparty.py."""


class RunInterrupted(KeyboardInterrupt):
    """``run_scenario`` was interrupted; the files of what ran are written. ``summary`` (status
    "interrupted") is the one written to ``out_dir``/summary.json, ``time`` where the run stopped,
    ``signum`` the signal that stopped it (None: a KeyboardInterrupt in the loop; exit code 130)."""

    def __init__(self, summary: Mapping[str, Any], out_dir: str | os.PathLike, time: float | None,
                 variant: str | None = None, signum: int | None = None):
        self.summary, self.out_dir, self.time, self.variant = dict(summary), Path(out_dir), time, variant
        self.signum = signum
        when = "" if time is None else f" at t = {time:.6g} s"
        which = "" if variant is None else f" (variant {variant})"
        by = "" if signum is None or signum == signal.SIGINT else f" by {signal_name(signum)}"
        super().__init__(f"interrupted{by}{when}{which}; results in {self.out_dir}")

    def __reduce__(self):  # sweep workers send it back to the parent process
        return type(self), (self.summary, str(self.out_dir), self.time, self.variant, self.signum)


def _signum(summary: Mapping[str, Any]) -> int | None:
    name = summary.get("signal")
    return int(signal.Signals[name]) if isinstance(name, str) and name in signal.Signals.__members__ else None


# ------------------------------------------------------------------------------------------------ running
def run_one(prepared: Prepared, out_dir: str | os.PathLike, *, quiet: bool = True, write_csv: bool = True,
            write_ssp: bool = True, plots: bool = True, progress_label: str | None = None,
            master: str = "fmpy", pool: InstancePool | None = None) -> dict[str, Any]:
    """Run one prepared system into ``out_dir``; returns the summary (also written as summary.json).

    With the fmpy master, rows reach results.csv as they are recorded, and SIGINT, SIGTERM, SIGHUP or
    SIGQUIT during the run stop it at the next communication step with status "interrupted" (a second
    signal acts at once); the files are written as for any status. An FMU refusing its configuration before
    the first step raises a ConfigError and writes nothing. An output that cannot be written raises
    :class:`~harness.engine.files.OutputError` naming it, once what can be written is. ``pool``: reuse FMU
    instances kept by earlier runs and keep this run's (harness/engine/pool.py; fmpy master).

    The folder is not owned or cleared here (``run_scenario`` does both): files of an earlier run that
    this one does not write stay."""
    sc = prepared.scenario
    out = Path(out_dir)
    files = []
    stop = StopRequest()
    # Only our master checks the stop request between steps; a third-party one keeps Ctrl-C as it is.
    signals = stop_on_signals(stop) if master == "fmpy" else contextlib.nullcontext()
    write_ssp = write_ssp and prepared.system.interface == "cs"  # SSP 1.0 carries FMI 2.0 co-simulation only
    # rows stream to results.csv from our co-simulation master (the ME master writes them at the end)
    csv = out / "results.csv" if write_csv and master == "fmpy" and prepared.system.interface == "cs" else None
    with signals:
        if write_ssp:
            export_ssp(prepared.system, out / "system.ssp")
            files.append("system.ssp")
        try:
            result = _simulate(prepared, master, quiet, progress_label, stop, pool, csv)
            _refused_before_the_first_step(result, sc.where)
        except ConfigError as exc:
            for name in ("system.ssp", "results.csv"):  # the system cannot run: leave no run output behind
                (out / name).unlink(missing_ok=True)
            exc.nothing_run = True
            raise
        summary = _write_outputs(prepared, result, out, files, write_csv=write_csv, plots=plots,
                                 streamed=csv is not None)
    failure = getattr(result.error, "__cause__", None)
    if isinstance(failure, OutputError):  # results.csv could not be written: say which file, exit 3
        raise failure
    return summary


def _simulate(prepared: Prepared, master: str, quiet: bool, progress_label: str | None,
              stop: StopRequest, pool: InstancePool | None, csv: Path | None) -> RunResult:
    sc = prepared.scenario
    observers: list[Observer] = [DivergenceMonitor(prepared)]
    if want_progress(quiet):
        observers.append(ProgressBar(sc.n_steps, progress_label or sc.label))
    if prepared.system.interface == "me":
        if master != "fmpy":
            raise UnsupportedByMaster(master, "an FMI 3.0 Model Exchange system runs on flexarm's own master only "
                                              "(libcosim and Ecos run co-simulation FMUs): use --set interface=cs")
        return simulate_me(prepared.system, sc.duration, record=prepared.record, record_interval=sc.record_interval,
                           observers=observers, manipulators=prepared.manipulators, stop=stop,
                           method=sc.solver.method, rtol=sc.solver.rtol, atol=sc.solver.atol_value,
                           limits=me_limits(prepared))
    if master == "fmpy":
        return simulate(prepared.system, sc.duration, record=prepared.record, record_interval=sc.record_interval,
                        observers=observers, manipulators=prepared.manipulators, stop=stop, pool=pool, csv=csv)
    if prepared.manipulators:
        raise UnsupportedByMaster(master, "a step load after t = 0 is applied by the fmpy master (SetAt)")
    return simulate_with(prepared.system, master, sc.duration, record=prepared.record, record_interval=sc.record_interval)


def _refused_before_the_first_step(result: RunResult, where: str) -> None:
    """An FMU that fails before its first doStep (instantiation, setup, initialization) almost always
    refused a value it was given: bad input, reported as a ConfigError carrying the FMU's own message (which
    names the variable), not as a run that failed. Nothing ran, so there are no results to keep."""
    err = result.error
    if isinstance(err, SimulationError) and err.phase in ("setup", "initialization"):
        raise ConfigError(f"{where}: the system cannot be initialized, nothing was run: {err}") from err


def _write_outputs(prepared: Prepared, result: RunResult, out: Path, files: list[str], *, write_csv: bool,
                   plots: bool, streamed: bool) -> dict[str, Any]:
    """results.csv (unless the recorder streamed it), the plots and summary.json of a run (whatever its
    status); returns the summary. summary.json is written last of the data, atomically: it says the
    results.csv beside it is complete (``rows``)."""
    status, message = classify(result)
    series = result.series
    csv = out / "results.csv"
    if write_csv and series is not None and not streamed:
        series.to_csv(csv)
    if write_csv and csv.is_file():
        files.append("results.csv")
    summary = summaries_mod.summarize(prepared, series, result, status, message,
                                      csv=csv if write_csv and csv.is_file() else None)
    summary["files"] = sorted(files + ["summary.json"])
    summaries_mod.write_summary(summary, out / "summary.json")  # before the plots (seconds): a Ctrl-C there keeps it
    if plots and series is not None and len(series) > 0:
        files += plotting.plot_run(prepared, series, out)
        summary["files"] = sorted(files + ["summary.json"])
        summaries_mod.write_summary(summary, out / "summary.json")
    return summary


def run_scenario(scenario: Scenario | str | os.PathLike, out_dir: str | os.PathLike, master: str = "fmpy", *,
                 quiet: bool = False, build_dir: str | os.PathLike | None = None, sets: Iterable[str] = (),
                 write_csv: bool = True, write_ssp: bool = True, plots: bool = True, log=None,
                 reuse_instances: bool | None = None) -> dict[str, Any]:
    """Run a scenario (with every variant) into ``out_dir``; returns the summary written to summary.json.

    ``master``: ``"fmpy"`` (ours), ``"libcosim"`` or ``"ecos"`` (harness/interop/thirdparty.py: the exported system
    run by that tool; Jacobi only, and modes a tool cannot express raise a clear error). ``quiet``: no progress bar (there is none anyway when stderr is
    not a terminal). ``build_dir``: the FMU cache (default fmus/build). ``log``: a callable for one-line
    messages (FMU builds), default: none. ``reuse_instances``: run on FMU instances kept from this
    process's earlier runs, and keep this run's for the next (harness/engine/pool.py: ``fmi2Reset`` instead of
    free + instantiate; the results are the same bytes); default: yes unless ``FLEXARM_REUSE_INSTANCES=0``.

    Every check and FMU build comes before ``out_dir`` is made. Then the run owns ``out_dir``
    (harness/runs/outputs.py: a second process writing there is refused with
    :class:`~harness.runs.outputs.FolderInUse`), removes what an earlier run of the scenario wrote there,
    and runs. If it fails before writing anything, the folders it made are removed again.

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
    with own_folder(out):
        aside = set_aside(out, sc.name, [p.scenario.variant for p in prepared if p.scenario.variant])
        try:
            if not sc.variants:
                summary = run_one(prepared[0], out, quiet=quiet, write_csv=write_csv, write_ssp=write_ssp,
                                  plots=plots, master=master, pool=pool)
                if summary["status"] == "interrupted":
                    raise RunInterrupted(summary, out, summary.get("t_end"), signum=_signum(summary))
                return summary
            return _run_variants(sc, prepared, out, quiet=quiet, write_csv=write_csv, write_ssp=write_ssp,
                                 plots=plots, master=master, pool=pool)
        except ConfigError as exc:
            if getattr(exc, "nothing_run", False):  # refused before its first step: the earlier run stays
                aside.restore()
            raise
        finally:
            aside.discard()


def _run_variants(sc: Scenario, prepared: list[Prepared], out: Path, *, plots: bool, **kwargs) -> dict[str, Any]:
    """Each variant in its own subfolder, one after the other (an interruption stops the scenario), then the
    combined summary.json and comparison.png."""
    summaries = {}
    for k, p in enumerate(prepared):
        v = p.scenario.variant
        (out / v).mkdir(exist_ok=True)
        try:
            summaries[v] = run_one(p, out / v, plots=plots, progress_label=f"{sc.name} {v}", **kwargs)
        except ConfigError as exc:
            exc.nothing_run = k == 0  # a later variant's refusal: the earlier variants' new files stay
            if k == 0:
                with contextlib.suppress(OSError):
                    (out / v).rmdir()
            raise
        if summaries[v]["status"] == "interrupted":
            break  # a signal stops the scenario, not only the variant running
    summary = summaries_mod.combine(sc, summaries)
    files = []
    if plots:
        files = plotting.plot_comparison([p for p in prepared if p.scenario.variant in summaries], out)
    summary["files"] = sorted(files + ["summary.json"]) + [f"{v}/" for v in summaries]
    summaries_mod.write_summary(summary, out / "summary.json")
    last = list(summaries)[-1]
    if summaries[last]["status"] == "interrupted":
        raise RunInterrupted(summary, out, summaries[last].get("t_end"), last, signum=_signum(summaries[last]))
    return summary


# ------------------------------------------------------------------------------------------------ reporting
def fmt(values, digits: int = 3) -> str:
    """A summary value for a one-line report: numbers to ``digits`` significant digits, lists in brackets,
    mappings (variants) as ``name: value; ...``, None as ``-``."""
    if values is None:
        return "-"
    if isinstance(values, dict):
        return "; ".join(f"{k}: {fmt(v, digits)}" for k, v in values.items())
    if isinstance(values, (list, tuple)):
        return "[" + ", ".join("-" if v is None else f"{v:.{digits}g}" for v in values) + "]"
    return f"{values:.{digits}g}" if isinstance(values, float) else str(values)


def summary_lines(name: str, summary: Mapping[str, Any], out: str | os.PathLike) -> list[str]:
    """What ``flexarm run`` prints about a finished run: status, times, the main metrics, the files."""
    status = summary["status"]
    lines = [f"{name}: {status}" + ("" if status == "ok" else f" ({summary['message']})"),
             f"  t_end = {fmt(summary.get('t_end'), 6)} s, wall {fmt(summary.get('wall_s'))} s, "
             f"rtf {fmt(summary.get('rtf'))}",
             f"  max tracking error (deg): {fmt(summary.get('max_tracking_error_deg'))}"]
    if summary.get("estimation_stop_time_s") is not None or "final_estimate_error" in summary:
        lines.append(f"  estimation stopped at (s): {fmt(summary.get('estimation_stop_time_s'))}, trace R there: "
                     f"{fmt(summary.get('trace_R_at_stop'))}")
    lines.append(f"  wrote {out}/: {', '.join(summary.get('files', []))}")
    return lines
