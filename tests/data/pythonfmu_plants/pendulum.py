"""A damped pendulum as a pythonfmu Co-Simulation FMU (built by the tests, not shipped).

m l^2 theta'' = u - c theta' - m g l sin(theta), integrated with RK4 substeps in do_step.
"""

import math

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class Pendulum(Fmi2Slave):
    """Torque-driven pendulum; theta is measured from the hanging position."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.mass, self.length, self.damping, self.gravity = 0.5, 0.4, 0.05, 9.81
        self.torque = 0.0
        self.theta, self.omega = 0.0, 0.0
        for name in ("mass", "length", "damping", "gravity"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.register_variable(Real("torque", causality=Fmi2Causality.input))
        self.register_variable(Real("theta", causality=Fmi2Causality.output))
        self.register_variable(Real("omega", causality=Fmi2Causality.output))

    def _rates(self, theta, omega):
        inertia = self.mass * self.length ** 2
        return omega, (self.torque - self.damping * omega
                       - self.mass * self.gravity * self.length * math.sin(theta)) / inertia

    def do_step(self, current_time, step_size):
        n = 10
        h = step_size / n
        for _ in range(n):
            k1 = self._rates(self.theta, self.omega)
            k2 = self._rates(self.theta + h / 2 * k1[0], self.omega + h / 2 * k1[1])
            k3 = self._rates(self.theta + h / 2 * k2[0], self.omega + h / 2 * k2[1])
            k4 = self._rates(self.theta + h * k3[0], self.omega + h * k3[1])
            self.theta += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
            self.omega += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        return True
