"""Readers of the small text formats of the reference scenes besides MEDIT: Wavefront
``.obj`` render surfaces, libigl ``.tgf`` skeletons and ascii ``.dmat`` matrices.

Every count, index and value is checked; bad input raises
:class:`pipeline.errors.InputError` naming the file.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.files.textparse import check_range, read_text, to_float

__all__ = ["read_obj", "read_tgf", "read_dmat"]

log = logging.getLogger(__name__)


def read_obj(path):
    """Read the vertices and faces of a Wavefront ``.obj``.

    Faces may be ``a``, ``a/t``, ``a//n`` or ``a/t/n``, with negative (relative)
    indices; polygons are triangulated as fans. Other statements are ignored.

    Returns
    -------
    V : (r, 3) float
    F : (f, 3) int, 0-based
    """
    path = Path(path)
    verts, faces = [], []
    for lineno, line in enumerate(read_text(path).splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            if len(parts) < 4:
                raise InputError(f"line {lineno}: vertex with fewer than 3 coordinates", path=path)
            verts.append(parts[1:4])
        elif parts[0] == "f":
            if len(parts) < 4:
                raise InputError(f"line {lineno}: face with fewer than 3 vertices", path=path)
            try:
                idx = [int(p.split("/", 1)[0]) for p in parts[1:]]
            except ValueError:
                raise InputError(f"line {lineno}: bad face index in {line.strip()!r}", path=path) from None
            nv = len(verts)
            idx0 = []
            for k in idx:
                if k == 0:
                    raise InputError(f"line {lineno}: face index 0 (OBJ indices are 1-based)", path=path)
                j = k - 1 if k > 0 else nv + k
                if not 0 <= j < nv:
                    raise InputError(
                        f"line {lineno}: face index {k} out of range ({nv} vertices so far)", path=path
                    )
                idx0.append(j)
            for a in range(1, len(idx0) - 1):
                faces.append((idx0[0], idx0[a], idx0[a + 1]))
    V = to_float(verts, path, "vertices").reshape(-1, 3)
    F = np.array(faces, dtype=np.int64).reshape(-1, 3)
    return V, F


def read_tgf(path):
    """Read a ``.tgf`` skeleton as libigl's ``readTGF``.

    Vertex lines ``index x y z`` (the index is ignored: vertices are in order), a ``#``
    line, edge lines ``a b [bone [pseudo [cage]]]`` (1-based), a ``#`` line; anything
    after is ignored. An edge is a bone when its third field is 1 (libigl).

    Returns
    -------
    C : (nc, 3) float
        The vertices: point handles, or joints when there are bones.
    E : (e, 2) int
        All edges, 0-based.
    BE : (b, 2) int
        Bone edges, 0-based.
    """
    path = Path(path)
    C, E, BE = [], [], []
    section = "vertices"
    for lineno, line in enumerate(read_text(path).splitlines(), 1):
        if line.startswith("#"):
            section = {"vertices": "edges", "edges": "rest"}.get(section, "rest")
            continue
        parts = line.split()
        if not parts or section == "rest":
            continue
        if section == "vertices":
            if len(parts) < 4:
                raise InputError(f"line {lineno}: vertex line needs 'index x y z'", path=path)
            C.append(parts[1:4])
        else:
            try:
                nums = [int(p) for p in parts[:5]]
            except ValueError:
                raise InputError(f"line {lineno}: edge line needs integers 'a b [flags]'", path=path) from None
            if len(nums) < 2:
                raise InputError(f"line {lineno}: edge line needs 'a b'", path=path)
            e = (nums[0] - 1, nums[1] - 1)
            E.append(e)
            if len(nums) > 2 and nums[2] == 1:
                BE.append(e)
    C = to_float(C, path, "vertices").reshape(-1, 3)
    E = np.array(E, dtype=np.int64).reshape(-1, 2)
    BE = np.array(BE, dtype=np.int64).reshape(-1, 2)
    check_range(E, 0, len(C), path, "edges", base=1)
    if len(E) and not len(BE):
        log.warning("%s: %d edges but none flagged as bones: using point handles", path, len(E))
    return C, E, BE


def read_dmat(path) -> np.ndarray:
    """Read a libigl ascii ``.dmat`` matrix (header ``cols rows``, values column by column).

    Returns
    -------
    M : (rows, cols) float
    """
    path = Path(path)
    tokens = read_text(path).split()
    if len(tokens) < 2 or not (tokens[0].isdigit() and tokens[1].isdigit()):
        raise InputError("header must be two non-negative integers 'cols rows'", path=path)
    cols, rows = int(tokens[0]), int(tokens[1])
    if cols == 0 and rows == 0:
        raise InputError("binary .dmat files are not supported: write it as text", path=path)
    values = tokens[2:]
    if len(values) != cols * rows:
        raise InputError(
            f"header says {rows} rows x {cols} columns ({rows * cols} values) but the file has "
            f"{len(values)} values",
            path=path,
        )
    return to_float(values, path, "values").reshape(cols, rows).T.copy()
