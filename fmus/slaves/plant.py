"""``<Robot>Plant``: the compliant arm of one preset, with the motors' rotor inertia, as an FMI 2.0 CS FMU.

Equations: report eqs 3.47-3.51 / 3.59 with q = [theta; beta] (plant.dynamics, any of its kernels)::

    I*(q) q_dd + f(q, q_d) + [0; K beta] = [tau; 0],     I* includes the reflected rotor inertia J = N^2 J_m

where tau is the joint-side torque the motors deliver; the motor side (armature current, back EMF, motor
damping) lives in ``<Robot>Motors`` (fmus/slaves/motors.py). Outputs: theta, theta_dot, beta, beta_dot, the
tool-point position and velocity (plant.kinematics).

The motor/arm power bond (design §3.4) -- why the split does not change the physics
----------------------------------------------------------------------------------------
Folded into the arm (eq 3.59) a motor with L = 0 contributes tau = K_t u' - D theta_dot - K_c theta, with an
electrical damping N^2 K_v K_t / R in D of up to 1.3e5 N m s/rad: against joint inertias of tens of
kg m^2 it is a pole near -D/J, -970 to -6140 1/s for the presets, i.e. a time constant of 0.2-1 ms. Split
naively (the motor FMU sends tau_k computed at theta_dot_k, the plant holds it over the step H) the exchange
is the explicit Euler method on that pole: unstable as soon as H D / J > 2, which is 0.3-2 ms here, so a
1 ms exchange diverges on the report's arms.

Method: a linear torque law (design §3.4, option 1). At each communication point the motor FMU sends,
besides the torque ``torque[j]`` at the step start, its derivatives ``torque_speed_derivative[j]``
(d tau / d theta_dot) and ``torque_angle_derivative[j]`` (d tau / d theta), and the plant integrates

    tau(theta, theta_dot) = torque_k + dtau/dtheta_dot (theta_dot - theta_dot_k)
                                     + dtau/dtheta (theta - theta_k) + disturbance

*inside* its step, as part of its own ODE, with its internal integrator (``integrator``: RK4 substeps of at
most ``internal_step``, or the L-stable SDIRK2). The stiff electrical damping thus becomes a term of the
plant's equations, handled at the plant's internal step, not at the communication step. For L = 0 the
motor law is exactly linear in (theta, theta_dot) for a voltage held over the step: dtau/dtheta_dot =
-N^2 (D_m + K_v K_t / R) and dtau/dtheta = -N^2 S, so the plant integrates *exactly* eq 3.59 with the
voltage held over the step, whatever H: the split changes no physics, and co-simulation equals the
monolithic integration of the same equations with the same internal method and step up to round-off
(docs/motor-arm-coupling.md measures it for communication steps 0.1-10 ms; tests/fmus/test_catalog.py
checks it). With L > 0 the motor sends the sensitivity of its end-of-step torque
(plant.motors.MotorBank.torque_speed_derivative(interval=H)), which is no longer exact: the current lags the
speed by L/R; the error is first order in H. The rotor inertia stays in the arm (``armature``), where the
report puts it (Lambda1 = Lambda1' + J, eq 3.58).

A controller may hand its own derivative gain over with its command (``derivative_to_plant``, Mishra's
flexible arm): ``handed_speed_derivative``, a full nt x nt matrix (row-major) added to the diagonal
dtau/dtheta_dot, so the law above holds with a full matrix (docs/flexible-twolink.md).

The inputs default to 0, so a plant without a motor FMU takes ``torque`` directly (the two-link presets'
ideal direct-drive motors: torque = voltage, no damping, nothing stiff to couple).

The Ch. 6 regression integrals (arms with an Adaptive controller kind: ch6-3link, ch6-6link). A sampled
adaptive controller needs running integrals of functions of the arm's state (Z0 and U of eqs 6.40-6.41);
held over its sample they are a left-endpoint rule against forces the plant applies continuously. With
``regression_integrals`` = 1 (default) the plant integrates the state parts of those integrands, for the
controller's known arm (the preset without payload), as extra components of its own step: same method, same
substeps, evaluated at every stage, never fed back (the state is bitwise what it is without them). Outputs
``regression_Xi``, ``regression_xi`` and the clock ``regression_time`` (fmus/runtime.py). The scenario
assembly switches them off when no controller reads them, so ch6 runs without an Adaptive controller (and
every other arm) pay nothing; the input ``regression_needed`` (the controller's, 0 once it stops estimating,
§6.6 termination) holds them over the steps where nothing reads them.

Parameters: initial state (``theta0``, ``beta0`` from plant.presets.initial_configuration, rates 0), the
payload (mass, centre of mass, centroidal inertia; checked positive semidefinite), ``gravity``, the lumped
spring stiffnesses in beta order (``stiffness``) or the links' ``EI`` (assumed modes), a ``stiffness_scale``
on every spring, the ``armature`` N^2 J_m per joint, the integrator and its step and the dynamics kernel.
Invalid values fail initialization with a message naming the parameter; so does an inertia matrix I*(q0)
that is not positive definite. A step whose integration fails (non-finite state, Newton failure) is rolled
back and reported as fmi2Discard (docs/pythonfmu-quirks.md Q1).
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

import numpy as np
from pythonfmu import DefaultExperiment

from fmus import runtime as rt
from fmus.fmi import FlexarmSlave
from fmus.catalog import INTEGRATORS, ROBOT_PREFIX
from fmus.kinds import arm_dynamics, arm_initial_state, declare_arm_parameters, declare_backend
from plant.coupling import CoupledArm
from plant.parameters import robot_info


class ArmPlant(FlexarmSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(rt.robot_of(self))
        self.add_constant("_info", info)
        nt, nb = info.n_theta, info.n_beta
        self.description = f"{ROBOT_PREFIX[info.name]}Plant: arm of preset {info.name} ({nt} joints, {nb} vibratory coordinates)"
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=1e-3)
        tu, bu, fu = list(info.theta_units), list(info.beta_units), info.force_units
        joints = [info.joint(j) for j in range(nt)]

        self.add_input("torque", size=nt, unit=fu, description=[
            f"joint-side motor torque on {j} at the step start (linear torque law, design 3.4)" for j in joints])
        self.add_input("torque_speed_derivative", size=nt, unit=[f"{u}.s/{a}" for u, a in zip(fu, tu)],
                       description=[f"d torque / d theta_dot of {j} (0: torque held over the step)" for j in joints])
        # a controller's derivative gain handed over with its command (derivative_to_plant), row-major nt x nt
        # (Mishra 2022's CED Kv is a full matrix); added to the diagonal above
        self.add_input("handed_speed_derivative", size=nt * nt, unit=[f"{u}.s/{a}" for u in fu for a in tu],
                       description=[f"d torque on {joints[i]} / d theta_dot of {joints[j]} handed over by the "
                                    f"controller (0: none)" for i in range(nt) for j in range(nt)])
        self.add_input("torque_angle_derivative", size=nt, unit=[f"{u}/{a}" for u, a in zip(fu, tu)],
                       description=[f"d torque / d theta of {j} (motor shaft spring)" for j in joints])
        self.add_input("disturbance", size=nt, unit=fu, description=[f"external torque on {j}" for j in joints])

        declare_arm_parameters(self, info)
        self.add_parameter("integrator", unit="1", start=0.0, min=0.0, max=len(INTEGRATORS) - 1,
                           description="internal integrator: " + rt.codes_text(INTEGRATORS))
        self.add_parameter("internal_step", unit="s", start=rt.DEFAULT_INTERNAL_STEP[info.name],
                           description="largest internal integration step (each doStep uses equal substeps)")
        declare_backend(self)

        self.add_output("theta", size=nt, unit=tu, initial="calculated", description=[f"angle of {j}" for j in joints])
        self.add_output("theta_dot", size=nt, unit=info.rate_units(tu), initial="calculated",
                        description=[f"speed of {j}" for j in joints])
        if nb:
            self.add_output("beta", size=nb, unit=bu, initial="calculated",
                            description=[f"deflection: {lab}" for lab in info.beta_labels])
            self.add_output("beta_dot", size=nb, unit=info.rate_units(bu), initial="calculated",
                            description=[f"deflection rate: {lab}" for lab in info.beta_labels])
        # the tool point is computed when read (a master reading it at its recording steps pays for it there)
        self.add_output("tip_position", size=3, unit="m", initial="calculated", derived=True,
                        description=[f"tool point {ax} in the base frame" for ax in "xyz"])
        self.add_output("tip_velocity", size=3, unit="m/s", initial="calculated", derived=True,
                        description=[f"tool point velocity {ax} in the base frame" for ax in "xyz"])

        rt.declare_regression_integrals(self, info)
        self.add_state("_x", np.zeros(2 * info.nq))  # [theta; beta; theta_dot; beta_dot]
        self.add_constant("_arm", None)  # plant.coupling.CoupledArm, rebuilt from the parameters at initialization
        self.add_constant("_integrand", None)  # the regression integrand when integrated (runtime.py)

    def validate_parameters(self):
        self.require_positive("internal_step")
        method = rt.code(self.integrator, "integrator", INTEGRATORS)
        self._arm = CoupledArm(arm_dynamics(self, self._info), method, self.internal_step)
        self._integrand = rt.regression_integrand(self, self._info)

    def initialize(self):
        self._x[:] = arm_initial_state(self, self._info, self._arm.dyn)
        if self._integrand is not None:
            self._I[:] = 0.0  # running integrals from the start time
        self._publish()
        self.update_derived_outputs()

    def step(self, t, h):
        nt = self._info.n_theta
        handed = self.handed_speed_derivative
        gain = self.torque_speed_derivative
        if handed.any():  # the full matrix: the motors' damping on the diagonal plus the handed gain
            gain = handed.reshape(nt, nt).copy()
            gain[np.diag_indices(nt)] += self.torque_speed_derivative
        if self._integrand is not None and self.regression_needed:
            self._x[:], self._I[:] = self._arm.advance_with_integrals(
                t, self._x, self._I, h, self._integrand, self.torque, gain,
                self.torque_angle_derivative, self.disturbance)
        else:
            self._x[:] = self._arm.advance(t, self._x, h, self.torque, gain,
                                           self.torque_angle_derivative, self.disturbance)
        self._publish()

    def _publish(self):
        nt, nq = self._info.n_theta, self._info.nq
        x = self._x
        self.theta[:], self.theta_dot[:] = x[:nt], x[nq:nq + nt]
        if nq > nt:
            self.beta[:], self.beta_dot[:] = x[nt:nq], x[nq + nt:]
        if self._integrand is not None:
            rt.publish_regression_integrals(self, self._I)

    def update_derived_outputs(self):
        nq = self._info.nq
        x = self._x
        self.tip_position[:], self.tip_velocity[:] = self._arm.tip(x[:nq], x[nq:])

