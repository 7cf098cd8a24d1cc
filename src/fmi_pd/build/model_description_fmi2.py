"""Write an FMI 2.0 ``modelDescription.xml`` (ME + CS) from a model declaration, with lxml.

FMI 2.0 has no arrays: an array state ``x`` of size n is the scalar variables ``x[1]`` ..
``x[n]`` (the structured naming convention), with derivatives ``der(x[1])`` ..; each scalar's
value reference is its slot.
"""

from __future__ import annotations

from lxml import etree

from fmi_pd import __version__
from fmi_pd.build.declaration import SOLVER_STEP, ModelDeclaration, Variable

__all__ = ["model_description_xml", "add_common_sections", "SOURCE_FILES"]

#: The C files compiled into every plant (listed in the ``SourceFiles`` elements).
SOURCE_FILES = ("framework_fmi2.c", "model_support.c", "model_variables.c", "model.c")

_CAPABILITIES = {
    "canGetAndSetFMUstate": "true",
    "canSerializeFMUstate": "true",
    "providesDirectionalDerivative": "true",
}


def _real(var: Variable, element: int) -> dict[str, str]:
    attributes = {}
    if var.unit:
        attributes["unit"] = var.unit
    for key in ("min", "max"):
        value = getattr(var, key)
        if value is not None:
            attributes[key] = repr(value)
    if var.starts is not None:
        attributes["start"] = repr(var.starts[element])
    return attributes


def _scalar_variable(var: Variable, element: int) -> dict[str, str]:
    attributes = {"name": var.element_names[element],
                  "valueReference": str(var.value_reference + element)}
    if var.description:
        attributes["description"] = var.description
    attributes["causality"] = var.causality
    attributes["variability"] = var.variability
    if var.kind in ("parameter", "state"):
        attributes["initial"] = "exact"
    elif var.kind in ("derivative", "output"):
        attributes["initial"] = "calculated"
    return attributes


def _source_files(parent: etree._Element) -> None:
    files = etree.SubElement(parent, "SourceFiles")
    for name in SOURCE_FILES:
        etree.SubElement(files, "File", name=name)


def add_common_sections(root: etree._Element, decl: ModelDeclaration, units: list[str]) -> None:
    """The sections both FMI versions write alike: UnitDefinitions (when there are units),
    LogCategories (the framework's categories) and DefaultExperiment."""
    if units:
        definitions = etree.SubElement(root, "UnitDefinitions")
        for unit in units:
            etree.SubElement(definitions, "Unit", name=unit)
    categories = etree.SubElement(root, "LogCategories")
    for name, text in (("logCalls", "every FMI function call"),
                       ("logStatusWarning", "warnings"),
                       ("logStatusError", "errors, with the reason and the variable")):
        etree.SubElement(categories, "Category", name=name, description=text)
    etree.SubElement(root, "DefaultExperiment", startTime="0.0", stopTime=repr(decl.stop_time),
                     stepSize=repr(decl.step_size))


def model_description_xml(decl: ModelDeclaration, guid: str) -> bytes:
    """The ``modelDescription.xml`` of `decl`, as UTF-8 bytes.

    The ModelStructure lists every output and derivative with its dependencies on states and
    inputs (as declared), and the InitialUnknowns (calculated outputs and the derivatives),
    which may also depend on every parameter.
    """
    root = etree.Element(
        "fmiModelDescription",
        fmiVersion="2.0",
        modelName=decl.name,
        guid=guid,
        description=decl.description,
        version=__version__,
        generationTool=f"fmi-pd {__version__}",
        variableNamingConvention="flat",
        numberOfEventIndicators="0",
    )
    me = etree.SubElement(root, "ModelExchange", modelIdentifier=decl.name,
                          completedIntegratorStepNotNeeded="true", **_CAPABILITIES)
    _source_files(me)
    cs = etree.SubElement(root, "CoSimulation", modelIdentifier=decl.name,
                          canHandleVariableCommunicationStepSize="true",
                          canInterpolateInputs="false", maxOutputDerivativeOrder="0",
                          **_CAPABILITIES)
    _source_files(cs)

    add_common_sections(root, decl, sorted({v.unit for v in decl.variables if v.unit}))

    model_variables = etree.SubElement(root, "ModelVariables")
    index: dict[str, list[int]] = {}  # FMI indices (1-based, in ModelVariables) by variable
    for var in decl.variables:
        index[var.name] = []
        for element in range(var.size):
            position = sum(len(i) for i in index.values()) + 1
            index[var.name].append(position)
            model_variables.append(etree.Comment(f" index {position} "))
            scalar = etree.SubElement(model_variables, "ScalarVariable",
                                      **_scalar_variable(var, element))
            typed = etree.SubElement(scalar, var.type,
                                     **(_real(var, element) if var.type == "Real" else {}))
            if var.derivative_of:
                typed.set("derivative", str(index[var.derivative_of][element]))

    parameters = [i for v in decl.of_kind("parameter") if v.name != SOLVER_STEP
                  for i in index[v.name]]

    def unknowns(parent: etree._Element, var: Variable, extra: list[int]) -> None:
        deps = {i for d in var.depends if d != var.name for i in index[d]} | set(extra)
        for position in index[var.name]:  # a state (as an output) depends on itself only
            own = {position} if var.name in var.depends else set()
            etree.SubElement(parent, "Unknown", index=str(position),
                             dependencies=" ".join(map(str, sorted(deps | own))))

    structure = etree.SubElement(root, "ModelStructure")
    outputs = [v for v in decl.variables if v.causality == "output"]
    if outputs:
        parent = etree.SubElement(structure, "Outputs")
        for var in outputs:
            unknowns(parent, var, [])
    if decl.derivatives:
        parent = etree.SubElement(structure, "Derivatives")
        for var in decl.derivatives:
            unknowns(parent, var, [])
    initial = [v for v in decl.variables if v.kind in ("derivative", "output")]
    if initial:
        parent = etree.SubElement(structure, "InitialUnknowns")
        for var in initial:
            unknowns(parent, var, parameters)

    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
