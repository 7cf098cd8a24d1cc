"""A mass-spring-damper whose outputs are of every FMI 2.0 type, as a pythonfmu Co-Simulation
FMU (built by the tests, not shipped): the Reals x and v, an Integer counting the steps, a
Boolean saying whether the mass moves to the right, a String naming the direction. With
stop_at > 0, do_step returns False for the step that would pass it: pythonfmu then answers
fmi2Discard, fmi2Terminated true and the step's start as fmi2LastSuccessfulTime (the FMU ends
the simulation there)."""

from pythonfmu import (
    Boolean,
    Fmi2Causality,
    Fmi2Slave,
    Fmi2Variability,
    Integer,
    Real,
    String,
)


class MixedTypes(Fmi2Slave):
    """m x'' + c x' + k x = F, integrated with RK4 substeps in do_step."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m, self.c, self.k, self.stop_at = 1.0, 0.5, 2.0, -1.0
        self.F, self.x, self.v = 0.0, 0.0, 0.0
        self.steps, self.right, self.direction, self.gear = 0, False, "resting", 1
        for name in ("m", "c", "k", "stop_at"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("F", causality=Fmi2Causality.input))
        self.register_variable(Integer("gear", causality=Fmi2Causality.input,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Real("x", causality=Fmi2Causality.output))
        self.register_variable(Real("v", causality=Fmi2Causality.output))
        self.register_variable(Integer("steps", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(Boolean("right", causality=Fmi2Causality.output,
                                       variability=Fmi2Variability.discrete))
        self.register_variable(String("direction", causality=Fmi2Causality.output,
                                      variability=Fmi2Variability.discrete))

    def do_step(self, current_time, step_size):
        if 0 < self.stop_at < current_time + step_size + 1e-12:
            return False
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
        self.steps += 1
        self.right = self.v > 0
        self.direction = "right" if self.v > 0 else "left"
        return True
