"""Assemble plant FMUs: generate, compile, zip; and keep a cache of up-to-date builds.

An FMU's GUID is a hash of everything it is built from (the model's files, the framework, the
official FMI headers and this build code), so an FMU is up to date exactly when its GUID equals
the one its sources give now. Builds write to a temporary file and rename it, so parallel
workers never see a half-written FMU.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import uuid
import zipfile
from importlib import resources
from pathlib import Path

from fmpy import platform as fmpy_platform
from fmpy import platform_tuple as fmpy_platform_tuple
from fmpy import sharedLibraryExtension
from lxml import etree

from fmi_pd.build.c_tables import variables_header, variables_source
from fmi_pd.compiler import cache_dir, compile_shared_library
from fmi_pd.build.declaration import load_declaration
from fmi_pd.build.model_description_fmi2 import SOURCE_FILES, model_description_xml
from fmi_pd.build.model_description_fmi3 import (
    SOURCE_FILES3,
    build_description3_xml,
    model_description3_xml,
)
from fmi_pd.errors import BuildError, InputError

__all__ = ["model_source_dir", "builtin_models", "build_fmu", "builtin_fmu", "resolve_fmu",
           "cache_dir", "fmu_guid", "source_guid", "is_up_to_date", "FMI_VERSIONS"]

_FRAMEWORK = "framework"
_BUILD_CODE = tuple(sorted(Path(__file__).parent.glob("*.py")))

#: The FMI versions a plant can be built for, and the framework files only one of them uses.
FMI_VERSIONS = ("2.0", "3.0")
_VERSION_ONLY = {"2.0": ("framework_fmi2.c",), "3.0": ("framework_fmi3.c",)}
#: The official headers of each version (BSD-licensed, published with the standard), which the
#: framework compiles against: those fmpy ships in its folder c-code/, copied into sources/.
_FMI_HEADERS = {"2.0": ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
                "3.0": ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h")}


def model_source_dir() -> Path:
    """The folder of the plant sources (``plant_models/``; shipped inside the package)."""
    return Path(str(resources.files("fmi_pd.plant_models")))


def builtin_models() -> list[str]:
    """The model identifiers of the built-in plants, sorted."""
    root = model_source_dir()
    return sorted(p.parent.name for p in root.glob("*/model.toml"))


def _model_dir(model: str | Path) -> Path:
    path = Path(model)
    if not (path.is_dir() and (path / "model.toml").is_file()):
        path = model_source_dir() / str(model)
    if (path / "model.toml").is_file():
        if not (path / "model.c").is_file():
            raise InputError(f"{path}: model.toml has no model.c beside it")
        return path
    raise InputError(
        f"unknown plant model {str(model)!r}: built-in models are {', '.join(builtin_models())}")


def _check_version(fmi_version: str) -> str:
    if fmi_version not in FMI_VERSIONS:
        raise InputError(f"unsupported FMI version {fmi_version!r}: choose one of "
                         f"{', '.join(FMI_VERSIONS)}")
    return fmi_version


def _framework_files(fmi_version: str = "2.0") -> list[Path]:
    """The framework's C files an FMU of `fmi_version` is built from."""
    others = {name for version, names in _VERSION_ONLY.items() if version != fmi_version
              for name in names}
    framework = model_source_dir() / _FRAMEWORK
    return [p for p in sorted(framework.glob("*.[ch]")) if p.name not in others]


def _fmi_headers(fmi_version: str = "2.0") -> list[Path]:
    """The official FMI headers of `fmi_version`, from the installed fmpy."""
    folder = Path(str(resources.files("fmpy"))) / "c-code"
    headers = [folder / name for name in _FMI_HEADERS[fmi_version]]
    missing = [p.name for p in headers if not p.is_file()]
    if missing:
        raise BuildError(f"the official FMI {fmi_version} headers ({', '.join(missing)}) are "
                         f"missing from fmpy's folder {folder}: reinstall fmpy")
    return headers


def _inputs(model_dir: Path, fmi_version: str = "2.0") -> list[Path]:
    files = [model_dir / "model.toml", model_dir / "model.c"]
    files += _framework_files(fmi_version) + _fmi_headers(fmi_version)
    return files + list(_BUILD_CODE)


def source_guid(model: str | Path, fmi_version: str = "2.0") -> str:
    """The GUID (FMI 3.0: instantiation token) an FMU of `model` built from the current
    sources has."""
    digest = hashlib.sha256()
    if _check_version(fmi_version) != "2.0":
        digest.update(f"FMI {fmi_version}".encode())
    for path in _inputs(_model_dir(model), fmi_version):
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return "{" + str(uuid.UUID(bytes=digest.digest()[:16])) + "}"


def fmu_guid(fmu: str | Path) -> str | None:
    """The GUID (FMI 3.0: instantiation token) in an FMU's model description, or None if it
    cannot be read."""
    try:
        with zipfile.ZipFile(fmu) as archive:
            root = etree.fromstring(archive.read("modelDescription.xml"))
        return root.get("guid") or root.get("instantiationToken")
    except (OSError, KeyError, zipfile.BadZipFile, etree.XMLSyntaxError):
        return None


def is_up_to_date(model: str | Path, out_dir: str | Path, fmi_version: str = "2.0") -> bool:
    """Whether ``out_dir`` holds an FMU of `model` (for `fmi_version`) built from its current
    sources."""
    model_dir = _model_dir(model)
    return fmu_guid(Path(out_dir) / f"{model_dir.name}.fmu") == source_guid(model_dir,
                                                                            fmi_version)


def build_fmu(model: str | Path, out_dir: str | Path = "fmus", force: bool = False,
              fmi_version: str = "2.0") -> Path:
    """Build the FMU of a plant model (a built-in name or a model folder).

    Parameters
    ----------
    model : str or Path
        A built-in model identifier (see :func:`builtin_models`) or a folder with
        ``model.toml`` and ``model.c``.
    out_dir : str or Path
        Where ``<model>.fmu`` is written.
    force : bool
        Rebuild even when the FMU there is up to date.
    fmi_version : str
        ``"2.0"`` (default) or ``"3.0"``; both give ``<model>.fmu`` with Model Exchange and
        Co-Simulation, so builds of the two versions go to different folders.

    Returns
    -------
    Path
        The FMU file.
    """
    fmi3 = _check_version(fmi_version) == "3.0"
    model_dir = _model_dir(model)
    decl = load_declaration(model_dir)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    target = out_dir / f"{decl.name}.fmu"
    if not force and is_up_to_date(model_dir, out_dir, fmi_version):
        return target
    guid = source_guid(model_dir, fmi_version)
    description = (model_description3_xml if fmi3 else model_description_xml)(decl, guid)

    with tempfile.TemporaryDirectory(prefix=f"fmi-pd-{decl.name}-") as tmp:
        sources = Path(tmp) / "sources"
        sources.mkdir()
        headers = _fmi_headers(fmi_version)
        for path in _framework_files(fmi_version) + headers:
            (sources / path.name).write_bytes(path.read_bytes())
        for name in ("model.c", "model.toml"):
            (sources / name).write_bytes((model_dir / name).read_bytes())
        (sources / "model_variables.h").write_text(variables_header(decl, guid))
        (sources / "model_variables.c").write_text(variables_source(decl))
        if fmi3:
            (sources / "buildDescription.xml").write_bytes(build_description3_xml(decl))
        library = Path(tmp) / f"{decl.name}{sharedLibraryExtension}"
        # the official headers are included from fmpy's folder; the copies in sources/ make
        # the FMU rebuildable from its sources alone
        compile_shared_library([sources / name for name in (SOURCE_FILES3 if fmi3 else
                                                            SOURCE_FILES)],
                               [headers[0].parent, sources], library)
        platform = fmpy_platform_tuple if fmi3 else fmpy_platform

        fd, partial = tempfile.mkstemp(dir=out_dir, prefix=f".{decl.name}-", suffix=".fmu")
        os.close(fd)
        try:
            with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
                archive.writestr("modelDescription.xml", description)
                archive.write(library, f"binaries/{platform}/{library.name}")
                for path in sorted(sources.iterdir()):
                    archive.write(path, f"sources/{path.name}")
            os.replace(partial, target)
        finally:
            if os.path.exists(partial):
                os.remove(partial)
    return target


def builtin_fmu(name: str) -> Path:
    """The FMU of a built-in plant, built on demand (cached, rebuilt when sources change)."""
    return build_fmu(name, cache_dir())


def resolve_fmu(fmu: str | Path) -> Path:
    """An existing ``.fmu`` path, or the FMU of a built-in plant name (built on demand)."""
    path = Path(fmu)
    if path.suffix.lower() == ".fmu" or path.exists():
        if not path.is_file():
            raise InputError(f"{path}: no such FMU file")
        return path
    if str(fmu) in builtin_models():
        return builtin_fmu(str(fmu))
    raise InputError(f"{fmu}: neither an .fmu file nor a built-in plant "
                     f"({', '.join(builtin_models())})")
