"""The equation-solving and kinematic-inversion schemes of Figures 5 and 8
(``fmi_pd.blocks.schemes``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmi_pd.blocks import Constant, Expression, InversionScheme
from fmi_pd.build import builtin_fmu
from fmi_pd.sim import FMUBlock, Loop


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
