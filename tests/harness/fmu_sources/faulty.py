"""Harness test FMU: a first-order system whose step raises once t >= t_fail (fmus.fmi turns the
exception into a logged error and fmi2Discard)."""
from fmus.fmi import FlexarmSlave


class Faulty(FlexarmSlave):
    description = "first-order system failing at t >= t_fail (flexarm harness test FMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_input("u", unit="1", start=0.0, description="input")
        self.add_parameter("t_fail", unit="s", start=1.0, description="time from which every step fails")
        self.add_output("y", unit="1", start=0.0, description="state")

    def step(self, current_time, step_size):
        if current_time >= self.t_fail:
            raise RuntimeError(f"injected failure at t={current_time!r}")
        self.y = 0.5 * self.y + self.u
