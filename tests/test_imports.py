"""The packages import one another in one direction only: envs <- models <- league.bt <- league <- league.train
<- league.experiments ("who plays whom" never depends on "how to learn"), and every module imports alone."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("envs", "models", "league")


def _modules() -> dict[str, Path]:
    out = {}
    for top in PACKAGES:
        for path in sorted((ROOT / top).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return out


def _package(module: str, modules: dict[str, Path]) -> str:
    """The package a module belongs to: its own name for a package's __init__, else its parent's."""
    path = modules[module]
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def _top_level_imports(path: Path, module: str) -> set[str]:
    """The project modules ``module`` imports when it is imported: module-level statements, not those inside
    functions (imported when called) or under ``if TYPE_CHECKING:``."""
    tree = ast.parse(path.read_text())
    found = set()
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    for node in tree.body:
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            continue
        for sub in ast.walk(node) if isinstance(node, (ast.Import, ast.ImportFrom, ast.If, ast.Try)) else ():
            if isinstance(sub, ast.Import):
                found |= {alias.name for alias in sub.names}
            elif isinstance(sub, ast.ImportFrom):
                base = sub.module or ""
                if sub.level:
                    anchor = package.split(".")[:len(package.split(".")) - sub.level + 1]
                    base = ".".join([*anchor, base] if base else anchor)
                found.add(base)
                found |= {f"{base}.{alias.name}" for alias in sub.names}
    return {name for name in found if name.split(".")[0] in PACKAGES}


def package_graph() -> dict[str, set[str]]:
    """Package -> the other packages its modules import at module level."""
    modules = _modules()
    graph: dict[str, set[str]] = {}
    for module, path in modules.items():
        source = _package(module, modules)
        for name in _top_level_imports(path, module):
            while name not in modules and "." in name:  # `from league.match import A`: the module league.match
                name = name.rpartition(".")[0]
            if name in modules and _package(name, modules) != source:
                graph.setdefault(source, set()).add(_package(name, modules))
    return graph


def test_the_package_graph_has_no_cycle():
    graph = package_graph()
    done, path = set(), []

    def visit(node: str) -> None:
        if node in path:
            raise AssertionError(f"import cycle: {' -> '.join(path[path.index(node):] + [node])}")
        if node in done:
            return
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            visit(nxt)
        path.pop()
        done.add(node)

    for node in sorted(graph):
        visit(node)
    assert "league.train" in graph["league.experiments"] and "league" in graph["league.train"]  # the graph is read


def test_the_match_layer_imports_nothing_of_training():
    """Players, the match runner, matchmaking, the store and the BTs: who plays whom, apart from how to learn."""
    modules = _modules()
    for module in ("league.players", "league.match", "league.matchmaking", "league.store", "league.elo",
                   "league.replay", "league.bt"):
        reached = _top_level_imports(modules[module], module)
        assert not [name for name in reached if name.startswith(("league.train", "league.experiments"))], module


@pytest.mark.slow
def test_every_module_imports_alone_in_a_fresh_interpreter():
    failed = {}
    for module in _modules():
        result = subprocess.run([sys.executable, "-c", f"import {module}"], cwd=ROOT, capture_output=True, text=True)
        if result.returncode != 0:
            failed[module] = result.stderr.strip().splitlines()[-1]
    assert not failed, failed
