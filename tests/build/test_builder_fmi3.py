"""FMI 3.0 builds of the plants: conformance, layout, and the same results as the FMI 2.0 build."""

from __future__ import annotations

import os
import shutil
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import platform_tuple, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from lxml import etree

from fmi_pd.cli import main
from fmi_pd.errors import InputError
from fmi_pd.build import build_fmu, is_up_to_date, load_declaration, model_source_dir
from fmi_pd.build.builder import fmu_guid, source_guid

MODELS = ["AGV", "ScalarTV"]

#: Start values that make each plant move (its defaults rest at the origin).
STARTS = {"AGV": {"y": 0.5, "K": 2.0}, "ScalarTV": {"y": 0.2}}


@pytest.fixture(scope="module")
def builds(tmp_path_factory: pytest.TempPathFactory) -> dict[tuple[str, str], Path]:
    """(model, FMI version) -> FMU, each version in its own folder."""
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler on this machine: the plant FMUs cannot be built")
    root = tmp_path_factory.mktemp("fmi3-builds")
    return {(model, version): build_fmu(model, root / version, fmi_version=version)
            for model in MODELS for version in ("2.0", "3.0")}


def _input_signal(model: str, varying: bool) -> np.ndarray:
    t = np.linspace(0.0, 2.0, 41)
    u = np.sin(3.0 * t) if varying else np.full_like(t, 0.7)
    if model == "AGV":
        d = 0.1 * np.cos(t) if varying else np.full_like(t, -0.1)
        return np.array(list(zip(t, u, d)),
                        dtype=[("time", float), ("u", float), ("d", float)])
    return np.array(list(zip(t, u)), dtype=[("time", float), ("u", float)])


def _simulate(fmu: Path, model: str, fmi_type: str, varying: bool = True) -> np.ndarray:
    return simulate_fmu(str(fmu), fmi_type=fmi_type, stop_time=2.0, output_interval=0.01,
                        start_values=STARTS[model], input=_input_signal(model, varying),
                        relative_tolerance=1e-8 if fmi_type == "ModelExchange" else None)


# ------------------------------------------------------------------ conformance --

@pytest.mark.parametrize("model", MODELS)
def test_fmi3_fmu_passes_fmpy_validation(builds, model):
    assert validate_fmu(str(builds[model, "3.0"])) == []


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_build_description_follows_the_schema(builds, model):
    schema = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3BuildDescription.xsd"
    with zipfile.ZipFile(builds[model, "3.0"]) as archive:
        document = etree.fromstring(archive.read("sources/buildDescription.xml"))
    xsd = etree.XMLSchema(etree.parse(str(schema)))
    assert xsd.validate(document), xsd.error_log
    files = [f.get("name") for f in document.iter("SourceFile")]
    assert files == ["framework_fmi3.c", "model_support.c", "model_variables.c", "model.c"]


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_fmu_layout_and_capabilities(builds, model):
    fmu = builds[model, "3.0"]
    assert fmu.name == f"{model}.fmu"
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
    assert f"binaries/{platform_tuple}/{model}.so" in names
    for source in ("framework_fmi3.c", "fmi3Functions.h", "fmi3FunctionTypes.h",
                   "fmi3PlatformTypes.h", "fmi_pd_model.h", "model.c", "model.toml",
                   "model_variables.c", "model_variables.h", "buildDescription.xml"):
        assert f"sources/{source}" in names
    assert "sources/framework_fmi2.c" not in names and "sources/fmi2Functions.h" not in names

    md = read_model_description(str(fmu))
    assert md.fmiVersion == "3.0"
    assert md.instantiationToken == source_guid(model, "3.0")
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == model
    assert md.numberOfContinuousStates == 2 and md.numberOfEventIndicators == 0
    with zipfile.ZipFile(fmu) as archive:
        root = etree.fromstring(archive.read("modelDescription.xml"))
    (me,), (cs,) = root.findall("ModelExchange"), root.findall("CoSimulation")
    for interface in (me, cs):
        for flag in ("canGetAndSetFMUState", "canSerializeFMUState",
                     "providesDirectionalDerivatives"):
            assert interface.get(flag) == "true", flag
        assert interface.get("providesAdjointDerivatives") == "false"
    assert me.get("needsCompletedIntegratorStep") == "false"
    assert cs.get("canHandleVariableCommunicationStepSize") == "true"
    assert cs.get("hasEventMode") == "true"
    assert cs.get("maxOutputDerivativeOrder") == "0"


@pytest.mark.parametrize("model", MODELS)
def test_fmi3_keeps_the_fmi2_value_references_and_declares_time(builds, model):
    md2 = read_model_description(str(builds[model, "2.0"]))
    md3 = read_model_description(str(builds[model, "3.0"]))
    vr2 = {v.name: v.valueReference for v in md2.modelVariables}
    vr3 = {v.name: v.valueReference for v in md3.modelVariables}
    n = len(load_declaration(model_source_dir() / model).variables)
    assert vr3.pop("time") == n
    assert vr3 == vr2
    (time,) = [v for v in md3.modelVariables if v.causality == "independent"]
    assert (time.name, time.type, time.variability, time.start) == ("time", "Float64",
                                                                    "continuous", None)
    by_name = {v.name: v for v in md3.modelVariables}
    assert all(v.type == "Float64" for v in md3.modelVariables)
    assert by_name["der(dy)"].derivative is by_name["dy"]
    assert [u.variable.name for u in md3.derivatives] == ["der(y)", "der(dy)"]
    assert {u.variable.name for u in md3.outputs} == {"y", "dy"}
    der_dy = [u for u in md3.derivatives if u.variable.name == "der(dy)"][0]
    expected = {"y", "dy", "u", "d"} if model == "AGV" else {"y", "dy", "u"}
    assert {v.name for v in der_dy.dependencies} == expected


def test_fmi2_build_is_unchanged_by_the_fmi3_files(builds):
    """An FMI 2.0 FMU holds exactly the FMI 2.0 framework files and the shared numerics."""
    with zipfile.ZipFile(builds["AGV", "2.0"]) as archive:
        names = set(archive.namelist())
    assert names == {"modelDescription.xml", "binaries/linux64/AGV.so",
                     "sources/fmi2Functions.h", "sources/fmi2FunctionTypes.h",
                     "sources/fmi2TypesPlatform.h", "sources/fmi_pd_model.h",
                     "sources/framework_fmi2.c", "sources/model.c", "sources/model_support.c",
                     "sources/model_support.h", "sources/model.toml",
                     "sources/model_variables.c", "sources/model_variables.h"}
    assert read_model_description(str(builds["AGV", "2.0"])).guid == source_guid("AGV")
    assert source_guid("AGV") == source_guid("AGV", "2.0") != source_guid("AGV", "3.0")


# ------------------------------------------------------------- same results as FMI 2.0 --

@pytest.mark.parametrize("model", MODELS)
def test_co_simulation_matches_the_fmi2_build(builds, model):
    """The same RK4 sub-stepping in both frameworks: identical to rounding."""
    r2 = _simulate(builds[model, "2.0"], model, "CoSimulation")
    r3 = _simulate(builds[model, "3.0"], model, "CoSimulation")
    assert r3.dtype.names == r2.dtype.names and len(r3) == len(r2) == 201
    assert np.ptp(r3["y"]) > 0.05  # the plant moves
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name], r2[name], rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("model", MODELS)
def test_model_exchange_matches_the_fmi2_build(builds, model):
    r2 = _simulate(builds[model, "2.0"], model, "ModelExchange")
    r3 = _simulate(builds[model, "3.0"], model, "ModelExchange")
    assert len(r3) == len(r2) == 201
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name], r2[name], rtol=0, atol=1e-8, err_msg=name)


@pytest.mark.parametrize("model", MODELS)
def test_model_exchange_matches_co_simulation_to_solver_tolerance(builds, model):
    """With a constant input (CS holds inputs over a step, ME interpolates them)."""
    me = _simulate(builds[model, "3.0"], model, "ModelExchange", varying=False)
    cs = _simulate(builds[model, "3.0"], model, "CoSimulation", varying=False)
    for name in ("y", "dy"):
        np.testing.assert_allclose(me[name], cs[name], rtol=0, atol=1e-5, err_msg=name)


# ---------------------------------------------------------------- build and CLI --

def test_up_to_date_is_per_fmi_version(builds):
    folder = builds["ScalarTV", "3.0"].parent
    assert is_up_to_date("ScalarTV", folder, "3.0")
    assert not is_up_to_date("ScalarTV", folder, "2.0")
    assert not is_up_to_date("ScalarTV", folder)
    assert fmu_guid(builds["ScalarTV", "3.0"]) == source_guid("ScalarTV", "3.0")


def test_unknown_fmi_version_is_a_clear_error(tmp_path):
    with pytest.raises(InputError, match="unsupported FMI version '1.0'"):
        build_fmu("AGV", tmp_path, fmi_version="1.0")
    assert not any(tmp_path.iterdir())


def test_cli_builds_fmi3(builds, tmp_path, capsys):
    out = tmp_path / "fmi3"
    assert main(["build", "--fmi-version", "3.0", "--out", str(out), "ScalarTV"]) == 0
    assert capsys.readouterr().out.strip() == f"{out / 'ScalarTV.fmu'} built"
    assert read_model_description(str(out / "ScalarTV.fmu")).fmiVersion == "3.0"
    assert main(["build", "--fmi-version", "3.0", "--out", str(out), "ScalarTV"]) == 0
    assert "(up to date)" in capsys.readouterr().out
    # the default stays FMI 2.0: the FMI 3.0 FMU there is rebuilt as FMI 2.0
    assert main(["build", "--out", str(out), "ScalarTV"]) == 0
    assert capsys.readouterr().out.strip().endswith("built")
    assert read_model_description(str(out / "ScalarTV.fmu")).fmiVersion == "2.0"
    with pytest.raises(SystemExit):
        main(["build", "--fmi-version", "1.0", "--out", str(out)])
    assert "invalid choice" in capsys.readouterr().err
    assert sorted(os.listdir(out)) == ["ScalarTV.fmu"]
