"""Application 3 (the 3-link robot): gains of eqs. 62-65 and the majorant of law 68.

The robot comes from ``tests/helpers/robot_reference.py`` (independent reference dynamics). For fast
batched evaluation, :class:`Eq60Robot` identifies from it the coefficient matrices of eq. 60,
``M = sum_i phi_i(beta) (M_i0 + M_i1 p1 + M_i2 p2)`` with ``phi = (1, cos b2, cos b3,
cos(b2 + b3))``, and the gravity torques ``ug = sum_k (g_k0 + g_k1 p1 + g_k2 p2) cos(theta_k)``
by least squares, checks that the fit is exact, and derives the Coriolis torques from the
derivatives of eq. 60. The benchmark (``benchmarks/bench_design.py``) reuses it.

The extrema of G_a and G_b are taken over all configurations (``beta2, beta3`` in
``[-pi, pi]``; ``M`` does not depend on ``beta1``) and the 4 payload vertices; those of G_c and
G_d over the region of eqs. 64-65.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from helpers import robot_reference as rr
from fmi_pd.design import (
    PositivityError,
    bessel_reference,
    diagonal_form,
    function_box,
    identity_form,
    jacobian_inverse_form,
    jacobian_transpose_form,
    majorant_curve,
    parameter_box,
    plant_from_callables,
    product_box,
    state_region,
    synthesize_gain,
    tracking_bounds,
)

PAYLOAD = parameter_box({"p1": (0.0, 1.0), "p2": (0.0, 0.1)})  # eq. 59
WORKSPACE_REGION = [(-np.pi, np.pi), (-11 * np.pi / 12, -np.pi / 12),
                    (-11 * np.pi / 12, -np.pi / 12)]          # eqs. 64-65
PAPER = {"G_a": 7.963, "G_b": 4.515, "G_c": 43.994, "G_d": 15.516}


def _with_payload(p1: float, p2: float) -> dict[str, float]:
    return {**rr.DEFAULT_PARAMS, "p1": p1, "p2": p2}


def _kron(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[:, :, None] * b[:, None, :]).reshape(len(a), -1)


def _pi(p: np.ndarray) -> np.ndarray:
    return np.column_stack([np.ones(len(p)), p[:, 0], p[:, 1]])


class Eq60Robot:
    """Batched robot dynamics identified from ``robot_reference`` (see the module docstring)."""

    def __init__(self, seed: int = 1) -> None:
        rng = np.random.default_rng(seed)
        beta = rng.uniform(-np.pi, np.pi, (40, 3))
        p = rng.uniform(0.0, 1.0, (40, 2)) * [1.0, 0.1]
        XM, XG = _kron(self._phi(beta), _pi(p)), _kron(np.cos(np.cumsum(beta, 1)), _pi(p))
        YM = np.stack([rr.inertia_matrix(b, _with_payload(*q)).reshape(9)
                       for b, q in zip(beta, p)])
        YG = np.stack([rr.gravity_torques(b, _with_payload(*q)) for b, q in zip(beta, p)])
        self.CM = np.linalg.lstsq(XM, YM, rcond=None)[0]  # (12, 9)
        self.CG = np.linalg.lstsq(XG, YG, rcond=None)[0]  # (9, 3)
        self.fit_residual = max(np.abs(XM @ self.CM - YM).max(), np.abs(XG @ self.CG - YG).max())
        P = rr.DEFAULT_PARAMS
        self.Ka = np.array([P["K_a1"], P["K_a2"], P["K_a3"]])

    @staticmethod
    def _phi(beta: np.ndarray) -> np.ndarray:
        b2, b3 = beta[:, 1], beta[:, 2]
        return np.column_stack([np.ones(len(beta)), np.cos(b2), np.cos(b3), np.cos(b2 + b3)])

    def inertia_q(self, q: np.ndarray) -> np.ndarray:
        """``M`` from the Lemma 4 variables ``q = (p1, p2, c2, c3, c23)``, ``(N, 3, 3)``."""
        phi = np.column_stack([np.ones(len(q)), q[:, 2:5]])
        return (_kron(phi, _pi(q[:, :2])) @ self.CM).reshape(-1, 3, 3)

    def inertia(self, beta: np.ndarray, p: np.ndarray) -> np.ndarray:
        return (_kron(self._phi(beta), _pi(p)) @ self.CM).reshape(-1, 3, 3)

    def coriolis(self, beta: np.ndarray, dbeta: np.ndarray, p: np.ndarray) -> np.ndarray:
        """``c = Mdot dbeta - 1/2 (dbeta^T dM/dbeta_i dbeta)_i`` from eq. 60."""
        b2, b3 = beta[:, 1], beta[:, 2]
        zero = np.zeros(len(beta))
        s2, s3, s23 = -np.sin(b2), -np.sin(b3), -np.sin(b2 + b3)
        dM2 = (_kron(np.column_stack([zero, s2, zero, s23]), _pi(p)) @ self.CM).reshape(-1, 3, 3)
        dM3 = (_kron(np.column_stack([zero, zero, s3, s23]), _pi(p)) @ self.CM).reshape(-1, 3, 3)
        Mdot = dM2 * dbeta[:, 1, None, None] + dM3 * dbeta[:, 2, None, None]
        quad = np.column_stack([zero] + [np.sum(dbeta * (dM @ dbeta[:, :, None])[:, :, 0], 1)
                                         for dM in (dM2, dM3)])
        return (Mdot @ dbeta[:, :, None])[:, :, 0] - 0.5 * quad

    def gravity(self, beta: np.ndarray, p: np.ndarray) -> np.ndarray:
        return _kron(np.cos(np.cumsum(beta, 1)), _pi(p)) @ self.CG

    def joint_plant(self, box=PAYLOAD):
        """Eq. 1 in the joint space: ``F = M^-1``, ``f = -M^-1 (c + K_a dbeta + ug)``."""
        def F(t, y, dy, p):
            return np.linalg.inv(self.inertia(y, p))

        def f(t, y, dy, d, p):
            rhs = self.coriolis(y, dy, p) + self.Ka * dy + self.gravity(y, p)
            return -np.linalg.solve(self.inertia(y, p), rhs[:, :, None])[:, :, 0]

        return plant_from_callables(F, f, 3, 3, box=box, vectorized=True, name="Planar3Robot")

    def workspace_plant(self, box=PAYLOAD):
        """Positivity plant of the workspace laws: ``F = J M^-1`` as a function of ``beta``."""
        def F(t, y, dy, p):
            J = np.stack([rr.jacobian(b, rr.DEFAULT_PARAMS) for b in y])
            return J @ np.linalg.inv(self.inertia(y, p))

        return plant_from_callables(F, lambda t, y, dy, d, p: np.zeros((len(t), 3)), 3, 3,
                                    box=box, vectorized=True, name="Planar3Robot workspace")


def joint_reference():
    """A joint-space stand-in for Figure 17 (not printed): a move from the FMU's start pose to
    a second pose and back, piecewise linear, filtered by the Bessel filter with
    ``omega_b = 10`` rad/s as in Application 3(A)."""
    q0 = np.array([np.pi / 3, -np.pi / 2, -np.pi / 4])
    q1 = np.array([np.pi / 6, -np.pi / 3, -np.pi / 2])
    return bessel_reference([0.0, 0.5, 2.5, 4.0, 6.0, 8.0], [q0, q0, q1, q1, q0, q0], 10.0)


@pytest.fixture(scope="module")
def robot() -> Eq60Robot:
    return Eq60Robot()


def jac(beta):
    return rr.jacobian(beta, rr.DEFAULT_PARAMS)


ALL_CONFIGURATIONS = state_region(3, y=[(0.0, 0.0), (-np.pi, np.pi), (-np.pi, np.pi)])


def test_eq60_identification_is_exact(robot):
    assert robot.fit_residual < 1e-12
    rng = np.random.default_rng(7)
    beta, dbeta = rng.uniform(-np.pi, np.pi, (5, 3)), rng.normal(size=(5, 3))
    p = rng.uniform(0, 1, (5, 2)) * [1.0, 0.1]
    ref_c = [rr.coriolis_torques(b, db, _with_payload(*q)) for b, db, q in zip(beta, dbeta, p)]
    ref_x = [rr.robot_rhs(0, np.r_[b, db], np.zeros(3), np.zeros(3), _with_payload(*q))
             for b, db, q in zip(beta, dbeta, p)]
    plant = robot.joint_plant()
    ddbeta = plant.f_many(np.zeros(5), beta, dbeta, np.zeros((5, 0)), p)
    np.testing.assert_allclose(robot.coriolis(beta, dbeta, p), ref_c, atol=1e-12)
    np.testing.assert_allclose(ddbeta, np.array(ref_x)[:, 3:], atol=1e-10)


def test_G_a_and_G_b_by_sampling_the_configurations(robot):
    plant = robot.joint_plant()
    g_a = synthesize_gain(plant, identity_form(3), ALL_CONFIGURATIONS, n_samples=1000)
    g_b = synthesize_gain(plant, diagonal_form([3, 2, 1]), ALL_CONFIGURATIONS, n_samples=1000)
    assert g_a.g_min == pytest.approx(PAPER["G_a"], abs=5e-4)  # 7.96266 (eq. 62)
    assert g_b.g_min == pytest.approx(PAPER["G_b"], abs=5e-4)  # 4.51472 (eq. 63)
    # Both extrema are at the stretched arm (beta2 = beta3 = 0) with the full payload mass.
    for design in (g_a, g_b):
        assert np.allclose(design.worst_point.y[1:], 0.0, atol=1e-3)
        assert design.worst_point.p["p1"] == 1.0
        assert design.check().satisfied and not design.check(0.999 * design.g_min).satisfied


def test_G_a_by_lemmas_2_and_4_on_M(robot):
    """Lemma 4: ``M`` is multi-affine in (p1, p2, cos b2, cos b3, cos(b2 + b3)); Lemma 2 puts
    ``max lambda_max(M)`` at one of the 32 vertices, so ``G_a = max lambda_max(M) I``."""
    beta = parameter_box({"b2": (-np.pi, np.pi), "b3": (-np.pi, np.pi)})
    cosines = function_box({"c2": lambda b: np.cos(b[:, 0]), "c3": lambda b: np.cos(b[:, 1]),
                            "c23": lambda b: np.cos(b[:, 0] + b[:, 1])}, beta)
    box = product_box(PAYLOAD, cosines)
    assert len(box.vertices()) == 32
    lam_max = np.linalg.eigvalsh(robot.inertia_q(box.vertices()))[:, -1].max()
    assert lam_max == pytest.approx(PAPER["G_a"], abs=5e-4)
    # Applied to F = M^-1 itself the vertex check refuses: at the vertex c2 = c3 = 1,
    # c23 = -1 (no configuration has it) M is indefinite, so no g > 0 passes eq. 2 there.
    plant = plant_from_callables(lambda t, y, dy, q: np.linalg.inv(robot.inertia_q(q)),
                                 lambda t, y, dy, d, q: np.zeros((len(t), 3)), 3, 3, box=box,
                                 vectorized=True)
    design = synthesize_gain(plant, identity_form(3), structure="vertex")
    assert not design.feasible and design.guarantee == "vertex" and design.n_points == 32
    assert design.lambda0_min < 0
    assert [design.argmin_point.p[k] for k in ("c2", "c3", "c23")] == [1.0, 1.0, -1.0]


def test_G_c_is_half_the_paper_value(robot):
    """eq. 64: g J^T with 2 g lambda_min(J M^-1 J^T) >= 2 gives g = 1 / min lambda_min(J M^-1
    J^T) = 21.997, half the paper's 43.994 (which satisfies eq. 2, with margin)."""
    region = state_region(3, y=WORKSPACE_REGION)
    design = synthesize_gain(robot.workspace_plant(), jacobian_transpose_form(jac), region,
                             structure="vertex", n_samples=1500)
    assert design.feasible and design.g_min > 0
    assert design.check().satisfied and not design.check(0.99 * design.g_min).satisfied
    assert PAPER["G_c"] / design.g_min == pytest.approx(2.0, abs=1e-3)
    assert design.check(PAPER["G_c"]).margin > 0


def test_G_d_fails_positivity_for_every_g(robot):
    """eq. 65: with G = g J^-1, F G + G^T F^T = g (J M^-1 J^-1 + J^-T M^-1 J^T) is indefinite in
    the region (at the payload vertices with p2 = 0 everywhere): no g > 0 meets eq. 2."""
    region = state_region(3, y=WORKSPACE_REGION)
    design = synthesize_gain(robot.workspace_plant(), jacobian_inverse_form(jac), region,
                             structure="vertex", n_samples=500)
    assert not design.feasible and design.g_min is None
    assert design.lambda0_min < 0 < design.lambda0_max
    result = design.check(PAPER["G_d"])
    assert not result.satisfied and result.margin < -100
    with pytest.raises(PositivityError, match=r"^G: positivity condition \(eq. 2\) fails.*margin"):
        result.require()


def test_law_68_majorant_bounds_the_simulated_error(robot):
    """A1: G_a = 7.963 I, a = 25, eq. 51 over the payload box; rho1 < rho2 and the bound
    rho1 / a above the error simulated with the reference dynamics (x0 = 0, p = (1, 0.1))."""
    a, G, ref = 25.0, PAPER["G_a"] * np.eye(3), joint_reference()
    rho = np.concatenate([np.linspace(0, 2, 25), np.geomspace(2.1, 200, 25)])
    curve = majorant_curve(robot.joint_plant(), G, ref, a, rho, tf=8.0, n_samples=256)
    bounds = tracking_bounds(curve)
    assert 0 < bounds.rho1 < bounds.rho2 < np.inf

    def closed_loop(t, x):
        r, dr, _ = ref(t)
        u = G @ (2 * a * a * (r - x[:3]) + 2 * a * (dr - x[3:]))
        return rr.robot_rhs(t, x, u, np.zeros(3), rr.DEFAULT_PARAMS)

    r0, dr0, _ = ref(0.0)
    sol = solve_ivp(closed_loop, (0, 8.0), np.r_[r0, dr0], method="LSODA", rtol=1e-7,
                    atol=1e-9, max_step=0.01)
    err = np.linalg.norm(ref(sol.t).r - sol.y[:3].T, axis=1).max()
    assert err < bounds.e_bound
