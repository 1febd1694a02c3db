"""No import cycle among the project's modules, counting every import statement.

The import-linter contracts (``lint-imports``) check the layering; this test checks the
stronger rule beside it: the graph of every ``import`` in ``hecg``, ``workbench`` and
``robots`` (at module level, inside functions, under ``if TYPE_CHECKING``) has no cycle.
A ``from pkg import name`` where ``pkg.name`` is a module imports that module; relative
imports are resolved against the importing module's package.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = ("hecg", "workbench", "robots")


def project_modules() -> dict[str, tuple[Path, bool]]:
    """Every module of the project: dotted name -> (file, whether it is a package)."""
    out: dict[str, tuple[Path, bool]] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            is_package = parts[-1] == "__init__"
            if is_package:
                parts = parts[:-1]
            out[".".join(parts)] = (path, is_package)
    return out


def imported_names(tree: ast.AST, module: str, is_package: bool,
                   modules: dict[str, tuple[Path, bool]]) -> set[str]:
    """The dotted names a module's import statements import (all of them, anywhere)."""
    package = module if is_package else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                full = f"{source}.{alias.name}"
                names.add(full if full in modules else source)
    return names


def nearest_module(name: str, modules: dict[str, tuple[Path, bool]]) -> str | None:
    """``name`` if it is a project module, else the closest project module above it."""
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> nx.DiGraph:
    modules = project_modules()
    graph = nx.DiGraph()
    for module, (path, is_package) in modules.items():
        graph.add_node(module)
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        for name in imported_names(tree, module, is_package, modules):
            if name.split(".")[0] not in PACKAGES:
                continue
            target = nearest_module(name, modules)
            if target is not None and target != module:
                graph.add_edge(module, target)
    return graph


def test_the_graph_holds_every_module_and_its_lazy_imports():
    graph = import_graph()
    assert {"hecg.episodes.episode", "hecg.core.params", "workbench.tui.app", "robots.family"} <= set(graph)
    # a function-level import counts: the family sets VirtualHome episodes up lazily
    assert graph.has_edge("hecg.episodes.registry", "hecg.episodes.virtualhome_family")
    assert graph.has_edge("hecg.episodes.episode", "hecg.episodes.registry")


def test_relative_and_submodule_imports_are_resolved():
    modules = {"p": (Path("p/__init__.py"), True), "p.a": (Path("p/a.py"), False),
               "p.b": (Path("p/b.py"), False)}
    tree = ast.parse("from . import b\nfrom .b import thing\nfrom p import a\n")
    assert imported_names(tree, "p.a", False, modules) == {"p.b", "p.a"}


def test_no_import_cycle():
    graph = import_graph()
    cycles = sorted(nx.simple_cycles(graph), key=lambda c: (len(c), c))
    shown = ["  " + " -> ".join([*c, c[0]]) for c in cycles[:10]]
    assert not cycles, f"{len(cycles)} import cycle(s), the shortest:\n" + "\n".join(shown)
