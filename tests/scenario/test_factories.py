"""From block tables to blocks (``fmi_pd.scenario.factories``): every key of a
``[blocks.NAME]`` table is checked against the block's constructor (its signature and type
hints) and refused with one line naming the file, the table and the key; whatever a table
holds, building its loop raises nothing but InputError (property-based, hypothesis)."""

from __future__ import annotations

import collections.abc
import inspect
import re
import types
import typing
from pathlib import Path
from typing import Sequence

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmi_pd.blocks import BLOCK_TYPES
from fmi_pd.errors import InputError
from fmi_pd.scenario.factories import MAX_BLOCK_SIZE, build_loop
from fmi_pd.scenario.format import scenario_from_dict
from fmi_pd.sim import FMUBlock

_PLANT = {"fmu": "AGV", "u": ["u"], "d": ["d"], "y": ["y"], "dy": ["dy"]}

#: A valid table of every block type a scenario can build (ModelCompensation, LinearizingLaw
#: and ReferenceSignal take functions, which a scenario cannot give).
VALID = {
    "Constant": {"values": [1.0, 2.0], "names": ["a", "b"]},
    "Expression": {"expr": ["sin(t)", "t"], "sample_time": 0.01},
    "PiecewiseLinear": {"times": [0.0, 1.0], "values": [[0.0], [1.0]]},
    "ReferenceFilter": {"coefficients": [2.0, 3.0, 4.0]},
    "PDLaw": {"a": 5.0, "G": [[1.0, 0.0], [0.0, 2.0]], "compensation": True},
    "Gain": {"K": [[1.0, 2.0]], "m": 2},
    "Sum": {"terms": {"r": 1.0, "y": -1.0}, "m": 3, "output": "e"},
    "ZeroOrderHold": {"T": 0.01},
    "RealDerivative": {"tau": 0.1, "initial": 0.5},
    "UniformNoise": {"amplitude": [0.1, 0.2], "m": 2, "seed": 3},
    "PWM": {"period": 0.01, "u_max": 10.0, "quantize": False},
    "DCMotor": {"R": 1.0, "L": 0.1},
    "InverseDynamicsPID": {"Kp": 3.0, "sample_time": 0.01},
    "FeedbackLinearizationLaw": {"g0": 5.0},
    "OneStepMPC": {"T": 0.1, "reference": "sin(t)", "A": [[0.0, 1.0], [0.0, -2.0]]},
    "SignLaw": {"amplitude": 2.0},
    "Impedance": {"Ka": [[2.0, 0.0], [0.0, 2.0]], "Ke": 5.0, "m": 2},
    "InversionScheme": {"a": 10.0, "q0": [0.0, 1.0]},
    "FMU": {"fmu": "BJTBias", "kind": "ME", "outputs": [], "jacobian": [["c1", "c2"], ["v1", "v2"]]},
}


def _scenario(blocks: dict) -> object:
    return scenario_from_dict({"scenario": {"stop_time": 1.0, "step": 1e-3}, "plant": _PLANT,
                               "blocks": blocks}, Path("s.toml"))


def _refused(table: dict) -> str:
    with pytest.raises(InputError) as refusal:
        build_loop(_scenario({"b": table}))
    message = str(refusal.value)
    assert "\n" not in message and message.startswith("s.toml [blocks.b"), message
    return message


@pytest.mark.parametrize("kind", VALID)
def test_a_valid_table_of_every_block_type_builds(kind):
    loop = build_loop(_scenario({"b": {"type": kind, **VALID[kind]}}))
    assert "b" in loop.blocks


@pytest.mark.parametrize("table", [{"type": "ModelCompensation", "F": 1.0},
                                   {"type": "LinearizingLaw", "a": 5.0, "F": 1.0},
                                   {"type": "ReferenceSignal"}], ids=lambda t: t["type"])
def test_blocks_that_take_functions_say_so(table):
    assert re.search(r"missing \(a function \(it cannot be given in a scenario\)\)",
                     _refused(table))


def _with(block: str, /, **keys) -> dict:
    return {"type": block, **VALID[block], **keys}


@pytest.mark.parametrize("table, message", [
    # wrong types: numbers, lists, matrices, booleans, strings, tables
    (_with("PDLaw", a="5"), r"\[blocks\.b\] a: must be a finite number, got '5'"),
    (_with("PDLaw", a=float("nan")), r"\[blocks\.b\] a: must be a finite number, got nan"),
    (_with("PDLaw", G="three"), r"\[blocks\.b\] G: must be a finite number, .* got 'three'"),
    (_with("PDLaw", G=[[1.0, 2.0], [3.0]]), r"\[blocks\.b\] G: must be .*a matrix"),
    (_with("PDLaw", G=float("inf")), r"\[blocks\.b\] G: must be"),
    (_with("PDLaw", compensation=1), r"\[blocks\.b\] compensation: must be true or false, got 1"),
    (_with("PDLaw", m=2.0), r"\[blocks\.b\] m: must be an integer, got 2\.0"),
    (_with("PDLaw", sample_time="x"), r"\[blocks\.b\] sample_time: must be a finite number"),
    (_with("PDLaw", sample_time=-0.01), r"\[blocks\.b\] sample_time: must be > 0, got -0\.01"),
    (_with("PDLaw", sample_time=0), r"\[blocks\.b\] sample_time: must be > 0, got 0"),
    (_with("PDLaw", G={"form": "jacobian_transpose", "g": True}), r"\[blocks\.b\.G\] g: must be"),
    (_with("PDLaw", G={"form": "nope", "g": 1.0}), r"\[blocks\.b\.G\] form: must be one of"),
    # its J comes in as m^2 inputs: m = 1000 would be a million ports (it once took minutes)
    (_with("PDLaw", G={"form": "jacobian_transpose", "g": 1.0, "m": MAX_BLOCK_SIZE}),
     r"\[blocks\.b\.G\] m: must be <= 31"),
    (_with("Sum", terms={"r": "x"}), r"terms: must be a table of name = a finite number"),
    (_with("Sum", terms=[1.0]), r"terms: must be a table of name = a finite number"),
    (_with("Sum", output=3), r"\[blocks\.b\] output: must be a string, got 3"),
    (_with("Sum", m=MAX_BLOCK_SIZE + 1), r"\[blocks\.b\] m: must be <= 1000"),
    (_with("Sum", m=0), r"\[blocks\.b\] m: must be >= 1, got 0"),
    (_with("Constant", names="d"), r"\[blocks\.b\] names: must be a list of strings, got 'd'"),
    (_with("Constant", values=[1.0, "a"]), r"\[blocks\.b\] values: must be a finite number or a "
                                           r"list of finite numbers"),
    (_with("UniformNoise", seed=-1), r"\[blocks\.b\] seed: must be >= 0"),
    (_with("OneStepMPC", reference="sin("), r"\[blocks\.b\] reference: expression 'sin\(': "
                                            r"syntax error"),
    (_with("OneStepMPC", reference=1.0), r"reference: must be an expression of t \(a string\)"),
    (_with("OneStepMPC", A=[[1.0, 2.0], [3.0]]), r"\[blocks\.b\] A: must be a matrix"),
    (_with("Expression", expr="x + 1"), r"\[blocks\.b\] expr: expression 'x \+ 1': unknown name"),
    (_with("Expression", expr=[1]), r"\[blocks\.b\] expr: must be an expression of t"),
    (_with("Expression", function="t"), r"\[blocks\.b\] function: unknown key"),
    (_with("FMU", jacobian=[["c1"]]), r"\[blocks\.b\] jacobian: must be a list of 2 \(a list of "
                                      r"strings, a list of strings\)"),
    (_with("FMU", start={"v1": "x"}), r"\[blocks\.b\] start: must be a table of name = a finite"),
    (_with("FMU", fmu=3), r"\[blocks\.b\] fmu: must be the name of an FMU file"),
    (_with("FMU", logging_on="yes"), r"\[blocks\.b\] logging_on: must be true or false"),
    # unknown and missing keys
    (_with("Gain", colour=1), r"\[blocks\.b\] colour: unknown key \(allowed: K, input, m, "
                              r"output, type\)"),
    ({"type": "ZeroOrderHold"}, r"\[blocks\.b\] T: missing \(a finite number\)"),
    ({"type": "Nope"}, r"\[blocks\.b\] type: unknown type 'Nope'"),
    # values of the right types that the constructor refuses: one line, never a traceback
    (_with("ZeroOrderHold", T=-1.0), r"\[blocks\.b\]: ZeroOrderHold: T must be > 0"),
    (_with("PWM", u_max=-1.0), r"\[blocks\.b\]: PWM: need period > 0 and u_max > u_min"),
    (_with("Impedance", Ka=[[1.0, 2.0, 3.0]]), r"\[blocks\.b\]: Impedance: Ka must be square"),
    (_with("Impedance", Ka=[[0.0, 0.0], [0.0, 0.0]]), r"\[blocks\.b\]: Impedance: .*[Ss]ingular"),
    (_with("PiecewiseLinear", times=[1.0, 0.0]), r"\[blocks\.b\]: PiecewiseLinear: times must "
                                                 r"be strictly increasing"),
    (_with("RealDerivative", initial=[1.0, 2.0], m=3), r"\[blocks\.b\]: RealDerivative: "),
    (_with("InversionScheme", q0=[]), r"\[blocks\.b\]: .*vector size must be >= 1"),
    (_with("FMU", kind="XX"), r"\[blocks\.b\]: kind: must be 'CS' or 'ME'"),
    (_with("FMU", outputs=["nothing"]), r"\[blocks\.b\]: BJTBias\.fmu: outputs: has no variable "
                                        r"'nothing'"),
], ids=lambda v: v if isinstance(v, str) else v.get("type"))
def test_a_bad_key_is_refused_with_one_line_naming_it(table, message):
    assert re.search(message, _refused(table)), _refused(table)


# -------------------------------------------------------------------------------- fuzzing --

_ANY = st.recursive(
    st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1),
              st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=8)),
    lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=4), inner,
                                                               max_size=3), max_leaves=8)
_FLOATS = st.one_of(st.floats(-10.0, 10.0), st.sampled_from([0.0, -1.0, 1e-300, 1e300]))
_INTS = st.one_of(st.integers(-1, 4), st.sampled_from([MAX_BLOCK_SIZE, MAX_BLOCK_SIZE + 1]))
_NAMES = st.sampled_from(["r", "y", "u", "dy", "c1", "c2", "v1", "v2", "M", "x"])
_MATRICES = st.integers(0, 3).flatmap(
    lambda n: st.lists(st.lists(_FLOATS, min_size=n, max_size=n), max_size=3))
_RAGGED = st.lists(st.lists(_FLOATS, max_size=3), min_size=2, max_size=3)
_VECTORS = st.lists(_FLOATS, max_size=4)


def _values_for(hint) -> st.SearchStrategy:
    """Values of the kind the type hint `hint` takes (often good, sometimes not quite)."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        return st.one_of([_values_for(a) for a in args if a is not type(None)])
    if hint is bool:
        return st.booleans()
    if hint is int:
        return _INTS
    if hint is float:
        return _FLOATS
    if hint in (str, Path):
        return st.one_of(_NAMES, st.sampled_from(["sin(t)", "CS", "ME", "AGV", "BJTBias", ""]))
    if hint is np.ndarray or hint is Sequence or typing.get_origin(hint) is collections.abc.Callable:
        return st.one_of(_FLOATS, _VECTORS, _MATRICES, _RAGGED,
                         st.sampled_from(["sin(t)", "t", "(", "x"]))
    if origin is tuple:
        return st.lists(st.lists(_NAMES, max_size=2), min_size=2, max_size=2)
    if origin is collections.abc.Mapping:
        return st.dictionaries(_NAMES, _FLOATS, max_size=3)
    if origin is collections.abc.Sequence:
        item = args[0]
        if item is str:
            return st.lists(_NAMES, max_size=3)
        if typing.get_origin(item) is collections.abc.Sequence:
            return st.one_of(_MATRICES, _RAGGED)
        return _VECTORS
    return st.one_of(_FLOATS, _MATRICES, st.fixed_dictionaries(  # a gain G: or a table
        {"form": st.sampled_from(["jacobian_transpose", "jacobian_inverse", "x"]),
         "g": _FLOATS}, optional={"m": _INTS}))


@st.composite
def _block_tables(draw) -> dict:
    """A ``[blocks.b]`` table of a random type: keys of its constructor (and an unknown one),
    each with a value of the kind its type hint takes, or of any kind at all."""
    kind = draw(st.sampled_from([*BLOCK_TYPES, "FMU"]))
    cls = FMUBlock if kind == "FMU" else BLOCK_TYPES[kind]
    hints = typing.get_type_hints(cls.__init__)
    keys = [k for k in list(inspect.signature(cls.__init__).parameters)[1:]
            if k not in ("function", "fmu")]
    table = {"type": kind, **({"colour": 1} if draw(st.integers(0, 9)) == 0 else {})}
    for key in draw(st.lists(st.sampled_from(keys), max_size=5, unique=True)):
        table[key] = draw(st.one_of(_values_for(hints.get(key, float)), _ANY)
                          if draw(st.integers(0, 4)) == 0 else _values_for(hints.get(key, float)))
    if kind == "FMU" and draw(st.integers(0, 3)):
        table["fmu"] = draw(st.sampled_from(["AGV", "BJTBias"]))
    if kind == "Expression" and draw(st.integers(0, 3)):
        table["expr"] = draw(st.sampled_from(["sin(t)", ["t", "2*t"], "x", ""]))
    return table


@settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(table=_block_tables())
def test_any_block_table_builds_or_is_refused_with_an_input_error(table):
    try:
        build_loop(_scenario({"b": table}))
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("s.toml [blocks.b"), str(exc)
