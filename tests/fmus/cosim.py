"""Test helpers: drive catalog FMUs through FMPy's FMU2Slave (logging on, every message captured) for the
tests of one FMU; run Plant + Motors + Trajectory + controller FMUs as a harness.engine System (Gauss-Seidel,
controller first) for the coupling tests; and the monolithic reference harness.reference.monolithic (the same
equations, eq 3.59 with the motors folded in, the same controller sampled at the same instants, integrated in
one process with plant/ and controllers/), with the controller the FMU builds from its default parameters.

Also runnable: ``python -m tests.fmus.cosim OUT_DIR`` builds the FMUs it needs and prints the coupling table
of docs/motor-arm-coupling.md.
"""
from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np

FMI_OK, FMI_WARNING, FMI_DISCARD, FMI_ERROR, FMI_FATAL = range(5)


class Slave:
    """One FMU2Slave instance with logging on and every log message captured (docs/pythonfmu-quirks.md Q4)."""

    def __init__(self, fmu: Path, unzipdir: Path, name: str = "inst"):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        from harness.engine.slave import LogChannel  # one process-wide logger: FMPy's printf proxy keeps one target

        md = read_model_description(str(fmu))
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.channel = LogChannel(self)  # messages come back through add()
        self.callbacks = self.channel.callbacks
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=str(unzipdir),
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        try:
            self.fmu.instantiate(callbacks=self.callbacks, loggingOn=True)
        except Exception as exc:
            raise RuntimeError(f"{exc}: {self.text()}") from exc
        self.t = 0.0
        self.freed = False

    def add(self, instance: str, status: int, text: str) -> None:
        """A message of this instance (LogChannel sink)."""
        self.messages.append((status, text))

    def names(self, prefix: str) -> list[str]:
        """``theta`` -> [theta[1], theta[2], ...] as declared; a full element name -> [it]."""
        cache = self.__dict__.setdefault("_names", {})
        if prefix not in cache:
            cache[prefix] = [prefix] if prefix in self.vr else [n for n in self.vr if n.split("[")[0] == prefix]
        return cache[prefix]

    def refs(self, name: str) -> list[int]:
        cache = self.__dict__.setdefault("_refs", {})
        if name not in cache:
            cache[name] = [self.vr[n] for n in self.names(name)]
        return cache[name]

    def init(self, start_time: float = 0.0, **values):
        self.fmu.setupExperiment(startTime=start_time)
        self.t = start_time
        self.fmu.enterInitializationMode()
        for k, v in values.items():
            self.set(k, v)
        self.fmu.exitInitializationMode()
        return self

    def set(self, name: str, value):
        refs = self.refs(name)
        values = np.atleast_1d(np.asarray(value, dtype=float))
        if values.size == 1 and len(refs) > 1:
            values = np.full(len(refs), float(values[0]))
        self.fmu.setReal(refs, values.tolist())

    def get(self, name: str) -> np.ndarray:
        return np.array(self.fmu.getReal(self.refs(name)))

    def get_many(self, names) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def step(self, h: float, t: float | None = None):
        t = self.t if t is None else t
        self.fmu.doStep(t, h)
        self.t = t + h

    def text(self) -> str:
        return "\n".join(m for _, m in self.messages)

    def problems(self) -> list[str]:
        return [m for s, m in self.messages if s >= FMI_WARNING]

    def free(self):
        if not self.freed:
            self.fmu.freeInstance()
            self.freed = True


# ------------------------------------------------------------------------------------------- the loop
ROLES = (("plant", "Plant"), ("motors", "Motors"), ("trajectory", "Trajectory"))


def catalog_system(fmus: dict, robot: str, kind: str | None, H: float, linear_law: bool = True, voltage=0.0):
    """Plant + Motors + Trajectory (+ controller) FMUs of ``robot`` as a harness.engine System at base step H,
    Gauss-Seidel with the controller first (design §3.5 mode B). ``linear_law=False`` leaves the plant's
    torque derivatives unconnected (0): the naive explicit torque/speed exchange. Without a controller the
    motors' voltage inputs keep the constant ``voltage``."""
    from fmus.catalog import entry
    from harness.engine.system import System

    s = System(f"{robot}-{kind}", base_step=H)
    roles = ROLES + ((("controller", kind),) if kind else ())
    for role, k in roles:
        s.add(role, fmus[entry(robot, k).file_name])
    nt = len([n for n in s.instances["plant"].info.variables if n.startswith("theta[")])
    nb = len([n for n in s.instances["plant"].info.variables if n.startswith("beta[")])
    if kind is None:
        for j in range(nt):
            s.set_start(f"motors.voltage[{j + 1}]", float(voltage))
    per_joint = []
    if kind:
        per_joint += [("plant.theta", "controller.theta"), ("plant.theta_dot", "controller.theta_dot"),
                      ("trajectory.theta_ref", "controller.theta_ref"),
                      ("trajectory.theta_ref_dot", "controller.theta_ref_dot"),
                      ("trajectory.theta_ref_ddot", "controller.theta_ref_ddot"),
                      ("controller.voltage", "motors.voltage")]
    per_joint += [("plant.theta", "motors.theta"), ("plant.theta_dot", "motors.theta_dot"), ("motors.torque", "plant.torque")]
    if linear_law:
        per_joint += [("motors.torque_speed_derivative", "plant.torque_speed_derivative"),
                      ("motors.torque_angle_derivative", "plant.torque_angle_derivative")]
    for src, dst in per_joint:
        for j in range(nt):
            s.connect(f"{src}[{j + 1}]", f"{dst}[{j + 1}]")
    if kind:
        for src, dst in (("plant.beta", "controller.beta"), ("plant.beta_dot", "controller.beta_dot")):
            for i in range(nb):
                s.connect(f"{src}[{i + 1}]", f"{dst}[{i + 1}]")
    s.order = [r for r in ("controller", "motors", "plant", "trajectory") if r in s.instances]
    return s, nt, nb


def cosim(fmus: dict, robot: str, kind: str | None, H: float, t_end: float, linear_law: bool = True,
          voltage=0.0) -> dict:
    """Run the catalog system of :func:`catalog_system` on the harness.engine master to ``t_end``; returns
    time, theta and beta at every H, and the voltage applied over each step (the controller's command
    computed at t_k, or the constant one)."""
    from harness.engine.execution import simulate

    system, nt, nb = catalog_system(fmus, robot, kind, H, linear_law, voltage)
    record = [f"plant.theta[{j + 1}]" for j in range(nt)] + [f"plant.beta[{i + 1}]" for i in range(nb)]
    record += [f"controller.voltage[{j + 1}]" for j in range(nt)] if kind else []
    r = simulate(system, t_end, record=record)
    s = r.series
    out = {"time": s.times, "theta": s.matrix(record[:nt])}
    if nb:
        out["beta"] = s.matrix(record[nt:nt + nb])
    n = len(s) - 1
    out["voltage"] = s.matrix(record[nt + nb:])[1:] if kind else np.full((n, nt), float(voltage))
    err = r.error
    out["status"] = "ok" if r.ok else (f"discarded at t = {err.time:.4g} s"
                                      if getattr(err, "status", None) == "fmi2Discard" else r.message)
    return out


def open_loop(nt: int, nb: int, voltage: float):
    """The "controller" of an open-loop reference run: the constant armature voltage ``voltage``."""
    from controllers.base import Controller, ControlOutput

    class OpenLoop(Controller):
        def output(self, t, xc, m, r):
            v = np.full(nt, float(voltage))
            return ControlOutput(u=v, voltage=v)

    return OpenLoop(nt, nb)


def monolithic(robot: str, controller, H: float, t_end: float, method: str | None = None,
               internal_step: float | None = None, backend: str = "auto", voltage=0.0,
               perturbation: float = 0.0) -> dict:
    """The monolithic reference (harness.reference.monolithic.simulate_reference): eq 3.59 with the motors
    folded in, ``controller`` sampled every H (its output at t_k held over [t_k, t_k + H]), the plant FMU's
    default integrator and internal step. Without a controller the voltage is the constant ``voltage``.
    ``perturbation`` is added to theta0[1] (to measure how much the closed loop amplifies round-off)."""
    from controllers.trajectory import table_trajectory
    from fmus.catalog import TRAJECTORY_TABLE
    from fmus.runtime import DEFAULT_INTERNAL_STEP
    from harness.reference.monolithic import simulate_reference
    from plant.dynamics import Dynamics
    from plant.presets import initial_configuration, preset

    desc = preset(robot)
    dyn = Dynamics(desc, backend=backend)
    nt, nb, nq = dyn.nt, dyn.nb, dyn.nq
    quintic, _ = table_trajectory(TRAJECTORY_TABLE[robot])
    h_int = internal_step or DEFAULT_INTERNAL_STEP[robot]
    x0 = np.concatenate([initial_configuration(robot), np.zeros(nq)])
    x0[0] += perturbation
    if controller is None:
        controller = open_loop(nt, nb, voltage)
    ref = simulate_reference(dyn, controller, quintic, x0, t_end, H, mode="A", integrator=method or "rk4",
                             substeps=max(1, math.ceil(H / h_int * (1.0 - 1e-12))))
    out = {"time": ref.time, "theta": ref.q[:, :nt], "voltage": ref.voltage[:-1]}
    if nb:
        out["beta"] = ref.q[:, nt:nq]
    return out


def reference_controller(robot: str, kind: str, fmus: dict):
    """The controller the catalog controller FMU builds with its default parameters (their start values in
    its model description), by the constructor the FMU itself calls (controllers.constructors)."""
    from controllers.constructors import controller_from_parameters
    from fmus.catalog import entry
    from harness.engine.fmu import fmu_info
    from harness.reference.monolithic import parameter_values

    if kind is None:  # open loop
        return None
    return controller_from_parameters(kind, robot, parameter_values(fmu_info(fmus[entry(robot, kind).file_name])))


def compare(robot: str, kind: str, fmus: dict, unzipped: dict, H: float, t_end: float, linear_law: bool = True):
    """(co-simulation result, monolithic result, max |theta| error, max |beta| error, wall seconds)."""
    t0 = time.perf_counter()
    co = cosim(fmus, robot, kind, H, t_end, linear_law=linear_law, voltage=0.0)
    wall = time.perf_counter() - t0
    mono = monolithic(robot, reference_controller(robot, kind, fmus), H, t_end)
    n = len(co["theta"])
    if co["status"] != "ok" or n < len(mono["theta"]):  # discarded: say so by an infinite error
        return co, mono, math.inf, math.inf, wall
    err_theta = float(np.max(np.abs(co["theta"] - mono["theta"][:n])))
    err_beta = float(np.max(np.abs(co["beta"] - mono["beta"][:n]))) if "beta" in co else 0.0
    return co, mono, err_theta, err_beta, wall


STEPS = (1e-4, 2e-4, 5e-4, 1e-3, 2e-3, 5e-3, 1e-2)


def table(fmus: dict, unzipped: dict, cases, t_end: float, steps=STEPS, out=sys.stdout):
    """The docs/motor-arm-coupling.md table: linear torque law and naive exchange against the monolithic
    reference, per communication step."""
    print("| case | H (ms) | linear law: max abs theta err (rad) | max abs beta err | "
          "naive exchange: max abs theta err (rad) | reference vs itself, theta0[1] + 1e-15 (rad) | "
          "wall s (linear) |", file=out)
    print("|---|---|---|---|---|---|---|", file=out)
    for robot, kind in cases:
        for H in steps:
            co, mono, et, eb, wall = compare(robot, kind, fmus, unzipped, H, t_end)
            nco, _, net, _, _ = compare(robot, kind, fmus, unzipped, H, t_end, linear_law=False)
            naive = f"{net:.2e}" if nco["status"] == "ok" and math.isfinite(net) and net < 1.0 else \
                f"diverged ({nco['status']}, err {net:.1e})"
            beta = f"{eb:.2e}" if "beta" in co else "-"
            other = monolithic(robot, reference_controller(robot, kind, fmus), H, t_end, perturbation=1e-15)
            sens = float(np.max(np.abs(other["theta"] - mono["theta"])))
            label = f"{robot} {kind}" if kind else f"{robot} open loop, u' = 0"
            print(f"| {label} | {H * 1e3:g} | {et:.2e} | {beta} | {naive} | {sens:.2e} | {wall:.2f} |", file=out, flush=True)


def main(argv=None):  # pragma: no cover - documentation generator
    import tempfile

    from fmpy import extract

    from fmus.build_all import build

    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else Path(tempfile.mkdtemp(prefix="flexarm_coupling_"))
    t_end = float(argv[1]) if len(argv) > 1 else 1.0
    cases = [("twolink-rigid", "CTC"), ("ch6-6link", "NonAdaptive"), ("t3776-case2", "Lyapunov"),
             ("t3776-case2", None)]
    paths = []
    for robot in sorted({r for r, _ in cases}):
        paths += build(robot, out / "fmus")
    fmus = {p.name: p for p in paths}
    unzipped = {p.name: Path(extract(str(p), unzipdir=str(out / "unzipped" / p.stem))) for p in paths}
    table(fmus, unzipped, cases, t_end)


if __name__ == "__main__":  # pragma: no cover
    main()
