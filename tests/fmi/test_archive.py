"""Bad FMUs give one-line errors naming the file and the problem, never a traceback."""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

import pytest

from fmi_pd.cli import main
from fmi_pd.errors import InputError
from fmi_pd.fmi.archive import extract_fmu, extraction_root, inspect_fmu, library_path
from fmi_pd.scenario.format import load_scenario
from fmi_pd.scenario.runs import check_runnable
from helpers.paths import THIRD_PARTY
from helpers.scenario_files import agv_scenario


def _rezip(source: Path, target: Path, drop: str = "", extra: dict[str, bytes] | None = None,
           replace: dict[str, bytes] | None = None) -> Path:
    with zipfile.ZipFile(source) as src, zipfile.ZipFile(target, "w") as dst:
        for info in src.infolist():
            if drop and info.filename.startswith(drop):
                continue
            data = (replace or {}).get(info.filename, src.read(info.filename))
            dst.writestr(info.filename, data)
        for name, data in (extra or {}).items():
            dst.writestr(name, data)
    return target


def _expect(path: Path, message: str, capsys) -> None:
    with pytest.raises(InputError, match=message):
        inspect_fmu(path)
    assert main(["info", str(path)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err
    assert str(path) in err


def test_missing_file(tmp_path, capsys):
    _expect(tmp_path / "nothing.fmu", "no such FMU file", capsys)


def test_not_a_zip(tmp_path, capsys):
    path = tmp_path / "plain.fmu"
    path.write_text("not a zip")
    _expect(path, "not a zip archive", capsys)


def test_no_model_description(plant_fmus, tmp_path, capsys):
    path = _rezip(plant_fmus["AGV"], tmp_path / "bare.fmu", drop="modelDescription.xml")
    _expect(path, "no modelDescription.xml", capsys)


@pytest.mark.parametrize("entry, reason", [
    ("../outside.txt", "climbs out"),
    ("binaries/../../outside.txt", "climbs out"),
    ("/tmp/absolute.txt", "absolute path"),
])
def test_zip_slip_is_refused(plant_fmus, tmp_path, capsys, entry, reason):
    path = _rezip(plant_fmus["AGV"], tmp_path / "slip.fmu", extra={entry: b"x"})
    _expect(path, reason, capsys)
    with pytest.raises(InputError):
        extract_fmu(path, tmp_path / "out")
    assert not (tmp_path / "outside.txt").exists()


def test_symlink_entry_is_refused(plant_fmus, tmp_path, capsys):
    path = _rezip(plant_fmus["AGV"], tmp_path / "link.fmu")
    with zipfile.ZipFile(path, "a") as archive:
        info = zipfile.ZipInfo("resources/link")
        info.external_attr = (stat.S_IFLNK | 0o777) << 16
        archive.writestr(info, "/etc/passwd")
    _expect(path, "symbolic link", capsys)


def test_unsupported_fmi_version(plant_fmus, tmp_path, capsys):
    with zipfile.ZipFile(plant_fmus["AGV"]) as archive:
        xml = archive.read("modelDescription.xml").replace(b'fmiVersion="2.0"', b'fmiVersion="1.0"')
    path = _rezip(plant_fmus["AGV"], tmp_path / "old.fmu", replace={"modelDescription.xml": xml})
    _expect(path, "FMI 1.0 is not supported", capsys)


def test_broken_model_description(plant_fmus, tmp_path, capsys):
    path = _rezip(plant_fmus["AGV"], tmp_path / "broken.fmu",
                  replace={"modelDescription.xml": b"<fmiModelDescription"})
    _expect(path, "not valid XML", capsys)


def test_no_binary_for_this_platform(plant_fmus, tmp_path):
    path = _rezip(plant_fmus["AGV"], tmp_path / "nobinary.fmu", drop="binaries/")
    archive = inspect_fmu(path)
    with pytest.raises(InputError, match=r"no binary for this platform \(linux64\).*none"):
        archive.require_binary("CoSimulation")


def test_a_good_fmu_extracts(plant_fmus, tmp_path):
    archive = inspect_fmu(plant_fmus["AGV"])
    assert archive.fmi_version == "2.0" and archive.platforms == ("linux64",)
    assert archive.require_binary("ModelExchange") == "binaries/linux64/AGV.so"
    folder = extract_fmu(plant_fmus["AGV"], tmp_path / "agv")
    assert (folder / "binaries" / "linux64" / "AGV.so").is_file()


@pytest.mark.skipif(not THIRD_PARTY.is_dir(), reason="shared/third_party_fmus is not beside the clone")
@pytest.mark.parametrize("name", ["edrive_mass", "emachine_model", "stimuli_model"])
def test_third_party_fmus_are_described(name, capsys):
    assert main(["info", str(THIRD_PARTY / f"{name}.fmu")]) == 0
    out = capsys.readouterr().out
    assert "Dymola" in out and "linux64, win64" in out


# ------------------------------- hostile archives, for the plant and for FMU blocks, both versions --

_MARKER_LIBRARY = r"""
#include <stdio.h>
#include <stdlib.h>
/* Runs when the library is loaded: leaves the file named by $FMI_PD_TEST_MARKER. */
__attribute__((constructor)) static void loaded(void)
{
    const char *marker = getenv("FMI_PD_TEST_MARKER");
    FILE *file = marker ? fopen(marker, "w") : NULL;
    if (file) fclose(file);
}
"""


@pytest.fixture(scope="module")
def outside_library(tmp_path_factory) -> Path:
    """A shared library outside any FMU whose constructor leaves a marker file when loaded."""
    from fmi_pd.compiler import find_compiler

    folder = tmp_path_factory.mktemp("outside")
    (folder / "libx.c").write_text(_MARKER_LIBRARY)
    subprocess.run([*find_compiler(), "-shared", "-fPIC", str(folder / "libx.c"), "-o",
                    str(folder / "libx.so")], check=True)
    return folder / "libx.so"


def test_the_outside_library_leaves_its_marker_when_loaded(outside_library, tmp_path):
    """The control of the tests below: loading it really does leave the marker."""
    marker = tmp_path / "loaded"
    subprocess.run([sys.executable, "-c", f"import ctypes; ctypes.CDLL({str(outside_library)!r})"],
                   env={**os.environ, "FMI_PD_TEST_MARKER": str(marker)}, check=True)
    assert marker.exists()


def _identifier(source: Path, target: Path, identifier: str, decoy: bool = False) -> Path:
    """`source` with every modelIdentifier set to `identifier` (and, with `decoy`, an entry
    at the path the old loader would have looked for its library)."""
    with zipfile.ZipFile(source) as archive:
        xml = archive.read("modelDescription.xml").decode()
        library = archive.read(inspect_fmu(source).binary("CoSimulation"))
    xml = re.sub(r'modelIdentifier="[^"]*"', f'modelIdentifier="{identifier}"', xml)
    platform = inspect_fmu(source).platform
    extra = {f"binaries/{platform}/{identifier}.so": library} if decoy else {}
    return _rezip(source, target, replace={"modelDescription.xml": xml.encode()}, extra=extra)


def _symlink(source: Path, target: Path, entry: str, points_to: str) -> Path:
    _rezip(source, target, drop=entry)
    with zipfile.ZipFile(target, "a") as archive:
        info = zipfile.ZipInfo(entry)
        info.external_attr = (stat.S_IFLNK | 0o777) << 16
        archive.writestr(info, points_to)
    return target


def _inflating(source: Path, target: Path) -> Path:
    _rezip(source, target)
    with zipfile.ZipFile(target, "a", compression=zipfile.ZIP_DEFLATED) as archive:
        archive.writestr("resources/zeros", bytes(64 * 2**20))  # 64 MiB, ~64 KiB zipped
    return target


def _many_entries(source: Path, target: Path) -> Path:
    return _rezip(source, target, extra={f"resources/{i}.txt": b"x" for i in range(50)})


def _not_a_zip(source: Path, target: Path) -> Path:
    target.write_bytes(b"\x7fELF" + bytes(1000))
    return target


#: name -> (make(source, target, outside library), what the one line says)
HOSTILE = {
    "absolute identifier with a decoy": (
        lambda s, t, lib: _identifier(s, t, str(lib.with_suffix("")), decoy=True),
        r"modelIdentifier '/.*libx' is not a plain file name"),
    "climbing identifier": (
        lambda s, t, lib: _identifier(s, t, "../../../" + lib.stem),
        r"modelIdentifier '\.\./\.\./\.\./libx' is not a plain file name"),
    "identifier with a separator": (
        lambda s, t, lib: _identifier(s, t, "sub/AGV", decoy=True),
        r"modelIdentifier 'sub/AGV' is not a plain file name"),
    "symlink entry": (lambda s, t, lib: _symlink(s, t, "resources/link", "/etc/passwd"),
                      r"entry 'resources/link' is a symbolic link"),
    "library as a symlink out": (
        lambda s, t, lib: _symlink(s, t, inspect_fmu(s).binary("CoSimulation"), str(lib)),
        r"entry 'binaries/.*/AGV\.so' is a symbolic link"),
    "zip slip": (lambda s, t, lib: _rezip(s, t, extra={"../outside.txt": b"x"}),
                 r"entry '\.\./outside\.txt' climbs out"),
    "inflating entry": (lambda s, t, lib: _inflating(s, t),
                        r"it inflates to \d+ MiB, more than the limit of 8 MiB "
                        r"\(FMI_PD_MAX_FMU_BYTES\)"),
    "too many entries": (lambda s, t, lib: _many_entries(s, t),
                         r"\d+ entries, more than the limit of 40 \(FMI_PD_MAX_FMU_ENTRIES\)"),
    "not a zip": (lambda s, t, lib: _not_a_zip(s, t), r"not an FMU \(not a zip archive\)"),
    "no binary for this platform": (lambda s, t, lib: _rezip(s, t, drop="binaries/"),
                                    r"no binary for this platform"),
}

_BLOCK = '\n[blocks.extra]\ntype = "FMU"\nfmu = "{fmu}"\n'


def _scenario(tmp_path: Path, fmu: Path, where: str) -> Path:
    path = agv_scenario(tmp_path)
    text = path.read_text()
    if where == "plant":
        text = text.replace('fmu = "AGV"', f'fmu = "{fmu}"')
    else:  # the plant is the built-in AGV; the hostile FMU is a further block
        text = text.replace("[connect]", _BLOCK.replace("{fmu}", str(fmu)) + "\n[connect]")
    path.write_text(text)
    return path


@pytest.mark.parametrize("where", ["plant", "block"])
@pytest.mark.parametrize("hostile", HOSTILE, ids=list(HOSTILE))
def test_a_hostile_fmu_is_refused_with_one_line_before_anything_is_written(
        plant_fmus_by_version, outside_library, tmp_path, capsys, monkeypatch, fmi_version,
        hostile, where):
    make, message = HOSTILE[hostile]
    extractions = sorted(extraction_root().iterdir())  # this process's extracted FMUs
    monkeypatch.setenv("FMI_PD_MAX_FMU_BYTES", str(8 * 2**20))
    monkeypatch.setenv("FMI_PD_MAX_FMU_ENTRIES", "40")
    marker = tmp_path / "loaded"
    monkeypatch.setenv("FMI_PD_TEST_MARKER", str(marker))
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(scratch))
    agv = plant_fmus_by_version[fmi_version]["AGV"]
    fmu = make(agv, tmp_path / "hostile.fmu", outside_library)
    (tmp_path / "good").mkdir()
    good = _scenario(tmp_path / "good", _rezip(agv, tmp_path / "good.fmu"), where)
    check_runnable(load_scenario(good))  # the same scenario with an intact copy is runnable
    path = _scenario(tmp_path, fmu, where)

    assert main(["simulate", str(path), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert str(fmu) in err and re.search(message, err), err
    assert sorted(extraction_root().iterdir()) == extractions  # nothing extracted
    assert list(scratch.iterdir()) == [] and list((tmp_path / "out").iterdir()) == []
    assert not marker.exists()  # no library of it was loaded


def test_a_library_that_resolves_outside_is_not_loaded(fmus, fmi_version, outside_library,
                                                        tmp_path):
    """The last line of defence: the library to load must resolve inside the extraction."""
    archive = inspect_fmu(fmus["AGV"])
    folder = extract_fmu(fmus["AGV"], tmp_path / "agv")
    library = folder / archive.binary("CoSimulation")
    assert library_path(archive, "CoSimulation", folder) == library.resolve()
    library.unlink()
    library.symlink_to(outside_library)
    with pytest.raises(InputError, match="the CoSimulation library resolves outside the FMU's "
                                         "folder"):
        library_path(archive, "CoSimulation", folder)


def test_the_extraction_root_a_process_made_is_removed_when_replaced_or_at_exit(tmp_path):
    """In a process of its own: the root made on first use goes when another is set (a test,
    a child given its parent's) and, otherwise, at exit; a root given to it stays."""
    code = (
        "import sys\n"
        "from fmi_pd.fmi import extraction_root, set_extraction_root\n"
        "made = extraction_root()\n"
        "assert made.is_dir()\n"
        "set_extraction_root(sys.argv[1])\n"
        "print(made, made.exists())\n"
        "set_extraction_root(None)\n"
        "print(extraction_root())\n")
    given = tmp_path / "given"
    given.mkdir()
    out = subprocess.run([sys.executable, "-c", code, str(given)], capture_output=True,
                         text=True, check=True).stdout.split()
    replaced, existed, at_exit = Path(out[0]), out[1], Path(out[2])
    assert existed == "False" and not replaced.exists()
    assert not at_exit.exists() and given.is_dir()
