"""Batched probing (``probing="batched"``, the C loop of ``fmi_pd.fmi.PointProbe``) against the
pointwise probing before it, on the plants of shipped scenarios: the joint-space robot of
Application 3 (states are the outputs), the workspace robot (Newton from the pose to the joint
states, gravity compensation) and the scalar plant of Application 4.

Both probe the same FMU through different code paths (one C call for all points; one Python
call per FMI function per point, one instance per parameter vertex, Newton starting where the
previous probe ended), so their agreement is an independent check of the batching.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmi_pd.plant.fmu_plant import fmu_plant
from fmi_pd.scenario.factories import plant_fmu_path
from fmi_pd.scenario.format import load_scenario
from helpers.paths import SCENARIOS

J_NAMES = tuple(f"J{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))


def _plants(name: str, **options):
    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    fmu = plant_fmu_path(scenario)
    compensation = (scenario.plant.gravity if scenario.design.compensation == "gravity"
                    else ())
    return [fmu_plant(fmu, scenario.plant, compensation=compensation, probing=probing,
                      **options) for probing in ("batched", "pointwise")]


def _points(plant, n: int, y_box, dy_box, seed: int = 3):
    """`n` random points ``(t, y, dy, p)``: y, dy uniform in the boxes, p in the plant's box
    (half of them at its vertices, where the design probes)."""
    rng = np.random.default_rng(seed)
    y = rng.uniform(*np.transpose(y_box), (n, len(y_box)))
    dy = rng.uniform(*np.transpose(dy_box), (n, len(dy_box)))
    box = plant.box
    p = rng.uniform(box.lower, box.upper, (n, len(box.lower)))
    vertices = box.vertices()
    p[::2] = vertices[rng.integers(len(vertices), size=len(p[::2]))]
    return rng.uniform(0.0, 3.0, n), y, dy, p


def _assert_same(batched, pointwise, t, y, dy, p, names=(), rtol=1e-12):
    Fb, fb = batched.F_many(t, y, dy, p), batched.f_many(t, y, dy, p=p, d=np.zeros((len(t), 0)))
    Fp, fp = pointwise.F_many(t, y, dy, p), pointwise.f_many(t, y, dy, p=p,
                                                              d=np.zeros((len(t), 0)))
    np.testing.assert_allclose(Fb, Fp, rtol=rtol, atol=rtol * np.abs(Fp).max())
    np.testing.assert_allclose(fb, fp, rtol=rtol, atol=rtol * np.abs(fp).max())
    if names:
        ob, op = batched.outputs_many(t, y, dy, p, names), pointwise.outputs_many(t, y, dy, p,
                                                                                  names)
        np.testing.assert_allclose(ob, op, rtol=rtol, atol=rtol * np.abs(op).max())
    assert batched.probed == pointwise.probed > 0


def test_joint_space_robot_app3_a1():
    """F = M^-1, f = -M^-1 (C dq + g) at the joint states: batched == pointwise."""
    batched, pointwise = _plants("app3_a1")
    try:
        assert batched.probing == "batched" and pointwise.probing == "pointwise"
        box = [(-np.pi, np.pi), (-2.9, -0.26), (-2.9, -0.26)]
        _assert_same(batched, pointwise, *_points(batched, 300, box, [(-1, 1)] * 3), J_NAMES)
    finally:
        batched.close()
        pointwise.close()


def test_workspace_robot_app3_a4_newton():
    """F = J M^-1, f with gravity compensation, at poses (Newton from the pose to the joint
    states), and the Jacobian outputs of the g J^T form: batched == pointwise, over the
    trajectory region of app3_a4.

    Newton stops anywhere within its tolerance (1e-12), and the two start it from different
    states; the FMU's directional derivatives are central differences, whose rounding
    (``eps |x'| / h``, about 1e-9 here) changes with the last bits of the states. So F and f
    agree to about 1e-8, not to the last bit; the outputs (smooth in the states) closer."""
    batched, pointwise = _plants("app3_a4")
    try:
        y_box = [(0.88, 1.16), (0.23, 0.46), (-1.36, -1.0)]
        _assert_same(batched, pointwise, *_points(batched, 200, y_box, [(-1, 1)] * 3), J_NAMES,
                     rtol=1e-7)
    finally:
        batched.close()
        pointwise.close()


def test_workspace_newton_does_not_depend_on_the_order_of_the_points():
    """Each point's states by Newton from the same start: the results at a point are the same
    bits whether it is probed first, last or among other points."""
    batched, _ = _plants("app3_a4")
    again, _ = _plants("app3_a4")
    try:
        y_box = [(0.88, 1.16), (0.23, 0.46), (-1.36, -1.0)]
        t, y, dy, p = _points(batched, 60, y_box, [(-1, 1)] * 3, seed=11)
        F = batched.F_many(t, y, dy, p)
        order = np.random.default_rng(0).permutation(len(t))
        F_shuffled = again.F_many(t[order], y[order], dy[order], p[order])
        assert np.array_equal(F[order], F_shuffled)
        single = np.array([again.F(t[i], y[i], dy[i], p[i]) for i in range(5)])
        assert np.array_equal(single, F[:5])
    finally:
        batched.close()
        again.close()


def test_scalar_plant_app4_a5():
    batched, pointwise = _plants("app4_a5")
    try:
        _assert_same(batched, pointwise, *_points(batched, 300, [(-2, 2)], [(-2, 2)]))
    finally:
        batched.close()
        pointwise.close()


def test_batched_probing_takes_few_calls():
    """All the points of a call in a few C calls (Newton iterations and the final probe), not
    one per point."""
    batched, pointwise = _plants("app3_a4")
    try:
        y_box = [(0.88, 1.16), (0.23, 0.46), (-1.36, -1.0)]
        t, y, dy, p = _points(batched, 500, y_box, [(-1, 1)] * 3)
        batched.F_many(t, y, dy, p)
        probe = batched._batched.probe
        assert probe.points >= 500 and probe.calls <= 20
    finally:
        batched.close()
        pointwise.close()


@pytest.mark.parametrize("name", ["app3_a1", "app3_a4"])
def test_design_numbers_unchanged(name):
    """The positivity design (Lemmas 2-4 over the regions, the refinements) gives the same
    g_min and margins, batched or pointwise (the majorant: see test_probe_cache)."""
    from dataclasses import replace

    from fmi_pd.scenario.design_step import design_scenario

    scenario = load_scenario(SCENARIOS / f"{name}.toml")
    scenario = replace(scenario, design=replace(scenario.design, samples=64))
    new = design_scenario(scenario, majorant=False, cache=False)
    old = design_scenario(scenario, majorant=False, probing="pointwise")
    assert new.g_min == pytest.approx(old.g_min, rel=1e-9)
    assert new.margin == pytest.approx(old.margin, rel=1e-9, abs=1e-9)
    for a, b in zip(new.regions, old.regions, strict=True):
        assert a["g_min"] == pytest.approx(b["g_min"], rel=1e-9)


def test_a_point_asked_twice_in_a_call_is_probed_once():
    """The design's finite differences repeat points (the Jacobian of g J^T depends on y
    alone): each distinct point is probed once, every row gets its values."""
    batched, _ = _plants("app3_a4")
    fresh, _ = _plants("app3_a4")
    try:
        y_box = [(0.88, 1.16), (0.23, 0.46), (-1.36, -1.0)]
        t, y, dy, p = _points(batched, 30, y_box, [(-1, 1)] * 3, seed=5)
        twice = np.concatenate([np.arange(30), np.arange(0, 30, 3)])
        J = batched.outputs_many(t[twice], y[twice], dy[twice], p[twice], J_NAMES)
        assert batched.probed == 30
        assert np.array_equal(J, fresh.outputs_many(t, y, dy, p, J_NAMES)[twice])
    finally:
        batched.close()
        fresh.close()


@pytest.mark.parametrize("n", [5, 63, 64, 65, 300])
def test_each_distinct_point_is_computed_once_and_rows_come_back_in_order(n):
    """`_once_per_point` (a dictionary for a few rows, a sort for many): every row's result is
    its own distinct row's, and no distinct row is computed twice."""
    from fmi_pd.plant.fmu_plant import _once_per_point
    rng = np.random.default_rng(n)
    keys = rng.integers(0, 4, size=(n, 3)).astype(float)
    keys[::7, 0] = -0.0  # -0.0 and 0.0 differ bit for bit: two points
    asked = []

    def compute(rows):
        asked.extend(keys[rows].tolist())
        return keys[rows] * 10.0 + np.signbit(keys[rows])

    got = _once_per_point(keys, compute)
    np.testing.assert_array_equal(got, keys * 10.0 + np.signbit(keys))
    distinct = {row.tobytes() for row in keys}
    assert len(asked) == len(distinct)


def test_the_jacobian_read_along_with_F_is_the_one_probed_on_its_own():
    """The workspace robot's J, read in the probe of F and f at their states (``read_along``,
    at each point's dy and p), against J probed on its own by a second Newton at dy = 0 and
    the centre of the box: the same J(y), to the Newton's tolerance, with one Newton less."""
    plant, _ = _plants("app3_a4")
    alone, _ = _plants("app3_a4")
    try:
        plant.read_along = J_NAMES
        y_box = [(0.88, 1.16), (0.23, 0.46), (-1.36, -1.0)]
        t, y, dy, p = _points(plant, 80, y_box, [(-1, 1)] * 3, seed=5)
        assert plant.outputs_along(y, J_NAMES) is None  # nothing probed yet
        plant.F_many(t, y, dy, p)
        probed = plant.probed
        along = plant.outputs_along(y, J_NAMES)
        assert plant.probed == probed  # no second probe
        n = len(y)
        expected = alone.outputs_many(np.zeros(n), y, np.zeros((n, 3)),
                                      np.tile(alone.box.center, (n, 1)), J_NAMES)
        np.testing.assert_allclose(along, expected, rtol=1e-9, atol=1e-9)
        assert plant.outputs_along(y[::-1].copy(), J_NAMES) is None  # other points
        assert plant.outputs_along(y, J_NAMES[:3]) is None  # other variables
    finally:
        plant.close()
        alone.close()
