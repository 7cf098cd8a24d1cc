"""Mapping an FMU onto eq. 1: proposals, and checks that name the bad variable."""

from __future__ import annotations

import re
import sys

import pytest
from fmpy import read_model_description

from fmi_pd.cli import main
from fmi_pd.errors import InputError
from fmi_pd.plant.mapping import check_mapping, mapping_from_table, propose_mapping
from helpers.paths import THIRD_PARTY

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

@pytest.mark.parametrize("model, u, d, y, dy", [
    ("Planar3Robot", ["u1", "u2", "u3"], ["Fe1", "Fe2", "Fe3"], ["beta1", "beta2", "beta3"],
     ["dbeta1", "dbeta2", "dbeta3"]),
    ("AGV", ["u"], ["d"], ["y"], ["dy"]),
    ("AGVDCMotor", ["v"], ["d"], ["y"], ["dy"]),
    ("ScalarTV", ["u"], [], ["y"], ["dy"]),
])
def test_proposal_of_a_built_in_plant_is_a_valid_mapping(plant_fmus, model, u, d, y, dy):
    md = read_model_description(str(plant_fmus[model]))
    table = tomllib.loads(propose_mapping(md, model))["plant"]
    assert (table["u"], table["d"], table["y"], table["dy"]) == (u, d, y, dy)
    mapping = mapping_from_table(table)
    check_mapping(mapping, md)


def test_robot_proposal_finds_jacobian_gravity_and_payload_box(plant_fmus):
    md = read_model_description(str(plant_fmus["Planar3Robot"]))
    table = tomllib.loads(propose_mapping(md, "Planar3Robot"))["plant"]
    assert table["jacobian"] == [f"J{i}{j}" for i in (1, 2, 3) for j in (1, 2, 3)]
    assert table["gravity"] == ["ug1", "ug2", "ug3"]
    assert table["uncertain"] == {"p1": [0.0, 1.0], "p2": [0.0, 0.1]}


@pytest.mark.skipif(not THIRD_PARTY.is_dir(), reason="shared/third_party_fmus is not beside the clone")
def test_proposal_for_the_dymola_mechanics_pairs_angles_with_speeds():
    md = read_model_description(str(THIRD_PARTY / "edrive_mass.fmu"))
    table = tomllib.loads(propose_mapping(md, "edrive_mass.fmu"))["plant"]
    assert table["y"] == ["phiA", "phiB"] and table["dy"] == ["wA", "wB"]


@pytest.mark.parametrize("change, message", [
    ({"u": ["y"]}, "'y' is an output \\(Real\\), not an input"),
    ({"u": ["nope"]}, "has no variable 'nope'"),
    ({"y": ["u"]}, "'u' is an input \\(Real\\); an output"),
    ({"uncertain": {"u": [0, 1]}}, "'u' is an input \\(Real\\), not a parameter"),
    ({"d": ["u"]}, "'u' is both in u and in d"),
])
def test_check_names_the_bad_variable(plant_fmus, change, message):
    md = read_model_description(str(plant_fmus["AGV"]))
    table = {"fmu": "AGV", "u": ["u"], "d": ["d"], "y": ["y"], "dy": ["dy"], **change}
    with pytest.raises(InputError, match=message):
        check_mapping(mapping_from_table(table), md)


@pytest.mark.parametrize("table, message", [
    ({"u": ["u"], "y": ["y"], "dy": ["dy"]}, "fmu: missing"),
    ({"fmu": "AGV", "u": ["u"], "y": ["y", "dy"], "dy": ["dy"]}, "1 rates for 2 outputs"),
    ({"fmu": "AGV", "u": ["u"], "y": ["y"], "dy": ["dy"], "colour": 1}, "colour: unknown key"),
    ({"fmu": "AGV", "u": ["u"], "y": ["y"], "dy": ["dy"], "uncertain": {"M": [2, 1]}},
     "[plant.uncertain] M: min 2 is greater than max 1"),
    ({"fmu": "AGV", "u": "u", "y": ["y"], "dy": ["dy"], "parameters": {"M": "heavy"}},
     "[plant.parameters] M: must be a finite number"),
    ({"fmu": "AGV", "u": [1], "y": ["y"], "dy": ["dy"]}, "u: must be a string or a list of strings"),
])
def test_malformed_tables_name_the_field(table, message):
    with pytest.raises(InputError, match=re.escape(message)):
        mapping_from_table(table)


def test_cli_map_prints_the_proposal(capsys):
    assert main(["map", "ScalarTV"]) == 0
    assert 'y = ["y"]' in capsys.readouterr().out


# ------------------------------------------- FMUs with other types, arrays, no inputs --

@pytest.mark.parametrize("change, message", [
    ({"y": ["x"], "dy": ["x[2]"]}, "'x' is an array of 2 elements: name them, x[1] .. x[2]"),
    ({"u": ["gear_number"]}, "'gear_number' is Int32, a Real (FMI 2.0) or Float64 (FMI 3.0) "
                             "is needed"),
    ({"record": ["colour"]}, "record: Cart has no variable 'colour'"),
])
def test_check_names_arrays_and_other_types(cart_fmus, change, message):
    md = read_model_description(str(cart_fmus["3.0"]))
    table = {"fmu": "Cart", "u": ["u"], "y": ["x[1]"], "dy": ["x[2]"], **change}
    with pytest.raises(InputError, match=re.escape(message)):
        check_mapping(mapping_from_table(table), md)


def test_elements_and_records_of_other_types_are_a_valid_mapping(cart, fmi_version):
    md = read_model_description(str(cart))
    mapping = mapping_from_table({"fmu": "Cart", "u": ["u"], "y": ["x[1]"], "dy": ["x[2]"],
                                  "record": ["gear_number", "reversing"]})
    check_mapping(mapping, md)
    assert mapping.record == ("gear_number", "reversing")
    proposal = propose_mapping(md, "Cart.fmu")
    table = tomllib.loads(proposal)["plant"]
    assert table["u"] == ["u"]  # gear is discrete: not a control input of eq. 1
    assert '# record = ["gear_number", "reversing"]' in proposal
