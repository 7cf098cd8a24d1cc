"""The control laws (``fmi_pd.blocks.pd``): the PD law of eq. 18 and its gain forms, model
compensation, the linearizing law of eq. 47, the workspace PD law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmi_pd.blocks import (
    Constant,
    Expression,
    FunctionGain,
    JacobianInverseGain,
    JacobianTransposeGain,
    LinearizingLaw,
    ModelCompensation,
    PDLaw,
)
from fmi_pd.build import builtin_fmu, builtin_models
from fmi_pd.sim import FMUBlock, Loop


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


@pytest.mark.parametrize("m", [1, 3, 9, 10, 31])
def test_the_jacobian_input_names_are_distinct_for_every_m(m):
    """``J{i}{j}`` up to m = 9; from 10 on ``J{i}_{j}`` (``J1`` + ``11`` = ``J11`` + ``1``)."""
    from fmi_pd.blocks.pd import jacobian_names

    names = jacobian_names(m)
    assert len(names) == len(set(names)) == m * m
    assert names[:2] == (["J11", "J12"] if m < 10 else ["J1_1", "J1_2"])[: len(names[:2])]
