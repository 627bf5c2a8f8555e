"""Long runs of the reference scenes (``pytest -m slow``): the fish with both materials,
and the elephant's whole animation."""

import numpy as np
import pytest
import yaml

from pipeline.config.shot import load_shot
from pipeline.shot.run import run_shot
from tests.conftest import require_asset

pytestmark = pytest.mark.slow


def _run(tmp_path, scene, frames=None, model=None):
    data = {"input": str(require_asset("complementary-dynamics-cpp", scene, f"{scene}.json")),
            "output": str(tmp_path / f"{scene}.usdc")}
    if frames:
        data["frames"] = list(frames)
    if model:
        data["defaults"] = {"material": {"model": model}}
    p = tmp_path / "shot.yaml"
    p.write_text(yaml.safe_dump(data))
    (c,) = run_shot(load_shot(p))["characters"]
    return c


@pytest.mark.parametrize("model", ["arap", "neohookean"])
def test_fish_converges_and_keeps_the_constraint(tmp_path, model):
    c = _run(tmp_path, "fish", frames=(0, 29), model=model)
    assert all(c["converged"])
    assert max(c["constraint_residual"]) < 1e-8
    d = np.array(c["secondary_displacement"])
    assert np.all(np.isfinite(d)) and 1e-4 < d.max() < 1.0


def test_elephant_whole_animation(tmp_path):
    c = _run(tmp_path, "elephant")
    assert len(c["converged"]) == 457
    assert sum(c["converged"]) >= 450  # a frame may end unconverged, but says so
    assert max(c["constraint_residual"]) < 1e-8
    assert max(c["secondary_displacement"]) < 1.0
