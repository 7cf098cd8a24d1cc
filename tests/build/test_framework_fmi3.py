"""The FMI 3.0 framework under misuse, FMU state save/restore, time and directional derivatives."""

from __future__ import annotations

import ctypes
import shutil
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import (
    FMU3Model,
    FMU3Slave,
    fmi3Boolean,
    fmi3ClockUpdateCallback,
    fmi3Error,
    fmi3Float64,
    fmi3Int32,
    fmi3LockPreemptionCallback,
    fmi3LogMessageCallback,
    fmi3UnlockPreemptionCallback,
    fmi3ValueReference,
)

from fmi_pd.build import build_fmu
from helpers.fmi_harness import open_fmu

MODELS = ["AGV", "ScalarTV"]


@pytest.fixture(scope="module")
def fmus(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    """(model, FMI version) -> FMU."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler on this machine: the plant FMUs cannot be built")
    root = tmp_path_factory.mktemp("fmi3-calls")
    return {(model, version): build_fmu(model, root / version, fmi_version=version)
            for model in MODELS for version in ("2.0", "3.0")}


class Opened:
    """An instantiated FMI 3.0 FMU, its value references by name, and what it logged."""

    def __init__(self, fmu, md, messages: list[str]) -> None:
        self.fmu = fmu
        self.md = md
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.messages = messages

    @property
    def last_message(self) -> str:
        return self.messages[-1] if self.messages else ""


@contextmanager
def open_fmu3(path: Path, kind: str = "CS", start: dict[str, float] | None = None,
              initialize: bool = True, token: str | None = None,
              event_mode: bool = False) -> Iterator[Opened]:
    md = read_model_description(str(path))
    unzipped = extract(str(path))
    messages: list[str] = []

    def logger(env, status, category, message):
        messages.append(f"{category.decode()}: {message.decode()}")

    cls = FMU3Slave if kind == "CS" else FMU3Model
    identifier = (md.coSimulation if kind == "CS" else md.modelExchange).modelIdentifier
    fmu = cls(guid=token or md.guid, unzipDirectory=unzipped, modelIdentifier=identifier,
              instanceName="test")
    if kind == "CS":
        fmu.instantiate(logMessage=logger, eventModeUsed=event_mode)
    else:
        fmu.instantiate(logMessage=logger)
    opened = Opened(fmu, md, messages)
    try:
        if initialize:
            fmu.enterInitializationMode(startTime=0.0)
            if start:
                fmu.setFloat64([opened.vr[k] for k in start], list(start.values()))
            fmu.exitInitializationMode()
            if kind == "ME":
                fmu.updateDiscreteStates()
                fmu.enterContinuousTimeMode()
        yield opened
    finally:
        fmu.freeInstance()
        fmu.freeLibrary()
        shutil.rmtree(unzipped, ignore_errors=True)


def _fails(call, *args) -> int:
    with pytest.raises(FMICallException) as exc:
        call(*args)
    return exc.value.status


# ------------------------------------------------------------------------ misuse --

def test_do_step_before_initialization_is_an_error(fmus):
    with open_fmu3(fmus["AGV", "3.0"], initialize=False) as o:
        assert _fails(o.fmu.doStep, 0.0, 0.01) == fmi3Error
        assert "fmi3DoStep must not be called in state 'instantiated'" in o.last_message
        # the instance is still usable: the call sequence goes on normally
        o.fmu.enterInitializationMode(startTime=0.0)
        assert _fails(o.fmu.doStep, 0.0, 0.01) == fmi3Error
        assert "in state 'initialization mode'" in o.last_message
        o.fmu.exitInitializationMode()
        assert o.fmu.doStep(0.0, 0.01) == (False, False, False, pytest.approx(0.01))


def test_unknown_value_references_are_errors(fmus):
    with open_fmu3(fmus["AGV", "3.0"]) as o:
        time_vr = o.vr["time"]
        assert _fails(o.fmu.getFloat64, [999]) == fmi3Error
        assert "unknown value reference 999" in o.last_message
        assert _fails(o.fmu.getFloat64, [time_vr + 1]) == fmi3Error
        assert _fails(o.fmu.setFloat64, [999], [1.0]) == fmi3Error
        assert "unknown value reference 999" in o.last_message
        assert _fails(o.fmu.getInt32, [999]) == fmi3Error
        assert "only Float64 variables" in o.last_message
        assert _fails(o.fmu.getBoolean, [o.vr["u"]]) == fmi3Error
        assert "'u' (value reference 4) is a Float64, not a Boolean" in o.last_message
        assert _fails(o.fmu.setString, [o.vr["u"]], ["x"]) == fmi3Error
        assert _fails(o.fmu.getClock, [0]) == fmi3Error
        # empty requests of the unused types are fine
        assert o.fmu.getInt64([]) == [] and o.fmu.getFloat32([]) == []


def test_values_count_must_match_the_value_references(fmus):
    with open_fmu3(fmus["AGV", "3.0"]) as o:
        assert _fails(o.fmu.getFloat64, [o.vr["y"]], 2) == fmi3Error
        assert "nValues = 2, but 1 value references were given" in o.last_message


def test_time_is_the_independent_variable(fmus):
    with open_fmu3(fmus["ScalarTV", "3.0"]) as o:
        t = o.vr["time"]
        assert o.fmu.getFloat64([t]) == [0.0]
        o.fmu.doStep(0.0, 0.25)
        o.fmu.doStep(0.25, 0.5)
        assert o.fmu.getFloat64([t]) == [0.75]
        assert _fails(o.fmu.setFloat64, [t], [1.0]) == fmi3Error
        assert "independent variable 'time'" in o.last_message
    with open_fmu3(fmus["ScalarTV", "3.0"], kind="ME") as o:
        o.fmu.setTime(1.5)
        assert o.fmu.getFloat64([o.vr["time"]]) == [1.5]


def test_negative_and_drifting_steps_are_errors(fmus):
    with open_fmu3(fmus["AGV", "3.0"]) as o:
        assert _fails(o.fmu.doStep, 0.0, -0.1) == fmi3Error
        assert "communicationStepSize -0.1 is negative" in o.last_message
        o.fmu.doStep(0.0, 0.1)
        assert _fails(o.fmu.doStep, 0.2, 0.1) == fmi3Error
        assert "does not match the FMU's time" in o.last_message


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_non_finite_input_is_an_error_naming_it(fmus, value):
    with open_fmu3(fmus["AGV", "3.0"]) as o:
        assert _fails(o.fmu.setFloat64, [o.vr["u"]], [value]) == fmi3Error
        assert "input 'u' is" in o.last_message


def test_outputs_and_fixed_parameters_cannot_be_set(fmus):
    with open_fmu3(fmus["AGV", "3.0"]) as o:
        assert _fails(o.fmu.setFloat64, [o.vr["der(dy)"]], [1.0]) == fmi3Error
        assert "computed by the FMU" in o.last_message
        assert _fails(o.fmu.setFloat64, [o.vr["M"]], [1.2]) == fmi3Error
        assert "parameter 'M' is fixed" in o.last_message


def test_nan_in_the_equations_names_the_variable(fmus):
    with open_fmu3(fmus["AGV", "3.0"], initialize=False) as o:
        o.fmu.setFloat64([o.vr["M"]], [0.0])  # division by M
        o.fmu.enterInitializationMode()
        assert _fails(o.fmu.exitInitializationMode) == fmi3Error
        assert "derivative 'der(dy)' is NaN" in o.last_message


def test_interface_specific_functions_are_refused(fmus):
    with open_fmu3(fmus["AGV", "3.0"]) as o:
        x = (fmi3Float64 * 2)()
        assert _fails(o.fmu.fmi3GetContinuousStates, o.fmu.component, x, 2) == fmi3Error
        assert "Model Exchange function" in o.last_message
        assert _fails(o.fmu.fmi3EnterEventMode, o.fmu.component) == fmi3Error
        assert "eventModeUsed = false" in o.last_message
    with open_fmu3(fmus["AGV", "3.0"], kind="ME") as o:
        flag = fmi3Boolean()
        last = fmi3Float64()
        assert _fails(o.fmu.fmi3DoStep, o.fmu.component, 0.0, 0.1, True, ctypes.byref(flag),
                      ctypes.byref(flag), ctypes.byref(flag), ctypes.byref(last)) == fmi3Error
        assert "fmi3DoStep must not be called in state 'continuous-time mode'" in o.last_message
        x = (fmi3Float64 * 5)()
        assert _fails(o.fmu.getContinuousStates, x, 5) == fmi3Error
        assert "nContinuousStates = 5, but this FMU has 2" in o.last_message
        assert o.fmu.getNumberOfContinuousStates() == 2
        assert o.fmu.getNumberOfEventIndicators() == 0


def test_features_not_provided_are_errors(fmus):
    with open_fmu3(fmus["AGV", "3.0"]) as o:
        y, u = o.vr["y"], o.vr["u"]
        assert _fails(o.fmu.getAdjointDerivative, [y], [u], [1.0]) == fmi3Error
        assert "providesAdjointDerivatives = false" in o.last_message
        assert _fails(o.fmu.getOutputDerivatives, [y], [1]) == fmi3Error
        assert "maxOutputDerivativeOrder = 0" in o.last_message
        assert _fails(o.fmu.enterConfigurationMode) == fmi3Error
        assert "no structural parameters" in o.last_message
        assert _fails(o.fmu.exitConfigurationMode) == fmi3Error
        n = ctypes.c_size_t()
        assert _fails(o.fmu.fmi3GetNumberOfVariableDependencies, o.fmu.component, y,
                      ctypes.byref(n)) == fmi3Error
        assert "ModelStructure" in o.last_message
        assert _fails(o.fmu.fmi3ActivateModelPartition, o.fmu.component, 0, 0.0) == fmi3Error
        assert _fails(o.fmu.fmi3EvaluateDiscreteStates, o.fmu.component) == fmi3Error


def test_wrong_token_and_scheduled_execution_refuse_to_instantiate(fmus):
    with pytest.raises(Exception, match="Failed to instantiate"):
        with open_fmu3(fmus["AGV", "3.0"], token="{not-this-fmu}"):
            pass
    path = fmus["AGV", "3.0"]
    md = read_model_description(str(path))
    unzipped = extract(str(path))
    try:
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier="AGV",
                        instanceName="test")
        messages: list[str] = []
        logger = fmi3LogMessageCallback(lambda env, status, cat, msg: messages.append(
            msg.decode()))
        instance = fmu.fmi3InstantiateScheduledExecution(
            b"test", md.guid.encode(), b"", False, False, None, logger,
            fmi3ClockUpdateCallback(), fmi3LockPreemptionCallback(),
            fmi3UnlockPreemptionCallback())
        assert not instance
        assert "not Scheduled Execution" in messages[-1]
        fmu.freeLibrary()
    finally:
        shutil.rmtree(unzipped, ignore_errors=True)


def test_event_mode_in_co_simulation(fmus):
    with open_fmu3(fmus["AGV", "3.0"], event_mode=True, start={"y": 0.3}) as o:
        assert _fails(o.fmu.doStep, 0.0, 0.1) == fmi3Error  # in Event Mode after init
        assert o.fmu.updateDiscreteStates() == (False, False, False, False, False, 0.0)
        o.fmu.enterStepMode()
        o.fmu.doStep(0.0, 0.1)
        o.fmu.enterEventMode()
        o.fmu.setFloat64([o.vr["u"]], [1.0])
        o.fmu.enterStepMode()
        o.fmu.doStep(0.1, 0.1)
        o.fmu.terminate()
        assert _fails(o.fmu.doStep, 0.2, 0.1) == fmi3Error


# -------------------------------------------------------------------- FMU states --

def _run(o: Opened, t0: float, n: int, h: float = 0.05) -> list[list[float]]:
    rows = []
    for k in range(n):
        o.fmu.setFloat64([o.vr["u"]], [np.sin(t0 + k * h)])
        o.fmu.doStep(t0 + k * h, h)
        rows.append(o.fmu.getFloat64([o.vr["y"], o.vr["dy"], o.vr["time"]]))
    return rows


@pytest.mark.parametrize("model", MODELS)
def test_get_and_set_fmu_state_reproduces_the_continuation(fmus, model):
    with open_fmu3(fmus[model, "3.0"], start={"y": 0.4}) as o:
        _run(o, 0.0, 20)
        state = o.fmu.getFMUState()
        first = _run(o, 1.0, 20)
        o.fmu.setFMUState(state)
        second = _run(o, 1.0, 20)
        assert first == second
        serialized = o.fmu.serializeFMUState(state)
        o.fmu.freeFMUState(state)
        restored = o.fmu.deserializeFMUState(serialized)
        o.fmu.setFMUState(restored)
        assert _run(o, 1.0, 20) == first
        o.fmu.freeFMUState(restored)
        assert _fails(o.fmu.deserializeFMUState, b"x" * len(serialized)) == fmi3Error
        assert "not a state of this FMU" in o.last_message


def test_fmu_state_in_model_exchange(fmus):
    with open_fmu3(fmus["AGV", "3.0"], kind="ME", start={"y": 0.4}) as o:
        x = (fmi3Float64 * 2)()
        state = o.fmu.getFMUState()
        o.fmu.setTime(0.5)
        o.fmu.setContinuousStates((fmi3Float64 * 2)(1.0, -1.0), 2)
        o.fmu.getContinuousStates(x, 2)
        assert list(x) == [1.0, -1.0]
        o.fmu.setFMUState(state)
        o.fmu.getContinuousStates(x, 2)
        assert list(x) == [0.4, 0.0]
        assert o.fmu.getFloat64([o.vr["time"]]) == [0.0]
        o.fmu.freeFMUState(state)


# ------------------------------------------------------- directional derivatives --

@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_directional_derivatives_match_the_fmi2_build(fmus, kind):
    start = {"y": 0.4, "dy": -0.3}
    knowns = ["y", "dy", "u", "M"]
    with open_fmu3(fmus["AGV", "3.0"], kind=kind, start=start) as o3, \
            open_fmu(fmus["AGV", "2.0"], kind=kind, start=start) as o2:
        for known in knowns:
            seed = [1.0]
            d3 = o3.fmu.getDirectionalDerivative([o3.vr["der(dy)"], o3.vr["y"]],
                                                 [o3.vr[known]], seed)
            d2 = o2.fmu.getDirectionalDerivative([o2.vr["der(dy)"], o2.vr["y"]],
                                                 [o2.vr[known]], seed)
            assert d3 == d2, known
        # analytic: d der(dy)/dy = -g0 cos(y) with g0 = 5
        (dfdy,) = o3.fmu.getDirectionalDerivative([o3.vr["der(dy)"]], [o3.vr["y"]], [1.0])
        assert dfdy == pytest.approx(-5.0 * np.cos(0.4), rel=1e-8)
        assert _fails(o3.fmu.getDirectionalDerivative, [o3.vr["y"]], [o3.vr["der(y)"]],
                      [1.0]) == fmi3Error
        assert "not a state, input or parameter" in o3.last_message
        vr = (fmi3ValueReference * 1)(o3.vr["y"])
        seed, out = (fmi3Float64 * 1)(1.0), (fmi3Float64 * 1)()
        assert _fails(o3.fmu.fmi3GetDirectionalDerivative, o3.fmu.component, vr, 1, vr, 1,
                      seed, 2, out, 1) == fmi3Error
        assert "nValues = 2, but 1 value references" in o3.last_message


def test_a_float64_read_as_int32_is_an_error(fmus):
    """fmpy binds every FMI 3.0 function at load; a direct call with typed arrays is refused."""
    with open_fmu3(fmus["ScalarTV", "3.0"]) as o:
        values = (fmi3Int32 * 1)()
        vr = (fmi3ValueReference * 1)(o.vr["u"])
        assert _fails(o.fmu.fmi3GetInt32, o.fmu.component, vr, 1, values, 1) == fmi3Error
