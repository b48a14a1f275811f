"""Packaging, checked against pyproject.toml: every third-party import of the five packages is
a declared dependency, and every data file in them is declared package data (so it ships)."""

import ast
import fnmatch
import re
import sys
from importlib.metadata import packages_distributions
from pathlib import Path

import pytest

tomllib = pytest.importorskip("tomllib")  # Python 3.11+

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("sim", "prompts", "rsg", "perception", "agent")
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())


def _distribution(requirement: str) -> str:
    """The normalised distribution name of a requirement string (``"rsl-rl-lib>=5"``)."""
    match = re.match(r"[A-Za-z0-9._-]+", requirement)
    assert match, requirement
    return re.sub(r"[-_.]+", "-", match.group()).lower()


def _third_party_imports() -> set[str]:
    """The top-level modules the five packages import from outside the standard library."""
    found = set()
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            for node in ast.walk(ast.parse(path.read_text())):
                if isinstance(node, ast.Import):
                    found.update(alias.name.split(".")[0] for alias in node.names)
                elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                    found.add(node.module.split(".")[0])
    return found - set(sys.stdlib_module_names) - set(PACKAGES)


def test_every_third_party_import_is_a_declared_dependency():
    # a dependency or an extra other than dev (openai: the OpenAI-compatible provider, imported
    # only when it is asked for)
    extras = PYPROJECT["project"]["optional-dependencies"]
    declared = {_distribution(r) for r in PYPROJECT["project"]["dependencies"]} | {
        _distribution(r) for name, reqs in extras.items() if name != "dev" for r in reqs}
    providers = packages_distributions()
    imports = _third_party_imports()
    assert {"torch", "tensordict", "av"} <= imports  # the scan sees the imports
    undeclared = {module: providers.get(module) for module in imports
                  if not {_distribution(d) for d in providers.get(module, [])} & declared}
    assert not undeclared, f"imported but not declared: {undeclared}"


def test_every_data_file_in_the_packages_is_package_data():
    package_data = PYPROJECT["tool"]["setuptools"]["package-data"]
    data_files = [path for package in PACKAGES for path in (ROOT / package).rglob("*")
                  if path.is_file() and path.suffix != ".py" and "__pycache__" not in path.parts]
    assert len(data_files) > 340  # the skill library's files among them
    left_out = [str(path.relative_to(ROOT)) for path in data_files
                if not any(fnmatch.fnmatch(path.name, pattern) for pattern in
                           package_data.get(".".join(path.relative_to(ROOT).parent.parts), [])
                           + package_data["*"])]
    assert not left_out, f"not declared in [tool.setuptools.package-data]: {left_out}"
