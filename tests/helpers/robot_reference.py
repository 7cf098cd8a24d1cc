"""Independent reference dynamics of the 3-link planar robot of Application 3 (eqs. 59-61, 74).

The test suite checks the ``Planar3Robot`` FMU against this module, so it computes the same
physics in another way than ``plant_models/Planar3Robot`` (whose closed-form expressions
come from a symbolic Lagrangian):

* the inertia matrix straight from the kinetic energy of the bodies,
  ``T = 1/2 dbeta^T M dbeta`` with ``M = sum_b (mass_b Jv_b^T Jv_b + inertia_b Jw_b^T Jw_b)``,
  where ``Jv_b`` is the Jacobian of body b's centre and ``Jw_b`` of its absolute angle;
* the Coriolis/centrifugal torques from the Christoffel symbols of ``M``, whose derivatives
  are taken numerically (complex step: exact to rounding);
* the gravity torques as the bodies' weights mapped through their Jacobians.

The robot: link i is a uniform rod of linear density ``m_i`` (mass ``m_i L_i``, centre at
``L_i/2``, inertia ``m_i L_i^3/12`` about it); at its tip sit the masses ``M_mi + M_pi``
with the inertias ``I_mi + I_pi``, turning with link i's absolute angle; the payload
``p1 = M_p3`` with inertia ``p2 = I_p3`` is at the tip of link 3. ``beta`` are relative
joint angles, ``beta1`` from the horizontal, gravity along ``-y2``, base at height ``Hb``:

    M(beta) ddbeta + c(beta, dbeta) + K_a dbeta + ug(beta) = u + J(beta)^T Fe     (eq. 74)
"""

from __future__ import annotations

from typing import Mapping

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["DEFAULT_PARAMS", "inertia_matrix", "coriolis_torques", "gravity_torques", "pose",
           "jacobian", "robot_rhs"]

#: The values of eq. 59, with the payload of the simulations of Application 3
#: (p1 = M_p3 = 1 kg, p2 = I_p3 = 0.1 kg m^2); the names are the FMU's parameters.
DEFAULT_PARAMS: dict[str, float] = {
    "Hb": 0.30, "L1": 0.75, "L2": 0.75, "L3": 0.30,
    "m1": 1.20, "m2": 1.00, "m3": 0.80,
    "M_m1": 0.0, "M_m2": 0.0, "M_m3": 0.0,
    "M_p1": 0.30, "M_p2": 0.25,
    "I_m1": 0.12, "I_m2": 0.10, "I_m3": 0.08,
    "I_p1": 0.0, "I_p2": 0.0,
    "K_a1": 1.0, "K_a2": 1.0, "K_a3": 1.0,
    "g": 9.81, "p1": 1.0, "p2": 0.1,
}

Params = Mapping[str, float]


def _lengths(params: Params) -> list[float]:
    return [params["L1"], params["L2"], params["L3"]]


def _bodies(params: Params) -> list[tuple[int, float, float, float]]:
    """Every rigid body as (link i, distance from joint i along the link, mass, inertia)."""
    L = _lengths(params)
    tip_mass = [params["M_m1"] + params["M_p1"], params["M_m2"] + params["M_p2"],
                params["M_m3"] + params["p1"]]
    tip_inertia = [params["I_m1"] + params["I_p1"], params["I_m2"] + params["I_p2"],
                   params["I_m3"] + params["p2"]]
    bodies = []
    for i in range(3):
        rod_mass = params[f"m{i + 1}"] * L[i]
        bodies.append((i, L[i] / 2, rod_mass, rod_mass * L[i] ** 2 / 12))
        bodies.append((i, L[i], tip_mass[i], tip_inertia[i]))
    return bodies


def _point_jacobian(beta: NDArray, L: list[float], i: int, r: float) -> NDArray:
    """Jacobian d(x, y)/d beta of the point at distance r from joint i along link i.

    Turning joint j moves every link k >= j; link k contributes its length (r for link i)
    times the unit vector normal to it, (-sin theta_k, cos theta_k).
    """
    theta = np.cumsum(beta)[: i + 1]
    contributions = np.array([*L[:i], r]) * np.array([-np.sin(theta), np.cos(theta)])
    Jv = np.zeros((2, 3), dtype=np.result_type(beta, float))
    Jv[:, : i + 1] = np.cumsum(contributions[:, ::-1], axis=1)[:, ::-1]  # column j: k >= j
    return Jv


def inertia_matrix(beta: ArrayLike, params: Params) -> NDArray:
    """The inertia matrix M(beta, p) (3x3), from the kinetic energy of the bodies.

    Parameters
    ----------
    beta : array_like, shape (3,)
        Joint angles [rad] (complex values are allowed: used for complex-step derivatives).
    params : mapping
        Robot parameters, as in :data:`DEFAULT_PARAMS`.

    Returns
    -------
    ndarray, shape (3, 3)
        ``M = sum_b mass_b Jv_b^T Jv_b + inertia_b Jw_b^T Jw_b`` [kg m^2].
    """
    beta = np.asarray(beta)
    L = _lengths(params)
    M = np.zeros((3, 3), dtype=np.result_type(beta, float))
    for i, r, mass, inertia in _bodies(params):
        Jv = _point_jacobian(beta, L, i, r)
        Jw = np.array([1.0 if j <= i else 0.0 for j in range(3)])  # d theta_i / d beta
        M += mass * Jv.T @ Jv + inertia * np.outer(Jw, Jw)
    return M


def coriolis_torques(beta: ArrayLike, dbeta: ArrayLike, params: Params) -> NDArray:
    """Coriolis and centrifugal torques c(beta, dbeta) = C(beta, dbeta) dbeta.

    ``c_i = sum_jk (dM_ij/dbeta_k - 1/2 dM_jk/dbeta_i) dbeta_j dbeta_k`` (Christoffel
    symbols of the first kind); the derivatives of M are complex-step derivatives,
    ``dM/dbeta_k = Im M(beta + i h e_k) / h``, free of cancellation error.

    Parameters
    ----------
    beta, dbeta : array_like, shape (3,)
        Joint angles [rad] and rates [rad/s].
    params : mapping
        Robot parameters, as in :data:`DEFAULT_PARAMS`.

    Returns
    -------
    ndarray, shape (3,)
        c [N m].
    """
    beta = np.asarray(beta, dtype=float)
    dbeta = np.asarray(dbeta, dtype=float)
    h = 1e-30
    dM = [inertia_matrix(beta + 1j * h * e, params).imag / h for e in np.eye(3)]
    Mdot = sum(dM[k] * dbeta[k] for k in range(3))
    return Mdot @ dbeta - 0.5 * np.array([dbeta @ dM[i] @ dbeta for i in range(3)])


def gravity_torques(beta: ArrayLike, params: Params) -> NDArray:
    """The gravity torques ug(beta) = dV/dbeta: the joint torques that hold the robot still.

    Each body's weight ``mass g`` acts along ``-y2``; through the body's Jacobian it needs
    the holding torques ``mass g (d y2_b / d beta)``.

    Parameters
    ----------
    beta : array_like, shape (3,)
        Joint angles [rad].
    params : mapping
        Robot parameters, as in :data:`DEFAULT_PARAMS`.

    Returns
    -------
    ndarray, shape (3,)
        ug [N m]; ``u = ug`` keeps the robot at rest (with ``Fe = 0``).
    """
    beta = np.asarray(beta, dtype=float)
    L = _lengths(params)
    ug = np.zeros(3)
    for i, r, mass, _ in _bodies(params):
        ug += mass * params["g"] * _point_jacobian(beta, L, i, r)[1]
    return ug


def pose(beta: ArrayLike, params: Params) -> NDArray:
    """The workspace pose y = c(beta) of the end effector (eqs. 58, 61).

    Parameters
    ----------
    beta : array_like, shape (3,)
        Joint angles [rad].
    params : mapping
        Needs ``Hb``, ``L1``, ``L2``, ``L3``.

    Returns
    -------
    ndarray, shape (3,)
        ``(y1, y2, y3)``: position [m] and orientation [rad].
    """
    theta = np.cumsum(np.asarray(beta, dtype=float))
    L = np.array(_lengths(params))
    return np.array([L @ np.cos(theta), params["Hb"] + L @ np.sin(theta), theta[2]])


def jacobian(beta: ArrayLike, params: Params) -> NDArray:
    """The Jacobian J = d y / d beta of the pose (eq. 61).

    Parameters
    ----------
    beta : array_like, shape (3,)
        Joint angles [rad].
    params : mapping
        Needs ``L1``, ``L2``, ``L3``.

    Returns
    -------
    ndarray, shape (3, 3)
        ``J[i, j] = d y_i / d beta_j``.
    """
    beta = np.asarray(beta, dtype=float)
    L = _lengths(params)
    return np.vstack([_point_jacobian(beta, L, 2, L[2]), np.ones(3)])


def robot_rhs(t: float, x: ArrayLike, u: ArrayLike, Fe: ArrayLike, params: Params) -> NDArray:
    """The state derivative of eq. 74, for ``x = [beta, dbeta]``.

    Parameters
    ----------
    t : float
        Time [s] (the robot is time invariant; the argument suits ``solve_ivp``).
    x : array_like, shape (6,)
        ``[beta1, beta2, beta3, dbeta1, dbeta2, dbeta3]``.
    u : array_like, shape (3,)
        Joint torques [N m].
    Fe : array_like, shape (3,)
        Operator's wrench on the end effector: forces along y1, y2 [N], torque [N m].
    params : mapping
        Robot parameters, as in :data:`DEFAULT_PARAMS`.

    Returns
    -------
    ndarray, shape (6,)
        ``[dbeta, ddbeta]`` with ``M ddbeta = u + J^T Fe - c - K_a dbeta - ug``.
    """
    x = np.asarray(x, dtype=float)
    beta, dbeta = x[:3], x[3:]
    K_a = np.array([params["K_a1"], params["K_a2"], params["K_a3"]])
    rhs = (np.asarray(u, dtype=float) + jacobian(beta, params).T @ np.asarray(Fe, dtype=float)
           - coriolis_torques(beta, dbeta, params) - K_a * dbeta - gravity_torques(beta, params))
    ddbeta = np.linalg.solve(inertia_matrix(beta, params), rhs)
    return np.concatenate([dbeta, ddbeta])
