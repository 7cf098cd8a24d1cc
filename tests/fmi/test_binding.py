"""The ctypes layers over FMI 2.0 and 3.0 binaries (``fmi_pd.fmi.fmi2``, ``fmi_pd.fmi.fmi3`` and
what they share in ``fmi_pd.fmi.binding``): bound calls, status checks, prepared I/O.

Each test runs for both versions (ids ``fmi2``, ``fmi3``) unless it needs something one
version has.
"""

from __future__ import annotations

import ctypes
import tracemalloc

import numpy as np
import pytest

from fmi_pd.fmi import extraction_root
from fmi_pd.errors import InputError
from fmi_pd.fmi.fmi2 import FMIError, FMU2Binary
from fmi_pd.fmi.fmi3 import FMI3Error, FMU3Binary

#: Per FMI version: the binary class, its error class and the C functions' prefix.
BINARIES = {"2.0": FMU2Binary, "3.0": FMU3Binary}
ERRORS = {"2.0": FMIError, "3.0": FMI3Error}
PREFIX = {"2.0": "fmi2", "3.0": "fmi3"}


@pytest.fixture()
def agv(fmus, fmi_version):
    with BINARIES[fmi_version](fmus["AGV"]) as binary:
        yield binary


def _initialized(binary, kind="CS", name="plant", **kw):
    instance = binary.instantiate(kind, name, **kw)
    instance.setup_experiment(0.0)
    instance.enter_initialization_mode()
    instance.exit_initialization_mode()
    return instance


#: The argument types of doStep, by FMI version.
DO_STEP_ARGTYPES = {
    "2.0": [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int],
    "3.0": [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_bool]
    + [ctypes.c_void_p] * 4,
}
#: The function that reads Real / Float64 values, and where it takes the number of values.
GET_REAL = {"2.0": ("fmi2GetReal", 2), "3.0": ("fmi3GetFloat64", -1)}


def test_functions_are_bound_once_with_their_types(agv, fmi_version):
    table = agv.functions("CS")
    assert table is agv.functions("ME")  # one library serves both interfaces
    assert table[f"{PREFIX[fmi_version]}DoStep"].argtypes == DO_STEP_ARGTYPES[fmi_version]
    get_real, n_values = GET_REAL[fmi_version]
    assert table[get_real].argtypes[n_values] is ctypes.c_size_t  # nvr (2.0), nValues (3.0)
    assert table[get_real].restype is ctypes.c_int


def test_error_names_function_instance_and_the_fmus_message(agv, fmi_version):
    prefix = PREFIX[fmi_version]
    plant = _initialized(agv, name="my-plant")
    plant.do_step(0.0, 0.1)
    with pytest.raises(FMIError) as info:  # FMI3Error is an FMIError
        plant.do_step(0.5, 0.1)  # not the FMU's current time
    error = info.value
    assert isinstance(error, ERRORS[fmi_version])
    assert (error.function, error.instance, error.status) == (f"{prefix}DoStep", "my-plant", 3)
    assert str(error).startswith(f"{prefix}DoStep returned {prefix}Error in instance 'my-plant': ")
    assert "currentCommunicationPoint 0.5 does not match" in str(error)
    assert any("does not match" in record.message for record in plant.log)
    assert str(plant.log[-1]).startswith(f"[{prefix}Error] ")


def test_set_real_refuses_nan_and_names_the_input(agv, fmi_version):
    plant = _initialized(agv)
    with pytest.raises(ERRORS[fmi_version], match="value of input 'u' is NaN"):
        plant.set_real({"u": float("nan")})


def test_versions_are_refused_by_the_other_loader(plant_fmus_by_version, fmi_version):
    other = "3.0" if fmi_version == "2.0" else "2.0"
    with pytest.raises(InputError, match=f"FMI {other}; this loader is FMI {fmi_version}"):
        BINARIES[fmi_version](plant_fmus_by_version[other]["AGV"])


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
    """Neither with values in a shared buffer nor in their own."""
    plant = _initialized(agv)
    buffer = (ctypes.c_double * 5)()
    outputs, inputs = plant.real_values(["y", "dy"], buffer, offset=2), plant.real_values(["u"])
    own = plant.real_values(["y", "dy"])
    inputs.array[0] = 1.0
    for n in range(100):  # warm up
        inputs.set(), plant.do_step(n * 1e-3, 1e-3), outputs.get(), own.get()
    assert list(buffer[2:4]) == list(own.array) == list(plant.get_real(["y", "dy"]))
    assert buffer[0] == buffer[1] == buffer[4] == 0.0 and buffer[3] > 0.05
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for n in range(100, 10100):
        inputs.set()
        plant.do_step(n * 1e-3, 1e-3)
        outputs.get()
        own.get()
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(stat.size_diff for stat in after.compare_to(before, "filename"))
    assert grown < 2000, grown  # bytes, over 10000 steps


def test_model_exchange_calls(agv):
    me = _initialized(agv, "ME")
    assert me.n_states == 2 and me.state_names == ["y", "dy"] and me.n_event_indicators == 0
    info = me.new_discrete_states()  # fmi2NewDiscreteStates / fmi3UpdateDiscreteStates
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


def test_directional_derivative_in_model_exchange(agv):
    me = _initialized(agv, "ME", "me")
    me.new_discrete_states()
    me.enter_continuous_time_mode()
    of, wrt = me.real_values(["der(dy)"]), me.real_values(["u", "dy"])
    seed, column = (ctypes.c_double * 2)(1.0, 0.0), (ctypes.c_double * 1)()
    me.directional_derivative(of, wrt, seed, column)
    assert column[0] == pytest.approx(1.0)  # 1 / M
    seed[:] = [0.0, 1.0]
    me.directional_derivative(of, wrt, seed, column)
    assert column[0] == pytest.approx(-1.0)  # -K / M


def test_logging_on_keeps_the_calls_and_close_cleans_up(fmus, fmi_version):
    binary = BINARIES[fmi_version](fmus["AGV"])
    plant = _initialized(binary, logging_on=True)
    assert any(f"{PREFIX[fmi_version]}ExitInitializationMode" in r.message for r in plant.log)
    folder = binary.unzip_dir  # the FMU's shared extraction, removed at the process's exit
    assert folder.is_dir() and folder.parent == extraction_root()
    binary.close()
    assert not plant.alive and not binary._libraries


# ------------------------------------------------------------------ FMI 2.0 only --

def test_directional_derivative_of_the_bjt_residuals(plant_fmus):
    """In Co-Simulation, of a plant without states (BJTBias is built as FMI 2.0 only)."""
    with FMU2Binary(plant_fmus["BJTBias"]) as binary:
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


# ------------------------------------------------ types, arrays and the end of a run --

def test_numeric_values_read_integers_and_booleans_as_numbers(cart, fmi_version):
    """Cart's gear_number = round(gear) (Integer / Int32), reversing = gear < 0 (Boolean)."""
    from fmi_pd.fmi import NumericValues

    with BINARIES[fmi_version](cart) as binary:
        instance = _initialized(binary)  # Co-Simulation: a discrete input is set any time
        gear = instance.real_values(["gear"])
        gear.array[:] = [-2.4]
        gear.set()
        values = instance.numeric_values(["reversing", "x[2]", "gear_number"])
        assert isinstance(values, NumericValues)
        values.get()
        assert values.array.tolist() == [1.0, 0.0, -2.0]
        reals = instance.numeric_values(["x[1]", "x[2]"])  # only Reals: the direct buffer
        assert not isinstance(reals, NumericValues)


def test_array_elements_are_read_and_written_through_the_array(cart_fmus):
    """FMI 3.0: x[2] alone is read and set through x whole; x[1] keeps its value."""
    with FMU3Binary(cart_fmus["3.0"]) as binary:
        instance = binary.instantiate("ME", "cart")
        instance.set_real({"x[2]": 0.75})  # before initialization: x[1] keeps its start
        instance.setup_experiment(0.0)
        instance.enter_initialization_mode()
        instance.exit_initialization_mode()
        x = instance.real_values(["x[2]", "x[1]"])
        assert not x.direct and x.vr[0] == binary.variables["x"].valueReference
        x.get()
        assert x.array.tolist() == [0.75, 0.0]
        assert instance.get_continuous_states().tolist() == [0.0, 0.75]
        with pytest.raises(InputError, match="'x' is an array of 2 elements"):
            instance.real_values(["x"])


def test_an_fmu_that_asks_to_end_raises_terminate_requested(cart, fmi_version):
    """fmi2Discard + fmi2Terminated (FMI 2.0), terminateSimulation (FMI 3.0): the step that
    passed stop_position is complete; its end is the last successful time."""
    from fmi_pd.fmi import TerminateRequested

    with BINARIES[fmi_version](cart) as binary:
        instance = binary.instantiate("CS", "cart")
        instance.set_real({"u": 4.0, "stop_position": 0.05})
        instance.setup_experiment(0.0)
        instance.enter_initialization_mode()
        instance.exit_initialization_mode()
        x = instance.real_values(["x[1]"])
        n = 0
        with pytest.raises(TerminateRequested) as ended:
            while n < 1000:
                instance.do_step(n * 0.01, 0.01)
                n += 1
        x.get()
        # m x'' = 4 - c x' from rest: x passes 0.05 within the step that ends at the end time
        assert ended.value.time == pytest.approx((n + 1) * 0.01, abs=1e-12)
        assert x.array[0] > 0.05 and n > 0
        assert "asked to terminate the simulation" in str(ended.value)
        instance.terminate()


def test_a_pythonfmu_fmu_that_ends_before_its_step_says_where(tmp_path):
    """pythonfmu's do_step returning False: fmi2Discard, fmi2Terminated true, and the step's
    start as the last successful time (the step was not done)."""
    from fmi_pd.fmi import TerminateRequested
    from helpers.feature_fmus import build_pythonfmu

    fmu = build_pythonfmu("mixed_types.py", tmp_path)
    with FMU2Binary(fmu) as binary:
        instance = binary.instantiate("CS", "mixed")
        instance.set_real({"stop_at": 0.05})
        instance.setup_experiment(0.0)
        instance.enter_initialization_mode()
        instance.exit_initialization_mode()
        with pytest.raises(TerminateRequested) as ended:
            for n in range(10):
                instance.do_step(n * 0.01, 0.01)
        assert n == 4 and ended.value.time == pytest.approx(0.04, abs=1e-12)
