"""The blocks: references, PD law forms, PWM, noise, holds, real derivative, baselines."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from fmi_pd.blocks import (
    PWM,
    Constant,
    Expression,
    FeedbackLinearizationLaw,
    FunctionGain,
    Impedance,
    InverseDynamicsPID,
    InversionScheme,
    JacobianInverseGain,
    JacobianTransposeGain,
    LinearizingLaw,
    ModelCompensation,
    OneStepMPC,
    PDLaw,
    PiecewiseLinear,
    RealDerivative,
    ReferenceFilter,
    ReferenceSignal,
    SignLaw,
    Sum,
    UniformNoise,
    ZeroOrderHold,
)
from fmi_pd.sim import FMUBlock, Loop
from fmi_pd.errors import InputError
from fmi_pd.build import builtin_fmu, builtin_models


def bessel3(omega_b: float) -> tuple[float, float, float]:
    """(f1, f2, f3) of eq. 19 for a third-order Bessel filter (MATLAB besself's normalisation)."""
    _, den = signal.bessel(3, omega_b, analog=True, norm="phase")
    den = den / den[0]
    return den[3], den[2], den[1]


# ---------------------------------------------------------------------- references --

def test_reference_filter_matches_lsim_and_remark_1_delay():
    times, values = [0.0, 1.0, 3.0, 8.0, 10.0, 20.0], [0.0, 0.0, 2.0, 2.0, -1.0, -1.0]
    coefficients = bessel3(3.0)
    loop = Loop(step=1e-3)
    loop.add("rt", PiecewiseLinear(times, values, name="r_tilde"))
    loop.add("ref", ReferenceFilter(coefficients))
    loop.connect("rt.r_tilde", "ref.r_tilde")
    result = loop.run(20.0)
    t = result["time"]
    f1, f2, f3 = coefficients
    system = signal.lti([f1], [1.0, f3, f2, f1])
    _, r, _ = signal.lsim(system, np.interp(t, times, values), t)
    _, dr, _ = signal.lsim(signal.lti([f1, 0.0], [1.0, f3, f2, f1]), np.interp(t, times, values), t)
    assert np.abs(result["ref.r"] - r).max() < 1e-6
    assert np.abs(result["ref.dr"] - dr).max() < 1e-5
    # Remark 1: r(t) ~= r_tilde(t - t_r), t_r = 3 pi / (4 omega_b): on a ramp the filter lags
    # by its low-frequency group delay f2 / f1, within 5 % of t_r
    t_r, lag = 3 * math.pi / (4 * 3.0), f2 / f1
    assert abs(lag - t_r) < 0.05 * t_r
    ramp = (t > 2.7) & (t < 3.0)
    assert np.abs(result["ref.r"][ramp] - np.interp(t[ramp] - lag, times, values)).max() < 5e-3
    assert abs(result["ref.r"][-1] + 1.0) < 1e-4 and abs(result["ref.ddr"]).max() < 20


def test_reference_filter_rejects_unstable_coefficients():
    with pytest.raises(InputError, match="stable"):
        ReferenceFilter((1.0, 1.0, 0.5))


def test_reference_signal_takes_any_r_dr_ddr_callable():
    block = ReferenceSignal(lambda t: (np.array([t, 2 * t]), np.array([1.0, 2.0]),
                                       np.zeros(2)), m=2)
    assert block.output_names == ("r1", "r2", "dr1", "dr2", "ddr1", "ddr2")
    assert block.outputs(3.0, (), ()) == [3.0, 6.0, 1.0, 2.0, 0.0, 0.0]


# --------------------------------------------------------------------------- PD law --

def test_pd_law_gain_forms():
    J = np.array([[1.0, 2.0, 0.5], [0.0, 1.0, 3.0], [1.0, 1.0, 1.0]])
    e, de = np.array([0.1, -0.2, 0.3]), np.array([1.0, 0.0, -1.0])
    a = 5.0
    v = 2 * a * a * e + 2 * a * de
    inputs = [*e, *de, 0, 0, 0, 0, 0, 0]  # r = e, dr = de, y = dy = 0
    matrix = np.diag([3.0, 2.0, 1.0]) * 4.515  # eq. 63
    u = PDLaw(a, matrix).outputs(0.0, (), inputs)[:3]
    np.testing.assert_allclose(u, matrix @ v)
    law = PDLaw(a, JacobianTransposeGain(43.994))  # eq. 64
    assert law.input_names[12:] == tuple(f"J{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
    np.testing.assert_allclose(law.outputs(0.0, (), [*inputs, *J.ravel()])[:3], 43.994 * J.T @ v)
    law = PDLaw(a, JacobianInverseGain(15.516), compensation=True)  # eq. 65 with u_c
    ug = [1.0, 2.0, 3.0]
    np.testing.assert_allclose(law.outputs(0.0, (), [*inputs, *J.ravel(), *ug])[:3],
                               15.516 * np.linalg.solve(J, v) + ug)
    assert PDLaw(a, 3.0, m=3).outputs(0.0, (), inputs)[3:] == [*e, *de]


def test_gain_function_and_nominal_model_compensation():
    """u = G (2 a^2 e + 2 a de) + F^+ (ddr - f) on the AGV: the compensation removes w (eq. 22)."""
    def run(compensated: bool) -> float:
        loop = Loop(step=1e-3)
        loop.add("plant", FMUBlock(builtin_fmu("AGV"), "ME", start={"dy": 1.0}))
        loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t), -math.sin(t)),
                                   ["r", "dr", "ddr"]))
        gain = FunctionGain(lambda t, z: [[1.0 + 0.5 * math.cos(z[0])]], ["q"], (1, 1))
        loop.add("pd", PDLaw(3.0, gain, compensation=compensated))
        loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy", "plant.y"],
                     ["pd.r", "pd.dr", "pd.y", "pd.dy", "pd.q"])
        if compensated:
            loop.add("uc", ModelCompensation([[1.0]], lambda t, y, dy: -dy - 5.0 * np.sin(y)))
            loop.connect(["ref.ddr", "plant.y", "plant.dy"], ["uc.ddr", "uc.y", "uc.dy"])
            loop.connect("uc.uc", "pd.uc")
        loop.connect("pd.u", "plant.u")
        return float(np.abs(loop.run(5.0)["pd.e"]).max())

    plain, compensated = run(False), run(True)
    assert compensated < 1e-9 < 1e-3 < plain


def test_linearizing_law_gives_the_error_dynamics_of_eq_48():
    """The AGV with its exact model: e'' + 2 a e' + 2 a^2 e = 0 from e = 0 stays at 0."""
    M, K, g0 = 1.0, 1.0, 5.0
    loop = Loop(step=1e-3)
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), "ME", start={"dy": 1.0}))  # e(0) = de(0) = 0
    loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t), -math.sin(t)),
                               ["r", "dr", "ddr"]))
    loop.add("law", LinearizingLaw(5.0, [[1.0 / M]], lambda t, y, dy: -K * dy - g0 * np.sin(y)))
    loop.connect(["ref.r", "ref.dr", "ref.ddr", "plant.y", "plant.dy"],
                 ["law.r", "law.dr", "law.ddr", "law.y", "law.dy"])
    loop.connect("law.u", "plant.u")
    result = loop.run(5.0)
    assert np.abs(result["law.e"]).max() < 1e-9


@pytest.mark.skipif("Planar3Robot" not in builtin_models(), reason="no robot plant yet")
def test_workspace_pd_with_jacobian_transpose_and_gravity_compensation():
    """Law 71 on the robot FMU: G = 43.994 J^T(beta) from the FMU's Jacobian, u_c = ug."""
    loop = Loop(step=1e-3)
    robot = loop.add("robot", FMUBlock(builtin_fmu("Planar3Robot"), "ME"))
    y0 = loop.run(0.0)  # the initial pose
    target = [y0["robot.y1"][0] + 0.05, y0["robot.y2"][0] - 0.05, y0["robot.y3"][0]]
    loop.add("ref", Constant([*target, 0.0, 0.0, 0.0], ["r1", "r2", "r3", "dr1", "dr2", "dr3"]))
    loop.add("pd", PDLaw(5.0, JacobianTransposeGain(43.994), compensation=True))
    names = [f"{v}{i}" for v in ("r", "dr") for i in (1, 2, 3)]
    loop.connect([f"ref.{n}" for n in names], [f"pd.{n}" for n in names])
    loop.connect([f"robot.{v}{i}" for v in ("y", "dy") for i in (1, 2, 3)],
                 [f"pd.{v}{i}" for v in ("y", "dy") for i in (1, 2, 3)])
    jac = [f"J{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    loop.connect([f"robot.{n}" for n in jac], [f"pd.{n}" for n in jac])
    loop.connect([f"robot.ug{i}" for i in (1, 2, 3)], [f"pd.uc{i}" for i in (1, 2, 3)])
    loop.connect([f"pd.u{i}" for i in (1, 2, 3)], [f"robot.u{i}" for i in (1, 2, 3)])
    assert robot.feedthrough_inputs() == frozenset()
    result = loop.run(3.0)
    error = np.abs([result[f"pd.e{i}"] for i in (1, 2, 3)])
    assert error[:, 0].max() == pytest.approx(0.05) and error[:, -1].max() < 1e-3


# ---------------------------------------------------------------- PWM, holds, noise --

def test_pwm_period_mean_equals_the_held_input():
    h, period, u_max = 1e-3, 0.02, 10.0
    loop = Loop(step=h)
    loop.add("u", Expression(lambda t: 12.0 * math.sin(3.0 * t), ["u"]))
    loop.add("pwm", PWM(period, u_max))
    loop.connect("u.u", "pwm.u")
    result = loop.run(2.0)
    k = round(period / h)
    y = result["pwm.y"][:-1].reshape(-1, k)
    held = result["u.u"][:-1:k]
    np.testing.assert_allclose(y.mean(axis=1), np.clip(held, -u_max, u_max), atol=1e-12)
    assert np.all(np.abs(y) <= u_max) and np.isin(y, [-u_max, u_max]).mean() > 0.9
    # quantized switching: two levels only, mean within one step's worth
    loop.blocks["pwm"].quantize = True
    y = loop.run(2.0)["pwm.y"][:-1].reshape(-1, k)
    assert np.all(np.isin(y, [-u_max, u_max]))
    assert np.abs(y.mean(axis=1) - np.clip(held, -u_max, u_max)).max() <= 2 * u_max / k + 1e-12


def test_pwm_period_must_be_a_multiple_of_the_step():
    loop = Loop(step=1e-3)
    loop.add("u", Constant(1.0, ["u"]))
    loop.add("pwm", PWM(0.0105, 10.0))
    loop.connect("u.u", "pwm.u")
    with pytest.raises(InputError, match="PWM: period"):
        loop.run(0.1)


def _noise_loop(seed: int, T: float | None = None) -> Loop:
    loop = Loop(step=1e-3)
    loop.add("v", Expression(lambda t: math.cos(t), ["v"]))
    loop.add("noise", UniformNoise(0.05, seed=seed, sample_time=T))
    loop.add("sensor", Sum({"v": 1.0, "n": 1.0}))
    loop.connect(["v.v", "noise.n"], ["sensor.v", "sensor.n"])
    return loop


def test_noise_is_reproducible_by_seed_and_bounded():
    a, b = _noise_loop(7).run(1.0), _noise_loop(7).run(1.0)
    assert np.array_equal(a["sensor.y"], b["sensor.y"])
    loop = _noise_loop(7)
    assert np.array_equal(loop.run(1.0), loop.run(1.0))  # a rerun restarts the sequence
    c = _noise_loop(8).run(1.0)
    assert not np.array_equal(a["noise.n"], c["noise.n"])
    n = a["noise.n"]
    assert np.abs(n).max() <= 0.05 and np.abs(n).max() > 0.045 and abs(n.mean()) < 0.005
    np.testing.assert_allclose(a["sensor.y"], np.cos(a["time"]) + n, atol=1e-15)
    held = _noise_loop(7, T=0.01).run(1.0)["noise.n"]
    assert np.all(held[:10] == held[0]) and held[10] != held[0]


def test_zero_order_hold():
    loop = Loop(step=0.01)
    loop.add("clock", Expression(lambda t: t, ["t"]))
    loop.add("zoh", ZeroOrderHold(0.1))
    loop.connect("clock.t", "zoh.u")
    result = loop.run(1.0)
    np.testing.assert_allclose(result["zoh.y"], np.floor(result["time"] / 0.1 + 1e-9) * 0.1,
                               atol=1e-12)


def test_real_derivative_of_remark_12():
    tau = 1e-3
    loop = Loop(step=1e-4)
    loop.add("x", Expression(lambda t: math.sin(t), ["x"]))
    loop.add("d", RealDerivative(tau))
    loop.connect("x.x", "d.u")
    result = loop.run(2.0)
    late = result["time"] > 20 * tau
    assert np.abs(result["d.y"][late] - np.cos(result["time"][late])).max() < 2 * tau


# ---------------------------------------------------------------------- baselines --

def _agv_loop(law, *, K: float = 1.0, M: float = 1.0, g0: float = 0.0, y0: float = 0.0,
              h: float = 1e-2, reference=None, kind: str = "ME") -> Loop:
    loop = Loop(step=h)
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), kind,
                               start={"K": K, "M": M, "g0": g0, "y": y0}))
    ref = reference or (lambda t: (math.sin(t), math.cos(t), -math.sin(t)))
    loop.add("ref", Expression(ref, ["r", "dr", "ddr"]))
    loop.add("law", law)
    for port in law.input_names:
        loop.connect(f"{'plant' if port in ('y', 'dy') else 'ref'}.{port}", f"law.{port}")
    loop.connect("law.u", "plant.u")
    return loop


def test_a1_inverse_dynamics_pid_unstable_for_small_friction():
    """Eq. A5: e''' + K e'' + 2 e' + 2 e = ..., stable iff K > 1 (Example A1)."""
    bounded = _agv_loop(InverseDynamicsPID(), K=2.0).run(40.0)
    assert np.abs(bounded["law.e"]).max() < 1.0
    diverging = _agv_loop(InverseDynamicsPID(), K=0.5).run(40.0)
    e = np.abs(diverging["law.e"])
    assert e[-400:].max() > 20 * e[:400].max()


def test_a2_feedback_linearization_unstable_for_small_mass():
    """Eq. A8 at r = 0: stiffness 5 M - 4 < 0 for M < 4/5 (Example A2)."""
    def rest(t):
        return (0.0, 0.0, 0.0)

    for M, stays in ((1.2, True), (0.6, False)):
        y = _agv_loop(FeedbackLinearizationLaw(), M=M, g0=5.0, y0=0.1, reference=rest) \
            .run(20.0)["plant.y"]
        assert (abs(y[-1]) < 1e-3) == stays, (M, y[-1])


def test_a4_one_step_mpc_respects_bounds_and_minimizes():
    reference = math.sin
    law = OneStepMPC(0.1, reference)
    loop = Loop(step=1e-2)
    loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS", start={"g0": 0.0, "y": 0.5}))
    loop.add("d", Constant(1.0, ["d"]))
    loop.add("mpc", law)
    loop.connect(["plant.y", "plant.dy", "d.d"], ["mpc.y", "mpc.dy", "plant.d"])
    loop.connect("mpc.u", "plant.u")
    result = loop.run(20.0)
    u = result["mpc.u"]
    assert np.abs(u).max() <= 5.0 and np.all(u[:-1].reshape(-1, 10) == u[:-1:10, None])
    # the closed form is the bounded minimizer of e_{k+1}^2 (eq. A23)
    x = np.array([0.3, -0.2])
    grid = np.linspace(-5, 5, 200001)
    cost = (reference(0.1) - (law.CAd @ x + law.CBd * grid)) ** 2
    assert law.outputs(0.0, (), tuple(x))[0] == pytest.approx(grid[cost.argmin()], abs=1e-4)


def test_a5_sign_law_chatters_and_a6_pd_with_pwm_tracks_better():
    """Examples A5/A6 with T = 0.1: the sign law's ZOH against the PD law of A28 through PWM."""
    def run(law, pwm: bool):
        loop = Loop(step=1e-3)
        loop.add("plant", FMUBlock(builtin_fmu("AGV"), "CS"))  # eq. A25, M = K = 1
        loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
        loop.add("d", Expression(lambda t: 0.5 * math.sin(2 * t), ["d"]))
        loop.add("law", law)
        loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"],
                     ["law.r", "law.dr", "law.y", "law.dy"])
        loop.connect("d.d", "plant.d")
        if pwm:
            loop.add("pwm", PWM(0.1, 10.0))
            loop.connect(["law.u", "pwm.y"], ["pwm.u", "plant.u"])
        else:
            loop.connect("law.u", "plant.u")
        result = loop.run(20.0)
        late = result["time"] > 5.0
        return np.abs(result["law.e"][late]).max(), np.abs(result["law.de"][late]).max()

    sign = run(SignLaw(10.0, sample_time=0.1), pwm=False)
    pd = run(PDLaw(a=math.sqrt(50.0), G=3.0 * 10 / (2 * math.sqrt(50.0))), pwm=True)
    assert pd[0] < sign[0] and pd[1] < sign[1], (pd, sign)


# ------------------------------------------------------ schemes of Figures 5, 8; impedance --

ROOT = np.array([0.606871998469, 5.931278656229])  # the BJT's working point (Table 1)


@pytest.mark.parametrize("v0", [(0.0, 0.0), (0.5, 5.0), (1.0, 10.0)])
def test_figure_5_scheme_solves_the_bjt_equations(v0):
    """Application 1: c(v) = 0 by the scheme of Figure 5 (eq. 17), a = 30, 1.2 s, from Table 1's v0.

    J comes from the FMU's directional derivatives (instead of eq. 56's differences).
    """
    loop = Loop(step=1e-3)
    loop.add("bjt", FMUBlock(builtin_fmu("BJTBias"), "ME", jacobian=(["c1", "c2"], ["v1", "v2"])))
    loop.add("zero", Constant([0.0] * 4, ["r1", "r2", "dr1", "dr2"]))
    loop.add("scheme", InversionScheme(30.0, v0))
    ports = ["r1", "r2", "dr1", "dr2"]
    loop.connect([f"zero.{p}" for p in ports], [f"scheme.{p}" for p in ports])
    ports = ["c1", "c2", "J11", "J12", "J21", "J22"]
    loop.connect([f"bjt.{p}" for p in ports], [f"scheme.{p}" for p in ports])
    loop.connect(["scheme.q1", "scheme.q2"], ["bjt.v1", "bjt.v2"])
    result = loop.run(1.2)
    v = np.array([result["scheme.q1"][-1], result["scheme.q2"][-1]])
    np.testing.assert_allclose(v, ROOT, rtol=1e-8)  # at least 7 significant digits
    assert abs(result["bjt.c1"][-1]) < 1e-6 and abs(result["bjt.c2"][-1]) < 1e-6


def test_impedances_of_eqs_75_and_76():
    loop = Loop(step=1e-3)
    loop.add("force", Constant([5.0, 0.0, -2.5], ["Fe1", "Fe2", "Fe3"]))
    loop.add("spring", Impedance(Ka=2.5, Ke=5.0))  # B1
    loop.add("damper", Impedance(Ka=2.5))  # B2
    ports = ["Fe1", "Fe2", "Fe3"]
    loop.connect([f"force.{p}" for p in ports], [f"spring.{p}" for p in ports])
    loop.connect([f"force.{p}" for p in ports], [f"damper.{p}" for p in ports])
    result = loop.run(5.0)
    t = result["time"]
    # spring-damper: delta = Ke^-1 Fe (1 - exp(-Ke t / Ka)); damper: delta = Ka^-1 Fe t
    np.testing.assert_allclose(result["spring.delta1"], 1.0 * (1 - np.exp(-2.0 * t)), atol=1e-10)
    np.testing.assert_allclose(result["spring.ddelta3"], -1.0 * np.exp(-2.0 * t), atol=1e-10)
    np.testing.assert_allclose(result["damper.delta1"], 2.0 * t, atol=1e-10)
    assert np.all(result["damper.ddelta3"] == -1.0)


def test_figure_8_scheme_inverts_the_planar_kinematics():
    """Application 2: beta(t) = c^{-1}(r(t)) by the scheme of Figure 8 on the kinematics FMU."""
    beta0 = [math.pi / 3, -math.pi / 2, -math.pi / 4]
    kinematics = FMUBlock(builtin_fmu("Planar3Kinematics"), "ME")
    probe = Loop(step=0.01)
    probe.add("beta", Constant(beta0, ["b1", "b2", "b3"]))
    probe.add("kin", kinematics)
    probe.connect(["beta.b1", "beta.b2", "beta.b3"], ["kin.beta1", "kin.beta2", "kin.beta3"])
    at_beta0 = probe.run(0.0)
    y0 = [at_beta0[f"kin.y{i}"][0] for i in (1, 2, 3)]
    J0 = np.array([[at_beta0[f"kin.J{i}{j}"][0] for j in (1, 2, 3)] for i in (1, 2, 3)])

    w = 2 * math.pi / 10

    def reference(t):
        s, c = 0.1 * math.sin(w * t), 0.1 * w * math.cos(w * t)
        return (y0[0] + s, y0[1] - s, y0[2] + s, c, -c, c)

    loop = Loop(step=0.01)  # the paper's ode4 step
    loop.add("ref", Expression(reference, ["r1", "r2", "r3", "dr1", "dr2", "dr3"]))
    loop.add("kin", kinematics)
    dbeta0 = np.linalg.solve(J0, reference(0.0)[3:])  # the paper's J^{-1}(beta0) dy0
    loop.add("scheme", InversionScheme(10.0, beta0, dbeta0))
    ports = ["r1", "r2", "r3", "dr1", "dr2", "dr3"]
    loop.connect([f"ref.{p}" for p in ports], [f"scheme.{p}" for p in ports])
    jac = [f"J{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    loop.connect([f"kin.y{i}" for i in (1, 2, 3)] + [f"kin.{p}" for p in jac],
                 [f"scheme.c{i}" for i in (1, 2, 3)] + [f"scheme.{p}" for p in jac])
    loop.connect([f"scheme.q{i}" for i in (1, 2, 3)], [f"kin.beta{i}" for i in (1, 2, 3)])
    result = loop.run(10.0)
    eps = np.array([result[f"ref.r{i}"] - result[f"kin.y{i}"] for i in (1, 2, 3)])
    assert np.abs(eps).max() < 2e-4  # ~ |ddr| / (2 a^2): the error of eq. 46
