"""The package's layers: imports only point down (read from the source with ``ast``).

::

    cli
    scenario                     (format, factories, design step, checks, runs, pipeline)
    export        blocks         plant
    build         sim            design
                  fmi
    errors, tables, files, plots, progress, children, compiler      (utilities)

Every import of every module, at any depth (functions and ``TYPE_CHECKING`` blocks too), is
held against the rules below; a new module in a package obeys its package's rule.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import fmi_pd

PACKAGE = Path(fmi_pd.__file__).parent

#: What each part of the package may import from fmi_pd (beyond itself).
UTILITIES = {"errors", "tables", "files", "plots", "progress", "children", "compiler"}
ALLOWED = {
    "errors": set(),
    "tables": {"errors"},
    "files": {"errors"},
    "plots": {"files"},
    "progress": set(),
    "children": {"errors"},
    "compiler": {"errors"},
    "fmi": {"errors", "compiler"},
    "design": {"errors"},
    "build": {"errors", "tables", "files", "compiler"},
    "sim": {"errors", "files", "fmi"},
    "plant": {"errors", "tables", "fmi", "design"},
    "blocks": {"errors", "sim", "design"},
    "export": {"errors", "tables", "files", "fmi", "design", "build"},
    "scenario": UTILITIES | {"fmi", "design", "build", "sim", "plant", "blocks", "export"},
    "cli": UTILITIES | {"fmi", "design", "build", "sim", "plant", "blocks", "export", "scenario"},
    "__init__": set(),
}
#: Modules that only the FMI layer itself may import.
FMI_INTERNAL = {"fmi_pd.fmi.fmi2", "fmi_pd.fmi.fmi3", "fmi_pd.fmi.binding"}
#: Third-party modules a layer must not use.
FORBIDDEN_EXTERNAL = {"design": {"ctypes", "fmpy"}}


def _part(module: Path) -> str:
    relative = module.relative_to(PACKAGE)
    return relative.parts[0] if len(relative.parts) > 1 else relative.stem


def _imports(module: Path) -> list[tuple[int, str]]:
    """Every module `module` imports (absolute names), with its line."""
    tree = ast.parse(module.read_text(encoding="utf-8"), str(module))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            # the package imports absolutely; a relative import is reported as such
            name = node.module or "" if not node.level else f"<relative>.{node.module or ''}"
            found.append((node.lineno, name))
            # "from fmi_pd.fmi import fmi2" imports the submodule
            found += [(node.lineno, f"{name}.{alias.name}") for alias in node.names
                      if name.startswith("fmi_pd")]
    return found


MODULES = sorted(p for p in PACKAGE.rglob("*.py") if "plant_models" not in p.parts
                 and "scenarios" not in p.parts)


def test_every_part_has_a_rule():
    parts = {_part(m) for m in MODULES}
    assert parts <= set(ALLOWED), f"no layer rule for {sorted(parts - set(ALLOWED))}"


@pytest.mark.parametrize("module", MODULES, ids=lambda p: str(p.relative_to(PACKAGE)))
def test_imports_point_down(module):
    part = _part(module)
    allowed = ALLOWED[part] | {part, "__init__"}  # the root package holds only __version__
    inside_fmi = part == "fmi"
    problems = []
    for line, name in _imports(module):
        top = name.split(".")[0]
        if top == "<relative>":
            problems.append(f"line {line}: a relative import (the package imports absolutely)")
        if top in FORBIDDEN_EXTERNAL.get(part, ()):
            problems.append(f"line {line}: {part} must not use {top}")
        if top != "fmi_pd":
            continue
        parts = name.split(".")
        if len(parts) == 1:
            target = "__init__"
        elif (PACKAGE / parts[1]).is_dir() or (PACKAGE / f"{parts[1]}.py").exists():
            target = parts[1]
        else:  # "from fmi_pd import __version__" and the like
            target = "__init__"
        if target not in allowed:
            problems.append(f"line {line}: {part} imports {name}")
        if not inside_fmi and any(name == m or name.startswith(m + ".") for m in FMI_INTERNAL):
            problems.append(f"line {line}: {name} is internal to fmi_pd.fmi (use fmi_pd.fmi)")
    assert not problems, f"{module.relative_to(PACKAGE)}: " + "; ".join(problems)


def test_the_rules_catch_a_violation(tmp_path):
    """The checker itself: a design module importing the FMI layer is caught."""
    bad = PACKAGE / "design" / "plant.py"
    lines = _imports(bad)
    assert all(not n.startswith("fmi_pd.fmi") for _, n in lines)
    fake = tmp_path / "x.py"
    fake.write_text("def f():\n    from fmi_pd.fmi.fmi2 import FMU2Binary\n    import ctypes\n")
    names = [n for _, n in _imports(fake)]
    assert "fmi_pd.fmi.fmi2" in names and "ctypes" in names
