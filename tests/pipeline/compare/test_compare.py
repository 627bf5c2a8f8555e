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


# -- frames both cover (issue 16, defect 5) ------------------------------------------------

SQUARE = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]])


def _sliding_cache(path, frames, offset=0.0):
    """A one-square mesh cache that slides 0.1 units a frame along x at ``frames``."""
    frames = np.asarray(frames, dtype=float)
    pts = SQUARE[None] + (0.1 * frames + offset)[:, None, None] * np.array([1.0, 0.0, 0.0])
    return usd.write_mesh_cache(path, "/sq/mesh", pts, np.array([[0, 1, 2, 3]]), frames)


def test_a_shorter_cache_is_compared_over_the_frames_both_cover(tmp_path, capsys):
    a = _sliding_cache(tmp_path / "a.usda", np.arange(1, 11))
    b = _sliding_cache(tmp_path / "b.usda", np.arange(1, 6))
    js = tmp_path / "cmp.json"
    # B's held frame 5 is not compared with A's frames 6 to 10: the coverage differs
    assert main(["compare", str(a), str(b), "--json", str(js)]) == 1
    captured = capsys.readouterr()
    assert "6-10" in captured.out and "6-10" in captured.err and "Traceback" not in captured.err
    data = json.loads(js.read_text())
    assert data["frames"] == [1.0, 2.0, 3.0, 4.0, 5.0] and data["passed"] is False
    assert data["only_in_a"] == [6.0, 7.0, 8.0, 9.0, 10.0] and data["only_in_b"] == []
    assert data["max_deviation"] < 1e-6      # the frames both cover agree
    # asked to compare the common frames: they agree, exit 0 (within a tolerance too)
    assert main(["compare", str(a), str(b), "--common-frames", "--tol", "1e-6",
                 "--json", str(js)]) == 0
    assert "6-10" in capsys.readouterr().out
    assert json.loads(js.read_text())["passed"] is True
    # the other way round names the same frames
    assert main(["compare", str(b), str(a)]) == 1
    assert "6-10" in capsys.readouterr().err


def test_samples_that_stop_before_the_range_ends_cover_only_their_frames(tmp_path, capsys):
    from pxr import Sdf

    a = _sliding_cache(tmp_path / "a.usda", np.arange(1, 11))
    b = _sliding_cache(tmp_path / "b.usda", np.arange(1, 8))
    layer = Sdf.Layer.FindOrOpen(str(b))
    layer.endTimeCode = 10.0          # the range claims frames the samples never reach
    layer.Save()
    assert list(usd.covered_frames(b)) == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]
    assert main(["compare", str(a), str(b)]) == 1
    assert "8-10" in capsys.readouterr().err


def test_caches_without_a_common_frame_are_refused(tmp_path, capsys):
    a = _sliding_cache(tmp_path / "a.usda", np.arange(1, 6))
    b = _sliding_cache(tmp_path / "b.usda", np.arange(20, 26))
    assert_refused(capsys, ["compare", a, b], names=["no frame in common", "1-5", "20-25"],
                   inputs=[a, b])


def test_an_output_is_compared_with_its_input_over_the_outputs_frames(tmp_path, capsys):
    from pxr import Sdf

    src = _sliding_cache(tmp_path / "anim.usda", np.arange(1, 21))
    frames = np.arange(5.0, 11.0)
    world = SQUARE[None] + (0.1 * frames)[:, None, None] * np.array([1.0, 0.0, 0.0])
    world[:, :, 1] += 0.01            # the "secondary motion": 0.01 up on frames 5 to 10
    out = usd.write_augmented_layer(tmp_path / "out.usda", src, {"/sq/mesh": world}, frames)
    layer = Sdf.Layer.FindOrOpen(str(out))
    layer.startTimeCode, layer.endTimeCode = 5.0, 10.0   # a layer of the shot's frames
    layer.Save()
    js = tmp_path / "cmp.json"
    for pair in ((src, out), (out, src)):
        assert main(["compare", *map(str, pair), "--json", str(js)]) == 0
        assert "input" in capsys.readouterr().out
        data = json.loads(js.read_text())
        assert data["frames"] == list(frames) and data["only_in_a"] == data["only_in_b"] == []
        assert data["max_deviation"] == pytest.approx(0.01, rel=1e-4)


# -- reports of one shot and config (issue 16, defect 12) ----------------------------------

@pytest.mark.parametrize("change,named", [
    (lambda r: r.update(shot="other"), "name"),
    (lambda r: r["provenance"].update(config_sha256="b" * 64), "config_sha256"),
    (lambda r: r.pop("provenance"), "config_sha256"),
    (lambda r: r.update(frames=[1.0, 2.0]), "frames"),
])
def test_reports_of_different_shots_or_configs_are_not_compared(tmp_path, capsys, change,
                                                                 named):
    ref = _report() | {"provenance": {"config_sha256": "a" * 64}}
    a = _write(tmp_path / "a.json", ref)
    assert main(["compare", "--report", str(a), str(a)]) == 0      # the same shot: agree
    assert "reports agree" in capsys.readouterr().out
    other = json.loads(json.dumps(ref))
    change(other)                  # the same numbers, but of another shot or config
    b = _write(tmp_path / "b.json", other)
    js = tmp_path / "r.json"
    assert main(["compare", "--report", str(a), str(b), "--json", str(js)]) == 1
    captured = capsys.readouterr()
    assert "reports agree" not in captured.out
    assert "not of the same shot and config" in captured.out
    assert named in captured.err and "Traceback" not in captured.err
    result = json.loads(js.read_text())
    assert result["passed"] is False and result["same_shot"] is False
    # numbers of different shots are not compared
    assert not any(r["metric"] in ("mean ms/frame", "max residual") for r in result["rows"])


@pytest.mark.parametrize("tol", ["nan", "-0.1", "inf"])
def test_a_nan_or_negative_tolerance_is_refused(tmp_path, capsys, caches, tol):
    """Issue 16 (9): ``--tol nan`` passed every comparison (NaN compares false)."""
    src, layer = caches
    js = tmp_path / "cmp.json"
    assert_refused(capsys, ["compare", src, layer, "--tol", tol, "--json", js],
                   names=["--tol"], inputs=[src, layer], absent=[js])


@pytest.mark.parametrize("ratio", ["nan", "-2", "inf"])
def test_a_nan_or_negative_ratio_is_refused(tmp_path, capsys, ratio):
    a = _write(tmp_path / "a.json", _report())
    b = _write(tmp_path / "b.json", _report())
    assert_refused(capsys, ["compare", "--report", a, b, "--ratio", ratio],
                   names=["--ratio"], inputs=[a, b])


def test_the_library_refuses_nan_bounds_too():
    from pipeline.compare.caches import CacheComparison
    from pipeline.compare.reports import compare_reports
    from pipeline.errors import InputError

    with pytest.raises(InputError, match="finite"):
        CacheComparison("a", "b", np.arange(3.0)).as_dict(float("nan"))
    with pytest.raises(InputError, match="finite"):
        compare_reports("a.json", "b.json", ratio=float("nan"))



@pytest.mark.parametrize("option", ["--json", "--plot"])
def test_a_named_pipe_at_the_json_or_plot_path_is_refused(tmp_path, capsys, option):
    """Second probe of issue 16: the pipe was replaced by a regular file, exit 0."""
    import os

    from tests.conftest import assert_refused
    from tests.pipeline.batch.helpers import demo_cache

    cache = demo_cache(tmp_path)
    fifo = tmp_path / ("c.json" if option == "--json" else "c.png")
    os.mkfifo(fifo)
    assert_refused(capsys, ["compare", cache, cache, option, fifo],
                   names=[str(fifo), "named pipe"], inputs=[cache])
    assert fifo.is_fifo()
