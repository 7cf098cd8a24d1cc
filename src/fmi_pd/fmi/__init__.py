"""The FMI layer: checked FMU archives, their model descriptions, and instances to drive.

It knows nothing of the design or the simulation. Above it, code uses only what this package
exports:

* :mod:`~fmi_pd.fmi.archive`: the archive checks (:func:`inspect_fmu`) and the checked
  extraction (:func:`extract_fmu`);
* :mod:`~fmi_pd.fmi.description`: the one cached, validated read of ``modelDescription.xml``
  per FMU (:func:`read_description`);
* :mod:`~fmi_pd.fmi.session`: :func:`load_binary` and :func:`open_fmu`, the one dispatch on
  FMI version and interface, and :func:`initialize` / :func:`handle_event`, the one
  initialization and event iteration of both interfaces;
* :mod:`~fmi_pd.fmi.info`: the description ``fmi-pd info`` prints.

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
from fmi_pd.fmi.binding import FMUBinaryBase, FMUInstanceBase, ValuesBuffer
from fmi_pd.fmi.description import (
    REAL_TYPES,
    is_real_scalar,
    provides_directional_derivatives,
    read_archive,
    read_description,
    state_names,
)
from fmi_pd.fmi.fmi2 import FMIError
from fmi_pd.fmi.info import describe_fmu
from fmi_pd.fmi.session import (
    INTERFACES,
    TerminateRequested,
    handle_event,
    initialize,
    load_binary,
    open_fmu,
)

__all__ = [
    "FMIError",
    "FMUArchive",
    "FMUBinaryBase",
    "FMUInstanceBase",
    "INTERFACES",
    "REAL_TYPES",
    "TerminateRequested",
    "ValuesBuffer",
    "content_hash",
    "describe_fmu",
    "extract_fmu",
    "extracted",
    "extraction_root",
    "handle_event",
    "initialize",
    "inspect_fmu",
    "is_real_scalar",
    "limits",
    "load_binary",
    "open_fmu",
    "provides_directional_derivatives",
    "read_archive",
    "read_description",
    "set_extraction_root",
    "state_names",
    "unsafe_entry",
]
