"""Probing F and f of eq. 1 from Model Exchange FMUs (``fmi_pd.plant.fmu_plant``), against
independent models; the AGV and ScalarTV probes for both FMI versions (ids ``fmi2``, ``fmi3``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from fmi_pd.fmi import set_extraction_root
from fmi_pd.design.boxes import parameter_box
from fmi_pd.plant.fmu_plant import fmu_plant
from fmi_pd.errors import InputError
from fmi_pd.plant.mapping import mapping_from_table
from helpers.paths import THIRD_PARTY
from helpers.robot_reference import (
    DEFAULT_PARAMS,
    coriolis_torques,
    gravity_torques,
    inertia_matrix,
    jacobian,
    pose,
)

AGV_MAPPING = {"fmu": "AGV", "u": ["u"], "d": ["d"], "y": ["y"], "dy": ["dy"],
               "uncertain": {"M": [0.5, 1.5], "K": [0.5, 3.5]}}


def _agv_points(n: int = 8):
    """Random (t, y, dy, d, p) of the AGV, p = (M, K) in its box."""
    rng = np.random.default_rng(5)
    t, y, dy = rng.uniform(0, 5, n), rng.uniform(-2, 2, (n, 1)), rng.uniform(-2, 2, (n, 1))
    d, p = rng.uniform(-1, 1, (n, 1)), rng.uniform([0.5, 0.5], [1.5, 3.5], (n, 2))
    return t, y, dy, d, p


def test_agv_probe_is_exact(fmus, fmi_version):
    plant = fmu_plant(fmus["AGV"], mapping_from_table(AGV_MAPPING),
                      disturbance=parameter_box({"d": (-1, 1)}))
    assert plant._directional  # providesDirectionalDerivatives, which fmpy drops for FMI 3.0
    p = np.array([1.2, 2.0])
    F = plant.F(0.0, np.array([0.3]), np.array([-0.4]), p)
    f = plant.f(0.0, np.array([0.3]), np.array([-0.4]), np.array([0.5]), p)
    assert F == pytest.approx(np.array([[1 / 1.2]]), rel=1e-9)
    assert f == pytest.approx([(0.5 - 2.0 * -0.4 - 1.2 * 5.0 * math.sin(0.3)) / 1.2], rel=1e-12)
    # batched, at random points of the box
    t, y, dy, d, p = _agv_points()
    F, f = plant.F_many(t, y, dy, p), plant.f_many(t, y, dy, d, p)
    np.testing.assert_allclose(F[:, 0, 0], 1.0 / p[:, 0], rtol=1e-9)  # eq. A6: F = 1 / M
    np.testing.assert_allclose(
        f[:, 0], (d[:, 0] - p[:, 1] * dy[:, 0] - p[:, 0] * 5.0 * np.sin(y[:, 0])) / p[:, 0],
        rtol=1e-12, atol=1e-14)
    plant.close()


def test_robot_probe_matches_the_independent_dynamics(plant_fmus):
    mapping = mapping_from_table({
        "fmu": "Planar3Robot", "u": ["u1", "u2", "u3"], "y": ["beta1", "beta2", "beta3"],
        "dy": ["dbeta1", "dbeta2", "dbeta3"], "uncertain": {"p1": [0.0, 1.0], "p2": [0.0, 0.1]}})
    plant = fmu_plant(plant_fmus["Planar3Robot"], mapping)
    rng = np.random.default_rng(3)
    for p in plant.box.vertices():
        params = {**DEFAULT_PARAMS, "p1": p[0], "p2": p[1]}
        beta, dbeta = rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3)
        M = inertia_matrix(beta, params)
        drift = -(coriolis_torques(beta, dbeta, params)
                  + np.array([params[f"K_a{i}"] for i in (1, 2, 3)]) * dbeta
                  + gravity_torques(beta, params))
        assert plant.F(0.0, beta, dbeta, p) == pytest.approx(np.linalg.inv(M), rel=1e-7, abs=1e-9)
        assert plant.f(0.0, beta, dbeta, np.zeros(0), p) == pytest.approx(
            np.linalg.solve(M, drift), rel=1e-9, abs=1e-10)
    plant.close()


def test_workspace_probe_finds_the_states_by_newton(plant_fmus):
    """y, dy are the pose and its rate (outputs, not states): Newton finds the joint states,
    F = J M^-1, the Jacobian outputs are J(beta) there, and the gravity compensation adds
    F ug (ug: the FMU's holding torques)."""
    J_NAMES = tuple(f"J{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
    table = {"fmu": "Planar3Robot", "u": ["u1", "u2", "u3"], "y": ["y1", "y2", "y3"],
             "dy": ["dy1", "dy2", "dy3"], "uncertain": {"p1": [0.0, 1.0], "p2": [0.0, 0.1]}}
    plant = fmu_plant(plant_fmus["Planar3Robot"], mapping_from_table(table))
    compensated = fmu_plant(plant_fmus["Planar3Robot"], mapping_from_table(table),
                            compensation=("ug1", "ug2", "ug3"))
    assert not plant._direct and plant._directional
    rng = np.random.default_rng(7)
    start = np.array([np.pi / 3, -np.pi / 2, -np.pi / 4])  # the FMU's start pose
    for p in [*plant.box.vertices(), plant.box.center]:
        params = {**DEFAULT_PARAMS, "p1": p[0], "p2": p[1]}
        beta, dbeta = start + rng.uniform(-0.2, 0.2, 3), rng.uniform(-1, 1, 3)
        J = jacobian(beta, params)
        y, dy = pose(beta, params), J @ dbeta
        F = plant.F(0.0, y, dy, p)
        assert F == pytest.approx(J @ np.linalg.inv(inertia_matrix(beta, params)),
                                  rel=1e-7, abs=1e-9)
        assert plant.outputs_at(0.0, y, dy, p, J_NAMES).reshape(3, 3) == pytest.approx(
            J, rel=1e-10, abs=1e-12)
        f = plant.f(0.0, y, dy, np.zeros(0), p)
        assert compensated.f(0.0, y, dy, np.zeros(0), p) == pytest.approx(
            f + F @ gravity_torques(beta, params), rel=1e-7, abs=1e-9)
    plant.close()
    compensated.close()


def test_instances_are_pooled_and_reconfigured(plant_fmus):
    """Pointwise: more parameter points than the pool holds: the least recently used instance
    is reset with new parameters, and gives what a fresh one gives."""
    mapping = mapping_from_table({"fmu": "AGV", "u": ["u"], "d": ["d"], "y": ["y"], "dy": ["dy"],
                                  "uncertain": {"M": [0.5, 1.5], "K": [0.5, 3.5]}})
    disturbance = parameter_box({"d": (-1, 1)})
    plant = fmu_plant(plant_fmus["AGV"], mapping, disturbance=disturbance, probing="pointwise")
    points = np.column_stack([np.linspace(0.5, 1.5, 40), np.linspace(3.5, 0.5, 40)])
    y, dy, d = np.array([0.3]), np.array([-0.4]), np.array([0.2])
    first = [plant.f(0.0, y, dy, d, p) for p in points]
    assert 0 < len(plant._instances) < len(points)  # reused
    again = [plant.f(0.0, y, dy, d, p) for p in points[::-1]]
    fresh = fmu_plant(plant_fmus["AGV"], mapping, disturbance=disturbance, probing="pointwise")
    for p, f1, f2 in zip(points, first, again[::-1]):
        expected = (0.2 - p[1] * -0.4 - p[0] * 5.0 * math.sin(0.3)) / p[0]
        assert f1[0] == pytest.approx(expected, rel=1e-12)
        assert f2[0] == f1[0] == fresh.f(0.0, y, dy, d, p)[0]
        assert plant.F(0.0, y, dy, p)[0, 0] == pytest.approx(1 / p[0], rel=1e-9)
    plant.close()
    fresh.close()


@pytest.mark.parametrize("probing", ["batched", "pointwise"])
def test_close_frees_everything_and_leaves_no_files(plant_fmus, tmp_path, probing):
    set_extraction_root(tmp_path)  # where the FMU is unzipped (this test owns the folder)
    mapping = mapping_from_table({"fmu": "AGV", "u": ["u"], "y": ["y"], "dy": ["dy"],
                                  "uncertain": {"M": [0.5, 1.5]}})
    plant = fmu_plant(plant_fmus["AGV"], mapping, probing=probing)
    plant.F(0.0, np.zeros(1), np.zeros(1), np.array([1.0]))
    plant.F(0.0, np.zeros(1), np.zeros(1), np.array([0.7]))
    # pointwise: one instance per parameter point; batched: one instance re-initialized
    instances = [inst.fmu for inst in plant._instances.values()]
    if probing == "batched":
        instances.append(plant._batched.fmu)
    assert len(instances) == {"batched": 1, "pointwise": 2}[probing]
    assert all(fmu.alive for fmu in instances)
    try:
        assert plant.binary.unzip_dir.is_dir() and plant.binary.unzip_dir.parent == tmp_path
        plant.close()
        assert not any(fmu.alive for fmu in instances) and not plant.binary._libraries
        plant.close()  # idempotent
        # one extraction per FMU content: a second plant of the same FMU unzips nothing more
        again = fmu_plant(plant_fmus["AGV"], mapping)
        assert again.binary.unzip_dir == plant.binary.unzip_dir
        again.close()
        # a refused mapping leaves nothing behind but its FMU's extraction
        with pytest.raises(InputError, match="continuous states"):
            fmu_plant(plant_fmus["AGVDCMotor"], mapping_from_table(
                {"fmu": "AGVDCMotor", "u": ["v"], "y": ["y"], "dy": ["dy"]}))
        assert len(list(tmp_path.iterdir())) == 2 and not list(tmp_path.glob(".*"))
    finally:
        set_extraction_root(None)


def test_time_varying_plant_sees_the_time(fmus, fmi_version):
    mapping = mapping_from_table({"fmu": "ScalarTV", "u": ["u"], "y": ["y"], "dy": ["dy"]})
    plant = fmu_plant(fmus["ScalarTV"], mapping)
    for t in (0.0, 3.0, 7.5):
        for y, dy in ((np.zeros(1), np.zeros(1)), (np.array([1.0]), np.array([0.5]))):
            assert plant.F(t, y, dy, np.zeros(0))[0, 0] == pytest.approx(
                1 / (2 + math.sin(t / 5) ** 2), rel=1e-9)
        f = plant.f(t, np.array([1.0]), np.array([0.5]), np.zeros(0), np.zeros(0))
        assert f[0] == pytest.approx(
            -0.5 ** 3 / 20 + (0.5 - 0.5 ** 3) / 100 + math.sin(0.5) * 0.25 / 5
            + math.atan(t / 5) * math.sin(t / 10), rel=1e-12)
    plant.close()


def test_mapping_with_wrong_number_of_states_is_refused(plant_fmus):
    mapping = mapping_from_table({"fmu": "AGVDCMotor", "u": ["v"], "y": ["y"], "dy": ["dy"]})
    with pytest.raises(InputError, match="3 continuous states, but eq. 1 with m = 1"):
        fmu_plant(plant_fmus["AGVDCMotor"], mapping)


@pytest.mark.skipif(not THIRD_PARTY.is_dir(), reason="shared/third_party_fmus is not beside the clone")
def test_dymola_mechanics_probe_agrees_with_a_simulated_response():
    """edrive_mass: phiA, wA are outputs of the damper's states (found by Newton); the sign
    of F comes out of the probe. Its README says the torque enters through a gain of -1;
    the probe finds F = +1/J, and so does the FMU's own simulated response below: the two
    gains of -1 inside the model cancel between M_A and wA."""
    from fmpy import simulate_fmu

    mapping = mapping_from_table({"fmu": "edrive_mass.fmu", "u": ["M_A"], "d": ["M_B"],
                                  "y": ["phiA"], "dy": ["wA"]})
    plant = fmu_plant(THIRD_PARTY / "edrive_mass.fmu", mapping,
                      disturbance=parameter_box({"M_B": (0.0, 0.0)}))
    F = plant.F(0.0, np.array([0.2]), np.array([3.0]), np.zeros(0))
    f = plant.f(0.0, np.array([0.2]), np.array([3.0]), np.zeros(1), np.zeros(0))
    plant.close()
    assert f[0] == pytest.approx(-0.001 * 3.0 / 0.002, rel=1e-9)  # damper d = 0.001, J = 0.002
    # independent: the FMU's own response to a torque step, wA'(0) ~ (wA(h) - wA(0)) / h
    h = 1e-4
    run = simulate_fmu(str(THIRD_PARTY / "edrive_mass.fmu"), fmi_type="CoSimulation",
                       start_values={"M_A": 1.0}, stop_time=h, output_interval=h, output=["wA"])
    assert F[0, 0] == pytest.approx((run["wA"][-1] - run["wA"][0]) / h, rel=1e-3)
    assert F[0, 0] == pytest.approx(1 / 0.002, rel=1e-9)


# ---------------------------------------------------- the FMI 3.0 build against FMI 2.0 --

def test_fmi3_agv_probe_matches_the_fmi2_build(plant_fmus_by_version):
    mapping = mapping_from_table(AGV_MAPPING)
    disturbance = parameter_box({"d": (-1, 1)})
    plants = {v: fmu_plant(plant_fmus_by_version[v]["AGV"], mapping, disturbance=disturbance)
              for v in ("2.0", "3.0")}
    t, y, dy, d, p = _agv_points()
    F2, F3 = (plants[v].F_many(t, y, dy, p) for v in ("2.0", "3.0"))
    f2, f3 = (plants[v].f_many(t, y, dy, d, p) for v in ("2.0", "3.0"))
    np.testing.assert_allclose(F3, F2, rtol=1e-12, atol=0)
    np.testing.assert_allclose(f3, f2, rtol=1e-12, atol=1e-14)
    for plant in plants.values():
        plant.close()


def test_fmi3_time_varying_probe_matches_the_fmi2_build(plant_fmus_by_version):
    mapping = mapping_from_table({"fmu": "ScalarTV", "u": ["u"], "y": ["y"], "dy": ["dy"]})
    plants = [fmu_plant(plant_fmus_by_version[v]["ScalarTV"], mapping) for v in ("2.0", "3.0")]
    for t in (0.0, 3.0, 7.5):
        y, dy, none = np.array([1.0]), np.array([0.5]), np.zeros(0)
        F2, F3 = (plant.F(t, y, dy, none) for plant in plants)
        f2, f3 = (plant.f(t, y, dy, none, none) for plant in plants)
        np.testing.assert_allclose(F3, F2, rtol=1e-12)
        np.testing.assert_allclose(f3, f2, rtol=1e-12)
    for plant in plants:
        plant.close()


# ------------------------------------------ points at the states, sampled parameters --

def test_workspace_probe_at_the_states(plant_fmus):
    """at_states: (y, dy) of a point are the joint states, set directly (no Newton, no
    branch of the inverse kinematics to pick): F = J M^-1 of the pose outputs there, the
    outputs are the pose of those joints, and the start states are the FMU's."""
    J_NAMES = tuple(f"J{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3))
    table = {"fmu": "Planar3Robot", "u": ["u1", "u2", "u3"], "y": ["y1", "y2", "y3"],
             "dy": ["dy1", "dy2", "dy3"], "uncertain": {"p1": [0.0, 1.0], "p2": [0.0, 0.1]}}
    plant = fmu_plant(plant_fmus["Planar3Robot"], mapping_from_table(table), at_states=True)
    assert plant.state_names == ("beta1", "beta2", "beta3", "dbeta1", "dbeta2", "dbeta3")
    np.testing.assert_allclose(plant.start_states(), [np.pi / 3, -np.pi / 2, -np.pi / 4, 0, 0, 0])
    rng = np.random.default_rng(11)
    for p in plant.box.vertices():
        params = {**DEFAULT_PARAMS, "p1": p[0], "p2": p[1]}
        # both elbow branches: the pose alone would not tell them apart
        for beta in (rng.uniform(-3, 3, 3), np.array([0.4, 1.1, -0.3]), np.array([0.4, -1.1, 0.3])):
            dbeta = rng.uniform(-1, 1, 3)
            J = jacobian(beta, params)
            F = plant.F(0.0, beta, dbeta, p)
            assert F == pytest.approx(J @ np.linalg.inv(inertia_matrix(beta, params)),
                                      rel=1e-7, abs=1e-9)
            outputs = plant.outputs_at(0.0, beta, dbeta, p, ("y1", "y2", "y3", *J_NAMES))
            assert outputs[:3] == pytest.approx(pose(beta, params), rel=1e-12, abs=1e-12)
            assert outputs[3:].reshape(3, 3) == pytest.approx(J, rel=1e-10, abs=1e-12)
    plant.close()


def test_parameters_sampled_as_variables_of_the_points(plant_fmus):
    """variables: parameters outside the box whose values follow the box's in p."""
    mapping = mapping_from_table({"fmu": "AGV", "u": ["u"], "y": ["y"], "dy": ["dy"],
                                  "uncertain": {"K": [0.5, 3.5]}})
    plant = fmu_plant(plant_fmus["AGV"], mapping, variables=("M",))
    for K, M in ((0.5, 0.7), (2.0, 1.3), (3.5, 0.9)):
        y, dy = np.array([0.3]), np.array([-0.4])
        assert plant.F(0.0, y, dy, np.array([K, M]))[0, 0] == pytest.approx(1 / M, rel=1e-9)
        f = plant.f(0.0, y, dy, np.zeros(0), np.array([K, M]))
        assert f[0] == pytest.approx((-K * -0.4 - M * 5.0 * math.sin(0.3)) / M, rel=1e-12)
    plant.close()
    with pytest.raises(InputError, match="'y' is not a parameter of AGV"):
        fmu_plant(plant_fmus["AGV"], mapping, variables=("y",))
    with pytest.raises(InputError, match="'K' is in the box"):
        fmu_plant(plant_fmus["AGV"], mapping, variables=("K",))
