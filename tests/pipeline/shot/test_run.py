"""Small run-level behaviours: what a shot says about settings it cannot honour."""

import json

from pipeline.config.shot import load_shot
from pipeline.output.report import report_path
from pipeline.shot.run import run_shot
from tests.conftest import require_asset, write_shot


def _sphere_shot(tmp_path, **extra):
    data = {"input": str(require_asset("complementary-dynamics-cpp", "sphere", "sphere.json")),
            "output": str(tmp_path / "out.usdc"), "frames": [0, 2]}
    data.update(extra)
    return load_shot(write_shot(tmp_path / "shot.yaml", **data))


def test_a_subspace_under_defaults_is_used_not_silently_ignored(tmp_path):
    rep = run_shot(_sphere_shot(tmp_path, defaults={"subspace": {"modes": 8}}))
    (c,) = rep["characters"]
    assert c["subspace"]["modes"] == 8 and "subspace" in c["linear_solver"]
    (tmp_path / "full").mkdir()
    full = run_shot(_sphere_shot(tmp_path / "full"))
    (f,) = full["characters"]
    assert "subspace" not in f and "reduced_change" not in f
    # a reduced answer: close to the full one's size of motion, not equal to it
    assert f["secondary_displacement"] != c["secondary_displacement"]
    assert abs(max(c["secondary_displacement"]) - max(f["secondary_displacement"])) \
        < max(f["secondary_displacement"])


def test_report_on_disk_has_one_entry_per_frame_for_every_list(tmp_path):
    shot = _sphere_shot(tmp_path)
    run_shot(shot)
    data = json.loads(report_path(shot.output).read_text())
    (c,) = data["characters"]
    for key in ("ms_per_frame", "newton_iterations", "constraint_residual",
                "secondary_displacement", "substeps", "converged", "inverted_elements",
                "factorizations"):
        assert len(c[key]) == 3, key
    assert data["solver"]["linear_solver_backend"] in ("cholmod", "superlu")
