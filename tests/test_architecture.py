"""The code's shape, checked on the source: imports only go down the layers and never round
in a cycle, files and functions stay small, and nothing cites the original specification."""

import ast
from pathlib import Path

import networkx as nx
import pytest

ROOT = Path(__file__).resolve().parents[1]
# sim < rsg < perception < agent; the ``rsg`` command's root (rsg/cli.py) wires all four
LAYERS = {"sim": 0, "prompts": 0, "rsg": 1, "perception": 2, "agent": 3, "rsg.cli": 4}
MAX_FILE_LINES = 350
MAX_FUNCTION_LINES = 60
PARSER_FUNCTIONS = {"build_parser", "add_arguments"}  # argument parsing: argparse calls only
SPECIFICATION = "DESIGN" ".md"  # the original specification, outside the repository


def _modules() -> dict[str, Path]:
    found = {}
    for package in ("sim", "prompts", "rsg", "perception", "agent"):
        for path in (ROOT / package).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            found[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return found


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """The project modules ``path`` imports anywhere in it (in functions too); ``from pkg
    import sub`` counts as importing the submodule ``pkg.sub``."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            subs = {f"{node.module}.{a.name}" for a in node.names} & MODULES.keys()
            names.update(subs or {node.module})
    return names & MODULES.keys()


def _layer(module: str) -> int:
    return LAYERS.get(module, LAYERS[module.split(".")[0]])


def import_graph() -> nx.DiGraph:
    graph = nx.DiGraph()
    graph.add_nodes_from(MODULES)
    for module, path in MODULES.items():
        graph.add_edges_from((module, imported) for imported in _imports(path)
                             if imported != module)
    return graph


def test_the_checker_sees_imports_inside_functions_and_of_submodules(tmp_path):
    source = tmp_path / "m.py"
    source.write_text("from sim import constants\n\ndef f():\n    import rsg.paths\n")
    assert _imports(source) == {"sim.constants", "rsg.paths"}
    assert _layer("agent.loop") == 3 and _layer("rsg.cli") == 4 and _layer("rsg.paths") == 1


def test_imports_go_down_the_layers_only():
    upward = [(a, b) for a, b in import_graph().edges if _layer(b) > _layer(a)]
    assert not upward


def test_no_import_cycle():
    assert not list(nx.simple_cycles(import_graph()))


@pytest.mark.parametrize("module", sorted(MODULES))
def test_files_and_functions_stay_small(module):
    path = MODULES[module]
    text = path.read_text()
    assert len(text.splitlines()) <= MAX_FILE_LINES
    long = [node.name for node in ast.walk(ast.parse(text))
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef)
            and node.name not in PARSER_FUNCTIONS
            and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES]
    assert not long
    assert SPECIFICATION not in text
