"""Harness test FMU (plain pythonfmu, no fmus.fmi): an Integer output, for type-mismatch checks."""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real


class Counter(Fmi2Slave):
    description = "counts steps (flexarm harness test FMU)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.count = 0
        self.level = 0.0
        self.register_variable(Integer("count", causality=Fmi2Causality.output, variability=Fmi2Variability.discrete,
                                       initial=Fmi2Initial.exact, description="steps taken"))
        self.register_variable(Real("level", causality=Fmi2Causality.input, description="an input"))

    def do_step(self, current_time, step_size):
        self.count += 1
        return True
