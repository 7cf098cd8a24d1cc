"""Application 4: the PD law (78) on the time-varying plant (77), a = 5, 10, 20.

The paper reports max|e|(a=5) / max|e|(a=10) = 4.08 and max|e|(a=5) / max|e|(a=20) = 16.69:
for large a the maximum error scales as 1 / a^2 (eq. 46, Remark 3).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from fmi_pd.blocks import PDLaw, PiecewiseLinear, ReferenceFilter
from fmi_pd.sim import FMUBlock, Loop
from fmi_pd.build import builtin_fmu

# A piecewise-linear r_tilde (Figure 36 shows its filtered version, not its breakpoints).
TIMES = [0.0, 1.0, 3.0, 8.0, 12.0, 17.0, 20.0, 25.0]
VALUES = [0.0, 0.0, 2.0, 2.0, -2.0, -2.0, 0.0, 0.0]


def bessel_coefficients(omega_b: float) -> tuple[float, float, float]:
    """f1, f2, f3 of eq. 19 for the third-order Bessel filter with cutoff omega_b."""
    _, den = signal.bessel(3, omega_b, analog=True, norm="phase")
    den = den / den[0]
    return den[3], den[2], den[1]


def max_error(a: float, kind: str = "CS") -> float:
    loop = Loop(step=1e-3)
    loop.add("plant", FMUBlock(builtin_fmu("ScalarTV"), kind))
    loop.add("r_tilde", PiecewiseLinear(TIMES, VALUES, name="r_tilde"))
    loop.add("ref", ReferenceFilter(bessel_coefficients(3.0)))
    loop.add("pd", PDLaw(a=a, G=3.0))  # eq. 78, G = 3 satisfies condition (2)
    loop.connect("r_tilde.r_tilde", "ref.r_tilde")
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "plant.u")
    result = loop.run(30.0)
    return float(np.abs(result["pd.e"]).max())


def test_error_ratios_near_4_and_16():
    e = {a: max_error(a) for a in (5.0, 10.0, 20.0)}
    r10, r20 = e[5.0] / e[10.0], e[5.0] / e[20.0]
    print(f"\nApp 4: max|e| = {e}; ratios {r10:.3f} (paper 4.08), {r20:.3f} (paper 16.69)")
    assert 3.8 < r10 < 4.3 and 15.0 < r20 < 17.5
    assert e[5.0] < 0.05  # and small in absolute terms


def test_model_exchange_gives_the_same_errors():
    assert max_error(20.0, "ME") == pytest.approx(max_error(20.0, "CS"), rel=1e-3)
