"""Primitive pairs of the toolkit's broad phase: candidates less an excluded set, the
pairs closer than a distance, and the vertex-pair filter that drops pairs for good.

A pair is named by its primitives: ``(edge, edge)`` (in order) for edge-edge and
``(face, vertex)`` for point-triangle. The toolkit's own filters act on vertex pairs, and
a pair of primitives may collide when *any* of its vertex pairs may
(``BroadPhase::can_edges_collide``): blocking the vertices of a collision's reduced
stencil (a vertex-edge collision's three) leaves the edge-edge pairs through that vertex
free. So a pair excluded for one step is removed from the candidate lists themselves.
"""

from __future__ import annotations

import numpy as np

__all__ = ["edge_pair", "candidates", "pairs_closer", "block_filter", "intersecting_pairs",
           "pair_arrays", "pair_sets"]


def edge_pair(c) -> tuple:
    """An edge-edge candidate's two edges, in order (the broad phases differ)."""
    a, b = c.edge0_id, c.edge1_id
    return (a, b) if a < b else (b, a)


def candidates(ipc, mesh, V0: np.ndarray, V1: np.ndarray | None, inflation: float,
               excluded: tuple):
    """The toolkit's broad-phase candidates at ``V0`` (k, 3) (or swept to ``V1``), boxes
    inflated by ``inflation`` (m), without the pairs of ``excluded`` (``({(edge, edge)},
    {(face, vertex)})``)."""
    cand = ipc.Candidates()
    if V1 is None:
        cand.build(mesh, V0, inflation)
    else:
        cand.build(mesh, V0, V1, inflation)
    ee, fv = excluded
    if ee:
        cand.ee_candidates = [c for c in cand.ee_candidates if edge_pair(c) not in ee]
    if fv:
        cand.fv_candidates = [c for c in cand.fv_candidates
                              if (c.face_id, c.vertex_id) not in fv]
    return cand


def pairs_closer(ipc, mesh, edges, faces, V: np.ndarray, distance: float, cand) -> tuple:
    """``({(edge, edge)}, {(face, vertex)})``: the pairs of ``cand`` (candidates at ``V``
    inflated by at least ``distance / 2``) closer than ``distance`` (m) at ``V``."""
    near = ipc.NormalCollisions()  # the toolkit's distances first: mostly none
    near.build(cand, mesh, V, distance)
    if not len(near):
        return frozenset(), frozenset()
    d2 = distance * distance

    def close(c):
        return c.compute_distance(V[list(c.vertex_ids(edges, faces))].ravel()) < d2
    return (frozenset(edge_pair(c) for c in cand.ee_candidates if close(c)),
            frozenset((c.face_id, c.vertex_id) for c in cand.fv_candidates if close(c)))


def block_filter(ipc, edges, faces, pairs: tuple):
    """The toolkit's vertex-pair filter that drops ``pairs`` for good (every vertex pair
    across each; also the pairs made only of such vertex pairs, all of them as near), or
    None when there are none."""
    ee, fv = pairs
    blocked = {}
    for A, B in ([(edges[a], edges[b]) for a, b in ee] + [(faces[f], (v,)) for f, v in fv]):
        for i in A:
            for j in B:
                blocked[(int(min(i, j)), int(max(i, j)))] = False
    return ipc.make_sparse_filter(blocked, True) if blocked else None


def intersecting_pairs(ipc, edges, faces, V: np.ndarray, nb: int, no: int,
                       self_contact: bool) -> list:
    """``[(edge, face)]`` index pairs of edges crossing triangles at ``V`` (nb body
    vertices, then no obstacle vertices), sharing no vertex, between the body and the
    obstacles (and within the body with ``self_contact``)."""
    bp = ipc.HashGrid()
    bp.build(np.asfortranarray(V), edges, faces, 0.0)
    out = []
    group = np.r_[np.zeros(nb, int), np.ones(no, int)]
    for c in bp.detect_edge_face_candidates():
        e, f = edges[c.edge_id], faces[c.face_id]
        if e[0] in f or e[1] in f:
            continue
        ge, gf = group[e[0]], group[f[0]]
        if ge == gf and (ge == 1 or not self_contact):
            continue
        if ipc.is_edge_intersecting_triangle(V[e[0]], V[e[1]], V[f[0]], V[f[1]], V[f[2]]):
            out.append((int(c.edge_id), int(c.face_id)))
    return out


def pair_arrays(pairs: tuple) -> tuple:
    """``({(edge, edge)}, {(face, vertex)})`` as two sorted (k, 2) int arrays (a
    checkpoint's)."""
    return tuple(np.array(sorted(p), dtype=np.int64).reshape(-1, 2) for p in pairs)


def pair_sets(ee, fv) -> tuple:
    """The pair sets of :func:`pair_arrays`' two arrays."""
    return tuple(frozenset(map(tuple, np.asarray(a, dtype=np.int64).reshape(-1, 2).tolist()))
                 for a in (ee, fv))
