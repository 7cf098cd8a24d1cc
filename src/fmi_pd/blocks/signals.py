"""Signal-processing blocks: gains and sums, zero-order hold, real derivative, sensor noise.

* :class:`Gain`, :class:`Sum`: ``y = K u`` and weighted sums of vector signals (wiring).
* :class:`ZeroOrderHold`: samples its input every ``T`` and holds it (Example A5's ZOH).
* :class:`RealDerivative`: ``s / (tau_d s + 1)``, the real derivative action of Remark 12.
* :class:`UniformNoise`: seeded uniform noise in ``[-A, A]``, drawn at every sample, e.g. the
  velocity measurement noise of Theorem 3 and Figure 25 (added with a :class:`Sum`).
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from fmi_pd.blocks.arrays import matmul
from fmi_pd.errors import InputError
from fmi_pd.sim.block import Block, Signals, vector_names

__all__ = ["Gain", "Sum", "ZeroOrderHold", "RealDerivative", "UniformNoise"]


class Gain(Block):
    """``y = K u``.

    Parameters
    ----------
    K : float or matrix (p, m)
        A number is ``K I`` with `m` channels.
    m : int
        Channels, when `K` is a number.
    input, output : str
        Base names of the ports (``u``/``y``, or ``u1 ..``/``y1 ..``).
    """

    def __init__(self, K: float | Sequence[Sequence[float]], m: int = 1, *,
                 input: str = "u", output: str = "y") -> None:
        self.K = float(K) * np.eye(m) if np.ndim(K) == 0 else np.atleast_2d(
            np.asarray(K, dtype=float))
        p, m = self.K.shape
        super().__init__(vector_names(input, m), vector_names(output, p))

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return matmul(self.K, np.asarray(u))


class Sum(Block):
    """A weighted sum of named vector inputs: ``y = sum_k w_k u_k``.

    Parameters
    ----------
    terms : mapping of str to float
        Base name of each input vector and its weight, e.g. ``{"dbeta": 1, "noise": 1}``.
    m : int
        Length of each vector.
    output : str
        Base name of the output.

    Examples
    --------
    >>> s = Sum({"r": 1.0, "y": -1.0})
    >>> s.input_names, s.outputs(0.0, (), (3.0, 1.0))
    (('r', 'y'), [2.0])
    """

    def __init__(self, terms: Mapping[str, float], m: int = 1, output: str = "y") -> None:
        if not terms:
            raise InputError("Sum: needs at least one term")
        self.weights, self.m = [float(w) for w in terms.values()], int(m)
        names = [n for base in terms for n in vector_names(base, m)]
        super().__init__(names, vector_names(output, m))
        # Per output i, its terms (input index k m + i, weight; None for a weight 1, since
        # 1 * u is u exactly and needs no product).
        self._terms = [[(k * self.m + i, None if w == 1.0 else w)
                        for k, w in enumerate(self.weights)] for i in range(self.m)]

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        y = []
        for terms in self._terms:
            total = 0.0  # 0 + w_0 u_0 + w_1 u_1 + ..., in that order
            for j, w in terms:
                total = total + (u[j] if w is None else w * u[j])
            y.append(total)
        return y


class ZeroOrderHold(Block):
    """Samples its inputs every `T` and holds them: ``y(t) = u(t0 + k T)`` on ``[kT, (k+1)T)``.

    Parameters
    ----------
    T : float
        Sampling period, a multiple of the master step.
    m : int
        Channels (inputs ``u``, outputs ``y``).
    """

    def __init__(self, T: float, m: int = 1) -> None:
        if not T > 0:
            raise InputError(f"ZeroOrderHold: T must be > 0, got {T}")
        super().__init__(vector_names("u", m), vector_names("y", m), sample_time=float(T))

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return u


class RealDerivative(Block):
    """The real derivative ``s / (tau_d s + 1)`` of Remark 12 (``tau_d <= 1 / (20 a)``).

    ``dz/dt = (u - z) / tau_d``, ``y = (u - z) / tau_d``: ``y`` approaches ``du/dt`` with
    time constant `tau_d`.

    Parameters
    ----------
    tau : float
        The time constant ``tau_d``.
    m : int
        Channels (inputs ``u``, outputs ``y``).
    initial : float or sequence, optional
        Initial ``z``: the input's initial value avoids a kick at ``t0`` (default 0).
    """

    def __init__(self, tau: float, m: int = 1, initial: float | Sequence[float] = 0.0) -> None:
        if not tau > 0:
            raise InputError(f"RealDerivative: tau must be > 0, got {tau}")
        self.tau, self.m = float(tau), int(m)
        self._z0 = tuple(float(v) for v in np.broadcast_to(initial, (self.m,)))
        super().__init__(vector_names("u", m), vector_names("y", m))

    def initial_state(self) -> Sequence[float]:
        return self._z0

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return (np.asarray(u) - x) / self.tau

    def derivatives(self, t: float, x: Signals, u: Signals) -> Signals:
        return (np.asarray(u) - x) / self.tau


class UniformNoise(Block):
    """Seeded noise uniformly distributed in ``[-amplitude, amplitude]``, new at every sample.

    The sequence depends only on `seed` (it restarts at every run), so runs are reproducible.

    Parameters
    ----------
    amplitude : float or sequence of float
        Half-width per channel, e.g. 0.05 for Figure 25, 0.10 for Figures A4-A5.
    m : int
        Channels (outputs ``n`` or ``n1 ..``).
    seed : int
        Seed of ``numpy.random.default_rng``.
    sample_time : float, optional
        Period of the draws (a multiple of the master step); the master step by default.
    name : str
        Base name of the outputs.
    """

    def __init__(self, amplitude: float | Sequence[float], m: int = 1, *, seed: int = 0,
                 sample_time: float | None = None, name: str = "n") -> None:
        self.amplitude = np.broadcast_to(np.asarray(amplitude, dtype=float), (int(m),)).copy()
        self.m, self.seed, self.period = int(m), int(seed), sample_time
        super().__init__((), vector_names(name, m), sample_time=sample_time, feedthrough=False)
        self._rng = np.random.default_rng(self.seed)

    def start(self, t0: float, h: float) -> None:
        self._rng = np.random.default_rng(self.seed)
        self.sample_time = self.period if self.period is not None else h

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        # A sampled block is evaluated exactly once per sample, so each call is one draw; every
        # point of a batch gets the same draw, the one a single run gets.
        return tuple(self._rng.uniform(-1.0, 1.0, self.m) * self.amplitude)
