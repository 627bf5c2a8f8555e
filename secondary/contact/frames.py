"""``PathFrame``: the path along which a start is checked, in two legs.

The start checks (:meth:`CollisionFreeSteps._path_from`: may Newton start where the last
step ended, moved to this step's pose?) need not measure the straight path from ``V0`` to
``V1``: any continuous path between them on which no pair touches certifies ``V1`` as
reached without crossing. This one goes in two straight legs:

1. ``V0`` to ``V0 M + b``: every vertex (the body's and the colliders') moved by one
   affine map, a straight path vertex by vertex (``V0 + t (V0 (M - I) + b)``), whose
   every point is an invertible affine image of ``V0`` when ``|M - I|_2 < 1``: no pair
   touches on it that did not touch at ``V0`` (none does: the last step ended
   collision-free), and no distance shrinks by more than ``1 - |M - I|_2``. It needs no
   query.
2. ``V0 M + b`` to ``V1``, straight: what the map leaves, measured by CCD as any path.

With ``M = I`` and ``b`` the middle of the moves' range on each axis (**translate**), the
first leg changes no distance at all. With ``(M, b)`` the least-squares fit of
``V1 ~ V0 M + b`` (**affine**, rows as points) within ``AFFINE_MAX_DEFORMATION`` of the
identity, the first leg also takes out the whole body's squash and stretch: on the
contact demo's free frames the vertices move a median 53 mm less the translation, and
the CCD pieces' candidates on the frames outside the impact fall from 1.30 M a shot to
0.47 M (bench/README.md, stop 26). The affine path is taken where its second leg moves
less (in mean square: the candidates grow with every move, not only the longest).
"""

from __future__ import annotations

import numpy as np

__all__ = ["PathFrame", "AFFINE_MAX_DEFORMATION", "moved"]

#: the largest ``|M - I|_2`` of an affine first leg (a rotation of 29 degrees, or a
#: squash or stretch of 50%): distances shrink on it by at most half
AFFINE_MAX_DEFORMATION = 0.5


def moved(V0: np.ndarray, V1: np.ndarray) -> np.ndarray:
    """``V0`` (k, 3) moved by the common translation that brings it closest to ``V1``
    vertex by vertex, axis by axis (the middle of the moves' range on each axis)."""
    dV = V1 - V0
    return np.asfortranarray(V0 + 0.5 * dV.max(axis=0) + 0.5 * dV.min(axis=0))


def _spread(dV: np.ndarray) -> float:
    """The moves' mean square."""
    return float(np.mean(np.einsum("ij,ij->i", dV, dV))) if len(dV) else 0.0


class PathFrame:
    """The two-leg path from ``V0`` to ``V1`` (k, 3) (module docstring).

    Attributes
    ----------
    start : (k, 3) float, Fortran order
        Where the first leg ends: ``V0`` moved by the translation or the affine map.
        The second leg is the straight path from there to ``V1``.
    kind : str
        ``"translate"`` or ``"affine"`` (``affine=False``: always the former).
    shrink : float
        The least factor by which the first leg scales a distance (1: a translation):
        a lower bound on the distances at ``V0`` times it bounds those at ``start``.
    """

    def __init__(self, V0: np.ndarray, V1: np.ndarray, affine: bool = True):
        self.kind, self.shrink, self.start = "translate", 1.0, moved(V0, V1)
        fit = _affine(V0, V1) if affine else None
        if fit is None:
            return
        M, b, deformation = fit
        start = V0 @ M + b
        if _spread(V1 - start) < _spread(V1 - self.start):
            self.kind, self.shrink = "affine", 1.0 - deformation
            self.start = np.asfortranarray(start)


def _affine(V0: np.ndarray, V1: np.ndarray):
    """``(M, b, |M - I|_2)`` of the least-squares ``V1 ~ V0 M + b``, or None where it is
    not within ``AFFINE_MAX_DEFORMATION`` of the identity (or the points span no
    volume)."""
    if len(V0) < 4 or not (np.all(np.isfinite(V0)) and np.all(np.isfinite(V1))):
        return None
    c0, c1 = V0.mean(axis=0), V1.mean(axis=0)
    M, _, _, s = np.linalg.lstsq(V0 - c0, V1 - c1, rcond=None)
    if not s[-1] > 1e-6 * s[0]:
        return None
    deformation = float(np.linalg.norm(M - np.eye(3), 2))
    if not deformation <= AFFINE_MAX_DEFORMATION:
        return None
    return M, c1 - c0 @ M, deformation
