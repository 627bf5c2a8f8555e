"""Momentum leaking: a per-vertex weight that fades the constraint towards the surface.

As in the reference implementation of Complementary Dynamics: solve the Poisson
problem ``L z = m`` (``L`` the FEM Laplacian, ``m`` the lumped volumes) with ``z = 0`` on
the surface, and weight vertex ``i`` by ``phi_i = m_i z_i``. The constraint becomes
``J^T M Phi u_c = 0``: deep inside, the secondary motion keeps the rig's momentum; on the
surface it is free, so momentum can "leak" into jiggle there.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse.linalg as spla

from .mass import vertex_masses
from .tetmesh import TetMesh

__all__ = ["leaking_weights"]


def leaking_weights(mesh: TetMesh) -> np.ndarray:
    """(n,) nonnegative weights, 0 on the surface, largest (1) deep inside.

    Raises
    ------
    ValueError
        When every vertex is on the surface (the weights would all be zero).
    """
    n = mesh.n_vertices
    boundary = np.zeros(n, dtype=bool)
    boundary[mesh.surface_vertices] = True
    interior = np.flatnonzero(~boundary)
    if len(interior) == 0:
        raise ValueError("momentum leaking needs interior vertices: every vertex of the "
                         "sim mesh is on its surface (use a finer sim mesh)")
    m = vertex_masses(mesh, 1.0)
    L = mesh.laplacian.tocsr()
    Lii = L[interior][:, interior].tocsc()
    z = np.zeros(n)
    z[interior] = spla.spsolve(Lii, m[interior])
    phi = np.maximum(m * z, 0.0)
    return phi / phi.max()
