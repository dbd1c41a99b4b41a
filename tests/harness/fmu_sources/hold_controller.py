"""Harness test FMU: a sampled controller with a parameter-hold part (update mode A).

At each doStep(t, h): if a refresh is due, z <- u (the "model quantity", refreshed every
model_update_interval, counted in its own steps: every round(interval / h) steps; interval 0 means
every step); then y = -gain*u - kz*z, held until the next step (no direct feedthrough). Like the
flexarm controller FMUs, its initial output (initial="calculated") is the command the first sample
would give, computed at initialization from the inputs it has then.
"""
from fmus.fmi import FlexarmSlave


class HoldController(FlexarmSlave):
    description = "sampled controller with parameter hold (flexarm harness test FMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_input("u", unit="1", start=0.0, description="measurement")
        self.add_parameter("gain", unit="1", start=0.5, description="gain on the fresh measurement")
        self.add_parameter("kz", unit="1", start=0.25, description="gain on the held measurement")
        self.add_parameter("model_update_interval", unit="s", start=0.0, min=0.0,
                           description="refresh interval of the held quantity (0: every step)")
        self.add_output("y", unit="1", initial="calculated", description="command")
        self.add_output("z", unit="1", start=0.0, description="held measurement")
        self.add_state("_k", 0)

    def initialize(self):
        self.z = self.u
        self.y = -self.gain * self.u - self.kz * self.z

    def step(self, current_time, step_size):
        every = 1 if self.model_update_interval <= 0 else max(1, round(self.model_update_interval / step_size))
        if self._k % every == 0:
            self.z = self.u
        self._k += 1
        self.y = -self.gain * self.u - self.kz * self.z
