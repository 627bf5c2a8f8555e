"""Long previews read in chunks (`CHUNK_POINTS`), in two passes: the frames are bit for
bit those of the same shot read in one chunk."""

from __future__ import annotations

import numpy as np
import pytest

from tests.pipeline.preview.conftest import require_preview_extra

require_preview_extra()

from pipeline.preview import PreviewOptions, preview_frames  # noqa: E402
from tests.pipeline.preview.helpers import sphere, write_cache, write_layer  # noqa: E402

SIZE = (2 * 96, 72)
N_FRAMES = 7  # three chunks of two frames and one of one


def _chunk_module():
    """The module whose `CHUNK_POINTS` the preview's reader reads when it is made."""
    from pipeline.preview import chunks

    return chunks


def _shot(tmp_path):
    """A sphere whose +x cap swings out further every frame (so the framing and the heat
    scale are set by the last chunk), over a static input: (layer, input)."""
    X, F = sphere(2)
    frames = np.arange(1, N_FRAMES + 1, dtype=float)
    base = write_cache(tmp_path / "anim.usdc", X, F, frames)
    Q = np.repeat(X[None], frames.size, axis=0)
    cap = X[:, 0] > 0.6
    Q[:, cap] += np.array([0.15, 0.08, 0.0]) * frames[:, None, None]
    return write_layer(tmp_path / "secondary.usdc", base, "/Test/Mesh", Q, frames), base, X


def _render(layer, against, chunk_points, monkeypatch):
    """The frames and info of the preview with `CHUNK_POINTS` set, and how many frames
    each read of the caches asked for."""
    import pipeline.usd.meshes as meshes

    reads = []
    original = meshes.read_mesh_points

    def counted(cache, frames=None, prims=None):
        reads.append(len(frames))
        return original(cache, frames, prims)

    with monkeypatch.context() as m:
        if chunk_points is not None:
            m.setattr(_chunk_module(), "CHUNK_POINTS", chunk_points)
        m.setattr(meshes, "read_mesh_points", counted)
        info: dict = {}
        out = list(preview_frames(layer, against, PreviewOptions(size=SIZE, heat=True), info))
    return np.stack([im for _, im in out]), [f for f, _ in out], info, reads


@pytest.mark.parametrize("side_by_side", [True, False])
def test_two_pass_chunks_draw_the_one_chunk_frames(tmp_path, monkeypatch, side_by_side):
    layer, base, X = _shot(tmp_path)
    against = base if side_by_side else None  # else the heat map reads the layer's input
    whole, frames, info, reads = _render(layer, against, None, monkeypatch)
    assert reads == [N_FRAMES, N_FRAMES]  # the layer and its input (or against), once
    # two sources of len(X) points read at a time: two frames a chunk
    chunked, frames2, info2, reads2 = _render(layer, against, 2 * (2 * len(X)), monkeypatch)
    assert reads2 == [2, 2, 2, 2, 2, 2, 1, 1] * 2  # two passes of four chunks
    assert frames2 == frames == list(range(1, N_FRAMES + 1))
    assert info2["heat_max"] == info["heat_max"] > 0
    assert np.array_equal(chunked, whole)
    assert not np.array_equal(whole[0], whole[-1])  # the shot moves
