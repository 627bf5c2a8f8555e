"""The contracts in ``docs/`` cover what the code accepts and writes.

- every key the shot-config loader accepts (read from ``pipeline/config/shot.py`` and ``pipeline/config/material.py`` itself: the
  key lists its readers check and the choices they allow) has a row in
  ``docs/config.md``, under its section, with the loader's default;
- every key of a real report (a few small, fast runs) is in ``docs/report.md``;
- every command, argument and option of ``pipeline.cli.build_parser()`` is in
  ``docs/cli.md`` with its default, and every exit code with its exception.
"""

from __future__ import annotations

import argparse
import ast
import re
from pathlib import Path

import pytest

from pipeline import cli
from pipeline.config import shot as config
from pipeline.errors import MissingUsd, SecondaryError
from tests.conftest import REPO, assets_dir

DOCS = REPO / "docs"
CONFIG_PY = Path(config.__file__)
#: the modules whose readers make up the shot config
CONFIG_SOURCES = (CONFIG_PY, CONFIG_PY.with_name("material.py"), CONFIG_PY.with_name("contact.py"),
                  CONFIG_PY.with_name("subspace.py"))

#: docs/config.md heading -> the reader whose keys its first table lists
CONFIG_SECTIONS = {
    "Top-level keys": "ShotConfig",
    "Character keys": "CharacterConfig",
    "material": "MaterialConfig",
    "sim_mesh": "SimMeshConfig",
    "damping": "damping",
    "handles": "HandleConfig",
    "subspace": "SubspaceConfig",
    "solver": "SolverConfig",
    "regions": "RegionConfig",
    "region material": "material",
    "contact": "ContactConfig",
    "ground": "ground",
}

#: defaults that are derived, not constants (documented in words)
DERIVED_DEFAULTS = {("ShotConfig", "name")}


# ------------------------------------------------------------------ markdown helpers


def _sections(text: str) -> dict:
    """Heading text (without '#' and backticks) -> the body up to the next heading."""
    out, name, body = {}, "", []
    in_code = False
    for line in text.splitlines():
        if line.startswith("```"):
            in_code = not in_code
        if not in_code and re.match(r"#{1,6} ", line):
            out[name] = "\n".join(body)
            name, body = line.lstrip("#").strip().replace("`", ""), []
        else:
            body.append(line)
    out[name] = "\n".join(body)
    return out


def _cells(line: str) -> list:
    # split on '|' not escaped as '\|'
    return [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]


def _tables(body: str) -> list:
    """Each table of a section as (header cells, list of row cells)."""
    tables, current = [], None
    for line in body.splitlines():
        if line.startswith("|"):
            cells = _cells(line)
            if current is None:
                current = (cells, [])
                tables.append(current)
            elif not all(set(c) <= set("-: ") for c in cells):
                current[1].append(cells)
        else:
            current = None
    return tables


def _row_names(first_cell: str) -> list:
    """`--frames FIRST:LAST`, `-q`, `--quiet` -> ['--frames', '-q', '--quiet']."""
    return [t.split()[0] for t in re.findall(r"`([^`]+)`", first_cell) if t.split()]


def _keyed_rows(header, rows) -> dict:
    return {name: dict(zip(header, cells)) for cells in rows for name in _row_names(cells[0])}


def _first_code(cell: str):
    m = re.search(r"`([^`]+)`", cell)
    return m.group(1) if m else None


def _same_value(doc: str | None, value) -> bool:
    if doc is None:
        return False
    if isinstance(value, bool):
        return doc == ("true" if value else "false")
    if isinstance(value, (int, float)):
        try:
            return abs(float(doc) - float(value)) <= 1e-12 * max(1.0, abs(float(value)))
        except ValueError:
            return False
    return doc == str(value)


# ------------------------------------------------------------------ the config loader


def _class_constants(tree) -> dict:
    """Class name -> {constant name: tuple value} for tuple literals in class bodies."""
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            consts = {}
            for stmt in node.body:
                if (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
                        and isinstance(stmt.targets[0], ast.Name)
                        and isinstance(stmt.value, ast.Tuple)):
                    consts[stmt.targets[0].id] = ast.literal_eval(stmt.value)
            out[node.name] = consts
    return out


def _resolve(node, cls_name, consts):
    """A tuple literal, ``cls.NAME``, ``Class.NAME`` or a module constant."""
    if isinstance(node, ast.Tuple):
        return ast.literal_eval(node)
    if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name):
        owner = cls_name if node.value.id == "cls" else node.value.id
        return consts[owner][node.attr]
    if isinstance(node, ast.Name):
        return tuple(getattr(config, node.id))
    raise AssertionError(f"config.py: cannot read the key list {ast.dump(node)}")


def loader_keys() -> tuple[dict, dict]:
    """What ``pipeline/config/shot.py`` and ``pipeline/config/material.py`` accepts, read from its source.

    Returns (section -> accepted keys, key -> allowed string choices). A section is the
    reader class (``cls.KEYS``) or, for a key list written inline on a sub-reader
    (``dr = r.sub("damping")``), the key it reads.
    """
    trees = [ast.parse(p.read_text()) for p in CONFIG_SOURCES]
    consts = {}
    for tree in trees:
        consts |= _class_constants(tree)
    sections, choices = {}, {}
    for cls in (n for tree in trees for n in ast.walk(tree) if isinstance(n, ast.ClassDef)):
        for fn in (n for n in ast.walk(cls) if isinstance(n, ast.FunctionDef)):
            subs = {}
            for node in ast.walk(fn):
                if (isinstance(node, ast.Assign) and isinstance(node.value, ast.Call)
                        and isinstance(node.value.func, ast.Attribute)
                        and node.value.func.attr == "sub"):
                    subs[node.targets[0].id] = node.value.args[0].value
            for node in ast.walk(fn):
                if not (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)):
                    continue
                if node.func.attr == "check_keys":
                    arg = node.args[0]
                    keys = _resolve(arg, cls.name, consts)
                    section = cls.name if not isinstance(arg, ast.Tuple) else \
                        subs[node.func.value.id]
                    sections.setdefault(section, set()).update(keys)
                elif node.func.attr == "string":
                    ch = node.args[2] if len(node.args) > 2 else next(
                        (k.value for k in node.keywords if k.arg == "choices"), None)
                    if ch is not None:
                        choices[node.args[0].value] = _resolve(ch, cls.name, consts)
    # the top level is read by shot_from_dict with ShotConfig.KEYS
    for node in (n for tree in trees for n in ast.walk(tree)):
        if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                and node.func.attr == "check_keys" and isinstance(node.args[0], ast.Attribute)
                and isinstance(node.args[0].value, ast.Name) and node.args[0].value.id != "cls"):
            owner = node.args[0].value.id
            sections.setdefault(owner, set()).update(consts[owner][node.args[0].attr])
    return sections, choices


def effective_defaults() -> dict:
    """Section -> {key: default} as the loader resolves an empty config."""
    shot = config.shot_from_dict({"input": "in.usd", "output": "out.usdc", "solver": {},
                                  "defaults": {"subspace": {}, "sim_mesh": {}}})
    d = shot.defaults
    usd = d.material.over(config.DEFAULT_MATERIAL)
    cloth = config.MaterialConfig(model="mass_spring").over(config.DEFAULT_MATERIAL)
    material = {k: getattr(usd, k) if getattr(usd, k) is not None else getattr(cloth, k)
                for k in config.MaterialConfig.KEYS}
    return {"ShotConfig": vars(shot), "CharacterConfig": vars(d), "MaterialConfig": material,
            "SimMeshConfig": vars(d.sim_mesh), "SubspaceConfig": vars(d.subspace),
            "SolverConfig": vars(shot.solver), "HandleConfig": {}, "RegionConfig": {},
            "ContactConfig": {"colliders": (), "self": False}, "ground": {"height": 0.0},
            "material": {},
            "damping": dict(zip(("mass", "stiffness"), d.damping))}


@pytest.fixture(scope="module")
def config_doc():
    return _sections((DOCS / "config.md").read_text())


def test_every_config_section_of_the_loader_has_a_section_in_the_docs():
    sections, _ = loader_keys()
    assert set(sections) == set(CONFIG_SECTIONS.values()), (
        "pipeline/config/ reads key lists that docs/config.md (and CONFIG_SECTIONS here) "
        f"do not cover: {sorted(set(sections) ^ set(CONFIG_SECTIONS.values()))}")


@pytest.mark.parametrize("heading", sorted(CONFIG_SECTIONS))
def test_every_accepted_config_key_is_documented_with_its_default(config_doc, heading):
    section = CONFIG_SECTIONS[heading]
    accepted = loader_keys()[0][section]
    assert heading in config_doc, f"docs/config.md has no section '{heading}'"
    tables = _tables(config_doc[heading])
    assert tables, f"docs/config.md: section '{heading}' has no table"
    header, rows = tables[0]
    documented = _keyed_rows(header, rows)
    missing = accepted - set(documented)
    extra = set(documented) - accepted
    assert not missing, f"docs/config.md '{heading}': keys the loader accepts are missing: {sorted(missing)}"
    assert not extra, f"docs/config.md '{heading}': documents keys the loader refuses: {sorted(extra)}"
    assert "default" in header, f"docs/config.md '{heading}': the table has no default column"
    for key, value in effective_defaults()[section].items():
        if key not in accepted or (section, key) in DERIVED_DEFAULTS:
            continue
        if value is None or not isinstance(value, (bool, int, float, str)):
            continue  # no default, or one described in words (a mapping, a convention)
        doc = _first_code(documented[key]["default"])
        assert _same_value(doc, value), (
            f"docs/config.md '{heading}': '{key}' has default {doc!r}, the loader {value!r}")


def test_every_config_choice_is_documented():
    text = (DOCS / "config.md").read_text()
    _, choices = loader_keys()
    assert {"model", "type", "rig", "rest_shape", "linear_solver"} <= set(choices)
    for key, values in choices.items():
        for v in values:
            assert f"`{v}`" in text, f"docs/config.md: '{key}: {v}' is accepted but not documented"


# ------------------------------------------------------------------ the report


def _report_runs(tmp_path) -> list:
    from pipeline.demo.shot import build_demo_cache
    from pipeline.shot.run import run_shot

    cache = tmp_path / "anim.usdc"
    prim = build_demo_cache(cache)
    base = {"input": str(cache), "frames": [1, 3]}
    runs = [
        {"output": str(tmp_path / "sim.usdc"),
         "characters": [{"prim": prim, "sim_mesh": {"type": "voxel", "resolution": 3}}]},
        {"output": str(tmp_path / "off.usdc"), "characters": [{"prim": prim, "enabled": False}]},
    ]
    reports = [run_shot(config.shot_from_dict(base | r)) for r in runs]
    sphere = assets_dir() / "complementary-dynamics-cpp" / "sphere" / "sphere.json"
    if sphere.exists():
        reports.append(run_shot(config.shot_from_dict(
            {"input": str(sphere), "output": str(tmp_path / "ref.usdc"), "frames": [0, 1]})))
    return reports


def _keys(data, parent="", out=None) -> set:
    """(parent key, key) of every mapping key; prim paths (``/Root/Body``) are not keys."""
    out = set() if out is None else out
    if isinstance(data, dict):
        for k, v in data.items():
            if k.startswith("/"):
                _keys(v, parent, out)
            else:
                out.add((parent, k))
                _keys(v, k, out)
    elif isinstance(data, list):
        for v in data:
            _keys(v, parent, out)
    return out


def test_every_key_of_a_real_report_is_documented(tmp_path):
    text = (DOCS / "report.md").read_text()
    rows = set()
    for body in _sections(text).values():
        for header, table in _tables(body):
            rows |= set(_keyed_rows(header, table))
    seen = set()
    for rep in _report_runs(tmp_path):
        seen |= _keys(rep)
    assert ("characters", "enabled") in seen and ("", "up_axis") in seen
    # keys of the report, a character and the solver settings each have a row; the
    # fields inside a small mapping (sim_mesh, material, versions) are named in its row
    tabled = {"", "characters", "solver", "newton"}
    missing = sorted(f"{p}.{k}" if p else k for p, k in seen
                     if (k not in rows if p in tabled else f"`{k}`" not in text))
    assert not missing, f"docs/report.md does not describe report keys {missing}"


# ------------------------------------------------------------------ the command line


def _subcommands(parser) -> dict:
    (action,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    return dict(action.choices)


def _check_actions(parser, body: str, where: str) -> None:
    documented = {}
    for header, rows in _tables(body):
        documented |= _keyed_rows(header, rows)
    for a in parser._actions:
        if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        names = a.option_strings or [a.dest]
        for name in names:
            assert name in documented, f"docs/cli.md '{where}': '{name}' is not documented"
        row = documented[names[0]]
        for c in a.choices or ():
            assert c in row[next(iter(row))], f"docs/cli.md '{where}': choice '{c}' of {names[0]}"
        if a.default not in (None, False, argparse.SUPPRESS):
            cell = next((v for h, v in row.items() if h == "default"), None)
            assert cell is not None and _same_value(_first_code(cell), a.default), (
                f"docs/cli.md '{where}': {names[0]} has default {cell!r}, the parser {a.default!r}")


def test_every_command_and_option_is_documented():
    text = (DOCS / "cli.md").read_text()
    sections = _sections(text)
    parser = cli.build_parser()
    commands = _subcommands(parser)
    headed = {h.split()[1] for h in sections if h.startswith("secondary ")}
    assert headed == set(commands), (
        f"docs/cli.md documents commands {sorted(headed)}, the parser has {sorted(commands)}")
    _check_actions(parser, sections["Command-line reference"], "secondary")
    for name, sub in commands.items():
        _check_actions(sub, sections[f"secondary {name}"], f"secondary {name}")


#: top-level names of the optional dependencies a pipeline module may import at its top
#: (the extras of pyproject.toml); any other missing module is a broken import
OPTIONAL_DEPENDENCIES = ("numba", "PIL", "imageio_ffmpeg", "matplotlib", "dask",
                         "distributed", "wildmeshing", "sksparse")


def _import_pipeline() -> None:
    """Import every module of ``pipeline`` so that every exception class is defined."""
    import importlib
    import pkgutil

    import pipeline

    for m in pkgutil.walk_packages(pipeline.__path__, "pipeline."):
        try:
            importlib.import_module(m.name)
        except ModuleNotFoundError as err:  # an optional dependency that is not installed
            if (err.name or "").split(".")[0] not in OPTIONAL_DEPENDENCIES:
                raise
        except MissingUsd:  # pxr (the usd extra): pipeline.usd says so on import
            pass


def test_every_exit_code_is_documented():
    (header, rows), = _tables(_sections((DOCS / "cli.md").read_text())["Exit codes"])
    by_code = {_first_code(r[0]): " ".join(r) for r in rows}
    _import_pipeline()
    todo, errors = [SecondaryError], []
    while todo:
        cls = todo.pop()
        todo += cls.__subclasses__()
        errors.append(cls)
    assert "0" in by_code
    for cls in (e for e in errors[1:] if not e.__name__.startswith("_")):
        row = by_code.get(str(cls.exit_code), "")
        assert cls.__name__ in row, f"docs/cli.md: exit code {cls.exit_code} ({cls.__name__})"


# ------------------------------------------------------------------ sim mesh files


def test_every_tet_mesh_file_format_is_documented():
    from pipeline.simmesh.tetfile import TET_MESH_FORMATS

    text = _sections((DOCS / "config.md").read_text())["sim_mesh"]
    for ext in TET_MESH_FORMATS:
        assert f"`{ext}`" in text, f"docs/config.md 'sim_mesh': {ext} files are read, not documented"


# ------------------------------------------------------------------ the module layout

#: docs/architecture.md heading -> the folder its module table lists
LAYOUT_TABLES = {f"{p}/": p for p in (
    "pipeline", "pipeline/config", "pipeline/shot", "pipeline/physics", "pipeline/output",
    "pipeline/files", "pipeline/reference", "pipeline/bench", "pipeline/compare",
    "pipeline/demo", "pipeline/usd", "pipeline/simmesh", "secondary")}
#: folders whose every module the page names
LAYOUT_FOLDERS = tuple(LAYOUT_TABLES.values()) + (
    "pipeline/preview", "pipeline/batch", "secondary/mesh", "secondary/materials", "rigs")
# (secondary/subspace/ is being built: the page describes it as a whole)


def _modules_in(folder: Path) -> set:
    return {p.name for p in folder.glob("*.py") if p.name != "__init__.py"} | {
        p.name + "/" for p in folder.iterdir() if (p / "__init__.py").exists()}


def test_architecture_names_the_modules_that_exist_and_only_those():
    text = (DOCS / "architecture.md").read_text()
    sections = _sections(text)
    for heading, folder in LAYOUT_TABLES.items():
        (header, rows), *_ = _tables(sections[heading])
        for cells in rows:
            if "coming" in " ".join(cells):
                continue
            for name in re.findall(r"`([^`]+)`", cells[0]):
                assert (REPO / folder / name).exists(), (
                    f"docs/architecture.md '{heading}': {name} does not exist (mark it coming)")
    for folder in LAYOUT_FOLDERS:
        for name in sorted(_modules_in(REPO / folder)):
            assert f"`{name}`" in text, f"docs/architecture.md does not name {folder}/{name}"
