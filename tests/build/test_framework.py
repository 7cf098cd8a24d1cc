"""The C framework of the plant FMUs (``plant_models/framework/framework_fmi2.c`` and
``framework_fmi3.c``) under misuse, FMU state save/restore, time and directional derivatives.

A test that takes ``fmi_version`` runs for the FMI 2.0 and the FMI 3.0 build (ids ``fmi2``,
``fmi3``); the tests after it use only one version's build, for what only that version has or
what is checked on one version only.
"""

from __future__ import annotations

import ctypes
import math
import shutil

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import (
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

from helpers.fmi_harness import open_fmu
from helpers.versions import FMI3_MODELS, version_models


def _fails(call, *args) -> int:
    with pytest.raises(FMICallException) as exc:
        call(*args)
    return exc.value.status


@pytest.fixture()
def fmus3(plant_fmus_by_version):
    """Model -> FMI 3.0 FMU."""
    return plant_fmus_by_version["3.0"]


def _enter_initialization_mode(o) -> None:
    if o.version == "2.0":
        o.fmu.setupExperiment(startTime=0.0)
        o.fmu.enterInitializationMode()
    else:
        o.fmu.enterInitializationMode(startTime=0.0)


# ---------------------------------------------------------- misuse, both versions --

#: What ``doStep`` returns once the instance is initialized (fmpy: None, or FMI 3.0's flags).
DO_STEP_RESULT = {"2.0": None, "3.0": (False, False, False, pytest.approx(0.01))}


def test_do_step_before_initialization_is_an_error(fmus, fmi_version):
    with open_fmu(fmus["AGV"], initialize=False) as o:
        assert _fails(o.fmu.doStep, 0.0, 0.01) == o.error
        assert f"{o.prefix}DoStep must not be called in state 'instantiated'" in o.last_message
        # the instance is still usable: the call sequence goes on normally
        _enter_initialization_mode(o)
        assert _fails(o.fmu.doStep, 0.0, 0.01) == o.error
        assert "in state 'initialization mode'" in o.last_message
        o.fmu.exitInitializationMode()
        assert o.fmu.doStep(0.0, 0.01) == DO_STEP_RESULT[fmi_version]


#: An integer read of a Real variable: what the FMU says, by FMI version.
INTEGER_READ = {"2.0": ("getInteger", "unknown value reference 999",
                        "'M' (value reference 0) is a Real, not an Integer"),
                "3.0": ("getInt32", "unknown value reference 999",
                        "'M' (value reference 0) is a Float64, not an Int32")}


def test_unknown_value_reference_is_an_error(fmus, fmi_version):
    with open_fmu(fmus["AGV"]) as o:
        assert _fails(o.get_real, [999]) == o.error
        assert "unknown value reference 999" in o.last_message
        assert _fails(o.set_real, [999], [1.0]) == o.error
        assert "unknown value reference 999" in o.last_message
        get_integer, unknown, not_integer = INTEGER_READ[fmi_version]
        assert _fails(getattr(o.fmu, get_integer), [999]) == o.error
        assert unknown in o.last_message
        assert _fails(getattr(o.fmu, get_integer), [0]) == o.error
        assert not_integer in o.last_message


#: The Model Exchange functions that take the number of continuous states.
STATE_FUNCTIONS = {"2.0": ["GetContinuousStates", "GetDerivatives", "SetContinuousStates"],
                   "3.0": ["GetContinuousStates", "GetContinuousStateDerivatives",
                           "SetContinuousStates"]}
WRONG_NX = {"2.0": "nx = 5, but this FMU has 2 continuous states",
            "3.0": "nContinuousStates = 5, but this FMU has 2"}


@pytest.mark.parametrize("function", range(3), ids=["get_states", "get_derivatives",
                                                    "set_states"])
def test_wrong_nx_is_an_error(fmus, fmi_version, function):
    with open_fmu(fmus["AGV"], kind="ME") as o:
        name = o.prefix + STATE_FUNCTIONS[fmi_version][function]
        values = (ctypes.c_double * 5)()
        assert _fails(getattr(o.fmu, name), o.fmu.component, values, 5) == o.error
        assert WRONG_NX[fmi_version] in o.last_message


def test_negative_step_is_an_error(fmus, fmi_version):
    with open_fmu(fmus["AGV"]) as o:
        assert _fails(o.fmu.doStep, 0.0, -0.01) == o.error
        assert "communicationStepSize -0.01 is negative" in o.last_message
        o.fmu.doStep(0.0, 0.01)  # still usable


def test_communication_point_must_continue_the_previous_step(fmus, fmi_version):
    with open_fmu(fmus["AGV"]) as o:
        o.fmu.doStep(0.0, 0.01)
        assert _fails(o.fmu.doStep, 0.02, 0.01) == o.error
        assert "does not match the FMU's time 0.01" in o.last_message
        o.fmu.doStep(0.01, 0.01)


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_input_is_an_error_naming_it(fmus, fmi_version, value):
    with open_fmu(fmus["AGV"]) as o:
        assert _fails(o.set_real, [o.vr["u"]], [value]) == o.error
        assert "input 'u' is" in o.last_message
        assert o.get_real([o.vr["u"]]) == [0.0]


@pytest.mark.parametrize("when", ["instantiated", "initialization mode"],
                         ids=["instantiated", "initializing"])
def test_nan_in_the_equations_names_the_variable(fmus, fmi_version, when):
    # M = 0 divides by zero in eq. A1: the derivative of dy is not finite; M set before or in
    # Initialization Mode
    with open_fmu(fmus["AGV"], initialize=False) as o:
        if when == "instantiated":
            o.set_real([o.vr["M"]], [0.0])
        _enter_initialization_mode(o)
        if when == "initialization mode":
            o.set_real([o.vr["M"]], [0.0])
        assert _fails(o.fmu.exitInitializationMode) == o.error
        assert "derivative 'der(dy)' is NaN" in o.last_message


def test_outputs_and_fixed_parameters_cannot_be_set(fmus, fmi_version):
    with open_fmu(fmus["AGV"]) as o:
        assert _fails(o.set_real, [o.vr["der(dy)"]], [1.0]) == o.error
        assert "computed by the FMU" in o.last_message
        assert _fails(o.set_real, [o.vr["M"]], [1.2]) == o.error
        assert "parameter 'M' is fixed" in o.last_message


def test_interface_specific_functions_are_refused(fmus, fmi_version):
    with open_fmu(fmus["AGV"]) as o:
        for name in STATE_FUNCTIONS[fmi_version][:2]:
            function = o.c_function(name)  # fmpy binds them for Model Exchange only
            function.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
            values = (ctypes.c_double * 2)()
            assert function(o.fmu.component, values, 2) == o.error
            assert f"{o.prefix}{name} is a Model Exchange function" in o.last_message
    with open_fmu(fmus["AGV"], kind="ME") as o:
        if fmi_version == "2.0":
            do_step = o.c_function("DoStep")  # fmpy binds it for Co-Simulation only
            do_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double, ctypes.c_int]
            assert do_step(o.fmu.component, 0.0, 0.1, 1) == o.error
        else:
            flag, last = fmi3Boolean(), fmi3Float64()
            assert _fails(o.fmu.fmi3DoStep, o.fmu.component, 0.0, 0.1, True, ctypes.byref(flag),
                          ctypes.byref(flag), ctypes.byref(flag), ctypes.byref(last)) == o.error
        assert (f"{o.prefix}DoStep must not be called in state 'continuous-time mode'"
                in o.last_message)


def test_wrong_guid_refuses_to_instantiate(fmus, fmi_version):
    """The GUID (FMI 2.0) or instantiation token (FMI 3.0) must be the FMU's own."""
    for token in ("{00000000-0000-0000-0000-000000000000}", "{not-this-fmu}"):
        with pytest.raises(Exception, match="Failed to instantiate"):
            with open_fmu(fmus["AGV"], token=token):
                pass


# ------------------------------------------------------ FMU state, both versions --

#: Per model: (start values, input, its angular frequency, outputs, steps, step size).
#: The FMI 3.0 builds also give ``time`` (the independent variable).
CONTINUATIONS = {
    "Planar3Robot": (None, "u1", 3.0, ["beta1", "beta2", "beta3", "dbeta1", "y1", "y2"], 50, 0.01),
    "AGV": ({"y": 0.4}, "u", 1.0, ["y", "dy"], 20, 0.05),
    "ScalarTV": ({"y": 0.4}, "u", 1.0, ["y", "dy"], 20, 0.05),
}


def _run(o, model: str, t0: float) -> np.ndarray:
    _, u, omega, outputs, steps, h = CONTINUATIONS[model]
    names = outputs + (["time"] if o.version == "3.0" else [])
    rows = []
    for n in range(steps):
        o.set_real([o.vr[u]], [math.sin(omega * (t0 + n * h))])
        o.fmu.doStep(t0 + n * h, h)
        rows.append(o.get_real([o.vr[name] for name in names]))
    return np.array(rows)


@pytest.mark.parametrize("fmi_version, model", version_models(["Planar3Robot"], FMI3_MODELS))
def test_get_and_set_fmu_state_reproduces_the_continuation(plant_fmus_by_version, fmi_version,
                                                           model):
    start, *_, steps, h = CONTINUATIONS[model]
    with open_fmu(plant_fmus_by_version[fmi_version][model], start=start) as o:
        _run(o, model, 0.0)
        saved = o.get_state()
        first = _run(o, model, steps * h)
        o.set_state(saved)
        second = _run(o, model, steps * h)
        assert np.array_equal(first, second)
        assert not np.allclose(first[0], first[-1])  # it really moved

        serialized = o.serialize_state(saved)
        o.free_state(saved)
        restored = o.deserialize_state(serialized)
        o.set_state(restored)
        assert np.array_equal(_run(o, model, steps * h), first)
        o.free_state(restored)
        assert _fails(o.deserialize_state, b"x" * len(serialized)) == o.error
        assert "not a state of this FMU" in o.last_message


def test_deserializing_foreign_bytes_is_an_error(fmus, fmi_version):
    with open_fmu(fmus["AGV"]) as o:
        saved = o.get_state()
        serialized = bytearray(o.serialize_state(saved))
        serialized[0] ^= 0xFF
        assert _fails(o.deserialize_state, bytes(serialized)) == o.error
        assert "not a state of this FMU" in o.last_message
        assert _fails(o.deserialize_state, bytes(serialized[:10])) == o.error
        o.free_state(saved)


# -------------------------------------------------------------- FMI 2.0 builds only --

def test_null_arrays_with_nonzero_nvr_are_errors(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.fmi2GetReal(o.fmu.component, None, 1, None)
        assert "is NULL" in o.last_message


def test_overflow_during_a_step_is_an_error_naming_the_variable(plant_fmus):
    # exp(v1 / vT) overflows for v1 = 30 V: the BJT's currents become infinite
    with open_fmu(plant_fmus["BJTBias"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.setReal([o.vr["v1"]], [30.0])
            o.fmu.doStep(0.0, 0.01)
        assert "output 'i1' is infinite" in o.last_message


def test_unknown_log_category_is_an_error(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.setDebugLogging(True, ["logNothing"])
        assert "unknown log category 'logNothing'" in o.last_message
        o.fmu.setDebugLogging(True, ["logCalls"])
        o.fmu.doStep(0.0, 0.01)
        assert o.messages[-1] == "logCalls: fmi2DoStep"


def test_directional_derivatives_match_the_analytic_jacobian(plant_fmus):
    y, dy, u = 0.7, -0.3, 0.4
    M, K, g0 = 1.2, 2.0, 5.0
    with open_fmu(plant_fmus["AGV"], kind="ME", start={"M": M, "K": K, "u": u}) as o:
        o.fmu.setContinuousStates((ctypes.c_double * 2)(y, dy), 2)
        unknown = [o.vr["der(y)"], o.vr["der(dy)"]]
        d_by_y = o.fmu.getDirectionalDerivative(unknown, [o.vr["y"]], [1.0])
        d_by_dy = o.fmu.getDirectionalDerivative(unknown, [o.vr["dy"]], [1.0])
        d_by_u = o.fmu.getDirectionalDerivative(unknown, [o.vr["u"]], [2.0])
    assert d_by_y == pytest.approx([0.0, -g0 * math.cos(y)], abs=1e-9)
    assert d_by_dy == pytest.approx([1.0, -K / M], abs=1e-9)
    assert d_by_u == pytest.approx([0.0, 2.0 / M], abs=1e-9)


def _knowns_and_unknowns(md):
    knowns = [v for v in md.modelVariables if v.causality == "input"] + \
        [d.variable.derivative for d in md.derivatives]
    unknowns = md.outputs + md.derivatives
    return knowns, unknowns


@pytest.mark.parametrize("model", ["AGV", "AGVDCMotor", "BJTBias", "Planar3Kinematics",
                                   "Planar3Robot", "ScalarTV"])
def test_declared_dependencies_match_the_equations(plant_fmus, model):
    """Each ModelStructure dependency list is exactly the knowns that change the unknown."""
    rng = np.random.default_rng(1)
    with open_fmu(plant_fmus[model], kind="ME") as o:
        md = o.md
        knowns, unknowns = _knowns_and_unknowns(md)
        n_states = len(md.derivatives)
        seen = {(u.variable.name, k.name): 0.0 for u in unknowns for k in knowns}
        for _ in range(3):
            inputs = [k for k in knowns if k.causality == "input"]
            # small random values around the starts keep exp() of the BJT finite
            o.fmu.setReal([k.valueReference for k in inputs],
                          [float(k.start) + 0.05 * rng.standard_normal() for k in inputs])
            if n_states:
                x = (ctypes.c_double * n_states)(*(0.5 * rng.standard_normal(n_states)))
                o.fmu.setContinuousStates(x, n_states)
            for k in knowns:
                d = o.fmu.getDirectionalDerivative([u.variable.valueReference for u in unknowns],
                                                   [k.valueReference], [1.0])
                for u, value in zip(unknowns, d):
                    seen[(u.variable.name, k.name)] = max(seen[(u.variable.name, k.name)], abs(value))
        for u in unknowns:
            declared = {d.name for d in (u.dependencies or [])}
            for k in knowns:
                effect = seen[(u.variable.name, k.name)]
                if k.name in declared:
                    assert effect > 1e-12, f"{u.variable.name} is declared to depend on {k.name}"
                else:
                    assert effect < 1e-9, f"{u.variable.name} depends on {k.name} (undeclared)"


# -------------------------------------------------------------- FMI 3.0 builds only --

def test_fmi3_value_references_are_checked_against_time_and_the_types(fmus3):
    with open_fmu(fmus3["AGV"]) as o:
        assert _fails(o.fmu.getFloat64, [o.vr["time"] + 1]) == fmi3Error
        assert _fails(o.fmu.getBoolean, [o.vr["u"]]) == fmi3Error
        assert "'u' (value reference 4) is a Float64, not a Boolean" in o.last_message
        assert _fails(o.fmu.setString, [o.vr["u"]], ["x"]) == fmi3Error
        assert _fails(o.fmu.getClock, [0]) == fmi3Error
        # empty requests of the unused types are fine
        assert o.fmu.getInt64([]) == [] and o.fmu.getFloat32([]) == []


def test_values_count_must_match_the_value_references(fmus3):
    with open_fmu(fmus3["AGV"]) as o:
        assert _fails(o.fmu.getFloat64, [o.vr["y"]], 2) == fmi3Error
        assert "nValues = 2, but 1 value references were given" in o.last_message


def test_time_is_the_independent_variable(fmus3):
    with open_fmu(fmus3["ScalarTV"]) as o:
        t = o.vr["time"]
        assert o.fmu.getFloat64([t]) == [0.0]
        o.fmu.doStep(0.0, 0.25)
        o.fmu.doStep(0.25, 0.5)
        assert o.fmu.getFloat64([t]) == [0.75]
        assert _fails(o.fmu.setFloat64, [t], [1.0]) == fmi3Error
        assert "independent variable 'time'" in o.last_message
    with open_fmu(fmus3["ScalarTV"], kind="ME") as o:
        o.fmu.setTime(1.5)
        assert o.fmu.getFloat64([o.vr["time"]]) == [1.5]


def test_fmi3_event_mode_and_state_counts(fmus3):
    """Event Mode not asked for at instantiation; the counts of states and event indicators."""
    with open_fmu(fmus3["AGV"]) as o:
        assert _fails(o.fmu.fmi3EnterEventMode, o.fmu.component) == fmi3Error
        assert "eventModeUsed = false" in o.last_message
    with open_fmu(fmus3["AGV"], kind="ME") as o:
        assert o.fmu.getNumberOfContinuousStates() == 2
        assert o.fmu.getNumberOfEventIndicators() == 0


def test_features_not_provided_are_errors(fmus3):
    with open_fmu(fmus3["AGV"]) as o:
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


def test_scheduled_execution_refuses_to_instantiate(fmus3):
    path = fmus3["AGV"]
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


def test_event_mode_in_co_simulation(fmus3):
    with open_fmu(fmus3["AGV"], event_mode=True, start={"y": 0.3}) as o:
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


def test_fmu_state_in_model_exchange(fmus3):
    with open_fmu(fmus3["AGV"], kind="ME", start={"y": 0.4}) as o:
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


@pytest.mark.parametrize("kind", ["CS", "ME"])
def test_directional_derivatives_match_the_fmi2_build(plant_fmus_by_version, kind):
    start = {"y": 0.4, "dy": -0.3}
    knowns = ["y", "dy", "u", "M"]
    with open_fmu(plant_fmus_by_version["3.0"]["AGV"], kind=kind, start=start) as o3, \
            open_fmu(plant_fmus_by_version["2.0"]["AGV"], kind=kind, start=start) as o2:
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


def test_a_float64_read_as_int32_is_an_error(fmus3):
    """fmpy binds every FMI 3.0 function at load; a direct call with typed arrays is refused."""
    with open_fmu(fmus3["ScalarTV"]) as o:
        values = (fmi3Int32 * 1)()
        vr = (fmi3ValueReference * 1)(o.vr["u"])
        assert _fails(o.fmu.fmi3GetInt32, o.fmu.component, vr, 1, values, 1) == fmi3Error


# ----------------- the declaration's other features: the Cart test plant, both versions --

def test_cart_passes_fmpy_validation(cart):
    from fmpy.validation import validate_fmu

    assert validate_fmu(str(cart)) == []


def test_model_exchange_refuses_a_discrete_input_outside_event_mode(cart, fmi_version):
    """What FMI requires (and what a master that sets it in continuous-time mode meets)."""
    with open_fmu(cart, kind="ME") as o:  # in continuous-time mode
        assert _fails(o.set_real, [o.vr["gear"]], [2.0]) == o.error
        assert ("'gear' is a discrete input: Model Exchange sets it in Event Mode only"
                in o.last_message)
        o.set_real([o.vr["u"]], [1.0])  # a continuous input is fine
        o.fmu.enterEventMode()
        o.set_real([o.vr["gear"]], [2.0])
        if fmi_version == "3.0":
            o.fmu.updateDiscreteStates()
        else:
            o.fmu.newDiscreteStates()
        o.fmu.enterContinuousTimeMode()
        o.fmu.setContinuousStates((ctypes.c_double * 2)(0.0, 0.0), 2)
        derivatives = (ctypes.c_double * 2)()
        o.fmu.getDerivatives(derivatives, 2) if fmi_version == "2.0" else \
            o.fmu.getContinuousStateDerivatives(derivatives, 2)
        assert list(derivatives) == [0.0, 2.0 * 1.0 / 2.0]  # gear u / m
    with open_fmu(cart) as o:  # Co-Simulation: any time
        o.set_real([o.vr["gear"]], [2.0])


def test_integer_and_boolean_outputs_and_their_types(cart, fmi_version):
    with open_fmu(cart) as o:
        o.set_real([o.vr["gear"]], [-2.6])
        if fmi_version == "2.0":
            assert o.fmu.getInteger([o.vr["gear_number"]]) == [-3]
            assert o.fmu.getBoolean([o.vr["reversing"]]) == [True]
        else:
            assert o.fmu.getInt32([o.vr["gear_number"]]) == [-3]
            assert o.fmu.getBoolean([o.vr["reversing"]]) == [True]
        assert _fails(o.get_real, [o.vr["gear_number"]]) == o.error
        kind = "an Integer" if fmi_version == "2.0" else "an Int32"
        assert f"'gear_number' (value reference 10) is {kind}, not" in o.last_message


def test_an_array_is_one_value_reference_in_fmi3_and_its_elements_in_fmi2(cart, fmi_version):
    with open_fmu(cart, start={"x[1]" if fmi_version == "2.0" else "m": 2.0}) as o:
        if fmi_version == "3.0":
            x = o.vr["x"]
            assert o.fmu.getFloat64([x], 2) == [0.0, 0.0]
            assert _fails(o.fmu.getFloat64, [x]) == fmi3Error  # nValues must count both
            assert "(with 2 values)" in o.last_message
            assert _fails(o.fmu.getFloat64, [x + 1]) == fmi3Error  # not a value reference
            d = o.fmu.getDirectionalDerivative([o.vr["der(x)"]], [x], [0.0, 1.0], 2)
            assert d == pytest.approx([1.0, -0.5 / 2.0], abs=1e-8)  # d der(x) / d x[2]
        else:
            assert o.get_real([o.vr["x[1]"], o.vr["x[2]"]]) == [2.0, 0.0]


def test_the_fmu_asks_to_end_when_its_output_is_positive(cart, fmi_version):
    """FMI 2.0 Co-Simulation: fmi2Discard and fmi2Terminated; FMI 3.0: terminateSimulation."""
    with open_fmu(cart, start={"stop_position": 0.0, "u": 1.0}) as o:
        if fmi_version == "2.0":
            from fmpy.fmi2 import fmi2Discard, fmi2LastSuccessfulTime, fmi2Terminated

            status = o.c_function("DoStep")(o.fmu.component, 0.0, 0.1, 1)  # fmpy raises
            assert status == fmi2Discard and o.fmu.getBooleanStatus(fmi2Terminated)
            assert o.fmu.getRealStatus(fmi2LastSuccessfulTime) == pytest.approx(0.1)
            assert o.get_real([o.vr["beyond"]])[0] > 0
        else:
            _, terminate, _, last = o.fmu.doStep(0.0, 0.1)
            assert terminate and last == pytest.approx(0.1)


def test_a_discrete_output_may_not_depend_on_a_state(tmp_path):
    from fmi_pd.build import load_declaration
    from fmi_pd.errors import InputError
    from helpers.feature_fmus import CART

    model = tmp_path / "Cart"
    shutil.copytree(CART, model)
    toml = model / "model.toml"
    toml.write_text(toml.read_text().replace('depends = ["gear"]', 'depends = ["x"]', 1))
    with pytest.raises(InputError, match="Integer output 'gear_number' depends on 'x': it is "
                                         "discrete, so it may depend only on discrete inputs"):
        load_declaration(model)
