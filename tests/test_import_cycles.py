"""No import cycles among the project's modules, and the layering of DESIGN.md §3 (gtr2l never imports app/drivers).

The graph is read with `ast` from every module of gtr2l/, app/, drivers/ and main.py, counting every import
statement wherever it sits (a function-local import still makes the two modules depend on each other). An edge
goes to the module a statement names: `from a.b import c` reaches `a.b.c` when that is a module, else `a.b`.
A package's `__init__` re-exporting its own submodules is a facade, not a dependency, so edges from a package
`__init__` into its own subtree are left out; everything else counts.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("gtr2l", "app", "drivers")


def project_modules() -> dict[str, Path]:
    """Dotted module name -> file, for main.py and every .py under the project's packages."""
    modules = {"main": ROOT / "main.py"}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            modules[".".join(parts)] = path
    return modules


def _is_package(name: str, modules: dict[str, Path]) -> bool:
    return modules[name].name == "__init__.py"


def import_graph(modules: dict[str, Path]) -> dict[str, set[str]]:
    """module -> the project modules it imports (see the module docstring for what counts)."""
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if _is_package(name, modules) else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:  # relative import
                    anchor = package.split(".")[: len(package.split(".")) - (node.level - 1)]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            for target in targets:
                while target and target not in modules:  # `import a.b.c` where only a.b is ours, or outside imports
                    target = target.rpartition(".")[0]
                if not target or target == name:
                    continue
                if _is_package(name, modules) and target.startswith(name + "."):
                    continue  # a package facade re-exporting its submodules
                graph[name].add(target)
    return graph


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Each strongly connected component with more than one module (Tarjan), as a sorted list."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                cycles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return cycles


# Cycles known and owned elsewhere, each with the fix it waits for. The test fails when one disappears too, so
# the entry is removed with the fix.
KNOWN_CYCLES: list[list[str]] = []  # none; a cycle that cannot be broken yet is listed here with why


def subpackage_graph(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """The module graph collapsed onto gtr2l's subpackages (gtr2l.agents, gtr2l.training, ...)."""

    def part(module: str) -> str:
        return ".".join(module.split(".")[:2])

    collapsed: dict[str, set[str]] = {}
    for module, targets in graph.items():
        if module.startswith("gtr2l."):
            collapsed.setdefault(part(module), set()).update(
                part(t) for t in targets if t.startswith("gtr2l.") and part(t) != part(module)
            )
    return collapsed


def test_the_checker_finds_a_cycle():
    assert find_cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert find_cycles({"a": {"b"}, "b": set()}) == []
    modules = {"p": Path("p/__init__.py"), "p.x": Path("p/x.py")}
    assert subpackage_graph({"gtr2l.a.x": {"gtr2l.b.y"}, "gtr2l.b.y": {"gtr2l.a.z"}}) == {
        "gtr2l.a": {"gtr2l.b"},
        "gtr2l.b": {"gtr2l.a"},
    }
    assert _is_package("p", modules) and not _is_package("p.x", modules)


def test_no_import_cycles():
    cycles = find_cycles(import_graph(project_modules()))
    assert [c for c in cycles if c not in KNOWN_CYCLES] == [], "import cycles (each list: modules importing each other)"
    assert [c for c in KNOWN_CYCLES if c not in cycles] == [], "a known cycle is gone: remove it from KNOWN_CYCLES"


def test_no_cycles_between_gtr2l_subpackages():
    """Layers, not only modules: e.g. gtr2l.agents must not import gtr2l.training while training imports agents."""
    assert find_cycles(subpackage_graph(import_graph(project_modules()))) == []


def test_gtr2l_never_imports_app_or_drivers():
    graph = import_graph(project_modules())
    bad = sorted(
        f"{m} -> {t}"
        for m, ts in graph.items()
        if m.startswith("gtr2l")
        for t in ts
        if t.split(".")[0] in ("app", "drivers", "main")
    )
    assert bad == []
