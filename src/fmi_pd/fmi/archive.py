"""Open an FMU file a user brings, refusing bad ones with one line that says why.

Every FMU fmi-pd loads goes through :func:`inspect_fmu` (is it a zip, does it hold a
readable ``modelDescription.xml`` of FMI 2.0 or 3.0, would any entry extract outside its
folder) and :func:`extract_fmu` (which extracts only an FMU that passed). Whether it has a
binary for this platform is asked per interface with :meth:`FMUArchive.require_binary`.
"""

from __future__ import annotations

import stat
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

from fmpy import platform as platform_fmi2
from fmpy import platform_tuple as platform_fmi3
from fmpy import sharedLibraryExtension
from lxml import etree

from fmi_pd.errors import InputError

__all__ = ["FMUArchive", "inspect_fmu", "extract_fmu", "INTERFACES"]

#: The FMI interfaces by the element that declares them in the model description.
INTERFACES = ("ModelExchange", "CoSimulation")


@dataclass(frozen=True)
class FMUArchive:
    """What the archive of an FMU holds, as far as loading it is concerned."""

    path: Path
    fmi_version: str
    model_name: str
    guid: str
    identifiers: dict[str, str]  # interface -> model identifier
    entries: tuple[str, ...]
    attributes: dict[str, dict[str, str]]  # interface -> its XML attributes

    def capability(self, interface: str, name: str) -> bool:
        """A capability flag of an interface, under its FMI 2.0 or 3.0 spelling
        (``providesDirectionalDerivative(s)``, ``canGetAndSetFMUstate``/``...FMUState``)."""
        attributes = self.attributes.get(interface, {})
        spellings = {name, name.replace("FMUstate", "FMUState"), name + "s", name.rstrip("s")}
        return any(attributes.get(s) in ("true", "1") for s in spellings)

    @property
    def platform(self) -> str:
        """This machine's binaries folder name for the FMU's FMI version."""
        return platform_fmi2 if self.fmi_version.startswith("2") else platform_fmi3

    @property
    def platforms(self) -> tuple[str, ...]:
        """The binaries folders the FMU has."""
        return tuple(sorted({e.split("/")[1] for e in self.entries
                             if e.startswith("binaries/") and e.count("/") >= 2 and e.split("/")[1]}))

    def binary(self, interface: str) -> str:
        """The archive path of the shared library an interface would load on this machine."""
        return f"binaries/{self.platform}/{self.identifiers[interface]}{sharedLibraryExtension}"

    def require_binary(self, interface: str) -> str:
        """:meth:`binary`, or a one-line error if the FMU lacks that interface or binary."""
        if interface not in self.identifiers:
            have = ", ".join(self.identifiers) or "none"
            raise InputError(f"{self.path}: the FMU has no {interface} interface (it has: {have})")
        binary = self.binary(interface)
        if binary not in self.entries:
            have = ", ".join(self.platforms) or "none"
            raise InputError(f"{self.path}: no binary for this platform ({self.platform}): "
                             f"{binary} is missing (platforms in the FMU: {have})")
        return binary


def _unsafe(info: zipfile.ZipInfo) -> str | None:
    """Why extracting `info` would write outside the FMU's folder, or None if it would not."""
    name = info.filename.replace("\\", "/")
    path = PurePosixPath(name)
    if path.is_absolute() or (len(name) > 1 and name[1] == ":"):
        return "is an absolute path"
    if ".." in path.parts:
        return "climbs out with '..'"
    if stat.S_ISLNK(info.external_attr >> 16):
        return "is a symbolic link"
    return None


def inspect_fmu(path: str | Path) -> FMUArchive:
    """Check an FMU file and read what loading it needs.

    Raises
    ------
    InputError
        One line naming the file and the problem: missing, not a zip, an entry that would
        extract outside its folder (zip slip), no or unreadable ``modelDescription.xml``,
        an FMI version other than 2.0 and 3.0.
    """
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such FMU file")
    if not zipfile.is_zipfile(path):
        raise InputError(f"{path}: not an FMU (not a zip archive)")
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            for info in infos:
                reason = _unsafe(info)
                if reason:
                    raise InputError(f"{path}: refused: entry {info.filename!r} {reason} "
                                     f"(it would extract outside the FMU's folder)")
            names = tuple(i.filename for i in infos)
            if "modelDescription.xml" not in names:
                raise InputError(f"{path}: not an FMU (no modelDescription.xml at its root)")
            xml = archive.read("modelDescription.xml")
    except zipfile.BadZipFile as exc:
        raise InputError(f"{path}: not an FMU (broken zip archive: {exc})") from None
    try:
        root = etree.fromstring(xml, parser=etree.XMLParser(resolve_entities=False, no_network=True))
    except etree.XMLSyntaxError as exc:
        raise InputError(f"{path}: modelDescription.xml is not valid XML: {exc}") from None
    version = root.get("fmiVersion", "")
    if root.tag != "fmiModelDescription" or not version:
        raise InputError(f"{path}: modelDescription.xml has no fmiModelDescription with an fmiVersion")
    if not (version.startswith("2.") or version.startswith("3.")):
        raise InputError(f"{path}: FMI {version} is not supported (fmi-pd imports FMI 2.0 and 3.0)")
    attributes = {child.tag: dict(child.attrib) for child in root if child.tag in INTERFACES}
    identifiers = {tag: values.get("modelIdentifier", "") for tag, values in attributes.items()}
    if not identifiers:
        raise InputError(f"{path}: the FMU declares neither ModelExchange nor CoSimulation")
    guid = root.get("guid") or root.get("instantiationToken") or ""
    return FMUArchive(path=path, fmi_version=version, model_name=root.get("modelName", ""),
                      guid=guid, identifiers=identifiers, entries=names, attributes=attributes)


def extract_fmu(path: str | Path, destination: str | Path | None = None) -> Path:
    """Extract a checked FMU into `destination` (a new temporary folder by default)."""
    archive = inspect_fmu(path)
    target = Path(destination) if destination else Path(tempfile.mkdtemp(prefix="fmi-pd-fmu-"))
    with zipfile.ZipFile(archive.path) as zf:
        zf.extractall(target)
    return target
