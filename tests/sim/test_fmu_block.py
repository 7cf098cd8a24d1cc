"""An FMU as a block (``fmi_pd.sim.fmu_block``): its own step in Co-Simulation, several FMUs in
one loop, and the FMI 3.0 build of a plant in a loop against the FMI 2.0 build."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from fmi_pd.blocks import PWM, Constant, DCMotor, Expression, PDLaw
from fmi_pd.build import build_fmu, builtin_fmu
from fmi_pd.fmi.fmi3 import FMU3Binary
from fmi_pd.sim import FMUBlock, Loop
from helpers.versions import FMI3_MODELS


def test_cs_fmu_with_its_own_step():
    """A CS FMU with sample_time 5 h steps by 5 h and holds its outputs in between."""
    loop = Loop(step=0.01)
    loop.add("u", Constant(1.0, ["u"]))
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS", start={"g0": 0.0}, sample_time=0.05))
    loop.connect("u.u", "plant.u")
    y = loop.run(0.5)["plant.y"]
    assert np.all(y[1:5] == y[0]) and y[5] > y[4] and np.all(y[6:10] == y[5])
    exact = 0.5 - 1 + math.exp(-0.5)  # y'' + y' = 1 from rest
    assert abs(y[-1] - exact) < 1e-9


# ---------------------------------------------------- an actuator FMU and a plant FMU --

MOTOR_TOML = '''
# test only: the DC motor of eq. A10 as an FMU of its own (an actuator FMU).
[model]
name = "DCMotorA10"
description = "u' = -(R/L) u - (H^2/L) dy + (H g/L) v"
solver_step = 1e-4

[[parameter]]
name = "R"
start = 20.0

[[parameter]]
name = "L"
start = 0.1

[[parameter]]
name = "H"
start = 1.0

[[parameter]]
name = "g"
start = 20.0

[[input]]
name = "v"
start = 0.0

[[input]]
name = "dy"
start = 0.0

[[state]]
name = "u"
start = 0.0
derivative_depends = ["u", "v", "dy"]
'''

MOTOR_C = '''
#include "fmi_pd_model.h"
void model_equations(double time, Variables *v)
{
    (void)time;
    v->der_u = -v->R / v->L * v->u - v->H * v->H / v->L * v->dy + v->H * v->g / v->L * v->v;
}
'''


@pytest.fixture(scope="module")
def motor_fmu(tmp_path_factory) -> Path:
    source = tmp_path_factory.mktemp("motor") / "DCMotorA10"
    source.mkdir()
    (source / "model.toml").write_text(textwrap.dedent(MOTOR_TOML))
    (source / "model.c").write_text(textwrap.dedent(MOTOR_C))
    return build_fmu(source, tmp_path_factory.mktemp("fmus"))


def _a6_loop(kind: str, motor: str, motor_fmu: Path | None = None) -> Loop:
    """Example A6 with a DC motor: reference, PD, PWM, motor, AGV (K = 1, g0 = 0: eq. A9)."""
    loop = Loop(step=1e-3)
    loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
    loop.add("pd", PDLaw(a=5.0, G=3.0))
    loop.add("pwm", PWM(period=0.01, u_max=200.0))
    if motor == "inside":
        loop.add("plant", FMUBlock(builtin_fmu("AGVDCMotor"), kind))
        loop.connect("pwm.y", "plant.v")
    else:
        motor_block = FMUBlock(motor_fmu, kind) if motor == "fmu" else DCMotor(R=20.0)
        loop.add("motor", motor_block)
        loop.add("plant", FMUBlock(builtin_fmu("AGV"), kind, start={"g0": 0.0}))
        loop.connect(["pwm.y", "plant.dy"], ["motor.v", "motor.dy"])
        loop.connect("motor.u", "plant.u")
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "pwm.u")
    return loop


def test_actuator_fmu_driving_plant_fmu_equals_one_fmu(motor_fmu):
    """ME: one RK4 over all states, so motor FMU + AGV FMU == AGVDCMotor == Python motor."""
    one = _a6_loop("ME", "inside").run(2.0)
    two = _a6_loop("ME", "fmu", motor_fmu).run(2.0)
    python = _a6_loop("ME", "python").run(2.0)
    for other in (two, python):
        assert np.abs(other["plant.y"] - one["plant.y"]).max() < 1e-12
        assert np.abs(other["pd.u"] - one["pd.u"]).max() < 1e-9
    assert np.abs(one["plant.y"] - np.sin(one["time"])).max() < 0.05  # it tracks
    # CS with one FMU: the FMU's RK4 (substeps 1e-4) against the master's (1e-3)
    assert np.abs(_a6_loop("CS", "inside").run(2.0)["plant.y"] - one["plant.y"]).max() < 1e-5
    # CS with two FMUs: each steps on its own with the other's output held over the step
    # (a one-step coupling delay of the motor force: a different, still tracking, loop)
    split = _a6_loop("CS", "fmu", motor_fmu).run(2.0)
    python_motor = _a6_loop("CS", "python").run(2.0)
    assert np.abs(split["plant.y"] - python_motor["plant.y"]).max() < 1e-6
    assert 1e-4 < np.abs(split["plant.y"] - one["plant.y"]).max() < 0.02


# ------------------------------------- the FMI 3.0 build in a loop, against the FMI 2.0 build --

def _pd_loop(fmu: Path, kind: str) -> np.ndarray:
    """The Loop docstring example: eq. 18 with a = 5, G = 3 around the plant, r = sin t."""
    loop = Loop(step=1e-3)
    loop.add("plant", FMUBlock(fmu, kind, start={"y": 0.3}))
    loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
    loop.add("pd", PDLaw(a=5.0, G=3.0))
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "plant.u")
    with loop:
        return loop.run(5.0)


@pytest.mark.parametrize("kind", ["CS", "ME"])
@pytest.mark.parametrize("model", FMI3_MODELS)
def test_closed_loop_matches_the_fmi2_build(plant_fmus_by_version, model, kind):
    r2 = _pd_loop(plant_fmus_by_version["2.0"][model], kind)
    r3 = _pd_loop(plant_fmus_by_version["3.0"][model], kind)
    assert r3.dtype.names == r2.dtype.names and len(r3) == len(r2) == 5001
    assert abs(r3["pd.e"][0]) > 0.2 and abs(r3["pd.e"][-1]) < 0.05  # the loop tracks
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name], r2[name], rtol=0, atol=1e-10, err_msg=name)


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_jacobian_outputs_match_the_fmi2_build(plant_fmus_by_version, kind):
    """FMUBlock's Jacobian outputs come from fmi3GetDirectionalDerivative."""
    results = []
    for version in ("2.0", "3.0"):
        loop = Loop(step=1e-2)
        loop.add("plant", FMUBlock(plant_fmus_by_version[version]["AGV"], kind,
                                   start={"M": 2.0, "K": 3.0},
                                   jacobian=(["der(dy)"], ["u", "dy"])))
        loop.add("u", Expression(lambda t: math.sin(t), ["u"]))
        loop.connect("u.u", "plant.u")
        with loop:
            results.append(loop.run(2.0))
    r2, r3 = results
    np.testing.assert_allclose(r3["plant.J11"], 0.5, rtol=1e-9)  # d der(dy) / d u = 1 / M
    np.testing.assert_allclose(r3["plant.J12"], -1.5, rtol=1e-9)  # d der(dy) / d dy = -K / M
    assert np.ptp(r3["plant.dy"]) > 0.1
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name], r2[name], rtol=0, atol=1e-10, err_msg=name)


def test_fmu_block_reads_fmi3_ports(plant_fmus_by_version):
    block = FMUBlock(plant_fmus_by_version["3.0"]["AGV"], "ME")
    assert block.fmi_version == "3.0"
    assert block.input_names == ("u", "d") and block.output_names == ("y", "dy")
    assert block.state_names == ("y", "dy") and block.feedthrough_inputs() == frozenset()
    assert isinstance(block.binary, FMU3Binary)
    block.close()


# ------------------------- the Cart test plant: arrays, types, discrete inputs, its end --

def _cart(t, gear_time, m=2.0, c=0.5, u=1.0):
    """The cart from rest under force u, gear 1 then 2 from gear_time: m v' = gear u - c v."""
    a = c / m
    def free(t, v0, gear):  # x(t) - x(0), v(t) from v0
        w = gear * u / c
        return w * t + (v0 - w) * (1 - np.exp(-a * t)) / a, w + (v0 - w) * np.exp(-a * t)
    x1, v1 = free(np.minimum(t, gear_time), 0.0, 1.0)
    x2, v2 = free(np.maximum(t - gear_time, 0.0), v1, 2.0)
    return np.where(t <= gear_time, x1, x1 + x2), np.where(t <= gear_time, v1, v2)


def _cart_loop(fmu, kind, **start):
    loop = Loop(step=0.01)
    loop.add("cart", FMUBlock(fmu, kind, start=start,
                              outputs=["x[1]", "x[2]", "gear_number", "reversing", "beyond"]))
    loop.add("u", Constant(1.0, ["u"]))
    loop.add("gear", Expression(lambda t: 2.0 if t >= 0.5 - 1e-9 else 1.0, ["g"]))
    loop.connect(["u.u", "gear.g"], ["cart.u", "cart.gear"])
    return loop


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_an_array_state_and_a_discrete_input_against_the_exact_solution(cart, kind):
    """The elements x[1], x[2] are ports and columns; the discrete input gear changes at
    t = 0.5 (ME: in event mode, which the FMU requires); Integer and Boolean outputs are
    recorded as numbers."""
    loop = _cart_loop(cart, kind)
    assert loop.blocks["cart"].state_names == ("x[1]", "x[2]")
    assert loop.blocks["cart"].discrete_inputs == {"gear"}
    result = loop.run(2.0)
    x, v = _cart(result["time"], 0.5)
    assert np.abs(result["cart.x[1]"] - x).max() < 1e-9
    assert np.abs(result["cart.x[2]"] - v).max() < 1e-9
    gear = result["cart.gear_number"]
    assert set(gear[result["time"] < 0.5]) == {1.0} and set(gear[result["time"] > 0.5]) == {2.0}
    assert set(result["cart.reversing"]) == {0.0} and loop.ended is None


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_an_fmu_that_ends_the_simulation_ends_the_run_with_its_last_row(cart, kind):
    """stop_position = 0.2: the FMU asks to end when x[1] passes it (CS: at the end of that
    step; ME: at completedIntegratorStep); the run's rows are those of a full run up to that
    grid point, the first at which x[1] > 0.2."""
    full = _cart_loop(cart, kind).run(2.0)
    loop = _cart_loop(cart, kind, stop_position=0.2)
    ended = loop.run(2.0)
    first = int(np.argmax(full["cart.x[1]"] > 0.2))
    assert 0 < first < len(full) - 1 and len(ended) == first + 1
    for column in ("time", "cart.x[1]", "cart.x[2]", "cart.gear_number"):
        assert ended[column].tobytes() == full[column][: first + 1].tobytes()
    assert ended["cart.beyond"][-1] > 0 > ended["cart.beyond"][-2]
    assert loop.ended.block == "cart" and loop.ended.time == pytest.approx(full["time"][first])
    assert str(loop.ended).startswith(f"the FMU ended the simulation at t = "
                                      f"{full['time'][first]:.6g}")


def test_an_fmu_that_ends_before_its_step_is_done_keeps_the_rows_before(tmp_path):
    """pythonfmu: do_step returns False for the step passing stop_at = 0.25 (fmi2Discard,
    fmi2Terminated, last successful time 0.24): the run ends at t = 0.24, the row of
    t = 0.24 is its last."""
    from helpers.feature_fmus import build_pythonfmu

    fmu = build_pythonfmu("mixed_types.py", tmp_path)
    loop = Loop(step=0.01)
    loop.add("plant", FMUBlock(fmu, "CS", start={"stop_at": 0.25}))
    result = loop.run(1.0)
    assert result["time"][-1] == pytest.approx(0.24) and len(result) == 25
    assert loop.ended.time == pytest.approx(0.24)


def test_outputs_of_any_type_string_skipped_with_a_note(tmp_path):
    """An Integer and a Boolean output are recorded as numbers, a String one is noted and
    skipped; the Integer input is no port (the master sets Reals only)."""
    from helpers.feature_fmus import build_pythonfmu

    fmu = build_pythonfmu("mixed_types.py", tmp_path)
    block = FMUBlock(fmu, "CS", outputs=["x", "steps", "right", "direction"])
    assert block.input_names == ("F",) and block.output_names == ("x", "steps", "right")
    assert block.notes == (f"{fmu.name}: 'direction' is a String variable: not recorded "
                           f"(a result holds numbers)",)
    assert FMUBlock(fmu, "CS").output_names == ("x", "v")  # by default: the Real outputs
    loop = Loop(step=0.01)
    loop.add("plant", block)
    loop.add("F", Constant(1.0, ["F"]))
    loop.connect("F.F", "plant.F")
    result = loop.run(0.5)
    assert result["plant.steps"].tolist() == list(range(51))  # one per step, 0 at t = 0
    assert set(result["plant.right"][1:]) == {1.0} and result["plant.right"][0] == 0.0


@pytest.mark.parametrize("version", ["2.0", "3.0"])
def test_finite_difference_jacobian_is_eq56_and_restores_the_inputs(plant_fmus_by_version, version):
    """jacobian_method "finite-difference": central differences in the inputs with the stated
    increments (eq. 56), from the FMU's own outputs at w +- h; the inputs, and so the block's
    other outputs, are those of the loop again afterwards."""
    fmu = plant_fmus_by_version[version]["AGV"]
    steps = (0.3, 0.05)
    loop = Loop(step=1e-2)
    loop.add("plant", FMUBlock(fmu, "ME", start={"M": 2.0, "K": 3.0}, outputs=["y", "dy", "der(dy)"],
                               jacobian=(["der(dy)"], ["u", "d"]),
                               jacobian_method="finite-difference", jacobian_increment=steps))
    loop.add("u", Expression(lambda t: [math.sin(3 * t), 0.5 * math.cos(t)], ["u", "d"]))
    loop.connect(["u.u", "u.d"], ["plant.u", "plant.d"])
    with loop:
        result = loop.run(1.0)
    # der(dy) = (u + d - K dy - M g0 sin y) / M is affine in u and d: the differences are exact
    np.testing.assert_allclose(result["plant.J11"], 0.5, rtol=1e-9)
    np.testing.assert_allclose(result["plant.J12"], 0.5, rtol=1e-9)
    u, d = np.sin(3 * result["time"]), 0.5 * np.cos(result["time"])
    y, dy = result["plant.y"], result["plant.dy"]
    expected = (u + d - 3.0 * dy - 2.0 * 5.0 * np.sin(y)) / 2.0
    np.testing.assert_allclose(result["plant.der(dy)"], expected, rtol=1e-9, atol=1e-12)


def test_finite_difference_jacobian_of_a_nonlinear_output_uses_the_increments(plant_fmus):
    """A curved output (c1 of BJTBias, exp(v1 / vT)): the block's J11 is the central
    difference with its increment, not the derivative."""
    fmu = plant_fmus["BJTBias"]
    values = {}
    for method, increment in (("finite-difference", 0.01), ("directional", None)):
        loop = Loop(step=1e-2)
        loop.add("bjt", FMUBlock(fmu, "ME", outputs=["c1"], jacobian=(["c1"], ["v1"]),
                                 jacobian_method=method, jacobian_increment=increment))
        loop.add("v", Expression(lambda t: 0.6 + 0.0 * t, ["v"]))
        loop.connect("v.v", "bjt.v1")
        with loop:
            values[method] = loop.run(0.02)["bjt.J11"][-1]
    vT = 300.0 / 11600.0
    assert values["finite-difference"] / values["directional"] == pytest.approx(
        math.sinh(0.01 / vT) / (0.01 / vT), rel=1e-6)  # the exp part dominates at v1 = 0.6
