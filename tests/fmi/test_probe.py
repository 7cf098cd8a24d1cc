"""``fmi_pd.fmi.PointProbe``: one Model Exchange instance driven through many points by one C
call, against the AGV's equation (``M y'' + K y' + M g0 sin(y) = u + d``, g0 = 5), for both
FMI versions."""

from __future__ import annotations

import time

import numpy as np
import pytest

from fmi_pd.fmi import (PointProbe, derivative_names, initialize, load_binary, open_fmu,
                        probe_supports)
from fmi_pd.fmi.probe import loop_seconds

G0 = 5.0


def _expected(x, u, d, M, K):
    return np.column_stack([x[:, 1], (u + d - K * x[:, 1] - M * G0 * np.sin(x[:, 0])) / M])


@pytest.fixture()
def agv(fmus):
    with load_binary(fmus["AGV"]) as binary:
        instance = open_fmu(binary, "ME", "probe")
        initialize(instance, 0.0, {"M": 1.0, "K": 2.0})
        try:
            yield binary, instance
        finally:
            instance.free()


def _points(n: int = 40):
    rng = np.random.default_rng(2)
    x = rng.uniform(-2, 2, (n, 2))
    M = rng.choice([0.5, 1.0, 1.5], n)  # parameters changing between the points
    K = rng.choice([0.5, 3.5], n)
    u, d = rng.uniform(-1, 1, n), rng.uniform(-1, 1, n)
    return x, np.column_stack([M, K]), np.column_stack([u, d])


def test_derivatives_outputs_and_jacobians_at_every_point(agv):
    binary, instance = agv
    assert probe_supports(binary, ("M", "K", "u", "d", "y", "dy"))
    probe = PointProbe(instance, parameters=("M", "K"), parameter_values=[1.0, 2.0],
                       inputs=("u", "d"))
    x, p, ud = _points()
    out = probe.evaluate(t=np.linspace(0, 1, len(x)), states=x, parameters=p, inputs=ud,
                         derivatives=True, outputs=("y", "dy"),
                         jacobians=[(derivative_names(binary.model_description), ("u",))])
    assert probe.calls == 1 and probe.points == len(x)
    np.testing.assert_allclose(out.derivatives, _expected(x, ud[:, 0], ud[:, 1], p[:, 0], p[:, 1]),
                               rtol=1e-13, atol=1e-13)
    np.testing.assert_array_equal(out.outputs, x)
    # the FMU's directional derivatives are central differences: exact up to rounding
    np.testing.assert_allclose(out.jacobians[0][:, :, 0],
                               np.column_stack([np.zeros(len(x)), 1.0 / p[:, 0]]),
                               rtol=1e-8, atol=1e-12)


def test_a_point_does_not_depend_on_the_points_before_it(agv):
    """Re-initialized when the parameters change: the points in any order give the same bits."""
    _, instance = agv
    probe = PointProbe(instance, parameters=("M", "K"), inputs=("u", "d"))
    x, p, ud = _points()
    first = probe.evaluate(states=x, parameters=p, inputs=ud, derivatives=True).derivatives
    order = np.argsort(p[:, 0] * 10 + p[:, 1], kind="stable")[::-1]
    again = probe.evaluate(states=x[order], parameters=p[order], inputs=ud[order],
                           derivatives=True).derivatives
    assert np.array_equal(first[order], again)


def test_refuses_points_that_are_not_finite(agv):
    _, instance = agv
    probe = PointProbe(instance, parameters=("M",))
    with pytest.raises(ValueError, match="states: not finite"):
        probe.evaluate(states=np.array([[0.0, np.nan]]), derivatives=True)


def test_only_scalar_reals(agv):
    binary, _ = agv
    assert not probe_supports(binary, ("no such variable",))


def test_the_time_in_the_loop_is_counted_and_is_part_of_the_call(agv):
    """`loop_seconds` (the benchmark's FMU share of a design) grows by the C call's time:
    more than nothing, less than the whole evaluate() around it."""
    binary, instance = agv
    probe = PointProbe(instance, parameters=("M", "K"), inputs=("u", "d"))
    x, p, ud = _points()
    before = loop_seconds()
    start = time.perf_counter()
    probe.evaluate(states=np.repeat(x, 200, axis=0), parameters=np.repeat(p, 200, axis=0),
                   inputs=np.repeat(ud, 200, axis=0), derivatives=True)
    wall = time.perf_counter() - start
    assert 0.0 < loop_seconds() - before < wall
