"""What the flexarm slaves share at run time (carried inside every catalog FMU as ``fmus/runtime.py``).

The slaves in ``fmus/slaves/`` declare variables and call one function per step; this module supplies the
pieces between the FMI declarations and plant/ or controllers/, none of which is new physics:

* :func:`robot_info`: the preset a generic slave was built for (``settings["robot"]``), with the sizes,
  units and spring slots its variables are declared from;
* :func:`plant_description` / :func:`assumed_description`: a :class:`~plant.description.RobotDescription`
  from the preset and the FMU's parameter values (payload, gravity, spring stiffnesses, armature);
* :class:`CoupledArm`: one communication step of the arm under the linear torque law of design §3.4
  (the method is explained in ``fmus/slaves/plant.py``);
* :func:`advance_currents`: the motor currents over a step (exact solution of eq 3.52 for held inputs);
* :class:`ControllerSlave`: the shared mechanics of every controller FMU (inputs, outputs, sample and
  hold, latency, exact save/restore of the controller's internal state); a controller slave declares its
  parameters and builds its :class:`controllers.base.Controller`.

Enumerated choices (integrator, backend, hold mode...) are Real parameters holding an integer code, because
:class:`fmus.base.FlexarmSlave` declares Real variables only; each description lists the codes.

Error statuses of every catalog FMU (fmus/base.py quirk 1): pythonfmu cannot return fmi2Error, so
**fmi2Discard is our error status**: a NaN or infinite input, a failed integration or an exception in a
law makes ``doStep`` log a message naming the variable (or the reason) and the time, roll the instance
back to the start of the step and return fmi2Discard; the host keeps running and may retry. An invalid
parameter fails ``exitInitializationMode`` (fmi2Fatal) with a message naming the parameter.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Any, ClassVar

import numpy as np

from plant.description import Body, RobotDescription
from plant.dynamics import Dynamics
from plant.integrators import Stepper, rk4_advance
from plant.kinematics import forward_kinematics, tool_jacobian, tool_pose
from plant.model import Model
from plant.presets import PRESETS, initial_configuration, preset

from .base import FlexarmSlave, ParameterError

__all__ = [
    "ROBOT_PREFIX", "TRAJECTORY_TABLE", "RobotInfo", "robot_info", "robot_of", "plant_description",
    "assumed_description", "CoupledArm", "advance_currents", "ControllerSlave", "INTEGRATORS",
    "BACKENDS", "code", "inertia_matrix", "INERTIA_ORDER",
]

ROBOT_PREFIX = {
    "t3776-case1": "T3776Case1",
    "t3776-case2": "T3776Case2",
    "t3776-case3": "T3776Case3",
    "ch6-3link": "Ch63Link",
    "ch6-6link": "Ch66Link",
    "twolink-rigid": "TwoLinkRigid",
    "twolink-flexible": "TwoLinkFlexible",
}
"""Preset name -> the prefix of its FMU model names (``T3776Case2Plant``)."""

TRAJECTORY_TABLE = {
    "t3776-case1": "t3776", "t3776-case2": "t3776", "t3776-case3": "t3776",
    "ch6-3link": "ch6-3link", "ch6-6link": "ch6-6link",
    "twolink-rigid": "twolink", "twolink-flexible": "twolink",
}
"""Preset name -> the printed trajectory table of :func:`controllers.trajectory.table_trajectory`."""

INTEGRATORS = ("rk4", "sdirk2")
"""Codes of the plant's ``integrator`` parameter."""
BACKENDS = ("auto", "lagrange", "rnea", "pinocchio")
"""Codes of the plant's ``backend`` parameter (plant.dynamics kernels)."""

DEFAULT_INTERNAL_STEP = {
    # RK4 is stable for h |lambda| < 2.79: the folded T3-776 motors reach |lambda| = 6140 1/s (case 1/2),
    # 3480 (case 3), the Ch. 6 six-link 3200, the three-link 971 (plant.analysis.linearize at q0); the
    # report integrated Ch. 5 at 0.1 ms and Ch. 6 at 1 ms.
    "t3776-case1": 1e-4, "t3776-case2": 1e-4, "t3776-case3": 1e-4,
    "ch6-3link": 1e-3, "ch6-6link": 5e-4,
    "twolink-rigid": 1e-3, "twolink-flexible": 1e-3,
}
"""Default internal RK4 step of each plant FMU (s)."""

INERTIA_ORDER = ("xx", "yy", "zz", "xy", "xz", "yz")
"""Element order of the 6-vector inertia parameters (as plant.description accepts them)."""


def code(value: float, name: str, choices: tuple[str, ...]) -> str:
    """The choice an integer-coded Real parameter selects; ParameterError naming it otherwise."""
    i = int(round(value))
    if i != value or not 0 <= i < len(choices):
        raise ParameterError(name, value, "must be one of " + ", ".join(f"{k} ({c})" for k, c in enumerate(choices)))
    return choices[i]


def codes_text(choices: tuple[str, ...]) -> str:
    return ", ".join(f"{k} = {c}" for k, c in enumerate(choices))


def inertia_matrix(six) -> np.ndarray:
    xx, yy, zz, xy, xz, yz = (float(v) for v in six)
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


def inertia_six(mat) -> list[float]:
    m = np.asarray(mat, dtype=float)
    return [m[0, 0], m[1, 1], m[2, 2], m[0, 1], m[0, 2], m[1, 2]]


def require_psd(slave: FlexarmSlave, name: str) -> None:
    """ParameterError naming an inertia parameter (6-vector) that is not positive semidefinite."""
    six = getattr(slave, name)
    eig = np.linalg.eigvalsh(inertia_matrix(six))
    if eig[0] < -1e-12 * max(1.0, abs(eig[-1])):
        raise ParameterError(name, [float(v) for v in six],
                             f"is not a positive semidefinite inertia (eigenvalues {[round(e, 6) for e in eig]})")


# ---------------------------------------------------------------------------------------- robots
@dataclass(frozen=True)
class Slot:
    """One lumped spring of a description, in beta order: a joint spring or a link spring."""

    kind: str  # "joint" or "spring"
    link: int
    index: int  # spring index within the link (kind "spring")
    coordinate_unit: str  # "rad" or "m"
    stiffness_unit: str  # "N.m/rad" or "N/m"
    label: str


@dataclass(frozen=True, eq=False)
class RobotInfo:
    """Sizes, units and labels of a preset's variables (built once per process and preset)."""

    name: str
    prefix: str
    desc: RobotDescription
    n_theta: int
    n_beta: int
    theta_units: tuple[str, ...]
    beta_units: tuple[str, ...]
    beta_labels: tuple[str, ...]
    slots: tuple[Slot, ...]  # lumped springs in beta order (empty for assumed-mode links)
    flexible: bool  # assumed-mode links (stiffness from EI)
    has_motors: bool
    q0: np.ndarray
    theta_ref0: np.ndarray

    @property
    def nq(self) -> int:
        return self.n_theta + self.n_beta

    def rate_units(self, units) -> list[str]:
        return [u + "/s" for u in units]

    @property
    def force_units(self) -> list[str]:
        return ["N.m" if u == "rad" else "N" for u in self.theta_units]

    def joint(self, j: int) -> str:
        return f"joint {j + 1}"


def robot_of(slave: FlexarmSlave) -> str:
    """The preset a generic slave was built for (``settings["robot"]`` of its build manifest)."""
    name = slave.settings.get("robot")
    if name is None:
        raise ValueError(f"{type(slave).__name__} is a generic slave: build it with settings={{'robot': ...}} "
                         f"(fmus/catalog.py); presets: {sorted(PRESETS)}")
    if name not in ROBOT_PREFIX:
        raise ValueError(f"settings['robot'] = {name!r} is not one of {sorted(ROBOT_PREFIX)}")
    return name


@functools.lru_cache(maxsize=None)
def robot_info(name: str) -> RobotInfo:
    desc = preset(name)
    model = Model(desc)
    theta_units = tuple("rad" if link.joint_type == "R" else "m" for link in desc.links)
    slots: list[Slot] = []
    beta_units: list[str] = []
    # Same order as plant.model.Model: every joint spring first, then per link its assumed modes and springs.
    for j, link in enumerate(desc.links):
        if link.joint_spring is not None:
            rot = link.joint_type == "R"
            slots.append(Slot("joint", j, 0, "rad" if rot else "m", "N.m/rad" if rot else "N/m",
                              f"joint {j + 1} spring"))
    flexible = False
    for j, link in enumerate(desc.links):
        if link.flexible is not None:
            flexible = True
            beta_units.extend(["m"] * (link.flexible.n_modes * len(link.flexible.bending)))
        for k, spring in enumerate(link.springs):
            rot = spring.kind == "rotation"
            slots.append(Slot("spring", j, k, "rad" if rot else "m", "N.m/rad" if rot else "N/m",
                              spring.name or f"link {j + 1} spring {k + 1}"))
    if flexible and slots:
        raise ValueError(f"{name}: lumped springs together with assumed-mode links are not supported here")
    if not flexible:
        beta_units = [s.coordinate_unit for s in slots]
        k_diag = np.diag(model.K)
        expected = [desc.links[s.link].joint_spring if s.kind == "joint"
                    else desc.links[s.link].springs[s.index].stiffness for s in slots]
        if not np.array_equal(k_diag, np.asarray(expected, dtype=float)):  # pragma: no cover - model order changed
            raise RuntimeError(f"{name}: spring slots do not follow plant.model's beta order")
    labels = tuple(model.coordinate_labels[model.n_theta:])
    return RobotInfo(
        name=name, prefix=ROBOT_PREFIX[name], desc=desc, n_theta=desc.n_theta, n_beta=desc.n_beta,
        theta_units=theta_units, beta_units=tuple(beta_units), beta_labels=labels, slots=tuple(slots),
        flexible=flexible, has_motors=desc.has_actuators, q0=initial_configuration(name),
        theta_ref0=initial_configuration(name, "reference")[:desc.n_theta])


def default_stiffness(info: RobotInfo) -> list[float]:
    d = info.desc
    return [d.links[s.link].joint_spring if s.kind == "joint" else d.links[s.link].springs[s.index].stiffness
            for s in info.slots]


def default_EI(info: RobotInfo) -> float:
    return float(next(link.flexible.EI for link in info.desc.links if link.flexible is not None))


def with_payload(desc: RobotDescription, mass, com, inertia6) -> RobotDescription:
    return desc.with_payload(Body(mass=float(mass), com=tuple(float(c) for c in com),
                                  inertia=tuple(map(tuple, inertia_matrix(inertia6)))))


def plant_description(info: RobotInfo, *, gravity: float, payload_mass: float, payload_com, payload_inertia,
                      stiffness=(), stiffness_scale: float = 1.0, EI: float | None = None,
                      armature=None) -> RobotDescription:
    """The true arm of a plant FMU: the preset with the FMU's parameter values.

    ``stiffness`` lists the lumped springs in beta order (:attr:`RobotInfo.slots`); ``EI`` is the flexural
    rigidity of assumed-mode links; ``armature`` the reflected rotor inertia N^2 J_m per joint (kg m^2),
    stored back into each motor as J_m = armature / N^2.
    """
    options: dict[str, Any] = {"gravity": float(gravity)}
    if info.flexible and EI is not None:
        options["EI"] = float(EI)
    desc = preset(info.name, **options)
    links = list(desc.links)
    for slot, k in zip(info.slots, stiffness):
        link = links[slot.link]
        if slot.kind == "joint":
            links[slot.link] = replace(link, joint_spring=float(k))
        else:
            springs = list(link.springs)
            springs[slot.index] = replace(springs[slot.index], stiffness=float(k))
            links[slot.link] = replace(link, springs=tuple(springs))
    if armature is not None and desc.has_actuators:
        for j, a in enumerate(armature):
            motor = links[j].actuator
            if float(a) != motor.reflected_inertia:  # keep the preset's J_m bit for bit when unchanged
                links[j] = replace(links[j], actuator=replace(motor, inertia=float(a) / motor.gear_ratio**2))
    desc = replace(desc, links=tuple(links))
    desc = with_payload(desc, payload_mass, payload_com, payload_inertia)
    if stiffness_scale != 1.0:
        desc = desc.scaled_stiffness(stiffness_scale)
    return desc


def assumed_description(info: RobotInfo, mass, com, inertia6) -> RobotDescription:
    """A controller's model: the preset with the payload the controller assumes."""
    return with_payload(info.desc, mass, com, inertia6)


def payload_defaults(info: RobotInfo) -> tuple[float, list[float], list[float]]:
    p = info.desc.payload or Body()
    return float(p.mass), [float(c) for c in p.com], inertia_six(p.inertia)


def declare_payload(slave: FlexarmSlave, info: RobotInfo, prefix: str, what: str, mass: float | None = None,
                    body: Body | None = None) -> None:
    """Declare ``<prefix>_mass``, ``<prefix>_com[1..3]`` and ``<prefix>_inertia[1..6]`` parameters."""
    m, c, i6 = payload_defaults(info)
    if body is not None:
        m, c, i6 = float(body.mass), [float(x) for x in body.com], inertia_six(body.inertia)
    if mass is not None:
        m = mass
    frame = f"{info.desc.links[-1].name or 'last link'} axes"
    slave.add_parameter(f"{prefix}_mass", unit="kg", start=m, min=0.0, description=f"{what} mass")
    slave.add_parameter(f"{prefix}_com", size=3, unit="m", start=c,
                        description=[f"{what} centre of mass {ax} from the tool point ({frame})" for ax in "xyz"])
    slave.add_parameter(f"{prefix}_inertia", size=6, unit="kg.m2", start=i6,
                        description=[f"{what} inertia I{ax} about its centre of mass ({frame})"
                                     for ax in INERTIA_ORDER])


# ---------------------------------------------------------------------------------------- the arm
class CoupledArm:
    """The arm's equations of motion driven by the linear torque law of design §3.4.

    Over one communication step [t_k, t_k + H] the joint-side input is

        tau(theta, theta_dot) = torque_k + dtau_dthd (theta_dot - theta_dot_k)
                                         + dtau_dth (theta - theta_k) + disturbance

    (the motor FMU's torque and its derivatives at the step start), integrated together with
    I*(q) q_dd + f(q, q_d) + [0; K beta] = [tau; 0] (plant.dynamics, rotor inertia J in I*) by a fixed-step
    method in equal substeps of at most ``internal_step``.

    On the Pinocchio backend with RK4 the step runs the lean path: the torque law, springs and dissipation
    folded into one affine map of the state per step (``Dynamics.torque_law_derivative``) and
    ``plant.integrators.rk4_advance``; the tool point comes from Pinocchio's forward kinematics. Both agree
    with the general path (``Stepper`` on ``Dynamics.forward_dynamics``, ``plant.kinematics``) to round-off.
    """

    def __init__(self, dyn: Dynamics, method: str, internal_step: float):
        if method not in INTEGRATORS:
            raise ValueError(f"integrator: unknown method {method!r}")
        self.dyn = dyn
        self.nt, self.nq = dyn.nt, dyn.nq
        self.method = method
        self.internal_step = float(internal_step)
        self.data = dyn.model.create_data()
        self._lean = method == "rk4" and dyn.backend_name == "pinocchio"
        self._tool = None
        if dyn.backend_name == "pinocchio":
            model = dyn.model
            self._tool = dyn.kernel.tool_kinematics(model.tool_segment, model.tool_point)

    def rhs(self, tau0: np.ndarray, dthd: np.ndarray, dth: np.ndarray):
        nt, nq, fd = self.nt, self.nq, self.dyn.forward_dynamics

        def f(t, x):
            q, qd = x[:nq], x[nq:]
            tau = tau0 + dthd * qd[:nt] + dth * q[:nt]
            return np.concatenate((qd, fd(q, qd, tau=tau)))
        return f

    def advance(self, t: float, x: np.ndarray, h: float, torque, dtau_dthd, dtau_dth, disturbance) -> np.ndarray:
        nt, nq = self.nt, self.nq
        dthd = np.asarray(dtau_dthd, dtype=float)
        dth = np.asarray(dtau_dth, dtype=float)
        # tau0 collects everything constant over the step, so tau(x) = tau0 + dthd theta_dot + dth theta
        tau0 = np.asarray(torque, dtype=float) + np.asarray(disturbance, dtype=float) \
            - dthd * x[nq:nq + nt] - dth * x[:nt]
        if self._lean:
            return rk4_advance(self.dyn.torque_law_derivative(tau0, dthd, dth), t, x, h, self.internal_step)
        stepper = Stepper(self.rhs(tau0, dthd, dth), self.method, self.internal_step)
        return stepper.advance(t, x, h)

    def tip(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool-point position and velocity (plant.kinematics, or Pinocchio's on that backend)."""
        if self._tool is not None:
            return self._tool(q, qd)
        model = self.dyn.model
        forward_kinematics(model, self.data, q)
        p, _ = tool_pose(model, self.data)
        JT, _ = tool_jacobian(model, self.data)
        return p, JT @ qd


def advance_currents(bank, current: np.ndarray, voltage, theta_dot, h: float) -> np.ndarray:
    """Armature currents of the L > 0 motors after h with voltage and speed held (eq 3.52 solved exactly:
    i(h) = i_ss + (i(0) - i_ss) exp(-h R / L), i_ss = (u' - K_v N theta_dot) / R)."""
    k = bank.inductive
    if k.size == 0:
        return current
    drive = bank.clip_voltage(voltage) - bank.back_emf_constant * bank.gear_ratio * np.asarray(theta_dot, float)
    i_ss = drive[k] / bank.resistance[k]
    decay = np.exp(-h * bank.resistance[k] / bank.inductance[k])
    out = np.array(current, dtype=float)
    out[k] = i_ss + (out[k] - i_ss) * decay
    return out


# ---------------------------------------------------------------------------------------- controllers
HOLD_MODES = ("hold", "hold+latency")

_CTRL_STATE = ("xc", "t_last", "guard_count", "hold_valid", "hold_t", "hold_q", "hold_qd", "hold_Z0",
               "hold_U")


_CTRL_ATTRS = tuple(f"_c_{k}" for k in _CTRL_STATE)


@functools.lru_cache(maxsize=None)
def _measurement_types():
    from controllers.base import Measurement, Reference

    return Measurement, Reference


def controller_state(ctrl) -> dict[str, Any]:
    """Every part of a controller's internal state as numbers and numeric arrays (bitwise restorable)."""
    t_last = ctrl._t_last_sample
    state = {"xc": np.array(ctrl.xc, dtype=float), "t_last": math.nan if t_last is None else float(t_last),
             "guard_count": int(getattr(ctrl, "guard_count", 0)), "hold_valid": False, "hold_t": math.nan,
             "hold_q": np.zeros(0), "hold_qd": np.zeros(0), "hold_Z0": np.zeros((0, 0)), "hold_U": np.zeros(0)}
    hold = getattr(ctrl, "_hold", None)  # the adaptive controller's parameter hold (report §6.5)
    if hold is not None:
        state.update(hold_valid=True, hold_t=float(hold.t), hold_q=hold.terms.q.copy(),
                     hold_qd=hold.terms.qd.copy(), hold_Z0=np.array(hold.Z0, dtype=float),
                     hold_U=np.array(hold.U, dtype=float))
    return state


def restore_controller(ctrl, state: dict[str, Any]) -> None:
    """Inverse of :func:`controller_state`. The adaptive hold is rebuilt from the state it was sampled at
    (its model terms are a deterministic function of q, qd, so the rebuilt hold is bitwise the old one)."""
    t_last = state["t_last"]
    full = {"xc": np.array(state["xc"], dtype=float), "t_last_sample": None if math.isnan(t_last) else t_last}
    if hasattr(ctrl, "guard_count"):
        full["guard_count"] = int(state["guard_count"])
    if hasattr(ctrl, "_hold"):
        hold = None
        if state["hold_valid"]:
            from controllers.adaptive import _Hold

            terms = ctrl.ireg.terms(state["hold_q"], state["hold_qd"])
            hold = _Hold(float(state["hold_t"]), terms, np.array(state["hold_Z0"]), np.array(state["hold_U"]))
        full["hold"] = hold
    ctrl.set_state(full)


class ControllerSlave(FlexarmSlave):
    """Shared mechanics of the controller FMUs (``fmus/slaves/{ctc,pid,ced,lyapunov,adaptive}.py``).

    Inputs: ``theta``, ``theta_dot``, ``beta``, ``beta_dot`` (when the robot has vibratory coordinates),
    ``theta_ref``, ``theta_ref_dot``, ``theta_ref_ddot``. Outputs: ``voltage`` (armature voltages
    u' = K_t^-1 u, clipped to ``voltage_limit``) and ``torque`` (the generalized joint-side u the law asks
    for), both without direct feedthrough: ``do_step(t, h)`` runs ``Controller.step(t, h, m, r)`` on the
    inputs at t (fires the discrete events at t, takes the output at t, advances the controller's states
    over the step with the inputs held) and the outputs hold that command until the next sample. A master
    that steps the controller before the plant at t applies the command computed from the samples at t
    (design §3.5 mode B); the parameters below give the other modes inside the FMU:

    * ``update_interval`` T > 0: samples only at t0 + k T (the first doStep at or after each), the states
      advanced over T at each sample, the command held in between, so the FMU may be stepped at the plant
      rate and still behave as a controller stepped at T (mode B);
    * ``hold_mode`` 1: the command computed at sample k is output from sample k + 1 on (mode C; the first
      command also serves the first interval);
    * mode A (parameter hold: fresh state feedback, model terms refreshed every interval) is the controller's
      own ``model_update_interval`` where the law supports it (Adaptive, NonAdaptive).

    Subclasses implement ``declare_parameters`` (gains, payload assumption...), ``make_controller`` (a
    Controller from the parameter values; raise ValueError naming a parameter when they are invalid) and,
    optionally, ``declare_diagnostics``/``set_diagnostics`` for extra outputs.
    """

    kind: ClassVar[str] = "controller"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(robot_of(self))
        self.add_constant("_info", info)
        nt, nb = info.n_theta, info.n_beta
        kind = self.model_kind()
        self.description = f"{info.prefix}{kind}: {kind} controller for preset {info.name}"
        from pythonfmu import DefaultExperiment

        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=1e-3)
        tu, bu = list(info.theta_units), list(info.beta_units)
        joints = [info.joint(j) for j in range(nt)]
        self.add_input("theta", size=nt, unit=tu, start=info.q0[:nt],
                       description=[f"measured angle of {j}" for j in joints])
        self.add_input("theta_dot", size=nt, unit=info.rate_units(tu), start=0.0,
                       description=[f"measured speed of {j}" for j in joints])
        if nb:
            self.add_input("beta", size=nb, unit=bu, start=info.q0[nt:],
                           description=[f"measured deflection: {lab}" for lab in info.beta_labels])
            self.add_input("beta_dot", size=nb, unit=info.rate_units(bu), start=0.0,
                           description=[f"measured deflection rate: {lab}" for lab in info.beta_labels])
        self.add_input("theta_ref", size=nt, unit=tu, start=info.theta_ref0,
                       description=[f"reference angle of {j}" for j in joints])
        self.add_input("theta_ref_dot", size=nt, unit=info.rate_units(tu), start=0.0,
                       description=[f"reference speed of {j}" for j in joints])
        self.add_input("theta_ref_ddot", size=nt, unit=[u + "/s2" for u in tu], start=0.0,
                       description=[f"reference acceleration of {j}" for j in joints])
        self.declare_parameters()
        if info.has_motors:
            self.add_parameter("voltage_limit", unit="V", start=0.0, min=0.0,
                               description="symmetric armature voltage limit (0: none)")
        self.add_parameter("update_interval", unit="s", start=0.0, min=0.0,
                           description="sample interval of the command (0: every doStep; > 0: samples at "
                                       "t0 + k T only, states advanced over T, command held in between)")
        self.add_parameter("hold_mode", unit="1", start=0.0, min=0.0, max=1.0,
                           description="what the outputs hold between samples: " + codes_text(HOLD_MODES)
                                       + " (command of the previous sample, design mode C)")
        if info.has_motors:
            self.add_output("voltage", size=nt, unit="V", initial="calculated",
                            description=[f"armature voltage of motor {j + 1} (clipped)" for j in range(nt)])
        self.add_output("torque", size=nt, unit=info.force_units, initial="calculated",
                        description=[f"generalized input u asked for at {j} (u = K_t u')" for j in joints])
        self.declare_diagnostics()
        self.add_constant("_ctrl", None)  # rebuilt from the parameters at initialization
        for key, value in controller_state_defaults().items():
            self.add_state(f"_c_{key}", value)
        self.add_state("_c_dirty", False)  # the FMU state was restored: push it into the controller
        self.add_state("_samples", 0)  # samples taken since initialization
        self.add_state("_t0", 0.0)  # start time: samples fall on t0 + k update_interval
        self.add_state("_cmd", np.zeros(2 * nt))  # [u; u'] held on the outputs
        self.add_state("_pending", np.zeros(2 * nt))  # hold_mode 1: the command of the last sample

    # ------------------------------------------------------------------ to implement
    def model_kind(self) -> str:
        """The catalog kind (``CTC``, ``Lyapunov``...), for descriptions."""
        return self.kind

    def declare_parameters(self) -> None:
        raise NotImplementedError

    def make_controller(self):
        raise NotImplementedError

    def declare_diagnostics(self) -> None:
        """Declare extra outputs (guard counters, estimates...)."""

    def set_diagnostics(self, ctrl, out) -> None:
        """Set the extra outputs after a sample."""

    # ------------------------------------------------------------------ helpers
    def vector(self, name: str) -> np.ndarray:
        return np.array(getattr(self, name), dtype=float)

    def limit(self):
        v = float(getattr(self, "voltage_limit", 0.0))
        return None if v == 0.0 else v

    def measurement(self):
        Measurement, Reference = _measurement_types()
        d = self.__dict__
        if self._info.n_beta:
            beta, beta_dot = d["beta"].copy(), d["beta_dot"].copy()
        else:
            beta, beta_dot = np.zeros(0), np.zeros(0)
        m = Measurement(d["theta"].copy(), d["theta_dot"].copy(), beta, beta_dot)
        r = Reference(d["theta_ref"].copy(), d["theta_ref_dot"].copy(), d["theta_ref_ddot"].copy())
        return m, r

    # ------------------------------------------------------------------ hooks
    def validate_parameters(self):
        code(self.hold_mode, "hold_mode", HOLD_MODES)
        self._ctrl = self.make_controller()

    def initialize(self):
        ctrl = self._ctrl
        ctrl.reset()
        self._pull(ctrl)
        self._samples = 0
        self._t0 = float(self._current_time)
        self._c_dirty = False
        # Outputs at t0 (for masters that read before the first step): what the first sample will
        # output, computed on a copy of the state, so that the first doStep starts from the same state.
        t0 = self._current_time
        m, r = self.measurement()
        saved = controller_state(ctrl)
        try:
            xc = ctrl.on_sample(t0, ctrl.xc, m, r)
            out = ctrl.output(t0, xc, m, r)
            self._set_command(out)
            self.set_diagnostics(ctrl, out)
        finally:
            restore_controller(ctrl, saved)
        self._pending[:] = self._cmd

    def _restore(self, state):
        super()._restore(state)
        self._c_dirty = True

    def _checked_after_step(self):
        # The controller's own state may hold NaN markers (the adaptive controller's "not yet" times);
        # what must be finite is what leaves the FMU.
        return self._names("output", "local")

    def _set_command(self, out) -> None:
        nt = self._info.n_theta
        self._cmd[:nt] = out.u
        if out.voltage is not None:
            self._cmd[nt:] = out.voltage
        self._publish()

    def _publish(self) -> None:
        nt = self._info.n_theta
        self.torque[:] = self._cmd[:nt]
        if self._info.has_motors:
            self.voltage[:] = self._cmd[nt:]

    def _pull(self, ctrl) -> None:
        state = controller_state(ctrl)
        self.__dict__.update(zip(_CTRL_ATTRS, map(state.__getitem__, _CTRL_STATE)))

    def step(self, t, h):
        ctrl = self._ctrl
        if self._c_dirty:
            restore_controller(ctrl, {k: getattr(self, f"_c_{k}") for k in _CTRL_STATE})
            self._c_dirty = False
        T = float(self.update_interval)
        if T > 0.0:
            t_sample = self._t0 + self._samples * T
            if t < t_sample - 1e-9 * T:
                return True  # between samples: hold
            span = T
        else:
            span = h
        m, r = self.measurement()
        out = ctrl.step(t, span, m, r)
        self._samples += 1
        self._pull(ctrl)
        nt = self._info.n_theta
        new = np.concatenate([out.u, out.voltage if out.voltage is not None else np.zeros(nt)])
        if int(self.hold_mode) == 1:
            self._cmd[:] = self._pending if self._samples > 1 else new  # nothing older at the first sample
            self._pending[:] = new
        else:
            self._cmd[:] = new
        self._publish()
        self.set_diagnostics(ctrl, out)
        return True


def controller_state_defaults() -> dict[str, Any]:
    return {"xc": np.zeros(0), "t_last": math.nan, "guard_count": 0, "hold_valid": False, "hold_t": math.nan,
            "hold_q": np.zeros(0), "hold_qd": np.zeros(0), "hold_Z0": np.zeros((0, 0)), "hold_U": np.zeros(0)}
