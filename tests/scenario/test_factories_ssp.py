"""A plant of several FMUs from an SSP (``[plant] ssp``), against the same loop written with
``[blocks]`` and ``[connect]``; how its names resolve and what is refused.

The system is the Dymola e-drive of ``shared/third_party_fmus`` (README there): the motor
electrics ``emachine`` drive the mechanics ``edrive``, the ``stimuli`` load it; the PD law of
eq. 18 sets the motor voltage. fmi-pd wrote one SSP (:func:`helpers.ssp_files.edrive_ssp`:
an archive, the rotor inertia in a ``.ssv``); the other is a folder in the style of other
tools (:func:`helpers.ssp_files.edrive_ssd_folder`: the system's own connectors ``U``,
``angle``, ``speed``, the ``.ssv`` under ``resources/``).
"""

from __future__ import annotations

import zipfile

import numpy as np
import pytest

from helpers.paths import THIRD_PARTY
from helpers.scenario_files import PD_CONNECT, write_scenario
from helpers.ssp_files import EDRIVE_J, edrive_ssd_folder, edrive_ssp

from fmi_pd.errors import InputError
from fmi_pd.scenario.design_step import design_scenario
from fmi_pd.scenario.factories import build_loop, plant_columns
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import check_runnable, run_scenario

pytestmark = pytest.mark.skipif(not THIRD_PARTY.is_dir(),
                                reason="shared/third_party_fmus is not beside the clone")

HEAD = """
[scenario]
title = "Dymola e-drive, PD law on the motor voltage"
stop_time = 1.0
step = 1e-3

[reference]
kind = "bessel"
times = [0.0, 0.2, 1.2, 3.0]
values = [[0.0], [0.0], [10.0], [10.0]]
omega_b = 10.0

[blocks.pd]
type = "PDLaw"
a = 20.0
G = 0.4
"""

FROM_SSP = HEAD + """
[plant]
ssp = "edrive.ssp"
u = ["emachine.U"]
d = ["edrive.M_B"]
y = ["edrive.phiA"]
dy = ["edrive.wA"]

""" + PD_CONNECT

# The same loop by hand: the mechanics as the plant, the other two as FMU blocks.
BY_HAND = HEAD + f"""
[plant]
fmu = "{THIRD_PARTY / 'edrive_mass.fmu'}"
u = ["M_A"]
d = ["M_B"]
y = ["phiA"]
dy = ["wA"]
parameters = {{ "inertia.J" = {EDRIVE_J!r} }}

[blocks.emachine]
type = "FMU"
fmu = "{THIRD_PARTY / 'emachine_model.fmu'}"

[blocks.stimuli]
type = "FMU"
fmu = "{THIRD_PARTY / 'stimuli_model.fmu'}"

[connect]
"pd.r" = "ref.r"
"pd.dr" = "ref.dr"
"pd.y" = "plant.@y"
"pd.dy" = "plant.@dy"
"emachine.U" = "pd.u"
"emachine.w" = "plant.wA"
"emachine.phi" = "plant.phiA"
"plant.M_A" = "emachine.M"
"plant.M_B" = "stimuli.M_load"
"""

# The folder SSP names the plant through its system's connectors.
FROM_FOLDER = FROM_SSP.replace('ssp = "edrive.ssp"', 'ssp = "edrive_folder"').replace(
    'u = ["emachine.U"]', 'u = ["U"]').replace('y = ["edrive.phiA"]', 'y = ["angle"]').replace(
    'dy = ["edrive.wA"]', 'dy = ["speed"]')


@pytest.fixture()
def scenarios(tmp_path):
    edrive_ssp(tmp_path / "edrive.ssp")
    edrive_ssd_folder(tmp_path / "edrive_folder")
    return {name: load_scenario(write_scenario(tmp_path, text, f"{name}.toml"))
            for name, text in (("ssp", FROM_SSP), ("hand", BY_HAND), ("folder", FROM_FOLDER))}


def test_a_plant_from_an_ssp_runs_as_the_same_loop_written_by_hand(scenarios):
    runs = {name: run_scenario(s).result for name, s in scenarios.items()}
    hand = runs["hand"]
    for name in ("ssp", "folder"):
        got = runs[name]
        assert len(got) == len(hand) == 1001
        for mine, theirs in (("edrive.phiA", "plant.phiA"), ("edrive.wA", "plant.wA"),
                             ("emachine.M", "emachine.M"), ("emachine.I", "emachine.I"),
                             ("pd.u", "pd.u"), ("pd.e", "pd.e")):
            np.testing.assert_array_equal(got[mine], hand[theirs], err_msg=f"{name}: {mine}")
    assert float(np.max(np.abs(hand["plant.phiA"]))) > 1.0  # the loop moves the drive


def test_the_components_are_blocks_with_the_ssps_parameter_values(scenarios):
    for name in ("ssp", "folder"):
        loop = build_loop(scenarios[name])
        assert [n for n in loop.blocks] == ["emachine", "edrive", "stimuli", "ref", "pd"]
        assert loop.blocks["edrive"].start_values == {"inertia.J": EDRIVE_J}
        assert loop.sources[("edrive", "M_A")] == ("emachine", "M")
        assert loop.sources[("emachine", "U")] == ("pd", "u")
        assert loop.sources[("pd", "y")] == ("edrive", "phiA")
    assert plant_columns(scenarios["folder"], ["angle"]) == ["edrive.phiA"]
    assert plant_columns(scenarios["hand"], ["phiA"]) == ["plant.phiA"]


def test_plant_parameters_and_the_uncertain_box_name_component_variables(scenarios):
    """``[plant]`` values override the SSP's: a vertex of the box sets the rotor inertia."""
    scenario = scenarios["ssp"].with_parameters({"edrive.inertia.J": 0.0015})
    assert build_loop(scenario).blocks["edrive"].start_values == {"inertia.J": 0.0015}


def test_the_design_cannot_probe_a_system_of_fmus(tmp_path, scenarios):
    text = FROM_SSP.replace("a = 20.0\nG = 0.4\n", "") + (
        '\n[design]\nform = "identity"\na = 20.0\ng = 0.4\n'
        'region = { t = [0.0, 1.0], y = [[-1.0, 12.0]], dy = [[-40.0, 40.0]] }\n')
    report = design_scenario(load_scenario(write_scenario(tmp_path, text, "designed.toml")))
    assert not report.feasible and report.guarantee == "none"
    assert "the plant is a system of FMUs (an SSP)" in report.message
    assert report.gain.scale == 0.4  # the run still uses the stated g


@pytest.mark.parametrize("edit, match", [
    (lambda t: t.replace('u = ["emachine.U"]', 'u = ["motor.U"]'),
     r"\[plant\] u: 'motor.U' is not 'component.variable' of the SSP \(components: "
     r"emachine, edrive, stimuli\) nor a connector of its system"),
    (lambda t: t.replace('y = ["edrive.phiA"]', 'y = ["edrive.phiX"]'),
     r"\[plant\] \(SSP component 'edrive'\) y: edrive_mass has no variable 'phiX'"),
    (lambda t: t.replace('u = ["emachine.U"]', 'u = ["emachine.M"]'),
     r"\[plant\] \(SSP component 'emachine'\) u: 'M' is an output \(Real\), not an input"),
    (lambda t: t.replace('ssp = "edrive.ssp"', 'ssp = "edrive.ssp"\nfmu = "AGV"'),
     r"\[plant\] ssp: give either fmu \(one FMU\) or ssp \(a system of FMUs\), not both"),
    (lambda t: t.replace('ssp = "edrive.ssp"', 'ssp = "none.ssp"'),
     r"\[plant\] ssp: 'none.ssp': no such file or folder"),
    (lambda t: t.replace("[blocks.pd]", "[blocks.stimuli]\ntype = \"Constant\"\nvalue = 1.0\n"
                                        "\n[blocks.pd]"),
     r"edrive.ssp: component 'stimuli': the name is taken by \[blocks.stimuli\]"),
], ids=["unknown component", "unknown variable", "output as u", "fmu and ssp", "missing file",
        "name taken"])
def test_bad_names_are_refused_in_one_line(tmp_path, scenarios, edit, match):
    path = write_scenario(tmp_path, edit(FROM_SSP), "bad.toml")
    with pytest.raises(InputError, match=match) as info:
        check_runnable(load_scenario(path))
    assert "\n" not in str(info.value)


def _ssd_with(folder, old: str, new: str):
    ssd = folder / "SystemStructure.ssd"
    text = ssd.read_text()
    assert old in text
    ssd.write_text(text.replace(old, new))


@pytest.mark.parametrize("old, new, match", [
    ('<ssd:Component name="stimuli" type="application/x-fmu-sharedlibrary"\n'
     '          source="resources/stimuli_model.fmu"/>',
     '<ssd:System name="inner"><ssd:Elements/></ssd:System>',
     r"ssd:System 'inner' \(line \d+\): a nested ssd:System is not supported"),
    ('<ssd:ParameterBinding source="resources/edrive.ssv"/>',
     '<ssd:ParameterBinding source="resources/edrive.ssv">'
     '<ssd:ParameterMapping source="map.ssm"/></ssd:ParameterBinding>',
     r"ssd:ParameterMapping \(line \d+\): parameter mappings are not supported"),
    ('<ssd:Elements>', '<ssd:SignalDictionaries/><ssd:Elements>',
     r"ssd:SignalDictionaries \(line \d+\): signal dictionaries are not supported"),
], ids=["nested system", "parameter mapping", "signal dictionary"])
def test_ssp_elements_the_loader_does_not_support_are_refused_naming_them(
        tmp_path, scenarios, old, new, match):
    folder = tmp_path / "edrive_folder"
    _ssd_with(folder, old, new)
    with pytest.raises(InputError, match=match) as info:
        check_runnable(scenarios["folder"])
    assert str(folder / "SystemStructure.ssd") in str(info.value)


def test_non_real_parameter_values_are_refused(tmp_path, scenarios):
    ssv = tmp_path / "edrive_folder" / "resources" / "edrive.ssv"
    ssv.write_text(ssv.read_text().replace(f'<ssv:Real value="{EDRIVE_J!r}" unit="kg.m2"/>',
                                           '<ssv:Boolean value="true"/>'))
    with pytest.raises(InputError, match=r"component 'edrive' parameter 'inertia.J': bool "
                                         r"values are not supported"):
        check_runnable(scenarios["folder"])


def test_an_ssp_archive_is_extracted_once_per_content(tmp_path, scenarios):
    """Two loops of the same archive use the same extracted FMUs; a changed archive gets its
    own extraction."""
    first = build_loop(scenarios["ssp"]).blocks["edrive"].fmu
    assert build_loop(scenarios["ssp"]).blocks["edrive"].fmu == first
    with zipfile.ZipFile(tmp_path / "edrive.ssp", "a") as archive:
        archive.writestr("extra/notes.txt", "changed")
    assert build_loop(scenarios["ssp"]).blocks["edrive"].fmu != first


def _boxed(scenario):
    """The scenario, 0.3 s long, with the rotor inertia uncertain in [J/2, 2 J] and a check
    of the tracking error (its value, max |e|, depends on J)."""
    import dataclasses

    from fmi_pd.scenario.format import Check

    scenario = dataclasses.replace(scenario.with_parameters({}), stop_time=0.3,
                                   checks=(Check("tracking", ("pd.e",), bound=10.0),))
    return dataclasses.replace(scenario, plant=dataclasses.replace(
        scenario.plant, uncertain={"edrive.inertia.J": (0.5 * EDRIVE_J, 2.0 * EDRIVE_J)}))


@pytest.mark.parametrize("name", ["ssp", "folder"])
def test_a_system_of_fmus_runs_the_points_of_its_box_in_one_lockstep_batch(scenarios, name):
    """Each point's ``component.variable`` goes to that component's instance: the batch gives
    every point the verdicts of its own single run. (A batch once refused them, as starts of
    a block ``plant`` that an SSP plant does not have, and every point then ran alone.)"""
    from fmi_pd.scenario.factories import point_starts
    from fmi_pd.scenario.runs import box_points, run_batch

    scenario = _boxed(scenarios[name])
    points = box_points(scenario, samples=1, seed=3, sampler="sobol")
    starts = point_starts(scenario, points)
    assert set(starts) == {"emachine", "edrive", "stimuli"}
    assert [s["inertia.J"] for s in starts["edrive"]] == [p["edrive.inertia.J"] for p in points]
    assert starts["emachine"] == starts["stimuli"] == [{}] * len(points)
    batch = run_batch(scenario, points)
    for point, together in zip(points, batch):
        alone = run_scenario(scenario.with_parameters(point))
        assert together.error is None and alone.error is None
        assert [(c.value, c.passed) for c in together.checks] == \
            [(c.value, c.passed) for c in alone.checks]
    assert len({c.value for r in batch for c in r.checks}) == len(points)  # J matters


@pytest.mark.parametrize("name", ["ssp", "folder"])
def test_a_system_of_fmus_is_checked_on_dask_as_in_this_process(tmp_path, scenarios, name):
    """The workers share no filesystem: the SSP travels as one archive (a folder packed into
    one), and the verdicts at every point of the box are those of this process."""
    from fmi_pd.scenario.cluster import dask_executor
    from fmi_pd.scenario.runs import box_points, check_points

    scenario = _boxed(scenarios[name])
    points = box_points(scenario, samples=2, seed=3, sampler="sobol")
    here = check_points(scenario, points, {}, batch_size=4, workers=1)
    with dask_executor(None, 2) as executor:
        remote = check_points(scenario, points, {}, batch_size=1, executor=executor)
    assert len(points) == 4
    assert [(r.parameters, r.error, [(c.value, c.passed) for c in r.checks]) for r in here] == \
        [(r.parameters, r.error, [(c.value, c.passed) for c in r.checks]) for r in remote]
    assert all(r.error is None and len(r.checks) == 1 for r in here)
    assert {r.parameters["edrive.inertia.J"] for r in here} > {0.5 * EDRIVE_J, 2.0 * EDRIVE_J}


def test_a_folder_whose_sources_leave_it_cannot_travel_to_dask_and_says_so(tmp_path, scenarios):
    import shutil

    from fmi_pd.scenario.cluster import _contents

    folder = tmp_path / "edrive_folder"
    shutil.move(folder / "resources" / "stimuli_model.fmu", tmp_path / "stimuli_model.fmu")
    _ssd_with(folder, 'source="resources/stimuli_model.fmu"', 'source="../stimuli_model.fmu"')
    check_runnable(scenarios["folder"])  # a folder may name files beside it, here
    with pytest.raises(InputError, match=r"edrive_folder: cannot be sent to the Dask workers as "
                                         r"one archive \(.*leaves the archive\); give the plant "
                                         r"as an \.ssp archive") as info:
        _contents(".ssp", folder)
    assert "\n" not in str(info.value)


def test_a_folder_travels_to_dask_as_its_ssd_and_the_files_it_uses(tmp_path, scenarios):
    """Only what the system reads is packed: the ``.ssd``, the components' FMUs and the
    ``.ssv`` of its bindings, not whatever else lies in the folder."""
    import io

    from fmi_pd.export.ssp import read_ssp
    from fmi_pd.scenario.cluster import _contents

    folder = tmp_path / "edrive_folder"
    (folder / "notes.txt").write_text("not part of the system")
    system = read_ssp(folder)
    assert "resources/edrive.ssv" in system.files
    assert {c.source for c in system.components} <= set(system.files)
    with zipfile.ZipFile(io.BytesIO(_contents(".ssp", folder))) as archive:
        assert sorted(archive.namelist()) == sorted(["SystemStructure.ssd", *system.files])
