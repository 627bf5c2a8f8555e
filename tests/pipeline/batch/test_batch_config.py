"""The batch file (pipeline.batch.config): validated like a shot config, ``common``
merged deeply under each shot, shots from files and globs; ``secondary check BATCH``."""

from __future__ import annotations

import pytest

from pipeline.batch import load_batch, merge_common
from pipeline.batch.config import load_batch_shot
from pipeline.cli import main
from pipeline.errors import InputError

from .helpers import demo_cache, shot_data, write_yaml


def test_merge_common_is_deep_and_lists_are_replaced():
    common = {"solver": {"tolerance": 1e-6, "max_iterations": 20},
              "defaults": {"material": {"model": "neohookean", "youngs_modulus": 2e4}},
              "frames": [1, 10], "characters": [{"prim": "/A"}]}
    shot = {"solver": {"tolerance": 1e-5}, "defaults": {"material": {"youngs_modulus": 5e4}},
            "characters": [{"prim": "/B"}]}
    m = merge_common(common, shot)
    assert m["solver"] == {"tolerance": 1e-5, "max_iterations": 20}
    assert m["defaults"]["material"] == {"model": "neohookean", "youngs_modulus": 5e4}
    assert m["characters"] == [{"prim": "/B"}] and m["frames"] == [1, 10]
    assert common["solver"]["tolerance"] == 1e-6  # not modified


def test_a_shots_dial_replaces_what_common_says_the_other_way():
    """A shot's jiggle over common's youngs_modulus (and damping_ratio over damping, and
    back) is a choice, as over defaults, not a conflict; the shot validates."""
    from pipeline.config.shot import shot_from_dict

    common = {"defaults": {"material": {"model": "arap", "youngs_modulus": 2e4,
                                        "density": 900}, "damping": {"mass": 1.0}}}
    shot = {"input": "x.usd", "output": "y.usdc",
            "defaults": {"material": {"jiggle": 3.0, "damping_ratio": 0.1}}}
    m = merge_common(common, shot)
    assert m["defaults"] == {"material": {"model": "arap", "density": 900, "jiggle": 3.0,
                                          "damping_ratio": 0.1}}
    d = shot_from_dict(m).defaults
    assert d.material.jiggle == 3.0 and d.material.youngs_modulus is None
    assert d.damping == (0.0, 0.0)
    back = merge_common(m, {"defaults": {"material": {"youngs_modulus": 1e5},
                                         "damping": 2.0}})
    assert back["defaults"]["material"] == {"model": "arap", "density": 900,
                                            "youngs_modulus": 1e5}
    assert back["defaults"]["damping"] == 2.0


def _files(d, names):
    for n in names:
        write_yaml(d / n, {"input": "x.usd", "output": f"{n}.usdc"})


def test_shots_from_files_and_globs_in_order_each_once(tmp_path):
    _files(tmp_path, ["sh010.yaml", "seq/sh020.yaml", "seq/sh030.yaml"])
    b = write_yaml(tmp_path / "night.yaml",
                   {"shots": ["sh010.yaml", "seq/*.yaml", "seq/sh020.yaml"],
                    "checkpoint_every": 12, "preview": True})
    batch = load_batch(b)
    assert [batch.label(p) for p in batch.shots] == ["sh010.yaml", "seq/sh020.yaml",
                                                     "seq/sh030.yaml"]
    assert batch.checkpoint_every == 12 and batch.preview


@pytest.mark.parametrize("data, key, text", [
    ({"shots": ["a.yaml"], "comon": {}}, "comon", "did you mean 'common'"),
    ({"shot": ["a.yaml"]}, "shot", "did you mean 'shots'"),
    ({"shots": []}, "shots", "expected a list"),
    ({"shots": ["missing.yaml"]}, "shots[0]", "not found"),
    ({"shots": ["none/*.yaml"]}, "shots[0]", "matches no file"),
    ({"shots": ["a.yaml"], "checkpoint_every": 0}, "checkpoint_every", "at least 1"),
    ({"shots": ["a.yaml"], "preview": "yes"}, "preview", "true or false"),
    ({"shots": ["a.yaml"], "common": {"solver": {"tolerence": 1}}}, "common.solver.tolerence",
     "did you mean 'tolerance'"),
    ({"shots": ["a.yaml"], "common": {"defualts": {}}}, "common.defualts",
     "did you mean 'defaults'"),
    ({"shots": ["a.yaml"], "common": {"output": "x.usdc"}}, "common.output", "each shot"),
])
def test_a_bad_batch_file_names_the_key(tmp_path, data, key, text):
    _files(tmp_path, ["a.yaml"])
    b = write_yaml(tmp_path / "b.yaml", data)
    with pytest.raises(InputError) as e:
        load_batch(b)
    assert e.value.key == key and text in e.value.message and e.value.path == str(b)


def test_common_paths_resolve_against_the_batch_file(tmp_path):
    write_yaml(tmp_path / "shots" / "a.yaml", {"input": "x.usd", "output": "a.usdc"})
    b = write_yaml(tmp_path / "b.yaml", {
        "shots": ["shots/a.yaml"],
        "common": {"defaults": {"sim_mesh": {"type": "file", "path": "meshes/body.mesh"}}}})
    shot = load_batch_shot(load_batch(b), tmp_path / "shots" / "a.yaml")
    assert shot.defaults.sim_mesh.path == (tmp_path / "meshes" / "body.mesh").resolve()
    assert shot.input == (tmp_path / "shots" / "x.usd").resolve()


def test_check_a_batch(tmp_path, capsys):
    cache = demo_cache(tmp_path)
    write_yaml(tmp_path / "a.yaml", shot_data(cache, "a.usdc"))
    write_yaml(tmp_path / "b.yaml", shot_data(cache, "b.usdc"))
    write_yaml(tmp_path / "bad.yaml", shot_data(cache, "c.usdc") | {"framez": [1, 2]})
    good = write_yaml(tmp_path / "good.yaml", {"shots": ["a.yaml", "b.yaml"]})
    assert main(["check", str(good)]) == 0
    out = capsys.readouterr().out
    assert "ok     a.yaml" in out and "2 of 2 shot(s) ok" in out and "sim mesh" in out
    mixed = write_yaml(tmp_path / "mixed.yaml", {"shots": ["*.yaml"]})
    assert main(["check", str(mixed)]) == 1
    captured = capsys.readouterr()
    assert "FAILED bad.yaml" in captured.out and "did you mean 'frames'" in captured.out
    broken = write_yaml(tmp_path / "broken.yaml", {"shots": ["a.yaml"], "previews": True})
    assert main(["check", str(broken)]) == 2
    assert "did you mean 'preview'" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.glob("*.usdc")) == ["anim.usdc"]  # no output


def test_jobs_are_ordered_longest_first(tmp_path):
    from pipeline.batch.plan import plan_batch

    cache = demo_cache(tmp_path)
    sizes = {"short.yaml": ((1, 4), 4), "long.yaml": ((1, 40), 6), "fine.yaml": ((1, 10), 12),
             "mid.yaml": ((1, 20), 4)}
    for name, (frames, res) in sizes.items():
        write_yaml(tmp_path / name, shot_data(cache, f"{name}.usdc", frames=frames,
                                              resolution=res))
    batch = load_batch(write_yaml(tmp_path / "b.yaml", {"shots": sorted(sizes)}))
    jobs, decided = plan_batch(batch, force=True, log_dir=tmp_path / "logs")
    assert decided == {}
    assert [j["label"] for j in jobs] == ["fine.yaml", "long.yaml", "mid.yaml", "short.yaml"]
    assert [j["log"] for j in jobs][0] == str(tmp_path / "logs" / "fine.log")


@pytest.mark.parametrize("case", ["summary pipe", "summary folder", "log dir file",
                                  "summary under a file"])
def test_a_summary_or_log_path_that_cannot_be_written_stops_the_batch_first(
        tmp_path, capsys, case):
    """Second probe of issue 16: a named pipe at ``--summary`` was replaced (after the
    batch ran), a file at ``--log-dir`` gave a FileExistsError traceback: both exit 2
    before any shot runs."""
    import os

    from tests.conftest import assert_refused

    cache = demo_cache(tmp_path)
    write_yaml(tmp_path / "a.yaml", shot_data(cache, "out/a.usdc"))
    batch = write_yaml(tmp_path / "night.yaml", {"shots": ["a.yaml"]})
    blocker = tmp_path / "blocker"
    argv = ["batch", batch, "-q"]
    if case == "summary pipe":
        os.mkfifo(blocker)
        argv += ["--summary", blocker]
    elif case == "summary folder":
        blocker.mkdir()
        argv += ["--summary", blocker]
    else:
        blocker.write_text("x")
        argv += ["--log-dir", blocker] if case == "log dir file" else \
            ["--summary", blocker / "s.json"]
    assert_refused(capsys, argv, names=[str(blocker)], inputs=[cache],
                   absent=[tmp_path / "out", tmp_path / "night.logs",
                           tmp_path / "night.summary.json"])
