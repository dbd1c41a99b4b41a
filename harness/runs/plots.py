"""Plots of a run (matplotlib, Agg backend; PNG files beside results.csv).

``plot_run`` writes, as the run's data allow:

* ``tracking.png``: per joint, theta and theta_ref (deg, top) and the error theta - theta_ref (deg, bottom);
* ``deflection.png``: the vibratory coordinates beta (mm for link springs and modes, deg for joint springs);
* ``voltage.png``: the armature voltages the controller sends (V), robots with motors;
* ``torque.png``: the generalized torques u the controller asks for (N m);
* ``estimates.png``: adaptive runs: the 10 payload parameters (estimate and true value) and trace(R);
* ``tip_path.png``: two-link arms: the tool-point path and the task line y = 0.268 x + 0.5.

``plot_comparison`` (scenarios with variants) writes ``comparison.png`` (joint errors of every variant)
and, for the two-link arms, ``tip_path.png`` with every variant's path.
"""
from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Sequence

import numpy as np

from fmus.catalog import task_line
from harness.engine.files import atomic_file
from harness.engine.timeseries import TimeSeries

from .summary import true_payload

__all__ = ["plot_run", "plot_comparison", "figure", "save"]

_A_NAMES = ["m", "m r_x", "m r_y", "m r_z", "I_pxx", "I_pxy", "I_pxz", "I_pyy", "I_pyz", "I_pzz"]


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def figure(n_panels: int, *, cols: int | None = None, size=(3.6, 2.4), sharex=True):
    """A figure with ``n_panels`` axes in a grid (returns fig, flat list of axes)."""
    plt = _plt()
    cols = cols or (1 if n_panels <= 2 else 2 if n_panels <= 8 else 3)
    rows = int(math.ceil(n_panels / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(size[0] * cols, size[1] * rows), sharex=sharex, squeeze=False)
    flat = list(axes.ravel())
    for ax in flat[n_panels:]:
        ax.set_visible(False)
    return fig, flat[:n_panels]


def save(fig, path: str | os.PathLike) -> str:
    """Write the figure as PNG, complete or not at all (harness/engine/files.py); returns the file name."""
    try:
        fig.tight_layout()
        with atomic_file(path) as f:
            fig.savefig(f, dpi=110, format="png")
    finally:
        _plt().close(fig)
    return Path(path).name


def _finish(fig, axes, suptitle: str, path: Path) -> str:
    """Time axes labelled on the bottom row, the title, the PNG written; returns its name."""
    for ax in axes[-2:]:
        ax.set_xlabel("time (s)")
    fig.suptitle(suptitle, fontsize=9)
    return save(fig, path)


def _title(prepared) -> str:
    sc = prepared.scenario
    return sc.name if sc.variant is None else f"{sc.name} ({sc.label})"


def _deg(prepared, j: int) -> float:
    return 180.0 / math.pi if prepared.theta_units[j] == "rad" else 1.0


def _beta_scale(unit: str) -> tuple[float, str]:
    return (1e3, "mm") if unit == "m" else (180.0 / math.pi, "deg")


def _plot_tracking(prepared, s, out: Path, title: str) -> list[str]:
    """tracking.png: per joint, theta and theta_ref (deg) and the error theta - theta_ref."""
    t = s.times
    nt = prepared.n_theta
    files: list[str] = []
    ref = [f"trajectory.theta_ref[{j + 1}]" for j in range(nt)]
    fig, axes = figure(2 * nt if nt <= 3 else nt, cols=2 if nt > 1 else 1)
    if nt <= 3:
        for j in range(nt):
            k = _deg(prepared, j)
            a1, a2 = axes[2 * j], axes[2 * j + 1]
            a1.plot(t, s[f"plant.theta[{j + 1}]"] * k, label="theta")
            if ref[j] in s:
                a1.plot(t, s[ref[j]] * k, "--", label="theta_ref")
                a2.plot(t, (s[f"plant.theta[{j + 1}]"] - s[ref[j]]) * k, color="C3")
            a1.set_ylabel(f"joint {j + 1} (deg)")
            a2.set_ylabel(f"error {j + 1} (deg)")
            a1.legend(fontsize=7)
            a1.grid(alpha=0.3), a2.grid(alpha=0.3)
    else:
        for j in range(nt):
            k = _deg(prepared, j)
            ax = axes[j]
            if ref[j] in s:
                ax.plot(t, (s[f"plant.theta[{j + 1}]"] - s[ref[j]]) * k, color="C3")
                ax.set_ylabel(f"error {j + 1} (deg)")
            else:
                ax.plot(t, s[f"plant.theta[{j + 1}]"] * k)
                ax.set_ylabel(f"joint {j + 1} (deg)")
            ax.grid(alpha=0.3)
    files.append(_finish(fig, axes, f"{title}: tracking (theta - theta_ref)", out / "tracking.png"))
    return files


def _plot_deflections(prepared, s, out: Path, title: str) -> list[str]:
    """deflection.png: the vibratory coordinates (mm for link springs and modes, deg for joint springs)."""
    t = s.times
    nb = prepared.n_beta
    files: list[str] = []
    if not nb:
        return files
    fig, axes = figure(nb)
    for i in range(nb):
        k, unit = _beta_scale(prepared.beta_units[i])
        axes[i].plot(t, s[f"plant.beta[{i + 1}]"] * k, color="C2")
        label = prepared.beta_labels[i] if i < len(prepared.beta_labels) else f"beta {i + 1}"
        axes[i].set_ylabel(f"beta {i + 1} ({unit})")
        axes[i].set_title(label, fontsize=7)
        axes[i].grid(alpha=0.3)
    files.append(_finish(fig, axes, f"{title}: deflections", out / "deflection.png"))
    return files


def _plot_commands(prepared, s, out: Path, title: str) -> list[str]:
    """voltage.png and torque.png: what the controller sends."""
    t = s.times
    nt = prepared.n_theta
    files: list[str] = []
    for base, fname, unit in (("voltage", "voltage.png", "V"), ("torque", "torque.png", "N m")):
        names = [f"controller.{base}[{j + 1}]" for j in range(nt)]
        if not all(n in s for n in names) or (base == "voltage" and not prepared.has_motors):
            continue
        fig, axes = figure(nt)
        for j in range(nt):
            axes[j].plot(t, s[names[j]], color="C1")
            axes[j].set_ylabel(f"{base} {j + 1} ({unit})")
            axes[j].grid(alpha=0.3)
        files.append(_finish(fig, axes, f"{title}: controller {base}", out / fname))
    return files


def _plot_estimates(prepared, s, out: Path, title: str) -> list[str]:
    """estimates.png: the 10 payload estimates against the true values, and trace(R)."""
    t = s.times
    files: list[str] = []
    a_names = [f"controller.payload_estimate[{k}]" for k in range(1, 11)]
    if prepared.adaptive and all(a in s for a in a_names):
        true = true_payload(prepared)
        fig, axes = figure(11, cols=3, size=(3.2, 2.0))
        for k in range(10):
            axes[k].plot(t, s[a_names[k]], label="estimate")
            axes[k].axhline(true[k], color="k", ls="--", lw=0.8, label="true")
            axes[k].set_ylabel(_A_NAMES[k])
            axes[k].grid(alpha=0.3)
        axes[0].legend(fontsize=7)
        tr = s["controller.trace_R"]
        axes[10].semilogy(t, np.where(tr > 0, tr, np.nan), color="C4")
        axes[10].set_ylabel("trace R")
        stop = s["controller.estimation_stop_time"][-1]
        if stop >= 0:
            axes[10].axvline(stop, color="k", ls=":", lw=0.8)
        for ax in (axes[8], axes[9], axes[10]):  # the bottom panel of each column
            ax.set_xlabel("time (s)")
        fig.suptitle(f"{title}: payload estimates (eq 6.14) and trace(R)", fontsize=9)
        files.append(save(fig, out / "estimates.png"))
    return files


def plot_run(prepared, series, out_dir: str | os.PathLike) -> list[str]:
    """Every plot the run's data allow, into ``out_dir``; returns the file names."""
    out, title = Path(out_dir), _title(prepared)
    files = []
    for plot in (_plot_tracking, _plot_deflections, _plot_commands, _plot_estimates):
        files += plot(prepared, series, out, title)
    s = series
    if prepared.scenario.robot.startswith("twolink") and "plant.tip_position[1]" in s:
        files.append(_tip_path(prepared.scenario.robot, [(prepared.scenario.label, s)], out / "tip_path.png", title))
    return files


def _tip_path(robot: str, runs: Sequence[tuple[str, object]], path: Path, title: str) -> str:
    task = task_line(robot)
    fig, axes = figure(1, size=(5.0, 4.0), sharex=False)
    ax = axes[0]
    xs = []
    for label, s in runs:
        x, y = s["plant.tip_position[1]"], s["plant.tip_position[2]"]
        ax.plot(x, y, label=label)
        xs += [float(np.nanmin(x)), float(np.nanmax(x))]
    lo, hi = min(xs + [task.P[0], task.Q[0]]), max(xs + [task.P[0], task.Q[0]])
    xx = np.linspace(lo, hi, 50)
    ax.plot(xx, task.slope * xx + task.intercept, "k--", lw=0.8, label="y = 0.268 x + 0.5")
    ax.plot(*task.P, "ko", ms=3)
    ax.plot(*task.Q, "ks", ms=3)
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3)
    ax.set_title(f"{title}: tool-point path", fontsize=9)
    return save(fig, path)


def plot_comparison(prepared_list, out_dir: str | os.PathLike) -> list[str]:
    """``comparison.png`` (tracking errors of every variant, per joint) and, for the two-link arms,
    ``tip_path.png`` with every variant; reads each variant's results.csv."""
    out = Path(out_dir)
    runs = []
    for p in prepared_list:
        f = out / p.scenario.variant / "results.csv"
        if f.is_file():
            runs.append((p, TimeSeries.from_csv(f)))
    if not runs:
        return []
    p0 = runs[0][0]
    nt = p0.n_theta
    fig, axes = figure(nt, cols=1 if nt <= 2 else 2, size=(6.0, 2.4))
    for p, s in runs:
        for j in range(nt):
            ref = f"trajectory.theta_ref[{j + 1}]"
            if ref in s:
                axes[j].plot(s.times, (s[f"plant.theta[{j + 1}]"] - s[ref]) * _deg(p, j), label=p.scenario.label)
    for j, ax in enumerate(axes):
        ax.set_ylabel(f"error {j + 1} (deg)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{p0.scenario.name}: tracking error theta - theta_ref by variant", fontsize=9)
    files = [save(fig, out / "comparison.png")]
    if p0.scenario.robot.startswith("twolink") and all("plant.tip_position[1]" in s for _, s in runs):
        files.append(_tip_path(p0.scenario.robot, [(p.scenario.label, s) for p, s in runs], out / "tip_path.png",
                               p0.scenario.name))
    return files
