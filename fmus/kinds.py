"""The parameters of each catalog FMU kind, declared once for both twins: the FMI 2.0 co-simulation slave
(fmus/slaves/<kind>.py) and its FMI 3.0 Model Exchange twin (fmus/slaves_me/<kind>.py) declare the same
parameters, with the same names, units, start values and checks, by calling what is here, so that a
scenario, a --set override, the monolithic and the continuous references (which read an FMU's parameter
values by name) mean the same thing on either path.

Duck-typed like fmus/glue.py: a slave is anything with the declaration methods (``add_parameter``,
``add_input``, ``add_output``), the ``require_*`` checks and its variables as attributes, which
fmus.fmi.FlexarmSlave and fmus.fmi3.MeModel both are. No FMU wrapper is imported here.

* the arm: :func:`declare_arm_parameters`, :func:`declare_backend`, :func:`arm_dynamics`,
  :func:`arm_initial_state`;
* the motors: :func:`declare_motor_parameters`, :func:`motor_bank`;
* the trajectory: :func:`declare_quintic`, :func:`quintic_of`;
* the controllers: :func:`declare_controller_inputs`, and one mixin per law (:class:`CTCParameters`,
  :class:`PIDParameters`, :class:`CEDParameters`, :class:`LyapunovParameters`, :class:`AdaptiveParameters`)
  giving ``declare_parameters``, ``check_parameters`` and, where the law has them, ``declare_diagnostics``
  and ``set_diagnostics``.
"""
from __future__ import annotations

import numpy as np

from controllers.adaptive import ch6_controller
from controllers.constructors import (C_STAR, CED_CONVENTIONS, CED_FEEDFORWARD, PID_FEEDFORWARD, controller_from_parameters,
                                      ctc_default_gains)
from controllers.estimation import TerminationRule
from controllers.lyapunov import t3776_case_controller
from controllers.trajectory import Quintic, table_trajectory
from plant.analysis import static_equilibrium
from plant.dynamics import GRAVITY_READINGS, Dynamics
from plant.errors import DescriptionError
from plant.motors import DCMotor, MotorBank
from plant.parameters import RobotInfo, default_EI, default_stiffness, plant_description
from plant.presets import CH6_PAYLOAD_TRUE, payload_from_table

from .catalog import BACKENDS, TRAJECTORY_TABLE
from .glue import code, codes_text, declare_payload, measurement_types, require_psd, require_rigid_body_inertia

__all__ = ["declare_arm_parameters", "declare_backend", "DEFAULT_BACKEND", "arm_dynamics", "arm_initial_state",
           "declare_motor_parameters", "motor_bank", "declare_quintic", "quintic_of", "declare_controller_inputs",
           "declare_voltage_limit", "declare_command_outputs",
           "LawParameters", "CTCParameters", "PIDParameters", "CEDParameters", "LyapunovParameters", "AdaptiveParameters",
           "A_UNITS", "A_NAMES"]


# ------------------------------------------------------------------------------------------------ the arm
def declare_arm_parameters(slave, info: RobotInfo) -> None:
    """Initial state, payload, gravity, springs (lumped stiffnesses or EI, and their scale), armature."""
    nt, nb = info.n_theta, info.n_beta
    tu, bu = list(info.theta_units), list(info.beta_units)
    joints = [info.joint(j) for j in range(nt)]
    q0 = info.q0
    slave.add_parameter("theta0", size=nt, unit=tu, start=q0[:nt], description=[f"initial angle of {j}" for j in joints])
    slave.add_parameter("theta_dot0", size=nt, unit=info.rate_units(tu), start=0.0,
                        description=[f"initial speed of {j}" for j in joints])
    if nb:
        slave.add_parameter("beta0", size=nb, unit=bu, start=q0[nt:],
                            description=[f"initial deflection: {lab}" for lab in info.beta_labels])
        slave.add_parameter("beta_dot0", size=nb, unit=info.rate_units(bu), start=0.0,
                            description=[f"initial deflection rate: {lab}" for lab in info.beta_labels])
        # Mishra 2022 Sec. IV: "The joints start from rest at 't = 0 second'": an arm at rest under its own
        # weight hangs at its static deflection (docs/flexible-twolink.md)
        slave.add_parameter("static_start", unit="1", start=0.0, min=0.0, max=1.0,
                            description="1: start at rest at the static deflection beta_s(theta0) of the arm held "
                                        "at theta0 (beta0 is then not used); 0: at beta0")
    declare_payload(slave, info, "payload", "payload (true plant)")
    slave.add_parameter("gravity", unit="m/s2", start=9.81, min=0.0,
                        description="gravitational acceleration along the preset's vertical")
    if nb:
        slave.add_parameter("gravity_reading", unit="1", start=0.0, min=0.0, max=len(GRAVITY_READINGS) - 1,
                            description="where gravity acts: " + codes_text(GRAVITY_READINGS)
                                        + " (plane: on every coordinate; joints: the rigid arm's gravity on the "
                                          "joint rows only, plant.dynamics.Dynamics)")
    if info.slots:
        slave.add_parameter("stiffness", size=len(info.slots), unit=[s.stiffness_unit for s in info.slots],
                            start=default_stiffness(info),
                            description=[f"stiffness of the {s.label} (beta[{k + 1}])" for k, s in enumerate(info.slots)])
    if info.flexible:
        slave.add_parameter("EI", unit="N.m2", start=default_EI(info),
                            description="flexural rigidity EI of the assumed-mode links")
    if nb:
        slave.add_parameter("stiffness_scale", unit="1", start=1.0,
                            description="factor on every spring (rigid-limit studies)")
    slave.add_parameter("armature", size=nt, unit="kg.m2",
                        start=[float(m.reflected_inertia) for m in info.desc.motors] if info.has_motors else 0.0,
                        description=[f"reflected rotor inertia N^2 J_m on {j}" for j in joints])


DEFAULT_BACKEND = "lagrange"
"""The plant's dynamics kernel unless a scenario says otherwise: one that every host has (numpy only), so a
result does not depend on whether the importing machine happens to have Pinocchio ("auto" does: the kernels
agree to ~3e-15 rad per step, which an unstable run amplifies)."""


def declare_backend(slave) -> None:
    """The ``backend`` parameter (default :data:`DEFAULT_BACKEND`) and the ``backend_used`` output: the code
    of the kernel that ran (never "auto"), set at initialization, so a result says which one made it."""
    slave.add_parameter("backend", unit="1", start=float(BACKENDS.index(DEFAULT_BACKEND)), min=0.0,
                        max=len(BACKENDS) - 1,
                        description="dynamics kernel: " + codes_text(BACKENDS)
                                    + " (auto: Pinocchio when installed, else lagrange; default lagrange, which "
                                      "needs numpy only)")
    # a Model Exchange output names the states it depends on: none (fixed at initialization)
    me = {"states": ()} if hasattr(slave, "add_continuous_state") else {}
    slave.add_output("backend_used", unit="1", initial="calculated", variability="discrete",
                     description="dynamics kernel that ran (code as for backend, never auto): "
                                 + codes_text(BACKENDS), **me)


def arm_initial_state(slave, info: RobotInfo, dyn: Dynamics | None = None) -> np.ndarray:
    """[theta0; beta0; theta_dot0; beta_dot0] from the parameters; with ``static_start`` = 1 beta0 is the static
    deflection at theta0 of ``dyn`` (the arm being run: plant.analysis.static_equilibrium)."""
    nb = info.n_beta
    beta0 = slave.beta0 if nb else []
    if nb and dyn is not None and int(getattr(slave, "static_start", 0)):
        beta0, _ = static_equilibrium(dyn, slave.theta0)
    parts = [slave.theta0, beta0, slave.theta_dot0, slave.beta_dot0 if nb else []]
    return np.concatenate([np.asarray(p, dtype=float) for p in parts])


def arm_dynamics(slave, info: RobotInfo) -> Dynamics:
    """The true arm's dynamics from the parameter values, each checked (ParameterError or ValueError naming
    the parameter): payload, springs, the backend code, and an inertia matrix I*(q0) that is positive definite."""
    slave.require_nonnegative("payload_mass", "armature")
    require_rigid_body_inertia(slave, "payload_inertia", info.desc.payload)
    if info.slots:
        slave.require_positive("stiffness")
    if info.flexible:
        slave.require_positive("EI")
    if info.n_beta:
        slave.require_positive("stiffness_scale")
    backend = code(slave.backend, "backend", BACKENDS)
    try:
        desc = plant_description(
            info, gravity=slave.gravity, payload_mass=slave.payload_mass, payload_com=slave.payload_com,
            payload_inertia=slave.payload_inertia, stiffness=getattr(slave, "stiffness", ()),
            stiffness_scale=getattr(slave, "stiffness_scale", 1.0), EI=getattr(slave, "EI", None),
            armature=slave.armature)
    except DescriptionError as exc:
        raise ValueError(f"the parameters give no valid robot: {exc}") from None
    reading = code(slave.gravity_reading, "gravity_reading", GRAVITY_READINGS) if info.n_beta else "plane"
    try:
        dyn = Dynamics(desc, backend=backend, gravity_reading=reading)
    except ValueError as exc:
        raise ValueError(f"gravity_reading / backend: {exc}") from None
    slave.backend_used = float(BACKENDS.index(dyn.backend_name))  # "auto" resolved: what this host ran
    q0 = arm_initial_state(slave, info)[:info.nq]
    eig = np.linalg.eigvalsh(dyn.mass_matrix(q0))
    if not eig[0] > 1e-12 * eig[-1]:
        raise ValueError(f"the inertia matrix I*(q0) is not positive definite (smallest eigenvalue "
                         f"{eig[0]:.3g}): check armature, payload_* and the initial pose")
    return dyn


# ------------------------------------------------------------------------------------------------ the motors
_MOTOR_FIELDS = (
    ("resistance", "Ohm", "armature resistance R"),
    ("torque_constant", "N.m/A", "torque constant K_t"),
    ("back_emf_constant", "V.s/rad", "back-EMF constant K_v"),
    ("gear_ratio", "1", "gear ratio N (motor angle / joint angle)"),
    ("damping", "N.m.s/rad", "viscous damping D_m (motor side)"),
    ("inductance", "H", "armature inductance L (0: reduced model 3.54)"),
    ("shaft_stiffness", "N.m/rad", "shaft stiffness S (motor side, to ground)"),
)


def declare_motor_parameters(slave, info: RobotInfo, inductance_max: float | None = None) -> None:
    """Per motor: R, K_t, K_v, N, D_m, L, S and the voltage limit, started at the preset's motors.
    ``inductance_max``: an upper bound on L (the Model Exchange twin takes the reduced model only: 0)."""
    nt = info.n_theta
    motors = info.desc.motors
    m = [f"motor {j + 1}" for j in range(nt)]
    for name, unit, what in _MOTOR_FIELDS:
        bound = inductance_max if name == "inductance" else None
        slave.add_parameter(name, size=nt, unit=unit, start=[getattr(mo, name) for mo in motors], max=bound,
                            description=[f"{what} of {x}" for x in m])
    slave.add_parameter("voltage_limit", size=nt, unit="V",
                        start=[0.0 if mo.voltage_limit is None else mo.voltage_limit for mo in motors],
                        description=[f"supply voltage limit (0: none) of {x}" for x in m])


def motor_bank(slave) -> MotorBank:
    """The motor bank of the parameter values, each checked."""
    slave.require_positive("resistance", "torque_constant", "gear_ratio")
    slave.require_nonnegative("back_emf_constant", "damping", "inductance", "shaft_stiffness", "voltage_limit")
    return MotorBank(
        DCMotor(inertia=0.0, damping=d, resistance=r, torque_constant=kt, back_emf_constant=kv, gear_ratio=n,
                inductance=ll, shaft_stiffness=s, voltage_limit=None if lim == 0 else lim, name=f"motor {j + 1}")
        for j, (d, r, kt, kv, n, ll, s, lim) in enumerate(zip(
            slave.damping, slave.resistance, slave.torque_constant, slave.back_emf_constant, slave.gear_ratio,
            slave.inductance, slave.shaft_stiffness, slave.voltage_limit)))


# ------------------------------------------------------------------------------------------------ the trajectory
def declare_quintic(slave, info: RobotInfo) -> Quintic:
    """``theta_r0``, ``delta``, ``tf`` started at the preset's printed table; returns that table's quintic."""
    nt = info.n_theta
    quintic, _ = table_trajectory(TRAJECTORY_TABLE[info.name])
    tu = list(info.theta_units)
    j = [f"joint {k + 1}" for k in range(nt)]
    slave.add_parameter("theta_r0", size=nt, unit=tu, start=quintic.theta_r0,
                        description=[f"start of the reference of {x}" for x in j])
    slave.add_parameter("delta", size=nt, unit=tu, start=quintic.delta,
                        description=[f"displacement of the reference of {x}" for x in j])
    slave.add_parameter("tf", size=nt, unit="s", start=quintic.tf,
                        description=[f"duration of the motion of {x}" for x in j])
    return quintic


def quintic_of(slave) -> Quintic:
    slave.require_positive("tf")
    return Quintic.from_deltas(slave.theta_r0, slave.delta, slave.tf)


# ------------------------------------------------------------------------------------------------ the controllers
def declare_controller_inputs(slave, info: RobotInfo) -> None:
    """theta, theta_dot, beta, beta_dot (with vibratory coordinates), theta_ref and its two derivatives."""
    nt, nb = info.n_theta, info.n_beta
    tu, bu = list(info.theta_units), list(info.beta_units)
    joints = [info.joint(j) for j in range(nt)]
    slave.add_input("theta", size=nt, unit=tu, start=info.q0[:nt], description=[f"measured angle of {j}" for j in joints])
    slave.add_input("theta_dot", size=nt, unit=info.rate_units(tu), start=0.0,
                    description=[f"measured speed of {j}" for j in joints])
    if nb:
        slave.add_input("beta", size=nb, unit=bu, start=info.q0[nt:],
                        description=[f"measured deflection: {lab}" for lab in info.beta_labels])
        slave.add_input("beta_dot", size=nb, unit=info.rate_units(bu), start=0.0,
                        description=[f"measured deflection rate: {lab}" for lab in info.beta_labels])
    slave.add_input("theta_ref", size=nt, unit=tu, start=info.theta_ref0,
                    description=[f"reference angle of {j}" for j in joints])
    slave.add_input("theta_ref_dot", size=nt, unit=info.rate_units(tu), start=0.0,
                    description=[f"reference speed of {j}" for j in joints])
    slave.add_input("theta_ref_ddot", size=nt, unit=[u + "/s2" for u in tu], start=0.0,
                    description=[f"reference acceleration of {j}" for j in joints])


def declare_voltage_limit(slave, info: RobotInfo) -> None:
    """The controller's own symmetric clip of the armature voltages (robots with motors)."""
    if info.has_motors:
        slave.add_parameter("voltage_limit", unit="V", start=0.0, min=0.0,
                            description="symmetric armature voltage limit (0: none)")


def declare_derivative_handoff(slave) -> None:
    """``derivative_to_plant``: hand the law's derivative gain to the plant (controllers.base
    Controller.speed_feedback). Declared by both twins so that a scenario runs on either; the Model Exchange
    twin evaluates the law continuously, where the switch changes nothing."""
    slave.add_parameter("derivative_to_plant", unit="1", start=0.0, min=0.0, max=1.0,
                        description="0: command held over the step; 1: the law's d u/d theta_dot goes to the "
                                    "plant, which integrates u_k + G (theta_dot - theta_dot_k) in its step (CTC, CED; Adaptive: "
                                    "the cancelled motor damping)")


def declare_command_outputs(slave, info: RobotInfo, **dependence) -> None:
    """``voltage`` (robots with motors) and ``torque``: the command of the law. ``dependence``: the Model
    Exchange twin's feedthrough (``depends_on``), none for the sampled co-simulation slave."""
    nt = info.n_theta
    if info.has_motors:
        slave.add_output("voltage", size=nt, unit="V", initial="calculated", **dependence,
                         description=[f"armature voltage of motor {j + 1} (clipped)" for j in range(nt)])
    slave.add_output("torque", size=nt, unit=info.force_units, initial="calculated", **dependence,
                     description=[f"generalized input u asked for at {info.joint(j)} (u = K_t u')" for j in range(nt)])


class LawParameters:
    """What every law mixin offers (the hooks a controller slave calls)."""

    kind = "controller"
    integral_switch: dict[str, float] = {}
    """Parameter values that give the law its largest state (the Model Exchange twin declares that many
    continuous states: an FMU's state count cannot follow a parameter)."""

    def model_kind(self) -> str:
        """The catalog kind (``CTC``, ``Lyapunov``...)."""
        return self.kind

    def declare_parameters(self) -> None:
        raise NotImplementedError

    def check_parameters(self) -> None:
        """Raise ParameterError naming a parameter whose value the law cannot take."""

    def declare_diagnostics(self) -> None:
        """Declare extra outputs (guard counters, estimates...), with ``derived=True`` (the co-simulation slave
        computes them from the controller's state when they are read, not at every step)."""

    def set_diagnostics(self, ctrl) -> None:
        """Set the extra outputs from the controller's state (when read; at initialization)."""

    def make_controller(self):
        """The Controller the parameter values describe (controllers.constructors, the constructor the
        references use too); ``parameter_values()`` is the slave base's."""
        return controller_from_parameters(self.model_kind(), self._info.name, self.parameter_values())

    def measurement(self):
        """(Measurement, Reference) of the inputs: slices of one copy of them (the law may keep them, e.g. in
        its parameter hold; the next setReal does not touch them)."""
        Measurement, Reference = measurement_types()
        nt, nb = self._info.n_theta, self._info.n_beta
        d = self.__dict__
        hot = d.get("_hot")  # the co-simulation slave's input buffer (built at its first step)
        # theta, theta_dot, [beta, beta_dot,] theta_ref, theta_ref_dot, theta_ref_ddot: the inputs in order
        x = hot.inputs.copy() if hot is not None else np.concatenate([d[n] for n in self._measured_names()])
        a = 2 * nt
        if nb:
            beta, beta_dot = x[a:a + nb], x[a + nb:a + 2 * nb]
            a += 2 * nb
        else:
            beta = beta_dot = x[a:a]
        m = Measurement(x[:nt], x[nt:2 * nt], beta, beta_dot)
        r = Reference(x[a:a + nt], x[a + nt:a + 2 * nt], x[a + 2 * nt:a + 3 * nt])
        return m, r

    def _measured_names(self) -> tuple[str, ...]:
        beta = ("beta", "beta_dot") if self._info.n_beta else ()
        return ("theta", "theta_dot") + beta + ("theta_ref", "theta_ref_dot", "theta_ref_ddot")


class CTCParameters(LawParameters):
    """Computed torque (paper eqs 26-27, 31) on the assumed model: Kp, Kv, KI per joint, the assumed payload."""

    kind = "CTC"
    integral_switch = {"KI": 1.0}

    def declare_parameters(self):
        info = self._info
        nt = info.n_theta
        kp, kv, ki = ctc_default_gains(info.name, nt)
        j = [info.joint(k) for k in range(nt)]
        self.add_parameter("Kp", size=nt, unit="1/s2", start=kp, description=[f"proportional gain of {x}" for x in j])
        self.add_parameter("Kv", size=nt, unit="1/s", start=kv, description=[f"derivative gain of {x}" for x in j])
        self.add_parameter("KI", size=nt, unit="1/s3", start=ki,
                           description=[f"integral gain of {x} (0 on every joint: PD)" for x in j])
        body, mass = None, None
        if info.name.startswith("ch6"):
            body = payload_from_table(CH6_PAYLOAD_TRUE)
        elif info.name.startswith("t3776"):
            mass = 68.0
        declare_payload(self, info, "assumed_payload", "payload the controller's model assumes", mass=mass,
                        body=body)

    def check_parameters(self):
        self.require_positive("Kp")
        self.require_nonnegative("Kv", "KI", "assumed_payload_mass")
        require_psd(self, "assumed_payload_inertia")


class PIDParameters(LawParameters):
    """Independent-joint PD/PID (paper eq 31), optional gravity feed-forward of the assumed model."""

    kind = "PID"
    integral_switch = {"KI": 1.0}

    def declare_parameters(self):
        info = self._info
        nt = info.n_theta
        kp, kv = np.array([289.0, 121.0])[:nt], np.array([34.0, 22.0])[:nt]
        j = [info.joint(k) for k in range(nt)]
        self.add_parameter("Kp", size=nt, unit="N.m/rad", start=kp, description=[f"proportional gain of {x}" for x in j])
        self.add_parameter("Kv", size=nt, unit="N.m.s/rad", start=kv, description=[f"derivative gain of {x}" for x in j])
        self.add_parameter("KI", size=nt, unit="N.m/(rad.s)", start=kp * kv,
                           description=[f"integral gain of {x} (eq 31: Kp Kv; 0 on every joint: PD)" for x in j])
        self.add_parameter("gravity_feedforward", unit="1", start=0.0, min=0.0, max=2.0,
                           description="static load feed-forward: " + codes_text(PID_FEEDFORWARD))
        declare_payload(self, info, "assumed_payload", "payload the feed-forward model assumes")

    def check_parameters(self):
        self.require_nonnegative("Kp", "Kv", "KI", "assumed_payload_mass")
        require_psd(self, "assumed_payload_inertia")


class CEDParameters(LawParameters):
    """The CED modal PD/PID (paper §III), designed at a representative point; the designed gain matrices
    are outputs."""

    kind = "CED"
    integral_switch = {"pid": 1.0}

    def declare_parameters(self):
        info = self._info
        quintic, _ = table_trajectory(TRAJECTORY_TABLE[info.name])
        th, thd, _ = quintic.evaluate(0.5 * quintic.t_final)
        j = [info.joint(k) for k in range(info.n_theta)]
        self.add_parameter("Kp_diag", size=2, unit="N.m/rad", start=[289.0, 121.0],
                           description=[f"chosen diagonal entry of Kp for {x} (Table 3)" for x in j])
        self.add_parameter("theta_2e", unit="rad", start=0.0, description="error bound of the design (Table 3: 0 or 0.1)")
        self.add_parameter("pid", unit="1", start=0.0, min=0.0, max=1.0, description="1: add K_I of eq 31 (PID)")
        self.add_parameter("convention", unit="1", start=0.0, min=0.0, max=1.0,
                           description="frozen coefficients: " + codes_text(CED_CONVENTIONS))
        self.add_parameter("feedforward", unit="1", start=0.0, min=0.0, max=2.0,
                           description="feed-forward: " + codes_text(CED_FEEDFORWARD))
        self.add_parameter("design_theta", size=2, unit="rad", start=th,
                           description=[f"design-point angle of {x}" for x in j])
        self.add_parameter("design_theta_dot", size=2, unit="rad/s", start=thd,
                           description=[f"design-point speed of {x}" for x in j])
        declare_payload(self, info, "assumed_payload", "payload the design assumes")

    def declare_diagnostics(self):
        for name, unit, what in (("gain_Kp", "N.m/rad", "Kp"), ("gain_Kv", "N.m.s/rad", "Kv"),
                                 ("gain_KI", "N.m/(rad.s)", "KI (0 for PD)")):
            self.add_output(name, size=4, unit=unit, initial="calculated", derived=True,
                            description=[f"designed {what} entry ({r}, {c})" for r in (1, 2) for c in (1, 2)])

    def check_parameters(self):
        self.require_positive("Kp_diag")
        self.require_nonnegative("theta_2e", "assumed_payload_mass")
        require_psd(self, "assumed_payload_inertia")

    def set_diagnostics(self, ctrl):
        self.gain_Kp[:] = np.ravel(ctrl.Kp)
        self.gain_Kv[:] = np.ravel(ctrl.Kv)
        self.gain_KI[:] = 0.0 if ctrl.KI is None else np.ravel(ctrl.KI)


class LyapunovParameters(LawParameters):
    """The modified Lyapunov law of report Ch. 5 (eq 5.46): gains over [theta; beta] in the report's sign,
    Q = blkdiag(Q1, Q2, Q3), C*, the eta guard and its regulariser, the assumed payload."""

    kind = "Lyapunov"

    def declare_parameters(self):
        info = self._info
        case = int(info.name[-1])
        ref = t3776_case_controller(case)
        coords = [info.joint(k) for k in range(info.n_theta)] + list(info.beta_labels)
        n = len(coords)
        Q = ref.Q.diagonal()
        for name, unit, value, what in (("Kp", "1/s2", ref.kp, "position gain (< 0)"),
                                        ("Kv", "1/s", ref.kv, "velocity gain (< 0)"),
                                        ("KI", "1/s3", ref.ki, "integral gain (> 0)"),
                                        ("Q1", "1", Q[:n], "Q1 (position block of Q)"),
                                        ("Q2", "1", Q[n:2 * n], "Q2 (velocity block of Q)"),
                                        ("Q3", "1", Q[2 * n:], "Q3 (integral block of Q)")):
            self.add_parameter(name, size=n, unit=unit, start=value, description=[f"{what} on {c}" for c in coords])
        self.add_parameter("c_star", unit="1", start=float(C_STAR.index(ref.c_star)), min=0.0, max=1.0,
                           description="C* of eq 5.46: " + codes_text(C_STAR) + " (C+ of eq 5.49)")
        self.add_parameter("eta_threshold", unit="1", start=ref.eta_threshold, min=0.0,
                           description="u3 = 0 when eta' eta is at or below this")
        self.add_parameter("eta_damping", unit="1", start=ref.eta_damping, min=0.0,
                           description="delta of the damped u3 = -(mu / (eta' eta + delta)) eta (0: eq 5.60)")
        declare_payload(self, info, "assumed_payload", "payload the controller's model assumes", mass=68.0)

    def declare_diagnostics(self):
        self.add_output("guard_count", unit="1", initial="calculated", derived=True,
                        description="evaluations with eta' eta at or below eta_threshold (u3 = 0)")

    def check_parameters(self):
        self.require_nonnegative("assumed_payload_mass", "eta_threshold", "eta_damping")
        require_psd(self, "assumed_payload_inertia")

    def set_diagnostics(self, ctrl):
        self.guard_count = float(ctrl.guard_count)


A_UNITS = ["kg"] + ["kg.m"] * 3 + ["kg.m2"] * 6
A_NAMES = ["m", "m r_x", "m r_y", "m r_z", "I_pxx", "I_pxy", "I_pxz", "I_pyy", "I_pyz", "I_pzz"]


class AdaptiveParameters(LawParameters):
    """The payload-adaptive controller of report §6.3 (or its non-adaptive variant, build setting
    ``adaptive``): gains, the least-squares settings, the initial estimate, the §6.5 parameter hold and the
    §6.6 termination; diagnostics: the estimate, trace(R), whether it estimates and when it stopped."""

    def model_kind(self) -> str:
        return "Adaptive" if self.settings.get("adaptive", True) else "NonAdaptive"

    def declare_parameters(self):
        info = self._info
        adaptive = self.settings.get("adaptive", True)
        ref = ch6_controller(info.name, adaptive=adaptive)
        coords = [info.joint(k) for k in range(info.n_theta)] + list(info.beta_labels)
        self.add_parameter("Kp", size=len(coords), unit="1/s", start=ref.kp,
                           description=[f"gain on the velocity error of {c} (report's K_p, eq 6.71)" for c in coords])
        self.add_parameter("KI", size=len(coords), unit="1/s2", start=ref.ki,
                           description=[f"gain on the position error of {c} (report's K_I)" for c in coords])
        self.add_parameter("rho", unit="1", start=ref.rho, description="weight of the tracking part of V (eq 6.83)")
        self.add_parameter("alpha1", unit="1", start=ref.alpha1, description="decay rate of the u3 condition (6.101)")
        self.add_parameter("sigma", unit="1/s", start=ref.sigma, min=0.0, description="forgetting rate (6.42)")
        self.add_parameter("R0", unit="1", start=float(ref.R0), description="initial R = R0 I (6.52)")
        self.add_parameter("initial_estimate", size=10, unit=A_UNITS, start=ref.a0,
                           description=[f"initial payload estimate {n} (eq 6.14, about the gripper point)"
                                        for n in A_NAMES])
        self.add_parameter("model_update_interval", unit="s", start=0.0, min=0.0,
                           description="parameter-hold interval of the model terms (0: continuous; mode A)")
        self.add_parameter("termination_threshold", unit="1", start=0.0, min=0.0,
                           description="stop estimating when trace(R) falls by less than this per update (0: never)")
        self.add_parameter("u3_guard", unit="1", start=ref.u3_guard, min=0.0,
                           description="e_theta' e_theta at or below which u3 = 0 ((rad/s)^2)")

    def declare_diagnostics(self):
        self.add_output("payload_estimate", size=10, unit=A_UNITS, initial="calculated", derived=True,
                        description=[f"payload estimate {n}" for n in A_NAMES])
        self.add_output("trace_R", unit="1", initial="calculated", derived=True,
                        description="trace of the covariance R")
        self.add_output("estimating", unit="1", initial="calculated", derived=True,
                        description="1 while the payload is estimated")
        self.add_output("estimation_stop_time", unit="s", initial="calculated", derived=True,
                        description="time estimation stopped (-1: not stopped)")
        self.add_output("trace_R_at_stop", unit="1", initial="calculated", derived=True,
                        description="trace(R) when estimation stopped (-1: not stopped)")
        self.add_constant("_diagnostics", [])  # [estimator state, estimate, trace R] of the last evaluation

    def check_parameters(self):
        self.require_positive("rho", "alpha1", "R0")
        self._diagnostics = []

    def set_diagnostics(self, ctrl):
        # What ctrl.estimation_summary(xc) reports, from one unpacking of the estimator state (the same
        # functions on the same numbers), and only when that state changed since the last evaluation: it is
        # frozen once estimation stops, and between model updates of the parameter hold.
        xc = ctrl.xc
        est = xc[ctrl._sl["est"]]
        memo = self._diagnostics
        if memo and np.array_equal(memo[0], est):
            a, trace = memo[1], memo[2]
        else:
            Lam, eta = ctrl.ls.unpack(est)
            a, trace = ctrl.ls.estimate(Lam, eta), ctrl.ls.trace_R(Lam)
            memo[:] = (est.copy(), a, trace)
        term = xc[ctrl._sl["term"]]
        stopped = TerminationRule.stopped(term)
        self.payload_estimate[:] = a
        self.trace_R = float(trace)
        self.estimating = 1.0 if ctrl.estimating(xc) else 0.0
        self.estimation_stop_time = float(term[5]) if stopped else -1.0
        self.trace_R_at_stop = float(term[6]) if stopped else -1.0
