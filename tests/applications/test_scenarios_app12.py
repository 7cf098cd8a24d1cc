"""Applications 1 and 2: the equation-solving and kinematic-inversion schemes of Figures 5 and 8
(eqs. 15-17), run as the shipped scenarios.

Application 1 solves c(v) = 0 (eqs. 52-55) by integrating the scheme, not by a root finder;
Application 2 inverts the robot kinematics of eq. 58 along y(s t) of eq. 57 (s = 0.1), from
the exact beta0 and (Remark 10) from far away with a left-extended reference.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
from fmpy import read_model_description
from scipy import optimize

from fmi_pd.build import builtin_fmu
from fmi_pd.scenario.checks import settling_time
from fmi_pd.scenario.factories import make_reference
from fmi_pd.scenario.runs import run_scenario
from fmi_pd.scenario.format import load_scenario
from helpers.paths import SCENARIOS


def _bjt_parameters() -> dict[str, float]:
    md = read_model_description(str(builtin_fmu("BJTBias")))
    return {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter"}


def _c(v: np.ndarray, p: dict[str, float]) -> np.ndarray:
    """eqs. 52-53 in numpy (an independent replica of the FMU's c(v))."""
    v1, v2 = v
    forward, reverse = math.exp(v1 / p["vT"]) - 1.0, math.exp((v1 - v2) / p["vT"]) - 1.0
    g1 = p["Is"] / p["betaF"] * forward + p["Is"] / p["betaR"] * reverse
    g2 = p["Is"] * forward - p["Is"] / (p["betaR"] / (1.0 + p["betaR"])) * reverse
    rb = p["Rb1"] * p["Rb2"] / (p["Rb1"] + p["Rb2"])
    return np.array([p["Rc"] * g2 + v2 + p["Re"] * (g1 + g2) - p["Va"],
                     rb * g1 + v1 + p["Re"] * (g1 + g2) - p["Va"] * p["Rb1"] / (p["Rb1"] + p["Rb2"])])


def _J(v: np.ndarray, p: dict[str, float], h=(0.01, 0.1)) -> np.ndarray:
    """Central differences of :func:`_c` with increments h (eq. 56 with its h)."""
    cols = []
    for j, step in enumerate(h):
        e = np.zeros(2)
        e[j] = step
        cols.append((_c(v + e, p) - _c(v - e, p)) / (2 * step))
    return np.column_stack(cols)


def _replica(v0, p, h, a=30.0, step=1e-3, stop=1.2) -> np.ndarray:
    """The scheme of Figure 5 in numpy with RK4 (the master's integrator): v at `stop`."""
    def f(x):
        v, dv = x[:2], x[2:]
        J = _J(v, p, h)
        return np.concatenate([dv, np.linalg.solve(J, 2 * a * a * -_c(v, p) - 2 * a * J @ dv)])
    x = np.array([*v0, 0.0, 0.0])
    for _ in range(int(round(stop / step))):
        k1 = f(x)
        k2 = f(x + step / 2 * k1)
        k3 = f(x + step / 2 * k2)
        k4 = f(x + step * k3)
        x = x + step / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x[:2]


@pytest.fixture(scope="module")
def root() -> np.ndarray:
    """The root v_hat of c(v) = 0 (eq. 54) by a root finder on the replica."""
    p = _bjt_parameters()
    v = optimize.fsolve(lambda v: _c(v, p), [0.6, 5.9], fprime=lambda v: _J(v, p, (1e-7, 1e-7)),
                        xtol=1e-14)
    assert np.abs(_c(v, p)).max() < 1e-12
    return v


def _columns(result: np.ndarray, base: str, m: int) -> np.ndarray:
    return np.column_stack([np.asarray(result[f"{base}{i}"], dtype=float)
                            for i in range(1, m + 1)])


def _norm(result: np.ndarray, base: str, m: int) -> np.ndarray:
    return np.linalg.norm(_columns(result, base, m), axis=1)


def _first_below(time: np.ndarray, values: np.ndarray, tol: float) -> float | None:
    below = np.nonzero(values < tol)[0]
    return float(time[below[0]]) if len(below) else None


# ------------------------------------------------------------------ Application 1 --

@functools.lru_cache(maxsize=None)
def _app1(row: int, variant: str = ""):
    scenario = load_scenario(SCENARIOS / f"app1_bjt_v0_{row}{variant}.toml")
    run = run_scenario(scenario)
    assert run.error is None
    assert run.passed, [c.describe() for c in run.checks]
    return scenario, run.result


@pytest.mark.parametrize("row", [1, 2, 3])
def test_app1_scheme_finds_the_root_of_table_1(row, root):
    scenario, result = _app1(row)
    assert scenario.blocks["scheme"]["type"] == "InversionScheme"
    assert scenario.blocks["scheme"]["a"] == 30.0 and scenario.stop_time == 1.2
    jac = scenario.blocks["jac"]  # eq. 56, as the paper computes J
    assert jac["jacobian_method"] == "finite-difference" and jac["jacobian_increment"] == [0.01, 0.1]
    v_hat = _columns(result, "scheme.q", 2)[-1]
    rel = np.abs(v_hat - root) / np.abs(root)
    assert np.all(rel < 5e-8), rel
    c = _norm(result, "plant.c", 2)
    time = np.asarray(result["time"])
    settle = settling_time(time, c, 1e-5)
    v0 = _columns(result, "scheme.q", 2)[0]
    print(f"\nApp 1 v0 = [{v0[0]:g}, {v0[1]:g}]: v_hat = [{v_hat[0]:.15f}, {v_hat[1]:.15f}], "
          f"rel. error vs root {rel.max():.1e}; |c(v_hat)| = {c[-1]:.3e}; |c| < 1e-5 for good "
          f"from t = {settle:.3f} s; max |c| on the way {c.max():.3g}")
    assert settle <= 1.2


@pytest.mark.parametrize("row", [1, 2, 3])
def test_app1_jacobians_are_eq56_and_the_exact_one(row):
    """The FMU block's Jacobian outputs: central differences with eq. 56's increments, and
    the FMU's directional derivatives, against the numpy replica along each run."""
    p = _bjt_parameters()
    for variant, h in (("", (0.01, 0.1)), ("_dd", (1e-6, 1e-6))):
        _, result = _app1(row, variant)
        v = _columns(result, "scheme.q", 2)
        J = np.stack([_columns(result, f"jac.J{i}", 2) for i in (1, 2)], axis=1)
        for k in (0, len(v) // 3, -1):
            expected = _J(v[k], p, h)
            np.testing.assert_allclose(J[k], expected, rtol=1e-6 if variant else 1e-9,
                                       atol=1e-9 * np.abs(expected).max())
    # the increments matter: at v0 the two Jacobians differ (exp(v1 / vT) is curved)
    fd, dd = (_app1(row, v)[1]["jac.J11"][0] for v in ("", "_dd"))
    assert abs(fd - dd) > 1e-3 * abs(dd)


@pytest.mark.parametrize("variant, h", [("", (0.01, 0.1)), ("_dd", (1e-6, 1e-6))])
def test_app1_runs_are_the_numpy_replica(variant, h):
    """|c| at 1.2 s from v0 = [0, 0], with eq. 56's J and with the exact one: the FMU runs
    and a numpy RK4 replica of the scheme (the exact J by central differences of 1e-6)."""
    p = _bjt_parameters()
    scenario, result = _app1(1, variant)
    v_fmu = _columns(result, "scheme.q", 2)[-1]
    v_numpy = _replica(scenario.blocks["scheme"]["q0"], p, h)
    c_fmu, c_numpy = np.linalg.norm(_c(v_fmu, p)), np.linalg.norm(_c(v_numpy, p))
    print(f"\n|c(1.2)| with J of {variant or 'eq. 56'}: FMU run {c_fmu:.4e}, numpy replica "
          f"{c_numpy:.4e}")
    assert c_fmu == pytest.approx(c_numpy, rel=1e-3)
    assert c_fmu == pytest.approx(float(_norm(result, "plant.c", 2)[-1]), rel=1e-6)


@pytest.mark.parametrize("row", [1, 2, 3])
def test_app1_table_1_entries_and_their_verdicts(row, root):
    """Each [paper] entry: a stated agreement holds within its tolerance; the misprints are
    what their explanations say."""
    scenario, result = _app1(row)
    paper = scenario.paper_values
    for i in (1, 2):
        printed = paper[f"initial:plant.c{i}"]
        ours = float(result[f"plant.c{i}"][0])
        assert ours == pytest.approx(_c(np.array(scenario.blocks["scheme"]["q0"]), _bjt_parameters())[i - 1],
                                     rel=1e-14, abs=1e-14)
        if printed.verdict == "agrees":
            assert ours == pytest.approx(printed.value, rel=printed.tolerance)
        else:  # row 3: Table 1 drops the factor 10^7 of c(v0)
            assert row == 3 and printed.verdict == "misprint" and "10^7" in printed.explanation
            assert ours == pytest.approx(printed.value * 1e7, rel=1e-13)
        printed = paper[f"final:scheme.q{i}"]
        ours = float(result[f"scheme.q{i}"][-1])
        if printed.verdict == "agrees":
            assert ours == pytest.approx(printed.value, rel=printed.tolerance)
        else:  # row 2: Table 1 drops a digit of v_hat2
            assert (row, i, printed.verdict) == (2, 2, "misprint")
            assert abs(printed.value - root[1]) > 5e-11  # not the root the row's |c| implies
            assert ours == pytest.approx(5.931278656228555, rel=1e-14)  # the digit put back
            assert root[1] == pytest.approx(5.931278656228555, rel=1e-13)
        for variant in ("", "_dd"):
            entry = load_scenario(SCENARIOS / f"app1_bjt_v0_{row}{variant}.toml").paper_values[
                f"final:plant.c{i}"]
            assert entry.verdict == "unprinted" and "tolerances" in entry.explanation
    if row == 1:  # c(v_hat) after 1.2 s: not Table 1's size, but its direction (the slow mode)
        c = np.array([result["plant.c1"][-1], result["plant.c2"][-1]])
        printed = np.array([paper[f"final:plant.c{i}"].value for i in (1, 2)])
        assert c[0] / c[1] == pytest.approx(printed[0] / printed[1], rel=0.01)
        assert np.linalg.norm(c) > 100 * np.linalg.norm(printed)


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
