"""The FMI versions the tests run for, as pytest parameters.

A test that takes the ``fmi_version`` fixture (``tests/conftest.py``) runs once per version;
one that also runs over models parametrizes ``fmi_version`` itself with :func:`version_models`,
since the FMI 3.0 builds are only of :data:`FMI3_MODELS`.
"""

from __future__ import annotations

from typing import Iterable

import pytest

__all__ = ["FMI_VERSIONS", "FMI3_MODELS", "version_id", "version_models"]

#: ``"2.0"`` and ``"3.0"``, with the ids ``fmi2`` and ``fmi3``.
FMI_VERSIONS = [pytest.param("2.0", id="fmi2"), pytest.param("3.0", id="fmi3")]

#: The plants the session builds as FMI 3.0 FMUs (every plant is built as FMI 2.0).
FMI3_MODELS = ("AGV", "ScalarTV")


def version_id(version: str) -> str:
    """``"fmi2"`` for ``"2.0"``, ``"fmi3"`` for ``"3.0"``."""
    return "fmi" + version.split(".")[0]


def version_models(fmi2: Iterable[str], fmi3: Iterable[str] = FMI3_MODELS) -> list:
    """Parameters ``(fmi_version, model)`` with ids like ``fmi2-AGV``: the `fmi2` models at
    FMI 2.0, then the `fmi3` models at FMI 3.0."""
    return [pytest.param(version, model, id=f"{version_id(version)}-{model}")
            for version, models in (("2.0", fmi2), ("3.0", fmi3)) for model in models]
