"""Applications 1 and 2: the equation-solving and kinematic-inversion schemes of Figures 5 and 8
(eqs. 15-17), run as the shipped scenarios.

Application 1 solves c(v) = 0 (eqs. 52-55) by integrating the scheme, not by a root finder;
Application 2 inverts the robot kinematics of eq. 58 along y(s t) of eq. 57 (s = 0.1), from
the exact beta0 and (Remark 10) from far away with a left-extended reference.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from fmpy import read_model_description

from fmi_pd.build import builtin_fmu
from fmi_pd.scenario.checks import settling_time
from fmi_pd.scenario.factories import make_reference
from fmi_pd.scenario.runs import run_scenario
from fmi_pd.scenario.format import load_scenario
from helpers.paths import SCENARIOS


# The expected value of Application 1 (the "true root" of eq. 54).
ROOT = np.array([0.606871998469, 5.931278656229])
C_TOL = 1e-8  # |c| to be reached


def _columns(result: np.ndarray, base: str, m: int) -> np.ndarray:
    return np.column_stack([np.asarray(result[f"{base}{i}"], dtype=float)
                            for i in range(1, m + 1)])


def _norm(result: np.ndarray, base: str, m: int) -> np.ndarray:
    return np.linalg.norm(_columns(result, base, m), axis=1)


def _first_below(time: np.ndarray, values: np.ndarray, tol: float) -> float | None:
    below = np.nonzero(values < tol)[0]
    return float(time[below[0]]) if len(below) else None


# ------------------------------------------------------------------ Application 1 --

@pytest.mark.parametrize("row", [1, 2, 3])
def test_app1_scheme_finds_the_root_of_table_1(row):
    scenario = load_scenario(SCENARIOS / f"app1_bjt_v0_{row}.toml")
    assert scenario.blocks["scheme"]["type"] == "InversionScheme"
    assert scenario.blocks["scheme"]["a"] == 30.0 and scenario.stop_time == 1.2
    run = run_scenario(scenario)
    assert run.error is None
    assert run.passed, [c.describe() for c in run.checks]
    result = run.result
    v_hat = _columns(result, "scheme.q", 2)[-1]
    # at least 7 significant digits: |v_hat_i - root_i| < 0.5e-7 |root_i|
    rel = np.abs(v_hat - ROOT) / np.abs(ROOT)
    assert np.all(rel < 5e-8), rel
    c = _norm(result, "plant.c", 2)
    time = np.asarray(result["time"])
    paper = math.hypot(scenario.paper_values["final:plant.c1"],
                       scenario.paper_values["final:plant.c2"])
    settle, first, note = settling_time(time, c, C_TOL), _first_below(time, c, C_TOL), ""
    if not math.isfinite(settle):  # not settled within the paper's 1.2 s: run on to see when it does
        longer = run_scenario(dataclasses.replace(scenario, stop_time=2.0)).result
        t_long, c_long = np.asarray(longer["time"]), _norm(longer, "plant.c", 2)
        settle, first = settling_time(t_long, c_long, C_TOL), _first_below(t_long, c_long, C_TOL)
        note = " (beyond 1.2 s: from a 2.0 s run)"
    v0 = _columns(result, "scheme.q", 2)[0]
    print(f"\nApp 1 v0 = [{v0[0]:g}, {v0[1]:g}]: v_hat = [{v_hat[0]:.15f}, {v_hat[1]:.15f}], "
          f"rel. error vs root {rel.max():.1e}; |c(v_hat)| = {c[-1]:.3e} (Table 1: "
          f"{paper:.3e}); |c| < {C_TOL:g} first at t = {first:.3f} s, for good from "
          f"t = {settle:.3f} s{note}; max |c| on the way {c.max():.3g}")
    assert settle is not None


# ------------------------------------------------------------------ Application 2 --

def _geometry() -> dict[str, float]:
    md = read_model_description(str(builtin_fmu("Planar3Kinematics")))
    return {v.name: float(v.start) for v in md.modelVariables if v.name in ("Hb", "L1", "L2", "L3")}


def _inverse_kinematics(y: np.ndarray, g: dict[str, float]) -> np.ndarray:
    """Closed-form c^{-1} of eq. 58 on the branch beta2 < 0, for rows y = (y1, y2, y3)."""
    y = np.atleast_2d(y)
    phi = y[:, 2]
    wx = y[:, 0] - g["L3"] * np.cos(phi)
    wz = y[:, 1] - g["Hb"] - g["L3"] * np.sin(phi)
    cos2 = (wx**2 + wz**2 - g["L1"] ** 2 - g["L2"] ** 2) / (2 * g["L1"] * g["L2"])
    b2 = -np.arccos(cos2)
    b1 = np.arctan2(wz, wx) - np.arctan2(g["L2"] * np.sin(b2), g["L1"] + g["L2"] * np.cos(b2))
    return np.column_stack([b1, b2, phi - b1 - b2])


def _jacobian(beta: np.ndarray, g: dict[str, float]) -> np.ndarray:
    b1, b12, b123 = np.cumsum(beta)
    L1, L2, L3 = g["L1"], g["L2"], g["L3"]
    return np.array([
        [-L1 * np.sin(b1) - L2 * np.sin(b12) - L3 * np.sin(b123),
         -L2 * np.sin(b12) - L3 * np.sin(b123), -L3 * np.sin(b123)],
        [L1 * np.cos(b1) + L2 * np.cos(b12) + L3 * np.cos(b123),
         L2 * np.cos(b12) + L3 * np.cos(b123), L3 * np.cos(b123)],
        [1.0, 1.0, 1.0]])


def _with_a(scenario, a: float):
    blocks = dict(scenario.blocks)
    blocks["scheme"] = {**blocks["scheme"], "a": a}
    return dataclasses.replace(scenario, blocks=blocks)


@pytest.fixture(scope="module")
def app2_runs():
    """The shipped a = 10 run, the same with a = 20, and the left-extension run."""
    scenario = load_scenario(SCENARIOS / "app2_kinematic_inversion.toml")
    left = load_scenario(SCENARIOS / "app2_left_extension.toml")
    a = scenario.blocks["scheme"]["a"]
    return {"scenario": scenario, "left_scenario": left, "a": a,
            "exact": run_scenario(scenario), "double_a": run_scenario(_with_a(scenario, 2 * a)),
            "left": run_scenario(left)}


def test_app2_starts_at_the_exact_beta0():
    """The shipped beta0, dbeta0 are c^{-1}(y(0)) and J^{-1}(beta0) dr(0), recomputed here."""
    scenario = load_scenario(SCENARIOS / "app2_kinematic_inversion.toml")
    g = _geometry()
    sample = make_reference(scenario.reference, 3)(0.0)
    r0, dr0 = np.ravel(sample.r), np.ravel(sample.dr)
    beta0 = _inverse_kinematics(r0, g)[0]
    dbeta0 = np.linalg.solve(_jacobian(beta0, g), dr0)
    assert scenario.blocks["scheme"]["q0"] == pytest.approx(beta0, abs=1e-13)
    assert scenario.blocks["scheme"]["dq0"] == pytest.approx(dbeta0, abs=1e-13)
    assert dr0 == pytest.approx(scenario.reference.time_scale * np.array(
        [0.3 * 2 * math.pi / 10 + 0.15 * 6 * math.pi / 10, 0.5 * 2 * math.pi / 10, 0.0]),
        abs=1e-12)  # s y'(0) of eq. 57 by hand: the time scale reaches dr


def test_app2_inversion_errors_small_and_decrease_with_a(app2_runs):
    scenario, a = app2_runs["scenario"], app2_runs["a"]
    g = _geometry()
    errors = {}
    for key, a_run in (("exact", a), ("double_a", 2 * a)):
        run = app2_runs[key]
        assert run.error is None
        result = run.result
        time = np.asarray(result["time"])
        eps = _norm(result, "err.e", 3)
        assert eps[0] < 1e-12  # c(beta0) = y(0) by the FMU itself
        # the joint trajectory against the closed-form inverse of eq. 58 along r(t)
        r = _columns(result, "ref.r", 3)
        joint = np.linalg.norm(_columns(result, "scheme.q", 3) - _inverse_kinematics(r, g), axis=1)
        errors[a_run] = (float(eps.max()), float(joint.max()))
        print(f"\nApp 2 a = {a_run:g} (s = {scenario.reference.time_scale:g}, h = "
              f"{scenario.step:g}, {time[-1]:g} s): max |eps| = {eps.max():.3e} at "
              f"t = {time[eps.argmax()]:.2f} s, max |beta - c^-1(r)| = {joint.max():.3e} rad")
    assert app2_runs["exact"].passed, [c.describe() for c in app2_runs["exact"].checks]
    (e1, j1), (e2, j2) = errors[a], errors[2 * a]
    assert e1 < 1e-4 and j1 < 1e-3
    ratio = e1 / e2
    print(f"App 2 max |eps|(a={a:g}) / max |eps|(a={2 * a:g}) = {ratio:.3f} "
          f"(1/a^2 of eq. 46: 4); joint errors ratio {j1 / j2:.3f}")
    assert e2 < e1 and j2 < j1
    assert 3.0 < ratio < 5.0  # about 1/a^2 (eq. 46, large a)


def test_app2_left_extension_converges_from_far(app2_runs):
    """Remark 10: started far from beta0, the scheme converges during the extension and then
    follows the same joint trajectory as the run from the exact beta0."""
    left, run = app2_runs["left_scenario"], app2_runs["left"]
    assert run.error is None
    assert run.passed, [c.describe() for c in run.checks]
    result = run.result
    time = np.asarray(result["time"])
    eps = _norm(result, "err.e", 3)
    q = _columns(result, "scheme.q", 3)
    T = left.reference.left_extension
    g = _geometry()
    beta0 = _inverse_kinematics(np.ravel(make_reference(
        app2_runs["scenario"].reference, 3)(0.0).r), g)[0]
    assert eps[0] > 1.0  # far: c(beta(0)) is more than 1 (m, rad) from y(0)
    assert np.min(np.abs(q[0] - beta0)) > 0.1
    reached, first = settling_time(time, eps, 1e-4), _first_below(time, eps, 1e-4)
    # against the exact-start run, shifted by the extension
    exact = app2_runs["exact"].result
    shift = int(round(T / left.step))
    assert len(time) - shift == len(exact)
    gap = np.linalg.norm(q[shift:] - _columns(exact, "scheme.q", 3), axis=1)
    later = np.asarray(exact["time"]) >= 10.0
    print(f"\nApp 2 left extension ({T:g} s, a = {left.blocks['scheme']['a']:g}): |eps(0)| = "
          f"{eps[0]:.3f}, |eps| < 1e-4 first at t = {first:.2f} s, for good from t = {reached:.2f} s "
          f"(the quintic join is faster than y(s t)); max |eps| after the extension "
          f"{eps[time >= T].max():.3e}; |beta - beta_exact| at the join {gap[0]:.2e} rad, "
          f"after 10 s more {gap[later].max():.1e} rad")
    assert reached < T
    assert gap[0] < 1e-3 and gap[later].max() < 1e-9
