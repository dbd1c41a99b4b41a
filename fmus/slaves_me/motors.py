"""``<Robot>MotorsME``: the armature-controlled DC motors of one preset (report eqs 3.52-3.56) as an FMI 3.0
Model Exchange FMU (the Model Exchange twin of ``<Robot>Motors``, fmus/slaves/motors.py), reduced model::

    i   = (u' - K_v N theta_dot) / R                       (3.52 with L = 0; u' clipped to voltage_limit)
    tau = N K_t i - N^2 D_m theta_dot - N^2 S theta        (3.53 times N, joint side)

(plant.motors.MotorBank). No states: ``torque`` and ``current`` depend directly on the inputs (elementwise),
and through the plant's theta_dot on the plant's states, so plant -> motors -> plant is no algebraic loop.
The rotor inertia N^2 J_m stays in the arm (``armature`` of ``<Robot>PlantME``), as eq 3.58 folds it into
Lambda1. ``inductance`` is declared for parity with the co-simulation twin, bounded to 0: the continuous loop
the seeds integrate is the reduced model, and an L > 0 motor would need the current as a state.
"""
from fmus_me.fmi.bundle import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

from pythonfmu3 import DefaultExperiment, Fmi3SlaveBase

from fmus_me.fmi3 import MeModel
from fmus_me.glue import robot_of
from fmus_me.kinds import declare_motor_parameters, motor_bank
from fmus_me.runtime_me import me_description
from plant.parameters import robot_info


class MotorBankME(MeModel, Fmi3SlaveBase):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(robot_of(self))
        if not info.has_motors:
            raise ValueError(f"preset {info.name} has no motors")
        self.add_constant("_info", info)
        nt = info.n_theta
        self.description = me_description(info, "Motors", f"the {nt} DC motors of preset {info.name}")
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, tolerance=1e-6)
        tu = list(info.theta_units)
        m = [f"motor {j + 1}" for j in range(nt)]
        self.add_input("voltage", size=nt, unit="V", description=[f"armature voltage of {x}" for x in m])
        self.add_input("theta", size=nt, unit=tu, start=info.q0[:nt],
                       description=[f"angle of joint {j + 1} (shaft spring)" for j in range(nt)])
        self.add_input("theta_dot", size=nt, unit=info.rate_units(tu),
                       description=[f"speed of joint {j + 1}" for j in range(nt)])
        declare_motor_parameters(self, info, inductance_max=0.0)
        self.add_output("current", size=nt, unit="A", elementwise=True, depends_on=("voltage", "theta_dot"),
                        states=(), description=[f"armature current of {x}" for x in m])
        self.add_output("torque", size=nt, unit=info.force_units, elementwise=True,
                        depends_on=("voltage", "theta", "theta_dot"), states=(),
                        description=[f"joint-side torque of {x} (rotor inertia excluded)" for x in m])
        self.add_constant("_bank", None)  # MotorBank, rebuilt from the parameters at initialization

    def validate_parameters(self):
        self._bank = motor_bank(self)

    def derivatives(self):
        return None

    def outputs(self):
        self.current, self.torque = self._bank.current_and_torque(self.voltage, self.theta, self.theta_dot)
