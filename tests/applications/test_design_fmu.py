"""Application 3's gains computed from the Planar3Robot FMU by probing F = M^-1 (eqs. 62-63).

The extremum of lambda_max(M) over the configurations is at beta2 = beta3 = 0 (the arm
stretched out), found here by sampling beta2, beta3 over [-pi, pi] at the 4 payload vertices
and refining the worst sample locally.
"""

from __future__ import annotations

import numpy as np
import pytest

from fmi_pd.design import diagonal_form, identity_form, state_region, synthesize_gain
from fmi_pd.plant.fmu_plant import fmu_plant
from fmi_pd.plant.mapping import mapping_from_table

ALL_CONFIGURATIONS = state_region(3, y=[(0.0, 0.0), (-np.pi, np.pi), (-np.pi, np.pi)])


@pytest.fixture(scope="module")
def robot(plant_fmus):
    mapping = mapping_from_table({
        "fmu": "Planar3Robot", "u": ["u1", "u2", "u3"], "y": ["beta1", "beta2", "beta3"],
        "dy": ["dbeta1", "dbeta2", "dbeta3"], "uncertain": {"p1": [0.0, 1.0], "p2": [0.0, 0.1]}})
    plant = fmu_plant(plant_fmus["Planar3Robot"], mapping)
    yield plant
    plant.close()


def test_g_a_from_the_fmu(robot):
    design = synthesize_gain(robot, identity_form(3), ALL_CONFIGURATIONS,
                             structure="vertex", n_samples=400)
    assert design.feasible and design.guarantee == "sampled"
    assert round(design.g_min, 3) == 7.963  # eq. 62
    worst = design.argmin_point
    assert np.allclose(worst.y[1:], 0.0, atol=1e-3)
    assert (worst.p["p1"], worst.p["p2"]) == (1.0, 0.1)


def test_g_b_from_the_fmu(robot):
    design = synthesize_gain(robot, diagonal_form([3, 2, 1]), ALL_CONFIGURATIONS,
                             structure="vertex", n_samples=400)
    assert round(design.g_min, 3) == 4.515  # eq. 63
    assert (design.argmin_point.p["p1"], design.argmin_point.p["p2"]) == (1.0, 0.0)  # p2 = 0, not its maximum
