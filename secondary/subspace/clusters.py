"""Clustered cubature: tets grouped by how the skinning modes move them.

As the Fast CD authors do: each tet's feature vector is the mean of the mode weights over
its four vertices, each mode divided by its eigenvalue squared (so the smooth, low modes
dominate), at most the first ``max_features`` modes; k-means (k-means++ seeding, then
Lloyd iterations, fixed seed; numpy only) on those features. Tets whose modes move alike
share a cluster and, in the solve, one rotation (or one deformation gradient of the
cubature). On the fish the choice of features hardly matters (16 modes, 100 clusters:
whole-shot error 0.87 to 0.91 for mode features scaled by 1/lambda or 1/lambda^2,
positions, or rig weights and positions).
"""

from __future__ import annotations

import numpy as np

__all__ = ["cluster_tets", "cluster_features", "kmeans"]

#: at most this many Lloyd iterations
KMEANS_ITERATIONS = 100

#: Lloyd stops when the centres move (squared, summed) by less than this fraction of the
#: data's total variance
KMEANS_TOLERANCE = 1e-4


def cluster_features(T: np.ndarray, W: np.ndarray, eigenvalues: np.ndarray,
                     max_features: int = 10) -> np.ndarray:
    """(t, f) per-tet features: mode weights averaged per tet over eigenvalue squared."""
    f = min(max_features, W.shape[1])
    lam = np.abs(np.asarray(eigenvalues[:f], dtype=float))
    lam = np.where(lam > 0, lam, 1.0)
    return W[:, :f][T].mean(axis=1) / lam ** 2


def cluster_tets(T: np.ndarray, W: np.ndarray, eigenvalues: np.ndarray, n_clusters: int,
                 seed: int = 0, max_features: int = 10) -> np.ndarray:
    """(t,) cluster label of every tet, ``0 .. K-1`` with no empty cluster.

    ``n_clusters >= t`` gives one cluster per tet (the exact energy). Deterministic for
    a given ``seed``. Clusters k-means leaves empty are dropped, so ``K`` may be less than
    asked for (``labels.max() + 1`` is the number used).
    """
    t = len(T)
    if n_clusters < 1:
        raise ValueError(f"need at least one cluster, got {n_clusters}")
    if n_clusters >= t:
        return np.arange(t)
    if n_clusters == 1:
        return np.zeros(t, dtype=np.int64)
    X = cluster_features(T, W, eigenvalues, max_features)
    scale = np.std(X, axis=0).max()
    X = X / (scale if scale > 0 else 1.0)
    labels = kmeans(X, n_clusters, np.random.default_rng(seed))
    _, labels = np.unique(labels, return_inverse=True)  # drop empty clusters
    return labels.astype(np.int64).ravel()


def kmeans(X: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    """(N,) labels of a k-means clustering of the rows of ``X`` (N, f).

    k-means++ seeding (each new centre drawn with probability proportional to the squared
    distance to the nearest centre so far), then Lloyd iterations until the centres move
    by less than ``KMEANS_TOLERANCE`` of the data's variance (at most
    ``KMEANS_ITERATIONS``). Labels may skip clusters that ended up empty.
    """
    N = len(X)
    centres = np.empty((k, X.shape[1]))
    centres[0] = X[rng.integers(N)]
    d2 = np.einsum("ij,ij->i", X - centres[0], X - centres[0])
    for i in range(1, k):
        total = d2.sum()
        j = rng.choice(N, p=d2 / total) if total > 0 else rng.integers(N)
        centres[i] = X[j]
        diff = X - centres[i]
        np.minimum(d2, np.einsum("ij,ij->i", diff, diff), out=d2)
    labels = None
    tol = KMEANS_TOLERANCE * float(np.mean(np.var(X, axis=0))) * X.shape[1]
    csq = np.einsum("ij,ij->i", centres, centres)
    for _ in range(KMEANS_ITERATIONS):
        labels = np.argmin(csq - 2.0 * (X @ centres.T), axis=1)  # + |x|^2, the same for all
        counts = np.bincount(labels, minlength=k)
        sums = np.stack([np.bincount(labels, X[:, f], minlength=k) for f in range(X.shape[1])],
                        axis=1)
        used = counts > 0
        new = centres.copy()
        new[used] = sums[used] / counts[used, None]
        shift = float(np.sum((new - centres) ** 2))
        centres = new
        csq = np.einsum("ij,ij->i", centres, centres)
        if shift <= tol:
            break
    return np.argmin(csq - 2.0 * (X @ centres.T), axis=1)
