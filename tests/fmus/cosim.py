"""Test helpers: drive catalog FMUs through FMPy's FMU2Slave (logging on, every message captured), a minimal
Gauss-Seidel loop of Plant + Motors + Trajectory + controller FMUs, and the monolithic reference: the same
equations (eq 3.59 with the motors folded in, the same controller sampled at the same instants) integrated
in one process with plant/ and controllers/.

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
def cosim(slaves: dict, H: float, t_end: float, linear_law: bool = True, record=("theta", "beta"),
          voltage=None) -> dict:
    """Step initialized ``slaves`` (keys plant, motors, trajectory, controller) with communication step H,
    Gauss-Seidel with the controller first (design §3.5 mode B). ``linear_law=False`` leaves the plant's
    torque_speed_derivative at 0: the naive explicit torque/speed exchange. Without a controller the
    motors get the constant ``voltage``. Returns time and records."""
    plant, motors, traj = (slaves[k] for k in ("plant", "motors", "trajectory"))
    ctrl = slaves.get("controller")
    has_beta = bool(plant.names("beta"))
    n = round(t_end / H)
    out = {"time": np.arange(n + 1) * H}
    rec = {k: [] for k in record if k != "beta" or has_beta}
    rec["voltage"] = []

    def sample():
        for k in rec:
            if k != "voltage":
                rec[k].append(plant.get(k))

    sample()
    status = "ok"
    for k in range(n):
        t = k * H
        theta, theta_dot = plant.get("theta"), plant.get("theta_dot")
        if ctrl is not None:
            ctrl.set("theta", theta)
            ctrl.set("theta_dot", theta_dot)
            if has_beta:
                ctrl.set("beta", plant.get("beta"))
                ctrl.set("beta_dot", plant.get("beta_dot"))
            for name in ("theta_ref", "theta_ref_dot", "theta_ref_ddot"):
                ctrl.set(name, traj.get(name))
            ctrl.step(H, t)
            v = ctrl.get("voltage")
        else:
            v = np.broadcast_to(np.asarray(voltage, dtype=float), theta.shape)
        rec["voltage"].append(v)
        motors.set("voltage", v)
        motors.set("theta", theta)
        motors.set("theta_dot", theta_dot)
        plant.set("torque", motors.get("torque"))
        if linear_law:
            plant.set("torque_speed_derivative", motors.get("torque_speed_derivative"))
            plant.set("torque_angle_derivative", motors.get("torque_angle_derivative"))
        try:
            motors.step(H, t)
            plant.step(H, t)
        except Exception:
            status = f"discarded at t = {t:.4g} s"
            break
        traj.step(H, t)
        sample()
    for k, v in rec.items():
        out[k] = np.array(v)
    out["status"] = status
    return out


def monolithic(robot: str, controller, H: float, t_end: float, method: str | None = None,
               internal_step: float | None = None, backend: str = "auto", voltage=0.0,
               perturbation: float = 0.0) -> dict:
    """Eq 3.59 (motors folded into the arm, voltage input) with ``controller`` sampled every H
    (Controller.step: output at t_k held over [t_k, t_k + H]), integrated by plant.integrators.
    Without a controller the voltage is the constant ``voltage``. ``perturbation`` is added to theta0[1]
    (to measure how much the closed loop amplifies round-off)."""
    from controllers.base import Measurement, Reference
    from controllers.trajectory import table_trajectory
    from fmus import runtime as rt
    from plant.dynamics import Dynamics
    from plant.integrators import Stepper
    from plant.presets import initial_configuration, preset

    desc = preset(robot)
    dyn = Dynamics(desc, backend=backend)
    nt, nb, nq = dyn.nt, dyn.nb, dyn.nq
    quintic, _ = table_trajectory(rt.TRAJECTORY_TABLE[robot])
    method = method or "rk4"
    h_int = internal_step or rt.DEFAULT_INTERNAL_STEP[robot]
    x = np.concatenate([initial_configuration(robot), np.zeros(nq)])
    x[0] += perturbation
    n = round(t_end / H)
    theta, beta, volt = [x[:nt].copy()], [x[nt:nq].copy()], []
    for k in range(n):
        t = k * H
        if controller is not None:
            m = Measurement.from_state(x, nt, nb)
            r = Reference(*quintic.evaluate(t))
            v = controller.step(t, H, m, r).voltage
        else:
            v = np.broadcast_to(np.asarray(voltage, dtype=float), (nt,))

        def f(tt, xx, v=v):
            return np.concatenate((xx[nq:], dyn.forward_dynamics(xx[:nq], xx[nq:], voltage=v)))

        x = Stepper(f, method, h_int).advance(t, x, H)
        theta.append(x[:nt].copy())
        beta.append(x[nt:nq].copy())
        volt.append(v)
    out = {"time": np.arange(n + 1) * H, "theta": np.array(theta), "voltage": np.array(volt)}
    if nb:
        out["beta"] = np.array(beta)
    return out


def reference_controller(robot: str, kind: str):
    """The controller a catalog controller FMU builds with its default parameters, made directly with
    controllers/ (so the comparison also checks the FMU's defaults)."""
    from plant.presets import preset

    if kind is None:  # open loop
        return None
    if kind == "CTC" and robot.startswith("twolink"):
        from controllers.ctc import CTCController

        return CTCController(preset(robot), [289.0, 121.0])
    if kind in ("Adaptive", "NonAdaptive"):
        from controllers.adaptive import ch6_controller

        return ch6_controller(robot, adaptive=kind == "Adaptive")
    if kind == "Lyapunov":
        from controllers.lyapunov import t3776_case_controller

        return t3776_case_controller(int(robot[-1]))
    raise ValueError(f"no reference controller for {robot} {kind}")


def open_loop(fmus: dict, unzipped: dict, robot: str, kind: str, prefix: str = "") -> dict:
    from fmus.catalog import entry

    out = {}
    roles = [("plant", "Plant"), ("motors", "Motors"), ("trajectory", "Trajectory")]
    roles += [("controller", kind)] if kind else []
    for role, k in roles:
        e = entry(robot, k)
        out[role] = Slave(fmus[e.file_name], unzipped[e.file_name], f"{prefix}{role}")
    for s in out.values():
        s.init()
    return out


def compare(robot: str, kind: str, fmus: dict, unzipped: dict, H: float, t_end: float, linear_law: bool = True):
    """(co-simulation result, monolithic result, max |theta| error, max |beta| error, wall seconds)."""
    slaves = open_loop(fmus, unzipped, robot, kind, prefix=f"{H:g}_")
    try:
        t0 = time.perf_counter()
        co = cosim(slaves, H, t_end, linear_law=linear_law, voltage=0.0)
        wall = time.perf_counter() - t0
    finally:
        for s in slaves.values():
            s.free()
    mono = monolithic(robot, reference_controller(robot, kind), H, t_end)
    n = len(co["theta"])
    if n < len(mono["theta"]):  # discarded: compare what there is, and say so by an infinite error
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
            other = monolithic(robot, reference_controller(robot, kind), H, t_end, perturbation=1e-15)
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
