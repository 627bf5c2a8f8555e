"""The boundary of a tet mesh: faces that belong to one tet only, and their vertices."""

from __future__ import annotations

import numpy as np

__all__ = ["boundary_faces", "boundary_vertices"]


def boundary_faces(T: np.ndarray) -> np.ndarray:
    """Faces that belong to exactly one tet, oriented outwards.

    Parameters
    ----------
    T : (t, 4) int
        Positively oriented tets.

    Returns
    -------
    (f, 3) int
        Boundary triangles with outward normals (counter-clockwise seen from outside),
        in the order: faces opposite vertex 0 of every tet, then vertex 1, 2, 3.
    """
    T = np.asarray(T)
    # the faces opposite vertex 0..3, each oriented outwards for a positive tet
    faces = np.concatenate(
        [T[:, [1, 2, 3]], T[:, [0, 3, 2]], T[:, [0, 1, 3]], T[:, [0, 2, 1]]], axis=0
    )
    key = np.sort(faces, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return faces[counts[inverse.ravel()] == 1]


def boundary_vertices(T: np.ndarray) -> np.ndarray:
    """Sorted indices (k,) of the vertices on the boundary faces of the tets ``T`` (t, 4)."""
    return np.unique(boundary_faces(T))
