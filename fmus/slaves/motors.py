"""``<Robot>Motors``: the armature-controlled DC motors of one preset (report eqs 3.52-3.56), one per joint.

Per motor, with u' the armature voltage (clipped to ``voltage_limit``), theta and theta_dot the joint angle
and speed (motor angle = N theta)::

    L di/dt = u' - R i - K_v N theta_dot              (3.52; L = 0: i = (u' - K_v N theta_dot) / R)
    tau     = N K_t i - N^2 D_m theta_dot - N^2 S theta    (3.53 times N, joint side)

computed by :class:`plant.motors.MotorBank`. The rotor inertia N^2 J_m is not here: the arm carries it as
armature (``<Robot>Plant``), exactly as eq 3.58 folds it into Lambda1. ``torque`` and ``current`` depend
directly on the inputs (ModelStructure dependencies), so a master reads them after setting the inputs of a
communication point; ``torque_speed_derivative`` and ``torque_angle_derivative`` are the linear torque law
the plant integrates over the step (design §3.4, explained in fmus/slaves/plant.py): for L = 0 exactly
-N^2 (D_m + K_v K_t / R) and -N^2 S; for L > 0 the end-of-step sensitivity over the last communication
step (MotorBank.torque_speed_derivative(interval=h); before the first step, the default step).

With L > 0 the currents are states, advanced over each step with the inputs held by the exact solution of
eq 3.52 (plant.coupling.advance_currents), and start on their steady value at the initial inputs.
"""
from fmus.fmi import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

import numpy as np
from pythonfmu import DefaultExperiment

from fmus import runtime as rt
from fmus.fmi import FlexarmSlave
from fmus.catalog import ROBOT_PREFIX
from fmus.kinds import declare_motor_parameters, motor_bank
from plant.coupling import advance_currents
from plant.parameters import robot_info

STEP = 1e-3


class MotorBankSlave(FlexarmSlave):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(rt.robot_of(self))
        if not info.has_motors:
            raise ValueError(f"preset {info.name} has no motors")
        self.add_constant("_info", info)
        nt = info.n_theta
        self.description = f"{ROBOT_PREFIX[info.name]}Motors: the {nt} DC motors of preset {info.name}"
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, step_size=STEP)
        tu = list(info.theta_units)
        m = [f"motor {j + 1}" for j in range(nt)]
        self.add_input("voltage", size=nt, unit="V", description=[f"armature voltage of {x}" for x in m])
        self.add_input("theta", size=nt, unit=tu, start=info.q0[:nt],
                       description=[f"angle of joint {j + 1} (shaft spring)" for j in range(nt)])
        self.add_input("theta_dot", size=nt, unit=info.rate_units(tu),
                       description=[f"speed of joint {j + 1}" for j in range(nt)])
        self.add_input("voltage_speed_derivative", size=nt * nt, unit=[f"V.s/{a}" for _ in range(nt) for a in tu],
                       description=[f"d voltage of motor {i + 1} / d theta_dot of joint {j + 1} handed over by the "
                                    f"controller (0: voltage held over the step)" for i in range(nt) for j in range(nt)])

        declare_motor_parameters(self, info)

        fu = info.force_units
        self.add_output("current", size=nt, unit="A", initial="calculated", elementwise=True,
                        depends_on=["voltage", "theta_dot"], description=[f"armature current of {x}" for x in m])
        self.add_output("torque", size=nt, unit=fu, initial="calculated", elementwise=True,
                        depends_on=["voltage", "theta", "theta_dot"],
                        description=[f"joint-side torque of {x} (rotor inertia excluded)" for x in m])
        self.add_output("torque_speed_derivative", size=nt, unit=[f"{u}.s/{a}" for u, a in zip(fu, tu)],
                        initial="calculated", description=[f"d torque / d theta_dot of {x}" for x in m])
        # the controller's handed-over d u'/d theta_dot carried through d torque / d u' (row-major nt x nt)
        self.add_output("handed_speed_derivative", size=nt * nt,
                        unit=[f"{u}.s/{a}" for u in fu for a in tu], initial="calculated",
                        depends_on=["voltage", "voltage_speed_derivative"],
                        description=[f"d torque of {m[i]} / d theta_dot of joint {j + 1} handed over by the "
                                     f"controller" for i in range(nt) for j in range(nt)])
        self.add_output("torque_angle_derivative", size=nt, unit=[f"{u}/{a}" for u, a in zip(fu, tu)],
                        initial="calculated", description=[f"d torque / d theta of {x}" for x in m])
        self.add_state("_current", np.zeros(nt))  # armature currents (used where L > 0)
        self.add_state("_h", STEP)  # the last communication step (for the L > 0 torque law)
        self.add_constant("_bank", None)  # MotorBank, rebuilt from the parameters at initialization
        self.add_constant("_derivatives", {})  # step -> the torque law's derivatives (a function of it)

    def validate_parameters(self):
        self._bank = motor_bank(self)
        self._derivatives = {}

    def initialize(self):
        bank = self._bank
        self._current[:] = bank.current(self.voltage, self.theta_dot, bank.initial_state(self.voltage, self.theta_dot))
        self._h = STEP

    def step(self, t, h):
        self._current[:] = advance_currents(self._bank, self._current, self.voltage, self.theta_dot, h)
        self._h = h

    def update_outputs(self):
        bank = self._bank
        self.current[:], self.torque[:] = bank.current_and_torque(self.voltage, self.theta, self.theta_dot,
                                                                  self._current[bank.inductive])
        h = self._h
        derivatives = self._derivatives.get(h)
        if derivatives is None:  # constant for a constant step: computed once per step size
            if len(self._derivatives) > 8:
                self._derivatives.clear()
            derivatives = self._derivatives[h] = (bank.torque_speed_derivative(interval=h),
                                                  bank.torque_angle_derivative())
        self.torque_speed_derivative[:], self.torque_angle_derivative[:] = derivatives
        handed = self.voltage_speed_derivative
        if handed.any():
            nt = self._info.n_theta
            self.handed_speed_derivative[:] = np.ravel(bank.torque_voltage_derivative(self.voltage, interval=h)[:, None]
                                                       * handed.reshape(nt, nt))
        else:
            self.handed_speed_derivative[:] = 0.0
