"""``ContactPotential``: the IPC barrier as a term of the incremental potential in ``u_c``.

    E_c(u_c) = kappa * ( sum_k b(d_k^2, d_hat^2) + sum_i b(h_i^2, d_hat^2) )

over the toolkit's point-triangle and edge-edge collisions of the collision vertices
``V(u_c) = base + W u_c`` (:mod:`secondary.contact.surface`) with themselves (``self``)
and with kinematic obstacles, and the heights ``h_i`` of the vertices above a ground
plane. Its gradient is ``S^T dE/dV`` and its Hessian ``S^T H_V S`` (``S = W (x) I_3``),
exact or with the toolkit's per-collision PSD projection (:meth:`hessian`).

The rule for what the rig itself does (:meth:`begin_step`): at the start of each step,
with no secondary motion (``u_c = 0``: the rig's pose and the obstacles where they are in
this step), the edge-edge and point-triangle pairs that touch (closer than
``CCD_START_FLOOR * d_hat``) and the vertices at or below the ground are excluded for the
step and counted, with the edge-triangle pairs that intersect there. Every other pair
keeps its barrier and its CCD, those the rig puts closer than ``d_hat`` included. So
``u_c = 0`` is always a valid start (every remaining distance positive), every iterate
after it stays so (the line search starts from the largest collision-free step), and an
intersection of the rig's pose can neither spread to new pairs nor be crossed anew: the
result has no intersection the rig-only motion lacks but through pairs the rig's pose
makes touch. With self-contact, the pairs closer than ``d_hat`` at rest are neighbours
and never collide (a crease of the rest shape is not a contact).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .barrier import GroundPlane
from .candidate_cache import CACHE_RADIUS, CandidateCache
from .deps import require_ipctk
from .pairs import (block_filter, candidates, intersecting_pairs, pair_arrays, pair_sets,
                    pairs_closer)
from .settings import ContactSettings
from .steps import CCD_START_FLOOR, MAX_SWEEP, CollisionFreeSteps, translate_of
from .surface import ContactSurface, Obstacles

__all__ = ["ContactPotential", "Obstacles", "CCD_TOLERANCE", "CCD_MAX_ITERATIONS",
           "CCD_START_FLOOR", "MAX_SWEEP"]

#: Tight Inclusion's tolerance and iteration cap (the toolkit's defaults, 1e-6 and 1e7,
#: spent 1.5 s a query on a bar resting on a slab; these take milliseconds and stay
#: conservative: a query that hits the cap returns a smaller step)
CCD_TOLERANCE = 1e-4
CCD_MAX_ITERATIONS = 10_000
#: collision sets kept (a line search's energies at the iterate and at its trial)
CACHED = 3


class ContactPotential(CollisionFreeSteps):
    """The contact term of one body.

    Parameters
    ----------
    surface : ContactSurface
    settings : ContactSettings
    obstacles : Obstacles or None
    size : float
        The scene's bounding-box diagonal (metres), for the stiffness rule.
    mean_mass : float
        Average lumped mass per dof (kg), for the stiffness rule.
    """

    def __init__(self, surface: ContactSurface, settings: ContactSettings,
                 obstacles: Obstacles | None = None, size: float = 1.0,
                 mean_mass: float = 1.0):
        ipctk = require_ipctk()
        self._ipc = ipctk
        self.surface = surface
        self.settings = settings
        self.d_hat = float(settings.distance)
        self.nb = surface.n_vertices
        self.obstacles = obstacles
        no = 0 if obstacles is None else obstacles.n_vertices
        self.no = no
        faces = surface.faces
        if obstacles is not None and len(obstacles.faces):
            faces = np.vstack([faces, obstacles.faces + self.nb]).astype(np.int32)
        self.faces = np.ascontiguousarray(faces, dtype=np.int32)
        self.edges = np.ascontiguousarray(ipctk.edges(self.faces), dtype=np.int32)
        rest = surface.rest if no == 0 else np.vstack([surface.rest, np.zeros((no, 3))])
        self.mesh = ipctk.CollisionMesh(np.asfortranarray(rest), self.edges, self.faces)
        # the body's mean edge length at rest (the length of one CCD query's pieces)
        body = self.edges[np.all(self.edges < self.nb, axis=1)]
        lengths = np.linalg.norm(surface.rest[body[:, 0]] - surface.rest[body[:, 1]], axis=1)
        self.mean_edge = float(np.mean(lengths)) if len(body) else 0.0
        if settings.self_contact:
            self._base_filter = ipctk.make_static_obstacle_filter(self.nb)
        else:
            patches = np.r_[np.zeros(self.nb), np.ones(no)].astype(np.int32)
            self._base_filter = ipctk.make_vertex_patches_filter(patches)
        self.mesh.can_collide = self._base_filter
        # the step's excluded pairs (edge, edge) and (face, vertex): see _exclude; with
        # self-contact, the body's pairs closer than d_hat at rest are neighbours (never
        # collide): a crease of the rest shape is no contact
        self._excluded = (frozenset(), frozenset())
        if settings.self_contact:
            far = surface.rest.max(axis=0) + 10.0 * (np.ptp(surface.rest, axis=0).max() + 1.0)
            V = np.asfortranarray(np.vstack([surface.rest, np.tile(far, (no, 1))]))
            near = pairs_closer(ipctk, self.mesh, self.edges, self.faces, V, self.d_hat,
                                self._candidates(V, None, 0.5 * self.d_hat))
            block = block_filter(ipctk, self.edges, self.faces, near)
            if block is not None:
                self._base_filter = self._base_filter & block
                self.mesh.can_collide = self._base_filter
        # one broad phase reused while the surface stays near it (candidate_cache.py)
        self._broad = CandidateCache(ipctk, self.mesh, CACHE_RADIUS * self.d_hat)
        self.ground = None
        if settings.ground_normal is not None:
            self.ground = GroundPlane(settings.ground_normal, settings.ground_height)
        self.S = surface.S
        self.ST = sp.csr_matrix(self.S.T)
        self.barrier = ipctk.BarrierPotential(self.d_hat, 1.0)
        # Tight Inclusion with a bounded effort: past its iteration cap it returns a
        # conservative (smaller) time of impact, never a larger one
        self._ccd = ipctk.TightInclusionCCD(CCD_TOLERANCE, CCD_MAX_ITERATIONS,
                                            settings.ccd_rescale)
        self.size = float(size)
        self.mean_mass = float(mean_mass)
        self.kappa = 0.0        # 0: not yet set (the first step sets it)
        self.kappa_max = 0.0
        # positions: the frame set last (end) and the one before (start)
        self._frame_start = self._frame_end = None
        self.base = None
        self.obstacle_V = np.zeros((no, 3))
        self._ground_on = np.ones(self.nb, dtype=bool)
        self._cache, self._segment = [], None
        self._prev_min_distance = None
        self._last = None  # (V, excluded, ground_on) where the last step ended
        self._last_clear = None  # the least distance of a pair there (None: not known)
        self._last_free = False  # no pair nor ground point closer than d_hat there
        self._free_skip = self._free_backoff = 0  # steps.py, may_follow
        self._rig_last = None  # (V, least distance) of the last rig pose, none touching
        self._hold = None  # the held start's factorised fit (steps.py, _held)
        self.reset_stats()

    def set_frame(self, base: np.ndarray | None, obstacles: np.ndarray | None = None) -> None:
        """This frame's surface with no secondary motion (k, 3) (None: ``X + u_r`` of a
        sim boundary) and obstacle vertices (no, 3), metres. The frame before is kept
        as the start of its substeps (linear in between, as the rig)."""
        end = (None if base is None else np.asarray(base, float).reshape(-1, 3),
               np.zeros((self.no, 3)) if obstacles is None
               else np.asarray(obstacles, float).reshape(self.no, 3))
        self._frame_start = end if self._frame_end is None else self._frame_end
        self._frame_end = end

    def hold(self) -> None:
        """Start the next frame's substeps where the last frame set ends (a restart)."""
        self._frame_start, self._last, self._last_clear = self._frame_end, None, None
        self._rig_last = None

    def forget_path(self) -> None:
        """The next start is checked from the rig's pose (a frame retried, a restart)."""
        self._last = self._last_clear = self._rig_last = None

    def begin_step(self, fraction: float, X: np.ndarray, u_r: np.ndarray) -> None:
        """Fix the step's surface and obstacles (at ``fraction`` of the frame) and its
        excluded pairs. ``X``, ``u_r`` (3n,): rest positions and the step's rig
        displacement (used for a sim-boundary surface)."""
        t0 = time.perf_counter()
        if self._frame_end is None:
            self.set_frame(None)
        (b0, o0), (b1, o1) = self._frame_start, self._frame_end
        if b1 is None:
            sv = self.surface.sim_vertices
            self.base = (np.asarray(X) + np.asarray(u_r)).reshape(-1, 3)[sv]
        else:
            self.base = b0 + fraction * (b1 - b0)
        self.obstacle_V = o0 + fraction * (o1 - o0)
        self._cache, self._segment = [], None
        self._prev_min_distance = None
        self._exclude(self.positions(None))
        self.stats["seconds"] += time.perf_counter() - t0

    def _exclude(self, V: np.ndarray) -> None:
        """The exclusion rule at the rig's pose ``V``: the edge-edge and point-triangle
        pairs that touch there (closer than ``CCD_START_FLOOR * d_hat``: an edge lying on
        another, which no CCD can start from) and the points at or below the ground
        there are dropped for the step (each pair itself: the toolkit's vertex filters
        would drop every pair whose vertex pairs are all blocked, far more than these);
        the other pairs closer than ``d_hat`` keep their barrier and their CCD, so that
        an intersection of the rig's pose can neither spread nor be crossed anew. The
        touching pairs and the edge-triangle pairs that intersect there are counted. A
        pose that is the last step's moved by a common translation and by less than that
        pose's least distance otherwise, where nothing touched or crossed, keeps its
        (empty) result without the queries: no pair can have met on the way."""
        ipctk = self._ipc
        self._excluded = (frozenset(), frozenset())
        last, self._rig_last = self._rig_last, None
        if last is not None and translate_of(last[0], V, last[1]):
            # no pair touched at the last step's rig pose, none crossed another there,
            # and this pose is that one moved less than its least distance (less a
            # common translation): none touches or crosses here either
            touch, n_excluded = (frozenset(), frozenset()), 0
            self._rig_last = last
        else:
            cand = self._candidates(V, None, 0.5 * self.d_hat)
            touch = pairs_closer(ipctk, self.mesh, self.edges, self.faces, V,
                                 CCD_START_FLOOR * self.d_hat, cand)
            n_excluded = len(touch[0]) + len(touch[1])
            if ipctk.has_intersections(self.mesh, V):
                n_excluded += len(self.intersecting_pairs(V))
            elif not n_excluded:
                near = ipctk.NormalCollisions()
                near.build(cand, self.mesh, V, self.d_hat)
                clear = float(np.sqrt(near.compute_minimum_distance(self.mesh, V))) \
                    if len(near) else self.d_hat
                self._rig_last = (V.copy(), clear)
        self._excluded = touch
        self._broad.reset(touch)
        self._ground_on = np.ones(self.nb, dtype=bool)
        if self.ground is not None:
            below = self.ground.heights(V[:self.nb]) <= CCD_START_FLOOR * self.d_hat
            self._ground_on = ~below
            n_excluded += int(below.sum())
        self.stats["excluded"] = max(self.stats["excluded"], n_excluded)

    def _candidates(self, V0: np.ndarray, V1: np.ndarray | None, inflation: float):
        return candidates(self._ipc, self.mesh, V0, V1, inflation, self._excluded)

    def intersecting_pairs(self, V: np.ndarray) -> list:
        """``[(edge, face)]`` index pairs of edges crossing triangles at ``V``, among the
        pairs the base filter lets collide (sharing no vertex)."""
        return intersecting_pairs(self._ipc, self.edges, self.faces, V, self.nb, self.no,
                                  self.settings.self_contact)

    # -- the energy --------------------------------------------------------------------

    def positions(self, u_c: np.ndarray | None) -> np.ndarray:
        """(k + no, 3) collision vertices for the secondary displacement ``u_c`` (3n,)."""
        body = self.base if u_c is None else self.base + (self.S @ u_c).reshape(-1, 3)
        if self.no:
            return np.asfortranarray(np.vstack([body, self.obstacle_V]))
        return np.asfortranarray(body)

    def _collisions(self, u_c, candidates=None):
        """``(V, collisions)`` at ``u_c``: from the last few (a line search's trial is
        Newton's next iterate, bit for bit), else culled from ``candidates`` (a swept
        broad phase that covers ``u_c``), else from a broad phase at ``V``."""
        for entry in self._cache:
            if np.array_equal(entry[0], u_c):
                return entry[1], entry[2]
        t0 = time.perf_counter()
        V = self.positions(u_c)
        if candidates is None:
            candidates = self._broad.query(V, None, 0.5 * self.d_hat)
        coll = self._ipc.NormalCollisions()
        coll.build(candidates, self.mesh, V, self.d_hat)
        self._cache = [(np.array(u_c, copy=True), V, coll)] + self._cache[:CACHED - 1]
        self.stats["broad_phase_seconds"] += time.perf_counter() - t0
        return V, coll

    def _ground_active(self, V):
        if self.ground is None:
            return None
        return self._ground_on & self.ground.active(V[:self.nb], self.d_hat)

    def unit_energy(self, u_c: np.ndarray) -> float:
        """The barrier sum with ``kappa = 1``."""
        V, coll = self._collisions(u_c)
        t0 = time.perf_counter()
        E = float(self.barrier(coll, self.mesh, V)) if len(coll) else 0.0
        act = self._ground_active(V)
        if act is not None and act.any():
            E += self.ground.energy(V[:self.nb], act, self.d_hat)
        self.stats["barrier_seconds"] += time.perf_counter() - t0
        return E

    def energy(self, u_c: np.ndarray) -> float:
        return self.kappa * self.unit_energy(u_c) if self.kappa else 0.0

    def unit_gradient(self, u_c: np.ndarray) -> np.ndarray:
        """(3n,) gradient of :meth:`unit_energy`."""
        V, coll = self._collisions(u_c)
        t0 = time.perf_counter()
        g = np.zeros(3 * self.nb)
        if len(coll):
            g += self.barrier.gradient(coll, self.mesh, V)[:3 * self.nb]
        act = self._ground_active(V)
        if act is not None and act.any():
            g += self.ground.gradient(V[:self.nb], act, self.d_hat).ravel()
        out = self.ST @ g
        self.stats["barrier_seconds"] += time.perf_counter() - t0
        return out

    def gradient(self, u_c: np.ndarray) -> np.ndarray:
        if not self.kappa:
            return np.zeros(self.S.shape[1])
        return self.kappa * self.unit_gradient(u_c)

    def hessian(self, u_c: np.ndarray, project: bool = True) -> sp.csr_matrix | None:
        """(3n, 3n) Hessian, or None when no pair is active. ``project``: each
        collision's Hessian projected to PSD (clamped), the ground's weights too."""
        if not self.kappa:
            return None
        V, coll = self._collisions(u_c)
        act = self._ground_active(V)
        n_ground = 0 if act is None else int(act.sum())
        if not len(coll) and not n_ground:
            return None
        t0 = time.perf_counter()
        nb3 = 3 * self.nb
        H = sp.csr_matrix((nb3, nb3))
        if len(coll):
            method = self._ipc.PSDProjectionMethod.CLAMP if project else \
                self._ipc.PSDProjectionMethod.NONE
            H = sp.csr_matrix(self.barrier.hessian(coll, self.mesh, V, method))[:nb3, :nb3]
        if n_ground:
            H = H + self.ground.hessian(V[:self.nb], act, self.d_hat, project)
        out = self.kappa * sp.csr_matrix(self.ST @ H @ self.S)
        self.stats["barrier_seconds"] += time.perf_counter() - t0
        return out

    def difference(self, u_c, d, a) -> float:
        """``E_c(u_c + a d) - E_c(u_c)``."""
        if not self.kappa:
            return 0.0
        seg = self._segment
        if seg is not None and seg[0] is u_c and seg[1] is d and 0.0 <= a <= seg[2]:
            # a trial of the line search on the step CCD measured: the swept candidates
            # of the piece it lies on
            for lo, hi, cand in seg[3]:
                if lo * seg[2] <= a <= hi * seg[2]:
                    self._collisions(u_c + a * d, cand)
                    break
        return self.energy(u_c + a * d) - self.energy(u_c)

    def active_pairs(self, u_c) -> int:
        """Collisions (and ground points) closer than ``d_hat`` at ``u_c``."""
        V, coll = self._collisions(u_c)
        act = self._ground_active(V)
        return len(coll) + (0 if act is None else int(act.sum()))

    def min_distance(self, u_c) -> float:
        """The smallest distance of an active pair at ``u_c`` (metres; inf: none)."""
        V, coll = self._collisions(u_c)
        d = np.inf
        if len(coll):  # the toolkit gives it squared
            d = float(np.sqrt(coll.compute_minimum_distance(self.mesh, V)))
        act = self._ground_active(V)
        if act is not None and act.any():
            d = min(d, float(np.min(self.ground.heights(V[:self.nb])[act])))
        return d

    def init_stiffness(self, g_rest: np.ndarray, u_c: np.ndarray) -> None:
        """The toolkit's initial ``kappa`` (and its cap) balancing the barrier's gradient
        against the rest of the energy's ``g_rest`` (3n,) at ``u_c``; kept once set."""
        if self.kappa:
            return
        gb = self.unit_gradient(u_c)
        kappa, kmax = self._ipc.initial_barrier_stiffness(
            self.size, self.barrier.barrier, self.d_hat, self.mean_mass, g_rest, gb)
        self.kappa, self.kappa_max = float(kappa), float(kmax)

    def update_stiffness(self, u_c: np.ndarray) -> None:
        """The toolkit's adaptive rule: grow ``kappa`` while the smallest distance
        shrinks below its small fraction of the scene."""
        if not self.kappa:
            return
        d = self.min_distance(u_c)
        d2 = d * d  # the toolkit's rule takes squared distances, as its collisions give
        if np.isfinite(d2) and self._prev_min_distance is not None \
                and np.isfinite(self._prev_min_distance):
            self.kappa = float(self._ipc.update_barrier_stiffness(
                self._prev_min_distance, d2, self.kappa_max, self.kappa, self.size))
        self._prev_min_distance = d2

    def reset_stats(self) -> None:
        self.stats = {"active_pairs": 0, "min_distance": np.inf, "excluded": 0,
                      "ccd_cuts": 0, "start_cuts": 0, "ccd_refused": 0, "ccd_clipped": 0,
                      "free_steps": 0, "free_misses": 0, "start_holds": 0,
                      "constrained_share": None, "seconds": 0.0,
                      "broad_phase_seconds": 0.0, "ccd_seconds": 0.0,
                      "barrier_seconds": 0.0}

    def end_step(self, u_c: np.ndarray) -> None:
        """Record the step's active pairs and smallest distance at its result."""
        active = self.active_pairs(u_c)
        self.stats["active_pairs"] = max(self.stats["active_pairs"], active)
        self._last_free = active == 0
        self.stats["min_distance"] = min(self.stats["min_distance"], self.min_distance(u_c))
        self._last = (self.positions(u_c), self._excluded, self._ground_on.copy())
        # what lets the next start skip its swept query (steps.py, _continues)
        self._last_clear = self.clearance(u_c)

    def record_constrained_share(self, u_c: np.ndarray, Q: np.ndarray) -> None:
        """Record the share of the barrier's push at a step's result ``u_c`` that the
        rig's constraint takes: ``|Q^T g| / |g|`` for the barrier's gradient ``g`` (``Q``
        (3n, r): the constraint's orthonormal basis, whose span holds every force the
        constraint absorbs). Near 1 the secondary motion cannot move the body away from
        what it presses on, only the rig's own motion can (0: a constraint with no rows).
        The frame's is the largest of its steps; None while nothing is closer than
        ``d_hat``."""
        if not self.kappa or not self.active_pairs(u_c):
            return
        g = self.unit_gradient(u_c)
        norm = float(np.linalg.norm(g))
        if norm > 0.0:
            share = min(1.0, float(np.linalg.norm(Q.T @ g)) / norm) if Q.shape[1] else 0.0
            last = self.stats["constrained_share"]
            self.stats["constrained_share"] = share if last is None else max(last, share)

    def frame_stats(self) -> dict:
        s = dict(self.stats)
        s["kappa"] = self.kappa
        s["seconds"] += s["broad_phase_seconds"] + s["ccd_seconds"] + s["barrier_seconds"]
        return s

    def get_state(self) -> dict:
        """The barrier stiffness, its cap, the last frame's positions and where its last
        step ended."""
        state = {"contact_kappa": np.array(self.kappa), "contact_kappa_max":
                 np.array(self.kappa_max)}
        if self._frame_end is not None:
            b, o = self._frame_end
            if b is not None:
                state["contact_base"] = np.array(b)
            state["contact_obstacles"] = np.array(o)
        if self._last is not None:  # where the last step ended (the next start's path)
            V, pairs, g = self._last
            ee, fv = pair_arrays(pairs)
            state.update(contact_last=np.array(V), contact_last_ground=g.copy(),
                         contact_last_ee=ee, contact_last_fv=fv,
                         contact_last_free=np.array(self._last_free))
        state.update(contact_free_skip=np.array(self._free_skip),
                     contact_free_backoff=np.array(self._free_backoff))
        return state

    def set_state(self, state: dict) -> None:
        self.kappa = float(state["contact_kappa"])
        self.kappa_max = float(state["contact_kappa_max"])
        if "contact_obstacles" in state:
            b = state.get("contact_base")
            self._frame_end = (None if b is None else np.array(b, float),
                               np.array(state["contact_obstacles"], float))
            self._frame_start = self._frame_end
        self._prev_min_distance = None
        self._cache, self._segment, self._last, self._last_clear = [], None, None, None
        self._rig_last = None
        self._broad.reset(self._excluded)
        if "contact_last" in state:
            self._last = (np.asfortranarray(state["contact_last"], dtype=float),
                          pair_sets(state["contact_last_ee"], state["contact_last_fv"]),
                          np.array(state["contact_last_ground"], dtype=bool))
            self._last_free = bool(state.get("contact_last_free", False))
        self._free_skip = int(state.get("contact_free_skip", 0))
        self._free_backoff = int(state.get("contact_free_backoff", 0))

