"""``CandidateCache``: one broad phase of the toolkit, reused while the surface stays near.

The toolkit's broad phase at positions ``V_ref`` (k, 3) with boxes inflated by ``r``
lists every pair of primitives whose inflated boxes overlap. A later query (the pairs
whose boxes swept from ``V0`` to ``V1`` and inflated by ``delta`` overlap: a CCD's
candidates, or with ``V0 = V1`` the pairs that may be closer than ``2 delta``) is a
subset of that list whenever every vertex of ``V0`` and of ``V1`` is within ``m`` of
``V_ref`` on each axis with ``m + delta <= r``: each swept box inflated by ``delta``
then lies inside its reference box inflated by ``r``. The list itself answers the query
(a superset: the toolkit's CCD and distances on the extra pairs are cheap, cheaper than
culling them in Python). A query outside the rule rebuilds the list around the middle of
its sweep (radius permitting), else runs the toolkit's swept broad phase for itself and
keeps that list too: a later query whose swept boxes lie inside that sweep's (every vertex
of ``V0`` and ``V1`` within its box from ``A`` to ``B``, less the inflations' difference)
is a subset of it as well. A CCD's last piece ends at the step's end, so the collisions
there (Newton's next iterate, the start check's end, the step's result) need no broad
phase of their own.

On the contact demo (2852 collision vertices) a broad phase costs about 6 ms and a
Newton step moves the surface by a median 12 um against ``d_hat = 1 mm``; with
``r = d_hat`` a list holds about 4x the pairs of a query's own (culling the 2x larger
list of ``r = 2 d_hat`` in numpy and handing the toolkit the kept pairs cost 2.7 ms a
query and 30 ms a list, which ate the gain).
"""

from __future__ import annotations

import numpy as np

from .pairs import candidates

__all__ = ["CandidateCache", "CACHE_RADIUS"]

#: the reference list's inflation, in ``d_hat`` (queries inflate by ``d_hat / 2``, so a
#: list serves while the surface stays within ``(CACHE_RADIUS - 1/2) d_hat`` of it; a
#: larger radius serves longer but hands the narrow phases quadratically more pairs)
CACHE_RADIUS = 1.0
#: the share of ``r`` a query may use (round-off in the toolkit's box arithmetic)
SAFETY = 1.0 - 1e-6
#: a swept list kept is inflated by this share more than its query asked (a point a
#: round-off off its sweep, such as a projected result, is then still inside it)
SWEPT_MARGIN = 1e-3


class CandidateCache:
    """Broad-phase candidates of ``mesh`` at a reference, without ``excluded`` pairs.

    Parameters
    ----------
    ipc : module
        The toolkit (``ipctk``).
    mesh : ipctk.CollisionMesh
        Its collision filter is read at each build.
    radius : float
        ``r``: the reference list's inflation (m).
    """

    def __init__(self, ipc, mesh, radius: float):
        self._ipc, self.mesh, self.radius = ipc, mesh, float(radius)
        self.excluded = (frozenset(), frozenset())
        self.builds = self.hits = self.misses = 0
        self._ref = self._swept = None

    def reset(self, excluded: tuple) -> None:
        """Drop the lists (positions or the excluded pairs changed their meaning)."""
        self.excluded = excluded
        self._ref = self._swept = None

    def query(self, V0: np.ndarray, V1: np.ndarray | None, delta: float):
        """``ipctk.Candidates``: at least the pairs whose boxes swept from ``V0`` to
        ``V1`` (None: static at ``V0``), inflated by ``delta`` (m), overlap."""
        V1_ = V0 if V1 is None else V1
        limit = SAFETY * self.radius - delta
        if not self._covers(V0, V1_, limit):
            if self._in_sweep(V0, V1_, delta):
                self.hits += 1
                return self._swept[3]
            spread = float(np.max(np.abs(V1_ - V0))) if V0.size else 0.0
            if 0.5 * spread > limit:
                self.misses += 1
                grown = delta * (1.0 + SWEPT_MARGIN)
                cand = candidates(self._ipc, self.mesh, V0, V1, grown, self.excluded)
                self._swept = (np.minimum(V0, V1_), np.maximum(V0, V1_), grown, cand)
                return cand
            self._build(np.asfortranarray(0.5 * (V0 + V1_)))
        else:
            self.hits += 1
        return self._ref[1]

    def _covers(self, V0, V1, limit) -> bool:
        if self._ref is None or limit < 0.0:
            return False
        ref = self._ref[0]
        return (float(np.max(np.abs(V0 - ref), initial=0.0)) <= limit
                and float(np.max(np.abs(V1 - ref), initial=0.0)) <= limit)

    def _in_sweep(self, V0, V1, delta) -> bool:
        if self._swept is None or V0.shape != self._swept[0].shape:
            return False
        lo, hi, grown, _ = self._swept
        slack = SAFETY * grown - delta
        return slack >= 0.0 and bool(np.all(np.minimum(V0, V1) >= lo - slack)
                                     and np.all(np.maximum(V0, V1) <= hi + slack))

    def _build(self, V: np.ndarray) -> None:
        self.builds += 1
        self._ref = (np.array(V), candidates(self._ipc, self.mesh, V, None, self.radius,
                                             self.excluded))
