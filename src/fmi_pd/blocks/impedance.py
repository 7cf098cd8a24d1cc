"""The virtual impedances of Application 3 (B), eqs. 75 and 76 (Figures 29, 30).

The operator's force ``Fe`` drives a first-order model whose output ``delta_e`` (and its rate)
is added to the robot's reference, so that the end effector yields to the operator like a
spring-damper (eq. 75) or a damper (eq. 76) instead of opposing the force (Figure 29; add
them with a :class:`~fmi_pd.blocks.signals.Sum`: ``r + delta``, ``dr + ddelta``).
"""

from __future__ import annotations

import numpy as np

from typing import Sequence

from fmi_pd.blocks.arrays import matmul
from fmi_pd.errors import InputError
from fmi_pd.sim.block import Block, Signals, vector_names

__all__ = ["Impedance"]


class Impedance(Block):
    """``dx/dt = -Ka^{-1} Ke x + Ka^{-1} Fe``, ``delta = x``, ``ddelta = dx/dt`` (eq. 75).

    Without `Ke` it is the damper of eq. 76, ``dx/dt = Ka^{-1} Fe``.

    Parameters
    ----------
    Ka : float or matrix (m, m)
        Damping (``5/2 I`` in B1, B2).
    Ke : float or matrix (m, m), optional
        Stiffness (``5 I`` in B1); none for the damper.
    m : int
        Dimension (3 for the planar robot's workspace), when `Ka` is a number.

    Inputs ``Fe`` (``Fe1 .. Fem``); outputs ``delta`` and ``ddelta``. ``ddelta`` depends
    directly on ``Fe`` (the note after eq. 75: it can serve as the derivative action).
    """

    def __init__(self, Ka: float | np.ndarray, Ke: float | np.ndarray | None = None,
                 m: int = 3) -> None:
        Ka = float(Ka) * np.eye(m) if np.ndim(Ka) == 0 else np.asarray(Ka, dtype=float)
        self.m = Ka.shape[0]
        if Ka.shape != (self.m, self.m):
            raise InputError(f"Impedance: Ka must be square, got shape {Ka.shape}")
        self.Ka_inv = np.linalg.inv(Ka)
        if Ke is None:
            self.A = np.zeros((self.m, self.m))
        else:
            Ke = float(Ke) * np.eye(self.m) if np.ndim(Ke) == 0 else np.asarray(Ke, dtype=float)
            self.A = -self.Ka_inv @ Ke
        super().__init__(vector_names("Fe", self.m),
                         [*vector_names("delta", self.m), *vector_names("ddelta", self.m)])

    def initial_state(self) -> Sequence[float]:
        return (0.0,) * self.m

    def _rate(self, x: Signals, u: Signals) -> np.ndarray:
        return matmul(self.A, np.asarray(x)) + matmul(self.Ka_inv, np.asarray(u))

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return np.concatenate([np.asarray(x), self._rate(x, u)])

    def derivatives(self, t: float, x: Signals, u: Signals) -> Signals:
        return self._rate(x, u)
