"""The house rules of the code, checked on its import graph (docs/architecture.md).

- no import cycle between the project's modules (imports inside functions count too:
  a cycle hidden in a function is still a cycle);
- ``rigs`` and ``secondary`` never import ``pipeline``; ``secondary`` never imports
  ``rigs``; both use numpy and scipy only (no pxr, yaml or trimesh);
- ``pxr`` is imported only under ``pipeline/usd/`` in the project, and never by the
  benchmarks (tests may import it to build their stages: OpenUSD's own tests do);
- the top of ``pipeline/`` holds the entry points alone (the command line, the
  in-process API, errors, progress; at most 12 modules), every other module in a
  subpackage named after its job;
- no module over 500 lines;
- ``tests/`` mirrors the packages: every test folder is a package's (or the stability
  suite), the tests' imports join the graph (no cycle through a test either), and
  benchmarks never import tests.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

from tests.conftest import REPO

PACKAGES = ("secondary", "rigs", "pipeline")
#: the longest a module may be
MAX_MODULE_LINES = 500
#: what may stand directly in pipeline/: the entry points
PIPELINE_TOP = {"__init__.py", "api.py", "cli.py", "errors.py", "progress.py"}
#: the most modules directly in pipeline/
MAX_PIPELINE_TOP = 12
#: test folders that mirror no package
TEST_SUITES = {"stability"}


def _modules(packages=PACKAGES) -> dict[str, Path]:
    out = {}
    for pkg in packages:
        for path in sorted((REPO / pkg).rglob("*.py")):
            parts = path.relative_to(REPO).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


MODULES = _modules()
TESTS = _modules(("tests",))


def _is_package(name: str) -> bool:
    return (MODULES.get(name) or TESTS[name]).name == "__init__.py"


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
TEST_GRAPH = {name: _imports(name, path) for name, path in TESTS.items()}


def _internal(targets, modules=None) -> set[str]:
    """The project's modules among ``targets`` (a submodule import resolves to itself)."""
    modules = MODULES if modules is None else modules
    out = set()
    for t in targets:
        while t and t not in modules:
            t = t.rpartition(".")[0]
        if t:
            out.add(t)
    return out


def _cycles(graph=None) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    graph = GRAPH if graph is None else graph
    edges = {m: sorted(_internal(graph[m], graph) - {m}) for m in graph}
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

    for v in graph:
        if v not in index:
            visit(v)
    return comps


def test_the_graph_sees_the_packages():
    assert "secondary.solver" in MODULES and "pipeline.cli" in MODULES
    assert any(t.startswith("secondary") for t in GRAPH["pipeline.shot.simulate"])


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


def test_no_import_cycle_through_the_tests():
    assert _cycles(GRAPH | TEST_GRAPH) == []


def test_the_top_of_pipeline_holds_the_entry_points_alone():
    top = {p.name for p in (REPO / "pipeline").glob("*.py")}
    assert top <= PIPELINE_TOP, f"pipeline/ modules that belong in a subpackage: {top - PIPELINE_TOP}"
    assert len(top) <= MAX_PIPELINE_TOP


def test_every_pipeline_subpackage_is_a_package_with_its_job_said():
    for d in sorted(p for p in (REPO / "pipeline").iterdir()
                    if p.is_dir() and p.name != "__pycache__"):
        init = d / "__init__.py"
        assert init.is_file(), f"pipeline/{d.name}/ has no __init__.py"
        assert ast.get_docstring(ast.parse(init.read_text())), (
            f"pipeline/{d.name}/__init__.py: say in its docstring what the package does")


def test_tests_mirror_the_packages():
    strays = []
    for init in sorted((REPO / "tests").rglob("__init__.py")):
        rel = init.parent.relative_to(REPO / "tests")
        if not rel.parts or rel.parts[0] in TEST_SUITES:
            continue
        if not (REPO / rel).is_dir():
            strays.append(str(rel))
    assert strays == [], f"test folders that mirror no package: {strays}"


def test_benchmarks_never_import_tests():
    offenders = []
    for path in sorted((REPO / "bench").rglob("*.py")):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split(".")[0] == "tests" for n in names):
                offenders.append(str(path.relative_to(REPO)))
    assert offenders == []


#: clocks that time code; speed belongs in bench/, never in a test's assertion
TIMING_CLOCKS = ("perf_counter", "process_time", "thread_time")


def test_tests_time_nothing():
    """Speed is measured by bench/ (a loaded machine fails timed assertions): no test
    reads a timing clock. Waiting for a process with a timeout (time.monotonic) is no
    measurement and stays allowed."""
    offenders = []
    for name, path in sorted(TESTS.items()):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and node.attr in TIMING_CLOCKS:
                offenders.append(f"{path.relative_to(REPO)}:{node.lineno}")
            elif isinstance(node, ast.ImportFrom) and node.module == "time" and any(
                    a.name in TIMING_CLOCKS for a in node.names):
                offenders.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert offenders == []
