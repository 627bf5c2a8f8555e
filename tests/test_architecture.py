"""The house rules of the code, checked on its import graph (docs/architecture.md).

- no import cycle between the project's modules (imports inside functions count too:
  a cycle hidden in a function is still a cycle);
- ``rigs`` and ``secondary`` never import ``pipeline``; ``secondary`` never imports
  ``rigs``; both use numpy and scipy only (no pxr, yaml or trimesh);
- ``pxr`` is imported only under ``pipeline/usd/`` (benchmarks and tests call the
  project's functions);
- no module much over 500 lines.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.conftest import REPO

PACKAGES = ("secondary", "rigs", "pipeline")
#: a module may grow a little past the ~500 lines the house aims for, not far past
MAX_MODULE_LINES = 600


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in PACKAGES:
        for path in sorted((REPO / pkg).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _imports(name: str, path: Path) -> set[str]:
    """Every module name ``path`` imports (absolute, resolved; any depth in the file)."""
    tree = ast.parse(path.read_text(), filename=str(path))
    here = name if _is_package(name) else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")
                base = base[: len(base) - (node.level - 1)]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module
            out.add(mod)
            for alias in node.names:  # ``from pkg import submodule``
                if f"{mod}.{alias.name}" in MODULES:
                    out.add(f"{mod}.{alias.name}")
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _internal(targets) -> set[str]:
    """The project's modules among ``targets`` (a submodule import resolves to itself)."""
    out = set()
    for t in targets:
        while t and t not in MODULES:
            t = t.rpartition(".")[0]
        if t:
            out.add(t)
    return out


def _cycles() -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    edges = {m: sorted(_internal(GRAPH[m]) - {m}) for m in MODULES}
    index, low, stack, on, comps = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                comps.append(sorted(comp))

    for v in MODULES:
        if v not in index:
            visit(v)
    return comps


def test_the_graph_sees_the_packages():
    assert "secondary.solver" in MODULES and "pipeline.cli" in MODULES
    assert any(t.startswith("secondary") for t in GRAPH["pipeline.simulate"])


def test_no_import_cycle():
    # a package's __init__ re-exporting its modules is not a cycle unless a module
    # imports the package back
    assert _cycles() == []


@pytest.mark.parametrize("pkg", ["secondary", "rigs"])
def test_lower_floors_import_only_numpy_and_scipy(pkg):
    allowed_internal = {"secondary": ("secondary",), "rigs": ("rigs", "secondary")}[pkg]
    bad = {}
    for name, targets in GRAPH.items():
        if name.split(".")[0] != pkg:
            continue
        for t in targets:
            top = t.split(".")[0]
            if top in PACKAGES and top not in allowed_internal:
                bad.setdefault(name, []).append(t)
            if top in ("pxr", "yaml", "trimesh", "meshio"):
                bad.setdefault(name, []).append(t)
    assert bad == {}


def test_pxr_only_under_pipeline_usd():
    offenders = [name for name, targets in GRAPH.items()
                 if any(t.split(".")[0] == "pxr" for t in targets)
                 and not name.startswith("pipeline.usd")]
    assert offenders == []


def test_benchmarks_do_not_import_pxr():
    offenders = []
    for path in sorted((REPO / "bench").rglob("*.py")):
        targets = set()
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.module:
                targets.add(node.module)
        if any(t.split(".")[0] == "pxr" for t in targets):
            offenders.append(path.name)
    assert offenders == []


def test_modules_stay_small():
    long = {name: n for name, path in MODULES.items()
            if (n := len(path.read_text().splitlines())) > MAX_MODULE_LINES}
    assert long == {}
