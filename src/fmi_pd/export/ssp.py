"""SSP 1.0 (System Structure and Parameterization) archives: write a closed loop, read one.

The plain data of both directions: a :class:`SystemStructure` of :class:`Component` s (one
FMU each, with its :class:`Connector` s and parameter values), :class:`Connection` s from
outputs to inputs, and the default experiment.

:func:`write_ssp` writes ``<name>.ssp``: ``SystemStructure.ssd`` at the root, each FMU as a
zipped ``.fmu`` under ``resources/``, the parameter values as an ``ssv:ParameterSet``
(inline, or a ``.ssv`` file beside the ``.ssd``), the start and stop time in
``ssd:DefaultExperiment`` and the step as its ``osp:FixedStepAlgorithm baseStepSize``
annotation (SSP 1.0's DefaultExperiment has no step attribute; libcosim needs the
annotation). The prefixes ``ssd:``, ``ssc:``, ``ssv:`` are written literally (some importers
match them). :func:`closed_loop` assembles the structure of a plant and a controller FMU.

:func:`read_ssp` reads an ``.ssp`` (or a folder or ``.ssd`` file) back: components, their
connectors and FMUs (extracted, or the path inside the archive), connections, parameter
values from inline ``ssv:ParameterSet`` s and from the ``.ssv`` files ``ssd:ParameterBinding``
names, and the default experiment. It refuses, with an :class:`~fmi_pd.errors.InputError`
naming the file and the element, what it does not support: a nested ``ssd:System``, signal
dictionaries, ``ssd:ParameterMapping``, elements other than ``ssd:Component`` of type
``application/x-fmu-sharedlibrary``, connection transformations; and archive entries that
would leave the extraction folder (absolute paths, ``..``, symbolic links: the checks of
:func:`fmi_pd.fmi.unsafe_entry`) or exceed the limits of :func:`fmi_pd.fmi.limits`.
"""

from __future__ import annotations

import math
import posixpath
import re
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Mapping, Sequence, Union
from urllib.parse import unquote, urlparse

from lxml import etree

from fmi_pd.errors import InputError
from fmi_pd.files import atomic_write
from fmi_pd.fmi import limits, read_description, unsafe_entry

__all__ = [
    "Connector",
    "Component",
    "Connection",
    "SystemStructure",
    "ParameterValue",
    "SSD",
    "SSC",
    "SSV",
    "OSP",
    "fmu_connectors",
    "closed_loop",
    "parameter_starts",
    "write_ssp",
    "read_ssp",
    "read_parameter_set",
    "safe_extract",
]

#: The namespaces of SSP 1.0 and of the Open Simulation Platform's annotations.
SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
_NSMAP = {"ssd": SSD, "ssc": SSC, "ssv": SSV}
_OSP_TYPE = "com.opensimulationplatform"
_FMU_TYPE = "application/x-fmu-sharedlibrary"
_SET_TYPE = "application/x-ssp-parameter-set"
_SSD_NAME = "SystemStructure.ssd"
_TYPES = ("Real", "Integer", "Boolean", "String", "Enumeration", "Binary")
_KINDS = ("input", "output", "parameter", "calculatedParameter", "inout")
_SAFE_NAME = re.compile(r"^[A-Za-z0-9_.+-]+$")

#: A parameter value: ``ssv:Real`` (float), ``Integer`` (int), ``Boolean`` (bool),
#: ``String`` or ``Enumeration`` (str).
ParameterValue = Union[float, int, bool, str]


@dataclass(frozen=True)
class Connector:
    """A connector of a component (or of the system): name, ``kind``, type element."""

    name: str
    kind: str
    type: str | None = "Real"


@dataclass(frozen=True)
class Component:
    """An ``ssd:Component``: one FMU.

    Attributes
    ----------
    name : str
    source : str
        Its ``source`` attribute (``resources/<name>.fmu``); the writer derives it when
        empty.
    connectors : tuple of Connector
        The writer takes the FMU's inputs, outputs and bound parameters when empty.
    parameters : mapping of str to ParameterValue
        The parameter values bound to the component.
    fmu : Path or None
        The FMU file (the writer packs it; the reader sets it when it extracts).
    implementation : str
        ``any``, ``ModelExchange`` or ``CoSimulation``.
    """

    name: str
    source: str = ""
    connectors: tuple[Connector, ...] = ()
    parameters: Mapping[str, ParameterValue] = field(default_factory=dict)
    fmu: Path | None = None
    implementation: str = "any"


@dataclass(frozen=True)
class Connection:
    """An ``ssd:Connection`` from an output to an input (``None``: the system's own)."""

    start_element: str | None
    start_connector: str
    end_element: str | None
    end_connector: str

    @classmethod
    def of(cls, start: str, end: str) -> Connection:
        """From ``"element.connector"`` strings (a connector name may contain dots).

        >>> Connection.of("plant.y", "controller.y")
        Connection(start_element='plant', start_connector='y', end_element='controller', end_connector='y')
        """
        parts = []
        for end_point in (start, end):
            element, dot, connector = end_point.partition(".")
            if not dot or not element or not connector:
                raise InputError(f"connection end {end_point!r}: expected 'element.connector'")
            parts += [element, connector]
        return cls(*parts)


@dataclass(frozen=True)
class SystemStructure:
    """An SSP system: its components, connections and default experiment.

    Attributes
    ----------
    name : str
    components : tuple of Component
    connections : tuple of Connection
    connectors : tuple of Connector
        The system's own connectors (its interface).
    parameters : mapping
        Values a system-level binding gives to the system's own connectors.
    start_time, stop_time : float
        The ``ssd:DefaultExperiment`` (``stop_time`` may be None).
    step : float or None
        The ``osp:FixedStepAlgorithm baseStepSize``.
    source : str
        Where it was read from (the reader's messages name it).
    files : tuple of str
        The files of the SSP the reader used besides the ``.ssd`` (the components' FMUs, the
        ``.ssv`` of parameter bindings), relative to the ``.ssd``'s folder, in the order read.
    """

    name: str
    components: tuple[Component, ...]
    connections: tuple[Connection, ...] = ()
    connectors: tuple[Connector, ...] = ()
    parameters: Mapping[str, ParameterValue] = field(default_factory=dict)
    start_time: float = 0.0
    stop_time: float | None = None
    step: float | None = None
    source: str = ""
    files: tuple[str, ...] = ()

    def component(self, name: str) -> Component:
        """The component called `name` (KeyError naming it)."""
        for component in self.components:
            if component.name == name:
                return component
        raise KeyError(f"{self.name} has no component {name!r}")


# --------------------------------------------------------------- assembling --

def _fmi_type(variable) -> str:
    kind = getattr(variable, "type", "Real")
    if kind in ("Real", "Float64", "Float32"):
        return "Real"
    if kind.startswith(("Int", "UInt")) or kind == "Integer":
        return "Integer"
    return kind if kind in _TYPES else "Real"


def fmu_connectors(fmu: str | Path, parameters: Sequence[str] = ()) -> tuple[Connector, ...]:
    """The connectors of an FMU: its inputs and outputs, and ``parameter`` connectors for
    the parameters named in `parameters` (in the model description's order)."""
    md = read_description(fmu)
    wanted = set(parameters)
    out = []
    for v in md.modelVariables:
        if v.causality in ("input", "output"):
            out.append(Connector(v.name, v.causality, _fmi_type(v)))
        elif v.name in wanted and v.causality == "parameter":
            out.append(Connector(v.name, "parameter", _fmi_type(v)))
    return tuple(out)


def parameter_starts(fmu: str | Path) -> dict[str, ParameterValue]:
    """The start values of an FMU's Real parameters, by name (the design an exported
    controller carries)."""
    md = read_description(fmu)
    starts: dict[str, ParameterValue] = {}
    for v in md.modelVariables:
        if v.causality == "parameter" and v.start is not None and _fmi_type(v) == "Real":
            starts[v.name] = float(v.start)
    return starts


def closed_loop(name: str, fmus: Mapping[str, str | Path],
                connections: Sequence[tuple[str, str]], *, step: float, stop_time: float,
                start_time: float = 0.0,
                parameters: Mapping[str, Mapping[str, ParameterValue]] | None = None
                ) -> SystemStructure:
    """The system of some FMUs (a plant's, and a controller's) and their connections.

    Parameters
    ----------
    name : str
        The system's name.
    fmus : mapping of str to path
        The component names and their FMU files, in the order of the ``.ssd``.
    connections : sequence of (start, end)
        ``("plant.y", "controller.y")``-style pairs, from outputs to inputs.
    step, stop_time, start_time : float
        The default experiment (the step as the OSP annotation).
    parameters : mapping of component name to values, optional
        The values bound to each component (parameters, or start values of states).
    """
    values = dict(parameters or {})
    unknown = sorted(set(values) - set(fmus))
    if unknown:
        raise InputError(f"{name}: parameter values for {unknown[0]!r}, which is not a "
                         f"component")
    components = []
    for component, fmu in fmus.items():
        if not Path(fmu).is_file():
            raise InputError(f"{name}: the FMU {fmu} of component {component!r} is not a file")
        bound = dict(values.get(component, {}))
        components.append(Component(component, fmu=Path(fmu), parameters=bound,
                                    connectors=fmu_connectors(fmu, list(bound))))
    return SystemStructure(name, tuple(components),
                           tuple(Connection.of(a, b) for a, b in connections),
                           start_time=float(start_time), stop_time=float(stop_time),
                           step=float(step))


# ------------------------------------------------------------------- writing --

def _value_element(parent: etree._Element, value: ParameterValue) -> None:
    if isinstance(value, bool):
        etree.SubElement(parent, f"{{{SSV}}}Boolean", value="true" if value else "false")
    elif isinstance(value, int):
        etree.SubElement(parent, f"{{{SSV}}}Integer", value=str(value))
    elif isinstance(value, float):
        if not math.isfinite(value):
            raise InputError(f"parameter value {value!r}: must be finite")
        etree.SubElement(parent, f"{{{SSV}}}Real", value=repr(value))
    elif isinstance(value, str):
        etree.SubElement(parent, f"{{{SSV}}}String", value=value)
    else:
        raise InputError(f"parameter value {value!r}: must be a float, int, bool or str")


def _parameter_set(name: str, values: Mapping[str, ParameterValue]) -> etree._Element:
    root = etree.Element(f"{{{SSV}}}ParameterSet", nsmap={"ssv": SSV, "ssc": SSC},
                         version="1.0", name=name)
    parameters = etree.SubElement(root, f"{{{SSV}}}Parameters")
    for key, value in values.items():
        element = etree.SubElement(parameters, f"{{{SSV}}}Parameter", name=key)
        _value_element(element, value)
    return root


def _source(component: Component) -> str:
    if component.source:
        path = PurePosixPath(component.source)
        if path.is_absolute() or ".." in path.parts or path.parts[:1] != ("resources",):
            raise InputError(f"component {component.name!r}: source {component.source!r} must "
                             f"be a relative path under resources/")
        return component.source
    for name in (Path(component.fmu).name, f"{component.name}.fmu"):
        if _SAFE_NAME.match(name) and name.endswith(".fmu"):
            return f"resources/{name}"
    raise InputError(f"component {component.name!r}: give it a source (neither its FMU's file "
                     f"name nor its name is a safe file name)")


def _check_structure(structure: SystemStructure) -> dict[str, Component]:
    by_name: dict[str, Component] = {}
    for component in structure.components:
        if not component.name or component.name in by_name:
            raise InputError(f"component {component.name!r}: names must be unique and "
                             f"non-empty")
        if component.fmu is None or not Path(component.fmu).is_file():
            raise InputError(f"component {component.name!r}: FMU {component.fmu} is not a file")
        by_name[component.name] = component
    system = {c.name: c for c in structure.connectors}
    for c in structure.connections:
        text = f"{c.start_element}.{c.start_connector} -> {c.end_element}.{c.end_connector}"
        for element, connector, want in ((c.start_element, c.start_connector, ("output", "inout")),
                                         (c.end_element, c.end_connector, ("input", "inout"))):
            if element is None:
                own = system.get(connector)
                flipped = {"output": "input", "input": "output"}
                if own is None or flipped.get(own.kind, own.kind) not in want:
                    raise InputError(f"connection {text}: the system has no connector "
                                     f"{connector!r} of a matching kind")
                continue
            if element not in by_name:
                raise InputError(f"connection {text}: no component {element!r}")
            kinds = {k.name: k.kind for k in by_name[element].connectors}
            if kinds.get(connector) not in want:
                raise InputError(f"connection {text}: {element!r} has no {want[0]} connector "
                                 f"{connector!r}")
    return by_name


def _ssd(structure: SystemStructure, sources: Mapping[str, str],
         parameter_files: bool) -> tuple[bytes, dict[str, bytes]]:
    """The ``.ssd`` and, with `parameter_files`, the ``.ssv`` files by archive name."""
    ssv_files: dict[str, bytes] = {}
    nsmap = {**_NSMAP, "osp": OSP} if structure.step is not None else _NSMAP
    root = etree.Element(f"{{{SSD}}}SystemStructureDescription", nsmap=nsmap, version="1.0",
                         name=structure.name, generationTool="fmi-pd")
    system = etree.SubElement(root, f"{{{SSD}}}System", name=structure.name)

    def connectors(parent: etree._Element, items: Sequence[Connector]) -> None:
        if not items:
            return
        element = etree.SubElement(parent, f"{{{SSD}}}Connectors")
        for connector in items:
            if connector.kind not in _KINDS:
                raise InputError(f"connector {connector.name!r}: kind {connector.kind!r} is "
                                 f"not one of {', '.join(_KINDS)}")
            node = etree.SubElement(element, f"{{{SSD}}}Connector", name=connector.name,
                                    kind=connector.kind)
            if connector.type is not None:
                etree.SubElement(node, f"{{{SSC}}}{connector.type}")

    connectors(system, structure.connectors)
    elements = etree.SubElement(system, f"{{{SSD}}}Elements")
    for component in structure.components:
        node = etree.SubElement(elements, f"{{{SSD}}}Component", name=component.name,
                                type=_FMU_TYPE, source=sources[component.name])
        if component.implementation != "any":
            node.set("implementation", component.implementation)
        items = component.connectors or fmu_connectors(component.fmu, list(component.parameters))
        connectors(node, items)
        if component.parameters:
            bindings = etree.SubElement(node, f"{{{SSD}}}ParameterBindings")
            values = _parameter_set(component.name, component.parameters)
            if parameter_files:
                name = f"{component.name}.ssv"
                if not _SAFE_NAME.match(component.name):
                    raise InputError(f"component {component.name!r}: not a safe file name "
                                     f"for its .ssv")
                etree.SubElement(bindings, f"{{{SSD}}}ParameterBinding", source=name)
                ssv_files[name] = etree.tostring(values, pretty_print=True,
                                                 xml_declaration=True, encoding="UTF-8")
            else:
                binding = etree.SubElement(bindings, f"{{{SSD}}}ParameterBinding")
                etree.SubElement(binding, f"{{{SSD}}}ParameterValues").append(values)
    if structure.connections:
        connections = etree.SubElement(system, f"{{{SSD}}}Connections")
        for c in structure.connections:
            attributes = {"startConnector": c.start_connector, "endConnector": c.end_connector}
            if c.start_element is not None:
                attributes["startElement"] = c.start_element
            if c.end_element is not None:
                attributes["endElement"] = c.end_element
            etree.SubElement(connections, f"{{{SSD}}}Connection", **attributes)
    experiment = etree.SubElement(root, f"{{{SSD}}}DefaultExperiment",
                                  startTime=repr(float(structure.start_time)))
    if structure.stop_time is not None:
        experiment.set("stopTime", repr(float(structure.stop_time)))
    if structure.step is not None:
        if not (math.isfinite(structure.step) and structure.step > 0):
            raise InputError(f"{structure.name}: step must be > 0, got {structure.step!r}")
        annotations = etree.SubElement(experiment, f"{{{SSD}}}Annotations")
        annotation = etree.SubElement(annotations, f"{{{SSC}}}Annotation", type=_OSP_TYPE)
        algorithm = etree.SubElement(annotation, f"{{{OSP}}}Algorithm")
        etree.SubElement(algorithm, f"{{{OSP}}}FixedStepAlgorithm",
                         baseStepSize=repr(float(structure.step)))
    ssd = etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
    return ssd, ssv_files


def write_ssp(structure: SystemStructure, path: str | Path, *,
              parameter_files: bool = False) -> Path:
    """Write `structure` as the SSP archive `path` (``<name>.ssp``).

    Parameters
    ----------
    structure : SystemStructure
        Every component with its FMU file.
    path : str or Path
        The archive, written with :func:`~fmi_pd.files.atomic_write` (complete or not at all).
    parameter_files : bool
        Put each component's values in ``<component>.ssv`` beside the ``.ssd`` (bound by
        ``ssd:ParameterBinding source``) instead of inline.

    Returns
    -------
    Path
        `path`.
    """
    by_name = _check_structure(structure)
    sources: dict[str, str] = {}
    packed: dict[str, Path] = {}
    for name, component in by_name.items():
        source = _source(component)
        fmu = Path(component.fmu).resolve()
        if source in packed and packed[source] != fmu:
            raise InputError(f"component {name!r}: source {source!r} is taken by another FMU")
        sources[name], packed[source] = source, fmu
    ssd, ssv_files = _ssd(structure, sources, parameter_files)
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_write(target, "wb") as stream, \
            zipfile.ZipFile(stream, "w", zipfile.ZIP_DEFLATED) as archive:
        archive.writestr(_SSD_NAME, ssd)
        for name, data in ssv_files.items():
            archive.writestr(name, data)
        for source, fmu in packed.items():
            archive.write(fmu, source, compress_type=zipfile.ZIP_STORED)
    return target


# ------------------------------------------------------------------- reading --

def safe_extract(archive: zipfile.ZipFile, target: str | Path) -> Path:
    """Extract every member of `archive` into `target`, refusing (InputError) a member that
    is absolute, contains ``..`` or is a symbolic link (before anything is written)."""
    target = Path(target).resolve()
    where = archive.filename or "archive"
    for info in archive.infolist():
        why = unsafe_entry(info)
        if why:
            raise InputError(f"{where}: entry {info.filename!r} {why}; refusing to extract it")
    for info in archive.infolist():
        destination = (target / info.filename.replace("\\", "/")).resolve()
        if target != destination and target not in destination.parents:
            raise InputError(f"{where}: entry {info.filename!r} leaves the extraction folder")
        if info.is_dir():
            destination.mkdir(parents=True, exist_ok=True)
            continue
        destination.parent.mkdir(parents=True, exist_ok=True)
        with archive.open(info) as source, open(destination, "wb") as out:
            shutil.copyfileobj(source, out)
    return target


def _local(element: etree._Element) -> tuple[str | None, str]:
    qname = etree.QName(element)
    return qname.namespace, qname.localname


def _label(element: etree._Element) -> str:
    namespace, name = _local(element)
    prefix = {SSD: "ssd", SSC: "ssc", SSV: "ssv", OSP: "osp"}.get(namespace)
    label = f"{prefix}:{name}" if prefix else f"{{{namespace}}}{name}" if namespace else name
    if element.get("name") is not None:
        label += f" {element.get('name')!r}"
    return f"{label} (line {element.sourceline})"


def _children(element: etree._Element) -> list[etree._Element]:
    return [child for child in element if isinstance(child.tag, str)]


def _check_archive(path: Path, archive: zipfile.ZipFile) -> None:
    """Refuse an SSP archive beyond the limits of :func:`~fmi_pd.fmi.limits` or with an
    entry that would extract outside its folder (before anything is read or written)."""
    max_bytes, max_entries = limits()
    infos = archive.infolist()
    if len(infos) > max_entries:
        raise InputError(f"{path}: refused: {len(infos)} entries, more than the limit of "
                         f"{max_entries} (FMI_PD_MAX_FMU_ENTRIES)")
    if sum(i.file_size for i in infos) > max_bytes:
        raise InputError(f"{path}: refused: it inflates to more than the limit of "
                         f"{max_bytes / 2**20:.0f} MiB (FMI_PD_MAX_FMU_BYTES)")
    for info in infos:
        why = unsafe_entry(info)
        if why:
            raise InputError(f"{path}: entry {info.filename!r} {why}")


class _Files:
    """Reads the files of an SSP: from a zip archive or a folder."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.archive: zipfile.ZipFile | None = None
        self.used: list[str] = []  # the names resolved, in order (SystemStructure.files)
        if path.is_dir():
            self.root, self.ssd_name = path, _SSD_NAME
        elif zipfile.is_zipfile(path):
            self.archive = zipfile.ZipFile(path)
            try:
                _check_archive(path, self.archive)
            except BaseException:
                self.archive.close()
                raise
            self.root, self.ssd_name = path, _SSD_NAME
        else:
            self.root, self.ssd_name = path.parent, path.name

    def close(self) -> None:
        if self.archive is not None:
            self.archive.close()

    def describe(self, name: str) -> str:
        return f"{self.path}!{name}" if self.archive is not None else str(self.root / name)

    def resolve(self, relative: str, element: etree._Element) -> str:
        """A name relative to the ``.ssd``, refusing URIs that are not relative paths."""
        parsed = urlparse(relative)
        if parsed.scheme not in ("", "file") or parsed.netloc or parsed.fragment:
            raise InputError(f"{self.describe(self.ssd_name)}: {_label(element)}: source "
                             f"{relative!r} is not a relative path (URIs with a scheme or a "
                             f"fragment are not supported)")
        name = unquote(parsed.path)
        if PurePosixPath(name).is_absolute():
            raise InputError(f"{self.describe(self.ssd_name)}: {_label(element)}: source "
                             f"{relative!r} is absolute")
        joined = posixpath.normpath(posixpath.join(posixpath.dirname(self.ssd_name), name))
        if self.archive is not None and (joined == ".." or joined.startswith("../")):
            raise InputError(f"{self.describe(self.ssd_name)}: {_label(element)}: source "
                             f"{relative!r} leaves the archive")
        self.used.append(joined)
        return joined

    def read(self, name: str, element: etree._Element | None = None) -> bytes:
        try:
            if self.archive is not None:
                return self.archive.read(name)
            return (self.root / name).read_bytes()
        except (KeyError, OSError):
            where = f"{_label(element)}: " if element is not None else ""
            raise InputError(f"{self.describe(self.ssd_name)}: {where}no file {name!r}") \
                from None

    def exists(self, name: str) -> bool:
        if self.archive is not None:
            return name in self.archive.namelist()
        return (self.root / name).is_file()


def _parse(data: bytes, where: str) -> etree._Element:
    parser = etree.XMLParser(resolve_entities=False, no_network=True, remove_comments=True)
    try:
        return etree.fromstring(data, parser)
    except etree.XMLSyntaxError as exc:
        raise InputError(f"{where}: not well-formed XML: {exc}") from None


def _float(where: str, element: etree._Element, key: str, required: bool = False
           ) -> float | None:
    text = element.get(key)
    if text is None:
        if required:
            raise InputError(f"{where}: {_label(element)}: missing attribute {key!r}")
        return None
    try:
        value = float(text)
    except ValueError:
        raise InputError(f"{where}: {_label(element)}: {key}={text!r} is not a number") \
            from None
    if not math.isfinite(value):
        raise InputError(f"{where}: {_label(element)}: {key}={text!r} is not finite")
    return value


def read_parameter_set(data: bytes, where: str) -> dict[str, ParameterValue]:
    """The values of an ``ssv:ParameterSet`` document (a ``.ssv`` file), by name."""
    return _parameter_values(_parse(data, where), where)


def _parameter_values(root: etree._Element, where: str) -> dict[str, ParameterValue]:
    if _local(root) != (SSV, "ParameterSet"):
        raise InputError(f"{where}: {_label(root)}: expected ssv:ParameterSet")
    values: dict[str, ParameterValue] = {}
    for child in _children(root):
        namespace, name = _local(child)
        if (namespace, name) != (SSV, "Parameters"):
            if namespace in (SSV, SSC) and name in ("Enumerations", "Units", "Annotations"):
                continue
            raise InputError(f"{where}: {_label(child)}: not supported in an ssv:ParameterSet")
        for parameter in _children(child):
            if _local(parameter) != (SSV, "Parameter") or parameter.get("name") is None:
                raise InputError(f"{where}: {_label(parameter)}: expected ssv:Parameter with "
                                 f"a name")
            typed = [c for c in _children(parameter) if _local(c)[0] == SSV]
            if len(typed) != 1:
                raise InputError(f"{where}: {_label(parameter)}: needs exactly one value "
                                 f"element")
            kind = _local(typed[0])[1]
            text = typed[0].get("value")
            if text is None:
                raise InputError(f"{where}: {_label(typed[0])}: missing attribute 'value'")
            if kind == "Real":
                value: ParameterValue = _float(where, typed[0], "value", required=True)
            elif kind == "Integer":
                try:
                    value = int(text)
                except ValueError:
                    raise InputError(f"{where}: {_label(typed[0])}: {text!r} is not an "
                                     f"integer") from None
            elif kind == "Boolean":
                if text not in ("true", "false", "1", "0"):
                    raise InputError(f"{where}: {_label(typed[0])}: {text!r} is not a boolean")
                value = text in ("true", "1")
            elif kind in ("String", "Enumeration"):
                value = text
            else:
                raise InputError(f"{where}: {_label(typed[0])}: ssv:{kind} values are not "
                                 f"supported")
            values[parameter.get("name")] = value
    return values


def _connectors(where: str, parent: etree._Element) -> tuple[Connector, ...]:
    found = []
    for child in _children(parent):
        if _local(child) != (SSD, "Connectors"):
            continue
        for node in _children(child):
            if _local(node) != (SSD, "Connector"):
                raise InputError(f"{where}: {_label(node)}: expected ssd:Connector")
            name, kind = node.get("name"), node.get("kind")
            if not name or kind not in _KINDS:
                raise InputError(f"{where}: {_label(node)}: needs a name and a kind "
                                 f"({', '.join(_KINDS)})")
            types = [_local(c)[1] for c in _children(node) if _local(c)[0] == SSC]
            types = [t for t in types if t in _TYPES]
            found.append(Connector(name, kind, types[0] if types else None))
    return tuple(found)


def _bindings(where: str, files: _Files, parent: etree._Element
              ) -> dict[str, ParameterValue]:
    """The values of the ssd:ParameterBindings of `parent` (prefixes applied), in order."""
    values: dict[str, ParameterValue] = {}
    for child in _children(parent):
        if _local(child) != (SSD, "ParameterBindings"):
            continue
        for binding in _children(child):
            if _local(binding) != (SSD, "ParameterBinding"):
                raise InputError(f"{where}: {_label(binding)}: expected ssd:ParameterBinding")
            if binding.get("type", _SET_TYPE) != _SET_TYPE:
                raise InputError(f"{where}: {_label(binding)}: type {binding.get('type')!r} "
                                 f"is not supported (only {_SET_TYPE})")
            if binding.get("sourceBase", "SSD") != "SSD":
                raise InputError(f"{where}: {_label(binding)}: sourceBase="
                                 f"{binding.get('sourceBase')!r} is not supported")
            inner = {_local(c): c for c in _children(binding)}
            if (SSD, "ParameterMapping") in inner:
                raise InputError(f"{where}: {_label(inner[SSD, 'ParameterMapping'])}: "
                                 f"parameter mappings are not supported")
            source = binding.get("source")
            if source is not None:
                name = files.resolve(source, binding)
                found = read_parameter_set(files.read(name, binding), files.describe(name))
            elif (SSD, "ParameterValues") in inner:
                sets = _children(inner[SSD, "ParameterValues"])
                if len(sets) != 1:
                    raise InputError(f"{where}: {_label(inner[SSD, 'ParameterValues'])}: "
                                     f"needs exactly one ssv:ParameterSet")
                found = _parameter_values(sets[0], where)
            else:
                raise InputError(f"{where}: {_label(binding)}: neither a source nor "
                                 f"ssd:ParameterValues")
            prefix = binding.get("prefix", "")
            values.update({prefix + key: value for key, value in found.items()})
    return values


def _experiment(where: str, root: etree._Element) -> tuple[float, float | None, float | None]:
    node = next((c for c in _children(root) if _local(c) == (SSD, "DefaultExperiment")), None)
    if node is None:
        return 0.0, None, None
    step = None
    for annotation in node.iter(f"{{{SSC}}}Annotation"):
        if annotation.get("type") != _OSP_TYPE:
            continue
        for algorithm in annotation.iter(f"{{{OSP}}}FixedStepAlgorithm"):
            step = _float(where, algorithm, "baseStepSize", required=True)
    return (_float(where, node, "startTime") or 0.0, _float(where, node, "stopTime"), step)


def _read(files: _Files, extract_to: Path | None) -> SystemStructure:
    where = files.describe(files.ssd_name)
    root = _parse(files.read(files.ssd_name), where)
    if _local(root) != (SSD, "SystemStructureDescription"):
        raise InputError(f"{where}: {_label(root)}: expected ssd:SystemStructureDescription")
    if not re.match(r"^1\.[0-9]+", root.get("version", "")):
        raise InputError(f"{where}: {_label(root)}: version {root.get('version')!r} is not "
                         f"SSP 1.x")
    systems = [c for c in _children(root) if _local(c) == (SSD, "System")]
    if len(systems) != 1:
        raise InputError(f"{where}: {_label(root)}: needs exactly one ssd:System")
    system = systems[0]
    for child in _children(system):
        if _local(child) == (SSD, "SignalDictionaries"):
            raise InputError(f"{where}: {_label(child)}: signal dictionaries are not "
                             f"supported")
    components: list[Component] = []
    elements = next((c for c in _children(system) if _local(c) == (SSD, "Elements")), None)
    for element in _children(elements) if elements is not None else []:
        namespace, name = _local(element)
        if (namespace, name) == (SSD, "System"):
            raise InputError(f"{where}: {_label(element)}: a nested ssd:System is not "
                             f"supported (flatten the system)")
        if (namespace, name) == (SSD, "SignalDictionaryReference"):
            raise InputError(f"{where}: {_label(element)}: signal dictionaries are not "
                             f"supported")
        if (namespace, name) != (SSD, "Component"):
            raise InputError(f"{where}: {_label(element)}: only ssd:Component elements are "
                             f"supported")
        kind = element.get("type", _FMU_TYPE)
        if kind != _FMU_TYPE:
            raise InputError(f"{where}: {_label(element)}: component type {kind!r} is not "
                             f"supported (only {_FMU_TYPE})")
        source = element.get("source")
        if not element.get("name") or not source:
            raise InputError(f"{where}: {_label(element)}: needs a name and a source")
        inside = files.resolve(source, element)
        if not files.exists(inside):
            raise InputError(f"{where}: {_label(element)}: source {source!r} is not in "
                             f"{files.path}")
        fmu = None
        if extract_to is not None:
            fmu = Path(extract_to) / inside
        elif files.archive is None:
            fmu = files.root / inside
        components.append(Component(
            name=element.get("name"), source=source, connectors=_connectors(where, element),
            parameters=_bindings(where, files, element), fmu=fmu,
            implementation=element.get("implementation", "any")))
    names = [c.name for c in components]
    if len(set(names)) != len(names):
        raise InputError(f"{where}: component names repeat: {', '.join(names)}")

    # System-level bindings name "element.connector" (prefix applied); the rest are the
    # system's own connectors.
    own: dict[str, ParameterValue] = {}
    by_name = {c.name: dict(c.parameters) for c in components}
    for key, value in _bindings(where, files, system).items():
        element, dot, connector = key.partition(".")
        if dot and element in by_name:
            by_name[element][connector] = value
        else:
            own[key] = value
    components = [Component(c.name, c.source, c.connectors, by_name[c.name], c.fmu,
                            c.implementation) for c in components]

    connections: list[Connection] = []
    node = next((c for c in _children(system) if _local(c) == (SSD, "Connections")), None)
    for connection in _children(node) if node is not None else []:
        if _local(connection) != (SSD, "Connection"):
            raise InputError(f"{where}: {_label(connection)}: expected ssd:Connection")
        for child in _children(connection):
            if _local(child)[0] == SSC:
                raise InputError(f"{where}: {_label(child)}: connection transformations are "
                                 f"not supported")
        start, end = connection.get("startConnector"), connection.get("endConnector")
        if not start or not end:
            raise InputError(f"{where}: {_label(connection)}: needs startConnector and "
                             f"endConnector")
        made = Connection(connection.get("startElement"), start, connection.get("endElement"),
                          end)
        for element in (made.start_element, made.end_element):
            if element is not None and element not in by_name:
                raise InputError(f"{where}: {_label(connection)}: no component {element!r}")
        connections.append(made)
    start_time, stop_time, step = _experiment(where, root)
    return SystemStructure(
        name=root.get("name") or system.get("name") or "", components=tuple(components),
        connections=tuple(connections), connectors=_connectors(where, system), parameters=own,
        start_time=start_time, stop_time=stop_time, step=step, source=str(files.path),
        files=tuple(dict.fromkeys(files.used)))


def read_ssp(path: str | Path, extract_to: str | Path | None = None) -> SystemStructure:
    """Read an SSP into plain data.

    Parameters
    ----------
    path : str or Path
        An ``.ssp`` archive, a folder with ``SystemStructure.ssd``, or an ``.ssd`` file.
    extract_to : str or Path, optional
        For an archive: extract it (safely, see :func:`safe_extract`) into this folder and
        point each component's ``fmu`` at its file there. Without it the components keep
        only their ``source`` inside the archive (``fmu`` is None). For a folder, ``fmu`` is
        the file beside the ``.ssd``.

    Raises
    ------
    InputError
        One line naming the file and the element that is not supported or not valid.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such SSP file or folder")
    files = _Files(path)
    try:
        structure = _read(files, Path(extract_to) if files.archive is not None and
                          extract_to is not None else None)
        if files.archive is not None and extract_to is not None:
            safe_extract(files.archive, extract_to)
        return structure
    finally:
        files.close()
