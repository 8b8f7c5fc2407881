"""The import graph of ``server`` and ``tools``: no cycles, and ``tools/rig`` names itself only relatively.

The contracts in pyproject.toml (``[tool.importlinter]``, run by ``lint-imports``) fix the direction
between named layers; these tests cover every module, layered or not. The graph is grimp's (the
library under import-linter), and counts every import statement, those inside functions included:
a deferred import still makes its module depend on the other.
"""

import ast
import pathlib

import grimp
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]

PACKAGES = ("server", "tools")
"""The project's top-level packages in the source tree."""


@pytest.fixture(scope="module")
def graph():
    return grimp.build_graph(*PACKAGES, cache_dir=None)


def _cycles(edges):
    """The strongly connected components of more than one node of the directed graph ``edges``
    (node -> set of nodes), each sorted, in sorted order (Tarjan's algorithm, iterative)."""
    index, low, on_stack, stack, found = {}, {}, set(), [], []
    for start in sorted(edges):
        if start in index:
            continue
        work = [(start, iter(sorted(edges[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on_stack.add(start)
        while work:
            node, successors = work[-1]
            for succ in successors:
                if succ not in index:
                    index[succ] = low[succ] = len(index)
                    stack.append(succ)
                    on_stack.add(succ)
                    work.append((succ, iter(sorted(edges[succ]))))
                    break
                if succ in on_stack:
                    low[node] = min(low[node], index[succ])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[node])
                if low[node] == index[node]:
                    component = []
                    while True:
                        member = stack.pop()
                        on_stack.discard(member)
                        component.append(member)
                        if member == node:
                            break
                    if len(component) > 1:
                        found.append(sorted(component))
    return sorted(found)


def _report(components, edges):
    """One line per component: a cycle through its first member, ``a -> b -> ... -> a``."""
    lines = []
    for component in components:
        first, members = component[0], set(component)
        paths, queue = {first: [first]}, [first]
        while queue and first not in edges[queue[0]]:             # breadth first, inside the component
            node = queue.pop(0)
            for succ in sorted(edges[node] & members):
                if succ not in paths:
                    paths[succ] = paths[node] + [succ]
                    queue.append(succ)
        lines.append(" -> ".join(paths[queue[0]] + [first]) + f"   (component: {', '.join(component)})")
    return "\n".join(lines)


def _module_edges(graph):
    return {module: set(graph.find_modules_directly_imported_by(module)) for module in graph.modules}


def _package_edges(graph):
    """The graph squashed to the subpackages and modules right under each top-level package
    (``server.fourier``, ``server.cli``, ``tools.rig``), without the edges inside one of them."""
    def squash(module):
        return ".".join(module.split(".")[:2])

    edges = {squash(module): set() for module in graph.modules}
    for module in graph.modules:
        for imported in graph.find_modules_directly_imported_by(module):
            if squash(imported) != squash(module):
                edges[squash(module)].add(squash(imported))
    return edges


def test_cycle_finder():
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a", "d"}, "d": set(), "e": {"e", "d"}, "f": {"g"}, "g": {"f"}}
    assert _cycles(edges) == [["a", "b", "c"], ["f", "g"]]
    assert _report([["a", "b", "c"]], edges).startswith("a -> b -> c -> a")


def test_no_import_cycle_between_modules(graph):
    edges = _module_edges(graph)
    assert len(edges) > 100, sorted(edges)                      # the whole of server and tools was read
    components = _cycles(edges)
    assert not components, "import cycles between modules:\n" + _report(components, edges)


def test_no_import_cycle_between_packages(graph):
    edges = _package_edges(graph)
    assert {"server.fourier", "server.cli", "tools.rig", "tools.bench"} <= set(edges)
    components = _cycles(edges)
    assert not components, "import cycles between packages:\n" + _report(components, edges)


def test_the_rig_front_imports_itself_relatively():
    """The wheel installs tools/rig as ``svbrdf_rig``: an import that names ``tools`` (or climbs out of the
    package) works in the source tree only."""
    bad = []
    for path in sorted((ROOT / "tools" / "rig").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                names = [("." * node.level) + (node.module or "")]
            else:
                continue
            bad += [f"{path.relative_to(ROOT)}:{node.lineno}: {name}" for name in names
                    if name.split(".")[0] == "tools" or name.startswith("..")]
    assert not bad, "\n".join(bad)
