"""FMI 3.0 FMUs in the co-simulation master, in scenarios and in design probing (issue 5).

The plants are built as FMI 3.0 and as FMI 2.0 FMUs from the same model sources; everything
run with the FMI 3.0 build must give what the FMI 2.0 build gives.
"""

from __future__ import annotations

import ctypes
import math
import shutil
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from fmi_pd.blocks import Expression, PDLaw
from fmi_pd.sim import FMUBlock, Loop
from fmi_pd.fmi.fmi2 import FMIError, FMU2Binary
from fmi_pd.fmi.fmi3 import FMI3Error, FMU3Binary, FMU3Instance
from fmi_pd.design.boxes import parameter_box
from fmi_pd.plant.fmu_plant import fmu_plant
from fmi_pd.errors import InputError
from fmi_pd.plant.mapping import mapping_from_table
from fmi_pd.scenario.runs import run_scenario

MODELS = ["AGV", "ScalarTV"]


@pytest.fixture(scope="module")
def builds(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    """(model, FMI version) -> FMU, each version in its own folder."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler on this machine: the plant FMUs cannot be built")
    from fmi_pd.build import build_fmu

    root = tmp_path_factory.mktemp("fmi3-import")
    return {(model, version): build_fmu(model, root / version, fmi_version=version)
            for model in MODELS for version in ("2.0", "3.0")}


@pytest.fixture()
def agv3(builds):
    with FMU3Binary(builds["AGV", "3.0"]) as binary:
        yield binary


def _initialized(binary, kind="CS", name="plant", **kw) -> FMU3Instance:
    instance = binary.instantiate(kind, name, **kw)
    instance.setup_experiment(0.0)
    instance.enter_initialization_mode()
    instance.exit_initialization_mode()
    return instance


# ------------------------------------------------------------------ the ctypes layer --

def test_functions_are_bound_once_with_their_types(agv3):
    table = agv3.functions("CS")
    assert table is agv3.functions("ME")  # one library serves both interfaces
    assert table["fmi3DoStep"].argtypes == [ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                            ctypes.c_bool] + [ctypes.c_void_p] * 4
    assert table["fmi3GetFloat64"].argtypes[-1] is ctypes.c_size_t  # nValues
    assert table["fmi3GetFloat64"].restype is ctypes.c_int


def test_error_names_function_instance_and_the_fmus_message(agv3):
    plant = _initialized(agv3, name="my-plant")
    plant.do_step(0.0, 0.1)
    with pytest.raises(FMIError) as info:  # FMI3Error is an FMIError
        plant.do_step(0.5, 0.1)  # not the FMU's current time
    error = info.value
    assert isinstance(error, FMI3Error)
    assert (error.function, error.instance, error.status) == ("fmi3DoStep", "my-plant", 3)
    assert str(error).startswith("fmi3DoStep returned fmi3Error in instance 'my-plant': ")
    assert "currentCommunicationPoint 0.5 does not match" in str(error)
    assert any("does not match" in r.message for r in plant.log)
    assert str(plant.log[-1]).startswith("[fmi3Error] ")


def test_set_real_refuses_nan_and_names_the_input(agv3):
    plant = _initialized(agv3)
    with pytest.raises(FMI3Error, match="value of input 'u' is NaN"):
        plant.set_real({"u": float("nan")})


def test_versions_are_refused_by_the_other_loader(builds):
    with pytest.raises(InputError, match="FMI 2.0; this loader is FMI 3.0"):
        FMU3Binary(builds["AGV", "2.0"])
    with pytest.raises(InputError, match="FMI 3.0; this loader is FMI 2.0"):
        FMU2Binary(builds["AGV", "3.0"])


def test_float64_values_read_into_a_shared_buffer_and_steps_allocate_nothing(agv3):
    plant = _initialized(agv3)
    buffer = (ctypes.c_double * 5)()
    outputs, inputs = plant.real_values(["y", "dy"], buffer, offset=2), plant.real_values(["u"])
    inputs.array[0] = 1.0
    for n in range(100):  # warm up
        inputs.set(), plant.do_step(n * 1e-3, 1e-3), outputs.get()
    assert list(buffer[2:4]) == list(plant.get_real(["y", "dy"]))
    assert buffer[0] == buffer[1] == buffer[4] == 0.0 and buffer[3] > 0.05
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for n in range(100, 10100):
        inputs.set()
        plant.do_step(n * 1e-3, 1e-3)
        outputs.get()
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(stat.size_diff for stat in after.compare_to(before, "filename"))
    assert grown < 2000, grown  # bytes, over 10000 steps


def test_model_exchange_calls(agv3):
    me = _initialized(agv3, "ME")
    assert me.n_states == 2 and me.state_names == ["y", "dy"] and me.n_event_indicators == 0
    info = me.new_discrete_states()  # fmi3UpdateDiscreteStates
    assert not info.newDiscreteStatesNeeded and not info.nextEventTimeDefined
    me.enter_continuous_time_mode()
    x, dx = (ctypes.c_double * 2)(0.5, 0.0), (ctypes.c_double * 2)()
    me.set_time(0.0)
    me.set_continuous_states(x)
    me.set_real({"u": 2.0})
    me.get_derivatives(dx)
    assert list(dx) == [0.0, pytest.approx(2.0 - 5.0 * np.sin(0.5))]  # eq. A6, M = K = 1
    assert list(me.get_continuous_states()) == [0.5, 0.0]
    assert me.completed_integrator_step() == (False, False)
    me.enter_event_mode()
    assert not me.new_discrete_states().newDiscreteStatesNeeded
    me.enter_continuous_time_mode()


def test_fmu_state_round_trip_and_directional_derivative(agv3):
    plant = _initialized(agv3)
    plant.set_real({"u": 1.0})
    plant.do_step(0.0, 0.5)
    state = plant.get_fmu_state()
    plant.do_step(0.5, 0.5)
    first = plant.get_real(["y", "dy"])
    plant.set_fmu_state(state)
    plant.do_step(0.5, 0.5)
    assert np.array_equal(plant.get_real(["y", "dy"]), first)
    plant.free_fmu_state(state)

    me = _initialized(agv3, "ME", "me")
    me.new_discrete_states()
    me.enter_continuous_time_mode()
    of, wrt = me.real_values(["der(dy)"]), me.real_values(["u", "dy"])
    seed, column = (ctypes.c_double * 2)(1.0, 0.0), (ctypes.c_double * 1)()
    me.directional_derivative(of, wrt, seed, column)
    assert column[0] == pytest.approx(1.0)  # 1 / M
    seed[:] = [0.0, 1.0]
    me.directional_derivative(of, wrt, seed, column)
    assert column[0] == pytest.approx(-1.0)  # -K / M


def test_logging_on_keeps_the_calls_and_close_cleans_up(builds):
    binary = FMU3Binary(builds["AGV", "3.0"])
    plant = _initialized(binary, logging_on=True)
    assert any("fmi3ExitInitializationMode" in r.message for r in plant.log)
    folder = binary.unzip_dir
    assert folder.is_dir()
    binary.close()
    assert not plant.alive and not folder.exists()


# ------------------------------------------------------------------- closed loops --

def _pd_loop(fmu: Path, kind: str) -> np.ndarray:
    """The Loop docstring example: eq. 18 with a = 5, G = 3 around the plant, r = sin t."""
    loop = Loop(step=1e-3)
    loop.add("plant", FMUBlock(fmu, kind, start={"y": 0.3}))
    loop.add("ref", Expression(lambda t: (math.sin(t), math.cos(t)), ["r", "dr"]))
    loop.add("pd", PDLaw(a=5.0, G=3.0))
    loop.connect(["ref.r", "ref.dr", "plant.y", "plant.dy"], ["pd.r", "pd.dr", "pd.y", "pd.dy"])
    loop.connect("pd.u", "plant.u")
    with loop:
        return loop.run(5.0)


@pytest.mark.parametrize("kind", ["CS", "ME"])
@pytest.mark.parametrize("model", MODELS)
def test_closed_loop_matches_the_fmi2_build(builds, model, kind):
    r2 = _pd_loop(builds[model, "2.0"], kind)
    r3 = _pd_loop(builds[model, "3.0"], kind)
    assert r3.dtype.names == r2.dtype.names and len(r3) == len(r2) == 5001
    assert abs(r3["pd.e"][0]) > 0.2 and abs(r3["pd.e"][-1]) < 0.05  # the loop tracks
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name], r2[name], rtol=0, atol=1e-10, err_msg=name)


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_jacobian_outputs_match_the_fmi2_build(builds, kind):
    """FMUBlock's Jacobian outputs come from fmi3GetDirectionalDerivative."""
    results = []
    for version in ("2.0", "3.0"):
        loop = Loop(step=1e-2)
        loop.add("plant", FMUBlock(builds["AGV", version], kind, start={"M": 2.0, "K": 3.0},
                                   jacobian=(["der(dy)"], ["u", "dy"])))
        loop.add("u", Expression(lambda t: math.sin(t), ["u"]))
        loop.connect("u.u", "plant.u")
        with loop:
            results.append(loop.run(2.0))
    r2, r3 = results
    np.testing.assert_allclose(r3["plant.J11"], 0.5, rtol=1e-9)  # d der(dy) / d u = 1 / M
    np.testing.assert_allclose(r3["plant.J12"], -1.5, rtol=1e-9)  # d der(dy) / d dy = -K / M
    assert np.ptp(r3["plant.dy"]) > 0.1
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name], r2[name], rtol=0, atol=1e-10, err_msg=name)


def test_fmu_block_reads_fmi3_ports(builds):
    block = FMUBlock(builds["AGV", "3.0"], "ME")
    assert block.fmi_version == "3.0"
    assert block.input_names == ("u", "d") and block.output_names == ("y", "dy")
    assert block.state_names == ("y", "dy") and block.feedthrough_inputs() == frozenset()
    assert isinstance(block.binary, FMU3Binary)
    block.close()


# ---------------------------------------------------------------------- scenarios --

SCENARIO = """
[scenario]
title = "Example A1 with the plant as an FMI {version} FMU ({kind})"
stop_time = 10.0
step = 5e-3

[plant]
fmu = "{fmu}"
kind = "{kind}"
u = ["u"]
d = ["d"]
y = ["y"]
dy = ["dy"]
start = {{ dy = 1.0 }}

[plant.parameters]
M = 1.0
K = 2.0
g0 = 0.0

[reference]
kind = "expression"
r = ["sin(t)"]
dr = ["cos(t)"]
ddr = ["-sin(t)"]

[blocks.pid]
type = "InverseDynamicsPID"
K_hat = 2.0
Kp = 2.0
Ki = 2.0
Kd = 2.0
M_hat = 1.0

[blocks.dist]
type = "Expression"
expr = "0.5*sin(2*t)"
names = ["d"]

[connect]
"pid.r" = "ref.r"
"pid.dr" = "ref.dr"
"pid.ddr" = "ref.ddr"
"pid.y" = "plant.@y"
"pid.dy" = "plant.@dy"
"plant.@u" = "pid.u"
"plant.@d" = "dist.d"

[[check]]
name = "|e| stays small"
signal = "pid.e"
bound = 1.0
"""


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_scenario_runs_with_an_fmi3_plant_file(builds, tmp_path, kind):
    results = {}
    for version in ("2.0", "3.0"):
        folder = tmp_path / version
        (folder / "fmus").mkdir(parents=True)
        shutil.copy(builds["AGV", version], folder / "fmus" / "agv.fmu")
        scenario = folder / "exA1_file.toml"
        scenario.write_text(SCENARIO.format(version=version, kind=kind, fmu="fmus/agv.fmu"))
        results[version] = run_scenario(scenario)
    run2, run3 = results["2.0"], results["3.0"]
    assert run3.error is None and run3.passed, [c.describe() for c in run3.checks]
    assert len(run3.result) == 2001 and np.ptp(run3.result["plant.y"]) > 1.0
    for name in run2.result.dtype.names:
        np.testing.assert_allclose(run3.result[name], run2.result[name], rtol=0, atol=1e-10,
                                   err_msg=name)


# ----------------------------------------------------------------------- design --

def test_design_probing_agv_matches_the_fmi2_build(builds):
    mapping = mapping_from_table({"fmu": "AGV", "u": ["u"], "d": ["d"], "y": ["y"], "dy": ["dy"],
                                  "uncertain": {"M": [0.5, 1.5], "K": [0.5, 3.5]}})
    disturbance = parameter_box({"d": (-1, 1)})
    plants = {v: fmu_plant(builds["AGV", v], mapping, disturbance=disturbance)
              for v in ("2.0", "3.0")}
    assert plants["3.0"]._directional  # providesDirectionalDerivatives, which fmpy drops
    rng = np.random.default_rng(5)
    t, y, dy = rng.uniform(0, 5, 8), rng.uniform(-2, 2, (8, 1)), rng.uniform(-2, 2, (8, 1))
    d, p = rng.uniform(-1, 1, (8, 1)), rng.uniform([0.5, 0.5], [1.5, 3.5], (8, 2))
    F2, F3 = (plants[v].F_many(t, y, dy, p) for v in ("2.0", "3.0"))
    f2, f3 = (plants[v].f_many(t, y, dy, d, p) for v in ("2.0", "3.0"))
    np.testing.assert_allclose(F3, F2, rtol=1e-12, atol=0)
    np.testing.assert_allclose(f3, f2, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(F3[:, 0, 0], 1.0 / p[:, 0], rtol=1e-9)  # eq. A6: F = 1 / M
    np.testing.assert_allclose(
        f3[:, 0], (d[:, 0] - p[:, 1] * dy[:, 0] - p[:, 0] * 5.0 * np.sin(y[:, 0])) / p[:, 0],
        rtol=1e-12, atol=1e-14)
    for plant in plants.values():
        plant.close()


def test_design_probing_sees_the_time_of_a_time_varying_fmi3_plant(builds):
    mapping = mapping_from_table({"fmu": "ScalarTV", "u": ["u"], "y": ["y"], "dy": ["dy"]})
    plants = [fmu_plant(builds["ScalarTV", v], mapping) for v in ("2.0", "3.0")]
    for t in (0.0, 3.0, 7.5):
        y, dy, none = np.array([1.0]), np.array([0.5]), np.zeros(0)
        F2, F3 = (plant.F(t, y, dy, none) for plant in plants)
        f2, f3 = (plant.f(t, y, dy, none, none) for plant in plants)
        assert F3[0, 0] == pytest.approx(1 / (2 + math.sin(t / 5) ** 2), rel=1e-9)
        np.testing.assert_allclose(F3, F2, rtol=1e-12)
        np.testing.assert_allclose(f3, f2, rtol=1e-12)
    for plant in plants:
        plant.close()
