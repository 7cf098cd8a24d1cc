"""What the variables of an FMU are (``fmi_pd.fmi.description``): scalars and the elements of
FMI 3.0 arrays, states counted by their dimensions (fixed, or a structural parameter's),
aliases, event indicators and interfaces, on FMUs made at test time."""

from __future__ import annotations


import pytest

from fmi_pd.errors import InputError
from fmi_pd.fmi import (
    aliases,
    distinct,
    find_element,
    interfaces,
    load_binary,
    n_event_indicators,
    n_states,
    no_scalar,
    parameter_values,
    read_description,
    state_names,
)
from fmi_pd.sim import FMUBlock, Loop
from helpers.feature_fmus import (
    alias_of_beyond,
    edited,
    event_indicator,
    scheduled_only,
    structural_dimensions,
)


def test_an_array_state_is_its_elements_in_both_versions(cart, fmi_version):
    """FMI 3.0: one array variable x of 2 elements; FMI 2.0: the scalars x[1], x[2]."""
    md = read_description(cart)
    assert state_names(md) == ["x[1]", "x[2]"] and n_states(md) == 2
    second = find_element(md, "x[2]")
    assert second.name == "x[2]" and second.is_real
    if fmi_version == "3.0":
        assert (second.variable.name, second.index, second.size) == ("x", 1, 2)
        assert no_scalar(md, "x") == "'x' is an array of 2 elements: name them, x[1] .. x[2]"
    else:
        assert (second.variable.name, second.index, second.size) == ("x[2]", 0, 1)
        assert no_scalar(md, "x") == "has no variable 'x'"
    assert find_element(md, "gear_number").type in ("Integer", "Int32")
    assert find_element(md, "x[3]") is None
    # a block's default outputs: the Real output scalars, an array's elements among them
    assert FMUBlock(cart, "CS").output_names == ("x[1]", "x[2]", "beyond")


def test_states_are_counted_by_a_structural_parameters_dimension(cart_fmus, tmp_path):
    """The state count comes from n's start value; the FMU then runs as before."""
    fmu = edited(cart_fmus["3.0"], tmp_path / "Cart.fmu", structural_dimensions)
    md = read_description(fmu)
    assert state_names(md) == ["x[1]", "x[2]"] and n_states(md) == 2
    results = []
    for path in (cart_fmus["3.0"], fmu):
        loop = Loop(step=0.01)
        loop.add("cart", FMUBlock(path, "ME", start={"u": 1.0}))
        results.append(loop.run(0.5)["cart.x[1]"])
        loop.close()
    assert results[0][-1] > 0 and results[0].tobytes() == results[1].tobytes()


def test_an_alias_is_one_column(cart, tmp_path, fmi_version):
    fmu = edited(cart, tmp_path / "Cart.fmu", alias_of_beyond(fmi_version))
    md = read_description(fmu)
    assert aliases(md) == {"overshoot": "beyond"}
    assert distinct(md, ["beyond", "x[2]", "overshoot"]) == ["beyond", "x[2]"]
    assert distinct(md, ["overshoot", "beyond"]) == ["overshoot"]  # the first name is kept
    block = FMUBlock(fmu, "CS")
    assert "overshoot" not in block.output_names and "beyond" in block.output_names
    loop = Loop(step=0.01)
    loop.add("cart", FMUBlock(fmu, "CS", start={"u": 1.0, "stop_position": 5.0},
                              outputs=["overshoot", "x[1]"]))
    result = loop.run(0.2)
    loop.close()
    assert result.dtype.names == ("time", "cart.overshoot", "cart.x[1]")
    # it reads beyond = x[1] - stop_position under its other name
    assert result["cart.overshoot"] == pytest.approx(result["cart.x[1]"] - 5.0, abs=1e-15)


def test_event_indicators_are_counted_and_refused_in_model_exchange(cart, fmi_version,
                                                                     tmp_path):
    fmu = edited(cart, tmp_path / "Cart.fmu", event_indicator(fmi_version))
    assert n_event_indicators(read_description(fmu)) == 1
    loop = Loop(step=0.01)
    loop.add("cart", FMUBlock(fmu, "ME"))
    with pytest.raises(Exception, match="has state events"):
        loop.run(0.1)
    loop.close()


def test_an_fmu_offering_only_scheduled_execution_is_read_but_not_run(cart_fmus, tmp_path):
    fmu = edited(cart_fmus["3.0"], tmp_path / "Clocked.fmu", scheduled_only)
    md = read_description(fmu)
    assert [short for short, _, _ in interfaces(md)] == ["SE"]
    with pytest.raises(InputError, match="offers only ScheduledExecution; fmi-pd runs FMUs "
                                         "through Model Exchange or Co-Simulation"):
        load_binary(fmu)
    with pytest.raises(InputError, match="has no Co-Simulation interface"):
        FMUBlock(fmu, "CS")


def test_parameter_values_are_the_numeric_scalar_parameters_starts(cart, fmi_version):
    """Read again from the XML itself: every scalar parameter of a numeric type with a start
    (FMI 2.0: a ScalarVariable's Real/Integer child, FMI 3.0: a Float64/Int32/... element)."""
    import zipfile

    from lxml import etree

    root = etree.fromstring(zipfile.ZipFile(cart).read("modelDescription.xml"))
    expected = {}
    for variable in root.iter("ScalarVariable", "Float64", "Float32", "Int32", "Int64"):
        if variable.get("causality") != "parameter":
            continue
        typed = variable if variable.tag != "ScalarVariable" else \
            next(child for child in variable if child.tag in ("Real", "Integer", "Boolean",
                                                              "String", "Enumeration"))
        if typed.tag in ("Boolean", "String") or typed.get("start") is None or \
                len(variable.findall("Dimension")):
            continue
        expected[variable.get("name")] = float(typed.get("start"))
    values = parameter_values(read_description(cart))
    assert values == expected
    assert {"m": 2.0, "c": 0.5, "stop_position": 1e6}.items() <= values.items()
