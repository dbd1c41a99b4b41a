"""``flexarm bench``'s empty FMU: a FlexarmSlave with a 3-vector input, a 3-vector output and an empty step, so
that its doStep costs the flexarm mechanics alone (the guard around the step), timed against the bare
pythonfmu slave of bench_bare.py."""
from fmus.fmi import FlexarmSlave


class EmptySlave(FlexarmSlave):
    description = "FlexarmSlave with an empty step (flexarm bench)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_input("u", size=3, unit="1", start=0.0, description="input")
        self.add_output("y", size=3, unit="1", start=0.0, description="output")

    def step(self, current_time, step_size):
        pass
