"""The equation-solving and kinematic-inversion schemes of Figures 5 and 8 (eqs. 15-17).

To solve ``c(q) = r(t)`` for ``q`` (a root of ``c(v) = 0`` in Application 1, the joint
trajectory ``beta(t) = c^{-1}(y(t))`` in Application 2), the scheme drives the double
integrator ``ddq = J^{-1}(q) u`` with the PD law ``u = 2 a^2 eps + 2 a deps`` of the inversion
error ``eps = r - c(q)``, ``deps = dr - J(q) dq`` (eq. 15). By eqs. 16-17 the error obeys
``ddeps = -u + f`` with ``F = I``, so ``G = I`` satisfies condition (2) and Theorems 1-2 bound
``eps``.

``c(q)`` and ``J(q)`` come from an FMU evaluated at the scheme's ``q``: ``BJTBias`` (with its
``jacobian`` outputs, from ``fmi2GetDirectionalDerivative``) or ``Planar3Kinematics`` (whose
outputs include ``J11 .. J33``). Run that FMU as Model Exchange so that it is re-evaluated at
every stage of the master's RK4.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from fmi_pd.blocks.arrays import solve
from fmi_pd.blocks.pd import jacobian_names
from fmi_pd.errors import InputError
from fmi_pd.sim.block import Block, Signals, vector_names

__all__ = ["InversionScheme"]


class InversionScheme(Block):
    """The scheme of Figures 5 and 8: ``ddq = J^{-1}(q) (2 a^2 eps + 2 a deps)`` (eqs. 15-17).

    Parameters
    ----------
    a : float
        Design parameter (30 in Application 1).
    q0 : sequence of float
        Initial ``q`` (``v0`` of Table 1; ``beta0``).
    dq0 : sequence of float, optional
        Initial ``dq`` (zero by default; ``J^{-1}(beta0) dy0`` in Application 2).

    Notes
    -----
    Inputs: ``r``, ``dr`` (m-vectors; zero for an equation ``c(q) = 0``), ``c`` (``c1 .. cm``,
    the value of ``c(q)``) and ``J11 .. Jmm``. Outputs: ``q`` and ``dq``, the states, so the
    block has no direct feedthrough and the loop through the FMU is not algebraic. The
    inversion error is ``r - c`` of the recorded signals.
    """

    def __init__(self, a: float, q0: Sequence[float], dq0: Sequence[float] | None = None) -> None:
        if not a > 0:
            raise InputError(f"InversionScheme: a must be > 0, got {a}")
        q0 = [float(v) for v in q0]
        self.m, self.a = len(q0), float(a)
        dq0 = [0.0] * self.m if dq0 is None else [float(v) for v in dq0]
        if len(dq0) != self.m:
            raise InputError(f"InversionScheme: dq0 has {len(dq0)} values, q0 {self.m}")
        self._x0 = (*q0, *dq0)
        m = self.m
        names = [*vector_names("r", m), *vector_names("dr", m), *vector_names("c", m),
                 *jacobian_names(m)]
        super().__init__(names, [*vector_names("q", m), *vector_names("dq", m)],
                         feedthrough=False)

    def initial_state(self) -> Sequence[float]:
        return self._x0

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        return x

    def derivatives(self, t: float, x: Signals, u: Signals) -> Signals:
        m, a = self.m, self.a
        w = np.asarray(u)
        dq = np.asarray(x)[m:]
        J = w[3 * m:].reshape(m, m, -1)  # J[i, j] of every point (rows J11, J12, ...)
        eps = w[:m] - w[2 * m:3 * m]
        J_dq = sum(J[:, j] * dq[j] for j in range(m))
        deps = w[m:2 * m] - J_dq
        return np.concatenate([dq, solve(J, 2.0 * a * a * eps + 2.0 * a * deps)])
