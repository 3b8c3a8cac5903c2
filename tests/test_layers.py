"""The package layers: what the import contracts (pyproject.toml, lint-imports) cannot say.

The contracts hold the layers themselves: the CLI on top, nothing importing it, comparison
above sumo_net above the mchca library, the kernel on numpy and numba alone, public names only
across packages, no import cycles. The checks here read the source with ``ast`` (so a new
module is checked without being listed) or run it.
"""

from __future__ import annotations

import ast
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("mchca", "sumo_net", "comparison")
FLAG = re.compile(r"(?<![\w-])--[a-z][a-z0-9-]+")


def _modules() -> dict[str, ast.Module]:
    found = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            found[name] = ast.parse(path.read_text("utf-8"), str(path))
    return found


def _imports(tree: ast.Module) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


MODULES = _modules()
LIBRARY = sorted(m for m in MODULES if not m.startswith(("mchca.cli", "mchca.__main__")))
"""Every module but the command line's."""


@pytest.mark.slow
def test_the_import_contracts_hold() -> None:
    """``make lint``'s contracts, on this tree, so that ``make test`` holds them too."""
    pytest.importorskip("importlinter")
    code = (
        "import sys; from importlinter.cli import lint_imports;"
        f"sys.exit(lint_imports({str(ROOT / 'pyproject.toml')!r}, no_cache=True))"
    )
    result = subprocess.run(  # PYTHONPATH: this tree's packages, whatever is installed
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=False,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert " 0 broken" in result.stdout


def _message_strings(tree: ast.Module) -> list[str]:
    """String parts of error messages: ``msg = ...`` values and ``raise X(...)`` arguments."""
    texts: list[str] = []
    for node in ast.walk(tree):
        targets: list[ast.AST] = []
        if isinstance(node, ast.Assign) and any(
            isinstance(t, ast.Name) and t.id == "msg" for t in node.targets
        ):
            targets = [node.value]
        elif isinstance(node, ast.Raise) and isinstance(node.exc, ast.Call):
            targets = list(node.exc.args)
        for target in targets:
            texts.extend(
                n.value
                for n in ast.walk(target)
                if isinstance(n, ast.Constant) and isinstance(n.value, str)
            )
    return texts


@pytest.mark.parametrize("module", LIBRARY)
def test_library_messages_name_no_command_line_flag(module: str) -> None:
    flags = sorted({f for text in _message_strings(MODULES[module]) for f in FLAG.findall(text)})
    assert flags == [], f"{module} names {flags}; only the CLI maps errors to flags"


@pytest.mark.slow
def test_importing_the_library_leaves_matplotlibs_backend_alone() -> None:
    code = (
        "import matplotlib; matplotlib.use('svg');"
        "import mchca, mchca.figures.plots, mchca.figures.schematic, sumo_net, comparison;"
        "import comparison.report.ensemble, comparison.report.capacity, comparison.studies.capacity;"
        "print(matplotlib.get_backend())"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT
    )
    assert result.stdout.strip() == "svg"


@pytest.mark.parametrize("path", sorted((ROOT / "tests").glob("test_*.py")), ids=lambda p: p.name)
def test_test_modules_import_siblings_as_plain_pytest_does(path: Path) -> None:
    """``pytest`` and ``python -m pytest`` both collect: no import through a ``tests`` package."""
    imports = _imports(ast.parse(path.read_text("utf-8")))
    assert not [n for n in imports if n == "tests" or n.startswith("tests.")]


def test_no_file_points_outside_the_repository() -> None:
    """A clone has no ../shared: code, data and docs cite docs/model.md, never MODEL.md."""
    found = []
    for pattern in ("mchca/**/*.py", "mchca/data/*.toml", "sumo_net/**/*.py", "comparison/**/*.py"):
        found += [p for p in ROOT.glob(pattern) if "MODEL.md" in p.read_text("utf-8")]
    found += [
        p
        for p in [*ROOT.glob("docs/*.md"), ROOT / "README.md"]
        if "MODEL.md" in p.read_text("utf-8") or "shared/reference" in p.read_text("utf-8")
    ]
    assert found == []


@pytest.mark.slow
def test_every_public_name_of_mchca_is_the_object_its_module_defines() -> None:
    import importlib  # noqa: PLC0415 - only this test resolves names lazily

    import mchca  # noqa: PLC0415

    lazy = mchca._MODULE_OF  # the package's own lazy-import table
    eager = {  # imported with the package: the units module and the surfaces' helper
        "units": importlib.import_module("mchca.units"),
        "lazy_surface": importlib.import_module("mchca.lazy").lazy_surface,
    }
    assert set(mchca.__all__) == set(lazy) | set(eager)
    for name, value in eager.items():
        assert vars(mchca)[name] is value, name
    typed = {  # the names the package imports for type checkers, by module
        f"{node.module}.{alias.name}"
        for node in ast.walk(_modules()["mchca"])
        if isinstance(node, ast.ImportFrom) and node.module
        for alias in node.names
    }
    for name, module in lazy.items():
        assert getattr(mchca, name) is getattr(importlib.import_module(f"mchca.{module}"), name)
        assert f"mchca.{module}.{name}" in typed, name
    with pytest.raises(AttributeError, match="no attribute 'not_a_name'"):
        _ = mchca.not_a_name  # type: ignore[attr-defined]
