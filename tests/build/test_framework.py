"""The FMI 2.0 framework under misuse, state save/restore and directional derivatives."""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import fmi2Error

from helpers.fmi_harness import open_fmu


def _status(exc: FMICallException) -> int:
    return exc.status


# ------------------------------------------------------------------------ misuse --

def test_do_step_before_initialization_is_an_error(plant_fmus):
    with open_fmu(plant_fmus["AGV"], initialize=False) as o:
        with pytest.raises(FMICallException) as exc:
            o.fmu.doStep(0.0, 0.01)
        assert _status(exc.value) == fmi2Error
        assert "fmi2DoStep must not be called in state 'instantiated'" in o.last_message
        # the instance is still usable: the call sequence goes on normally
        o.fmu.setupExperiment(startTime=0.0)
        o.fmu.enterInitializationMode()
        o.fmu.exitInitializationMode()
        o.fmu.doStep(0.0, 0.01)


def test_unknown_value_reference_is_an_error(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.getReal([999])
        assert "unknown value reference 999" in o.last_message
        with pytest.raises(FMICallException):
            o.fmu.setReal([999], [1.0])
        with pytest.raises(FMICallException):
            o.fmu.getInteger([0])
        assert "only Real variables" in o.last_message


@pytest.mark.parametrize("function", ["fmi2GetContinuousStates", "fmi2GetDerivatives",
                                      "fmi2SetContinuousStates"])
def test_wrong_nx_is_an_error(plant_fmus, function):
    with open_fmu(plant_fmus["AGV"], kind="ME") as o:
        values = (ctypes.c_double * 5)()
        with pytest.raises(FMICallException) as exc:
            getattr(o.fmu, function)(o.fmu.component, values, 5)
        assert _status(exc.value) == fmi2Error
        assert "nx = 5, but this FMU has 2 continuous states" in o.last_message


def test_null_arrays_with_nonzero_nvr_are_errors(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.fmi2GetReal(o.fmu.component, None, 1, None)
        assert "is NULL" in o.last_message


def test_negative_step_is_an_error(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.doStep(0.0, -0.01)
        assert "negative" in o.last_message
        o.fmu.doStep(0.0, 0.01)  # still usable


def test_communication_point_must_continue_the_previous_step(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        o.fmu.doStep(0.0, 0.01)
        with pytest.raises(FMICallException):
            o.fmu.doStep(0.02, 0.01)
        assert "does not match the FMU's time 0.01" in o.last_message
        o.fmu.doStep(0.01, 0.01)


@pytest.mark.parametrize("value", [math.nan, math.inf])
def test_non_finite_input_is_an_error_naming_it(plant_fmus, value):
    with open_fmu(plant_fmus["AGV"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.setReal([o.vr["u"]], [value])
        assert "input 'u'" in o.last_message
        assert o.fmu.getReal([o.vr["u"]]) == [0.0]


def test_nan_in_the_equations_names_the_variable(plant_fmus):
    # M = 0 divides by zero in eq. A1: the derivative of dy is not finite
    with open_fmu(plant_fmus["AGV"], initialize=False) as o:
        o.fmu.setupExperiment(startTime=0.0)
        o.fmu.enterInitializationMode()
        o.fmu.setReal([o.vr["M"]], [0.0])
        with pytest.raises(FMICallException):
            o.fmu.exitInitializationMode()
        assert "derivative 'der(dy)' is" in o.last_message


def test_overflow_during_a_step_is_an_error_naming_the_variable(plant_fmus):
    # exp(v1 / vT) overflows for v1 = 30 V: the BJT's currents become infinite
    with open_fmu(plant_fmus["BJTBias"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.setReal([o.vr["v1"]], [30.0])
            o.fmu.doStep(0.0, 0.01)
        assert "output 'i1' is infinite" in o.last_message


def test_outputs_and_fixed_parameters_cannot_be_set(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.setReal([o.vr["der(dy)"]], [1.0])
        assert "computed by the FMU" in o.last_message
        with pytest.raises(FMICallException):
            o.fmu.setReal([o.vr["M"]], [1.2])
        assert "parameter 'M' is fixed" in o.last_message


def test_model_exchange_functions_refused_in_co_simulation(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        get_derivatives = o.fmu.dll.fmi2GetDerivatives  # fmpy binds it for ME only
        get_derivatives.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t]
        values = (ctypes.c_double * 2)()
        assert get_derivatives(o.fmu.component, values, 2) == fmi2Error
        assert "Model Exchange function" in o.last_message


def test_wrong_guid_refuses_to_instantiate(plant_fmus, monkeypatch):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(plant_fmus["AGV"]))
    fmu = FMU2Slave(guid="{00000000-0000-0000-0000-000000000000}",
                    unzipDirectory=extract(str(plant_fmus["AGV"])),
                    modelIdentifier=md.coSimulation.modelIdentifier)
    with pytest.raises(Exception, match="Failed to instantiate"):
        fmu.instantiate()
    fmu.freeLibrary()


def test_unknown_log_category_is_an_error(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        with pytest.raises(FMICallException):
            o.fmu.setDebugLogging(True, ["logNothing"])
        assert "unknown log category 'logNothing'" in o.last_message
        o.fmu.setDebugLogging(True, ["logCalls"])
        o.fmu.doStep(0.0, 0.01)
        assert o.messages[-1] == "logCalls: fmi2DoStep"


# ------------------------------------------------------------- FMU state -------

def _run(o, t0: float, steps: int, h: float, outputs: list[int]) -> np.ndarray:
    rows = []
    for n in range(steps):
        o.fmu.setReal([o.vr["u1"]], [math.sin(3 * (t0 + n * h))])
        o.fmu.doStep(t0 + n * h, h)
        rows.append(o.fmu.getReal(outputs))
    return np.array(rows)


def test_get_and_set_fmu_state_reproduces_the_continuation(plant_fmus):
    with open_fmu(plant_fmus["Planar3Robot"]) as o:
        out = [o.vr[n] for n in ("beta1", "beta2", "beta3", "dbeta1", "y1", "y2")]
        _run(o, 0.0, 50, 0.01, out)
        saved = o.fmu.getFMUstate()
        first = _run(o, 0.5, 50, 0.01, out)
        o.fmu.setFMUstate(saved)
        second = _run(o, 0.5, 50, 0.01, out)
        assert np.array_equal(first, second)
        assert not np.allclose(first[0], first[-1])  # it really moved

        serialized = o.fmu.serializeFMUstate(saved)
        restored = o.fmu.deSerializeFMUstate(serialized)
        o.fmu.setFMUstate(restored)
        third = _run(o, 0.5, 50, 0.01, out)
        assert np.array_equal(first, third)
        o.fmu.freeFMUstate(saved)
        o.fmu.freeFMUstate(restored)


def test_deserializing_foreign_bytes_is_an_error(plant_fmus):
    with open_fmu(plant_fmus["AGV"]) as o:
        saved = o.fmu.getFMUstate()
        serialized = bytearray(o.fmu.serializeFMUstate(saved))
        serialized[0] ^= 0xFF
        with pytest.raises(FMICallException):
            o.fmu.deSerializeFMUstate(bytes(serialized))
        assert "not a state of this FMU" in o.last_message
        with pytest.raises(FMICallException):
            o.fmu.deSerializeFMUstate(bytes(serialized[:10]))
        o.fmu.freeFMUstate(saved)


# ------------------------------------------------- directional derivatives -----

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
