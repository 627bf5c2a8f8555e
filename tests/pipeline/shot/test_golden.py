"""Golden shots (shots/golden/): each reruns and its points stay within the stated
tolerance of the stored ones (shots/golden/make_golden.py: not bytes, since other CPUs
and BLAS builds round differently); and two runs on one machine, in two processes, give
identical points."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pytest

from tests.conftest import REPO

_spec = importlib.util.spec_from_file_location("make_golden",
                                               REPO / "shots" / "golden" / "make_golden.py")
golden = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(golden)


@pytest.mark.parametrize("path", golden.golden_shots(), ids=lambda p: p.stem)
def test_a_golden_shot_reproduces_its_points(tmp_path, path):
    expected = golden.load(path)
    got = golden.run_golden(path, tmp_path)
    if got is None:
        pytest.skip(f"{path.stem}: its input (../shared/assets) is not here")
    dev = golden.deviations(expected, got)
    assert dev and max(dev.values()) <= golden.TOLERANCE, dev


def test_the_golden_comparison_sees_a_real_change(tmp_path):
    """A 0.1% stiffer material moves the points by more than the tolerance, so the test
    above can fail."""
    path = golden.GOLDEN / "demo_arap.yaml"
    import yaml

    chars = yaml.safe_load(path.read_text())["characters"]
    chars[0]["material"]["youngs_modulus"] = float(chars[0]["material"]["youngs_modulus"]) * 1.001
    got = golden.run_golden(path, tmp_path, {"characters": chars})
    assert max(golden.deviations(golden.load(path), got).values()) > 2 * golden.TOLERANCE


_RUN = """
import importlib.util, sys
sys.path.insert(0, {repo!r})
from pathlib import Path
import numpy as np
from pipeline import usd
from pipeline.shot.run import run_shot
spec = importlib.util.spec_from_file_location("make_golden", {script!r})
golden = importlib.util.module_from_spec(spec)
spec.loader.exec_module(golden)
shot = golden.prepare(Path({path!r}), Path({work!r}))
rep = run_shot(shot)
frames = np.arange(rep["frames"][0], rep["frames"][1] + 1.0)
np.save({out!r}, usd.rendered_points(shot.output, frames)[1]["/Demo/blob"])
"""


def test_two_runs_on_one_machine_give_identical_points(tmp_path):
    path = golden.GOLDEN / "demo_arap.yaml"
    runs = []
    for i in range(2):
        work = tmp_path / f"run{i}"
        work.mkdir()
        out = tmp_path / f"points{i}.npy"
        code = _RUN.format(repo=str(REPO), script=str(path.with_name("make_golden.py")),
                           path=str(path), work=str(work), out=str(out))
        done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path,
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        runs.append(np.load(out))
        report = json.loads((work / "demo_arap.usdc.report.json").read_text())
        assert report["characters"][0]["newton_iterations"]
    assert runs[0].shape == (11, 2852, 3)
    assert np.array_equal(runs[0], runs[1]), "two runs gave different points"
