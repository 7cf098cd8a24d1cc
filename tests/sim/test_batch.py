"""Batched runs (``Loop.run_batch``): N points in lockstep equal N single runs, point by point,
and a point whose FMU fails stops alone."""

from __future__ import annotations

import numpy as np
import pytest

from fmi_pd.blocks import Constant, PDLaw, PWM, ReferenceFilter
from fmi_pd.design import bessel_filter_coefficients
from fmi_pd.sim import FMUBlock, Loop, SimulationError


def _agv_loop(fmus, kind: str) -> Loop:
    """PD + PWM on the AGV, a filtered step reference (a continuous block with states)."""
    loop = Loop(step=1e-3)
    loop.add("plant", FMUBlock(fmus["AGV"], kind))
    loop.add("step", Constant(1.0, ["r"]))
    loop.add("filter", ReferenceFilter(bessel_filter_coefficients(5.0), 1))
    loop.add("pd", PDLaw(a=5.0, G=3.0))
    loop.add("pwm", PWM(period=1e-2, u_max=200.0))
    loop.connect("step.r", "filter.r_tilde")
    loop.connect(["filter.r", "filter.dr", "plant.y", "plant.dy"],
                 ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "pwm.u")
    loop.connect("pwm.y", "plant.u")
    return loop


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_a_batch_equals_its_points_run_alone(fmus, fmi_version, kind):
    """Every signal of every point of a batch equals the single run at that point, to the
    last bit (each point is computed from its own values, whatever the batch)."""
    masses = [0.5, 0.8, 1.1, 1.5]
    loop = _agv_loop(fmus, kind)
    batch = loop.run_batch(1.0, len(masses), {"plant": [{"M": m} for m in masses]})
    assert not batch.stops and len(batch.results) == len(masses)
    for m, result in zip(masses, batch.results):
        alone = _agv_loop(fmus, kind)
        alone.blocks["plant"].start_values["M"] = m
        single = alone.run(1.0)
        assert result.dtype.names == single.dtype.names
        for name in single.dtype.names:
            np.testing.assert_array_equal(result[name], single[name], err_msg=name)
    # the points differ (the check would be empty otherwise)
    assert np.abs(batch.results[0]["plant.y"] - batch.results[-1]["plant.y"]).max() > 1e-3


def test_a_failing_instance_stops_only_its_point(fmus):
    """Eq. 77 from y = -100 escapes in finite time: that point stops (the FMU reports the
    NaN), the other points run to the end with the results they have alone."""
    def loop() -> Loop:
        one = Loop(step=0.01)
        one.add("plant", FMUBlock(fmus["ScalarTV"], "CS"))
        return one

    starts = [{"y": 0.5, "dy": 0.0}, {"y": -100.0, "dy": 1.0}, {"y": -0.5, "dy": 0.1}]
    batch = loop().run_batch(3.0, 3, {"plant": starts})
    assert list(batch.stops) == [1]
    stop = batch.stops[1]
    assert stop.block == "plant" and not stop.ended
    assert "NaN" in stop.message or "infinite" in stop.message
    assert 0.0 < stop.time < 3.0 and len(batch.results[1]) == stop.rows
    alone = loop()
    alone.blocks["plant"].start_values.update(starts[1])
    with pytest.raises(SimulationError) as failed:
        alone.run(3.0)
    assert failed.value.time == stop.time and len(failed.value.result) == stop.rows
    for i in (0, 2):
        assert len(batch.results[i]) == 301
        single = loop()
        single.blocks["plant"].start_values.update(starts[i])
        np.testing.assert_array_equal(batch.results[i]["plant.y"], single.run(3.0)["plant.y"])
