"""Proof FMU for the shared FMI mechanics: two independent damped mass-spring oscillators.

m x'' + c x' + k x = f per oscillator, fixed-step RK4 inside each communication step
(``_demo_pkg.rk4_oscillator``, shipped in the FMU's resources/). Exercises vector variables, units,
an initial="calculated" direct-feedthrough output (acceleration depends on force), parameter checks,
internal state that is not a variable (the integrator state ``_x``), state save/restore and the
rollback of a failed step (``rollback_on_discard``).
"""
import numpy as np
from pythonfmu import DefaultExperiment

from _demo_pkg import acceleration, rk4_oscillator
from fmus.fmi import FlexarmSlave

N = 2


class DemoOscillator(FlexarmSlave):
    description = "Two independent damped mass-spring oscillators (flexarm FMI proof FMU)"
    default_experiment = DefaultExperiment(start_time=0.0, stop_time=2.0, step_size=0.01)
    rollback_on_discard = True  # the proof FMU shows the rollback of a failed step too (off by default)

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_input("force", size=N, unit="N", start=1.0, description="force applied to the mass")
        self.add_parameter("stiffness", size=N, unit="N/m", start=40.0, description="spring stiffness k")
        self.add_parameter("mass", size=N, unit="kg", start=1.0, description="moving mass m")
        self.add_parameter("damping", size=N, unit="N.s/m", start=0.8, description="viscous damping c")
        self.add_parameter("max_step", unit="s", start=1e-3, description="largest internal RK4 step")
        self.add_output("position", size=N, unit="m", start=0.0, description="mass displacement x")
        self.add_output("velocity", size=N, unit="m/s", start=0.0, description="mass velocity dx/dt")
        self.add_output("acceleration", size=N, unit="m/s2", initial="calculated",
                        depends_on={"force": "fixed"}, elementwise=True,
                        description="mass acceleration d2x/dt2 at the current force")
        self.add_state("_x", np.zeros((2, N)))  # integrator state [x; v], kept apart from the outputs
        self.add_state("_substeps", 0)

    def validate_parameters(self):
        self.require_positive("stiffness", "mass", "max_step")
        self.require_nonnegative("damping")

    def initialize(self):
        self._x[0], self._x[1] = self.position, self.velocity

    def step(self, current_time, step_size):
        x, v, n = rk4_oscillator(self._x[0], self._x[1], self.force, self.stiffness, self.mass,
                                 self.damping, step_size, self.max_step)
        self._x[0], self._x[1] = x, v
        self._substeps += n
        self.position[:], self.velocity[:] = x, v

    def update_outputs(self):
        self.acceleration[:] = acceleration(self._x[0], self._x[1], self.force, self.stiffness,
                                            self.mass, self.damping)
