"""The ctypes layer over FMI 2.0 binaries: bound calls, status checks, prepared I/O."""

from __future__ import annotations

import ctypes
import tracemalloc

import numpy as np
import pytest

from fmi_pd.fmi.fmi2 import FMIError, FMU2Binary
from fmi_pd.build import builtin_fmu


@pytest.fixture()
def agv():
    with FMU2Binary(builtin_fmu("AGV")) as binary:
        yield binary


def _initialized(binary, kind="CS", name="plant", **kw):
    instance = binary.instantiate(kind, name, **kw)
    instance.setup_experiment(0.0)
    instance.enter_initialization_mode()
    instance.exit_initialization_mode()
    return instance


def test_functions_are_bound_once_with_their_types(agv):
    table = agv.functions("CS")
    assert table is agv.functions("ME")  # one library serves both interfaces
    assert table["fmi2DoStep"].argtypes == [ctypes.c_void_p, ctypes.c_double, ctypes.c_double,
                                            ctypes.c_int]
    assert table["fmi2GetReal"].restype is ctypes.c_int


def test_error_names_function_instance_and_the_fmus_message(agv):
    plant = _initialized(agv, name="my-plant")
    plant.do_step(0.0, 0.1)
    with pytest.raises(FMIError) as info:
        plant.do_step(0.5, 0.1)  # not the FMU's current time
    error = info.value
    assert (error.function, error.instance, error.status) == ("fmi2DoStep", "my-plant", 3)
    assert "currentCommunicationPoint 0.5 does not match" in str(error)
    assert str(error).startswith("fmi2DoStep returned fmi2Error in instance 'my-plant'")
    assert any("does not match" in record.message for record in plant.log)


def test_set_real_refuses_nan_and_names_the_input(agv):
    plant = _initialized(agv)
    with pytest.raises(FMIError, match="value of input 'u' is NaN"):
        plant.set_real({"u": float("nan")})


def test_real_values_read_into_a_shared_buffer(agv):
    plant = _initialized(agv)
    plant.set_real({"u": 1.0})
    buffer = (ctypes.c_double * 5)()
    outputs = plant.real_values(["y", "dy"], buffer, offset=2)
    for n in range(10):
        plant.do_step(n * 0.1, 0.1)
    outputs.get()
    assert list(buffer[2:4]) == list(outputs.array) == list(plant.get_real(["y", "dy"]))
    assert buffer[0] == buffer[1] == buffer[4] == 0.0
    assert buffer[3] > 0.1  # moving under u = 1


def test_step_calls_allocate_nothing(agv):
    plant = _initialized(agv)
    outputs, inputs = plant.real_values(["y", "dy"]), plant.real_values(["u"])
    inputs.array[0] = 0.5
    for n in range(100):  # warm up
        inputs.set(), plant.do_step(n * 1e-3, 1e-3), outputs.get()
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


def test_model_exchange_calls(agv):
    me = _initialized(agv, "ME")
    assert me.n_states == 2 and me.state_names == ["y", "dy"]
    assert not me.new_discrete_states().newDiscreteStatesNeeded
    me.enter_continuous_time_mode()
    x = (ctypes.c_double * 2)(0.5, 0.0)
    dx = (ctypes.c_double * 2)()
    me.set_time(0.0)
    me.set_continuous_states(x)
    me.set_real({"u": 2.0})
    me.get_derivatives(dx)
    assert list(dx) == [0.0, pytest.approx(2.0 - 5.0 * np.sin(0.5))]  # eq. A6, M = K = 1
    assert me.completed_integrator_step() == (False, False)


def test_fmu_state_round_trip(agv):
    plant = _initialized(agv)
    plant.set_real({"u": 1.0})
    plant.do_step(0.0, 0.5)
    state = plant.get_fmu_state()
    plant.do_step(0.5, 0.5)
    first = plant.get_real(["y", "dy"])
    plant.set_fmu_state(state)
    plant.do_step(0.5, 0.5)
    assert np.array_equal(plant.get_real(["y", "dy"]), first)
    plant.free_fmu_state(state)


def test_directional_derivative_of_the_bjt_residuals():
    with FMU2Binary(builtin_fmu("BJTBias")) as binary:
        bjt = _initialized(binary)
        bjt.set_real({"v1": 0.6, "v2": 5.0})
        of, wrt = bjt.real_values(["c1", "c2"]), bjt.real_values(["v1", "v2"])
        seed, column = (ctypes.c_double * 2)(0.0, 1.0), (ctypes.c_double * 2)()
        bjt.directional_derivative(of, wrt, seed, column)
        h = 1e-6
        bjt.set_real({"v2": 5.0 + h})
        plus = bjt.get_real(["c1", "c2"])
        bjt.set_real({"v2": 5.0 - h})
        minus = bjt.get_real(["c1", "c2"])
        np.testing.assert_allclose(list(column), (plus - minus) / (2 * h), rtol=1e-6)


def test_logging_on_keeps_the_calls_and_close_cleans_up():
    binary = FMU2Binary(builtin_fmu("AGV"))
    plant = _initialized(binary, logging_on=True)
    assert any("fmi2ExitInitializationMode" in r.message for r in plant.log)
    folder = binary.unzip_dir
    assert folder.is_dir()
    binary.close()
    assert not plant.alive and not folder.exists()
