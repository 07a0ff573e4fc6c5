"""The package's import graph: imports only go down the layers, and no module imports itself
back through others.

Layers, lowest first: the ground floor (errors, version, compiled-kernel settings, BLAS
threads, atomic files, checked input files), model, estimation, planning and montecarlo (side
by side, neither importing the other), execution, then io, report, study and datasets, then
the CLI; the package root only re-exports. Every import counts, at module level or inside a
function.
"""

from __future__ import annotations

import ast
from pathlib import Path

import networkx as nx
import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "lcgp_gtsam"

GROUND = {"errors", "_version", "_jit", "_blas_threads", "_atomic", "_options", "_input_file"}
LAYERS = {
    "model": 1,
    "estimation": 2,
    "planning": 3,
    "montecarlo": 3,
    "execution": 4,
    "io": 5,
    "report": 5,
    "study": 5,
    "datasets": 5,
    "data": 5,
    "cli": 6,
}
ROOT_LAYER = 7
#: Packages of one layer that must not import each other.
SIBLINGS = [("planning", "montecarlo")]


def _module_name(path: Path) -> str:
    parts = ["lcgp_gtsam", *path.relative_to(PACKAGE).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def _import_graph() -> nx.DiGraph:
    modules = _modules()
    graph = nx.DiGraph()
    graph.add_nodes_from(modules)
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                # ``from pkg import sub`` imports the submodule; any other name is pkg's own
                subs = [f"{source}.{alias.name}" for alias in node.names]
                targets = [s for s in subs if s in modules]
                if len(targets) < len(subs):
                    targets.append(source)
            for target in targets:
                # ``import a.b.c`` runs a, a.b and a.b.c: the nearest known module stands for it
                while target and target not in modules:
                    target = target.rpartition(".")[0]
                if target.startswith("lcgp_gtsam") and target != name:
                    graph.add_edge(name, target)
    return graph


def layer(module: str) -> int:
    parts = module.split(".")
    if len(parts) == 1 or parts[1] == "__main__":
        return ROOT_LAYER
    if parts[1] in GROUND:
        return 0
    return LAYERS[parts[1]]


def test_every_module_has_a_layer():
    unknown = [m for m in _modules() if m.count(".") and m.split(".")[1] not in {*GROUND, *LAYERS}]
    unknown = [m for m in unknown if m.split(".")[1] != "__main__"]
    assert not unknown, f"modules outside every layer (add them to a layer): {unknown}"


def test_no_import_goes_up_a_layer():
    graph = _import_graph()
    upward = sorted(
        f"{a} (layer {layer(a)}) imports {b} (layer {layer(b)})"
        for a, b in graph.edges
        if layer(b) > layer(a)
    )
    assert not upward, "\n".join(upward)


@pytest.mark.parametrize("pair", SIBLINGS, ids="-".join)
def test_side_by_side_packages_do_not_import_each_other(pair):
    graph = _import_graph()
    crossing = sorted(
        f"{a} imports {b}"
        for a, b in graph.edges
        if a.count(".") and b.count(".") and {a.split(".")[1], b.split(".")[1]} == set(pair)
    )
    assert not crossing, "\n".join(crossing)


def test_no_import_circle():
    graph = _import_graph()
    circles = [sorted(c) for c in nx.strongly_connected_components(graph) if len(c) > 1]
    assert not circles, "\n".join(" <-> ".join(c) for c in circles)


def test_the_graph_sees_a_known_import():
    """The parser itself: a module-level and a function-level import are both edges."""
    graph = _import_graph()
    assert graph.has_edge("lcgp_gtsam.model.roadmap", "lcgp_gtsam.model.scenario")
    assert graph.has_edge("lcgp_gtsam.cli.check", "lcgp_gtsam.planning.trajectory_check")


def test_no_two_modules_share_a_name():
    """Module names say what a module is: ``localize`` or ``api`` twice is ambiguous."""
    seen: dict[str, list[str]] = {}
    for name, path in _modules().items():
        if path.name != "__init__.py":
            seen.setdefault(path.stem, []).append(name)
    shared = {stem: names for stem, names in seen.items() if len(names) > 1}
    assert not shared, shared
