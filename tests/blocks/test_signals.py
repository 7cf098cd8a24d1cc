"""The signal blocks (``fmi_pd.blocks.signals``): sensor noise, zero-order hold, the real
derivative of Remark 12."""

from __future__ import annotations

import math

import numpy as np

from fmi_pd.blocks import Expression, RealDerivative, Sum, UniformNoise, ZeroOrderHold
from fmi_pd.sim import Loop


def _noise_loop(seed: int, T: float | None = None) -> Loop:
    loop = Loop(step=1e-3)
    loop.add("v", Expression(lambda t: math.cos(t), ["v"]))
    loop.add("noise", UniformNoise(0.05, seed=seed, sample_time=T))
    loop.add("sensor", Sum({"v": 1.0, "n": 1.0}))
    loop.connect(["v.v", "noise.n"], ["sensor.v", "sensor.n"])
    return loop


def test_noise_is_reproducible_by_seed_and_bounded():
    a, b = _noise_loop(7).run(1.0), _noise_loop(7).run(1.0)
    assert np.array_equal(a["sensor.y"], b["sensor.y"])
    loop = _noise_loop(7)
    assert np.array_equal(loop.run(1.0), loop.run(1.0))  # a rerun restarts the sequence
    c = _noise_loop(8).run(1.0)
    assert not np.array_equal(a["noise.n"], c["noise.n"])
    n = a["noise.n"]
    assert np.abs(n).max() <= 0.05 and np.abs(n).max() > 0.045 and abs(n.mean()) < 0.005
    np.testing.assert_allclose(a["sensor.y"], np.cos(a["time"]) + n, atol=1e-15)
    held = _noise_loop(7, T=0.01).run(1.0)["noise.n"]
    assert np.all(held[:10] == held[0]) and held[10] != held[0]


def test_zero_order_hold():
    loop = Loop(step=0.01)
    loop.add("clock", Expression(lambda t: t, ["t"]))
    loop.add("zoh", ZeroOrderHold(0.1))
    loop.connect("clock.t", "zoh.u")
    result = loop.run(1.0)
    np.testing.assert_allclose(result["zoh.y"], np.floor(result["time"] / 0.1 + 1e-9) * 0.1,
                               atol=1e-12)


def test_real_derivative_of_remark_12():
    tau = 1e-3
    loop = Loop(step=1e-4)
    loop.add("x", Expression(lambda t: math.sin(t), ["x"]))
    loop.add("d", RealDerivative(tau))
    loop.connect("x.x", "d.u")
    result = loop.run(2.0)
    late = result["time"] > 20 * tau
    assert np.abs(result["d.y"][late] - np.cos(result["time"][late])).max() < 2 * tau
