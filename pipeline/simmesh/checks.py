"""Checks of the arrays that go into the sim mesh, raising :class:`InputError` that names
the file where there is one: points, cells, and degenerate tets.
"""

from __future__ import annotations

import numpy as np

from pipeline.errors import InputError
from secondary.mesh import DEGENERATE_RTOL, degenerate_tets, signed_volumes

__all__ = ["points_array", "cells_array", "check_tets", "MAX_COORDINATE"]

#: largest coordinate accepted: squared distances of larger ones overflow double precision
MAX_COORDINATE = 1e150


def points_array(a, name: str, path=None) -> np.ndarray:
    """``a`` as a finite ``(n, 3)`` float64 array; :class:`InputError` naming ``name``
    (and the file ``path``) otherwise."""
    try:
        a = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not an array of numbers ({exc})", path=path) from None
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must have shape (n, 3), got {a.shape}", path=path)
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        raise InputError(
            f"{name} has {bad.size} non-finite rows (first: {bad[:5].tolist()})", path=path
        )
    if a.size and np.abs(a).max() > MAX_COORDINATE:
        bad = np.flatnonzero(np.abs(a).max(axis=1) > MAX_COORDINATE)
        raise InputError(
            f"{name} has {bad.size} rows with coordinates beyond {MAX_COORDINATE:g}, too "
            f"large to compute distances with (first: {bad[:5].tolist()})", path=path)
    return a


def cells_array(a, n: int, width: int, name: str, path=None) -> np.ndarray:
    """``a`` as a ``(k, width)`` int64 array of indices into ``n`` vertices;
    :class:`InputError` naming ``name`` (and the file ``path``) otherwise."""
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[1] != width:
        raise InputError(f"{name} must have shape (k, {width}), got {a.shape}", path=path)
    if a.size and not np.issubdtype(a.dtype, np.integer):
        if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            raise InputError(f"{name} must hold integer vertex indices", path=path)
    a = a.astype(np.int64)
    if a.size and (a.min() < 0 or a.max() >= n):
        bad = np.flatnonzero(np.any((a < 0) | (a >= n), axis=1))
        raise InputError(
            f"{name} has {bad.size} rows with vertex indices outside [0, {n}) "
            f"(first rows: {bad[:5].tolist()})",
            path=path,
        )
    return a



def check_tets(X: np.ndarray, T: np.ndarray, path=None) -> np.ndarray:
    """Raise :class:`InputError` for degenerate tets; return the signed volumes.

    A tet is degenerate when ``|vol| <= DEGENERATE_RTOL * mean(|vol|)``
    (:func:`secondary.mesh.degenerate_tets`).

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
    path : str or os.PathLike, optional
        The file the mesh came from, named in the message.

    Returns
    -------
    vol : (t,) float, signed volumes (negative ones are not an error here: see
        :func:`secondary.mesh.orient_tets`).
    """
    X = points_array(X, "tet mesh vertices", path)
    T = cells_array(T, len(X), 4, "tetrahedra", path)
    if len(T) == 0:
        raise InputError("the tet mesh has no tetrahedra", path=path)
    vol = signed_volumes(X, T)
    bad = degenerate_tets(vol, DEGENERATE_RTOL)
    if bad.size:
        raise InputError(
            f"{bad.size} of {len(T)} tetrahedra have zero volume "
            f"(first indices: {bad[:10].tolist()}); remesh or remove them",
            path=path,
        )
    return vol

