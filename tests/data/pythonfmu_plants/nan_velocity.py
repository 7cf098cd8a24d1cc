"""A mass whose velocity output turns NaN at t_nan, with an OK status: an FMU that fails
silently, as a pythonfmu Co-Simulation FMU (built by the tests, not shipped)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class NanVelocity(Fmi2Slave):
    """m x'' = F (explicit Euler substeps); from t_nan on the output v is NaN."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m, self.t_nan = 1.0, 0.5
        self.F = 0.0
        self.x, self.v = 0.0, 0.0
        self.register_variable(Real("m", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("t_nan", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("F", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("v", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        n = 10
        h = step_size / n
        for _ in range(n):
            self.x, self.v = self.x + h * self.v, self.v + h * self.F / self.m
        if current_time + step_size >= self.t_nan:
            self.v = float("nan")
        return True
