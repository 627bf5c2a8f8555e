"""Skinning weights carried from the render vertices onto the sim vertices."""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pipeline.errors import InputError
from secondary.mesh import edge_graph_laplacian

from .block_cg import block_cg
from .checks import cells_array, points_array
from .embedding import embed

__all__ = ["WeightTransfer", "transfer_weights"]


def transfer_weights(render_points, render_weights, X, *, T=None, k: int = 8,
                     power: float = 2.0) -> np.ndarray:
    """Carry per-render-vertex skinning weights onto the sim vertices.

    Without ``T``: each sim vertex takes the inverse-distance average (``1 / d**power``) of
    its ``k`` nearest render vertices (a coincident render vertex wins outright). With
    ``T``: that average is kept only on the vertices of the tets that hold render points
    (the shell around the surface), and the weights of the other sim vertices are the
    harmonic extension of the shell's (graph Laplacian of the tet edges, each weighted by
    the number of tets around it; solved by CG); components with no shell vertex keep
    the average. The extension obeys the maximum principle, so it needs no clipping and
    is smooth through the inside, where the average of the nearest surface vertices is
    lopsided. Render points equally near a sim vertex (within ``TIE_RESOLUTION`` of the
    size) are taken in index order, so the result does not depend on the units. Either
    way rows are nonnegative and sum to 1 (negative input weights are
    clipped to 0 first). Pass ``T`` for sim meshes with an inside (voxel lattices).

    Parameters
    ----------
    render_points : (r, 3) float
    render_weights : (r, m) float
        Dense per-vertex weights (one column per joint or handle).
    X : (n, 3) float
        Sim vertices.
    T : (t, 4) int, optional
        Sim tets, for the harmonic extension.
    k : int
        Nearest render vertices averaged.
    power : float
        Inverse-distance exponent.

    Returns
    -------
    W : (n, m) float
    """
    return WeightTransfer(render_points, X, T=T, k=k, power=power).carry(render_weights)


class WeightTransfer:
    """What carrying values from the render vertices onto the sim vertices costs once: the
    nearest render vertices of each sim vertex with their inverse-distance weights, and
    (with ``T``) the shell, the free vertices and the graph Laplacian of the harmonic
    extension. Built once per character, :meth:`carry` then carries its skinning weights
    and every paint map and region indicator (:func:`transfer_weights` is one carry).

    Parameters are those of :func:`transfer_weights`; ``embedding``: the render vertices'
    :class:`~pipeline.simmesh.embedding.Embedding` in ``T`` when it is already built. The
    geometry is built at the first :meth:`carry` (a character that carries nothing pays
    nothing).
    """

    def __init__(self, render_points, X, *, T=None, k: int = 8, power: float = 2.0,
                 embedding=None):
        P = points_array(render_points, "render points")
        X = points_array(X, "sim vertices")
        if len(P) == 0:
            raise InputError("no render points to carry weights from")
        self.P, self.X = P, X
        self._k, self._power, self._T, self._embedding = k, power, T, embedding
        self._ready = False

    def _prepare(self) -> None:
        P, X, power = self.P, self.X, self._power
        self._tree = cKDTree(P)
        k = int(min(max(1, self._k), len(P)))
        # the lengths' scale: of the render points, or of the queries when those coincide
        scale = max(float(np.ptp(P, axis=0).max()), float(np.ptp(X, axis=0).max()) if len(X)
                    else 0.0, 1e-300)
        d, self._idx = _nearest(self._tree, X, k, len(P), scale)
        exact = d[:, 0] <= 1e-12 * scale
        with np.errstate(divide="ignore"):
            w = 1.0 / np.maximum(d, 1e-12 * scale) ** power
        w[exact] = 0.0
        w[exact, 0] = 1.0
        self._w = w
        self._harmonic = None if self._T is None else self._extension(self._T,
                                                                      self._embedding)
        self._ready = True

    def _extension(self, T, embedding):
        """(free, fixed, L_ff, L_f,fixed) of the harmonic extension, or None."""
        X, P = self.X, self.P
        T = cells_array(T, len(X), 4, "tetrahedra")
        n = len(X)
        emb = embedding if embedding is not None else embed(X, T, P)
        shell = np.zeros(n, dtype=bool)
        shell[T[emb.tet].ravel()] = True
        used = np.zeros(n, dtype=bool)
        used[T.ravel()] = True
        free = np.flatnonzero(used & ~shell)
        if free.size == 0:
            return None
        # graph Laplacian of the tet edges, each weighted by the number of tets around it
        L, A = edge_graph_laplacian(T, n)
        # components of free vertices that touch no shell vertex keep the average
        ncomp, comp = connected_components(A, directed=False)
        has_shell = np.zeros(ncomp, dtype=bool)
        has_shell[comp[shell]] = True
        free = free[has_shell[comp[free]]]
        if free.size == 0:
            return None
        fixed = np.flatnonzero(~np.isin(np.arange(n), free))
        Lf = L[free]
        return free, fixed, Lf[:, free].tocsr(), Lf[:, fixed]

    def carry(self, render_weights) -> np.ndarray:
        """(n, m) weights on the sim vertices from ``render_weights`` (r, m): rows
        nonnegative and summing to 1 (see :func:`transfer_weights`)."""
        if not self._ready:
            self._prepare()
        P = self.P
        Wr = np.asarray(render_weights, dtype=np.float64)
        if Wr.ndim != 2 or Wr.shape[0] != len(P):
            raise InputError(
                f"render weights must have shape ({len(P)}, m), got {Wr.shape}"
            )
        if not np.all(np.isfinite(Wr)):
            raise InputError("render weights have non-finite values")
        Wr = np.clip(Wr, 0.0, None)
        top = float(Wr.max()) if Wr.size else 0.0
        if top > 1.0:  # the averages are scale-free; huge weights would overflow in them
            Wr = Wr / top
        if not np.any(Wr.sum(axis=1) > 0):
            raise InputError("every render vertex has zero total weight")
        W = np.einsum("qk,qkm->qm", self._w, Wr[self._idx])
        s = W.sum(axis=1)
        bad = s <= 0
        if np.any(bad):  # all neighbours had zero weight: widen to the nearest weighted
            weighted = np.flatnonzero(Wr.sum(axis=1) > 0)
            _, j = cKDTree(P[weighted]).query(self.X[bad])
            W[bad] = Wr[weighted[j]]
            s = W.sum(axis=1)
        W = W / s[:, None]
        if self._harmonic is None:
            return W
        free, fixed, Lff, Lfx = self._harmonic
        rhs = -(Lfx @ W[fixed])
        Wf = block_cg(Lff, rhs, W[free])
        Wf = np.clip(Wf, 0.0, None)
        W[free] = Wf / Wf.sum(axis=1, keepdims=True)
        return W


#: render points as near as this (relative to the body's size) tie: the lower index wins,
#: so the choice does not depend on the body's scale or units (floating-point rounding
#: breaks exact ties differently at 1 mm and at 1 m)
TIE_RESOLUTION = 1e-9
#: neighbours queried beyond k, so that a tie across the k-th is settled by index
TIE_EXTRA = 8


def _nearest(tree, Q, k: int, n_points: int, scale: float):
    """The ``k`` nearest render points of each query, ties (distances within
    ``TIE_RESOLUTION * scale``) broken by the lower index: (q, k) distances and indices."""
    kq = min(k + TIE_EXTRA, n_points)
    d, idx = tree.query(Q, k=kq)
    d, idx = d.reshape(len(Q), kq), idx.reshape(len(Q), kq)
    key = np.round(d / (TIE_RESOLUTION * scale))
    order = np.lexsort((idx, key), axis=1)[:, :k]
    rows = np.arange(len(Q))[:, None]
    return d[rows, order], idx[rows, order]
