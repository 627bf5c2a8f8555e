"""Small contact scenes: a soft bar whose middle handle drops and stops hard, so that
its flesh dips below the rig (by about 0.07 m) and into whatever is under it."""

from __future__ import annotations

import numpy as np

from pipeline.demo.bars import Bar, affine, material
from rigs import lbs_jacobian
from secondary.mesh.box import box_tets
from secondary.mesh.boundary import boundary_faces
from secondary.solver import Solver, SolverSettings
from secondary.tetmesh import TetMesh

DT = 1.0 / 24.0
DROP = 0.5      # the middle handle's drop (m)
FLOOR = -0.25 - DROP - 0.02   # 2 cm under the rig's lowest point
D_HAT = 0.01


def bar():
    return Bar(cells=(12, 2, 2), handles=3, length=3.0, width=0.5)


def drop(f: int) -> np.ndarray:
    """(3, 4) the middle handle's transform at frame ``f``: down by DROP over 0.25 s."""
    s = min(f * DT / 0.25, 1.0)
    return affine(t=(0.0, -DROP * np.sin(0.5 * np.pi * s) ** 2, 0.0))


def settings(**kw):
    return SolverSettings(time_step=DT, momentum_leaking=False, integrator="bdf2", **kw)


def bar_solver(b):
    return Solver(b.mesh, material("arap", 1e4, 0.4), b.J, settings())


def slab(top: float, size=(1.2, 0.3, 1.0), offset=(0.0, 0.0)):
    """A box (X, T) of the given size centred under the bar's middle (moved by ``offset``
    in x and z), its top at ``top``."""
    X, T = box_tets(3, 1, 2, size=size, origin=(1.5 - size[0] / 2 + offset[0],
                                                   top - size[1], -size[2] / 2 + offset[1]))
    return X, T


def slab_surface(top: float, size=(1.2, 0.3, 1.0)):
    """The slab's boundary: vertices (k, 3) and triangles (f, 3)."""
    X, T = slab(top, size)
    F = boundary_faces(T)
    verts, inv = np.unique(F, return_inverse=True)
    return X[verts], inv.reshape(-1, 3)


def bar_and_slab(top: float, offset=(0.0, 0.0)):
    """One body made of the bar and a slab under it (their own handles: the bar's three
    and one for the slab), for self-contact. Centred (no ``offset``), the bar's middle
    edges pass exactly through the slab's diagonals when the rig pushes it in."""
    b = bar()
    Xs, Ts = slab(top, offset=offset)
    n = b.mesh.n_vertices
    X = np.vstack([b.mesh.X, Xs])
    T = np.vstack([b.mesh.T, Ts + n])
    W = np.zeros((len(X), 4))
    W[:n, :3] = b.W
    W[n:, 3] = 1.0
    mesh = TetMesh(X, T)
    J = lbs_jacobian(X, W)
    return mesh, J, X.ravel()


def rig_of(J, X0, transforms):
    return J @ np.stack(transforms).reshape(-1) - X0
