"""Building the plant FMUs (FMI 2.0 and 3.0): conformance, layout, other importers, the FMI 3.0
build against the FMI 2.0 build, caching, bad input.

Tests over ``(fmi_version, model)`` run for every plant built as FMI 2.0 and for the plants
of ``FMI3_MODELS`` built as FMI 3.0 (ids ``fmi2-AGV``, ``fmi3-AGV``, ...).
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy
import numpy as np
import pytest
from fmpy import platform_tuple, read_model_description, simulate_fmu
from fmpy.validation import validate_fmu
from lxml import etree

from fmi_pd.build import (
    build_fmu,
    builtin_models,
    is_up_to_date,
    load_declaration,
    model_source_dir,
)
from fmi_pd.build.builder import fmu_guid, source_guid
from fmi_pd.cli import main
from fmi_pd.errors import CompilerNotFoundError, InputError
from helpers.versions import FMI3_MODELS, version_models

PLANTS = ["AGV", "AGVDCMotor", "BJTBias", "Planar3Kinematics", "Planar3Robot", "ScalarTV"]
BUILDS = version_models(PLANTS, FMI3_MODELS)


def test_every_paper_plant_is_built_in():
    assert builtin_models() == PLANTS


@pytest.mark.parametrize("fmi_version, model", BUILDS)
def test_fmu_passes_fmpy_validation(plant_fmus_by_version, fmi_version, model):
    assert validate_fmu(str(plant_fmus_by_version[fmi_version][model])) == []


#: Per FMI version: the binary's platform folder, the framework's own sources, the other
#: version's sources (which must be absent), and the attributes of the two interfaces.
LAYOUTS = {
    "2.0": {
        "platform": "linux64",
        "sources": ("framework_fmi2.c", "fmi2Functions.h", "fmi2FunctionTypes.h",
                    "fmi2TypesPlatform.h"),
        "absent": ("framework_fmi3.c", "fmi3Functions.h", "buildDescription.xml"),
        "both": {"canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                 "providesDirectionalDerivative": "true"},
        "ModelExchange": {"completedIntegratorStepNotNeeded": "true"},
        "CoSimulation": {"canHandleVariableCommunicationStepSize": "true",
                         "maxOutputDerivativeOrder": "0"},
    },
    "3.0": {
        "platform": platform_tuple,
        "sources": ("framework_fmi3.c", "fmi3Functions.h", "fmi3FunctionTypes.h",
                    "fmi3PlatformTypes.h", "buildDescription.xml"),
        "absent": ("framework_fmi2.c", "fmi2Functions.h"),
        "both": {"canGetAndSetFMUState": "true", "canSerializeFMUState": "true",
                 "providesDirectionalDerivatives": "true", "providesAdjointDerivatives": "false"},
        "ModelExchange": {"needsCompletedIntegratorStep": "false"},
        "CoSimulation": {"canHandleVariableCommunicationStepSize": "true",
                         "hasEventMode": "true", "maxOutputDerivativeOrder": "0"},
    },
}


#: The number of continuous states of each plant.
STATES = {"AGV": 2, "AGVDCMotor": 3, "BJTBias": 0, "Planar3Kinematics": 0, "Planar3Robot": 6,
          "ScalarTV": 2}


@pytest.mark.parametrize("fmi_version, model", BUILDS)
def test_fmu_holds_binary_sources_and_both_interfaces(plant_fmus_by_version, fmi_version, model):
    fmu, layout = plant_fmus_by_version[fmi_version][model], LAYOUTS[fmi_version]
    assert fmu.name == f"{model}.fmu"
    with zipfile.ZipFile(fmu) as archive:
        names = set(archive.namelist())
        root = etree.fromstring(archive.read("modelDescription.xml"))
    assert f"binaries/{layout['platform']}/{model}.so" in names
    for source in layout["sources"] + ("fmi_pd_model.h", "model.c", "model.toml",
                                       "model_variables.c", "model_variables.h"):
        assert f"sources/{source}" in names
    for source in layout["absent"]:
        assert f"sources/{source}" not in names

    md = read_model_description(str(fmu))
    assert md.fmiVersion == fmi_version
    assert (md.guid if fmi_version == "2.0" else md.instantiationToken) == source_guid(
        model, fmi_version)
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == model
    assert md.numberOfContinuousStates == STATES[model] and md.numberOfEventIndicators == 0
    for interface in (md.modelExchange, md.coSimulation):  # as fmpy reads them
        assert interface.canGetAndSetFMUstate and interface.canSerializeFMUstate
        if fmi_version == "2.0":  # fmpy drops providesDirectionalDerivatives of FMI 3.0
            assert interface.providesDirectionalDerivative
    (me,), (cs,) = root.findall("ModelExchange"), root.findall("CoSimulation")
    for interface in (me, cs):
        for flag, value in {**layout["both"], **layout[interface.tag]}.items():
            assert interface.get(flag) == value, (interface.tag, flag)


@pytest.mark.parametrize("model", PLANTS)
@pytest.mark.parametrize("fmi_type", ["CoSimulation", "ModelExchange"])
def test_fmu_runs_in_fmpy(plant_fmus, model, fmi_type):
    result = simulate_fmu(str(plant_fmus[model]), fmi_type=fmi_type, stop_time=0.5,
                          output_interval=0.01)
    assert len(result) >= 50
    assert result["time"][-1] == pytest.approx(0.5)


def test_uncertain_parameters_carry_the_papers_ranges(plant_fmus):
    md = read_model_description(str(plant_fmus["Planar3Robot"]))
    by_name = {v.name: v for v in md.modelVariables}
    assert (float(by_name["p1"].min), float(by_name["p1"].max)) == (0.0, 1.0)
    assert (float(by_name["p2"].min), float(by_name["p2"].max)) == (0.0, 0.1)
    agv = {v.name: v for v in read_model_description(str(plant_fmus["AGV"])).modelVariables}
    assert (float(agv["K"].min), float(agv["K"].max)) == (0.5, 3.5)
    assert (float(agv["M"].min), float(agv["M"].max)) == (0.5, 1.5)


@pytest.mark.parametrize("model", PLANTS)
def test_fmu_passes_fmutool_check(plant_fmus, model, tmp_path):
    fmutool = shutil.which("fmutool") or str(Path(sys.executable).parent / "fmutool")
    if not Path(fmutool).exists():
        pytest.skip("fmu-manipulation-toolbox is not installed (pip install '.[test]')")
    fmu = tmp_path / f"{model}.fmu"
    shutil.copy(plant_fmus[model], fmu)
    run = subprocess.run([fmutool, "-input", str(fmu), "-check"], capture_output=True, text=True)
    output = run.stdout + run.stderr
    assert "ERROR" not in output, output
    assert "No semantic error" in output


@pytest.mark.parametrize("model", PLANTS)
def test_fmu_steps_in_libcosim(plant_fmus, model):
    """libcosim (FMI Library underneath) is an importer independent of fmpy."""
    pytest.importorskip("libcosimpy", reason="libcosimpy is not installed (pip install '.[test]')")
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave

    log_output_level(CosimLogLevel.ERROR)
    md = read_model_description(str(plant_fmus[model]))
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    step_ns = 10_000_000  # libcosim's times are in nanoseconds: 10 ms
    execution = CosimExecution.from_step_size(step_size=step_ns)
    index = execution.add_local_slave(
        local_slave=CosimLocalSlave(fmu_path=str(plant_fmus[model]), instance_name=model))
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer=observer)
    assert execution.step(step_count=50)
    assert execution.status().current_time == 50 * step_ns
    values = observer.last_real_values(slave_index=index, variable_references=outputs)
    reference = simulate_fmu(str(plant_fmus[model]), fmi_type="CoSimulation", stop_time=0.5,
                             output_interval=0.01)
    names = [v.name for v in md.modelVariables if v.causality == "output"]
    assert values == pytest.approx([reference[n][-1] for n in names], rel=1e-9, abs=1e-12)


# ------------------------------------------------------------- build and cache --

def _copy_model(tmp_path: Path, name: str = "AGV") -> Path:
    folder = tmp_path / name
    shutil.copytree(model_source_dir() / name, folder)
    return folder


def test_up_to_date_fmu_is_not_rebuilt_but_a_changed_source_is(tmp_path):
    model = _copy_model(tmp_path / "src")
    out = tmp_path / "out"
    first = build_fmu(model, out)
    stamp = first.stat().st_mtime_ns
    assert build_fmu(model, out).stat().st_mtime_ns == stamp
    guid = read_model_description(str(first)).guid
    source = model / "model.c"
    source.write_text(source.read_text().replace("sin(v->y)", "sin(v->y) * 1.0"))
    rebuilt = build_fmu(model, out)
    assert read_model_description(str(rebuilt)).guid != guid


def test_missing_compiler_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path))
    with pytest.raises(CompilerNotFoundError, match="install gcc"):
        build_fmu(_copy_model(tmp_path), tmp_path / "out")


def test_cli_build_without_compiler_exits_2_with_the_message(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CC", "no-such-compiler")
    assert main(["build", "--out", str(tmp_path), "AGV"]) == 2
    assert "no-such-compiler" in capsys.readouterr().err


def test_compile_error_is_reported_with_the_compilers_message(tmp_path):
    model = _copy_model(tmp_path)
    (model / "model.c").write_text((model / "model.c").read_text().replace("v->dy;", "v->dy"))
    from fmi_pd.errors import BuildError

    with pytest.raises(BuildError, match="expected"):
        build_fmu(model, tmp_path / "out")


def test_warnings_are_errors(tmp_path):
    model = _copy_model(tmp_path)
    source = model / "model.c"
    source.write_text(source.read_text().replace("(void)time;", "int unused = 0;"))
    from fmi_pd.errors import BuildError

    with pytest.raises(BuildError, match="unused"):
        build_fmu(model, tmp_path / "out")


@pytest.mark.parametrize("edit, message", [
    (('min = 0.5\nmax = 1.5', 'min = 1.5\nmax = 0.5'), "min: 1.5 is greater than max 0.5"),
    (('name = "K"', 'name = "K"\ncolour = "red"'), "colour: unknown key"),
    (('derivative_depends = ["dy"]', 'derivative_depends = ["speed"]'), "'speed'"),
    (('start = 1.0\nmin = 0.5', 'start = "one"\nmin = 0.5'), "start: must be a finite number"),
    (('name = "AGV"', 'name = "Other"'), "must equal the folder name"),
])
def test_bad_declarations_name_the_field(tmp_path, edit, message):
    model = _copy_model(tmp_path)
    toml = model / "model.toml"
    text = toml.read_text()
    assert edit[0] in text
    toml.write_text(text.replace(edit[0], edit[1], 1))
    with pytest.raises(InputError, match=message) as exc:
        load_declaration(model)
    assert "model.toml" in str(exc.value)


def test_unknown_model_name_lists_the_built_in_ones(tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path), "NoSuchPlant"]) == 2
    assert "built-in models are AGV" in capsys.readouterr().err


def test_cli_build_writes_every_plant(tmp_path, capsys):
    assert main(["build", "--out", str(tmp_path)]) == 0
    assert sorted(p.stem for p in tmp_path.glob("*.fmu")) == PLANTS
    assert main(["build", "--out", str(tmp_path), "AGV"]) == 0
    assert "(up to date)" in capsys.readouterr().out


def test_on_demand_build_goes_to_the_cache(tmp_path, monkeypatch):
    from fmi_pd.build import builtin_fmu

    monkeypatch.setenv("FMI_PD_CACHE", str(tmp_path))
    path = builtin_fmu("ScalarTV")
    assert path == tmp_path / "ScalarTV.fmu" and path.is_file()


# ------------------------------------------- the FMI 3.0 build against the FMI 2.0 build --

#: Start values that make each plant move (its defaults rest at the origin).
STARTS = {"AGV": {"y": 0.5, "K": 2.0}, "ScalarTV": {"y": 0.2}}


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


@pytest.mark.parametrize("model", FMI3_MODELS)
def test_fmi3_build_description_follows_the_schema(plant_fmus_by_version, model):
    schema = Path(fmpy.__file__).parent / "schema" / "fmi3" / "fmi3BuildDescription.xsd"
    with zipfile.ZipFile(plant_fmus_by_version["3.0"][model]) as archive:
        document = etree.fromstring(archive.read("sources/buildDescription.xml"))
    xsd = etree.XMLSchema(etree.parse(str(schema)))
    assert xsd.validate(document), xsd.error_log
    files = [f.get("name") for f in document.iter("SourceFile")]
    assert files == ["framework_fmi3.c", "model_support.c", "model_variables.c", "model.c"]


@pytest.mark.parametrize("model", FMI3_MODELS)
def test_fmi3_keeps_the_fmi2_value_references_and_declares_time(plant_fmus_by_version, model):
    md2 = read_model_description(str(plant_fmus_by_version["2.0"][model]))
    md3 = read_model_description(str(plant_fmus_by_version["3.0"][model]))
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


def test_fmi2_build_is_unchanged_by_the_fmi3_files(plant_fmus_by_version):
    """An FMI 2.0 FMU holds exactly the FMI 2.0 framework files and the shared numerics."""
    fmu2 = plant_fmus_by_version["2.0"]["AGV"]
    with zipfile.ZipFile(fmu2) as archive:
        names = set(archive.namelist())
    assert names == {"modelDescription.xml", "binaries/linux64/AGV.so",
                     "sources/fmi2Functions.h", "sources/fmi2FunctionTypes.h",
                     "sources/fmi2TypesPlatform.h", "sources/fmi_pd_model.h",
                     "sources/framework_fmi2.c", "sources/model.c", "sources/model_support.c",
                     "sources/model_support.h", "sources/model.toml",
                     "sources/model_variables.c", "sources/model_variables.h"}
    assert read_model_description(str(fmu2)).guid == source_guid("AGV")
    assert source_guid("AGV") == source_guid("AGV", "2.0") != source_guid("AGV", "3.0")


# ------------------------------------------------------------- same results as FMI 2.0 --

@pytest.mark.parametrize("model", FMI3_MODELS)
def test_co_simulation_matches_the_fmi2_build(plant_fmus_by_version, model):
    """The same RK4 sub-stepping in both frameworks: identical to rounding."""
    r2 = _simulate(plant_fmus_by_version["2.0"][model], model, "CoSimulation")
    r3 = _simulate(plant_fmus_by_version["3.0"][model], model, "CoSimulation")
    assert r3.dtype.names == r2.dtype.names and len(r3) == len(r2) == 201
    assert np.ptp(r3["y"]) > 0.05  # the plant moves
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name], r2[name], rtol=0, atol=1e-12, err_msg=name)


@pytest.mark.parametrize("model", FMI3_MODELS)
def test_model_exchange_matches_the_fmi2_build(plant_fmus_by_version, model):
    r2 = _simulate(plant_fmus_by_version["2.0"][model], model, "ModelExchange")
    r3 = _simulate(plant_fmus_by_version["3.0"][model], model, "ModelExchange")
    assert len(r3) == len(r2) == 201
    for name in r2.dtype.names:
        np.testing.assert_allclose(r3[name], r2[name], rtol=0, atol=1e-8, err_msg=name)


@pytest.mark.parametrize("model", FMI3_MODELS)
def test_model_exchange_matches_co_simulation_to_solver_tolerance(plant_fmus_by_version, model):
    """With a constant input (CS holds inputs over a step, ME interpolates them)."""
    me = _simulate(plant_fmus_by_version["3.0"][model], model, "ModelExchange", varying=False)
    cs = _simulate(plant_fmus_by_version["3.0"][model], model, "CoSimulation", varying=False)
    for name in ("y", "dy"):
        np.testing.assert_allclose(me[name], cs[name], rtol=0, atol=1e-5, err_msg=name)


# ---------------------------------------------------------------- build and CLI --

def test_up_to_date_is_per_fmi_version(plant_fmus_by_version):
    folder = plant_fmus_by_version["3.0"]["ScalarTV"].parent
    assert is_up_to_date("ScalarTV", folder, "3.0")
    assert not is_up_to_date("ScalarTV", folder, "2.0")
    assert not is_up_to_date("ScalarTV", folder)
    assert fmu_guid(plant_fmus_by_version["3.0"]["ScalarTV"]) == source_guid("ScalarTV", "3.0")


def test_unknown_fmi_version_is_a_clear_error(tmp_path):
    with pytest.raises(InputError, match="unsupported FMI version '1.0'"):
        build_fmu("AGV", tmp_path, fmi_version="1.0")
    assert not any(tmp_path.iterdir())


def test_cli_builds_fmi3(plant_fmus_by_version, tmp_path, capsys):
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
