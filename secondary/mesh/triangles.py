"""Triangles: areas and the unique edges with their adjacency."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tolerances import DEGENERATE_RTOL, degenerate_threshold

__all__ = ["triangle_areas", "degenerate_triangles", "TriangleEdges", "triangle_edges"]


def _doubled_area_vectors(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    P = X[F]
    return np.cross(P[:, 1] - P[:, 0], P[:, 2] - P[:, 0])


def triangle_areas(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Areas of triangles.

    Parameters
    ----------
    X : (n, 3) float
        Vertex positions.
    F : (f, 3) int
        Triangle vertex indices.

    Returns
    -------
    (f,) float
        ``|(x1 - x0) x (x2 - x0)| / 2``, in the square of the units of ``X``.
    """
    return 0.5 * np.linalg.norm(_doubled_area_vectors(X, F), axis=1)


def degenerate_triangles(areas: np.ndarray, rtol: float = DEGENERATE_RTOL) -> np.ndarray:
    """Indices of the triangles whose area is at most ``rtol`` times the mean area.

    Parameters
    ----------
    areas : (f,) float
    rtol : float

    Returns
    -------
    (k,) int64, ascending.
    """
    areas = np.asarray(areas, dtype=float)
    return np.flatnonzero(areas <= degenerate_threshold(areas, rtol))


@dataclass(frozen=True, eq=False)
class TriangleEdges:
    """The unique undirected edges of a triangle mesh and how its half-edges map onto them.

    Half-edge ``h = k f_count + t`` is side ``k`` of triangle ``t``: it joins
    ``F[t, (k + 1) % 3]`` and ``F[t, (k + 2) % 3]`` and lies opposite ``F[t, k]``.

    Attributes
    ----------
    edges : (e, 2) int
        Unique edges ``(i, j)`` with ``i < j``, sorted lexicographically.
    edge_of : (3f,) int
        The edge of each half-edge.
    valence : (e,) int
        Number of half-edges (triangle sides) on each edge: 1 on a border, 2 inside a
        manifold, more at non-manifold edges.
    opposite : (3f,) int
        The vertex opposite each half-edge.
    by_edge : (3f,) int
        Half-edges grouped by edge: edge ``e``'s are ``by_edge[first[e]:first[e] + valence[e]]``,
        in increasing half-edge order.
    first : (e,) int
        Start of each edge's group in ``by_edge``.
    """

    edges: np.ndarray
    edge_of: np.ndarray
    valence: np.ndarray
    opposite: np.ndarray
    by_edge: np.ndarray
    first: np.ndarray


def triangle_edges(F: np.ndarray) -> TriangleEdges:
    """The unique edges of triangles and their adjacency (:class:`TriangleEdges`).

    Parameters
    ----------
    F : (f, 3) int

    Returns
    -------
    TriangleEdges
    """
    F = np.asarray(F)
    half = np.concatenate([F[:, [1, 2]], F[:, [2, 0]], F[:, [0, 1]]], axis=0)
    opposite = np.concatenate([F[:, 0], F[:, 1], F[:, 2]])
    edges, inverse, counts = np.unique(np.sort(half, axis=1), axis=0,
                                       return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    order = np.argsort(inverse, kind="stable")
    start = np.concatenate([[0], np.cumsum(counts)[:-1]])
    return TriangleEdges(edges=edges, edge_of=inverse, valence=counts, opposite=opposite,
                         by_edge=order, first=start)
