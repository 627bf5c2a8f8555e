"""``PathFrame``: the frame in which a start path's collisions are checked.

Whether two primitives touch somewhere on a path is unchanged by any invertible affine map
applied to every vertex at each instant. So the start checks (:meth:`CollisionFreeSteps.
_path_from`: may Newton start where the last step ended, moved to this step's pose?)
need not measure the straight path from ``V0`` to ``V1``: any continuous path between
them that no pair touches on the way certifies ``V1`` as reached without crossing. Two
such paths:

- **translate**: the straight path less a common translation (the middle of the moves'
  range on each axis), which changes no distance: the same path, seen moving with the
  body;
- **affine**: with ``V1 ~ V0 M + b`` (least squares, rows as points) and
  ``M(t) = I + t (M - I)``, the path ``x(t) = z(t) M(t) + t b`` where ``z(t)`` is the
  straight path from ``V0`` to ``z1 = (V1 - b) M^-1``. It starts at ``V0`` and ends at
  ``V1``, and its pairs touch where those of ``z(t)`` do: the CCD measures ``z``. A hop
  squashes and stretches the whole body, which a translation leaves in the path (on the
  contact demo's free frames the vertices move a median 53 mm less the translation) and
  the affine map takes out of it (a swept broad phase's candidates 1.62 M -> 0.35 M over
  the shot's 35 path checks, their CCD time less than half).

The affine frame is used where ``|M - I|_2 <= AFFINE_MAX_DEFORMATION`` (then ``M(t)`` has
singular values of at least ``1 - t |M - I|_2``: invertible all along) and its ``z`` moves
less than the translate's path (in mean square: the candidates grow with every move, not
only the longest); its world path is curved (quadratic in ``t``), so a
ground is checked along it (:meth:`PathFrame.lowest_heights`), not only at its end.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PathFrame", "AFFINE_MAX_DEFORMATION", "moved"]

#: the largest ``|M - I|_2`` of an affine frame (a rotation of 29 degrees, or a squash
#: or stretch of 50%): ``M(t)`` keeps singular values of at least half
AFFINE_MAX_DEFORMATION = 0.5


def moved(V0: np.ndarray, V1: np.ndarray) -> np.ndarray:
    """``V0`` (k, 3) moved by the common translation that brings it closest to ``V1``
    vertex by vertex, axis by axis (the middle of the moves' range on each axis)."""
    dV = V1 - V0
    return np.asfortranarray(V0 + 0.5 * dV.max(axis=0) + 0.5 * dV.min(axis=0))


def _spread(dV: np.ndarray) -> float:
    """The moves' mean square (a swept broad phase's candidates grow with all of them,
    not only with the longest)."""
    return float(np.mean(np.einsum("ij,ij->i", dV, dV))) if len(dV) else 0.0


class PathFrame:
    """A path from ``V0`` to ``V1`` (k, 3) as the straight path from :attr:`start` to
    :attr:`end` in a frame whose pairs touch where the path's do (module docstring).

    Attributes
    ----------
    start, end : (k, 3) float, Fortran order
        The straight path the CCD measures.
    kind : str
        ``"translate"`` or ``"affine"``.
    """

    def __init__(self, V0: np.ndarray, V1: np.ndarray):
        self._V0, self._V1 = V0, V1
        self.kind, self.start, self.end = "translate", moved(V0, V1), np.asfortranarray(V1)
        self._p = self._q = None
        fit = _affine(V0, V1)
        if fit is None:
            return
        M, b = fit
        z1 = (V1 - b) @ np.linalg.inv(M)
        if _spread(z1 - V0) < _spread(self.end - self.start):
            self.kind, self.start, self.end = "affine", np.asfortranarray(V0), \
                np.asfortranarray(z1)
            # x(t) = V0 + t p + t^2 q, the world path
            D = M - np.eye(3)
            self._p = V0 @ D + (z1 - V0) + b
            self._q = (z1 - V0) @ D

    def lowest_heights(self, normal: np.ndarray, height: float, rows) -> np.ndarray:
        """Each of ``rows``' least height above the plane ``x . normal = height`` over
        the world path: on a straight path at its end (its start is where the last step
        ended, above the plane), else over the whole path, its ends and where its
        quadratic height is least."""
        h1 = self.end_heights(normal, height, rows)
        if self._p is None:
            return h1
        h0 = self._V0[rows] @ normal - height
        hp, hq = self._p[rows] @ normal, self._q[rows] @ normal
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(hq > 0.0, -hp / (2.0 * hq), -1.0)
        inside = (t > 0.0) & (t < 1.0)
        low = np.minimum(h0, h1)
        return np.where(inside, np.minimum(low, h0 + t * hp + t * t * hq), low)

    def end_heights(self, normal: np.ndarray, height: float, rows) -> np.ndarray:
        """The heights of the path's end (``V1``) in the world."""
        return self._V1[rows] @ normal - height


def _affine(V0: np.ndarray, V1: np.ndarray):
    """``(M, b)`` of the least-squares ``V1 ~ V0 M + b``, or None where it is not
    within ``AFFINE_MAX_DEFORMATION`` of the identity (or the points span no volume)."""
    if len(V0) < 4 or not (np.all(np.isfinite(V0)) and np.all(np.isfinite(V1))):
        return None
    c0, c1 = V0.mean(axis=0), V1.mean(axis=0)
    X = V0 - c0
    s = np.linalg.svd(X, compute_uv=False)
    if not s[-1] > 1e-6 * s[0]:
        return None
    M = np.linalg.lstsq(X, V1 - c1, rcond=None)[0]
    if not np.linalg.norm(M - np.eye(3), 2) <= AFFINE_MAX_DEFORMATION:
        return None
    return M, c1 - c0 @ M
