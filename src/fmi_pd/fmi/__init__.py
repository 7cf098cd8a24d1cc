"""The FMI layer: checked FMU archives, their model descriptions, and instances to drive.

It knows nothing of the design or the simulation. Above it, code uses only what this package
exports:

* :mod:`~fmi_pd.fmi.archive`: the archive checks (:func:`inspect_fmu`) and the checked
  extraction (:func:`extract_fmu`);
* :mod:`~fmi_pd.fmi.description`: the one cached, validated read of ``modelDescription.xml``
  per FMU (:func:`read_description`), and what the variables of an FMU are (its scalars and
  the elements of its arrays, :func:`elements`; states, aliases, interfaces);
* :mod:`~fmi_pd.fmi.session`: :func:`load_binary` and :func:`open_fmu`, the one dispatch on
  FMI version and interface, and :func:`initialize` / :func:`handle_event`, the one
  initialization and event iteration of both interfaces;
* :mod:`~fmi_pd.fmi.info`: the description ``fmi-pd info`` prints;
* :mod:`~fmi_pd.fmi.probe`: :class:`PointProbe`, one Model Exchange instance evaluated at
  many points (states, inputs, parameters) by one C call.

The ctypes bindings behind them (:mod:`~fmi_pd.fmi.binding` with :mod:`~fmi_pd.fmi.fmi2` and
:mod:`~fmi_pd.fmi.fmi3`) are this package's own; see :mod:`~fmi_pd.fmi.binding` for the
measurement that keeps them instead of fmpy's classes.
"""

from fmi_pd.fmi.archive import (
    FMUArchive,
    content_hash,
    extract_fmu,
    extracted,
    extraction_root,
    inspect_fmu,
    limits,
    set_extraction_root,
    unsafe_entry,
)
from fmi_pd.fmi.binding import (
    FMUBinaryBase,
    FMUInstanceBase,
    NumericValues,
    TerminateRequested,
    ValuesBuffer,
)
from fmi_pd.fmi.description import (
    NUMERIC_TYPES,
    REAL_TYPES,
    Element,
    aliases,
    derivative_names,
    distinct,
    element_names,
    elements,
    find_element,
    interfaces,
    is_real_scalar,
    n_event_indicators,
    n_states,
    no_scalar,
    parameter_values,
    provides_directional_derivatives,
    read_archive,
    read_description,
    shape,
    state_names,
)
from fmi_pd.fmi.fmi2 import FMIError
from fmi_pd.fmi.info import describe_fmu
from fmi_pd.fmi.probe import Evaluation, PointProbe, probe_supports
from fmi_pd.fmi.session import (
    INTERFACES,
    handle_event,
    initialize,
    load_binary,
    open_fmu,
)

__all__ = [
    "Element",
    "Evaluation",
    "FMIError",
    "FMUArchive",
    "FMUBinaryBase",
    "FMUInstanceBase",
    "INTERFACES",
    "NUMERIC_TYPES",
    "NumericValues",
    "PointProbe",
    "REAL_TYPES",
    "TerminateRequested",
    "ValuesBuffer",
    "aliases",
    "content_hash",
    "derivative_names",
    "describe_fmu",
    "distinct",
    "element_names",
    "elements",
    "extract_fmu",
    "extracted",
    "extraction_root",
    "find_element",
    "handle_event",
    "initialize",
    "inspect_fmu",
    "interfaces",
    "is_real_scalar",
    "limits",
    "load_binary",
    "n_event_indicators",
    "n_states",
    "no_scalar",
    "open_fmu",
    "parameter_values",
    "probe_supports",
    "provides_directional_derivatives",
    "read_archive",
    "read_description",
    "set_extraction_root",
    "shape",
    "state_names",
    "unsafe_entry",
]
