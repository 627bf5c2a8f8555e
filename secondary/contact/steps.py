"""``CollisionFreeSteps``: where the line search of :class:`ContactPotential` may go.

The largest collision-free step along a Newton direction (the toolkit's CCD on the swept
candidates, the ground's exactly, and the cheap cases that need no CCD at all), and where
Newton starts a step (:meth:`CollisionFreeSteps.feasible_start`). A mixin of
:class:`secondary.contact.potential.ContactPotential`: it reads that class's
collision mesh, candidate cache, settings and statistics.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..linsolve import make_spd_solver
from .frames import PathFrame, moved

__all__ = ["CollisionFreeSteps", "CCD_START_FLOOR", "MAX_SWEEP", "CCD_PIECE", "translate_of"]


#: a CCD query whose start has a pair closer than this fraction of ``d_hat`` is refused
#: (step 0) before it reaches Tight Inclusion: a pair at a distance of round-off (5e-17 m,
#: an edge of the rig's pose lying on another) made its zero-time-of-impact refinement
#: allocate 24 GB for one edge-edge query, while 1e-14 m and more took 0.1 ms
CCD_START_FLOOR = 1e-9
#: the longest sweep handed to the toolkit, in body sizes: a longer step is cut to it
#: first (a hash grid's cells grow with the mean displacement, and its candidates with
#: them, to every pair of the mesh)
MAX_SWEEP = 10.0
#: the longest vertex move one CCD query is handed, in mean edge lengths of the collision
#: surface: a longer path is measured in equal pieces, in order, up to the first impact.
#: A swept broad phase's candidates grow faster than its sweep (a sheet moving along
#: itself meets every primitive its boxes pass: on the contact demo a 1.2 cm sweep gives
#: about 5,000 candidates, 5 cm 20,000 to 70,000 and 15 cm 150,000 to 250,000), while a
#: broad phase costs about 6 ms whatever it finds; see bench/README.md, "Contact"
CCD_PIECE = 2.0
#: at most this many pieces a path (a longer path has longer pieces: a step of
#: ``MAX_SWEEP`` body sizes is not measured in thousands of broad phases)
MAX_PIECES = 32
#: the longest vertex move, in mean edge lengths of the collision surface, up to which a
#: CCD piece first looks for a pair close enough to meet (none: no narrow phase). Past
#: it, some pair always is (the surface's own neighbours that share no vertex are about
#: an edge apart), and the distance pass over the piece's candidates only checks that
#: none touches: on the contact demo, pieces with a reach below 5 mm found no pair in
#: 23% to 30% of cases, longer ones never, while their distance pass cost 3 to 5 ms
NEAR_TEST_MOVE = 0.25
#: the longest vertex move, in ``d_hat``, of the start path's first stretch, checked
#: alone where the last step ended in contact (:meth:`CollisionFreeSteps._prefix`)
PREFIX_MOVE = 1.0
#: the share of the least distance at a path's start that its reach may use and still be
#: taken as collision free without a query (a margin for round-off: the start is a
#: translate of where that distance was measured)
CLEAR_SHARE = 0.999
#: steps solved with the barrier at once after a solve without it was dropped, doubling
#: with each drop in a row up to ``FREE_BACKOFF_MAX`` (:meth:`CollisionFreeSteps.may_follow`)
FREE_BACKOFF = 1
FREE_BACKOFF_MAX = 8
#: the held start's pull towards ``u_c`` (:meth:`CollisionFreeSteps._held`), a share of
#: the fit's mean diagonal: small enough that the fit keeps the surface within microns,
#: large enough to fix the dofs no surface vertex moves
HOLD_WEIGHT = 1e-6


def _reach(dV: np.ndarray) -> float:
    """How much closer two primitives can get when their vertices move by ``dV`` (k, 3):
    twice the longest move (and a hair more, for round-off)."""
    return 2.000001 * float(np.sqrt(np.max(np.einsum("ij,ij->i", dV, dV), initial=0.0)))


def translate_of(V0: np.ndarray, V1: np.ndarray, clear: float | None) -> bool:
    """Whether ``V1`` (k, 3) is ``V0`` moved by a common translation (which changes no
    distance) and by less than ``CLEAR_SHARE`` of ``clear``, the least distance of a pair
    at ``V0``: then no pair of ``V0`` meets on the way (none can close that much)."""
    if clear is None or V0.shape != V1.shape:
        return False
    if not len(V0):
        return True
    return _reach(V1 - moved(V0, V1)) < CLEAR_SHARE * clear


class CollisionFreeSteps:
    """The line search's side of the contact potential (see the module docstring)."""

    def max_step(self, u_c: np.ndarray, d: np.ndarray) -> float:
        """The largest step in [0, 1] along ``d`` from ``u_c`` that is collision free
        (the toolkit's CCD, rescaled; the ground's exactly).

        Guards before the toolkit sees the step: a non-finite ``u_c`` or ``d`` gives 0;
        a step moving some vertex more than ``MAX_SWEEP`` body sizes is measured over
        that length only; a start with a pair closer than ``CCD_START_FLOOR * d_hat``
        gives 0 (no step can be certified from there). Each is counted in ``stats``
        (``ccd_refused``, ``ccd_clipped``)."""
        t0, b0 = time.perf_counter(), self.stats["broad_phase_seconds"]
        try:
            return self._max_step(u_c, d)
        finally:  # its swept broad phase is counted as broad phase
            self.stats["ccd_seconds"] += (time.perf_counter() - t0
                                          - (self.stats["broad_phase_seconds"] - b0))

    def is_clear(self, u_c: np.ndarray) -> bool:
        """Whether no pair and no ground point is closer than ``d_hat`` at ``u_c``: the
        barrier and its derivatives are zero there."""
        return self.active_pairs(u_c) == 0

    def may_follow(self) -> bool:
        """Whether to solve this step without the barrier first: the last step ended
        with no pair and no ground point closer than ``d_hat`` (:meth:`follows` may then
        keep that solve), and no recent solve so tried was dropped. After a dropped one
        the next ``FREE_BACKOFF`` steps (doubling with each drop in a row, up to
        ``FREE_BACKOFF_MAX``) are solved with the barrier at once: a body that keeps
        ending just outside ``d_hat`` and landing inside it would otherwise pay both
        solves every step. Counts those steps down (call it once a step)."""
        if self._free_skip > 0:
            self._free_skip -= 1
            return False
        return self._last is not None and self._last_free

    def follows(self, u1: np.ndarray) -> bool:
        """Whether the step's solve without the barrier, ``u1``, is its solve with it:
        the path to ``u1`` from where the last step ended (the body's translation or
        affine map, then straight: :class:`PathFrame`) is collision free, as Newton's
        start check asks of a start (:meth:`_continues`), and ``u1`` is clear (no pair,
        no ground point closer than ``d_hat``). The barrier and its derivatives are then
        zero around ``u1``, which is a minimiser of the energy with the barrier too,
        reached without crossing a pair. Counted in ``stats`` (``free_steps``,
        ``free_misses``)."""
        ok = self._continues(u1, consume=False) and self.is_clear(u1)
        self.stats["free_steps" if ok else "free_misses"] += 1
        self._free_backoff = 0 if ok else min(FREE_BACKOFF_MAX,
                                              max(FREE_BACKOFF, 2 * self._free_backoff))
        self._free_skip = self._free_backoff
        return ok

    def _max_step(self, u_c: np.ndarray, d: np.ndarray) -> float:
        self._segment = None
        if not (np.all(np.isfinite(u_c)) and np.all(np.isfinite(d))):
            self.stats["ccd_refused"] += 1
            return 0.0
        V0 = self.positions(u_c)
        dV = (self.S @ d).reshape(-1, 3)
        sweep = float(np.max(np.abs(dV))) if dV.size else 0.0
        if self._clear_of(u_c, dV):
            # no pair can meet: every pair not closer than d_hat is at least d_hat apart
            a = 1.0
            if self.ground is not None:
                V1 = V0[:self.nb] + dV
                a = self.ground.step_bound(V0[:self.nb], V1, self._ground_on,
                                           self.settings.ccd_rescale)
            if a < 1.0:
                self.stats["ccd_cuts"] += 1
            return a
        scale = 1.0
        if sweep > MAX_SWEEP * self.size:
            scale = MAX_SWEEP * self.size / sweep
            self.stats["ccd_clipped"] += 1
        V1 = self.positions(u_c + scale * d)
        pieces = []
        a = self._path_bound(V0, V1, pieces, self.clearance(u_c))
        if a is None:
            self.stats["ccd_refused"] += 1
            return 0.0
        # each piece's candidates give the collisions of the line search's trials on it
        self._segment = (u_c, d, scale, pieces)
        if self.ground is not None:
            a = min(a, self.ground.step_bound(V0[:self.nb], V1[:self.nb], self._ground_on,
                                              self.settings.ccd_rescale))
        a *= scale
        if a < 1.0:
            self.stats["ccd_cuts"] += 1
        return a

    def _path_bound(self, V0: np.ndarray, V1: np.ndarray, pieces: list,
                    clear: float | None = None) -> float | None:
        """The collision-free fraction of the straight path from ``V0`` to ``V1``: the
        toolkit's CCD on pieces whose longest vertex move is at most ``CCD_PIECE`` mean
        edge lengths (or ``d_hat``s, when larger), in order, up to the first impact.
        None when the path starts with a pair closer than ``CCD_START_FLOOR * d_hat``
        (no step can be certified from there). Appends ``(lo, hi, candidates)`` for each
        piece measured (fractions of the path; candidates inflated by ``d_hat / 2``).
        ``clear``: a lower bound on every pair's distance at ``V0`` that is exact below
        ``d_hat`` (:meth:`clearance`), when known: the first piece's touching test then
        needs no distance pass (a lower bound below ``d_hat`` only asks for CCD where
        the exact distance might not)."""
        dV = V1 - V0
        piece = CCD_PIECE * max(self.mean_edge, self.d_hat)
        n = min(MAX_PIECES, max(1, int(np.ceil(0.5 * _reach(dV) / piece))))
        floor = CCD_START_FLOOR * self.d_hat
        for k in range(n):
            lo, hi = k / n, (k + 1) / n
            A = V0 if k == 0 else np.asfortranarray(V0 + lo * dV)
            B = V1 if k == n - 1 else np.asfortranarray(V0 + hi * dV)
            tb = time.perf_counter()
            cand = self._broad.query(A, B, 0.5 * self.d_hat)
            self.stats["broad_phase_seconds"] += time.perf_counter() - tb
            pieces.append((lo, hi, cand))
            reach = _reach(B - A)
            if k == 0 and clear is not None and (clear < self.d_hat or clear >= reach):
                # the start's collisions answer both tests: a pair at ``clear`` is
                # closer than ``reach``, or none can meet
                near = clear if clear < reach else np.inf
            elif reach < 2.0 * NEAR_TEST_MOVE * self.mean_edge:
                # pairs farther apart than twice the longest vertex move cannot meet
                near = self._nearest(cand, A, reach)
            else:  # some pair can: only whether one touches
                near = min(self._nearest(cand, A, 0.0), reach)
            if near < floor:
                # not on a later piece (the pieces before kept every pair short of
                # touching): a conservative bound all the same
                return None if k == 0 else self.settings.ccd_rescale * lo
            if near == np.inf:
                continue
            t = float(cand.compute_collision_free_stepsize(self.mesh, A, B, 0.0, self._ccd))
            if t < 1.0:
                return lo + t * (hi - lo)
        return 1.0

    def _clear_of(self, u_c: np.ndarray, dV: np.ndarray) -> bool:
        """Whether no pair can meet on the step ``dV`` (the body's collision vertices'
        moves) from ``u_c``, from the collisions at ``u_c`` alone: every pair closer
        than ``d_hat`` is one of them (their candidates cover it), so all pairs are at
        least ``clear`` apart (the least of theirs, else ``d_hat``), and two primitives
        whose vertices move by at most ``s`` close by at most ``2 s``. Newton's iterate
        has them already (its gradient built them); most steps of a frame move the
        surface by microns against a millimetre, and skip the swept broad phase, the
        distance pass and CCD."""
        if not dV.size:
            return True
        reach = _reach(dV)
        if not reach < self.d_hat:
            return False
        clear = self.clearance(u_c)
        return reach < clear and clear >= CCD_START_FLOOR * self.d_hat

    def clearance(self, u_c: np.ndarray) -> float:
        """A lower bound on the distance of every pair at ``u_c`` (metres): the least of
        its collisions (every pair closer than ``d_hat`` is one of them), else ``d_hat``."""
        V, coll = self._collisions(u_c)
        return float(np.sqrt(coll.compute_minimum_distance(self.mesh, V))) if len(coll) \
            else self.d_hat

    def _nearest(self, cand, V0, reach: float) -> float:
        """The least distance at ``V0`` of ``cand``'s pairs closer than ``reach`` (or the
        CCD floor), inf when none is."""
        near = self._ipc.NormalCollisions()
        near.build(cand, self.mesh, V0, max(reach, CCD_START_FLOOR * self.d_hat))
        return float(np.sqrt(near.compute_minimum_distance(self.mesh, V0))) if len(near) else np.inf

    def feasible_start(self, u_c: np.ndarray) -> tuple[np.ndarray, bool]:
        """Where Newton starts from ``u_c`` (last step's on this step's pose): ``u_c`` if
        the path to it from where the last step ended (the body's translation or affine
        map, on which no pair touches, then straight) is collision free and no pair
        excluded then is kept now; else the held start (:meth:`_held`) if the same holds of it;
        else ``u_c`` if the straight path to it from the rig's pose (``u_c = 0``, always
        feasible) is collision free; else the largest collision-free fraction of the
        latter. Returns the start and whether it was cut."""
        if not np.any(u_c):
            return u_c, False
        last, clear = self._last, self._last_clear
        if self._continues(u_c):
            return u_c, False
        if self._may_leave(last):
            held = self._held(last[0], u_c)
            if self._path_from(last[0], self.positions(held), clear):
                self.stats["start_holds"] += 1
                return held, False
        a = self.max_step(np.zeros_like(u_c), u_c)
        if a >= 1.0:
            return u_c, False
        self.stats["start_cuts"] += 1
        return a * u_c, True

    def _held(self, V0: np.ndarray, u_c: np.ndarray) -> np.ndarray:
        """The secondary motion that keeps the body's surface where the last step ended
        (``V0``, moved by the common translation to ``u_c``'s surface): the least-squares
        fit ``min |S u - (W0 - base)|^2 + eps |u - u_c|^2`` (``eps`` a ``HOLD_WEIGHT``
        share of ``W^T W``'s mean diagonal keeps the dofs no surface vertex sees at
        ``u_c``'s). Where the rig's pose moves the body into what its last end rested
        on, ``u_c`` on the new pose intersects, and the rig pose's path to it is cut to
        a fraction that shrinks the whole body's secondary motion; this start keeps the
        surface resting where it was and every other dof where it was (on the contact
        demo's four such frames 87 Newton iterations against 109). It is off the rig's
        constraint (``|Q^T u|`` up to 8e-2 on the demo): Newton's steps return onto it,
        and a step whose return climbs gets no line search (``newton``). Fitted on the
        constraint instead, the start pulled the surface away from where it rested and
        the same frames took 134 iterations (bench/README.md, stop 25)."""
        W0 = moved(V0[:self.nb], self.positions(u_c)[:self.nb])
        if self._hold is None:  # the fit's matrix is the shot's: factorised once
            WtW = sp.csc_matrix(self.surface.W.T @ self.surface.W)
            eps = HOLD_WEIGHT * float(WtW.diagonal().mean())
            solver = make_spd_solver()
            solver.factor(sp.csc_matrix(WtW + eps * sp.identity(WtW.shape[0])))
            self._hold = (solver, eps)
        solver, eps = self._hold
        rhs = self.surface.W.T @ (W0 - self.base) + eps * u_c.reshape(-1, 3)
        return np.asarray(solver.solve(rhs), dtype=float).reshape(-1)

    def _may_leave(self, last) -> bool:
        """Whether a start may be checked along a path from ``last`` (where the last
        step ended): no pair excluded then is kept now, no ground point under the
        ground then is above it now, and the same vertices."""
        if last is None:
            return False
        V0, (ee, fv), ground_on = last
        return (ee <= self._excluded[0] and fv <= self._excluded[1]
                and not np.any(self._ground_on & ~ground_on)
                and V0.shape[0] == self.nb + self.no)

    def _path_from(self, V0: np.ndarray, V1: np.ndarray, clear: float | None) -> bool:
        """Whether a path from ``V0`` to ``V1`` is collision free: the body's translation
        or affine map, which no pair can touch on, then the straight path from there
        (:class:`PathFrame`; the translation's where the map's leg dips under the
        ground); the ground's exactly (the points above it at the legs' ends: heights
        change linearly along each), the pairs' by CCD where they can meet
        (``clear``: the least distance of a pair at ``V0``, None: not known)."""
        t0, b0 = time.perf_counter(), self.stats["broad_phase_seconds"]
        floor = CCD_START_FLOOR * self.d_hat
        # the ground: a straight path between two points above a plane stays above it
        ok = self.ground is None or bool(np.all(
            self.ground.heights(V1[:self.nb])[self._ground_on] > floor))
        if ok and not translate_of(V0, V1, clear):
            # (a path that no pair can close by its least distance is collision free:
            # what its CCD would find, without its broad phase; the body translating)
            path = PathFrame(V0, V1)
            if path.kind == "affine" and self.ground is not None and not np.all(
                    self.ground.heights(path.start[:self.nb])[self._ground_on] > floor):
                # the map's image of where the last step ended dips under the ground
                # (feet resting on it as the body squashes): the translate path
                path = PathFrame(V0, V1, affine=False)
            W0 = path.start
            f = self._prefix(W0, V1, clear)
            if clear is not None:  # a bound at W0 (the distances at V0 less the map's)
                clear = path.shrink * clear
            if f < 1.0:  # its first stretch first: a pair in contact stops it there
                ok = self._path_bound(W0, np.asfortranarray(W0 + f * (V1 - W0)), [],
                                      clear) == 1.0
            ok = ok and self._path_bound(W0, V1, [], clear) == 1.0
        self.stats["ccd_seconds"] += (time.perf_counter() - t0
                                      - (self.stats["broad_phase_seconds"] - b0))
        return ok

    def _prefix(self, W0: np.ndarray, V1: np.ndarray, clear: float | None) -> float:
        """The fraction of the start path from ``W0`` to ``V1`` checked first, alone,
        where the last step ended with pairs in contact (closer than ``d_hat``): a
        stretch over which every vertex moves up to ``PREFIX_MOVE`` ``d_hat``. Such a
        pair (a few microns apart on the contact demo) stops the path within microns of
        its start unless the path keeps it apart, and that short stretch's query costs
        a fraction of the whole path's (its broad phase finds the pairs near, not the
        surface's own neighbours along a centimetre sweep: 0.1 s on the demo's impact
        frames). 1: no prefix."""
        if clear is None or not clear < self.d_hat:
            return 1.0
        move = 0.5 * _reach(V1 - W0)
        return min(1.0, PREFIX_MOVE * self.d_hat / move) if move > 0.0 else 1.0

    def _continues(self, u_c: np.ndarray, consume: bool = True) -> bool:
        """Whether the path to ``u_c`` from where the last step ended is collision free
        (:meth:`_path_from`) and may be checked (:meth:`_may_leave`).
        ``consume``: forget that end (the next start is checked from the rig's pose
        unless a step ends again)."""
        last, clear = self._last, self._last_clear
        if consume:
            self._last = self._last_clear = None
        return self._may_leave(last) and self._path_from(last[0], self.positions(u_c), clear)
