"""Remark 5: the constants of eqs. 49-50 computed from the closed loop of eq. 48."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import integrate, signal

from fmi_pd.design.linearizing import linearizing_response, remark5_constants, remark5_ranges


def test_eq49_constants_from_the_impulse_response():
    c = remark5_constants(a=1.0)
    assert round(c.e_constant, 3) == 0.545 and round(c.de_constant, 3) == 0.674
    # Independent closed forms: sum over the half periods of the damped sine,
    # int |e^-t sin t| dt = coth(pi/2) / 2, and the total variation of e^-t sin t,
    # |v0| (1 + coth(pi/2)) with v0 = e^(-pi/4) sin(pi/4) its first extremum.
    coth = 1.0 / np.tanh(np.pi / 2)
    assert c.e_constant == pytest.approx(coth / 2, rel=1e-9)
    assert c.de_constant == pytest.approx(np.exp(-np.pi / 4) * np.sin(np.pi / 4) * (1 + coth),
                                          rel=1e-9)


@pytest.mark.parametrize("a", [2.0, 7.5])
def test_printed_integrals_miss_a_factor_one_over_a(a):
    """eq. 49 prints int|e^-at sin(at)| dt and int|d/dt(e^-at sin(at))| dt; they equal
    0.545 / a and 0.674, while the bounds are 0.545 / a^2 and 0.674 / a: the impulse response
    of eq. 48 is e^-at sin(at) / a."""
    c = remark5_constants(a)
    assert c.printed_e_integral * a == pytest.approx(c.e_constant, rel=1e-8)
    assert c.printed_de_integral == pytest.approx(c.de_constant, rel=1e-8)
    resp = linearizing_response(a, 1.0)
    assert resp.e_gain == pytest.approx(0.5451657 / a**2, rel=1e-6)
    assert resp.de_gain == pytest.approx(0.6739165 / a, rel=1e-6)
    # The impulse response of scipy agrees with e^-at sin(at) / a.
    t = np.linspace(0, 10 / a, 200)
    _, g = signal.impulse(([1.0], [1.0, 2 * a, 2 * a * a]), T=t)
    np.testing.assert_allclose(g, np.exp(-a * t) * np.sin(a * t) / a, atol=1e-9)


def test_h_equal_one_properties():
    a = 3.0
    r = linearizing_response(a, 1.0)
    assert r.damping_ratio == pytest.approx(np.sqrt(2) / 2)
    assert r.cutoff_frequency == pytest.approx(np.sqrt(2) * a, rel=1e-9)  # Butterworth
    assert r.time_constant == pytest.approx(1 / a)
    assert round(100 * r.overshoot, 2) == 4.32
    # The overshoot from a simulated step response.
    t = np.linspace(0, 10 / a, 20001)
    _, y = signal.step(([2 * a * a], [1, 2 * a, 2 * a * a]), T=t)
    assert y.max() - 1 == pytest.approx(r.overshoot, abs=1e-6)


def test_h_greater_than_one_ranges_of_eq50():
    rng = remark5_ranges(h_max=1e4)
    assert np.round(rng.e_constant, 3).tolist() == [0.5, 0.545]
    assert round(rng.de_constant[0], 3) == 0.674 and 0.999 < rng.de_constant[1] < 1.0
    assert rng.cutoff_over_a[0] == pytest.approx(1.0, abs=1e-4)
    assert rng.cutoff_over_a[1] == pytest.approx(np.sqrt(2))
    assert rng.time_constant_times_a == pytest.approx((0.5, 1.0), abs=1e-9)
    assert rng.overshoot[1] == pytest.approx(np.exp(-np.pi)) and rng.overshoot[0] == 0.0
    # The damping ratio is sqrt(h / 2) >= sqrt(2)/2 for h > 1; the remark prints "<=".
    assert rng.damping_ratio[0] == pytest.approx(np.sqrt(2) / 2)
    assert rng.damping_ratio[1] > 1


def test_e_bound_is_attained_by_the_worst_disturbance():
    """||e|| <= ||g||_1 max|d| is tight: d(t) = -sign(g(T - t)) drives e(T) to ||g||_1."""
    a, T = 2.0, 8.0
    resp = linearizing_response(a, 1.0)
    g = lambda t: np.exp(-a * t) * np.sin(a * t) / a  # noqa: E731

    def rhs(t, x):
        return [x[1], -2 * a * x[1] - 2 * a * a * x[0] + np.sign(g(T - t))]

    sol = integrate.solve_ivp(rhs, (0, T), [0, 0], max_step=1e-3, rtol=1e-10, atol=1e-12)
    assert sol.y[0, -1] == pytest.approx(resp.e_gain, rel=1e-3)
