"""The shipped scenarios of Application 4 (app4_a{5,10,20}) and Appendix A (exA1-exA6).

Each test runs scenario files through :func:`fmi_pd.scenario.runs.run_scenario` and holds what the
paper claims against numbers computed here (eigenvalues from :mod:`fmi_pd.design.linear`,
impulse-response norms, the design of :mod:`fmi_pd.scenario.design_step`); the only numbers typed
in are the paper's, as expected values. Where the paper's claim does not hold as printed the
test asserts what is computed and says so.
"""

from __future__ import annotations

import math
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest
from scipy import optimize, signal
from scipy.linalg import expm

from fmi_pd.design.linear import (
    a3_boundary,
    example_a1_matrix,
    example_a2_matrix,
    example_a3_matrix,
    spectral_abscissa,
)
from fmi_pd.design.linearizing import remark5_constants
from fmi_pd.scenario.expressions import parse_expression
from fmi_pd.scenario.factories import build_loop
from fmi_pd.scenario.runs import RunResult, run_scenario
from fmi_pd.scenario.format import Scenario, load_scenario
from helpers.paths import SCENARIOS



def scenario(name: str) -> Scenario:
    return load_scenario(SCENARIOS / f"{name}.toml")


def without_theorem2(s: Scenario) -> Scenario:
    """The scenario without the checks that need the design's bounds."""
    return replace(s, checks=tuple(c for c in s.checks if not isinstance(c.bound, str)))


@lru_cache(maxsize=None)
def run(name: str, bounds: tuple = ()) -> RunResult:
    """Run a shipped scenario (its theorem2 checks only when `bounds` are given)."""
    s = scenario(name)
    result = run_scenario(s if bounds else without_theorem2(s), bounds=dict(bounds) or None)
    assert result.error is None, result.error
    return result


def bounds_of(design) -> tuple:
    """A design's Theorem 2 bounds, hashable for :func:`run`."""
    return tuple(sorted(design.bounds.items()))


def assert_checks_pass(result: RunResult) -> None:
    for check in result.checks:
        print("  ", check.describe())
    assert result.passed, [c.describe() for c in result.checks if not c.passed]


def growth_rate(t: np.ndarray, e: np.ndarray, t_from: float) -> float:
    """Slope of log |e| over its running maximum after `t_from` (an exponential envelope)."""
    window = t >= t_from
    envelope = np.maximum.accumulate(np.abs(e[window]))
    return float(np.polyfit(t[window], np.log(envelope), 1)[0])


# ------------------------------------------------------------ Application 4 --

def test_app4_copies_differ_from_a5_only_in_a():
    base = scenario("app4_a5")
    for a in (10.0, 20.0):
        copy = scenario(f"app4_a{a:g}")
        assert copy.design.a == a and build_loop(copy).blocks["pd"].a == a
        same = replace(copy, path=base.path, title=base.title, paper_values=base.paper_values,
                       plant=replace(copy.plant, where=base.plant.where),
                       design=replace(copy.design, a=5.0))
        assert same == base


def test_app4_error_ratios_near_4_and_16():
    # The theorem2 checks need the design (minutes for this time-varying plant); the ratio
    # only needs the runs.
    e = {a: float(np.abs(run(f"app4_a{a}").result["pd.e"]).max()) for a in (5, 10, 20)}
    paper = scenario("app4_a5").paper_values
    ratios = {10: e[5] / e[10], 20: e[5] / e[20]}
    print(f"\nApp 4: max|e| = {e}")
    for a, ratio in ratios.items():
        printed = paper[f"ratio:max:pd.e/app4_a{a}"].value
        print(f"  max|e|(a=5) / max|e|(a={a}) = {ratio:.3f} (paper {printed})")
        # computed 4.00 and 16.00: the 1/a^2 of eq. 46 exactly; the paper's 4.08 and 16.69
        # are within 2 % and 4 %
        assert ratio == pytest.approx(printed, rel=0.10)
        assert paper[f"ratio:max:pd.e/app4_a{a}"].tolerance == 0.05  # what REPORT.md holds
    assert ratios[20] == pytest.approx(ratios[10] ** 2, rel=0.05)  # max|e| ~ 1 / a^2


@pytest.mark.slow  # three majorants of eq. 51 along the 20 s reference: ~12 s each
def test_app4_within_theorem2_bounds():
    from fmi_pd.scenario.design_step import design_scenario

    rho1 = {}
    for a in (5, 10, 20):
        design = design_scenario(SCENARIOS / f"app4_a{a}.toml")
        rho1[a] = design.rho1
        result = run_scenario(scenario(f"app4_a{a}"), bounds=design.bounds,
                              assumptions=design.assumptions)
        print(f"\napp4_a{a}: g_min = {design.g_min:.4f}, rho1 = {design.rho1:.4f}, "
              f"rho2 = {design.rho2:.4g}")
        assert_checks_pass(result)
        theorem2 = [c for c in result.checks if c.applies is not None]
        assert len(theorem2) == 2 and all(c.applies for c in theorem2), \
            [c.describe() for c in theorem2]  # Theorem 2 applies: all its hypotheses held
    # rho1 ~ 1/a (issue 3): the bound rho1/a on |e| ~ 1/a^2, like the simulated errors
    assert rho1[5] / rho1[10] == pytest.approx(2.0, rel=0.1)
    assert rho1[5] / rho1[20] == pytest.approx(4.0, rel=0.1)


# ---------------------------------------------------------------- Example A1 --

def _a1_bound_factor() -> float:
    """||g||_1 of the impulse response of eq. A5 at K = 2: |e| <= ||g||_1 max|d'|."""
    t = np.linspace(0.0, 80.0, 400_001)
    _, g = signal.impulse(([1.0], np.poly(np.linalg.eigvals(example_a1_matrix(2.0)))), T=t)
    return float(np.trapezoid(np.abs(g), t))


def test_exA1_k2_stays_bounded_within_the_l1_bound():
    result = run("exA1")
    assert_checks_pass(result)
    assert spectral_abscissa(example_a1_matrix(2.0)) < 0
    t = result.result["time"]
    d = parse_expression(scenario("exA1").blocks["dist"]["expr"])
    delta_p = float(np.abs(np.gradient(d(t=t), t)).max())  # max |d'|
    factor = _a1_bound_factor()
    e_max = float(np.abs(result.result["pid.e"]).max())
    print(f"\nexA1 (K = 2): max|e| = {e_max:.4f} <= {factor:.4f} max|d'| = "
          f"{factor * delta_p:.4f} (the paper's factor: 1.357)")
    assert factor == pytest.approx(1.357, abs=1e-3)
    assert e_max <= factor * delta_p


def test_exA1_k05_diverges_at_the_rate_of_eq_A5():
    result = run("exA1_k05")
    assert_checks_pass(result)
    K = scenario("exA1_k05").plant.parameters["K"]
    sigma = spectral_abscissa(example_a1_matrix(K))
    rate = growth_rate(result.result["time"], result.result["pid.e"], 10.0)
    print(f"\nexA1_k05: |e| grows as exp({rate:.3f} t); eq. A5's spectral abscissa {sigma:.3f}")
    assert sigma > 0 and rate == pytest.approx(sigma, rel=0.15)
    # the boundary of eq. A5: K = 1 (the paper: "for K < 1 ... unstable")
    K_crit = optimize.brentq(lambda k: spectral_abscissa(example_a1_matrix(k)), 0.5, 2.0)
    assert K_crit == pytest.approx(1.0, abs=1e-6)


# ---------------------------------------------------------------- Example A2 --

def test_exA2_m1_returns_to_zero_and_m05_does_not():
    stable, unstable = run("exA2"), run("exA2_m05")
    assert_checks_pass(stable)
    assert_checks_pass(unstable)
    M_crit = optimize.brentq(lambda M: spectral_abscissa(example_a2_matrix(M)), 0.5, 1.0)
    print(f"\nexA2: e = 0 of eq. A8 (r = 0) unstable for M < {M_crit:.4f} (paper: 4/5)")
    assert M_crit == pytest.approx(4 / 5, abs=1e-4)
    M = scenario("exA2_m05").plant.parameters["M"]
    g0 = scenario("exA2_m05").plant.parameters["g0"]
    assert M < M_crit < scenario("exA2").plant.parameters["M"]
    # where the error goes instead: the equilibrium e = (1 - M) g0 sin(e) of eq. A8, e != 0
    e_star = optimize.brentq(lambda e: e - (1 - M) * g0 * math.sin(e), 0.5, math.pi)
    e_final = float(unstable.result["fl.e"][-1])
    print(f"  M = {M}: final e = {e_final:.4f}, equilibrium +-{e_star:.4f}")
    assert abs(e_final) == pytest.approx(e_star, abs=1e-3)


# ---------------------------------------------------------------- Example A3 --

def test_exA3_R_on_each_side_of_the_computed_boundary():
    stable, unstable = scenario("exA3"), scenario("exA3_unstable")
    a = stable.blocks["pd"]["a"]
    assert unstable.blocks["pd"]["a"] == a
    for s in (stable, unstable):  # eq. A11: g = R, L = 0.1, H = 1, and the law of eq. A13
        p = s.plant.parameters
        assert p["g"] == p["R"] and p["L"] == 0.1 and p["H"] == 1.0 and s.blocks["pd"]["G"] == 1.0
    boundary, intervals = a3_boundary(a)
    R_hi, R_lo = stable.plant.parameters["R"], unstable.plant.parameters["R"]
    print(f"\nexA3: a = {a:g}, stability boundary R = {boundary:.4f} (paper: between "
          f"{0.102 * a - 0.30:.3f} and {0.102 * a - 0.15:.3f}); R = {R_hi:g} and {R_lo:g}")
    assert 0.102 * a - 0.30 < boundary < 0.102 * a - 0.15
    assert R_hi > boundary and R_hi == 2 * a
    assert R_lo < 0.102 * a - 0.30
    # R_lo is in the unstable interval (there is a tiny stable one near R = 0 too)
    assert any(lo < R_lo < hi and not ok for lo, hi, ok in intervals)
    lam = np.linalg.eigvals(example_a3_matrix(a, R_hi))
    print(f"  eigenvalues at R = 2a: {np.round(np.sort_complex(lam), 2)} (paper: -a +- ja, -18a)")


def test_exA3_tracks_above_and_diverges_below():
    result = run("exA3")
    assert_checks_pass(result)
    s = scenario("exA3")
    a = s.blocks["pd"]["a"]
    delta = float(np.abs(result.result["dist.d"]).max())
    bound = remark5_constants(a).e_constant * delta / a ** 2  # eq. 49 for the ideal actuator
    e_max = float(np.abs(result.result["pd.e"]).max())
    print(f"\nexA3 (R = 2a): max|e| = {e_max:.5f}; eq. 49, ideal actuator: {bound:.5f}")
    # with the real actuator at tau_a = 1 / (20 a) the ideal-actuator bound still (just) holds
    assert e_max <= 1.05 * bound

    result = run("exA3_unstable")
    assert_checks_pass(result)
    R = scenario("exA3_unstable").plant.parameters["R"]
    sigma = spectral_abscissa(example_a3_matrix(a, R))
    rate = growth_rate(result.result["time"], result.result["pd.e"], 5.0)
    print(f"exA3_unstable (R = {R:g}): |e| grows as exp({rate:.3f} t); eq. A16: {sigma:.3f}")
    assert rate == pytest.approx(sigma, rel=0.15)


# ------------------------------------------- the thresholds of [stability] --

def _routh_R_star(a: float) -> tuple[float, float]:
    """The stable pocket's end and R*(a) of eq. A16 by Routh-Hurwitz: with the paper's L = 0.1,
    H = 1, K = 1, g = R, det(sI - A) = s^3 + (1 + 10 R) s^2 + (20 R a + 10) s + 20 R a^2 is
    Hurwitz iff (1 + 10 R)(20 R a + 10) > 20 R a^2, i.e. 200 a R^2 + (20 a + 100 - 20 a^2) R
    + 10 > 0; its roots."""
    low, high = np.sort(np.roots([200 * a, 20 * a + 100 - 20 * a * a, 10]).real)
    return float(low), float(high)


A3_NEAR = [(a, side) for a in (5, 10, 20) for side in ("above", "below")]
APPENDIX = ["exA1", "exA1_k05", "exA2", "exA2_m05", "exA3", "exA3_unstable",
            *(f"exA3_a{a}_{side}" for a, side in A3_NEAR)]


@lru_cache(maxsize=None)
def _design(name: str):
    from fmi_pd.scenario.design_step import design_scenario

    return design_scenario(SCENARIOS / f"{name}.toml")


@pytest.mark.parametrize("name", APPENDIX)
def test_appendix_thresholds_from_the_design(name):
    """`fmi-pd design` computes each example's threshold: against the closed forms (A1:
    K* = 1 for eq. A5; A2: M* = M_hat - Kp / g0 = 4/5; A3: the Routh-Hurwitz roots), beside
    the paper's value, with the side the scenario's own parameter lies on."""
    s, design = scenario(name), _design(name)
    assert design.form is None and design.feasible is None  # no gain to design here
    by_name = {t["name"]: t for t in design.thresholds}
    example = s.stability.example
    p = s.plant.parameters
    if example == "A1":
        expected, symbol = {"K*": 1.0}, "K"
    elif example == "A2":
        fl = s.blocks["fl"]
        expected, symbol = {"M*": fl["M_hat"] - fl["Kp"] / fl["g0"]}, "M"
    else:
        pocket, star = _routh_R_star(s.blocks["pd"]["a"])
        expected, symbol = {"R_pocket": pocket, "R*": star}, "R"
    assert set(by_name) == set(expected)
    for key, value in expected.items():
        assert by_name[key]["value"] == pytest.approx(value, rel=1e-9)
    star = by_name[f"{symbol}*"]
    paper = s.paper_values[f"threshold:{symbol}*"]
    assert star["paper"] == (list(paper.value) if isinstance(paper.value, tuple) else paper.value)
    if isinstance(paper.value, tuple):  # Figure A2's band 0.102 a - 0.30 .. 0.102 a - 0.15
        a = s.blocks["pd"]["a"]
        assert paper.value == pytest.approx((0.102 * a - 0.30, 0.102 * a - 0.15), abs=1e-12)
        assert paper.value[0] < star["value"] < paper.value[1]
    else:
        assert star["value"] == pytest.approx(paper.value, rel=paper.tolerance)
    value = p[symbol]
    stable = value > star["value"]
    assert design.stability["stable"] is stable and star["scenario_value"] == value
    print(f"\n{name}: {symbol}* = {star['value']:.6g} (paper {star['paper']}), the run's "
          f"{symbol} = {value:g}: {'stable' if stable else 'unstable'} "
          f"({star['distance']:+.1%})")
    assert ("unstable" in name or "_k05" in name or "_m05" in name or "below" in name) is not stable


@pytest.mark.parametrize("a, side", A3_NEAR)
def test_exA3_just_inside_and_just_outside_the_boundary(a, side):
    """At a = 5, 10, 20 the shipped R lies a few percent above (stable) or below (unstable)
    R*(a) computed by Routh-Hurwitz, and the run shows it: bounded at the forcing's level
    above, growing at the rate of eq. A16 below."""
    name = f"exA3_a{a}_{side}"
    s = scenario(name)
    assert s.blocks["pd"]["a"] == a and s.blocks["pd"]["G"] == 1.0
    p = s.plant.parameters
    assert p["g"] == p["R"] and p["L"] == 0.1 and p["H"] == 1.0 and p["K"] == 1.0
    _, star = _routh_R_star(a)
    distance = p["R"] / star - 1.0
    if side == "above":
        assert 0.02 < distance < 0.08
    else:
        assert -0.08 < distance < -0.02
    result = run(name)
    assert_checks_pass(result)
    t, e = result.result["time"], result.result["pd.e"]
    sigma = spectral_abscissa(example_a3_matrix(a, p["R"]))
    rate = growth_rate(t, e, s.stop_time / 2)  # once the growing mode dominates the forcing
    print(f"\n{name}: R = {p['R']:g} = R* {distance:+.1%}; |e| envelope grows as "
          f"exp({rate:.4f} t), eq. A16's spectral abscissa {sigma:.4f}")
    half = t >= s.stop_time / 2
    if side == "above":  # no growth: the second half stays within the first half's error
        assert sigma < 0 and np.abs(e[half]).max() <= np.abs(e[~half]).max()
    else:
        assert sigma > 0 and rate == pytest.approx(sigma, rel=0.2)
        assert np.abs(e[half]).max() > 3 * np.abs(e[~half]).max()


# ---------------------------------------------------------------- Example A4 --

def _mpc_metrics(name: str) -> dict[str, float]:
    res = run(name).result
    t, e, u = res["time"], res["err.e"], res["mpc.u"]
    T = scenario(name).blocks["mpc"]["T"]
    late = t >= 5.0
    samples = u[late][:: int(round(T / scenario(name).step))]
    return {"max|e| (t>=5)": float(np.abs(e[late]).max()),
            "rms e (t>=5)": float(np.sqrt(np.mean(e[late] ** 2))),
            "max|u| (t>=5)": float(np.abs(u[late]).max()),
            "saturated samples": float(np.mean(np.abs(samples) >= 5.0 - 1e-9)),
            "|du| per sample": float(np.mean(np.abs(np.diff(samples))))}


def test_exA4_mpc_is_very_sensitive_to_velocity_noise():
    clean, noisy = run("exA4"), run("exA4_noise")
    assert_checks_pass(clean)
    assert_checks_pass(noisy)
    a, b = _mpc_metrics("exA4"), _mpc_metrics("exA4_noise")
    print(f"\nExample A4, one-step MPC {'':18s} {'no noise':>10s} {'noise 0.1':>10s}")
    for key in a:
        print(f"  {key:32s} {a[key]:10.4f} {b[key]:10.4f}")
    assert b["max|e| (t>=5)"] > 2 * a["max|e| (t>=5)"]
    assert b["|du| per sample"] > 2 * a["|du| per sample"]
    assert a["saturated samples"] == 0 and b["saturated samples"] > 0.1
    # Why: u_k = (r_{k+1} - C A_d x_k) / (C B_d) weighs the measured velocity by
    # (C A_d)_2 / (C B_d) ~ 2 / T; a velocity error of 0.1 moves u by about 2 (of the +-5).
    from fmi_pd.blocks import OneStepMPC

    mpc = OneStepMPC(T=0.1, reference=math.sin)
    print(f"  du/d(dy) of the law: {mpc.CAd[1] / mpc.CBd:.2f}")
    assert 0.1 * mpc.CAd[1] / mpc.CBd > 1.0


# ------------------------------------------------------- Examples A5 and A6 --

@pytest.fixture(scope="module")
def a6_design():
    """The [design] of exA6 (the same table as exA6_t01): g_min, rho1 and Theorem 2's bounds."""
    from fmi_pd.scenario.design_step import design_scenario

    assert scenario("exA6").design == scenario("exA6_t01").design
    return design_scenario(SCENARIOS / "exA6.toml")


def _switching_metrics(result: RunResult, law: str, applied: str) -> dict[str, float]:
    res = result.result
    t = res["time"]
    u = res[applied]
    return {"max|e|": float(np.abs(res[f"{law}.e"]).max()),
            "max|de|": float(np.abs(res[f"{law}.de"]).max()),
            "rms de": float(np.sqrt(np.mean(res[f"{law}.de"] ** 2))),
            "max|law u|": float(np.abs(res[f"{law}.u"]).max()),
            "max|applied u|": float(np.abs(u).max()),
            "switches per s": float(np.sum(np.diff(np.sign(u[1:])) != 0) / t[-1])}


def test_exA6_is_eq18_with_the_smallest_gain_and_within_theorem2(a6_design):
    s = scenario("exA6")
    pd = build_loop(s).blocks["pd"]  # a and G = g I from [design]
    # A28: 3 (10^2 e + 10 e') = G (2 a^2 e + 2 a e')
    assert pd.matrix[0, 0] * 2 * pd.a ** 2 == pytest.approx(3 * 10 ** 2)
    assert pd.matrix[0, 0] * 2 * pd.a == pytest.approx(3 * 10)
    print(f"\nexA6 design: {a6_design.message}; rho1 = {a6_design.rho1:.4f}, "
          f"|e| <= {a6_design.e_bound:.4f}, |de| <= {a6_design.de_bound:.4f}")
    assert a6_design.feasible
    assert a6_design.g_min == pytest.approx(s.paper_values["design:g_min"].value, rel=1e-6)
    assert_checks_pass(run("exA6", bounds_of(a6_design)))
    # the plant gets the PWM's pulses, not the law of eq. 18: Theorem 2 does not back the
    # bound, and the verdict says so (the checks require no hypotheses: the bound decides)
    held = run_scenario(s, bounds=a6_design.bounds, assumptions=a6_design.assumptions)
    theorem2 = [c for c in held.checks if c.applies is not None]
    assert len(theorem2) == 2 and all(c.passed and c.applies is False for c in theorem2)
    assert all(c.theorem.startswith("the plant's input u is pwm.y, not the PD law's u: they differ by")
               for c in theorem2), [c.theorem for c in theorem2]
    assert all("but not guaranteed" in c.describe() for c in theorem2)
    coarse = run("exA6_t01", bounds_of(a6_design))
    assert_checks_pass(coarse)
    # at T = 0.1 the PWM'd loop is no longer within the bound of the continuous law
    e_coarse = float(np.abs(coarse.result["pd.e"]).max())
    print(f"  exA6_t01: max|e| = {e_coarse:.4f} > rho1/a = {a6_design.e_bound:.4f}")
    assert e_coarse > a6_design.e_bound


def _zoh_spectral_radius(T: float, s: Scenario) -> float:
    """The PD of A28 sampled with period T (ZOH) on eq. A25 linearised at y = 0."""
    p, pd = s.plant.parameters, build_loop(s).blocks["pd"]
    M, K, g0 = p["M"], p["K"], p["g0"]
    A = np.array([[0.0, 1.0], [-g0, -K / M]])
    aug = np.zeros((3, 3))
    aug[:2, :2], aug[1, 2] = A, 1.0 / M
    E = expm(aug * T)
    gain = pd.matrix[0, 0] * np.array([2 * pd.a ** 2, 2 * pd.a])
    return float(max(abs(np.linalg.eigvals(E[:2, :2] - np.outer(E[:2, 2], gain)))))


def test_exA5_sign_law_chatters_and_exA6_pd_with_pwm_tracks_better(a6_design):
    rows = {}
    for T, suffix in ((0.01, ""), (0.1, "_t01")):
        sign_name, pd_name = f"exA5{suffix}", f"exA6{suffix}"
        assert scenario(sign_name).blocks["zoh"]["T"] == T
        assert scenario(pd_name).blocks["pwm"]["period"] == T
        assert scenario(sign_name).plant.parameters == scenario(pd_name).plant.parameters
        assert_checks_pass(run(sign_name))
        rows[(T, "sign A27 + ZOH")] = _switching_metrics(run(sign_name), "law", "zoh.y")
        rows[(T, "PD A28 + PWM")] = _switching_metrics(run(pd_name, bounds_of(a6_design)),
                                                       "pd", "pwm.y")
    keys = list(next(iter(rows.values())))
    print("\nExamples A5/A6 (M = K = 1):")
    print(f"  {'T':>5s} {'law':16s}" + "".join(f"{k:>15s}" for k in keys))
    for (T, law), m in rows.items():
        print(f"  {T:5.2f} {law:16s}" + "".join(f"{m[k]:15.4f}" for k in keys))
    for T in (0.01, 0.1):
        sign, pd = rows[(T, "sign A27 + ZOH")], rows[(T, "PD A28 + PWM")]
        # the sign law chatters: it switches at more than every other sample, at full amplitude
        assert sign["switches per s"] > 0.5 / T and sign["max|law u|"] == 10.0
        assert pd["max|e|"] < 0.75 * sign["max|e|"]  # computed: 0.53 x at 0.01, 0.30 x at 0.1
        # de: clearly better at T = 0.01; at T = 0.1 only marginally (see below)
        assert pd["max|de|"] <= sign["max|de|"]
    fine = (rows[(0.01, "sign A27 + ZOH")], rows[(0.01, "PD A28 + PWM")])
    assert fine[1]["max|de|"] < 0.5 * fine[0]["max|de|"]
    assert fine[1]["max|law u|"] < 0.6 * fine[0]["max|law u|"]  # the force the PD asks for
    # At T = 0.1 the PWM samples the PD every 1/a: as a sampled linear loop it is unstable, so
    # the PD command saturates (exA6_t01's checks) and the loop is in a limit cycle; the paper's
    # Figure A9 shows better behaviour than this. (A naturally sampled PWM, comparing the
    # continuous command with a carrier, does better; the PWM block samples and holds.)
    rho_fine, rho_coarse = (_zoh_spectral_radius(T, scenario("exA6")) for T in (0.01, 0.1))
    print(f"  ZOH-sampled PD A28: spectral radius {rho_fine:.3f} at T = 0.01, "
          f"{rho_coarse:.3f} at T = 0.1")
    assert rho_fine < 1 < rho_coarse
    assert rows[(0.1, "PD A28 + PWM")]["max|law u|"] > 10.0
