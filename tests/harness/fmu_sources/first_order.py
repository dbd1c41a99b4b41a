"""Harness test FMU: x_(k+1) = a*x_k + b*u_k per communication step, y = x (no direct feedthrough).

One multiply-add per step, so a test can redo the arithmetic by hand and compare with ==. Also
reports how it was stepped: ``steps`` (doStep calls), ``t_start`` and ``h_last`` (arguments of the
last doStep).
"""
from fmus.fmi import FlexarmSlave


class FirstOrder(FlexarmSlave):
    description = "discrete first-order system x+ = a x + b u (flexarm harness test FMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_input("u", unit="1", start=0.0, description="input u_k")
        self.add_parameter("a", unit="1", start=0.5, description="pole a")
        self.add_parameter("b", unit="1", start=1.0, variability="tunable", description="input gain b (tunable)")
        self.add_parameter("x0", unit="1", start=0.0, description="initial state")
        self.add_output("y", unit="1", start=0.0, description="state x_k")
        self.add_output("steps", unit="1", start=0.0, description="number of doStep calls")
        self.add_output("t_start", unit="s", start=-1.0, description="communication point of the last doStep")
        self.add_output("h_last", unit="s", start=0.0, description="step size of the last doStep")

    def initialize(self):
        self.y = self.x0

    def step(self, current_time, step_size):
        self.y = self.a * self.y + self.b * self.u
        self.steps += 1.0
        self.t_start = current_time
        self.h_last = step_size
