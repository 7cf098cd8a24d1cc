"""Majorant systems (Theorem 1, eq. 51) and the bounds of Theorem 2 on Application 4."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmi_pd.design import (
    PositivityError,
    bessel_reference,
    check_positivity,
    function_reference,
    lyapunov_matrix,
    majorant_curve,
    noisy_gamma,
    parameter_box,
    plant_from_callables,
    sampled_psi,
    state_region,
    theorem1_majorant,
    tracking_bounds,
)
from fmi_pd.design.majorant import _Sampler
from fmi_pd.errors import InputError

TF = 20.0
G = np.array([[3.0]])  # eq. 78


def F77(t, y, dy, p):
    return (1 / (2 + np.sin(t / 5) ** 2))[:, None, None]


def f77(t, y, dy, d, p):
    y, dy = y[:, 0], dy[:, 0]
    return (-dy**3 / 20 + y * (dy - dy**3) / 100 + np.sin(y / 2) * dy**2 / 5
            + np.arctan(t / 5) * np.sin(t / 10))[:, None]


PLANT77 = plant_from_callables(F77, f77, 1, 1, vectorized=True, name="eq. 77")
# Figure 36 is not legible: a piecewise-linear signal of our choice (rest, rise to 1, hold,
# fall to -0.5, hold, back to 0), filtered by the Bessel filter with omega_b = 3 rad/s.
REF36 = bessel_reference([0, 1, 3, 6, 9, 12, 14, 20], [0, 0, 1, 1, -0.5, -0.5, 0, 0], 3.0)


def simulate_max_error(a: float) -> float:
    def rhs(t, x):
        r, dr, _ = REF36(t)
        u = 3.0 * (2 * a * a * (r[0] - x[0]) + 2 * a * (dr[0] - x[1]))
        tt = np.array([t])
        return [x[1], F77(tt, 0, 0, 0)[0, 0, 0] * u + f77(tt, np.array([[x[0]]]),
                                                          np.array([[x[1]]]), 0, 0)[0, 0]]

    r0, dr0, _ = REF36(0.0)
    sol = solve_ivp(rhs, (0, TF), [r0[0], dr0[0]], method="LSODA", rtol=1e-9, atol=1e-11,
                    max_step=0.01)
    return float(np.abs(REF36(sol.t).r[:, 0] - sol.y[0]).max())


@pytest.fixture(scope="module")
def app4_bounds():
    rho = np.concatenate([np.linspace(0, 1, 21)[:-1], np.geomspace(1, 500, 30)])
    return {a: tracking_bounds(majorant_curve(PLANT77, G, REF36, a, rho, tf=TF))
            for a in (5.0, 10.0, 20.0)}


def test_application_4_rho1_decreases_as_one_over_a(app4_bounds):
    b5, b10, b20 = (app4_bounds[a] for a in (5.0, 10.0, 20.0))
    assert all(b.rho1 < b.rho2 < np.inf for b in (b5, b10, b20))
    assert b5.rho1 / b10.rho1 == pytest.approx(2.0, rel=0.15)
    assert b5.rho1 / b20.rho1 == pytest.approx(4.0, rel=0.15)
    assert b5.rho2 < b10.rho2 < b20.rho2  # the attraction interval grows with a


def test_application_4_bounds_hold_in_simulation(app4_bounds):
    errors = {a: simulate_max_error(a) for a in app4_bounds}
    for a, b in app4_bounds.items():
        assert errors[a] < b.e_bound
    # The paper: max|e| ratios 4.08 (a = 5 vs 10) and 16.69 (5 vs 20), ~ 1/a^2.
    assert errors[5.0] / errors[10.0] == pytest.approx(4.0, rel=0.1)
    assert errors[5.0] / errors[20.0] == pytest.approx(16.0, rel=0.1)


def test_eq51_integrand_is_x_P_A_x_plus_B_w_over_rho():
    """The (u, z) parametrisation against the direct formula with P of eq. 37, A of eq. 34."""
    a, m = 4.0, 2
    rng = np.random.default_rng(5)
    Fm = rng.normal(size=(2, 2)) + 3 * np.eye(2)
    plant = plant_from_callables(lambda t, y, dy, p: Fm * (1 + 0.1 * np.sin(y[0])),
                                 lambda t, y, dy, d, p: np.array([y[1] * dy[0], -dy[1] ** 2]),
                                 2, 2)
    Gm = np.array([[0.5, 0.1], [0.0, 0.7]])
    ref = function_reference(lambda t: np.c_[np.sin(t), t], lambda t: np.c_[np.cos(t), 1 + 0 * t],
                             lambda t: np.c_[-np.sin(t), 0 * t], m=2)
    sampler = _Sampler(plant, Gm, ref, a, (0.0, 3.0), None, 0.0, 16, 0)
    P = lyapunov_matrix(a, m)
    for rho in (0.3, 2.0):
        values = sampler.values(rho, sampler.samples, "eq51")
        for z, value in zip(sampler.samples, values):
            t = z[2 * m]
            u, zz = z[:m], z[m:2 * m]
            x = rho * np.r_[u / a, zz - u]                      # (e, de) on ||x||_P = rho
            assert np.sqrt(x @ P @ x) == pytest.approx(rho)
            r, dr, ddr = ref(t)
            y, dy = r - x[:m], dr - x[m:]
            H = plant.F(t, y, dy, np.zeros(0)) @ Gm
            A = np.block([[np.zeros((m, m)), np.eye(m)], [-2 * a * a * H, -2 * a * H]])
            w = ddr - plant.f(t, y, dy, np.zeros(0), np.zeros(0))
            assert value == pytest.approx(x @ P @ (A @ x + np.r_[np.zeros(m), w]) / rho)


def test_eq51_for_a_linear_plant_is_minus_a_rho_plus_max_ddr():
    """F = 1, G = 1, f = 0: chi(rho) = max (-a rho (|u|^2 + |z|^2) + z ddr) = -a rho + max|ddr|."""
    plant = plant_from_callables(lambda t, y, dy, p: np.ones((len(t), 1, 1)),
                                 lambda t, y, dy, d, p: np.zeros((len(t), 1)), 1, 1,
                                 vectorized=True)
    ref = function_reference(lambda t: np.sin(2 * t), lambda t: 2 * np.cos(2 * t),
                             lambda t: -4 * np.sin(2 * t))
    rho = np.linspace(0, 2, 9)
    curve = majorant_curve(plant, np.eye(1), ref, 3.0, rho, tf=2.0, n_samples=64)
    np.testing.assert_allclose(curve.chi, -3.0 * rho + 4.0, atol=1e-9)
    b = tracking_bounds(curve)
    assert b.rho1 == pytest.approx(4.0 / 3.0) and b.rho2 == np.inf
    assert b.e_bound == pytest.approx(4.0 / 9.0) and b.de_bound == pytest.approx(np.sqrt(2) * 4 / 3)


def test_eq51_is_deterministic_for_a_seed():
    rho = np.linspace(0, 0.6, 7)
    c1, c2 = (majorant_curve(PLANT77, G, REF36, 10.0, rho, tf=TF, n_samples=64, seed=3)
              for _ in range(2))
    np.testing.assert_array_equal(c1.chi, c2.chi)


def test_theorem1_majorant_is_more_conservative_than_eq51():
    a, rho = 10.0, np.linspace(0, 1, 41)
    psi = sampled_psi(PLANT77, REF36, a, rho, tf=TF, n_samples=256)
    assert np.all(np.diff(psi) >= 0)  # class K
    t1 = tracking_bounds(theorem1_majorant(a, psi, rho))
    e51 = tracking_bounds(majorant_curve(PLANT77, G, REF36, a, rho, tf=TF))
    assert t1.rho1 >= e51.rho1 * 0.999
    assert t1.rho1 == pytest.approx(psi[0] / a, rel=0.1)  # rho1 ~ gamma_c / a (eq. 46)


def test_velocity_noise_raises_chi_by_up_to_2_a_H_n():
    """Theorem 3: the noise adds z^T 2 a H n; with H = F G in [1, 1.5] it is <= 2 a 1.5 n."""
    a, n, rho = 10.0, 0.05, np.array([0.0, 0.2, 0.5])
    clean = majorant_curve(PLANT77, G, REF36, a, rho, tf=TF, n_samples=128)
    noisy = majorant_curve(PLANT77, G, REF36, a, rho, tf=TF, n_samples=128, velocity_noise=n)
    increase = noisy.chi - clean.chi
    assert np.all(increase > 0) and np.all(increase <= 2 * a * 1.5 * n + 1e-9)
    gamma_c = float(clean.chi[0])
    assert noisy_gamma(gamma_c, a, 1.5, n) == pytest.approx(gamma_c + 2 * a * 1.5 * n)


def test_bad_a_is_a_one_line_error_naming_a():
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(InputError, match=r"^a: must be > 0"):
            majorant_curve(PLANT77, G, REF36, bad, [0.0, 1.0], tf=TF)
    with pytest.raises(InputError, match=r"^a: "):
        theorem1_majorant(-2.0, lambda r: 1 + r, [0.0, 1.0])


def test_no_equilibrium_is_a_one_line_error_naming_a():
    curve = theorem1_majorant(1.0, lambda r: 2.0 + r**2, np.linspace(0, 3, 31))
    with pytest.raises(InputError, match=r"^a: chi\(rho\) > 0 on the whole grid"):
        tracking_bounds(curve)


def test_theorem2_on_an_analytic_psi():
    """psi = gamma + k rho^2: rho1,2 = roots of k rho^2 - a rho + gamma, a_breve = 2 sqrt(k gamma)."""
    a, k, gamma = 5.0, 0.5, 2.0
    rho = np.linspace(0, 12, 2401)
    b = tracking_bounds(theorem1_majorant(a, lambda r: gamma + k * r**2, rho))
    disc = np.sqrt(a * a - 4 * k * gamma)
    assert b.rho1 == pytest.approx((a - disc) / (2 * k), rel=1e-9)
    assert b.rho2 == pytest.approx((a + disc) / (2 * k), rel=1e-9)
    assert b.a_breve == pytest.approx(2 * np.sqrt(k * gamma), rel=1e-5)
    # Remark 4, against the closed-form solution of d rho/dt = k (rho - rho1)(rho - rho2).
    r1, r2, r0 = b.rho1, b.rho2, b.rho0

    def time_to(target):
        return np.log((target - r2) * (r0 - r1) / ((target - r1) * (r0 - r2))) / (k * (r2 - r1))

    assert b.t50 == pytest.approx(time_to(r1 + 0.5 * (r0 - r1)), rel=1e-3)
    assert b.t5 == pytest.approx(time_to(r1 + 0.05 * (r0 - r1)), rel=1e-3)


def test_parameter_box_enters_eq51():
    """A wider box can only raise chi (the maximum is over more parameters)."""
    def plant(lo, hi):
        return plant_from_callables(lambda t, y, dy, p: (1 / p[:, 0])[:, None, None],
                                    lambda t, y, dy, d, p: -(p[:, 0] * dy[:, 0])[:, None], 1, 1,
                                    box=parameter_box({"M": (lo, hi)}), vectorized=True)
    rho = np.linspace(0, 1, 6)
    narrow = majorant_curve(plant(1.0, 1.0), np.array([[2.0]]), REF36, 5.0, rho, tf=TF,
                            n_samples=128)
    wide = majorant_curve(plant(0.8, 1.2), np.array([[2.0]]), REF36, 5.0, rho, tf=TF,
                          n_samples=128)
    assert np.all(wide.chi >= narrow.chi - 1e-9)


def test_theorem1_needs_a_gain_that_meets_eq2():
    region = state_region(1, t=(0.0, TF))
    ok = check_positivity(PLANT77, G, region)
    theorem1_majorant(10.0, lambda r: 1 + r, [0.0, 1.0], positivity=ok)
    bad = check_positivity(PLANT77, np.array([[2.0]]), region)
    with pytest.raises(PositivityError, match=r"^G: .*margin -0\.666667"):
        theorem1_majorant(10.0, lambda r: 1 + r, [0.0, 1.0], positivity=bad)


def test_both_equilibria_are_refined_together_from_a_coarse_grid():
    """From a grid of 4 points, the refinement finds the roots of k rho^2 - a rho + gamma:
    each pass is one call of ``evaluate`` holding points inside both brackets."""
    from dataclasses import replace

    a, k, gamma = 5.0, 0.5, 2.0
    curve = theorem1_majorant(a, lambda r: gamma + k * r**2, [0.0, 4.0, 8.0, 12.0])
    calls = []

    def counted(r):
        calls.append(np.array(r))
        return curve.evaluate(r)

    b = tracking_bounds(replace(curve, evaluate=counted))
    disc = np.sqrt(a * a - 4 * k * gamma)
    assert b.rho1 == pytest.approx((a - disc) / (2 * k), rel=1e-9)
    assert b.rho2 == pytest.approx((a + disc) / (2 * k), rel=1e-9)
    assert np.any((calls[0] > 0) & (calls[0] < 4)) and np.any((calls[0] > 8) & (calls[0] < 12))
    assert all(np.all(np.diff(r) > 0) for r in calls)
    assert len(calls) <= 15  # a ninth of the bracket per pass, then the secant converges


@pytest.mark.parametrize("rows", [32768, 128])  # all rho in one batch; two rho per batch
def test_the_samples_at_many_rho_in_one_batch_are_those_at_each_rho_alone(rows, monkeypatch):
    """:meth:`_Sampler.sampled` stacks every rho on the batch axis: the same optimised
    directions and values as one rho at a time."""
    monkeypatch.setattr("fmi_pd.design.majorant._BATCH_ROWS", rows)
    sampler = _Sampler(PLANT77, G, REF36, 5.0, (0.0, TF), None, 0.0, 64, 0)
    rho = np.array([0.0, 0.3, 1.0, 2.5])
    vals, pts = sampler.sampled(rho, "eq51", keep=64)
    for i, r in enumerate(rho):
        alone_vals, alone_pts = sampler.best_directions(float(r), sampler.samples,
                                                        sampler.sample_ref)
        order = np.argsort(alone_vals)[::-1]
        alone_vals, alone_pts = alone_vals[order], alone_pts[order]
        np.testing.assert_allclose(vals[i], alone_vals, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pts[i], alone_pts, rtol=1e-12, atol=1e-12)


def test_the_sphere_maximizer_is_the_global_maximum_on_the_unit_sphere():
    """Against the maximum over 200,000 random unit vectors and the optimality conditions
    ``(mu I - Q) v = b / 2``, ``mu >= lambda_max(Q)``; with the hard case (``b`` orthogonal to
    the top eigenvector) and ``Q = 0``."""
    from fmi_pd.design.majorant import _sphere_maximizer

    rng = np.random.default_rng(4)
    n = 6
    A = rng.standard_normal((40, n, n))
    Q = A + np.swapaxes(A, 1, 2)
    b = rng.standard_normal((40, n)) * rng.choice([1e-3, 1.0, 30.0], (40, 1))
    lam, U = np.linalg.eigh(Q[0])
    b[0] = U[:, :-1] @ rng.standard_normal(n - 1) * 0.1  # hard case: no component on the top
    Q[1], b[1] = 0.0, rng.standard_normal(n)
    v = _sphere_maximizer(Q, b)
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, rtol=1e-14)
    value = np.einsum("ki,kij,kj->k", v, Q, v) + np.einsum("ki,ki->k", b, v)
    w = rng.standard_normal((200_000, n))
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    for k in range(len(Q)):
        sampled = np.max(np.einsum("ki,ij,kj->k", w, Q[k], w) + w @ b[k])
        assert value[k] >= sampled - 1e-9 * (1 + abs(sampled))
        if k == 0:
            continue  # the hard case: (mu I - Q) is singular
        mu = v[k] @ (Q[k] @ v[k]) + b[k] @ v[k] / 2  # v^T (mu I - Q) v = b^T v / 2
        np.testing.assert_allclose(mu * v[k] - Q[k] @ v[k], b[k] / 2, atol=1e-9 * (1 + abs(mu)))
        assert mu >= np.linalg.eigvalsh(Q[k])[-1] - 1e-9


def test_rho1_lies_beyond_every_point_where_the_sampled_chi_is_positive():
    """chi is a sampled maximum, at most the true one: a point where it is > 0 proves the
    true chi > 0 there. A search that finds chi > 0 at a rho after one where it found
    chi <= 0 (in rho1's bracket) moves rho1 beyond it, not before."""
    from dataclasses import replace

    a, k, gamma = 5.0, 0.5, 2.0
    curve = theorem1_majorant(a, lambda r: gamma + k * r**2, [0.0, 4.0, 8.0, 12.0])
    root = (a - np.sqrt(a * a - 4 * k * gamma)) / (2 * k)  # 0.417
    dip = (0.05, 0.1)  # a stretch before the root where the search "misses" the maximum

    def missing(r):
        values = np.asarray(curve.evaluate(r), float).copy()
        values[(r > dip[0]) & (r < dip[1])] = -1.0
        return values

    b = tracking_bounds(replace(curve, evaluate=missing))
    assert b.rho1 == pytest.approx(root, rel=1e-9)


def test_a_rho_searched_again_is_at_least_what_it_was():
    """Every search of eq. 51 around earlier ones starts from their optima too: chi at a rho
    searched again, alone, is at least its value in the earlier batch (it was not, when
    only the grid's optima were the extra starts: the root of app3_a4 moved by 4e-3)."""
    rho = np.linspace(0.0, 4.0, 6)
    curve = majorant_curve(PLANT77, G, REF36, 5.0, rho, tf=TF, n_samples=16, seed=2)
    batch = np.linspace(0.05, 0.75, 8)
    before = curve.evaluate(batch)
    again = np.array([curve.evaluate(np.array([r]))[0] for r in batch])
    assert np.all(again >= before)
