"""``flexarm bench``'s baseline FMU: a bare pythonfmu slave (no flexarm mechanics) with three Real inputs, three
Real outputs and a do_step that does nothing, against which the empty FlexarmSlave (bench_empty.py) is timed."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class BareSlave(Fmi2Slave):
    description = "bare pythonfmu slave with an empty step (flexarm bench)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for k in range(1, 4):
            setattr(self, f"u{k}", 0.0)
            setattr(self, f"y{k}", 0.0)
            self.register_variable(Real(f"u{k}", causality=Fmi2Causality.input, description="input"))
            self.register_variable(Real(f"y{k}", causality=Fmi2Causality.output, description="output"))

    def do_step(self, current_time, step_size):
        return True
