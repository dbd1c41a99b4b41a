"""Parameter sweeps (``flexarm sweep``): one scenario run per value, in parallel processes.

``sweep(scenario, param, values, jobs, out_dir)`` applies ``--set param=value`` for each value (so
``param`` is any override key: ``update_interval``, ``controller.Kp``, ``plant.payload_mass``...), checks
every point and builds the FMUs once in the calling process, then runs the points in supervised worker
processes (harness/runs/workers.py ``WorkerPool``; spawn start method: each worker is a fresh Python, so FMU
module names never clash), ``jobs`` at a time. Each run is deterministic (fixed steps, no randomness) and
the rows keep the order of ``values`` whatever order the processes finish in, so the table does not depend
on ``jobs``.

Outputs in ``out_dir`` (owned by the sweep while it runs, harness/runs/outputs.py): ``sweep.csv`` (one row
per value, and per variant for scenarios with variants: the value, status, t_end, wall_s, rtf and the
summary metrics flattened per joint/coordinate/motor), ``sweep.png`` (max tracking error per joint against
the value; diverged points marked) and, per value, ``points/<NN>_<param>=<value>/`` with that run's
summary.json and results.csv.

Faults: a worker process that dies (killed, out of memory, a crash inside an FMU) makes its point a row
with status ``error`` naming how it died, and the sweep goes on. sweep.csv is rewritten (atomically) each
time a point finishes, so it always holds every finished point. A terminating signal (Ctrl-C, SIGTERM,
SIGHUP, SIGQUIT) cancels the points not started at once, stops the running ones at their next step
(status ``interrupted``, their rows kept), writes sweep.csv and raises :class:`SweepInterrupted`.
``resume=True`` (``flexarm sweep ... --resume``) keeps every point whose folder holds a summary.json of
the same overrides that did not end interrupted, and runs only the others; without it, a sweep into a
folder clears what an earlier sweep of the scenario left there.

``executor="dask"`` with ``scheduler="ADDRESS"`` (``tcp://host:port``) sends the points to an existing Dask
distributed cluster instead (optional extra ``dask``: ``pip install "dask[distributed]"``): the FMUs are still
built once here, each point is one ``client.submit`` of the same task a local process runs (so the workers
must see the same ``out_dir`` and ``build_dir``, e.g. a shared file system, and have flexarm installed),
and the rows keep the order of ``values``; the table is the one a local run gives (apart from wall_s/rtf).
"""
from __future__ import annotations

import contextlib
import csv
import io
import json
import math
import os
import re
import shutil
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import numpy as np

from harness.engine.files import write_atomic
from harness.engine.signals import StopRequest, signal_name, stop_on_signals

from .assembly import build_system
from .outputs import clear_outputs, own_folder
from .plots import figure, save
from .run import RunInterrupted, run_scenario
from .scenarios import Scenario, ScenarioError, load_scenario, parse_value
from .workers import WorkerPool

__all__ = ["sweep", "split_values", "SweepPoint", "SweepInterrupted", "EXECUTORS"]

EXECUTORS = ("local", "dask")


def split_values(text: str) -> list[str]:
    """``"1,2,[3, 4]"`` -> ["1", "2", "[3, 4]"]: commas inside brackets or quotes do not split."""
    out, cur, depth, quote = [], "", 0, None
    for ch in text:
        if quote:
            cur += ch
            if ch == quote:
                quote = None
            continue
        if ch in "\"'":
            quote = ch
        elif ch == "[":
            depth += 1
        elif ch == "]":
            depth -= 1
        if ch == "," and depth == 0:
            out.append(cur.strip())
            cur = ""
        else:
            cur += ch
    out.append(cur.strip())
    if any(not v for v in out):
        raise ScenarioError(f"--values {text!r}: empty value in the list")
    return out


class SweepPoint:
    def __init__(self, index: int, text: str, value: Any, folder: str):
        self.index, self.text, self.value, self.folder = index, text, value, folder


def _folder_name(index: int, param: str, text: str) -> str:
    safe = re.sub(r"[^A-Za-z0-9._=+-]+", "_", f"{param}={text}").strip("_")
    return f"{index:02d}_{safe}"[:80]


class SweepInterrupted(KeyboardInterrupt):
    """A signal stopped the sweep; sweep.csv holds the points that finished (and those interrupted)."""

    def __init__(self, out_dir: str | os.PathLike, signum: int | None, finished: int, total: int):
        self.out_dir, self.signum, self.finished, self.total = Path(out_dir), signum, finished, total
        by = "" if signum is None else f" by {signal_name(signum)}"
        super().__init__(f"sweep interrupted{by}: {finished} of {total} points finished; rows in "
                         f"{self.out_dir / 'sweep.csv'} (--resume runs the others)")

    def __reduce__(self):
        return type(self), (str(self.out_dir), self.signum, self.finished, self.total)


def _run_point(args) -> dict:
    scenario_ref, sets, out_dir, build_dir = args
    try:
        return run_scenario(scenario_ref, out_dir, quiet=True, build_dir=build_dir, sets=sets, write_ssp=False,
                            plots=False)
    except RunInterrupted as exc:  # stopped by a signal: its files are written, its row says interrupted
        return {**exc.summary, "_interrupted": exc.signum or 0}
    except Exception as exc:  # a point that cannot run is a row with status error, not a lost sweep
        return {"status": "error", "message": f"{type(exc).__name__}: {exc}"}


def _finished(folder: Path, sets: Sequence[str]) -> dict | None:
    """The summary of a point an earlier sweep finished with the same overrides (None: run it)."""
    try:
        s = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if not isinstance(s, dict) or s.get("status") in (None, "interrupted"):
        return None
    got = s.get("sets")
    if isinstance(got, dict):  # variants: every variant carries the same sets
        got = next(iter(got.values()), None)
    return s if list(got or []) == list(sets) else None


def _clear_points(out: Path, scenario: str, folders: Iterable[str]) -> None:
    """Remove the point folders of an earlier sweep of ``scenario`` into ``out`` (and this sweep's names)."""
    points = out / "points"
    if not points.is_dir():
        return
    mine = set(folders)
    for p in points.iterdir():
        if not p.is_dir() or p.is_symlink() or not re.match(r"^\d{2,}_", p.name):
            continue
        try:
            of_scenario = json.loads((p / "summary.json").read_text(encoding="utf-8")).get("scenario") == scenario
        except (OSError, ValueError, AttributeError):
            of_scenario = False
        if p.name in mine or of_scenario:
            shutil.rmtree(p, ignore_errors=True)
    with contextlib.suppress(OSError):
        points.rmdir()


def _flatten(summary: dict, prefix: str = "") -> dict[str, Any]:
    keep = ("status", "t_end", "wall_s", "rtf", "rms_tracking_error_deg", "max_tracking_error_deg",
            "max_deflection", "max_voltage_V", "max_torque", "estimation_stop_time_s", "trace_R_at_stop",
            "final_trace_R", "final_estimate_error_norm", "max_tip_line_deviation_m", "message")
    row: dict[str, Any] = {}
    for k in keep:
        if k not in summary:
            continue
        v = summary[k]
        if isinstance(v, list):
            for i, x in enumerate(v):
                row[f"{k}[{i + 1}]"] = x
        else:
            row[k] = v
    return row


def _check_executor(executor: str, scheduler: str | None) -> None:
    if executor not in EXECUTORS:
        raise ScenarioError(f"--executor must be one of {', '.join(EXECUTORS)}, got {executor!r}")
    if executor == "dask":
        if not scheduler:
            raise ScenarioError("--executor dask needs --scheduler ADDRESS (e.g. tcp://127.0.0.1:8786)")
        try:
            import distributed  # noqa: F401  (the optional extra: checked before anything runs)
        except ImportError:
            raise ScenarioError('--executor dask needs the optional extra: pip install "dask[distributed]"') from None
    elif scheduler:
        raise ScenarioError("--scheduler is only used with --executor dask")


def _values(values: Sequence[str] | str, jobs) -> list[str]:
    texts = split_values(values) if isinstance(values, str) else [str(v) for v in values]
    if not texts:
        raise ScenarioError("--values: give at least one value")
    if len(set(texts)) != len(texts):
        raise ScenarioError(f"--values: a value is given twice ({', '.join(texts)})")
    if jobs is not None and (isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1):
        raise ScenarioError(f"--jobs must be an integer >= 1, got {jobs!r}")
    return texts


def _points(base: Scenario, param: str, texts: list[str], sets: Iterable[str], out: Path, build_dir):
    """(points, tasks): every value checked (parameter names against the FMUs, which are built here, once)
    before anything runs."""
    parsed = []
    for text in texts:
        try:
            value = parse_value(text)
        except ScenarioError as exc:
            raise ScenarioError(f"--values: {exc}") from None
        parsed.append((text, value, base.with_sets({param: value})))
    ref = str(base.path) if base.path is not None else base.name
    points, tasks = [], []
    for i, (text, value, sc) in enumerate(parsed):
        for part in sc.resolved_variants():
            build_system(part, build_dir)
        folder = _folder_name(i, param, text)
        points.append(SweepPoint(i, text, value, folder))
        tasks.append((ref, list(sets) + [f"{param}={text}"], str(out / "points" / folder),
                      None if build_dir is None else str(build_dir)))
    return points, tasks


def _run_points(points, tasks, todo: list[int], jobs, executor, scheduler, stop: StopRequest, on_result) -> None:
    """Run the points ``todo`` (indices) on a Dask cluster, here one by one, or in local worker processes;
    ``on_result(index, summary)`` as each finishes. Stops early when ``stop`` is set."""
    if executor == "dask":
        return _run_dask(scheduler, [points[i] for i in todo], [tasks[i] for i in todo], stop,
                         lambda k, s: on_result(todo[k], s))
    jobs = jobs or min(len(todo), os.cpu_count() or 1)
    if jobs == 1 or len(todo) == 1:
        for i in todo:
            if stop.is_set():
                return
            s = _run_point(tasks[i])
            on_result(i, s)
            if "_interrupted" in s:  # the run took the signal: the sweep stops with it
                stop.set("interrupted", s["_interrupted"] or None)
                return
        return
    for k, kind, value in WorkerPool(min(jobs, len(todo))).run(_run_point, [tasks[i] for i in todo], stop):
        if kind == "ok":
            s = value
        else:  # the worker died, or the task raised outside the run: the point failed, the sweep goes on
            s = {"status": "interrupted" if kind == "interrupted" else "error", "message": value}
        on_result(todo[k], s)


def _rows(points, summaries, param: str) -> list[dict[str, Any]]:
    """One row per point, and per variant for scenarios with variants."""
    rows: list[dict[str, Any]] = []
    for p, s in zip(points, summaries):
        if s is None:  # not run (yet)
            continue
        variants = s.get("variants")
        if variants:
            for v in variants:
                sub = {k: (val.get(v) if isinstance(val, dict) else val) for k, val in s.items()}
                rows.append({param: p.text, "variant": v, **_flatten(sub)})
        else:
            rows.append({param: p.text, **_flatten(s)})
    return rows


def sweep(scenario: Scenario | str | os.PathLike, param: str, values: Sequence[str] | str, jobs: int | None = None,
          out_dir: str | os.PathLike = "sweep", *, build_dir: str | os.PathLike | None = None,
          sets: Iterable[str] = (), progress: Callable[[str, dict], None] | None = None,
          executor: str = "local", scheduler: str | None = None, resume: bool = False) -> list[dict[str, Any]]:
    """Run ``scenario`` once per value of ``param``; write sweep.csv and sweep.png; return the rows.

    ``values``: strings as on the command line (each parsed as a --set value) or one comma-separated
    string. ``sets``: further overrides applied to every point. ``progress(value_text, summary)`` is
    called in the parent as each point finishes. ``executor``: ``"local"`` (processes here, ``jobs`` at a
    time) or ``"dask"`` (the cluster at ``scheduler``; ``jobs`` is ignored). ``resume``: keep the points an
    earlier sweep into ``out_dir`` finished (see the module docstring). A signal raises
    :class:`SweepInterrupted` once sweep.csv holds every point that finished."""
    _check_executor(executor, scheduler)
    base = load_scenario(scenario, sets)
    texts = _values(values, jobs)
    out = Path(out_dir)
    points, tasks = _points(base, param, texts, sets, out, build_dir)
    summaries: list[dict | None] = [None] * len(points)
    with own_folder(out):
        if resume:
            for i, t in enumerate(tasks):
                summaries[i] = _finished(Path(t[2]), t[1])
        else:
            clear_outputs(out, base.name)
            _clear_points(out, base.name, [p.folder for p in points])
        todo = [i for i, s in enumerate(summaries) if s is None]

        def finished(i: int, s: dict) -> None:
            summaries[i] = s
            _write_csv(_rows(points, summaries, param), out / "sweep.csv")
            if progress:
                progress(points[i].text, s)

        stop = StopRequest()
        with stop_on_signals(stop):
            if todo:
                _run_points(points, tasks, todo, jobs, executor, scheduler, stop, finished)
            rows = _rows(points, summaries, param)
            _write_csv(rows, out / "sweep.csv")
            if rows:
                _plot(rows, param, base, out / "sweep.png")
        if stop.is_set():
            done = sum(1 for s in summaries if s is not None and s.get("status") != "interrupted")
            raise SweepInterrupted(out, stop.signum, done, len(points))
    return rows


def _run_dask(scheduler: str, points: list[SweepPoint], tasks: list, stop: StopRequest, on_result) -> None:
    """Run the tasks on the Dask cluster at ``scheduler``; ``on_result(k, summary)`` per task, in task order."""
    from distributed import Client

    try:
        client = Client(scheduler, timeout=30, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise ScenarioError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({exc})") from None
    try:
        futures = [client.submit(_run_point, t, pure=False, key=f"flexarm-sweep-{os.getpid()}-{i}-{p.folder}")
                   for i, (p, t) in enumerate(zip(points, tasks))]
        for k, f in enumerate(futures):
            if stop.is_set():
                client.cancel(futures[k:])
                return
            try:
                s = f.result()
            except Exception as exc:  # a worker lost or a task that cannot be sent: a row with status error
                s = {"status": "error", "message": f"dask: {type(exc).__name__}: {exc}"}
            on_result(k, s)
    finally:
        client.close()


def _write_csv(rows: list[dict], path: Path) -> None:
    """sweep.csv, complete or not at all (rewritten as each point finishes)."""
    cols: list[str] = []
    for r in rows:
        cols += [k for k in r if k not in cols]
    if "message" in cols:  # last: it may be long
        cols.remove("message")
        cols.append("message")
    text = io.StringIO(newline="")
    w = csv.DictWriter(text, fieldnames=cols)
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in cols})
    write_atomic(path, text.getvalue())


def _joint_columns(rows: list[dict], base: str) -> list[str]:
    """``base[1]``, ``base[2]``... present in the rows, in joint order."""
    return sorted({k for r in rows for k in r if k.startswith(base + "[")}, key=lambda k: int(k.split("[")[1][:-1]))


def _numbers(rows: list[dict], col: str) -> np.ndarray:
    return np.array([np.nan if r.get(col) in (None, "") else float(r[col]) for r in rows])


def _x_axis(rows: list[dict], param: str) -> tuple[bool, list[str], Callable[[dict], float]]:
    """(numeric values?, the distinct value texts, row -> x): numbers where every value is one, else the
    position of its text."""
    try:
        numeric = all(math.isfinite(float(r[param])) for r in rows)
    except (TypeError, ValueError):
        numeric = False
    labels = list(dict.fromkeys(r[param] for r in rows))
    pos = {lab: i for i, lab in enumerate(labels)}
    return numeric, labels, (lambda r: float(r[param])) if numeric else (lambda r: pos[r[param]])


def _mark_failures(ax, sel: list[dict], x: np.ndarray) -> None:
    """A red line labelled with the status at every point that did not end ok."""
    for i, r in enumerate(sel):
        if r.get("status") != "ok":
            ax.axvline(x[i], color="r", ls=":", lw=0.8)
            ax.annotate(str(r.get("status", "?")), (x[i], 0.98), xycoords=("data", "axes fraction"),
                        rotation=90, va="top", ha="right", fontsize=7, color="r")


def _plot_extra(ax, extra: str, sel: list[dict], x: np.ndarray, tag: str) -> None:
    """The second panel: the peak voltage over the motors, or the final estimate error."""
    if extra == "max_voltage_V":
        ycols = _joint_columns(sel, "max_voltage_V")
        y = np.column_stack([_numbers(sel, c) for c in ycols]) if ycols else np.zeros((len(sel), 0))
        ax.plot(x, np.nanmax(y, axis=1) if y.size else x * np.nan, marker="o", ms=4, label=f"{tag}max over motors")
        ax.set_ylabel("max |voltage| (V)")
    else:
        ax.plot(x, _numbers(sel, extra), marker="o", ms=4, label=tag or None)
        ax.set_ylabel("final |a_hat - a|")


def _plot(rows: list[dict], param: str, scenario: Scenario, path: Path) -> None:
    """sweep.png: max tracking error per joint against the value (diverged points marked), and the peak
    voltage or the final estimate error below."""
    numeric, labels, x_of = _x_axis(rows, param)
    cols = _joint_columns(rows, "max_tracking_error_deg")
    extra = "final_estimate_error_norm" if any(r.get("final_estimate_error_norm") is not None for r in rows) else \
        "max_voltage_V" if any(k.startswith("max_voltage_V[") for r in rows for k in r) else None
    fig, axes = figure(2 if extra else 1, cols=1, size=(6.5, 3.0), sharex=True)
    markers = "os^vD<>"
    for vi, var in enumerate(dict.fromkeys(r.get("variant") for r in rows)):
        sel = [r for r in rows if r.get("variant") == var]
        x = np.array([x_of(r) for r in sel])
        tag = f"{var} " if var else ""
        for c in cols:
            axes[0].plot(x, _numbers(sel, c), marker=markers[vi % len(markers)], ms=4,
                         label=f"{tag}joint {c.split('[')[1][:-1]}")
        _mark_failures(axes[0], sel, x)
        if extra:
            _plot_extra(axes[1], extra, sel, x, tag)
    axes[0].set_ylabel("max tracking error (deg)")
    if cols and all(float(r[c]) > 0 for r in rows for c in cols if r.get(c) not in (None, "")):
        axes[0].set_yscale("log")
    axes[0].legend(fontsize=6, ncol=2)
    xs = [x_of(r) for r in rows]
    for ax in axes:
        ax.grid(alpha=0.3)
        if numeric and len(rows) > 2 and min(xs) > 0 and max(xs) / min(xs) > 20:
            ax.set_xscale("log")
    if not numeric:
        axes[-1].set_xticks(range(len(labels)))
        axes[-1].set_xticklabels(labels, rotation=30, fontsize=7)
    axes[-1].set_xlabel(param)
    fig.suptitle(f"sweep of {scenario.name} over {param}", fontsize=9)
    save(fig, path)
