"""The layout shows the architecture: benchmarks/ holds only commands, and no module imports another
in a circle (the layer contracts of pyproject.toml say which way the packages point; this says that
no two modules, however far apart, close a loop)."""

from __future__ import annotations

from pathlib import Path

import benchmarks

COMMANDS = {"replicate", "ablation", "report", "compare", "thesis", "validation"}
FLOORS = {"definitions", "store", "running", "reporting", "jobs", "perf"}
ROOT_PACKAGES = ("aorbench", "aorgym", "data", "methods", "baselines", "benchmarks")


def circles(edges: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(edges.get(node, ())):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while True:
                top = stack.pop()
                on_stack.discard(top)
                component.append(top)
                if top == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(edges):
        if node not in index:
            visit(node)
    return found


def test_circles_finds_a_loop_of_three_and_nothing_in_a_tree():
    assert circles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert circles({"a": {"b", "c"}, "b": {"c"}, "c": set()}) == []


def test_the_top_of_benchmarks_holds_only_commands():
    top = Path(benchmarks.__file__).parent
    modules = {path.stem for path in top.glob("*.py")} - {"__init__"}
    folders = {path.name for path in top.iterdir() if path.is_dir() and path.name != "__pycache__"}
    assert modules == COMMANDS
    assert folders == FLOORS  # perf/ is pytest-benchmark's folder, the others the floors' packages


def test_no_module_imports_another_in_a_circle():
    import grimp

    graph = grimp.build_graph(*ROOT_PACKAGES)
    edges = {module: set(graph.find_modules_directly_imported_by(module)) for module in graph.modules}
    assert "benchmarks.reporting.document" in edges  # the graph is the project's
    assert circles(edges) == []


def test_no_command_imports_another():
    """A command parses its flags and calls a job (benchmarks.jobs) or a wing; what two commands
    share lives on a floor below them, so each command can be read, and replaced, alone."""
    import grimp

    graph = grimp.build_graph("benchmarks")
    for command in COMMANDS:
        imported = graph.find_modules_directly_imported_by(f"benchmarks.{command}")
        assert not {f"benchmarks.{other}" for other in COMMANDS} & imported, command
