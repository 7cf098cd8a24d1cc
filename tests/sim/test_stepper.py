"""The fixed-step master: against independent solutions, its grid, ordering and timing."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmi_pd.blocks import PWM, Constant, DCMotor, Expression, PDLaw
from fmi_pd.sim import AlgebraicLoopError, Block, FMUBlock, FunctionBlock, Loop, SimulationError
from fmi_pd.errors import InputError
from fmi_pd.build import build_fmu, builtin_fmu

# The AGV of eq. A6 with its FMU's start values: M y'' + K y' + M g0 sin(y) = u + d.
M, K, G0 = 1.0, 1.0, 5.0
A, G = 5.0, 3.0  # the PD law of eq. 18, u = G (2 a^2 e + 2 a de)


def agv_rhs(t, x, u):
    y, dy = x
    return [dy, (u - K * dy - M * G0 * math.sin(y)) / M]


def pd(t, x):
    e, de = math.sin(t) - x[0], math.cos(t) - x[1]
    return G * (2 * A * A * e + 2 * A * de)


def agv_pd_loop(kind: str, h: float, integrator: str = "rk4", start=None) -> Loop:
    loop = Loop(step=h, integrator=integrator)
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), kind, start=start))
    loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
    loop.add("pd", PDLaw(a=A, G=G))
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "plant.u")
    return loop


def test_me_rk4_closed_loop_matches_solve_ivp():
    """ME + RK4 evaluates the PD law at every stage: the continuous closed loop."""
    result = agv_pd_loop("ME", 1e-3).run(5.0)
    exact = solve_ivp(lambda t, x: agv_rhs(t, x, pd(t, x)), (0, 5), [0.0, 0.0],
                      t_eval=result["time"], rtol=1e-12, atol=1e-12, method="DOP853")
    error = max(np.abs(result["plant.y"] - exact.y[0]).max(),
                np.abs(result["plant.dy"] - exact.y[1]).max())
    assert error < 1e-8, error
    # the recorded control is the law applied to the recorded signals
    u = [pd(t, (y, dy)) for t, y, dy in zip(result["time"], result["plant.y"], result["plant.dy"])]
    np.testing.assert_allclose(result["pd.u"], u, rtol=0, atol=1e-9)


def test_cs_closed_loop_matches_sampled_data_solve_ivp():
    """CS holds the control computed at t_n over [t_n, t_n + h] (a zero-order hold)."""
    h, stop = 0.01, 3.0
    result = agv_pd_loop("CS", h, start={"solver_step": 1e-3}).run(stop)
    x, ys = np.zeros(2), [np.zeros(2)]
    for n in range(round(stop / h)):
        u = pd(n * h, x)
        x = solve_ivp(lambda t, z: agv_rhs(t, z, u), (n * h, (n + 1) * h), x, rtol=1e-12,
                      atol=1e-12, method="DOP853").y[:, -1]
        ys.append(x)
    ys = np.array(ys)
    error = np.abs(np.column_stack([result["plant.y"], result["plant.dy"]]) - ys).max()
    assert error < 1e-9, error  # the FMU's RK4 at 1e-3 against a tight solve_ivp
    # and it is a different loop from the continuous one (the hold delays the control)
    continuous = agv_pd_loop("ME", h).run(stop)
    assert np.abs(continuous["plant.y"] - result["plant.y"]).max() > 100 * error


def test_me_euler_is_the_euler_recurrence():
    h = 1e-2
    result = agv_pd_loop("ME", h, integrator="euler").run(1.0)
    x = np.zeros(2)
    for n in range(100):
        x = x + h * np.array(agv_rhs(n * h, x, pd(n * h, x)))
    assert abs(result["plant.y"][-1] - x[0]) < 1e-13 and abs(result["plant.dy"][-1] - x[1]) < 1e-13


def test_grid_is_t0_plus_n_h_exactly():
    loop = Loop(step=0.1, start_time=0.3)
    loop.add("c", Constant(1.0))
    time = loop.run(100.3)["time"]
    assert len(time) == 1001
    assert np.array_equal(time, 0.3 + np.arange(1001) * 0.1)  # bit for bit: no running sum
    running = np.cumsum(np.r_[0.3, np.full(1000, 0.1)])
    assert not np.array_equal(time, running)


def test_stop_time_must_be_on_the_grid():
    loop = Loop(step=0.1)
    loop.add("c", Constant(1.0))
    with pytest.raises(InputError, match="multiple of the step"):
        loop.run(1.05)


def test_new_input_reaches_the_plant_over_the_next_step():
    """A control computed at t_n acts over [t_n, t_{n+1}]: it moves y(t_{n+1}), not y(t_n)."""
    h = 0.01
    loop = Loop(step=h)
    loop.add("u", Expression(lambda t: 1.0 if t >= 0.5 - 1e-12 else 0.0, ["u"]))
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS", start={"g0": 0.0}))
    loop.connect("u.u", "plant.u")
    result = loop.run(1.0)
    k = 50
    assert result["u.u"][k] == 1.0 and result["u.u"][k - 1] == 0.0
    assert np.all(result["plant.y"][: k + 1] == 0.0) and result["plant.dy"][k + 1] > 0.0
    # exactly the response to a unit step held from t_k on
    expected = solve_ivp(lambda t, z: [z[1], 1.0 - z[1]], (0.5, 0.51), [0, 0], rtol=1e-12,
                         atol=1e-14).y[:, -1]
    assert abs(result["plant.dy"][k + 1] - expected[1]) < 1e-9


# ------------------------------------------------------------------------ ordering --

def _passthrough(name: str) -> FunctionBlock:
    return FunctionBlock(lambda t, u: (u[0] + 1.0,), ["u"], ["y"])


def test_order_follows_direct_feedthrough_not_declaration():
    loop = Loop(step=0.1)
    for name in ("c", "b", "a"):
        loop.add(name, _passthrough(name))
    loop.add("src", Constant(0.0))
    loop.connect("src.y", "a.u")
    loop.connect("a.y", "b.u")
    loop.connect("b.y", "c.u")
    assert loop.order() == ["src", "a", "b", "c"]
    result = loop.run(0.2)
    assert np.all(result["c.y"] == 3.0)  # every block sees its input at the same t_n


def test_algebraic_loop_is_an_error_naming_the_blocks():
    loop = Loop(step=0.1)
    loop.add("x", Constant(0.0))
    for name in ("p", "q", "s"):
        loop.add(name, FunctionBlock(lambda t, u: (u[0] + u[1],), ["u", "v"], ["y"]))
    loop.connect(["x.y", "x.y", "x.y"], ["p.v", "q.v", "s.v"])
    loop.connect(["p.y", "q.y", "s.y"], ["q.u", "s.u", "p.u"])
    with pytest.raises(AlgebraicLoopError) as info:
        loop.run(0.1)
    assert sorted(info.value.blocks) == ["p", "q", "s"]
    assert "p -> q -> s -> p" in str(info.value)


def test_algebraic_loop_through_an_fmu_with_direct_feedthrough():
    """BJTBias's outputs depend on its inputs (model structure): a loop through it is one."""
    loop = Loop(step=0.1)
    loop.add("bjt", FMUBlock(builtin_fmu("BJTBias"), "CS"))
    loop.add("law", FunctionBlock(lambda t, u: (0.0, 0.0), ["c1", "c2"], ["v1", "v2"]))
    loop.connect(["bjt.c1", "bjt.c2"], ["law.c1", "law.c2"])
    loop.connect(["law.v1", "law.v2"], ["bjt.v1", "bjt.v2"])
    with pytest.raises(AlgebraicLoopError, match="bjt -> law -> bjt|law -> bjt -> law"):
        loop.order()


def test_a_state_breaks_the_loop():
    """The PD law feeds through; the plant (outputs = states) does not: no algebraic loop."""
    assert agv_pd_loop("CS", 0.01).order() == ["plant", "ref", "pd"]


def test_connection_errors_name_the_port():
    loop = Loop(step=0.1)
    loop.add("pd", PDLaw(a=1.0))
    loop.add("plant", FMUBlock(builtin_fmu("AGV")))
    with pytest.raises(InputError, match="block 'plant' has no output 'q'"):
        loop.connect("plant.q", "pd.y")
    with pytest.raises(InputError, match="no block named 'nope'"):
        loop.connect("nope.y", "pd.y")
    loop.connect("plant.y", "pd.y")
    with pytest.raises(InputError, match="already connected"):
        loop.connect("plant.dy", "pd.y")
    with pytest.raises(InputError, match="unconnected inputs: pd.r, pd.dr, pd.dy"):
        loop.run(0.1)


# -------------------------------------------------------------------- sample times --

class Counter(Block):
    """A sampled block with a discrete state: outputs how many samples it has seen."""

    def __init__(self, T):
        super().__init__(["u"], ["count", "held"], sample_time=T, feedthrough=True)

    def initial_state(self):
        return (0.0,)

    def outputs(self, t, x, u):
        return (x[0], u[0])

    def update(self, t, x, u):
        return (x[0] + 1.0,)


def test_sampled_blocks_run_at_their_hits_and_hold():
    loop = Loop(step=0.01)
    loop.add("clock", Expression(lambda t: t, ["t"]))
    loop.add("slow", Counter(0.05))
    loop.connect("clock.t", "slow.u")
    result = loop.run(0.3)
    n = np.arange(31)
    np.testing.assert_array_equal(result["slow.count"], n // 5)
    np.testing.assert_allclose(result["slow.held"], (n // 5) * 0.05, atol=1e-15)
    assert np.array_equal(loop.run(0.3), result)  # runs are repeatable


def test_sample_time_must_be_a_multiple_of_the_step():
    loop = Loop(step=0.01)
    loop.add("clock", Expression(lambda t: t, ["t"]))
    loop.add("slow", Counter(0.015))
    loop.connect("clock.t", "slow.u")
    with pytest.raises(InputError, match="block 'slow': sample_time"):
        loop.run(0.1)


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


# ----------------------------------------------------------- several FMUs, failure --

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


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_plant_failure_keeps_the_rows_computed_so_far(kind):
    """A huge gain makes the AGV blow up; the FMU's NaN/Inf error names the variable."""
    loop = Loop(step=0.01)
    start = {"solver_step": 0.01} if kind == "CS" else None
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), kind, start=start))
    loop.add("ref", Constant([1.0, 0.0], ["r", "dr"]))
    loop.add("pd", PDLaw(a=1e3, G=1e3))
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "plant.u")
    with pytest.raises(SimulationError) as info:
        loop.run(10.0)
    error = info.value
    assert "'plant'" in str(error) and "fmi2" in str(error)
    assert any(f"'{v}' is" in str(error) for v in ("y", "dy", "der(y)", "der(dy)", "u")), error
    assert ("NaN" in str(error)) or ("infinite" in str(error))
    partial = error.result
    assert 1 <= len(partial) < 1001 and partial.dtype.names[0] == "time"
    assert np.all(np.isfinite(partial["time"]))
    np.testing.assert_array_equal(partial["time"], np.arange(len(partial)) * 0.01)
    assert error.block == "plant" and error.time >= partial["time"][-1]


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_plant_blowing_up_inside_the_fmu(kind):
    """Eq. 77 from y = -100 escapes in finite time; the FMU reports the NaN, naming it."""
    loop = Loop(step=0.01)
    loop.add("plant", FMUBlock(builtin_fmu("ScalarTV"), kind, start={"y": -100.0, "dy": 1.0}))
    with pytest.raises(SimulationError, match=r"derivative 'der\(dy\)' is (NaN|infinite)") as info:
        loop.run(10.0)
    partial = info.value.result
    assert 100 < len(partial) < 1000 and np.all(np.isfinite(partial["plant.y"]))
    assert info.value.time == pytest.approx(partial["time"][-1])


def test_python_block_failure_names_the_block():
    loop = Loop(step=0.1)
    loop.add("c", Constant(1.0))
    loop.add("bad", FunctionBlock(lambda t, u: (1.0 / (u[0] - 1.0),), ["u"], ["y"]))
    loop.connect("c.y", "bad.u")
    with pytest.raises(SimulationError, match="in block 'bad'") as info:
        loop.run(1.0)
    assert len(info.value.result) == 0 and isinstance(info.value.__cause__, ZeroDivisionError)


# ------------------------------------------------------------ built from data, pickled --

def test_loop_from_a_dict_pickles_for_worker_processes():
    """What a scenario loader does: blocks and connections as data; runs in another process."""
    import pickle

    spec = {
        "step": 1e-3,
        "blocks": {
            "plant": FMUBlock(builtin_fmu("AGV"), "CS", start={"M": 1.2}),
            "ref": Constant([0.5, 0.0], ["r", "dr"]),
            "pd": PDLaw(a=5.0, G=3.0),
        },
        "connections": [(["ref.r", "ref.dr", "plant.y", "plant.dy"],
                         ["pd.r", "pd.dr", "pd.y", "pd.dy"]),
                        ("pd.u", "plant.u")],
    }
    loop = Loop(spec["step"], blocks=spec["blocks"], connections=spec["connections"])
    first = loop.run(1.0)
    copy = pickle.loads(pickle.dumps(loop))
    assert np.array_equal(copy.run(1.0), first)
    assert abs(first["pd.e"][-1]) < 0.02
