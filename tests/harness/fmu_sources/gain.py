"""Harness test FMU: y = k*u, direct feedthrough (ModelStructure: y depends on u)."""
from fmus.fmi import FlexarmSlave


class Gain(FlexarmSlave):
    description = "static gain y = k u with direct feedthrough (flexarm harness test FMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_input("u", unit="1", start=0.0, description="input")
        self.add_parameter("k", unit="1", start=1.0, description="gain")
        self.add_output("y", unit="1", initial="calculated", depends_on=["u"], description="k u")

    def step(self, current_time, step_size):
        pass

    def update_outputs(self):
        self.y = self.k * self.u
