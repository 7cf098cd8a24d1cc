"""Application 3 (the 3-link planar robot, eqs. 59-76, Figures 15-35): the shipped scenarios.

``scenarios/app3_*.toml`` drive the ``Planar3Robot`` FMU (payload p1 = 1 kg, p2 = 0.1 kg m^2,
box [0, 1] x [0, 0.1]) with the laws 68-73 and the impedance schemes of eqs. 75-76. The
paper's references (Figures 16-17) and forces (Figure 31) are not printed; the scenarios'
comments say which ones we chose.

What holds here (the issue's "What must hold" for App 3):

* A1 (law 68, a = 25, payload at its max): the simulated max |e| is below Theorem 2's
  rho1 / a, computed here from the FMU by eq. 51 (a coarse rho grid and few samples: the
  sampled chi under-estimates the maximum, so this rho1 is if anything smaller than the
  design's), at every vertex of the payload box, and below the paper's stated 0.00362.
* A3 (law 70): the errors with a = 5 are 3 to 4.5 times those with a = 10 (the paper: about
  4, eq. 46; computed: 3.2 for max ||e||, 3.9 for joints 2 and 3); with the velocity noise
  of Figure 25 they stay bounded and grow.
* A4, A5 (laws 71, 72) track; condition 2 holds along the A4 run and fails along the A5 run
  (computed), as the design core found for G_d.
* A6 (law 73, constant G_e) works in the neighbourhood of eq. 67: G_e meets condition 2 there
  (computed from the FMU), the joints stay in it and the workspace error is small.
* B1 / B2: the end effector yields to the operator's force as a spring-damper / a damper.

The scenarios' ``theorem2`` checks need the design. ``fmi_pd.scenario.design_step.design_scenario``
probes the FMU at the scenario's 512 samples and 50 rho values, minutes per scenario; A1's
bounds are computed here with the same design core (``majorant_curve`` on the FMU-probed plant)
on a short grid, the other runs drop their ``theorem2`` checks (``fmi-pd check`` holds them)
and the tests assert what they compute.
"""

from __future__ import annotations

import functools
import itertools
from dataclasses import replace

import numpy as np
import pytest

from scipy import optimize

from fmi_pd.design import majorant_curve, tracking_bounds
from fmi_pd.plant.fmu_plant import fmu_plant
from fmi_pd.scenario.design_step import design_scenario
from fmi_pd.scenario.factories import build_loop, make_reference, plant_fmu_path
from fmi_pd.scenario.runs import RunResult, run_box, run_scenario
from fmi_pd.scenario.format import Scenario, load_scenario
from helpers import robot_reference as rr
from helpers.paths import SCENARIOS

NAMES = ("app3_a1", "app3_a2", "app3_a3", "app3_a3_a5", "app3_a3_noise", "app3_a4", "app3_a5",
         "app3_a6", "app3_b1", "app3_b2")
JOINT = ("app3_a1", "app3_a2", "app3_a3", "app3_a3_a5", "app3_a3_noise")
WORKSPACE = ("app3_a4", "app3_a5", "app3_a6", "app3_b1", "app3_b2")
J_NAMES = tuple(f"J{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
VERTICES = [(p1, p2) for p1 in (0.0, 1.0) for p2 in (0.0, 0.1)]  # of the payload box (eq. 59)


def load(name: str) -> Scenario:
    return load_scenario(SCENARIOS / f"{name}.toml")


def numeric_checks(scenario: Scenario) -> Scenario:
    """The scenario without the checks that need the design's bounds."""
    kept = tuple(c for c in scenario.checks if not isinstance(c.bound, str))
    return replace(scenario, checks=kept)


@functools.lru_cache(maxsize=None)
def run(name: str) -> RunResult:
    result = run_scenario(numeric_checks(load(name)))
    assert result.error is None, result.error
    return result


def columns(result: np.ndarray, base: str, m: int = 3) -> np.ndarray:
    return np.column_stack([result[f"{base}{i}"] for i in range(1, m + 1)])


def max_norm(result: np.ndarray, base: str) -> float:
    return float(np.linalg.norm(columns(result, base), axis=1).max())


def inverse_kinematics(y: np.ndarray, params=rr.DEFAULT_PARAMS) -> np.ndarray:
    """Joint angles of the poses ``y (N, 3)`` (eq. 61) on the branch beta2 < 0 of our poses."""
    L1, L2, L3, Hb = (params[k] for k in ("L1", "L2", "L3", "Hb"))
    wx = y[:, 0] - L3 * np.cos(y[:, 2])
    wy = y[:, 1] - Hb - L3 * np.sin(y[:, 2])
    b2 = -np.arccos(np.clip((wx ** 2 + wy ** 2 - L1 ** 2 - L2 ** 2) / (2 * L1 * L2), -1, 1))
    b1 = np.arctan2(wy, wx) - np.arctan2(L2 * np.sin(b2), L1 + L2 * np.cos(b2))
    return np.column_stack([b1, b2, y[:, 2] - b1 - b2])


@functools.lru_cache(maxsize=1)
def joint_probe():
    """The robot FMU probed in the joint space (F = M^-1), with its Jacobian outputs."""
    mapping = load("app3_a1").plant
    return fmu_plant(plant_fmu_path(load("app3_a1")), mapping)


def lambda_min_FG(beta: np.ndarray, gain) -> np.ndarray:
    """``min over the payload vertices of lambda_min(J M^-1 G + (J M^-1 G)^T)`` (eq. 2 with
    the workspace F = J M^-1) at the joint points ``beta (N, 3)``; ``gain(J) -> G``."""
    plant = joint_probe()
    n = len(beta)
    worst = np.full(n, np.inf)
    for p in VERTICES:
        P = np.tile(p, (n, 1))
        Minv = plant.F_many(np.zeros(n), beta, np.zeros((n, 3)), P)
        J = np.stack([plant.outputs_at(0.0, b, np.zeros(3), np.array(p), J_NAMES).reshape(3, 3)
                      for b in beta])
        H = J @ Minv @ np.stack([gain(j) for j in J])
        worst = np.minimum(worst, np.linalg.eigvalsh(H + np.transpose(H, (0, 2, 1)))[:, 0])
    return worst


# ------------------------------------------------------------------ the files --

@pytest.mark.parametrize("name", NAMES)
def test_scenario_loads_and_cites_the_paper(name):
    text = (SCENARIOS / f"{name}.toml").read_text()
    assert text.startswith("# Application 3") and "eq" in text.split("[scenario]")[0]
    s = load(name)
    assert s.plant.fmu == "Planar3Robot" and "Application 3" in s.paper
    assert dict(s.plant.parameters) == {"p1": 1.0, "p2": 0.1}  # the paper's simulated payload
    assert dict(s.plant.uncertain) == {"p1": (0.0, 1.0), "p2": (0.0, 0.1)}  # eq. 59
    y = ("beta1", "beta2", "beta3") if name in JOINT else ("y1", "y2", "y3")
    assert s.plant.y == y


def test_references_start_at_the_robot_at_rest():
    """x0 = 0 (Figures 20-21): every reference starts where the FMU starts, at rest; the
    workspace poses are the kinematics of the joint targets (eq. 61)."""
    for name in NAMES:
        res = run(name).result
        rate = "plant.dbeta" if name in JOINT else "plant.dy"  # app3_a3_noise's pd.de is noisy
        de0 = columns(res, "ref.dr")[0] - columns(res, rate)[0]
        assert np.abs(columns(res, "pd.e")[0]).max() < 1e-9 and np.abs(de0).max() < 1e-9, name
    joint, ws = load("app3_a1").reference, load("app3_a4").reference
    for q, y in zip(np.array(joint.values), np.array(ws.values)):
        np.testing.assert_allclose(rr.pose(q, rr.DEFAULT_PARAMS), y, atol=1e-9)
    for name in JOINT[1:]:
        assert load(name).reference == joint
    for name in ("app3_a5", "app3_a6"):
        assert load(name).reference == ws


# ----------------------------------------- the gains over the paper's regions ---

PI = np.pi
ALL_ANGLES = {f"beta{i}": (-PI, PI) for i in (1, 2, 3)}                       # eqs. 62-63
PAPER_BOX = {"beta1": (-PI, PI), "beta2": (-11 * PI / 12, -PI / 12),
             "beta3": (-11 * PI / 12, -PI / 12)}                              # eqs. 64-65


@functools.lru_cache(maxsize=None)
def design(name: str):
    """The scenario's design over its regions (positivity only: no majorant)."""
    return design_scenario(load(name), majorant=False)


def _worst_over_box(value, box: dict, n: int = 41) -> float:
    """min of value(beta2, beta3, p) over a grid of the (beta2, beta3) box and the payload
    vertices, refined by a bounded local optimiser (independent of fmi_pd's scan)."""
    b2 = np.linspace(*box["beta2"], n)
    b3 = np.linspace(*box["beta3"], n)
    best = (np.inf, None, None)
    for p in VERTICES:
        for x in b2:
            for y in b3:
                v = value(np.array([0.0, x, y]), p)
                if v < best[0]:
                    best = (v, (x, y), p)
    _, start, p = best
    res = optimize.minimize(lambda z: value(np.array([0.0, *z]), p), start, method="L-BFGS-B",
                            bounds=[box["beta2"], box["beta3"]])
    return min(best[0], float(res.fun))


def _M(beta, p):
    return rr.inertia_matrix(beta, {**rr.DEFAULT_PARAMS, "p1": p[0], "p2": p[1]})


def test_the_designs_use_the_paper_regions_and_keep_the_trajectory_ones():
    for name in ("app3_a1", "app3_a2", "app3_a3", "app3_a3_a5", "app3_a3_noise", "app3_a4",
                 "app3_a5"):
        d = load(name).design
        box = ALL_ANGLES if name in JOINT else PAPER_BOX
        assert set(d.region) == set(box), name
        for key, (lo, hi) in box.items():
            assert d.region[key] == pytest.approx((lo, hi), abs=1e-15)
        assert set(d.regions) == {"trajectory"} and "y" in d.regions["trajectory"]


def test_G_a_and_G_b_over_every_joint_angle():
    """eqs. 62-63 from the FMU over the paper's region, against the robot reference: G_a =
    max lambda_max(M) I, G_b = g diag(3, 2, 1) with g = 2 / min lambda_min(M^-1 W + W M^-1);
    over our trajectory's region both need less."""
    W = np.diag([3.0, 2.0, 1.0])
    expected = {
        "app3_a1": -_worst_over_box(lambda b, p: -np.linalg.eigvalsh(_M(b, p))[-1], ALL_ANGLES),
        "app3_a2": 2.0 / _worst_over_box(lambda b, p: np.linalg.eigvalsh(
            np.linalg.inv(_M(b, p)) @ W + W @ np.linalg.inv(_M(b, p)))[0], ALL_ANGLES)}
    for name, g in expected.items():
        report = design(name)
        paper = load(name).paper_values["design:g_min"]
        print(f"\n{name}: g_min = {report.g_min:.6g} over every joint angle (reference robot: "
              f"{g:.6g}; paper {paper.value}); over the trajectory's region "
              f"{report.regions[0]['g_min']:.6g}")
        assert report.g_min == pytest.approx(g, rel=1e-6)
        assert report.g_min == pytest.approx(paper.value, rel=paper.tolerance)
        assert report.feasible and report.margin >= 0  # the paper's gain, 7.963 / 4.515
        worst = report.worst_point["states"]
        assert abs(worst["beta2"]) < 1e-2 and abs(worst["beta3"]) < 1e-2  # the stretched arm
        assert report.worst_point["p"]["p1"] == 1.0
        assert report.regions[0]["name"] == "trajectory"
        assert report.regions[0]["g_min"] < 0.7 * report.g_min
        # the worst scan points were refined by the bounded optimiser, and it only helped
        assert report.refined
        for r in report.refined:
            assert r["margin_end"] <= r["margin_start"] + 1e-12 and r["evaluations"] > 0
            assert all(-PI <= v <= PI for k, v in r["end"]["states"].items() if k in ALL_ANGLES)
        assert min(r["margin_end"] for r in report.refined) == pytest.approx(report.margin)


def test_G_c_is_half_the_paper_value_over_its_box():
    """eq. 64 from the FMU, probed at the joint states of the paper's box: g = 1 / min
    lambda_min(J M^-1 J^T), against the robot reference; 43.994 is exactly twice it."""
    def lam(b, p):
        J = rr.jacobian(b, rr.DEFAULT_PARAMS)
        return np.linalg.eigvalsh(J @ np.linalg.inv(_M(b, p)) @ J.T)[0]

    expected = 1.0 / _worst_over_box(lam, PAPER_BOX)
    report = design("app3_a4")
    printed = load("app3_a4").paper_values["design:g_min"]
    print(f"\napp3_a4: g_min = {report.g_min:.6g} (reference robot {expected:.6g}); paper "
          f"{printed.value} = {printed.value / report.g_min:.5f} x ours")
    assert report.g_min == pytest.approx(expected, rel=1e-6)
    assert printed.verdict == "misprint"
    assert printed.value / report.g_min == pytest.approx(2.0, rel=1e-4)
    assert report.feasible and report.margin > 1.9  # 43.994 J^T: lambda_min about 4 >= 2
    worst = report.worst_point
    y = rr.pose(np.array([worst["states"][f"beta{i}"] for i in (1, 2, 3)]), rr.DEFAULT_PARAMS)
    assert worst["y"] == pytest.approx(y, abs=1e-12)  # the outputs at the worst states


def test_G_d_meets_eq2_for_no_gain_and_the_paper_value_is_twice_max_lambda_max_M():
    """eq. 65: no g > 0 over the paper's box; 15.516 = 2 max lambda_max(M) over that box, the
    reading of the [paper] entry's explanation (J M^-1 J^-1 taken as if symmetric)."""
    report = design("app3_a5")
    printed = load("app3_a5").paper_values["design:g_min"]
    assert report.g_min is None and report.feasible is False and report.margin < -100
    twice = 2.0 * -_worst_over_box(lambda b, p: -np.linalg.eigvalsh(_M(b, p))[-1], PAPER_BOX)
    print(f"\napp3_a5: no g; margin at 15.516 = {report.margin:.4g}; 2 max lambda_max(M) over "
          f"the box = {twice:.6g} (paper {printed.value})")
    assert printed.verdict == "misprint" and "2 max lambda_max(M)" in printed.explanation
    assert twice == pytest.approx(printed.value, rel=5e-5)
    # J M^-1 J^-1 is similar to M^-1 (positive eigenvalues) but its symmetric part is not
    b, p = np.array([0.3, -0.2618, -0.2618]), (1.0, 0.0)
    J = rr.jacobian(b, rr.DEFAULT_PARAMS)
    H = J @ np.linalg.inv(_M(b, p)) @ np.linalg.inv(J)
    assert np.linalg.eigvals(H).real.min() > 0 and np.linalg.eigvalsh(H + H.T)[0] < 0


# ----------------------------------------------------------------------- A1 ---

@functools.lru_cache(maxsize=1)
def a1_bounds():
    """Theorem 2 for law 68 from the FMU: eq. 51 over the payload box on a coarse grid that
    brackets rho1 and rho2 (the [design] table's a and g, form identity)."""
    s = load("app3_a1")
    d = s.design
    assert d.form == "identity"
    plant = fmu_plant(plant_fmu_path(s), s.plant)
    rho = [0.0, 0.04, 0.08, 0.12, 0.16, 1.0, 20.0, 50.0, 65.0, 80.0, 100.0]
    curve = majorant_curve(plant, d.g * np.eye(3), make_reference(s.reference, 3), d.a, rho,
                           tf=s.stop_time, n_samples=64, seed=d.seed)
    plant.close()
    return tracking_bounds(curve, refine=False)


def test_a1_error_below_theorem2_bound():
    bounds = a1_bounds()
    assert 0 < bounds.rho1 < bounds.rho2 < np.inf
    s = load("app3_a1")
    result = run_scenario(s, bounds={"theorem2.e": bounds.e_bound,
                                     "theorem2.de": bounds.de_bound})
    for check in result.checks:
        print(check.describe())
    e = max_norm(result.result, "pd.e")
    print(f"\nA1: rho1 = {bounds.rho1:.4g} (paper 0.0904), rho2 = {bounds.rho2:.4g} (78.26), "
          f"rho1/a = {bounds.e_bound:.4g} (0.00362), max|e| = {e:.4g} (0.00227), "
          f"t5 from rho2^- = {bounds.t5:.3g} s (paper 0.244 s from ||x0||_P = 20)")
    assert result.passed  # theorem2.e, theorem2.de and the stated 0.00362
    assert e < bounds.e_bound and e < 0.00362


def test_a1_bound_holds_at_every_payload_vertex():
    """The robust claim: the same bounds hold over the whole box (run_box, 4 vertices)."""
    bounds = a1_bounds()
    results = run_box(load("app3_a1"), {"theorem2.e": bounds.e_bound,
                                        "theorem2.de": bounds.de_bound}, workers=2)
    assert len(results) == 4
    worst = max(results, key=lambda r: r.checks[0].value)
    print(f"\nA1 box: worst max|e| = {worst.checks[0].value:.4g} at {worst.parameters}")
    assert all(r.passed and r.error is None for r in results)
    assert worst.parameters["p1"] == 1.0  # the full payload is the hardest to move


# ----------------------------------------------------------------------- A2 ---

def test_a2_tracks_in_the_joint_space():
    res = run("app3_a2").result
    e = max_norm(res, "pd.e")
    print(f"\nA2: max|e| = {e:.4g} (A1: {max_norm(run('app3_a1').result, 'pd.e'):.4g})")
    assert np.isfinite(e) and e < 0.005
    assert run("app3_a2").passed


# ----------------------------------------------------------------------- A3 ---

def test_a3_errors_for_a5_about_4_times_those_for_a10():
    """eq. 46: ||e|| ~ gamma_c / a^2. Computed with our reference: the max-norm ratio is
    about 3.2 and the per-joint ratios of joints 2, 3 about 3.9 (the paper: "approximately 4").
    The Bessel-filtered corners (omega_b = 10) put ddr pulses of about 1/omega_b = 0.1 s into
    w, as long as 1/a for a = 5: the quadratic law, stated "for sufficiently large a", is
    approached, not reached."""
    e10 = columns(run("app3_a3").result, "pd.e")
    e5 = columns(run("app3_a3_a5").result, "pd.e")
    ratio = np.linalg.norm(e5, axis=1).max() / np.linalg.norm(e10, axis=1).max()
    joints = np.abs(e5).max(0) / np.abs(e10).max(0)
    rms = np.sqrt((e5 ** 2).sum(1).mean() / (e10 ** 2).sum(1).mean())
    print(f"\nA3: max|e| ratio a=5/a=10 = {ratio:.3f}, per joint {np.round(joints, 3)}, "
          f"rms ratio {rms:.3f} (paper: about 4)")
    assert 3.0 < ratio < 4.5
    assert 2.0 < joints.min() and joints.max() < 4.5  # well above linear (2), near quadratic
    assert 3.5 < rms < 4.5
    assert run("app3_a3").passed and run("app3_a3_a5").passed


def test_a3_gravity_compensation_is_wired():
    """Law 70's "- u_g" is "+ ug": with e = de = 0 at t = 0 the torque is the holding torque."""
    res = run("app3_a3").result
    np.testing.assert_allclose(columns(res, "pd.u")[0], columns(res, "plant.ug")[0], atol=1e-9)
    assert np.abs(columns(res, "plant.ug")[0]).max() > 1.0


def test_a3_velocity_noise_keeps_the_error_bounded_and_larger():
    """Theorem 3 / Figure 25: dbeta measured with uniform noise in [-0.05, 0.05]."""
    noisy, clean = run("app3_a3_noise").result, run("app3_a3_a5").result
    n = columns(noisy, "measured.dy") - columns(noisy, "plant.dbeta")
    np.testing.assert_allclose(n, columns(noisy, "noise.n"), atol=1e-12)
    assert np.abs(n).max() <= 0.05 and np.abs(n).max() > 0.049  # the noise is there, in range
    assert abs(n.mean()) < 0.005
    e_noisy, e_clean = max_norm(noisy, "pd.e"), max_norm(clean, "pd.e")
    de_noisy, de_clean = max_norm(noisy, "pd.de"), max_norm(clean, "pd.de")
    print(f"\nA3 noise: max|e| = {e_noisy:.4g} (no noise {e_clean:.4g}), "
          f"max|de_measured| = {de_noisy:.4g} (no noise {de_clean:.4g})")
    assert np.isfinite(e_noisy) and e_noisy < 2 * e_clean  # bounded, Theorem 3
    assert e_noisy > e_clean and de_noisy > de_clean
    # the noise acts only through 2 a G n: the error is still far below the noise level
    assert e_noisy < 0.1 * 0.05
    assert run("app3_a3_noise").passed


# ------------------------------------------------------------------- A4, A5 ---

def _rows(res: np.ndarray, every: int) -> np.ndarray:
    return columns(res, "plant.beta")[::every]


def test_a4_a5_track_in_the_workspace():
    for name in ("app3_a4", "app3_a5"):
        result = run(name)
        e = max_norm(result.result, "pd.e")
        print(f"\n{name}: max|e_y| = {e:.4g}")
        assert result.passed and e < 0.005
        s = load(name)
        assert s.blocks["pd"]["compensation"] is True and s.design.form.startswith("jacobian")
        law = build_loop(s).blocks["pd"]  # the gain comes from [design]: g J^T or g J^-1
        assert law.schedule is not None and law.schedule.g == s.design.g


def test_a4_meets_condition_2_along_its_run_and_a5_does_not():
    """G_c = 43.994 J^T satisfies eq. 2 wherever the A4 run goes; G_d = 15.516 J^-1 fails it
    (lambda_min < 0) along the A5 run -- the design core found no g > 0 for G_d -- and still
    tracks: condition 2 is sufficient, not necessary."""
    g_c = load("app3_a4").design.g
    g_d = load("app3_a5").design.g
    lam_c = lambda_min_FG(_rows(run("app3_a4").result, 1000), lambda J: g_c * J.T)
    lam_d = lambda_min_FG(_rows(run("app3_a5").result, 1000), lambda J: g_d * np.linalg.inv(J))
    print(f"\nlambda_min along A4: {lam_c.min():.4g}, along A5: {lam_d.max():.4g} (max)")
    assert lam_c.min() >= 2.0
    assert lam_d.max() < 0.0


# ----------------------------------------------------------------------- A6 ---

def test_a6_constant_gain_meets_condition_2_in_the_eq67_neighbourhood():
    """G_e (eq. 66) on the neighbourhood I_r_beta of eq. 67 of our reference: a 3^3 grid of
    |beta_i - r_beta_i| <= 15, 15, 25 deg at 8 reference times, the 4 payload vertices."""
    s = load("app3_a6")
    G_e = s.design.g * np.array(s.design.G0)
    np.testing.assert_array_equal(build_loop(s).blocks["pd"].matrix, G_e)  # the law's is g G0
    r_beta = inverse_kinematics(make_reference(s.reference, 3)(np.linspace(0, s.stop_time, 8)).r)
    width = np.radians([15.0, 15.0, 25.0])
    grid = np.array(list(itertools.product((-1.0, 0.0, 1.0), repeat=3))) * width
    points = (r_beta[:, None, :] + grid[None]).reshape(-1, 3)
    lam = lambda_min_FG(points, lambda J: G_e)
    print(f"\nA6: min lambda_min(F G_e + G_e^T F^T) on I_r_beta = {lam.min():.4g} (needs >= 2)")
    assert lam.min() >= 2.0


def test_a6_stays_in_the_eq67_neighbourhood_with_a_small_error():
    result = run("app3_a6")
    res = result.result
    r_beta = inverse_kinematics(columns(res, "ref.r"))
    np.testing.assert_allclose(inverse_kinematics(columns(res, "plant.y")),
                               columns(res, "plant.beta"), atol=1e-9)
    deviation = np.degrees(np.abs(columns(res, "plant.beta") - r_beta).max(0))
    e = max_norm(res, "pd.e")
    print(f"\nA6: max|beta - r_beta| = {np.round(deviation, 4)} deg, max|e_y| = {e:.4g}")
    assert np.all(deviation <= [15.0, 15.0, 25.0])
    assert deviation.max() < 1.0  # deep inside I_r_beta
    assert e < 0.005 and result.passed


# ------------------------------------------------------------------- B1, B2 ---

def _impedance(name: str):
    s = load(name)
    table = s.blocks["impedance"]
    res = run(name).result
    t = res["time"]
    offset = columns(res, "plant.y") - columns(res, "ref.r")
    Fe = columns(res, "force.Fe")
    return s, float(table["Ka"]), float(table.get("Ke", 0.0)), res, t, offset, Fe


def _pulses(t: np.ndarray, Fe: np.ndarray):
    """(axis, level, first and last time at the level, end of the force) of each pulse."""
    out = []
    for i in range(3):
        level = Fe[:, i].max()
        on = np.flatnonzero(Fe[:, i] >= level - 1e-12)
        out.append((i, level, t[on[0]], t[on[-1]], t[np.flatnonzero(Fe[:, i] > 0)[-1]]))
    return out


def test_b1_follows_the_force_as_a_spring_damper():
    """eq. 75: while F_yi acts, y_i - r_yi settles towards F_yi / Ke; once it is removed, y
    returns to r_y; throughout, Ka d(y - r_y)/dt + Ke (y - r_y) ~= Fe."""
    s, Ka, Ke, res, t, offset, Fe = _impedance("app3_b1")
    assert Ke > 0
    pulses = _pulses(t, Fe)
    for k, (i, level, _, last, end) in enumerate(pulses):
        at = np.searchsorted(t, last)
        static = level / Ke
        others = [j for j in range(3) if j != i]
        print(f"\nB1 axis {i + 1}: offset {offset[at, i]:.4g} at t = {last:.3g} "
              f"(Fe/Ke = {static:.4g})")
        assert 0.85 * static < offset[at, i] < 1.02 * static
        assert np.abs(offset[at, others]).max() < 0.1 * static
        back = np.searchsorted(t, pulses[k + 1][2] - 0.1 - 1e-9) if k < 2 else len(t) - 1
        assert end + 1.0 < t[back]
        assert np.abs(offset[back]).max() < 0.1 * static  # returned to r_y
    settled = t >= 0.4  # after the gravity sag at the start (law 73 has no compensation)
    residual = Ka * columns(res, "plant.dy") + Ke * offset - Fe
    print(f"B1: spring-damper residual {np.abs(residual[settled]).max():.4g} N "
          f"(|Fe| <= {Fe.max():.3g})")
    assert np.abs(residual[settled]).max() < 0.1 * np.abs(Fe).max()
    assert run("app3_b1").passed


def test_b2_follows_the_force_as_a_damper():
    """eq. 76: y_i - r_yi grows by the impulse of F_yi over Ka and stays there."""
    s, Ka, Ke, res, t, offset, Fe = _impedance("app3_b2")
    assert Ke == 0.0
    steps = 0.5 * (Fe[1:] + Fe[:-1]) * np.diff(t)[:, None]  # trapezoidal rule
    impulse = np.concatenate([np.zeros((1, 3)), np.cumsum(steps, axis=0)])
    expected = impulse / Ka
    start = offset[np.searchsorted(t, 0.4)]  # the gravity sag of law 73, before any force
    for i, level, first, last, end in _pulses(t, Fe):
        after = np.searchsorted(t, end + 0.4)
        moved = offset[after, i] - start[i]
        print(f"\nB2 axis {i + 1}: moved {moved:.4g} (impulse / Ka = {expected[-1, i]:.4g})")
        assert moved == pytest.approx(expected[-1, i], rel=0.05)
    final = offset[-1] - start
    np.testing.assert_allclose(final, expected[-1], rtol=0.05)  # stays displaced
    settled = t >= 0.4
    residual = Ka * columns(res, "plant.dy") - Fe
    print(f"B2: damper residual {np.abs(residual[settled]).max():.4g} N")
    assert np.abs(residual[settled]).max() < 0.1 * np.abs(Fe).max()
    assert run("app3_b2").passed
