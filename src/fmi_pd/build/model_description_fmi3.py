"""Write an FMI 3.0 ``modelDescription.xml`` (ME + CS) and ``buildDescription.xml``, with lxml.

The FMI 3.0 build uses the value references of the FMI 2.0 build (the slots, 0, 1, ... in
declaration order): a Real is a Float64, an Integer an Int32, a Boolean a Boolean, and an
array state one Float64 array variable (``<Dimension start="n"/>``) whose value reference is
its first slot. FMI 3.0 requires the independent variable to be declared: ``time`` gets the
first value reference the model does not use, ``decl.n_slots`` (the C side's
``N_VARIABLES``). The ModelStructure refers to variables by value reference.
"""

from __future__ import annotations

from lxml import etree

from fmi_pd import __version__
from fmi_pd.errors import InputError
from fmi_pd.compiler import CFLAGS
from fmi_pd.build.declaration import SOLVER_STEP, ModelDeclaration, Variable
from fmi_pd.build.model_description_fmi2 import add_common_sections

__all__ = ["model_description3_xml", "build_description3_xml", "SOURCE_FILES3", "TIME_NAME",
           "time_value_reference"]

#: The C files compiled into every FMI 3.0 plant (listed in ``sources/buildDescription.xml``).
SOURCE_FILES3 = ("framework_fmi3.c", "model_support.c", "model_variables.c", "model.c")

#: Name of the independent variable.
TIME_NAME = "time"

_CAPABILITIES = {
    "canGetAndSetFMUState": "true",
    "canSerializeFMUState": "true",
    "providesDirectionalDerivatives": "true",
    "providesAdjointDerivatives": "false",
}


#: The FMI 3.0 element of each declared type.
_ELEMENTS = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean"}


def time_value_reference(decl: ModelDeclaration) -> int:
    """The value reference of ``time``: one past the model's own (``N_VARIABLES``)."""
    return decl.n_slots


def _attributes(var: Variable) -> dict[str, str]:
    attributes = {"name": var.name, "valueReference": str(var.value_reference)}
    if var.description:
        attributes["description"] = var.description
    attributes["causality"] = var.causality
    attributes["variability"] = var.variability
    if var.kind in ("parameter", "state"):
        attributes["initial"] = "exact"
    elif var.kind in ("derivative", "output"):
        attributes["initial"] = "calculated"
    if var.unit:
        attributes["unit"] = var.unit
    for key in ("min", "max"):
        value = getattr(var, key)
        if value is not None:
            attributes[key] = repr(value)
    if var.starts is not None:  # an array's start: its elements' values, space-separated
        attributes["start"] = " ".join(map(repr, var.starts))
    return attributes


def model_description3_xml(decl: ModelDeclaration, token: str) -> bytes:
    """The FMI 3.0 ``modelDescription.xml`` of `decl`, as UTF-8 bytes.

    Parameters
    ----------
    decl : ModelDeclaration
        The plant.
    token : str
        The instantiation token (the build's source hash, as the FMI 2.0 GUID).
    """
    if any(v.name == TIME_NAME for v in decl.variables):
        raise InputError(f"{decl.source}: a variable must not be called {TIME_NAME!r}: FMI 3.0 "
                         "declares the independent variable under that name")
    root = etree.Element(
        "fmiModelDescription",
        fmiVersion="3.0",
        modelName=decl.name,
        instantiationToken=token,
        description=decl.description,
        version=__version__,
        generationTool=f"fmi-pd {__version__}",
        variableNamingConvention="flat",
    )
    etree.SubElement(root, "ModelExchange", modelIdentifier=decl.name,
                     needsCompletedIntegratorStep="false",
                     providesEvaluateDiscreteStates="false", **_CAPABILITIES)
    etree.SubElement(root, "CoSimulation", modelIdentifier=decl.name,
                     canHandleVariableCommunicationStepSize="true",
                     maxOutputDerivativeOrder="0", hasEventMode="true",
                     providesIntermediateUpdate="false", mightReturnEarlyFromDoStep="false",
                     canReturnEarlyAfterIntermediateUpdate="false", **_CAPABILITIES)

    add_common_sections(root, decl, sorted({v.unit for v in decl.variables if v.unit} | {"s"}))

    model_variables = etree.SubElement(root, "ModelVariables")
    etree.SubElement(model_variables, "Float64", name=TIME_NAME,
                     valueReference=str(time_value_reference(decl)),
                     description="the independent variable", causality="independent",
                     variability="continuous", unit="s")
    vr = {v.name: v.value_reference for v in decl.variables}
    for var in decl.variables:
        element = etree.SubElement(model_variables, _ELEMENTS[var.type], **_attributes(var))
        if var.derivative_of:
            element.set("derivative", str(vr[var.derivative_of]))
        if var.size > 1:
            etree.SubElement(element, "Dimension", start=str(var.size))

    parameters = [vr[v.name] for v in decl.of_kind("parameter") if v.name != SOLVER_STEP]

    def unknown(tag: str, var: Variable, extra: list[int]) -> None:
        deps = sorted({vr[d] for d in var.depends} | set(extra))
        etree.SubElement(structure, tag, valueReference=str(vr[var.name]),
                         dependencies=" ".join(map(str, deps)))

    structure = etree.SubElement(root, "ModelStructure")
    for var in decl.variables:
        if var.causality == "output":
            unknown("Output", var, [])
    for var in decl.derivatives:
        unknown("ContinuousStateDerivative", var, [])
    for var in decl.variables:
        if var.kind in ("derivative", "output"):
            unknown("InitialUnknown", var, parameters)

    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")


def build_description3_xml(decl: ModelDeclaration) -> bytes:
    """``sources/buildDescription.xml``: how to compile the FMU's sources (FMI 3.0, 2.5.1)."""
    root = etree.Element("fmiBuildDescription", fmiVersion="3.0")
    configuration = etree.SubElement(root, "BuildConfiguration", modelIdentifier=decl.name)
    files = etree.SubElement(configuration, "SourceFileSet", language="C99",
                             compilerOptions=" ".join(c for c in CFLAGS if c != "-Werror"))
    for name in SOURCE_FILES3:
        etree.SubElement(files, "SourceFile", name=name)
    etree.SubElement(configuration, "Library", name="m", external="true",
                     description="the C math library (-lm)")
    return etree.tostring(root, pretty_print=True, xml_declaration=True, encoding="UTF-8")
