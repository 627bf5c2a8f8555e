"""The optional fTetWild tetrahedralisation (skipped without wildmeshing)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from pipeline.simmesh import check_tets


def test_tetrahedralize_optional(tmp_path, monkeypatch):
    pytest.importorskip("wildmeshing", reason="optional package wildmeshing not installed")
    from pipeline.simmesh import tetrahedralize

    # fTetWild's get_tet_mesh writes a debug __tracked_surface.stl into the current
    # directory: tetrahedralize runs it in a temporary one
    monkeypatch.chdir(tmp_path)
    s = trimesh.creation.icosphere(subdivisions=2)
    X, T = tetrahedralize(s.vertices, s.faces, edge_length_r=0.1)
    assert list(tmp_path.iterdir()) == []
    vol = check_tets(X, T)
    assert np.all(vol > 0)
    assert abs(vol.sum() - s.volume) < 0.05 * s.volume

