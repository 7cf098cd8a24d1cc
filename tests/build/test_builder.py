"""Building the plant FMUs: standard conformance, other importers, caching, bad input."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from fmi_pd.cli import main
from fmi_pd.errors import CompilerNotFoundError, InputError
from fmi_pd.build import build_fmu, builtin_models, load_declaration, model_source_dir

PLANTS = ["AGV", "AGVDCMotor", "BJTBias", "Planar3Kinematics", "Planar3Robot", "ScalarTV"]


def test_every_paper_plant_is_built_in():
    assert builtin_models() == PLANTS


@pytest.mark.parametrize("model", PLANTS)
def test_fmu_passes_fmpy_validation(plant_fmus, model):
    assert validate_fmu(str(plant_fmus[model])) == []


@pytest.mark.parametrize("model", PLANTS)
def test_fmu_holds_binary_sources_and_both_interfaces(plant_fmus, model):
    with zipfile.ZipFile(plant_fmus[model]) as archive:
        names = set(archive.namelist())
    assert f"binaries/linux64/{model}.so" in names
    for source in ("framework_fmi2.c", "model.c", "model_variables.c", "model_variables.h",
                   "fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h",
                   "fmi_pd_model.h"):
        assert f"sources/{source}" in names
    md = read_model_description(str(plant_fmus[model]))
    assert md.modelExchange.modelIdentifier == md.coSimulation.modelIdentifier == model
    for interface in (md.modelExchange, md.coSimulation):
        assert interface.canGetAndSetFMUstate and interface.canSerializeFMUstate
        assert interface.providesDirectionalDerivative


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
