"""The virtual impedances of eqs. 75 and 76 (``fmi_pd.blocks.impedance``)."""

from __future__ import annotations

import numpy as np

from fmi_pd.blocks import Constant, Impedance
from fmi_pd.sim import Loop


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
