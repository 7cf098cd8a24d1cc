"""The scenario format (``fmi_pd.scenario.format``): the shipped scenarios load and cite the
paper; any other document loads or is refused with one line (property-based, hypothesis)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fmi_pd.errors import InputError
from fmi_pd.scenario.format import (
    _CHECK,
    _DESIGN,
    _REFERENCE,
    _SCENARIO,
    load_scenario,
    scenario_from_dict,
)
from fmi_pd.scenario.reproduce import shipped_scenarios
from fmi_pd.scenario.runs import check_runnable
from helpers.paths import SCENARIOS


def test_every_shipped_scenario_loads():
    paths = shipped_scenarios()
    assert paths and all(p.parent == SCENARIOS for p in paths)
    for path in paths:
        scenario = load_scenario(path)
        assert scenario.paper or scenario.title
        assert path.read_text().lstrip().startswith("#"), f"{path.name} must cite the paper first"
        for key, entry in scenario.paper_values.items():  # REPORT.md's verdicts come from here
            assert entry.verdict is not None, f"{path.name} [paper] {key}: no verdict"


def test_the_master_is_gauss_seidel_unless_the_scenario_says_jacobi(tmp_path):
    from helpers.scenario_files import agv_scenario

    path = agv_scenario(tmp_path)
    assert load_scenario(path).master == "gauss-seidel"
    path.write_text(path.read_text().replace("[scenario]\n", '[scenario]\nmaster = "jacobi"\n'))
    assert load_scenario(path).master == "jacobi"


def test_a_plant_is_one_fmu_or_an_ssp(tmp_path):
    from helpers.scenario_files import agv_scenario

    path = agv_scenario(tmp_path)
    path.write_text(path.read_text().replace('fmu = "AGV"', 'ssp = "system.ssp"'))
    plant = load_scenario(path).plant
    assert (plant.fmu, plant.ssp) == ("", "system.ssp")


BASE = {
    "scenario": {"stop_time": 1.0, "step": 1e-3},
    "plant": {"fmu": "AGV", "u": ["u"], "y": ["y"], "dy": ["dy"],
              "uncertain": {"M": [0.5, 1.5]}},
    "reference": {"kind": "constant", "value": [0.0]},
    "blocks": {"pd": {"type": "PDLaw"}},
    "design": {"form": "identity", "a": 5.0},
}


def _load(**tables):
    data = {**BASE, **tables}
    return scenario_from_dict(data, Path("case.toml"))


def test_region_takes_fmu_variables_by_name_and_further_regions():
    s = _load(design={**BASE["design"], "region": {"t": [0.0, 2.0], "y": [-1.0, 1.0],
                                                   "K": [0.5, 3.5], "g0": 5.0},
                      "regions": {"trajectory": {"y": [[0.0, 0.5]]}}})
    assert s.design.region == {"t": (0.0, 2.0), "y": (-1.0, 1.0), "K": (0.5, 3.5),
                               "g0": (5.0, 5.0)}
    assert s.design.regions == {"trajectory": {"y": ((0.0, 0.5),)}}


@pytest.mark.parametrize("tables, message", [
    ({"design": {**BASE["design"], "region": {"M": [0.5, 1.5]}}},
     r"case.toml \[design.region\] M: is in \[plant.uncertain\]"),
    ({"design": {**BASE["design"], "regions": {"other": {"K": [2.0, 1.0]}}}},
     r"\[design.regions.other\] K: min 2 is greater than max 1"),
    ({"design": {**BASE["design"], "region": {"K": "wide"}}},
     r"\[design.region\] K: must be a finite number"),
    ({"paper": {"design:g_min": {"value": 1.0, "verdict": "agrees"}}},
     r"\[paper.'design:g_min'\] tolerance: missing"),
    ({"paper": {"design:g_min": {"value": 1.0, "verdict": "misprint"}}},
     r"explanation: missing"),
    ({"paper": {"design:g_min": {"value": 1.0, "verdict": "roughly", "explanation": "x"}}},
     r"verdict: must be one of"),
    ({"paper": {"threshold:K*": {"value": [2.0, 1.0], "verdict": "agrees"}}},
     r"value: min 2 is greater than max 1"),
    ({"stability": {"example": "A7", "controller": "pd"}}, r"\[stability\] example"),
    ({"stability": {"example": "A1", "controller": "pid"}},
     r"\[stability\] controller: no block 'pid' \(blocks: pd\)"),
])
def test_bad_regions_paper_entries_and_stability_name_file_table_key(tables, message):
    with pytest.raises(InputError, match=message) as error:
        _load(**tables)
    assert "\n" not in str(error.value)


def test_paper_entries_keep_value_verdict_tolerance_and_explanation():
    s = _load(paper={"design:g_min": 1.5,
                     "threshold:R*": {"value": [0.7, 0.9], "verdict": "agrees"},
                     "initial:plant.y": {"value": 2.0, "tolerance": 1e-3, "verdict": "agrees"},
                     "max:pd.e": {"value": 0.1, "verdict": "unprinted", "explanation": "why"}})
    v = s.paper_values
    assert (v["design:g_min"].value, v["design:g_min"].verdict) == (1.5, None)
    assert v["threshold:R*"].value == (0.7, 0.9) and v["threshold:R*"].tolerance is None
    assert v["initial:plant.y"].tolerance == 1e-3
    assert v["max:pd.e"].explanation == "why"


# -------------------------------------------------------------------------------- fuzzing --
# For any document, loading raises nothing but InputError (one line naming file, table, key).

#: TOML's values: every scalar type it has, and arrays and tables of them.
_SCALARS = st.one_of(st.booleans(), st.integers(-2**63, 2**63 - 1),
                     st.floats(allow_nan=True, allow_infinity=True), st.text(max_size=12),
                     st.datetimes(), st.dates(), st.times())
_VALUES = st.recursive(_SCALARS, lambda inner: st.lists(inner, max_size=4)
                       | st.dictionaries(st.text(max_size=6), inner, max_size=3), max_leaves=8)
#: Keys a scenario's tables have (valid somewhere), and some they do not.
_KEYS = sorted({*_SCENARIO, *_REFERENCE, *_DESIGN, *_CHECK, "fmu", "kind", "u", "y", "dy", "d",
                "parameters", "uncertain", "start", "feedthrough", "jacobian", "gravity", "t",
                "type", "a", "G", "colour"})
_TABLES = ["scenario", "plant", "reference", "blocks", "connect", "design", "check", "paper"]


def _table(values=_VALUES) -> st.SearchStrategy:
    return st.dictionaries(st.sampled_from(_KEYS), values, max_size=6)


_DOCUMENTS = st.dictionaries(
    st.sampled_from([*_TABLES, "other"]),
    st.one_of(_table(), st.lists(_table(), max_size=2), _VALUES), max_size=8)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(document=_DOCUMENTS)
def test_any_document_loads_or_is_refused_with_an_input_error(document):
    try:
        scenario_from_dict(document, Path("fuzz.toml"))
    except InputError as exc:
        assert "\n" not in str(exc) and str(exc).startswith("fuzz.toml")


def _literal() -> st.SearchStrategy:
    """TOML text of a value of any type."""
    numbers = st.sampled_from(["0", "-5", "1e9", "1e-12", "1e308", "nan", "-inf", "+inf",
                               "100000000", "3.0", "0.5", "2"])
    simple = st.one_of(numbers, st.sampled_from(['"x"', '"five"', '""', "true", "false",
                                                 "1979-05-27", "07:32:00", "[]", "{}"]),
                       st.text(alphabet="abc019.-+e", max_size=6).map(json.dumps))
    return st.recursive(simple, lambda inner: st.lists(inner, max_size=3).map(
        lambda items: f"[{', '.join(items)}]") | st.lists(inner, min_size=1, max_size=2).map(
        lambda items: "{ " + ", ".join(f"k{i} = {v}" for i, v in enumerate(items)) + " }"),
        max_leaves=6)


#: Shipped scenarios whose every key is mutated below (one per kind of content).
_MUTATED = ["app4_a5.toml", "app3_a3_noise.toml", "app3_b1.toml", "app1_bjt_v0_1.toml",
            "exA1.toml", "exA2.toml", "exA4_noise.toml", "exA5.toml", "exA6.toml"]


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(_MUTATED), data=st.data())
def test_shipped_scenarios_with_values_of_any_type_load_or_are_refused(name, data, tmp_path_factory):
    """A shipped scenario with the values of some keys replaced by values of any type loads
    (and builds its loop, checking every block table) or is refused by an InputError."""
    lines = (SCENARIOS / name).read_text().splitlines()
    keyed = [i for i, line in enumerate(lines) if re.match(r'^\s*"?[\w.@]+"?\s*=', line)]
    for i in data.draw(st.lists(st.sampled_from(keyed), min_size=1, max_size=3, unique=True)):
        key = lines[i].split("=", 1)[0]
        lines[i] = f"{key}= {data.draw(_literal())}"
    path = tmp_path_factory.mktemp("fuzz") / name
    path.write_text("\n".join(lines) + "\n")
    try:
        check_runnable(load_scenario(path))
    except InputError as exc:
        assert "\n" not in str(exc), str(exc)


def test_a_key_with_a_newline_is_named_on_one_line():
    """Found by the property test above: the unknown key ``"\\n"`` split its message."""
    with pytest.raises(InputError) as refused:
        scenario_from_dict({"scenario": {"\n": False}}, Path("fuzz.toml"))
    assert str(refused.value).startswith('fuzz.toml [scenario] "\\n": unknown key')
    assert "\n" not in str(refused.value)


def test_a_bessel_cutoff_beyond_a_million_rad_s_is_refused_by_name():
    """Found by the property test above: omega_b = 1e308 overflowed inside scipy's filter
    design (omega_b^3) instead of naming the key."""
    import tomllib

    document = tomllib.loads((SCENARIOS / "app4_a5.toml").read_text())
    document["reference"]["omega_b"] = 1e308
    with pytest.raises(InputError, match=r"x\.toml \[reference\] omega_b: must be <= 1e\+06"):
        scenario_from_dict(document, Path("x.toml"))
