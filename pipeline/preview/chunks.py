"""Reading the caches of a preview a chunk of frames at a time.

A long shot does not fit in memory at once: the caches are read `CHUNK_POINTS` points
(every mesh of every cache, times frames) at a time, twice (once for the framing and
the heat scale, once to draw). A shot that fits in one chunk is read once and kept.

`Source` is one cache to draw, its meshes concatenated into one point array and one
face array; `select_frames` cuts a cache's time codes to a range; `ChunkReader` reads
the points of several sources, chunk by chunk.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.errors import InputError

__all__ = ["CHUNK_POINTS", "Source", "select_frames", "ChunkReader"]

#: Points (all meshes of all caches times frames) read at once; bounds memory on long
#: shots. Read when a `ChunkReader` is made, so that setting it here takes effect.
CHUNK_POINTS = 4_000_000


@dataclass
class Source:
    """One cache to draw: its meshes concatenated.

    Attributes
    ----------
    cache : MeshCache
        From `pipeline.usd.meshes.open_mesh_cache`.
    faces : (f, 3) int
        Every mesh's triangles, indexing the concatenated points.
    offsets : (m + 1,) int
        Where each of the m meshes' points start in the concatenated points.
    cull : (f,) int8 or None
        Back-face culling per face, set on first use (`cull_for`).
    """

    cache: object
    faces: np.ndarray
    offsets: np.ndarray
    cull: np.ndarray | None = None

    @classmethod
    def of(cls, cache):
        n = np.cumsum([0, *cache.n_points])
        faces = np.concatenate([f + o for f, o in zip(cache.faces, n[:-1])])
        return cls(cache, np.ascontiguousarray(faces), n)

    def cull_for(self, points: np.ndarray) -> np.ndarray:
        """(f,) int8 back-face culling per face (`cull_mask` of each mesh), from the
        first points seen (N, 3)."""
        if self.cull is None:
            from .raster import cull_mask

            parts = [np.full(f.shape[0], cull_mask(points[a:b], f), np.int8)
                     for f, a, b in zip(self.cache.faces, self.offsets[:-1], self.offsets[1:])]
            self.cull = np.concatenate(parts)
        return self.cull

    def stack(self, pts: dict) -> np.ndarray:
        """(F, N, 3) points of all meshes from read_mesh_points' dict."""
        return np.concatenate([pts[p] for p in self.cache.prims], axis=1)


def select_frames(frames: np.ndarray, rng, path) -> np.ndarray:
    """The time codes (F,) of `frames` from ``rng[0]`` to ``rng[1]`` inclusive (all of
    them when `rng` is None); InputError naming `path` when none is in the range."""
    if rng is None:
        return frames
    a, b = float(rng[0]), float(rng[1])
    sel = frames[(frames >= a - 1e-9) & (frames <= b + 1e-9)]
    if sel.size == 0:
        raise InputError(f"no frames in {a:g}:{b:g}; the cache has {frames[0]:g} to "
                         f"{frames[-1]:g}", path=path)
    return sel


class ChunkReader:
    """Reads the caches a chunk of frames at a time, keeping the chunk if it is the only one.

    Parameters
    ----------
    sources : list of Source or None
        The caches to read; None entries are skipped (read as None).
    frames : (F,) float
        The time codes to read.

    Iterating yields ``(frames, data)`` per chunk: the chunk's time codes (f,) and, per
    source, its points (f, N, 3) or None.
    """

    def __init__(self, sources, frames):
        from pipeline.usd.meshes import read_mesh_points

        self._read = read_mesh_points
        self.sources = sources
        self.frames = frames
        total = sum(s.offsets[-1] for s in sources if s is not None)
        step = max(1, int(CHUNK_POINTS // max(total, 1)))
        self.chunks = [frames[i:i + step] for i in range(0, frames.size, step)]
        self._kept = None

    def __iter__(self):
        if self._kept is not None:
            yield self._kept
            return
        for fr in self.chunks:
            data = [None if s is None else s.stack(self._read(s.cache, fr)) for s in self.sources]
            if len(self.chunks) == 1:
                self._kept = (fr, data)
            yield fr, data
