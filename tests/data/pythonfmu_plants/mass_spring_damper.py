"""A mass-spring-damper as a pythonfmu Co-Simulation FMU (built by the tests, not shipped)."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class MassSpringDamper(Fmi2Slave):
    """m x'' + c x' + k x = F, integrated with RK4 substeps in do_step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m, self.c, self.k = 1.0, 0.5, 2.0
        self.F = 0.0
        self.x, self.v = 0.0, 0.0
        self.register_variable(Real("m", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("c", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("k", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.tunable))
        self.register_variable(Real("F", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("v", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        n = 10
        h = step_size / n
        for _ in range(n):
            def f(x, v):
                return v, (self.F - self.c * v - self.k * x) / self.m
            k1 = f(self.x, self.v)
            k2 = f(self.x + h / 2 * k1[0], self.v + h / 2 * k1[1])
            k3 = f(self.x + h / 2 * k2[0], self.v + h / 2 * k2[1])
            k4 = f(self.x + h * k3[0], self.v + h * k3[1])
            self.x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            self.v += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return True
