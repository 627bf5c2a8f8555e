"""The render points' embedding kept beside a subspace (pipeline.physics.embedding_cache):
the cached copy gives the same matrix bit for bit, and a damaged or foreign file is
recomputed, never used."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.physics.embedding_cache import cached_embedding
from pipeline.simmesh import embed
from tests.conftest import box_tets


def _points():
    X, T = box_tets(4, 3, 3)
    rng = np.random.default_rng(0)
    points = rng.uniform(-0.2, 1.2, size=(200, 3))  # inside and outside the box
    return X, T, points


def _same(a, b):
    assert np.array_equal(a.tet, b.tet) and np.array_equal(a.bary, b.bary)
    assert np.array_equal(a.distance, b.distance)
    for x, y in ((a.matrix.indptr, b.matrix.indptr), (a.matrix.indices, b.matrix.indices),
                 (a.matrix.data, b.matrix.data)):
        assert x.dtype == y.dtype and np.array_equal(x, y)


def test_a_cached_embedding_is_the_computed_one_bit_for_bit(tmp_path, monkeypatch):
    X, T, points = _points()
    want = embed(X, T, points)
    first, save = cached_embedding(X, T, points, tmp_path)
    _same(first, want)
    assert list(tmp_path.iterdir()) == []  # written only when the caller saves it
    save()
    assert len(list(tmp_path.glob("embedding-*.npz"))) == 1
    import pipeline.physics.embedding_cache as module

    monkeypatch.setattr(module, "embed", lambda *a: pytest.fail("recomputed"))
    again, save = cached_embedding(X, T, points, tmp_path)
    _same(again, want)
    assert save is None


@pytest.mark.parametrize("damage", ["truncate", "garble", "other_points"])
def test_a_damaged_or_foreign_cache_file_is_recomputed(tmp_path, damage):
    X, T, points = _points()
    want = embed(X, T, points)
    cached_embedding(X, T, points, tmp_path)[1]()
    (path,) = tmp_path.glob("embedding-*.npz")
    if damage == "truncate":
        path.write_bytes(path.read_bytes()[:100])
    elif damage == "garble":
        with np.load(path) as d:
            arrays = dict(d)
        arrays["tet"] = arrays["tet"] + len(T)  # tets out of range
        np.savez(path, **arrays)
    else:  # the file of another set of points under this name
        other = embed(X, T, points[::-1])
        np.savez(path, key=np.array("not this key"), tet=other.tet, bary=other.bary,
                 distance=other.distance)
    again, save = cached_embedding(X, T, points, tmp_path)
    _same(again, want)
    assert save is not None  # recomputed, to be saved again


def test_without_a_cache_folder_nothing_is_written(tmp_path):
    X, T, points = _points()
    emb, save = cached_embedding(X, T, points, None)
    _same(emb, embed(X, T, points))
    assert save is None
    assert list(tmp_path.iterdir()) == []
