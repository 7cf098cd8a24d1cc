"""Open an FMU file a user brings, refusing bad ones with one line that says why.

Every FMU fmi-pd loads is treated as untrusted. It goes through :func:`inspect_fmu`: is it a
zip, does it hold a readable ``modelDescription.xml`` of FMI 2.0 or 3.0, would any entry
extract outside its folder (absolute, ``..``, a symbolic link), is every ``modelIdentifier`` a
plain file name, and do its entries stay within the limits on their number and total
uncompressed size (:func:`limits`, set by ``FMI_PD_MAX_FMU_BYTES`` and
``FMI_PD_MAX_FMU_ENTRIES``), all checked before anything is written. Whether it has a binary
for this platform is asked per interface with :meth:`FMUArchive.require_binary`, and the
library that is loaded must resolve inside the extraction folder (:func:`library_path`).

:func:`extracted` extracts an FMU once per content (keyed by its SHA-256) into a folder owned
by the process that made it (:func:`extraction_root`), and only what loading it needs: the
model description, this platform's binaries and the resources.
"""

from __future__ import annotations

import atexit
import hashlib
import os
import re
import shutil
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

__all__ = ["FMUArchive", "inspect_fmu", "extract_fmu", "extracted", "extraction_root",
           "set_extraction_root", "library_path", "limits", "content_hash", "unsafe_entry",
           "INTERFACES"]

#: The FMI interfaces by the element that declares them in the model description (fmi-pd
#: runs the first two; an FMU offering only Scheduled Execution is described, not run).
INTERFACES = ("ModelExchange", "CoSimulation", "ScheduledExecution")

#: Default limits of an archive: total uncompressed size and number of entries.
DEFAULT_MAX_BYTES = 4 * 2**30
DEFAULT_MAX_ENTRIES = 20_000
_PLAIN_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]*")


def limits() -> tuple[int, int]:
    """``(bytes, entries)``: the largest total uncompressed size and number of entries an FMU
    may have (``FMI_PD_MAX_FMU_BYTES``, ``FMI_PD_MAX_FMU_ENTRIES``; 4 GiB and 20000)."""
    def read(name: str, default: int) -> int:
        text = os.environ.get(name)
        if text is None:
            return default
        try:
            value = int(float(text))
        except ValueError:
            raise InputError(f"${name}: must be a number, got {text!r}") from None
        if value <= 0:
            raise InputError(f"${name}: must be > 0, got {text!r}")
        return value
    return read("FMI_PD_MAX_FMU_BYTES", DEFAULT_MAX_BYTES), \
        read("FMI_PD_MAX_FMU_ENTRIES", DEFAULT_MAX_ENTRIES)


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


def unsafe_entry(info: zipfile.ZipInfo) -> str | None:
    """Why extracting `info` would write outside its archive's folder (zip slip), or None if
    it would not; for FMUs and for the SSP archives that hold them."""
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
    max_bytes, max_entries = limits()
    try:
        with zipfile.ZipFile(path) as archive:
            infos = archive.infolist()
            if len(infos) > max_entries:
                raise InputError(f"{path}: refused: {len(infos)} entries, more than the limit "
                                 f"of {max_entries} (FMI_PD_MAX_FMU_ENTRIES)")
            total = sum(i.file_size for i in infos)
            if total > max_bytes:
                raise InputError(f"{path}: refused: it inflates to {total / 2**20:.0f} MiB, "
                                 f"more than the limit of {max_bytes / 2**20:.0f} MiB "
                                 f"(FMI_PD_MAX_FMU_BYTES)")
            for info in infos:
                reason = unsafe_entry(info)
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
        raise InputError(f"{path}: the FMU declares no interface (ModelExchange, "
                         f"CoSimulation or ScheduledExecution)")
    for tag, identifier in identifiers.items():
        if not _PLAIN_NAME.fullmatch(identifier) or ".." in identifier:
            raise InputError(f"{path}: refused: {tag} modelIdentifier {identifier!r} is not a "
                             f"plain file name (letters, digits, _ . + -; no separator, no "
                             f"'..', not absolute)")
    guid = root.get("guid") or root.get("instantiationToken") or ""
    return FMUArchive(path=path, fmi_version=version, model_name=root.get("modelName", ""),
                      guid=guid, identifiers=identifiers, entries=names, attributes=attributes)


def extract_fmu(path: str | Path, destination: str | Path | None = None) -> Path:
    """Extract a checked FMU, whole, into `destination` (a new temporary folder by default)."""
    archive = inspect_fmu(path)
    target = Path(destination) if destination else Path(tempfile.mkdtemp(prefix="fmi-pd-fmu-"))
    with zipfile.ZipFile(archive.path) as zf:
        zf.extractall(target)
    return target


def content_hash(path: str | Path) -> str:
    """The SHA-256 of a file, in hex."""
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


_root: Path | None = None
_own_root = False


def _remove_root() -> None:
    if _own_root and _root is not None:
        shutil.rmtree(_root, ignore_errors=True)


def extraction_root() -> Path:
    """The folder of this process's extractions (made on first use; removed at exit by the
    process that made it, not by child processes that were given it)."""
    global _root, _own_root
    if _root is None:
        _root, _own_root = Path(tempfile.mkdtemp(prefix="fmi-pd-fmus-")), True
        atexit.register(_remove_root)
    return _root


def set_extraction_root(folder: str | Path | None) -> None:
    """Use `folder` (made and removed by another process) for extractions; None: forget it.
    A root this process made is removed now, as it would be at exit."""
    global _root, _own_root
    _remove_root()
    _root, _own_root = (Path(folder) if folder is not None else None), False


def _needed(name: str, platform: str) -> bool:
    """Whether loading the FMU needs the archive entry `name` on this platform."""
    return (name == "modelDescription.xml" or name.startswith("resources/")
            or name.startswith(f"binaries/{platform}/"))


def extracted(path: str | Path) -> Path:
    """The folder holding the FMU's model description, this platform's binaries and its
    resources, extracted once per content under :func:`extraction_root`.

    Concurrent callers (worker processes sharing the root) extract into a folder of their
    own and rename it into place; the first one wins, the others remove theirs.
    """
    archive = inspect_fmu(path)
    target = extraction_root() / content_hash(archive.path)
    if target.is_dir():
        return target
    partial = Path(tempfile.mkdtemp(prefix=f".{target.name[:16]}-", dir=target.parent))
    try:
        with zipfile.ZipFile(archive.path) as zf:
            for info in zf.infolist():
                if _needed(info.filename, archive.platform) and not info.is_dir():
                    zf.extract(info, partial)
        (partial / "resources").mkdir(exist_ok=True)  # FMUs may expect the folder
        try:
            os.rename(partial, target)
        except OSError:  # another process was first
            if not target.is_dir():
                raise
            shutil.rmtree(partial, ignore_errors=True)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return target


def library_path(archive: FMUArchive, interface: str, folder: Path) -> Path:
    """The shared library of `interface` in the extraction `folder`, which it must resolve
    inside (a link or name leading elsewhere is refused)."""
    library = folder / archive.require_binary(interface)
    real, inside = os.path.realpath(library), os.path.realpath(folder)
    if os.path.commonpath([real, inside]) != inside:
        raise InputError(f"{archive.path}: refused: the {interface} library resolves outside "
                         f"the FMU's folder ({library.name})")
    if not os.path.isfile(real):
        raise InputError(f"{archive.path}: no binary for this platform ({archive.platform}): "
                         f"{library.relative_to(folder)} is missing")
    return Path(real)
