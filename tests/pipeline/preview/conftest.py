"""Fixtures for the preview tests: the preview extra (skipped without it), warm numba
kernels, and small caches written with the pipeline's own USD writers."""

from __future__ import annotations

import pytest
import trimesh


def require_preview_extra():
    """Skip the calling test module unless the preview extra (numba, Pillow) is installed."""
    pytest.importorskip("numba", reason="previews need the preview extra: "
                                        "pip install 'secondary[preview]'")
    pytest.importorskip("PIL", reason="previews need the preview extra: "
                                      "pip install 'secondary[preview]'")


@pytest.fixture(scope="session", autouse=True)
def warm_kernels():
    """Compile (or load from numba's cache) the rasteriser's kernels once per session."""
    from pipeline.preview.camera import Camera
    from pipeline.preview.raster import Ground, Look, Rasteriser

    m = trimesh.creation.box()
    for ss in (1, 2):
        Rasteriser(32, 32, Look(supersample=ss)).render(
            m.vertices, m.faces, Camera((2.0, 1.5, 3.0), (0, 0, 0), (0, 1.0, 0)),
            ground=Ground((0, -0.5, 0), (0, 1.0, 0), 0.1, (0, -0.5, 0), 0.5, 0.5,
                          (0, -0.5, 0), 2.0))
