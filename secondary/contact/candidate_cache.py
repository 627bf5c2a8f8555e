"""``CandidateCache``: one broad phase of the toolkit, reused while the surface stays near.

The toolkit's broad phase at positions ``V_ref`` (k, 3) with boxes inflated by ``r``
lists every pair of primitives whose inflated boxes overlap. A later query (the pairs
whose boxes swept from ``V0`` to ``V1`` and inflated by ``delta`` overlap: a CCD's
candidates, or with ``V0 = V1`` the pairs that may be closer than ``2 delta``) is a
subset of that list whenever every vertex of ``V0`` and of ``V1`` is within ``m`` of
``V_ref`` on each axis with ``m + delta <= r``: each swept box inflated by ``delta``
then lies inside its reference box inflated by ``r``. The query is answered from the
list, culled with the same box test (numpy over all pairs at once), so the toolkit's
narrow phases (CCD, distances) see about the pairs the toolkit's own swept broad phase
would give, never fewer. A query outside the rule rebuilds the list around the middle
of its sweep (radius permitting), else runs the toolkit's swept broad phase for itself.

On the contact demo (2852 collision vertices) a broad phase costs 6 to 13 ms and a
Newton step moves the surface by a median 12 um against ``d_hat = 1 mm``: most
iterations of a step reuse one list.
"""

from __future__ import annotations

import numpy as np

from .pairs import candidates

__all__ = ["CandidateCache", "CACHE_RADIUS"]

#: the reference list's inflation, in ``d_hat`` (queries inflate by ``d_hat / 2``, so a
#: list serves while the surface stays within ``(CACHE_RADIUS - 1/2) d_hat`` of it)
CACHE_RADIUS = 2.0
#: the share of ``r`` a query may use (round-off in the toolkit's box arithmetic)
SAFETY = 1.0 - 1e-6


class CandidateCache:
    """Broad-phase candidates of ``mesh`` at a reference, without ``excluded`` pairs.

    Parameters
    ----------
    ipc : module
        The toolkit (``ipctk``).
    mesh : ipctk.CollisionMesh
        Its edges and faces are read once.
    radius : float
        ``r``: the reference list's inflation (m).
    """

    def __init__(self, ipc, mesh, radius: float):
        self._ipc, self.mesh, self.radius = ipc, mesh, float(radius)
        self.edges = np.asarray(mesh.edges)
        self.faces = np.asarray(mesh.faces)
        self.excluded = (frozenset(), frozenset())
        self.builds = self.hits = self.misses = 0
        self._ref = None

    def reset(self, excluded: tuple) -> None:
        """Drop the list (positions or the excluded pairs changed their meaning)."""
        self.excluded = excluded
        self._ref = None

    def query(self, V0: np.ndarray, V1: np.ndarray | None, delta: float):
        """``ipctk.Candidates``: at least the pairs whose boxes swept from ``V0`` to
        ``V1`` (None: static at ``V0``), inflated by ``delta`` (m), overlap."""
        V1_ = V0 if V1 is None else V1
        limit = SAFETY * self.radius - delta
        if not self._covers(V0, V1_, limit):
            spread = float(np.max(np.abs(V1_ - V0))) if V0.size else 0.0
            if 0.5 * spread > limit:
                self.misses += 1
                return candidates(self._ipc, self.mesh, V0, V1, delta, self.excluded)
            self._build(np.asfortranarray(0.5 * (V0 + V1_)))
        else:
            self.hits += 1
        return self._cull(V0, V1_, delta)

    def _covers(self, V0, V1, limit) -> bool:
        if self._ref is None or limit < 0.0:
            return False
        ref = self._ref[0]
        return (float(np.max(np.abs(V0 - ref), initial=0.0)) <= limit
                and float(np.max(np.abs(V1 - ref), initial=0.0)) <= limit)

    def _build(self, V: np.ndarray) -> None:
        self.builds += 1
        cand = candidates(self._ipc, self.mesh, V, None, self.radius, self.excluded)
        ee, fv = list(cand.ee_candidates), list(cand.fv_candidates)
        ee_ids = np.array([(c.edge0_id, c.edge1_id) for c in ee], dtype=np.int64).reshape(-1, 2)
        fv_ids = np.array([(c.face_id, c.vertex_id) for c in fv], dtype=np.int64).reshape(-1, 2)
        # other kinds (2D or codimensional) are kept whole: conservative
        rest = (list(cand.ev_candidates), list(cand.vv_candidates))
        self._ref = (np.array(V), ee, ee_ids, fv, fv_ids, rest)

    def _cull(self, V0, V1, delta):
        _, ee, ee_ids, fv, fv_ids, (ev, vv) = self._ref
        lo, hi = np.minimum(V0, V1) - delta, np.maximum(V0, V1) + delta
        out = self._ipc.Candidates()
        if len(ee):
            E = self.edges
            elo = np.minimum(lo[E[:, 0]], lo[E[:, 1]])
            ehi = np.maximum(hi[E[:, 0]], hi[E[:, 1]])
            a, b = ee_ids[:, 0], ee_ids[:, 1]
            keep = np.all((elo[a] <= ehi[b]) & (elo[b] <= ehi[a]), axis=1)
            out.ee_candidates = [ee[i] for i in np.flatnonzero(keep)]
        if len(fv):
            F = self.faces
            flo = np.minimum(np.minimum(lo[F[:, 0]], lo[F[:, 1]]), lo[F[:, 2]])
            fhi = np.maximum(np.maximum(hi[F[:, 0]], hi[F[:, 1]]), hi[F[:, 2]])
            f, v = fv_ids[:, 0], fv_ids[:, 1]
            keep = np.all((flo[f] <= hi[v]) & (lo[v] <= fhi[f]), axis=1)
            out.fv_candidates = [fv[i] for i in np.flatnonzero(keep)]
        if ev:
            out.ev_candidates = ev
        if vv:
            out.vv_candidates = vv
        return out
