"""Build the paper's plants (C sources under ``plant_models/``) into FMI 2.0 and 3.0 FMUs.

A plant is declared once in ``model.toml``; from that declaration the build writes
``modelDescription.xml`` and the C variable tables, compiles the model with the shared FMI
framework and zips the FMU (Model Exchange and Co-Simulation in one file).
"""

from fmi_pd.build.builder import (
    build_fmu,
    builtin_fmu,
    builtin_models,
    is_up_to_date,
    model_source_dir,
    resolve_fmu,
)
from fmi_pd.compiler import find_compiler
from fmi_pd.build.declaration import ModelDeclaration, Variable, load_declaration

__all__ = [
    "ModelDeclaration",
    "Variable",
    "build_fmu",
    "builtin_fmu",
    "builtin_models",
    "find_compiler",
    "is_up_to_date",
    "load_declaration",
    "model_source_dir",
    "resolve_fmu",
]
