"""``<Robot>PlantME``: the compliant arm of one preset, with the motors' rotor inertia, as an FMI 3.0 Model
Exchange FMU (the Model Exchange twin of ``<Robot>Plant``, fmus/slaves/plant.py).

Equations: report eqs 3.47-3.51 / 3.59 with q = [theta; beta] (plant.dynamics, any of its kernels)::

    I*(q) q_dd + f(q, q_d) + [0; K beta] = [tau; 0] + [tau_d; 0],   I* includes the rotor inertia N^2 J_m

States x = [theta; beta; theta_dot; beta_dot] (all outputs, no direct feedthrough; ``initial`` calculated
from ``theta0`` ... ``beta_dot0``), inputs the joint-side torque tau the motors deliver and a disturbance
tau_d, outputs also the tool point's position and velocity (plant.kinematics). The stiff motor damping needs
no coupling trick here (design §3.4): the motors' torque law is part of the one ODE the master integrates
with an implicit solver. Parameters: those of the co-simulation twin (fmus/kinds.py) less its internal
integrator and step.
"""
from fmus_me.fmi.bundle import use_bundled_packages

use_bundled_packages(__file__)  # before plant/controllers imports (docs/pythonfmu-quirks.md Q9)

import numpy as np
from pythonfmu3 import DefaultExperiment, Fmi3SlaveBase

from fmus_me.fmi3 import MeModel
from fmus_me.glue import robot_of
from fmus_me.kinds import arm_dynamics, arm_initial_state, declare_arm_parameters, declare_backend
from fmus_me.runtime_me import me_description
from plant.kinematics import tip_position, tip_velocity
from plant.parameters import robot_info


class ArmPlantME(MeModel, Fmi3SlaveBase):
    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        info = robot_info(robot_of(self))
        self.add_constant("_info", info)
        nt, nb = info.n_theta, info.n_beta
        self.description = me_description(info, "Plant", f"arm of preset {info.name} ({nt} joints, {nb} "
                                                          "vibratory coordinates)")
        self.default_experiment = DefaultExperiment(start_time=0.0, stop_time=0.1, tolerance=1e-6)
        tu, bu, fu = list(info.theta_units), list(info.beta_units), info.force_units
        joints = [info.joint(j) for j in range(nt)]

        self.add_input("torque", size=nt, unit=fu, description=[f"joint-side motor torque on {j}" for j in joints])
        self.add_input("disturbance", size=nt, unit=fu, description=[f"external torque on {j}" for j in joints])
        declare_arm_parameters(self, info)
        declare_backend(self)

        q0 = info.q0
        self.add_continuous_state("theta", size=nt, unit=tu, start=q0[:nt], output=True, initial="calculated",
                                  description=[f"angle of {j}" for j in joints])
        if nb:
            self.add_continuous_state("beta", size=nb, unit=bu, start=q0[nt:], output=True, initial="calculated",
                                      description=[f"deflection: {lab}" for lab in info.beta_labels])
        self.add_continuous_state("theta_dot", size=nt, unit=info.rate_units(tu), output=True, initial="calculated",
                                  description=[f"speed of {j}" for j in joints])
        if nb:
            self.add_continuous_state("beta_dot", size=nb, unit=info.rate_units(bu), output=True,
                                      initial="calculated",
                                      description=[f"deflection rate: {lab}" for lab in info.beta_labels])
        self.add_output("tip_position", size=3, unit="m", description=[f"tool point {ax} in the base frame" for ax in "xyz"])
        self.add_output("tip_velocity", size=3, unit="m/s",
                        description=[f"tool point velocity {ax} in the base frame" for ax in "xyz"])
        self.add_constant("_dyn", None)  # plant.dynamics.Dynamics, rebuilt from the parameters at initialization
        self.add_constant("_kin", None)  # work data of the tool-point kinematics
        self.add_constant("_ext", np.zeros(info.nq))  # [disturbance; 0]

    def validate_parameters(self):
        self._dyn = arm_dynamics(self, self._info)
        self._kin = self._dyn.model.create_data()

    def initialize(self):
        self._buf[self._state_idx] = arm_initial_state(self, self._info, self._dyn)

    def derivatives(self):
        ext = None
        if self.disturbance.any():  # the general path only when there is one (tau_ext): the same equations
            ext = self._ext
            ext[:self._info.n_theta] = self.disturbance
        return self._dyn.state_derivative(self.state_vector(), tau=self.torque, tau_ext=ext)

    def outputs(self):
        model, nq = self._dyn.model, self._info.nq
        x = self.state_vector()
        self.tip_position = tip_position(model, x[:nq], self._kin)
        self.tip_velocity = tip_velocity(model, x[:nq], x[nq:], self._kin)
