"""A signal source without inputs, as a pythonfmu Co-Simulation FMU (built by the tests, not
shipped): it cannot be a plant (no input u), but it is a block, a disturbance d = a sin(t),
with an Integer count of its steps."""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real


class Sensor(Fmi2Slave):
    """d(t) = a sin(t) at the end of each step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a, self.d, self.ticks = 0.5, 0.0, 0
        self.register_variable(Real("a", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("d", causality=Fmi2Causality.output))
        self.register_variable(Integer("ticks", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        self.d = self.a * math.sin(current_time + step_size)
        self.ticks += 1
        return True
