"""The appendix's baseline controllers, which the paper shows failing under realistic conditions.

* :class:`InverseDynamicsPID`: the inverse-dynamics PID of eq. A3 (Example A1).
* :class:`FeedbackLinearizationLaw`: the feedback linearization of eq. A7 (Example A2).
* :class:`OneStepMPC`: the one-step MPC with input bounds of eqs. A20-A23 (Example A4).
* :class:`SignLaw`: the chattering sign law of eq. A27 (Example A5).

All track a scalar position ``y`` with velocity ``dy`` (the AGV of Appendix A).
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np
from scipy.linalg import expm

from fmi_pd.errors import InputError
from fmi_pd.sim.block import Block, Signals

__all__ = ["InverseDynamicsPID", "FeedbackLinearizationLaw", "OneStepMPC", "SignLaw"]


class InverseDynamicsPID(Block):
    """Eq. A3: ``u = K_hat dy + M_hat ddr + Kp e + Ki int(e) + Kd de``, ``e = r - y``.

    The error integral is the block's state (continuous, or summed at the samples of a
    sampled controller). With ``K_hat = Kp = Kd = Ki = 2``
    the error obeys eq. A5, unstable for a friction ``K < 1`` (Example A1).

    Inputs ``r, dr, ddr, y, dy``; outputs ``u, e, de``.
    """

    def __init__(self, K_hat: float = 2.0, Kp: float = 2.0, Ki: float = 2.0, Kd: float = 2.0,
                 M_hat: float = 1.0, *, sample_time: float | None = None) -> None:
        self.K_hat, self.Kp, self.Ki, self.Kd, self.M_hat = (
            float(K_hat), float(Kp), float(Ki), float(Kd), float(M_hat))
        super().__init__(["r", "dr", "ddr", "y", "dy"], ["u", "e", "de"],
                         sample_time=sample_time)

    def initial_state(self) -> Sequence[float]:
        return (0.0,)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        r, dr, ddr, y, dy = u
        e, de = r - y, dr - dy
        return (self.K_hat * dy + self.M_hat * ddr + self.Kp * e + self.Ki * x[0]
                + self.Kd * de, e, de)

    def derivatives(self, t: float, x: Signals, u: Signals) -> Signals:
        return (u[0] - u[3],)

    def update(self, t: float, x: Signals, u: Signals) -> Signals:
        return (x[0] + self.sample_time * (u[0] - u[3]),)  # sampled: rectangle rule


class FeedbackLinearizationLaw(Block):
    """Eq. A7: ``u = M_hat g0 sin(y) + Kp e + Kd de`` for the AGV on the slope of eq. A6.

    With ``M_hat = Kp = Kd = 1`` the error obeys eq. A8, unstable for ``M < 4/5`` (Example A2).

    Inputs ``r, dr, y, dy``; outputs ``u, e, de``.
    """

    def __init__(self, M_hat: float = 1.0, Kp: float = 1.0, Kd: float = 1.0, g0: float = 5.0,
                 *, sample_time: float | None = None) -> None:
        self.M_hat, self.Kp, self.Kd, self.g0 = float(M_hat), float(Kp), float(Kd), float(g0)
        super().__init__(["r", "dr", "y", "dy"], ["u", "e", "de"], sample_time=sample_time)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        r, dr, y, dy = u
        e, de = r - y, dr - dy
        return (self.M_hat * self.g0 * np.sin(y) + self.Kp * e + self.Kd * de, e, de)


class OneStepMPC(Block):
    """The one-step MPC of eqs. A20-A23, sampled with period `T`, with input bounds.

    The nominal model ``dx/dt = A x + B u``, ``y = C x`` (eq. A19) is discretized exactly
    with a zero-order hold, ``x_{k+1} = A_d x_k + B_d u_k`` (eq. A21); at each sample the law
    minimizes ``e_{k+1}^2 = (r(t_k + T) - C (A_d x_k + B_d u_k))^2`` (eqs. A22, A23) over
    ``u_k in [u_min, u_max]``, whose solution is the unconstrained minimizer clipped to the
    bounds. ``x_k = [y, dy]`` is the measured state (with noise if the loop adds it).

    Parameters
    ----------
    T : float
        Sampling period (0.10 in eq. A24).
    reference : callable
        ``r(t)``, needed one period ahead.
    A, B, C : arrays
        The nominal model; eq. A19's ``K = 2`` by default.
    u_min, u_max : float
        Input bounds (``-5, 5`` in eq. A24).

    Inputs ``y, dy``; outputs ``u, e`` (``e = r(t_k) - y``).
    """

    def __init__(self, T: float, reference: Callable[[float], float], *,
                 A: Sequence[Sequence[float]] = ((0.0, 1.0), (0.0, -2.0)),
                 B: Sequence[float] = (0.0, 1.0), C: Sequence[float] = (1.0, 0.0),
                 u_min: float = -5.0, u_max: float = 5.0) -> None:
        if not T > 0 or not u_max >= u_min:
            raise InputError(f"OneStepMPC: need T > 0 and u_max >= u_min, got {T}, "
                             f"[{u_min}, {u_max}]")
        A, B, C = (np.asarray(v, dtype=float) for v in (A, B, C))
        n = A.shape[0]
        augmented = np.zeros((n + 1, n + 1))
        augmented[:n, :n], augmented[:n, n] = A, B.reshape(n)
        discrete = expm(augmented * float(T))
        self.Ad, self.Bd, self.C = discrete[:n, :n], discrete[:n, n], C.reshape(n)
        self.CAd, self.CBd = self.C @ self.Ad, float(self.C @ self.Bd)
        if self.CBd == 0.0:
            raise InputError("OneStepMPC: C B_d = 0, the input does not reach the next output")
        self.T, self.reference, self.u_min, self.u_max = float(T), reference, float(u_min), \
            float(u_max)
        super().__init__(["y", "dy"], ["u", "e"], sample_time=self.T)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        predicted_free = self.CAd[0] * u[0] + self.CAd[1] * u[1]
        v = (float(self.reference(t + self.T)) - predicted_free) / self.CBd
        return (np.clip(v, self.u_min, self.u_max), float(self.reference(t)) - u[0])


class SignLaw(Block):
    """Eq. A27: ``u = U sign(e + lam de)`` (a sliding-mode-like law; it chatters).

    Give it a `sample_time` for the zero-order hold of Example A5 (0.01 or 0.10).

    Inputs ``r, dr, y, dy``; outputs ``u, e, de``.
    """

    def __init__(self, amplitude: float = 10.0, lam: float = 1.0, *,
                 sample_time: float | None = None) -> None:
        self.amplitude, self.lam = float(amplitude), float(lam)
        super().__init__(["r", "dr", "y", "dy"], ["u", "e", "de"], sample_time=sample_time)

    def outputs(self, t: float, x: Signals, u: Signals) -> Signals:
        e, de = u[0] - u[2], u[1] - u[3]
        s = e + self.lam * de
        return (np.where(s != 0.0, np.copysign(self.amplitude, s), 0.0), e, de)
