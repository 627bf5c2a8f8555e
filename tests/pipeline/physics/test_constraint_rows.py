"""The dropped-constraint-rows warning names the real cause (handles on too few sim
vertices, or rows that combine others) and, for a coarse sim mesh, the remedy."""

from __future__ import annotations

import numpy as np

from pipeline.config.shot import load_shot
from pipeline.physics.constraint_rows import dropped_rows_warning
from pipeline.shot.run import run_shot
from rigs import lbs_jacobian
from secondary.constraint import OrthonormalConstraint
from tests.conftest import box_tets, write_shot
from tests.pipeline.inputs import DEMO_PRIM, write_demo


def _dropped(J):
    c = OrthonormalConstraint.from_matrix(J.T)
    return int(c.dropped), int(c.n_rows)


def test_a_handle_on_two_vertices_is_named_with_its_count():
    X, _ = box_tets(3, 1, 1)
    W = np.zeros((len(X), 2))
    W[:, 0] = 1.0
    W[[0, 1], 0], W[[0, 1], 1] = 0.0, 1.0  # handle 1 owns two vertices
    J = lbs_jacobian(X, W)
    dropped, kept = _dropped(J)
    assert dropped == 6  # two points pin 2 of the 4 affine columns: 3 x 2 rows lost
    w = dropped_rows_warning(J, None, dropped, kept, ("hip", "ear"),
                             "a finer sim_mesh.resolution gives each of them more vertices")
    assert "6 of 24 constraint rows" in w
    assert "ear: 2 vertices" in w and "hip" not in w.split("(")[1]
    assert "sim_mesh.resolution" in w and "combinations" not in w


def test_rows_that_combine_other_handles_are_said_so():
    X, _ = box_tets(3, 1, 1)
    s = X[:, 0] / X[:, 0].max()
    W = np.column_stack([1 - s, s, 1 - s])  # the third handle repeats the first
    J = lbs_jacobian(X, W)
    dropped, kept = _dropped(J)
    assert dropped >= 12  # the repeat, and (1 - s) and s times [x, 1] share s x / L
    w = dropped_rows_warning(J, None, dropped, kept)
    assert f"{dropped} row(s) are combinations of other handles' rows" in w
    assert "too few" not in w


def test_a_coarse_demo_names_its_joints_and_the_resolution_to_raise(tmp_path):
    src = write_demo(tmp_path / "anim.usdc")
    shot = load_shot(write_shot(tmp_path / "shot.yaml", input=src, output=tmp_path / "o.usdc",
                                frames=[1, 2], defaults={"sim_mesh": {"resolution": 3}}))
    rep = run_shot(shot)
    (c,) = rep["characters"]
    (w,) = [w for w in c["warnings"] if "constraint rows" in w]
    assert "root/body/head" in w and "momentum leaking" in w
    assert "sim_mesh.resolution (now 3; try 6)" in w
    assert "handles that move too few" not in w  # the old, vague reason
    assert c["prim"] == DEMO_PRIM
