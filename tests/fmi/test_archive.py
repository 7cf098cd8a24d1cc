"""Bad FMUs give one-line errors naming the file and the problem, never a traceback."""

from __future__ import annotations

import stat
import zipfile
from pathlib import Path

import pytest

from fmi_pd.cli import main
from fmi_pd.errors import InputError
from fmi_pd.fmi.archive import extract_fmu, inspect_fmu
from helpers.paths import THIRD_PARTY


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
