"""Signed volumes of tets, their orientation, and which ones are degenerate.

A tet ``(a, b, c, d)`` is positively oriented when ``det([xb - xa, xc - xa, xd - xa]) > 0``.
"""

from __future__ import annotations

import numpy as np

from .tolerances import DEGENERATE_RTOL, degenerate_threshold

__all__ = ["signed_volumes", "degenerate_tets", "nonpositive_tets", "orient_tets",
           "orient_to_majority"]


def signed_volumes(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Signed volumes of tets.

    Parameters
    ----------
    X : (n, 3) float
        Vertex positions.
    T : (t, 4) int
        Tet vertex indices.

    Returns
    -------
    (t,) float
        ``det([x1 - x0, x2 - x0, x3 - x0]) / 6`` (the edges as rows): positive for
        positively oriented tets, in the cube of the units of ``X``.
    """
    P = X[T]
    D = P[:, 1:, :] - P[:, :1, :]
    return np.linalg.det(D) / 6.0


def degenerate_tets(volumes: np.ndarray, rtol: float = DEGENERATE_RTOL) -> np.ndarray:
    """Indices of the tets whose ``|volume|`` is at most ``rtol`` times the mean ``|volume|``.

    Parameters
    ----------
    volumes : (t,) float
        Signed volumes (:func:`signed_volumes`); their sign does not matter here.
    rtol : float

    Returns
    -------
    (k,) int64, ascending.
    """
    volumes = np.asarray(volumes, dtype=float)
    return np.flatnonzero(np.abs(volumes) <= degenerate_threshold(volumes, rtol))


def nonpositive_tets(volumes: np.ndarray, rtol: float = DEGENERATE_RTOL) -> np.ndarray:
    """Indices of the tets that are inverted or degenerate: ``volume <= rtol * mean|volume|``.

    Parameters
    ----------
    volumes : (t,) float
        Signed volumes.
    rtol : float

    Returns
    -------
    (k,) int64, ascending.
    """
    volumes = np.asarray(volumes, dtype=float)
    return np.flatnonzero(volumes <= degenerate_threshold(volumes, rtol))


def orient_tets(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Reorder the vertices of negatively oriented tets so that every volume is >= 0.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int

    Returns
    -------
    (t, 4) int64
        A copy with columns 2 and 3 swapped where the volume was negative.
    """
    T = np.array(T, dtype=np.int64, copy=True)
    neg = signed_volumes(X, T) < 0
    T[neg, 2], T[neg, 3] = T[neg, 3], T[neg, 2].copy()
    return T


def orient_to_majority(T: np.ndarray, volumes: np.ndarray):
    """Flip every tet when most of them are negatively oriented (one orientation per mesh).

    Unlike :func:`orient_tets` this keeps tets that disagree with the majority inverted,
    so that a caller can refuse them (:func:`nonpositive_tets` on the returned volumes).

    Parameters
    ----------
    T : (t, 4) int
    volumes : (t,) float
        Their signed volumes.

    Returns
    -------
    T : (t, 4) int
        ``T`` itself, or a copy with columns 0 and 1 swapped.
    volumes : (t,) float
        The signed volumes of the returned tets.
    flipped : bool
        Whether the tets were flipped.
    """
    volumes = np.asarray(volumes, dtype=float)
    if np.count_nonzero(volumes < 0) > np.count_nonzero(volumes > 0):
        return np.asarray(T)[:, [1, 0, 2, 3]], -volumes, True
    return T, volumes, False
