"""A character's contact from its config: the surface that collides, its colliders and
ground, the barrier's reach, and each frame's positions (docs/config.md "contact").

The colliding surface is the render surface as written (primary points plus
``mask * E u_c``: an affine map of the solve's unknowns), welded at split seams: what the
viewer sees never passes through anything, whatever the gap between the render surface
and the sim mesh's boundary (a voxel lattice's boundary stands up to a cell off it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from secondary.contact import (DEFAULT_DISTANCE_FRACTION, ContactPotential, ContactSettings,
                               ContactSurface, Obstacles)

from ..errors import InputError

__all__ = ["ContactSetup", "contact_setup", "check_contact_config"]


@dataclass
class ContactSetup:
    """What a character's contact needs, in metres and world space.

    Attributes
    ----------
    settings : ContactSettings
    surface : ContactSurface
    base : (F, k, 3) float
        The collision vertices with no secondary motion, per simulated frame.
    obstacle_faces : (f, 3) int
    obstacle_points : (F, no, 3) float
    info : dict
        The report's setup facts (stage units).
    """

    settings: ContactSettings
    surface: ContactSurface
    base: np.ndarray
    obstacle_faces: np.ndarray
    obstacle_points: np.ndarray
    info: dict

    def potential(self, size: float) -> ContactPotential:
        obstacles = None
        if self.obstacle_points.shape[1]:
            obstacles = Obstacles(self.obstacle_faces, self.obstacle_points.shape[1])
        return ContactPotential(self.surface, self.settings, obstacles=obstacles, size=size)

    def rig_warnings(self, frames) -> list:
        """Where the rig-only motion already intersects (itself, with a collider, or
        below the ground): what ``secondary check`` warns about (the run excludes
        those pairs, docs/config.md "contact")."""
        cp = self.potential(1.0)
        ipctk = cp._ipc
        crossing, below = [], []
        for i, t in enumerate(frames):
            cp.base, cp.obstacle_V = self.base[i], self.obstacle_points[i]
            V = cp.positions(None)
            if ipctk.has_intersections(cp.mesh, V):
                crossing.append(float(t))
            if cp.ground is not None and np.any(cp.ground.heights(V[:cp.nb]) < 0.0):
                below.append(float(t))
        out = []
        if crossing:
            out.append(f"contact: the rig-only motion already intersects on "
                       f"{len(crossing)} frame(s) (first {crossing[0]:g}): those pairs are "
                       "excluded, not separated")
        if below:
            out.append(f"contact: the rig-only motion is below the ground on "
                       f"{len(below)} frame(s) (first {below[0]:g}): those points are "
                       "excluded from the ground")
        return out

    def frame(self, i: int):
        """(base (k, 3), obstacles (no, 3)) of simulated frame ``i``."""
        return self.base[i], self.obstacle_points[i]


def check_contact_config(cfg, prim: str, config_path, simulated: set) -> None:
    """Refusals before anything is built: a subspace, preroll, a simulated collider."""
    c = cfg.contact
    key = f"{prim}: contact"
    if cfg.subspace is not None:
        raise InputError("'contact' and 'subspace' cannot be combined yet (a reduced "
                         "solve does not keep a barrier's guarantee): remove one of "
                         "'contact' and 'subspace'", config_path, key)
    if cfg.preroll:
        raise InputError("'contact' and 'preroll' cannot be combined yet (the preroll's "
                         "rig has no rendered pose to collide): remove one", config_path,
                         key)
    for sp in c.colliders:
        if sp in simulated:
            raise InputError(f"collider {sp} is itself simulated: two simulated characters "
                             "do not collide with each other (they are simulated in turn); "
                             "name a mesh that is not simulated", config_path,
                             f"{key}.colliders")


def contact_setup(cfg, primary_points, rest_points, triangles, E, to_m: float, up,
                  size_m: float, colliders=None) -> ContactSetup:
    """The contact of one character.

    Parameters
    ----------
    cfg : ContactConfig
    primary_points : (F, r, 3) float
        The render points' primary motion per simulated frame (world, stage units).
    rest_points : (r, 3) float
        World, stage units.
    triangles : (f, 3) int
    E : (r, n) sparse
        Render points from sim vertices, the mask applied.
    to_m : float
        metersPerUnit.
    up : (3,) float or None
        The stage's up axis (None: no ground is possible).
    size_m : float
        The body's bounding-box diagonal at rest (metres).
    colliders : pipeline.usd.Colliders or None
        Their points per simulated frame.
    """
    d_hat = cfg.distance * to_m if cfg.distance is not None else \
        DEFAULT_DISTANCE_FRACTION * size_m
    ground = None
    if cfg.ground_height is not None:
        if up is None:
            raise InputError("contact.ground needs the stage's up axis")
        ground = tuple(float(v) for v in up)
    settings = ContactSettings(distance=d_hat, self_contact=cfg.self_contact,
                               ground_normal=ground,
                               ground_height=(cfg.ground_height or 0.0) * to_m)
    surface = ContactSurface.from_embedding(np.asarray(rest_points) * to_m, triangles, E)
    P = np.asarray(primary_points, float) * to_m
    base = np.empty((len(P), surface.n_vertices, 3))
    base[:, surface.points] = P
    if colliders is not None and colliders.points.shape[1]:
        faces, obs = colliders.faces, colliders.points * to_m
    else:
        faces, obs = np.zeros((0, 3), np.int64), np.zeros((len(P), 0, 3))
    info = {"surface": "render", "distance": d_hat / to_m, "self": bool(cfg.self_contact),
            "ground": cfg.ground_height, "colliders": list(cfg.colliders),
            "collision_vertices": int(surface.n_vertices),
            "collider_vertices": int(obs.shape[1]), "meters_per_unit": float(to_m)}
    return ContactSetup(settings, surface, base, faces, obs, info)
