"""Actuators: the PWM modulator of Example A6 and the DC motor of eqs. A10-A11.

Use :class:`DCMotor` when the motor is not part of the plant FMU (the ``AGVDCMotor`` FMU
contains it).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from fmi_pd.errors import InputError
from fmi_pd.sim.block import Block, Signals

__all__ = ["PWM", "DCMotor"]


class PWM(Block):
    """A pulse-width modulator: ``+u_max`` for ``delta T``, then ``u_min``, in every period ``T``.

    At the start of each period ``[t0 + kT, t0 + (k+1)T)`` the input is sampled and held,
    and the duty cycle is ``delta = (u - u_min) / (u_max - u_min)`` clipped to ``[0, 1]``,
    so the mean of the output over the period equals the held input (clipped to the limits).
    ``T`` must be a multiple of the master step ``h``; the block outputs, over each step,
    the mean of the ideal waveform over that step: ``u_max`` or ``u_min``, except in the one
    step that contains the switching instant, which gets the mean of the two parts
    (``quantize=True`` rounds the switching instant to the grid instead, so that the output
    only takes the two levels but its period mean is exact only to ``(u_max - u_min) h / T``).

    Parameters
    ----------
    period : float
        ``T``, a multiple of the master step.
    u_max : float
        The high level.
    u_min : float, optional
        The low level; ``-u_max`` by default (a bipolar ``+-U`` modulator).
    quantize : bool
        Switch only at grid points.

    Input ``u``, output ``y``.

    Examples
    --------
    >>> pwm = PWM(period=0.01, u_max=10.0)
    >>> pwm.start(0.0, 0.001)
    >>> # input 5 -> duty 0.75: 7.5 steps high, then low
    >>> x = pwm.update(0.0, (np.zeros(1),), (np.full(1, 5.0),))
    >>> [float(pwm.outputs(n * 0.001, x, (np.full(1, 5.0),))[0][0]) for n in (0, 7, 8)]
    [10.0, 0.0, -10.0]
    """

    def __init__(self, period: float, u_max: float, u_min: float | None = None, *,
                 quantize: bool = False) -> None:
        self.period, self.u_max = float(period), float(u_max)
        self.u_min = -self.u_max if u_min is None else float(u_min)
        if not self.period > 0 or not self.u_max > self.u_min:
            raise InputError(f"PWM: need period > 0 and u_max > u_min, got {period}, "
                             f"{u_max}, {self.u_min}")
        self.quantize = bool(quantize)
        super().__init__(["u"], ["y"])
        self._span = self.u_max - self.u_min
        self._t0, self._inv_h, self._k = 0.0, 1.0, 1

    def start(self, t0: float, h: float) -> None:
        k = round(self.period / h)
        if k < 1 or abs(k * h - self.period) > 1e-9 * self.period:
            raise InputError(f"PWM: period {self.period:g} is not a multiple of the step {h:g}")
        self._t0, self._inv_h, self._k = t0, 1.0 / h, int(k)
        self.sample_time = h  # evaluated at every step, held over the integrator's stages

    def initial_state(self) -> Sequence[float]:
        return (0.0,)  # the duty cycle of the current period

    def duty(self, u: np.ndarray) -> np.ndarray:
        """The duty cycle ``delta`` of the held input `u`, clipped to ``[0, 1]``."""
        return np.minimum(np.maximum((u - self.u_min) / self._span, 0.0), 1.0)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        j = round((t - self._t0) * self._inv_h) % self._k  # the step's place in its period
        delta = x[0] if j else self.duty(u[0])
        high = np.minimum(np.maximum(delta * self._k - j, 0.0), 1.0)  # step j's part high
        if self.quantize:
            high = np.where(high >= 0.5, 1.0, 0.0)
        # u_min + span * high, with the levels exact (u_min + span may not round to u_max):
        # a new array (0-d for one number), its high entries set by mask (at N = 1 cheaper
        # than np.where with scalars)
        y = np.asarray(self.u_min + self._span * high)
        y[high == 1.0] = self.u_max
        return (y,)

    def update(self, t: float, x: Signals, u: Signals) -> Signals:
        if round((t - self._t0) * self._inv_h) % self._k:
            return x
        return (self.duty(u[0]),)


class DCMotor(Block):
    """The DC motor with amplifier of eq. A10: ``du/dt = -(R/L) u - (H^2/L) dy + (H g/L) v``.

    The motor force (or torque) ``u`` is the state; with ``L = 0.1, H = 1, g = R`` this is
    eq. A11, and the electrical time constant is ``tau_a = L / R`` (Remark 12).

    Parameters
    ----------
    R, L, H, g : float
        Resistance, inductance, motor constant, amplifier gain.
    u0 : float
        Initial force.

    Inputs ``v`` (the amplifier input), ``dy`` (the velocity, for the back EMF); output
    ``u``. The output is the state, so the block has no direct feedthrough.
    """

    def __init__(self, R: float, L: float = 0.1, H: float = 1.0, g: float | None = None,
                 u0: float = 0.0) -> None:
        self.R, self.L, self.H = float(R), float(L), float(H)
        self.g = self.R if g is None else float(g)
        if not (self.R > 0 and self.L > 0):
            raise InputError(f"DCMotor: R and L must be > 0, got {R}, {L}")
        self.u0 = float(u0)
        super().__init__(["v", "dy"], ["u"], feedthrough=False)
        self._a, self._b, self._c = self.R / self.L, self.H ** 2 / self.L, self.H * self.g / self.L

    def initial_state(self) -> Sequence[float]:
        return (self.u0,)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return x

    def derivatives(self, t: float, x: Signals, u: Signals) -> Signals:
        return (-self._a * x[0] - self._b * u[1] + self._c * u[0],)
