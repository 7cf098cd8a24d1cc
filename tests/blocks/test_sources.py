"""The sources (``fmi_pd.blocks.sources``): the reference filter of eq. 19 (Remark 1), any
r, dr, ddr as a reference signal."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from fmi_pd.blocks import PiecewiseLinear, ReferenceFilter, ReferenceSignal
from fmi_pd.errors import InputError
from fmi_pd.sim import Loop


def bessel3(omega_b: float) -> tuple[float, float, float]:
    """(f1, f2, f3) of eq. 19 for a third-order Bessel filter (MATLAB besself's normalisation)."""
    _, den = signal.bessel(3, omega_b, analog=True, norm="phase")
    den = den / den[0]
    return den[3], den[2], den[1]


# ---------------------------------------------------------------------- references --

def test_reference_filter_matches_lsim_and_remark_1_delay():
    times, values = [0.0, 1.0, 3.0, 8.0, 10.0, 20.0], [0.0, 0.0, 2.0, 2.0, -1.0, -1.0]
    coefficients = bessel3(3.0)
    loop = Loop(step=1e-3)
    loop.add("rt", PiecewiseLinear(times, values, name="r_tilde"))
    loop.add("ref", ReferenceFilter(coefficients))
    loop.connect("rt.r_tilde", "ref.r_tilde")
    result = loop.run(20.0)
    t = result["time"]
    f1, f2, f3 = coefficients
    system = signal.lti([f1], [1.0, f3, f2, f1])
    _, r, _ = signal.lsim(system, np.interp(t, times, values), t)
    _, dr, _ = signal.lsim(signal.lti([f1, 0.0], [1.0, f3, f2, f1]), np.interp(t, times, values), t)
    assert np.abs(result["ref.r"] - r).max() < 1e-6
    assert np.abs(result["ref.dr"] - dr).max() < 1e-5
    # Remark 1: r(t) ~= r_tilde(t - t_r), t_r = 3 pi / (4 omega_b): on a ramp the filter lags
    # by its low-frequency group delay f2 / f1, within 5 % of t_r
    t_r, lag = 3 * math.pi / (4 * 3.0), f2 / f1
    assert abs(lag - t_r) < 0.05 * t_r
    ramp = (t > 2.7) & (t < 3.0)
    assert np.abs(result["ref.r"][ramp] - np.interp(t[ramp] - lag, times, values)).max() < 5e-3
    assert abs(result["ref.r"][-1] + 1.0) < 1e-4 and abs(result["ref.ddr"]).max() < 20


def test_reference_filter_rejects_unstable_coefficients():
    with pytest.raises(InputError, match="stable"):
        ReferenceFilter((1.0, 1.0, 0.5))


def test_reference_signal_takes_any_r_dr_ddr_callable():
    block = ReferenceSignal(lambda t: (np.array([t, 2 * t]), np.array([1.0, 2.0]),
                                       np.zeros(2)), m=2)
    assert block.output_names == ("r1", "r2", "dr1", "dr2", "ddr1", "ddr2")
    assert block.outputs(3.0, (), ()) == (3.0, 6.0, 1.0, 2.0, 0.0, 0.0)
