"""Each plant FMU against an independent solution of the same equations (scipy solve_ivp).

Co-Simulation is compared at several communication steps with inputs held over each step
(zero-order hold, as doStep sees them); Model Exchange is driven by fmpy's own solver with
inputs interpolated linearly, the same signal the reference integrates.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from fmpy import simulate_fmu
from scipy.integrate import solve_ivp

from helpers.fmi_harness import open_fmu
from helpers.robot_reference import DEFAULT_PARAMS, jacobian, pose, robot_rhs

RTOL, ATOL = 1e-11, 1e-12


def agv_rhs(t, x, inputs, p):
    y, dy = x
    return [dy, (inputs["u"] + inputs["d"] - p["K"] * dy - p["M"] * p["g0"] * math.sin(y)) / p["M"]]


def agv_dc_rhs(t, x, inputs, p):
    y, dy, u = x
    return [dy, u + inputs["d"] - p["K"] * dy,
            -p["R"] / p["L"] * u - p["H"] ** 2 / p["L"] * dy + p["H"] * p["g"] / p["L"] * inputs["v"]]


def scalar_tv_rhs(t, x, inputs, p):
    y, dy = x
    return [dy, -dy ** 3 / 20 + y * (dy - dy ** 3) / 100 + math.sin(y / 2) * dy ** 2 / 5
            + math.atan(t / 5) * math.sin(t / 10) + inputs["u"] / (2 + math.sin(t / 5) ** 2)]


def robot(t, x, inputs, p):
    u = np.array([inputs["u1"], inputs["u2"], inputs["u3"]])
    fe = np.array([inputs["Fe1"], inputs["Fe2"], inputs["Fe3"]])
    return robot_rhs(t, np.asarray(x), u, fe, p)


# plant: (rhs, state names, parameters to set, input signals)
CASES = {
    "AGV": (agv_rhs, ["y", "dy"], {"M": 1.3, "K": 2.0, "g0": 5.0},
            {"u": lambda t: 3 * math.sin(2 * t), "d": lambda t: 0.5}),
    "AGVDCMotor": (agv_dc_rhs, ["y", "dy", "u"], {"K": 1.0, "R": 20.0, "L": 0.1, "H": 1.0, "g": 20.0},
                   {"v": lambda t: math.sin(3 * t), "d": lambda t: -0.2}),
    "ScalarTV": (scalar_tv_rhs, ["y", "dy"], {},
                 {"u": lambda t: 2 * math.cos(t)}),
    "Planar3Robot": (robot, ["beta1", "beta2", "beta3", "dbeta1", "dbeta2", "dbeta3"],
                     {"p1": 0.7, "p2": 0.05},
                     {"u1": lambda t: 8 * math.sin(t), "u2": lambda t: 3.0, "u3": lambda t: -0.5,
                      "Fe1": lambda t: 0.2, "Fe2": lambda t: -0.3, "Fe3": lambda t: 0.05}),
}


def _parameters(o, model, overrides):
    p = {v.name: float(v.start) for v in o.md.modelVariables if v.causality == "parameter"}
    if model == "Planar3Robot":
        p = {**DEFAULT_PARAMS, **{k: v for k, v in p.items() if k in DEFAULT_PARAMS}}
    p.update(overrides)
    return p


@pytest.mark.parametrize("h", [0.0037, 0.02, 0.1])
@pytest.mark.parametrize("model", list(CASES))
def test_co_simulation_matches_solve_ivp(plant_fmus, model, h):
    rhs, states, overrides, signals = CASES[model]
    t_end = min(2.0, 200 * h)  # at most 200 steps: each is a solve_ivp of the reference
    with open_fmu(plant_fmus[model], start=overrides) as o:
        p = _parameters(o, model, overrides)
        x = np.array(o.fmu.getReal([o.vr[s] for s in states]))
        worst = 0.0
        n_steps = int(round(t_end / h))
        for n in range(n_steps):
            t = n * h
            inputs = {name: f(t) for name, f in signals.items()}
            o.fmu.setReal([o.vr[k] for k in inputs], list(inputs.values()))
            o.fmu.doStep(t, h)
            ref = solve_ivp(rhs, (t, t + h), x, args=(inputs, p), method="DOP853",
                            rtol=RTOL, atol=ATOL)
            x = ref.y[:, -1]
            got = np.array(o.fmu.getReal([o.vr[s] for s in states]))
            worst = max(worst, float(np.max(np.abs(got - x))))
    print(f"{model} CS h={h}: worst |x_fmu - x_ref| = {worst:.2e}")
    assert worst < 1e-7


@pytest.mark.parametrize("model", list(CASES))
def test_model_exchange_matches_solve_ivp(plant_fmus, model):
    """fmpy's CVode loop sets table inputs only where it evaluates its root function, so a
    time-varying input reaches the FMU as a solver-dependent staircase that no reference can
    reproduce. The inputs here are steps at t = 0 (their signals' values at t = 0.3), set as
    start values; time itself still varies (eq. 77 of ScalarTV depends on t explicitly)."""
    rhs, states, overrides, signals = CASES[model]
    t_end = 2.0
    inputs = {name: f(0.3) for name, f in signals.items()}
    result = simulate_fmu(str(plant_fmus[model]), fmi_type="ModelExchange", stop_time=t_end,
                          start_values={**overrides, **inputs}, output=states,
                          relative_tolerance=1e-10, output_interval=0.01)
    with open_fmu(plant_fmus[model], start=overrides) as o:
        p = _parameters(o, model, overrides)
        x0 = np.array(o.fmu.getReal([o.vr[s] for s in states]))
    # The DC motor's current (L/R = 5 ms) is stiff: DOP853's values at t_eval missed it by
    # 1.8e-6 under scipy 1.17, where CVode and Radau agree to 1e-9 (Radau takes minutes on the
    # robot, which DOP853 follows)
    method, tolerances = ("Radau", (1e-12, 1e-14)) if model == "AGVDCMotor" else \
        ("DOP853", (RTOL, ATOL))
    ref = solve_ivp(rhs, (0.0, t_end), x0, t_eval=result["time"], args=(inputs, p),
                    method=method, rtol=tolerances[0], atol=tolerances[1])
    got = np.array([result[s] for s in states])
    worst = float(np.max(np.abs(got - ref.y)))
    print(f"{model} ME (fmpy CVode, rtol 1e-10): worst |x_fmu - x_ref| = {worst:.2e}")
    assert worst < 1e-6


# Table 1 of the paper: c(v0) for the three starting points. The third row prints
# [2.425412444463312, 0.572760874825921] without a scale factor; eq. 53 gives exactly those
# 16 digits times 10^7 (exp(1 V / vT) makes the currents kA-sized), so the table's "10^7"
# (like the "10^-8" of its c(v_hat) column) is missing from the print.
TABLE1_C_V0 = {
    (0.0, 0.0): (-12.000000000000000, -2.040000000000000),
    (0.5, 5.0): (-6.902629890911657, -1.517006057883000),
    (1.0, 10.0): (2.425412444463312e7, 0.572760874825921e7),
}


@pytest.mark.parametrize("v0", list(TABLE1_C_V0))
def test_bjt_residuals_reproduce_table_1(plant_fmus, v0):
    with open_fmu(plant_fmus["BJTBias"], start={"v1": v0[0], "v2": v0[1]}) as o:
        c = o.fmu.getReal([o.vr["c1"], o.vr["c2"]])
    assert c == pytest.approx(TABLE1_C_V0[v0], rel=1e-13, abs=1e-13)  # all printed digits


def test_kinematics_outputs_match_pose_and_numeric_jacobian(plant_fmus):
    rng = np.random.default_rng(7)
    names = [f"J{i}{j}" for i in range(1, 4) for j in range(1, 4)]
    with open_fmu(plant_fmus["Planar3Kinematics"]) as o:
        p = {v.name: float(v.start) for v in o.md.modelVariables if v.causality == "parameter"}
        geometry = {"Hb": p["Hb"], "L1": p["L1"], "L2": p["L2"], "L3": p["L3"]}
        for _ in range(5):
            beta = rng.uniform(-math.pi, math.pi, 3)
            o.fmu.setReal([o.vr[f"beta{i}"] for i in (1, 2, 3)], list(beta))
            y = np.array(o.fmu.getReal([o.vr[n] for n in ("y1", "y2", "y3")]))
            J = np.array(o.fmu.getReal([o.vr[n] for n in names])).reshape(3, 3)
            assert y == pytest.approx(pose(beta, geometry), abs=1e-14)
            eps = 1e-6
            numeric = np.column_stack([(pose(beta + eps * e, geometry) - pose(beta - eps * e, geometry))
                                       / (2 * eps) for e in np.eye(3)])
            assert J == pytest.approx(numeric, abs=1e-8)
            assert J == pytest.approx(jacobian(beta, geometry), abs=1e-14)
