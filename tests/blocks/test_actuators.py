"""The actuators (``fmi_pd.blocks.actuators``): the PWM modulator of Example A6."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmi_pd.blocks import PWM, Constant, Expression
from fmi_pd.errors import InputError
from fmi_pd.sim import Loop


def test_pwm_period_mean_equals_the_held_input():
    h, period, u_max = 1e-3, 0.02, 10.0
    loop = Loop(step=h)
    loop.add("u", Expression(lambda t: 12.0 * math.sin(3.0 * t), ["u"]))
    loop.add("pwm", PWM(period, u_max))
    loop.connect("u.u", "pwm.u")
    result = loop.run(2.0)
    k = round(period / h)
    y = result["pwm.y"][:-1].reshape(-1, k)
    held = result["u.u"][:-1:k]
    np.testing.assert_allclose(y.mean(axis=1), np.clip(held, -u_max, u_max), atol=1e-12)
    assert np.all(np.abs(y) <= u_max) and np.isin(y, [-u_max, u_max]).mean() > 0.9
    # quantized switching: two levels only, mean within one step's worth
    loop.blocks["pwm"].quantize = True
    y = loop.run(2.0)["pwm.y"][:-1].reshape(-1, k)
    assert np.all(np.isin(y, [-u_max, u_max]))
    assert np.abs(y.mean(axis=1) - np.clip(held, -u_max, u_max)).max() <= 2 * u_max / k + 1e-12


def test_pwm_period_must_be_a_multiple_of_the_step():
    loop = Loop(step=1e-3)
    loop.add("u", Constant(1.0, ["u"]))
    loop.add("pwm", PWM(0.0105, 10.0))
    loop.connect("u.u", "pwm.u")
    with pytest.raises(InputError, match="PWM: period"):
        loop.run(0.1)
