"""The render points' embedding in the sim tets, kept in a subspace's cache folder.

Locating the render points in the tets is the largest part of a fast-path run's setup (the
reference fish: 2.3 s for 3,200 points, 1,740 of them outside the tets and found by an
exhaustive search). A character with a ``subspace`` keeps it beside its subspace
(``<cache>/embedding-<key>.npz``, the key a digest of the tets, the sim vertices and the
render points), so the next run of the same character reads it. What is read is checked
(shapes, finite coordinates, tets in range, the stored key) and rebuilt when anything is
off, never trusted; the matrix is rebuilt from the stored tets and coordinates exactly as
:func:`pipeline.simmesh.embed` builds it, so the written points are the same bits.
"""

from __future__ import annotations

import logging
import zipfile
from pathlib import Path
from typing import Callable

import numpy as np

from ..files.atomic import atomic_file, os_error_text
from ..files.digest import value_digest
from ..simmesh import embed
from ..simmesh.embedding import Embedding, embedding_of

__all__ = ["cached_embedding", "EMBEDDING_FORMAT"]

log = logging.getLogger(__name__)

#: the stored file's layout; part of its key
EMBEDDING_FORMAT = 1


def cached_embedding(X: np.ndarray, T: np.ndarray, points: np.ndarray,
                     cache: Path | None) -> tuple[Embedding, Callable[[], None] | None]:
    """:func:`pipeline.simmesh.embed` of ``points`` (r, 3) in the tets ``T`` of ``X``,
    read from ``cache`` (a folder) when a valid copy is there, else computed (None: no
    cache). Returns the embedding and, when it was computed for a cache, ``save()``,
    which writes it there: the caller saves it with the subspace, once the shot's setup
    has passed its checks (``secondary check`` and a refused shot write nothing)."""
    if cache is None:
        return embed(X, T, points), None
    X, T = np.asarray(X, dtype=float), np.asarray(T)
    points = np.asarray(points, dtype=float)
    key = value_digest("embedding", EMBEDDING_FORMAT, X, T, points)
    path = Path(cache) / f"embedding-{key[:20]}.npz"
    found = _read(path, key, T, len(X), len(points))
    if found is not None:
        return found, None
    emb = embed(X, T, points)

    def save() -> None:
        try:
            with atomic_file(path, "wb") as f:
                np.savez(f, key=np.array(key), tet=emb.tet, bary=emb.bary,
                         distance=emb.distance)
        except OSError as err:  # a read-only cache: the run goes on without it
            log.warning("%s: cannot save the embedding (%s)", path, os_error_text(err))

    return emb, save


def _read(path: Path, key: str, T: np.ndarray, n: int, r: int) -> Embedding | None:
    """The embedding stored at ``path`` if it is whole and of this ``key``, else None."""
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as d:
            stored, tet, bary, dist = (str(d["key"]), d["tet"], d["bary"], d["distance"])
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as err:
        log.warning("%s: unreadable cached embedding (%s): recomputing", path, err)
        return None
    ok = (stored == key and tet.shape == (r,) and bary.shape == (r, 4)
          and dist.shape == (r,) and tet.dtype.kind == "i"
          and bool(np.all((tet >= 0) & (tet < len(T))))
          and bool(np.all(np.isfinite(bary))) and bool(np.all(np.isfinite(dist))))
    if not ok:
        log.warning("%s: a cached embedding that does not fit: recomputing", path)
        return None
    return embedding_of(T, n, tet.astype(np.int64), bary, dist)
