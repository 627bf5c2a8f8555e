"""``secondary compare``: per-mesh tables and ``--json`` for caches, and ``--report`` for two
reports (frames, convergence, residuals, iterations and timings within a ratio)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from pipeline import usd
from pipeline.cli import main
from tests.conftest import assert_refused, sha256
from tests.pipeline.inputs import DEMO_PRIM, write_demo

OFFSET = 0.25  # stage units: how far the second cache's mesh is moved at frame 10


@pytest.fixture(scope="module")
def caches(tmp_path_factory):
    d = tmp_path_factory.mktemp("compare")
    src = write_demo(d / "anim.usdc")
    (ch,), _ = usd.read_characters(src, prims=[DEMO_PRIM])
    world = ch.primary_points.copy()
    world[9] += [0.0, OFFSET, 0.0]  # frame 10
    layer = d / "moved.usda"
    usd.write_augmented_layer(layer, src, {DEMO_PRIM: usd.world_to_local(world,
                                                                         ch.mesh_to_world)},
                              ch.frames)
    return src, layer


def test_caches_give_a_table_per_mesh_and_json(tmp_path, capsys, caches):
    src, layer = caches
    digests = sha256(src), sha256(layer)
    js = tmp_path / "cmp.json"
    assert main(["compare", str(src), str(layer), "--json", str(js)]) == 0
    out = capsys.readouterr().out
    header = next(line for line in out.splitlines() if "points" in line)
    assert header.split() == ["prim", "points", "max", "frame", "of", "size", "mean", "rms"]
    row = next(line for line in out.splitlines() if line.strip().startswith(DEMO_PRIM))
    cells = row.split()
    assert cells[1] == "2852" and float(cells[2]) == pytest.approx(OFFSET, rel=1e-5)
    assert cells[3] == "10"
    data = json.loads(js.read_text())
    (p,) = data["prims"]
    assert p["prim"] == DEMO_PRIM and p["frame"] == 10.0 and data["passed"] is True
    dev = np.array(p["deviation"])
    assert len(dev) == len(data["frames"]) == 48
    assert dev[9] == pytest.approx(OFFSET, rel=1e-5) and np.all(np.delete(dev, 9) < 1e-6)
    assert p["mean"] == pytest.approx(dev.mean()) and p["rms"] == pytest.approx(
        np.sqrt(np.mean(dev ** 2)))
    assert (sha256(src), sha256(layer)) == digests
    # above the tolerance: exit 1, and the JSON says so
    assert main(["compare", str(src), str(layer), "--tol", "0.1", "--json", str(js)]) == 1
    assert json.loads(js.read_text())["passed"] is False


def _report(prims=(DEMO_PRIM,)):
    c = {"ms_per_frame": [10.0, 12.0, 11.0], "newton_iterations": [3, 4, 3],
         "constraint_residual": [1e-15, 2e-15, 1e-15], "converged": [True, True, True],
         "secondary_displacement": [0.01, 0.02, 0.015], "warnings": []}
    return {"shot": "s", "frames": [1.0, 3.0],
            "characters": [dict(c, prim=p) for p in prims]}


def _write(path, data):
    path.write_text(json.dumps(data))
    return path


@pytest.mark.parametrize("change,metric", [
    (None, None),
    (lambda c: c.update(ms_per_frame=[15.0, 18.0, 16.0]), None),    # slower within 2x
    (lambda c: c.update(ms_per_frame=[1.0, 1.0, 1.0]), None),       # faster: never fails
    (lambda c: c.update(constraint_residual=[1e-13] * 3), None),    # round-off: not a change
    (lambda c: c.update(ms_per_frame=[30.0, 30.0, 30.0]), "mean ms/frame"),
    (lambda c: c.update(newton_iterations=[9, 9, 9]), "mean iterations"),
    (lambda c: c.update(converged=[True, False, True]), "unconverged frames"),
    (lambda c: c.update(constraint_residual=[1e-6] * 3), "max residual"),
    (lambda c: c.update(ms_per_frame=[1.0, 1.0]), "frames simulated"),
])
def test_reports_within_the_ratio_agree_and_regressions_exit_1(tmp_path, capsys, change, metric):
    a = _write(tmp_path / "a.json", _report())
    data = _report()
    if change:
        change(data["characters"][0])
    b = _write(tmp_path / "b.json", data)
    js = tmp_path / "r.json"
    rc = main(["compare", "--report", str(a), str(b), "--json", str(js)])
    captured = capsys.readouterr()
    result = json.loads(js.read_text())
    if metric is None:
        assert rc == 0, captured.out + captured.err
        assert result["passed"] is True and "reports agree" in captured.out
    else:
        assert rc == 1
        assert metric in captured.err and DEMO_PRIM in captured.err
        assert result["failures"] and metric in result["failures"][0]
        assert any(r["metric"] == metric and not r["ok"] for r in result["rows"])


def test_reports_of_other_frames_or_characters_differ(tmp_path, capsys):
    a = _write(tmp_path / "a.json", _report())
    other = _report(prims=(DEMO_PRIM, "/Demo/hat"))
    other["frames"] = [1.0, 4.0]
    b = _write(tmp_path / "b.json", other)
    assert main(["compare", "--report", str(a), str(b)]) == 1
    err = capsys.readouterr().err
    assert "frames" in err and "/Demo/hat" in err
    # a looser ratio does not excuse a different frame range
    assert main(["compare", "--report", str(a), str(b), "--ratio", "100"]) == 1


@pytest.mark.parametrize("case", ["not json", "not a report", "missing", "tol", "ratio"])
def test_bad_report_comparisons_exit_2(tmp_path, capsys, case):
    a = _write(tmp_path / "a.json", _report())
    b = tmp_path / "b.json"
    argv = ["compare", "--report", a, b]
    names = [str(b)]
    if case == "not json":
        b.write_text("{not json")
    elif case == "not a report":
        _write(b, {"shot": "s"})
        names.append("characters")
    elif case == "missing":
        names.append("not found")
    elif case == "tol":
        _write(b, _report())
        argv += ["--tol", "0.1"]
        names = ["--tol"]
    else:
        _write(b, _report())
        argv += ["--ratio", "0.5"]
        names = ["--ratio"]
    assert_refused(capsys, argv, names=names, inputs=[a])
