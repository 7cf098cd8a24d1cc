"""References of Remark 1 (Bessel filter eq. 19, splines) and Remarks 9-10."""

from __future__ import annotations

from math import factorial

import numpy as np
import pytest
from scipy import signal

from fmi_pd.design.references import (
    bessel_delay,
    bessel_filter_coefficients,
    bessel_reference,
    left_extended,
    piecewise_linear,
    spline_reference,
    time_scaled,
)
from fmi_pd.errors import InputError

OMEGA_B = 3.0


def test_coefficients_are_the_third_order_bessel_polynomial():
    """Reverse Bessel polynomial theta_3(s) = sum_k (2n-k)! / (2^(n-k) k! (n-k)!) s^k =
    s^3 + 6 s^2 + 15 s + 15, scaled s -> s k / omega_b so that f1 = omega_b^3 (the phase
    normalisation of MATLAB's besself: the asymptotes of a Butterworth filter at omega_b)."""
    n = 3
    theta = [factorial(2 * n - k) / (2 ** (n - k) * factorial(k) * factorial(n - k))
             for k in range(n + 1)]  # coefficients of s^0 .. s^3
    assert theta == [15.0, 15.0, 6.0, 1.0]
    k = theta[0] ** (1 / 3)
    f1, f2, f3 = (theta[j] * (OMEGA_B / k) ** (3 - j) for j in range(3))
    assert bessel_filter_coefficients(OMEGA_B) == pytest.approx((f1, f2, f3), rel=1e-12)


def test_delay_is_about_3_pi_over_4_omega_b():
    f1, f2, f3 = bessel_filter_coefficients(OMEGA_B)
    t_r = bessel_delay(OMEGA_B)
    w = np.linspace(1e-3, 1.0, 400) * OMEGA_B
    _, h = signal.freqs([f1], [1, f3, f2, f1], w)
    phase_delay = -np.unwrap(np.angle(h)) / w
    assert np.all(np.abs(phase_delay / t_r - 1) < 0.05)  # within 5 % up to omega_b
    assert np.angle(h[-1]) == pytest.approx(-3 * np.pi / 4, rel=0.01)
    # A ramp lags by the DC group delay f2 / f1 = 2.466 / omega_b (vs 2.356 / omega_b).
    ref = bessel_reference([0.0, 30.0], [0.0, 30.0], OMEGA_B)
    lag = 20.0 - ref(20.0).r[0]
    assert lag == pytest.approx(f2 / f1, rel=1e-9) and lag / t_r == pytest.approx(1.0, abs=0.05)


def test_slow_sine_is_delayed_by_t_r():
    omega = OMEGA_B / 10
    t = np.linspace(0.0, 120.0, 12001)
    _, y, _ = signal.lsim(signal.lti(*_abcd()), np.sin(omega * t), t)
    late = t > 60
    assert np.abs(y[late, 0] - np.sin(omega * (t[late] - bessel_delay(OMEGA_B)))).max() < 0.02


def _abcd():
    f1, f2, f3 = bessel_filter_coefficients(OMEGA_B)
    A = np.array([[0, 1, 0], [0, 0, 1], [-f1, -f2, -f3]])
    return A, np.array([[0], [0], [f1]]), np.eye(3), np.zeros((3, 1))


def test_filtered_piecewise_linear_matches_lsim_exactly():
    times, values = [0, 1, 3, 6, 9, 12, 14], [0, 0, 1, 1, -0.5, -0.5, 0]
    ref = bessel_reference(times, values, OMEGA_B)
    t = np.linspace(0, 20, 4001)
    u = piecewise_linear(times, np.array(values)[:, None], t)[:, 0]
    _, y, _ = signal.lsim(signal.lti(*_abcd()), u, t)  # linear interpolation = exact for PL
    r, dr, ddr = ref(t)
    np.testing.assert_allclose(np.c_[r, dr, ddr], y, atol=1e-10)
    assert r.shape == (len(t), 1) and ref(2.0).r.shape == (1,)


def test_mimo_filter_channels_and_initial_state():
    state0 = np.array([[1.0, -1.0], [0.5, 0.0], [0.0, 0.0]])
    ref = bessel_reference([0, 5], [[1, -1], [2, 0]], OMEGA_B, state0=state0)
    np.testing.assert_allclose(np.stack(ref(0.0)), state0, atol=1e-12)
    assert ref(np.array([0.0, 50.0])).r[1] == pytest.approx([2.0, 0.0])


@pytest.mark.parametrize("degree", [2, 3])
def test_splines_interpolate_with_bounded_second_derivative(degree):
    times, values = [0.0, 1.0, 2.5, 3.0, 4.0], [0.0, 1.0, -1.0, 0.5, 0.0]
    ref = spline_reference(times, values, degree)
    assert ref(np.array(times)).r[:, 0] == pytest.approx(values)
    t = np.linspace(0, 4, 4001)
    r, dr, ddr = ref(t)
    np.testing.assert_allclose(np.gradient(r[:, 0], t)[1:-1], dr[1:-1, 0], atol=5e-3)
    assert np.isfinite(ddr).all()
    if degree == 2:  # piecewise-constant second derivative
        assert len(np.unique(np.round(ddr[:, 0], 9))) <= len(times)
    with pytest.raises(InputError, match="^degree: "):
        spline_reference(times, values, 4)


def test_time_scaling_of_remark_9():
    ref = spline_reference([0, 1, 2, 3], [0, 1, 0, 1])
    slow = time_scaled(ref, 0.1)
    t = np.array([0.5, 7.0, 21.0])
    r, dr, ddr = slow(t)
    r0, dr0, ddr0 = ref(0.1 * t)
    np.testing.assert_allclose(r, r0)
    np.testing.assert_allclose(dr, 0.1 * dr0)
    np.testing.assert_allclose(ddr, 0.01 * ddr0)  # ddr (and, for large a, e) scales by s^2


def test_left_extension_of_remark_10():
    ref = bessel_reference([0, 1, 3], [0, 0, 1], OMEGA_B, state0=[[0.2], [0.3], [-0.1]])
    ext = left_extended(ref, 2.0, start=[1.5])
    np.testing.assert_allclose(np.stack(ext(0.0))[:, 0], [1.5, 0.0, 0.0], atol=1e-12)
    for k in range(3):  # r, dr, ddr continuous at the junction
        assert ext(2.0 - 1e-9)[k] == pytest.approx(ext(2.0 + 1e-9)[k], abs=1e-6)
    t = np.array([2.0, 3.5, 9.0])
    np.testing.assert_allclose(ext(t).ddr, ref(t - 2.0).ddr)


def test_a_time_has_the_same_bits_alone_as_among_others():
    """The design asks the reference at a few times of one segment per step (the fast path)
    and at hundreds across segments: a time's value may not depend on which."""
    ref = bessel_reference([0, 1, 3, 6], [[0, 2], [0, 2], [1, -1], [1, 0]], OMEGA_B)
    t = np.array([-0.5, 0.2, 0.7, 1.0, 2.5, 2.9, 3.0, 5.5, 6.0, 9.0])
    together = ref.evaluate(t)
    for i, ti in enumerate(t):
        alone = ref.evaluate(np.array([ti]))
        for got, want in zip(alone, together):
            assert got[0].tobytes() == want[i].tobytes()
    one_segment = np.array([1.1, 1.5, 2.9])
    assert np.array_equal(np.stack(ref.evaluate(one_segment)),
                          np.stack(ref.evaluate(np.r_[one_segment, 7.0]))[:, :3])
