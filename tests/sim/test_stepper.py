"""The stepper (``fmi_pd.sim.stepper``): runs against independent solutions, the integrators,
the grid, when an input reaches a block, sample times, the Jacobi master."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from fmi_pd.blocks import Constant, DCMotor, Expression, PDLaw
from fmi_pd.build import builtin_fmu
from fmi_pd.errors import InputError
from fmi_pd.sim import Block, FMUBlock, Loop

# The AGV of eq. A6 with its FMU's start values: M y'' + K y' + M g0 sin(y) = u + d.
M, K, G0 = 1.0, 1.0, 5.0
A, G = 5.0, 3.0  # the PD law of eq. 18, u = G (2 a^2 e + 2 a de)


def agv_rhs(t, x, u):
    y, dy = x
    return [dy, (u - K * dy - M * G0 * math.sin(y)) / M]


def pd(t, x):
    e, de = math.sin(t) - x[0], math.cos(t) - x[1]
    return G * (2 * A * A * e + 2 * A * de)


def agv_pd_loop(kind: str, h: float, integrator: str = "rk4", start=None,
                master: str = "gauss-seidel") -> Loop:
    loop = Loop(step=h, integrator=integrator, master=master)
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


# ------------------------------------------------------------- the Jacobi master --

def test_jacobi_cs_closed_loop_is_the_sampled_data_loop_one_step_late():
    """Under the Jacobi master the law at t_n sees the plant at t_{n-1} (at t_0: at t_0):
    u_n = C(t_n, x_{n-1}), held over [t_n, t_n + h]; the law's recorded outputs are those."""
    h, stop = 0.01, 3.0
    result = agv_pd_loop("CS", h, start={"solver_step": 1e-3}, master="jacobi").run(stop)
    x, ys, us = np.zeros(2), [np.zeros(2)], []
    previous = x
    for n in range(round(stop / h)):
        u = pd(n * h, previous)
        us.append(u)
        previous = x
        x = solve_ivp(lambda t, z: agv_rhs(t, z, u), (n * h, (n + 1) * h), x, rtol=1e-12,
                      atol=1e-12, method="DOP853").y[:, -1]
        ys.append(x)
    ys = np.array(ys)
    error = np.abs(np.column_stack([result["plant.y"], result["plant.dy"]]) - ys).max()
    assert error < 1e-9, error
    np.testing.assert_allclose(result["pd.u"][:-1], us, rtol=0, atol=1e-8)
    default = agv_pd_loop("CS", h, start={"solver_step": 1e-3}).run(stop)
    assert np.abs(default["plant.y"] - result["plant.y"]).max() > 100 * error


def test_the_default_master_is_gauss_seidel():
    default = agv_pd_loop("CS", 1e-2).run(1.0)
    named = agv_pd_loop("CS", 1e-2, master="gauss-seidel").run(1.0)
    assert default.tobytes() == named.tobytes()


def test_jacobi_integrates_python_states_with_the_plant_outputs_at_the_step_start():
    """A DC motor (eq. A10) between law and plant: its force is a state, so nothing feeds
    through from y to u and the plant runs the same under both masters (bit for bit: the
    motor's stages see the FMU outputs of t_n in both); only the law's recorded outputs
    are a step late under Jacobi, C(t_n, y_{n-1})."""
    def loop(master: str) -> Loop:
        loop = Loop(step=1e-3, master=master)
        loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS"))
        loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
        loop.add("pd", PDLaw(a=A, G=G))
        loop.add("motor", DCMotor(R=20.0))
        loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"],
                     ["pd.r", "pd.dr", "pd.y", "pd.dy"])
        loop.connect(["pd.u", "plant.dy"], ["motor.v", "motor.dy"])
        loop.connect("motor.u", "plant.u")
        return loop

    jacobi, default = loop("jacobi").run(2.0), loop("gauss-seidel").run(2.0)
    for column in ("plant.y", "plant.dy", "motor.u"):
        assert jacobi[column].tobytes() == default[column].tobytes(), column
    late = [pd(t, (y, dy)) for t, y, dy in zip(default["time"][1:], default["plant.y"][:-1],
                                               default["plant.dy"][:-1])]
    np.testing.assert_allclose(jacobi["pd.u"][1:], late, rtol=0, atol=1e-9)
    assert np.abs(jacobi["pd.u"] - default["pd.u"]).max() > 1e-3


def test_jacobi_refuses_model_exchange_fmus():
    with pytest.raises(InputError, match="master 'jacobi': block 'plant' is a Model Exchange FMU"):
        agv_pd_loop("ME", 1e-3, master="jacobi").run(0.1)
    with pytest.raises(InputError, match="master: must be one of"):
        Loop(step=1e-3, master="newton")
