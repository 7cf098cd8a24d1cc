"""Every docstring example of the package runs, and every module's ``__all__`` is real."""

from __future__ import annotations

import doctest
import importlib
import pkgutil

import pytest

import fmi_pd

# The packages that hold data (C sources, scenario files), not code.
_DATA = ("fmi_pd.plant_models", "fmi_pd.scenarios")
MODULES = sorted(m.name for m in pkgutil.walk_packages(fmi_pd.__path__, "fmi_pd.")
                 if not m.name.startswith(_DATA) and not m.name.endswith("__main__"))
# Modules whose examples are part of their documentation (a test that they have some).
DOCUMENTED = ["fmi_pd.sim.block", "fmi_pd.fmi.fmi2", "fmi_pd.sim.loop",
              "fmi_pd.blocks.pd", "fmi_pd.design.majorant", "fmi_pd.design.positivity",
              "fmi_pd.design.synthesis", "fmi_pd.scenario.expressions"]


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.NORMALIZE_WHITESPACE)
    assert result.failed == 0
    if name in DOCUMENTED:
        assert result.attempted > 0


@pytest.mark.parametrize("name", MODULES)
def test_public_names_are_exported(name):
    module = importlib.import_module(name)
    assert hasattr(module, "__all__"), f"{name} has no __all__"
    missing = [n for n in module.__all__ if not hasattr(module, n)]
    assert not missing, f"{name}.__all__ names what it lacks: {missing}"
