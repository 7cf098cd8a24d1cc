"""The appendix's baseline controllers (``fmi_pd.blocks.baselines``) failing where the paper
says they fail, and the PD law with PWM doing better."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmi_pd.blocks import (
    PWM,
    Constant,
    Expression,
    FeedbackLinearizationLaw,
    InverseDynamicsPID,
    OneStepMPC,
    PDLaw,
    SignLaw,
)
from fmi_pd.build import builtin_fmu
from fmi_pd.sim import FMUBlock, Loop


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
