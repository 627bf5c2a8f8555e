"""Skinning weights computed on a tet mesh.

- :func:`tet_laplacian`: the linear-FEM (cotangent) stiffness matrix
  ``K[a, b] = sum_t vol_t * grad(phi_a) . grad(phi_b)``, positive semi-definite
  (libigl's ``cotmatrix`` is ``-K``), with the mesh checks; the operators themselves
  are :mod:`secondary.mesh`'s.
- :func:`harmonic_weights`: minimise ``sum_i w_i^T K w_i`` with ``w_i = 1`` on handle
  ``i``'s vertices and ``0`` on the other handles', one factorisation for all handles.
- :func:`bounded_biharmonic_weights`: minimise ``w_i^T K M^-1 K w_i`` with the same
  Dirichlet conditions and ``0 <= w_i <= 1``, by a primal-dual active-set loop (with a
  bound-constrained quasi-Newton fallback), then rows normalised to sum to one.
- :func:`nearest_vertices`: handle regions around points.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.optimize
import scipy.sparse as sp
import scipy.sparse.csgraph
import scipy.sparse.linalg
import scipy.spatial

from secondary.mesh import degenerate_tets, shape_gradients, signed_volumes, tet_vertex_masses
from secondary.mesh import tet_laplacian as cotangent_laplacian

__all__ = [
    "tet_gradients",
    "tet_laplacian",
    "lumped_mass",
    "harmonic_weights",
    "bounded_biharmonic_weights",
    "nearest_vertices",
]

log = logging.getLogger(__name__)


def _check_mesh(X, T):
    X = np.asarray(X, dtype=float)
    T = np.asarray(T)
    if X.ndim != 2 or X.shape[1] != 3:
        raise ValueError(f"X must have shape (n, 3), got {X.shape}")
    if T.ndim != 2 or T.shape[1] != 4 or not np.issubdtype(T.dtype, np.integer):
        raise ValueError(f"T must be an integer array of shape (t, 4), got {T.dtype} {T.shape}")
    if not np.all(np.isfinite(X)):
        raise ValueError("X has non-finite values")
    if T.size and (T.min() < 0 or T.max() >= X.shape[0]):
        raise ValueError(f"T indexes vertices outside [0, {X.shape[0]})")
    return X, T.astype(np.int64)


def tet_gradients(X, T):
    """Gradients of the linear basis functions and the volumes of every tet.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int

    Returns
    -------
    G : (t, 4, 3) float
        ``G[t, a]`` is the gradient of the hat function of ``T[t, a]`` on tet ``t``
        (:func:`secondary.mesh.shape_gradients`).
    vol : (t,) float
        Unsigned volumes.

    Raises
    ------
    ValueError
        If a tet is degenerate (zero volume, :func:`secondary.mesh.degenerate_tets`).
    """
    X, T = _check_mesh(X, T)
    vol = signed_volumes(X, T)
    bad = degenerate_tets(vol)
    if bad.size:
        raise ValueError(f"{bad.size} degenerate tets (zero volume), first {bad[:5].tolist()}")
    return shape_gradients(X, T), np.abs(vol)


def tet_laplacian(X, T) -> sp.csr_matrix:
    """The cotangent stiffness matrix of a tet mesh (:func:`secondary.mesh.tet_laplacian`).

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int

    Returns
    -------
    K : (n, n) scipy.sparse.csr_matrix
        ``K[a, b] = sum_t vol_t * grad(phi_a) . grad(phi_b)``: symmetric, positive
        semi-definite, rows sum to zero.
    """
    X, T = _check_mesh(X, T)
    G, vol = tet_gradients(X, T)
    return cotangent_laplacian(X, T, volumes=vol, gradients=G)


def lumped_mass(X, T) -> np.ndarray:
    """Lumped (barycentric) vertex volumes ``(n,)``: a quarter of each tet to its vertices."""
    X, T = _check_mesh(X, T)
    _, vol = tet_gradients(X, T)
    return tet_vertex_masses(X, T, volumes=vol)


def _dirichlet_sets(n, handle_vertices):
    if len(handle_vertices) == 0:
        raise ValueError("handle_vertices is empty: at least one handle is needed")
    owner = np.full(n, -1, dtype=int)
    for i, idx in enumerate(handle_vertices):
        idx = np.unique(np.asarray(idx, dtype=np.int64).ravel())
        if idx.size == 0:
            raise ValueError(f"handle {i} has no vertices")
        if idx.min() < 0 or idx.max() >= n:
            raise ValueError(f"handle {i} has vertex indices outside [0, {n})")
        clash = idx[owner[idx] >= 0]
        if clash.size:
            raise ValueError(
                f"handle {i} shares {clash.size} vertices with handle {owner[clash[0]]} "
                f"(first: {clash[:5].tolist()}); handle regions must be disjoint"
            )
        owner[idx] = i
    return owner


def _check_reachable(K, owner):
    n_comp, label = scipy.sparse.csgraph.connected_components(K != 0, directed=False)
    constrained = np.zeros(n_comp, dtype=bool)
    constrained[label[owner >= 0]] = True
    loose = np.flatnonzero(~constrained[label])
    if loose.size:
        raise ValueError(
            f"{loose.size} vertices are in mesh components without any handle vertex "
            f"(first {loose[:5].tolist()}); their weights are undetermined"
        )


def harmonic_weights(X, T, handle_vertices, laplacian=None) -> np.ndarray:
    """Harmonic skinning weights.

    Minimises the Dirichlet energy ``w_i^T K w_i`` (``K`` from :func:`tet_laplacian`)
    with ``w_i = 1`` on handle ``i``'s vertices and ``0`` on every other handle's
    vertices. The free block is factorised once and solved for all handles.

    Parameters
    ----------
    X : (n, 3) float
        Tet mesh vertices.
    T : (t, 4) int
        Tets.
    handle_vertices : list of int arrays
        One array of vertex indices per handle; the arrays must be disjoint.
    laplacian : (n, n) sparse, optional
        A PSD Laplacian to use instead of the tet one (e.g. a surface's cotangent
        Laplacian); ``T`` is then ignored.

    Returns
    -------
    W : (n, m) float
        Rows sum to one (the constant is harmonic); values lie in [0, 1] up to the
        discrete maximum principle (exact on meshes without obtuse dihedral angles).
    """
    if laplacian is None:
        X, T = _check_mesh(X, T)
        K = tet_laplacian(X, T)
    else:
        X = np.asarray(X, dtype=float)
        K = scipy.sparse.csr_matrix(laplacian)
    n = X.shape[0]
    owner = _dirichlet_sets(n, handle_vertices)
    m = len(handle_vertices)
    _check_reachable(K, owner)
    fixed = np.flatnonzero(owner >= 0)
    free = np.flatnonzero(owner < 0)
    W = np.zeros((n, m))
    W[fixed, owner[fixed]] = 1.0
    if free.size:
        Kff = K[free][:, free].tocsc()
        Kfc = K[free][:, fixed]
        rhs = -(Kfc @ W[fixed])
        solve = scipy.sparse.linalg.factorized(Kff)
        W[free] = np.column_stack([solve(rhs[:, i]) for i in range(m)])
    return W


def bounded_biharmonic_weights(
    X, T, handle_vertices, *, max_iter: int = 100, tol: float = 1e-9, normalize: bool = True
) -> np.ndarray:
    """Bounded biharmonic weights (Jacobson et al. 2011).

    For each handle, minimise ``1/2 w^T Q w`` with ``Q = K M^-1 K`` (``K`` the
    cotangent stiffness, ``M`` the lumped mass), ``w = 1`` on the handle's vertices,
    ``0`` on the other handles' vertices and ``0 <= w <= 1`` elsewhere. Solved by a
    primal-dual active-set loop; if it cycles, by L-BFGS-B warm-started from its last
    iterate. The optimality conditions are verified at the end.

    Each active-set iteration is a sparse LU of the free block, and the loop takes tens
    of iterations: about 0.3 s for 750 vertices and 3 handles, 25 s for the fish's 6142
    vertices and 2 handles. Harmonic weights are one factorisation.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
    handle_vertices : list of int arrays
        Disjoint vertex sets, one per handle.
    max_iter : int
        Active-set iterations per handle before the fallback.
    tol : float
        Tolerance on bound violations and on the projected gradient (relative).
    normalize : bool
        Divide each row by its sum so that the weights form a partition of unity.

    Returns
    -------
    W : (n, m) float
        In [0, 1]; rows sum to one if ``normalize``.

    Raises
    ------
    RuntimeError
        If neither method reaches the optimality tolerance.
    """
    X, T = _check_mesh(X, T)
    n = X.shape[0]
    owner = _dirichlet_sets(n, handle_vertices)
    m = len(handle_vertices)
    K = tet_laplacian(X, T)
    _check_reachable(K, owner)
    mass = lumped_mass(X, T)
    Q = (K @ sp.diags(1.0 / mass) @ K).tocsr()
    fixed = np.flatnonzero(owner >= 0)
    free = np.flatnonzero(owner < 0)
    Qff = Q[free][:, free].tocsr()
    Qfc = Q[free][:, fixed]
    W = np.zeros((n, m))
    W[fixed, owner[fixed]] = 1.0
    if free.size == 0:
        return W
    for i in range(m):
        f = -(Qfc @ W[fixed, i])  # minimise 1/2 w^T Qff w - f^T w, 0 <= w <= 1
        W[free, i] = _box_qp(Qff, f, max_iter=max_iter, tol=tol, handle=i)
    if normalize:
        s = W.sum(axis=1, keepdims=True)
        if np.any(s <= 0):
            bad = np.flatnonzero(s[:, 0] <= 0)
            raise RuntimeError(f"{bad.size} vertices have all-zero weights, first {bad[:5].tolist()}")
        W = W / s
    return W


def _kkt_error(Q, f, w, scale):
    """Largest violation of the box-QP optimality conditions, relative to ``scale``."""
    g = Q @ w - f
    # projected gradient: zero on free variables, sign-constrained at the bounds
    pg = np.where(w <= 0.0, np.minimum(g, 0.0), np.where(w >= 1.0, np.maximum(g, 0.0), g))
    viol = max(float(np.max(-w, initial=0.0)), float(np.max(w - 1.0, initial=0.0)))
    return max(float(np.max(np.abs(pg), initial=0.0)) / scale, viol)


def _spd_solve(A, b):
    """Solve a sparse symmetric positive definite system (SuperLU, symmetric ordering)."""
    lu = scipy.sparse.linalg.splu(
        A.tocsc(), permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True}
    )
    return lu.solve(b)


def _box_qp(Q, f, *, max_iter, tol, handle):
    """Minimise ``1/2 w^T Q w - f^T w`` subject to ``0 <= w <= 1`` (``Q`` SPD, sparse)."""
    k = Q.shape[0]
    scale = max(float(np.max(np.abs(f), initial=0.0)), float(abs(Q).max()), 1e-300)
    # start from the unconstrained solution
    w = _spd_solve(Q, f)
    lam = np.zeros(k)
    c = 1.0 * scale
    lower = upper = None
    for it in range(max_iter):
        new_lower = lam + c * (w - 0.0) < 0.0
        new_upper = lam + c * (w - 1.0) > 0.0
        new_upper &= ~new_lower
        if lower is not None and np.array_equal(new_lower, lower) and np.array_equal(new_upper, upper):
            break
        lower, upper = new_lower, new_upper
        inactive = np.flatnonzero(~(lower | upper))
        w = np.zeros(k)
        w[upper] = 1.0
        if inactive.size:
            rhs = f[inactive] - Q[inactive] @ w
            w[inactive] = _spd_solve(Q[inactive][:, inactive], rhs)
        lam = f - Q @ w  # = -(gradient); zero on inactive variables
        lam[inactive] = 0.0
    err = _kkt_error(Q, f, w, scale)
    if err <= tol:
        return w
    log.info("bbw: active set did not converge for handle %d (error %.2e); using L-BFGS-B", handle, err)
    res = scipy.optimize.minimize(
        lambda x: (0.5 * x @ (Q @ x) - f @ x, Q @ x - f),
        np.clip(w, 0.0, 1.0),
        jac=True,
        method="L-BFGS-B",
        bounds=[(0.0, 1.0)] * k,
        options={"maxiter": 20000, "ftol": 1e-15, "gtol": tol * scale},
    )
    w = res.x
    err = _kkt_error(Q, f, w, scale)
    if err > max(tol, 1e-6):
        raise RuntimeError(
            f"bounded biharmonic weights for handle {handle} did not converge "
            f"(optimality error {err:.2e})"
        )
    return w


def nearest_vertices(X, points, radius) -> list:
    """Vertex regions around points, for handles.

    Parameters
    ----------
    X : (n, 3) float
        Mesh vertices.
    points : (m, 3) float
        Handle positions.
    radius : float
        Vertices within this distance of a point belong to it; a vertex within reach of
        several points goes to the nearest one. A point with no vertex in reach gets its
        single nearest vertex (unless that vertex is already another point's).

    Returns
    -------
    regions : list of m int arrays
        Disjoint, sorted vertex indices.
    """
    X = np.asarray(X, dtype=float)
    P = np.asarray(points, dtype=float)
    if X.ndim != 2 or X.shape[1] != 3 or P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"X and points must be (n, 3) and (m, 3), got {X.shape} and {P.shape}")
    if not radius >= 0:
        raise ValueError(f"radius must be non-negative, got {radius}")
    m = P.shape[0]
    tree = scipy.spatial.cKDTree(X)
    # nearest handle point for every vertex, and its distance
    _, nearest = scipy.spatial.cKDTree(P).query(X)
    regions = []
    for i in range(m):
        idx = np.asarray(sorted(tree.query_ball_point(P[i], radius)), dtype=np.int64)
        idx = idx[nearest[idx] == i] if idx.size else idx
        if idx.size == 0:
            _, j = tree.query(P[i])
            idx = np.array([j], dtype=np.int64)
        regions.append(idx)
    # a fallback vertex may already belong to another region: keep the first claim
    seen = np.full(X.shape[0], -1)
    for i, idx in enumerate(regions):
        taken = seen[idx] >= 0
        if np.any(taken):
            raise ValueError(
                f"handle {i}'s nearest vertex {idx[taken][0]} is already in handle "
                f"{seen[idx[taken][0]]}'s region: the points are closer than the mesh resolution"
            )
        seen[idx] = i
    return regions
