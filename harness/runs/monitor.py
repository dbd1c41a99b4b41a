"""When a scenario run counts as diverged: the :class:`DivergenceMonitor` observer (non-finite outputs, the
scenario's bounds), the same bounds as solver events of the Model Exchange path (:func:`me_limits`), and
:func:`classify`, which names a run's status (ok, diverged, interrupted, error)."""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from harness.engine.errors import Interrupted
from harness.engine.execution import RunResult
from harness.engine.me import Divergence, Limit
from harness.engine.observers import Observer
from harness.engine.system import steps_of

from .assembly import Prepared

__all__ = ["Diverged", "DivergenceMonitor", "classify", "me_limits", "STATE_BOUND"]

STATE_BOUND = 1e6
"""|plant state| beyond which a Model Exchange run has diverged (the continuous reference's ``bound``)."""


class Diverged(Exception):
    """Raised by :class:`DivergenceMonitor` to stop a run (the master wraps it in a SimulationError)."""



class DivergenceMonitor(Observer):
    """Stops a run (raises :class:`Diverged`) when a plant or controller output is not finite, or a bound
    of the scenario is exceeded: tracking error |theta - theta_ref| (deg), deflection |beta| (m or rad),
    voltage |u'| (V). Checked at t_0 and every ``check_interval`` (default: the recording interval)."""

    def __init__(self, prepared: Prepared):
        self.p = prepared
        b = prepared.scenario.bounds
        self.bounds = b
        interval = b.check_interval or prepared.scenario.record_interval
        self.every = max(1, steps_of(interval, prepared.system.base_step, "bounds.check_interval"))
        self._pending: Diverged | None = None

    def setup(self, execution):
        sims = execution.simulators
        self._finite: list[tuple[str, Any, int]] = []
        for role in ("plant", "controller", "motors"):
            if role in sims:
                sim = sims[role]
                for n, v in sim.info.variables.items():
                    if v.causality == "output" and v.type == "Real":
                        self._finite.append((f"{role}.{n}", sim, sim.expose(n, lazy=True)))
        self._finite_sims = list({id(sim): sim for _, sim, _ in self._finite}.values())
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
        for sim in self._finite_sims:
            sim.refresh(t)  # the outputs checked are read at the checks only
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


def me_limits(prepared: Prepared) -> list[Limit]:
    """The scenario's bounds as solver events of the Model Exchange path (harness.engine.me.Limit): the plant
    state within :data:`STATE_BOUND`, the tracking error of every revolute joint, the deflections and the
    voltages, each as one margin (the largest violation), as the continuous reference states them."""
    p, b = prepared, prepared.scenario.bounds
    nt, nb = p.n_theta, p.n_beta
    states = [f"plant.{v}[{i + 1}]" for v, n in (("theta", nt), ("beta", nb), ("theta_dot", nt), ("beta_dot", nb))
              for i in range(n)]
    limits = [Limit(f"the plant state left the bound {STATE_BOUND:g}", tuple(states),
                    lambda v: STATE_BOUND - float(np.max(np.abs(v))))]
    joints = [j for j in range(nt) if p.theta_units[j] == "rad"]
    if b.tracking_error_deg is not None and "trajectory" in p.system.instances and joints:
        lim = math.radians(b.tracking_error_deg)
        names = tuple([f"plant.theta[{j + 1}]" for j in joints] + [f"trajectory.theta_ref[{j + 1}]" for j in joints])
        k = len(joints)
        limits.append(Limit(f"a tracking error exceeded {b.tracking_error_deg:g} deg", names,
                            lambda v, k=k, lim=lim: lim - float(np.max(np.abs(v[:k] - v[k:])))))
    if b.deflection is not None and nb:
        limits.append(Limit(f"a deflection exceeded {b.deflection:g}", tuple(f"plant.beta[{i + 1}]" for i in range(nb)),
                            lambda v, lim=b.deflection: lim - float(np.max(np.abs(v)))))
    volts = [f"controller.voltage[{j + 1}]" for j in range(nt)]
    if b.voltage_V is not None and all(v in p.info("controller").variables for v in volts):
        limits.append(Limit(f"a voltage exceeded {b.voltage_V:g} V", tuple(volts),
                            lambda v, lim=b.voltage_V: lim - float(np.max(np.abs(v)))))
    return limits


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
    if isinstance(cause, Divergence):  # the Model Exchange path: a bound crossed, a non-finite state, the solver
        return "diverged", str(err)
    text = str(err)
    if getattr(err, "status", None) == "fmi2Discard" and any(
            s in text for s in ("not finite", "non-finite", "IntegrationError", "did not converge", "overflow",
                                "singular", "LinAlgError", "positive definite")):
        t = getattr(err, "time", None)
        when = f" at t = {t:.6g} s" if t is not None else ""
        return "diverged", f"diverged{when}: {text}"
    return "error", text


