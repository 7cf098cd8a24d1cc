"""SSP 1.0: what the writer writes, the reader reads back; what the reader refuses."""

from __future__ import annotations

import re
import shutil
import stat
import zipfile
from pathlib import Path

import pytest
from lxml import etree

from fmi_pd.errors import InputError
from fmi_pd.export.controller import ControllerSpec, GainExport, ReferenceExport, export_controller
from fmi_pd.export.ssp import (
    OSP,
    SSC,
    SSD,
    SSV,
    Component,
    Connection,
    Connector,
    SystemStructure,
    closed_loop,
    parameter_starts,
    read_ssp,
    write_ssp,
)
from fmi_pd.build import builtin_fmu

LOOP = [("plant.y", "controller.y"), ("plant.dy", "controller.dy"), ("controller.u", "plant.u")]


@pytest.fixture(scope="module")
def loop_fmus(tmp_path_factory) -> tuple[Path, Path]:
    if shutil.which("cc") is None and shutil.which("gcc") is None:
        pytest.skip("no C compiler: the FMUs cannot be built")
    out = tmp_path_factory.mktemp("ssp_fmus")
    spec = ControllerSpec("small_ctl", 1, 5.0, GainExport("identity", 3.0),
                          ReferenceExport("constant", value=(1.0,)), 1e-3, stop_time=2.0)
    return builtin_fmu("AGV"), export_controller(spec, out)


@pytest.fixture()
def structure(loop_fmus) -> SystemStructure:
    plant, controller = loop_fmus
    return closed_loop("agv_loop", {"plant": plant, "controller": controller}, LOOP, step=1e-3,
                       stop_time=2.0, parameters={"plant": {"M": 1.2, "K": 0.8, "dy": 1.0},
                                                  "controller": parameter_starts(controller)})


@pytest.mark.parametrize("parameter_files", [False, True])
def test_what_is_written_is_read_back(structure, tmp_path, parameter_files):
    path = write_ssp(structure, tmp_path / "agv_loop.ssp", parameter_files=parameter_files)
    assert [p.name for p in tmp_path.iterdir()] == ["agv_loop.ssp"]  # no partial file left
    read = read_ssp(path)
    assert (read.name, read.start_time, read.stop_time, read.step) == ("agv_loop", 0.0, 2.0, 1e-3)
    assert read.connections == tuple(Connection.of(a, b) for a, b in LOOP)
    for written, got in zip(structure.components, read.components):
        assert got.name == written.name
        assert got.source == f"resources/{written.fmu.name}"
        assert got.connectors == written.connectors
        assert dict(got.parameters) == dict(written.parameters)
        assert got.fmu is None  # not extracted
    plant = read.component("plant")
    assert dict(plant.parameters) == {"M": 1.2, "K": 0.8, "dy": 1.0}
    assert Connector("u", "input", "Real") in plant.connectors
    assert Connector("M", "parameter", "Real") in plant.connectors
    controller = read.component("controller")
    assert dict(controller.parameters) == {"a": 5.0, "g": 3.0, "ref_value": 1.0,
                                           "solver_step": 1e-3}  # the design, as its starts
    with zipfile.ZipFile(path) as archive:
        names = archive.namelist()
    assert names[0] == "SystemStructure.ssd"
    assert ("plant.ssv" in names) == parameter_files


def test_extracted_fmus_are_the_written_files(structure, tmp_path):
    path = write_ssp(structure, tmp_path / "loop.ssp")
    read = read_ssp(path, extract_to=tmp_path / "x")
    for written, got in zip(structure.components, read.components):
        assert got.fmu.read_bytes() == written.fmu.read_bytes()
        assert (tmp_path / "x") in got.fmu.parents
    again = read_ssp(tmp_path / "x")  # the extracted folder reads the same
    assert again.connections == read.connections
    assert [c.fmu for c in again.components] == [c.fmu for c in read.components]


def test_the_ssd_uses_the_literal_prefixes_and_the_osp_step(structure, tmp_path):
    path = write_ssp(structure, tmp_path / "loop.ssp")
    with zipfile.ZipFile(path) as archive:
        text = archive.read("SystemStructure.ssd").decode()
    for tag in ("<ssd:SystemStructureDescription", "<ssd:Component", "<ssd:Connector",
                "<ssc:Real/>", "<ssd:ParameterBinding>", "<ssv:ParameterSet",
                "<ssv:Real value=\"1.2\"/>", "<ssd:Connection", "<ssd:DefaultExperiment",
                "<ssc:Annotation type=\"com.opensimulationplatform\">",
                "<osp:FixedStepAlgorithm baseStepSize=\"0.001\"/>"):
        assert tag in text, tag
    root = etree.fromstring(text.encode())
    assert root.nsmap == {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP}
    algorithm = root.find(f".//{{{OSP}}}Algorithm")
    assert algorithm.attrib == {}  # libcosim reads every child and attribute as an algorithm
    experiment = root.find(f"{{{SSD}}}DefaultExperiment")
    assert experiment.attrib == {"startTime": "0.0", "stopTime": "2.0"}


def test_writer_refuses_connections_that_do_not_go_from_an_output_to_an_input(structure,
                                                                             tmp_path):
    bad = SystemStructure(structure.name, structure.components,
                          (Connection.of("controller.u", "plant.y"),), step=1e-3)
    with pytest.raises(InputError, match="'plant' has no input connector 'y'"):
        write_ssp(bad, tmp_path / "bad.ssp")
    missing = SystemStructure("x", (Component("plant", fmu=tmp_path / "none.fmu"),))
    with pytest.raises(InputError, match="is not a file"):
        write_ssp(missing, tmp_path / "bad.ssp")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------ hand-written SSDs --

HEAD = ('<?xml version="1.0" encoding="UTF-8"?>\n'
        '<ssd:SystemStructureDescription version="1.0" name="hand"'
        ' xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"'
        ' xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"'
        ' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"'
        ' xmlns:ssm="http://ssp-standard.org/SSP1/SystemStructureParameterMapping"'
        ' xmlns:ssb="http://ssp-standard.org/SSP1/SystemStructureSignalDictionary">\n')
COMPONENT = ('<ssd:Component name="{name}" source="resources/a.fmu">'
             '<ssd:Connectors><ssd:Connector name="u" kind="input"><ssc:Real/></ssd:Connector>'
             '<ssd:Connector name="y" kind="output"><ssc:Real/></ssd:Connector>'
             '</ssd:Connectors>{inner}</ssd:Component>')


def hand_written(folder: Path, elements: str, system_extra: str = "",
                 after_system: str = "", files: dict[str, str] | None = None,
                 system_head: str = "") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "resources").mkdir(exist_ok=True)
    (folder / "resources" / "a.fmu").write_bytes(b"not read")
    for name, text in (files or {}).items():
        (folder / name).write_text(text)
    (folder / "SystemStructure.ssd").write_text(
        f"{HEAD}<ssd:System name=\"top\">{system_head}<ssd:Elements>{elements}</ssd:Elements>"
        f"{system_extra}</ssd:System>{after_system}</ssd:SystemStructureDescription>\n")
    return folder


SSV_FILE = ('<?xml version="1.0" encoding="UTF-8"?>\n'
            '<ssv:ParameterSet version="1.0" name="values"'
            ' xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues">'
            '<ssv:Parameters>'
            '<ssv:Parameter name="K"><ssv:Real value="2.5" unit="N/m"/></ssv:Parameter>'
            '<ssv:Parameter name="n"><ssv:Integer value="3"/></ssv:Parameter>'
            '<ssv:Parameter name="on"><ssv:Boolean value="true"/></ssv:Parameter>'
            '<ssv:Parameter name="label"><ssv:String value="left"/></ssv:Parameter>'
            '</ssv:Parameters></ssv:ParameterSet>\n')


def test_parameters_from_ssv_files_inline_sets_prefixes_and_the_system(tmp_path):
    inline = ('<ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>'
              '<ssv:ParameterSet version="1.0" name="inline"><ssv:Parameters>'
              '<ssv:Parameter name="M"><ssv:Real value="1.5"/></ssv:Parameter>'
              '</ssv:Parameters></ssv:ParameterSet></ssd:ParameterValues></ssd:ParameterBinding>'
              '<ssd:ParameterBinding source="values.ssv"/></ssd:ParameterBindings>')
    system = ('<ssd:ParameterBindings>'
              '<ssd:ParameterBinding source="values.ssv" prefix="b."/>'
              '<ssd:ParameterBinding source="sys.ssv"/></ssd:ParameterBindings>')
    sys_values = SSV_FILE.replace('name="K"><ssv:Real value="2.5"',
                                  'name="a.K"><ssv:Real value="9.0"').replace('name="n"',
                                                                               'name="gain"')
    folder = hand_written(
        tmp_path / "ssp", COMPONENT.format(name="a", inner=inline) +
        COMPONENT.format(name="b", inner=""),
        system_extra='<ssd:Connections><ssd:Connection startElement="a" startConnector="y" '
                     'endElement="b" endConnector="u"/></ssd:Connections>',
        after_system='<ssd:DefaultExperiment startTime="1" stopTime="3"/>',
        files={"values.ssv": SSV_FILE, "sys.ssv": sys_values}, system_head=system)
    read = read_ssp(folder)
    a, b = read.components
    # the system-level a.K (3rd binding) overrides the component's own K
    assert dict(a.parameters) == {"M": 1.5, "K": 9.0, "n": 3, "on": True, "label": "left"}
    assert dict(b.parameters) == {"K": 2.5, "n": 3, "on": True, "label": "left"}
    assert type(a.parameters["n"]) is int and type(a.parameters["on"]) is bool
    assert dict(read.parameters) == {"gain": 3, "on": True, "label": "left"}
    assert a.fmu == folder / "resources" / "a.fmu"
    assert (read.start_time, read.stop_time, read.step) == (1.0, 3.0, None)
    assert read.connections == (Connection("a", "y", "b", "u"),)
    # the same folder zipped reads the same
    archive = tmp_path / "hand.ssp"
    with zipfile.ZipFile(archive, "w") as z:
        for path in sorted(folder.rglob("*")):
            if path.is_file():
                z.write(path, path.relative_to(folder).as_posix())
    zipped = read_ssp(archive)
    assert [dict(c.parameters) for c in zipped.components] == [dict(a.parameters),
                                                               dict(b.parameters)]


REFUSED = [
    ("nested", COMPONENT.format(name="a", inner="") +
     '<ssd:System name="inner"><ssd:Elements/></ssd:System>', "", "",
     r"ssd:System 'inner' \(line 3\): a nested ssd:System is not supported"),
    ("dictionary reference", '<ssd:SignalDictionaryReference name="d" dictionary="D"/>', "", "",
     r"ssd:SignalDictionaryReference 'd' \(line 3\): signal dictionaries are not supported"),
    ("dictionary", COMPONENT.format(name="a", inner=""),
     '<ssd:SignalDictionaries><ssd:SignalDictionary name="D" source="d.ssb"/>'
     '</ssd:SignalDictionaries>', "", r"ssd:SignalDictionaries \(line 3\): signal dictionaries"),
    ("mapping", COMPONENT.format(name="a", inner=(
        '<ssd:ParameterBindings><ssd:ParameterBinding source="values.ssv">'
        '<ssd:ParameterMapping source="map.ssm"/></ssd:ParameterBinding>'
        '</ssd:ParameterBindings>')), "", "",
     r"ssd:ParameterMapping \(line 3\): parameter mappings are not supported"),
    ("not an FMU", COMPONENT.format(name="a", inner="").replace(
        'source=', 'type="application/x-ssp-package" source='), "", "",
     r"ssd:Component 'a' \(line 3\): component type 'application/x-ssp-package' is not "
     r"supported \(only application/x-fmu-sharedlibrary\)"),
    ("transformation", COMPONENT.format(name="a", inner="") + COMPONENT.format(name="b", inner=""),
     '<ssd:Connections><ssd:Connection startElement="a" startConnector="y" endElement="b" '
     'endConnector="u"><ssc:LinearTransformation factor="2"/></ssd:Connection>'
     '</ssd:Connections>', "",
     r"ssc:LinearTransformation \(line 3\): connection transformations are not supported"),
    ("missing FMU", COMPONENT.format(name="a", inner="").replace("resources/a.fmu",
                                                                 "resources/b.fmu"), "", "",
     r"ssd:Component 'a' \(line 3\): source 'resources/b.fmu' is not in"),
    ("binding of another type", COMPONENT.format(name="a", inner=(
        '<ssd:ParameterBindings><ssd:ParameterBinding type="application/x-other" '
        'source="values.ssv"/></ssd:ParameterBindings>')), "", "",
     r"ssd:ParameterBinding \(line 3\): type 'application/x-other' is not supported"),
    ("other element", '<ssd:Element name="x" source="resources/a.fmu"/>', "", "",
     r"ssd:Element 'x' \(line 3\): only ssd:Component elements are supported"),
    ("missing ssv", COMPONENT.format(name="a", inner=(
        '<ssd:ParameterBindings><ssd:ParameterBinding source="nope.ssv"/>'
        '</ssd:ParameterBindings>')), "", "",
     r"ssd:ParameterBinding \(line 3\): no file 'nope.ssv'"),
    ("URI source", COMPONENT.format(name="a", inner="").replace(
        "resources/a.fmu", "http://example.org/a.fmu"), "", "",
     r"source 'http://example.org/a.fmu' is not a relative path"),
]


@pytest.mark.parametrize("case, elements, system_extra, after, match", REFUSED,
                         ids=[c[0] for c in REFUSED])
def test_reader_refuses_what_it_does_not_support_naming_file_and_element(
        tmp_path, case, elements, system_extra, after, match):
    folder = hand_written(tmp_path / "ssp", elements, system_extra, after,
                          files={"values.ssv": SSV_FILE})
    with pytest.raises(InputError, match=match) as info:
        read_ssp(folder)
    message = str(info.value)
    assert message.startswith(str(folder / "SystemStructure.ssd")), message
    assert "\n" not in message


def _zip_with(path: Path, name: str, data: bytes = b"x", mode: int | None = None) -> Path:
    folder = hand_written(path.parent / "src", COMPONENT.format(name="a", inner=""))
    with zipfile.ZipFile(path, "w") as archive:
        archive.write(folder / "SystemStructure.ssd", "SystemStructure.ssd")
        archive.write(folder / "resources" / "a.fmu", "resources/a.fmu")
        info = zipfile.ZipInfo(name)
        if mode is not None:
            info.external_attr = mode << 16
        archive.writestr(info, data)
    return path


@pytest.mark.parametrize("entry, mode, why", [
    ("../escape.txt", None, "climbs out with '..'"),
    ("resources/../../escape.txt", None, "climbs out with '..'"),
    ("/escape.txt", None, "is an absolute path"),
    ("C:/escape.txt", None, "is an absolute path"),
    ("resources\\..\\..\\escape.txt", None, "climbs out with '..'"),
    ("resources/link", stat.S_IFLNK | 0o777, "is a symbolic link"),
])
def test_archive_entries_must_stay_inside_the_extraction_folder(tmp_path, entry, mode, why):
    archive = _zip_with(tmp_path / "bad.ssp", entry, b"/etc/passwd", mode)
    target = tmp_path / "deep" / "x"
    with pytest.raises(InputError, match=re.escape(f"entry {entry!r} {why}")):
        read_ssp(archive, extract_to=target)
    assert not target.exists()
    assert not (tmp_path / "escape.txt").exists() and not (tmp_path / "deep" / "escape.txt").exists()


def test_archive_sources_must_not_leave_the_archive(tmp_path):
    folder = hand_written(tmp_path / "src", COMPONENT.format(name="a", inner="").replace(
        "resources/a.fmu", "../a.fmu"))
    archive = tmp_path / "up.ssp"
    with zipfile.ZipFile(archive, "w") as z:
        z.write(folder / "SystemStructure.ssd", "SystemStructure.ssd")
    with pytest.raises(InputError, match=r"source '\.\./a\.fmu' leaves the archive"):
        read_ssp(archive)


def test_archives_beyond_the_limits_are_refused_before_reading(tmp_path, monkeypatch):
    archive = _zip_with(tmp_path / "big.ssp", "resources/extra.txt", b"x" * 100)
    assert read_ssp(archive).components[0].name == "a"
    monkeypatch.setenv("FMI_PD_MAX_FMU_ENTRIES", "2")
    with pytest.raises(InputError, match=r"big.ssp: refused: 3 entries, more than the limit "
                                         r"of 2 \(FMI_PD_MAX_FMU_ENTRIES\)"):
        read_ssp(archive)
    monkeypatch.setenv("FMI_PD_MAX_FMU_ENTRIES", "100")
    monkeypatch.setenv("FMI_PD_MAX_FMU_BYTES", "50")
    with pytest.raises(InputError, match=r"big.ssp: refused: it inflates to more than"):
        read_ssp(archive)
