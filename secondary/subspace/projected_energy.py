"""The full incremental potential restricted to a subspace: the exact reduced energy.

``E(z) = E_full(B z)`` with every elastic term summed over all tets: gradient
``B^T g(B z)`` and Hessian ``B^T H(B z) B``. Any material, damping, gravity and both
rest shapes (it is :class:`secondary.IncrementalPotential` itself). A frame costs as
much as a few full-space gradient and Hessian evaluations plus ``O(n d^2)``: the
baseline for linear modes and the check of the clustered cubature, not the fast path.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from secondary import ElasticEnergy, IncrementalPotential

__all__ = ["ProjectedEnergy"]


class ProjectedEnergy:
    """The exact reduced step energy on the basis ``B`` (3n, d) of a subspace.

    Parameters
    ----------
    mesh : TetMesh
    material : Material
    subspace : Subspace
    M : (3n, 3n) sparse
        The solver's mass matrix.
    settings : SolverSettings
    """

    lg_ready = False

    def __init__(self, mesh, material, subspace, M, settings):
        self.B = np.ascontiguousarray(subspace.matrix())
        self.elastic = ElasticEnergy(mesh, material)
        f_ext = None
        if settings.gravity is not None:
            f_ext = M @ np.tile(np.asarray(settings.gravity, float), mesh.n_vertices)
        element_mass = None
        if settings.mass == "lumped":
            element_mass = (np.broadcast_to(np.asarray(settings.density, float), (mesh.n_tets,))
                            * mesh.volumes / 4.0)
        self.potential = IncrementalPotential(
            self.elastic, mesh.X.ravel(), M, external_force=f_ext,
            mass_damping=settings.mass_damping, stiffness_damping=settings.stiffness_damping,
            element_mass=element_mass, rest_shape=settings.rest_shape)
        self.N = mesh.n_dofs
        self.flattened = 0
        self.reset()

    def rig_terms(self, u_r):
        return np.asarray(u_r, dtype=float).ravel()

    def reset(self, u_r=None):
        N, d = self.N, self.B.shape[1]
        self.u = np.zeros(N) if u_r is None else np.array(u_r, dtype=float)
        self.v = np.zeros(N)
        self.z = np.zeros(d)
        self.z_prev = np.zeros(d)

    def state(self):
        return tuple(a.copy() for a in (self.u, self.v, self.z, self.z_prev))

    def restore(self, state):
        self.u, self.v, self.z, self.z_prev = (a.copy() for a in state)

    def begin_step(self, h, u_r):
        self.h, self.u_r = h, u_r
        self.potential.begin_step(h, u_r, self.u + h * self.v, self.B @ self.z)
        self.flattened = int(self.potential.flattened)
        return 2.0 * self.z - self.z_prev

    def end_step(self, z, h):
        u = self.u_r + self.B @ z
        self.v = (u - self.u) / h
        self.u = u
        self.z_prev = self.z
        self.z = z

    def energy(self, z) -> float:
        return self.potential.energy(self.B @ z)

    def difference(self, z, d, a) -> float:
        """``E(z + a d) - E(z)`` to round-off of the difference."""
        return self.potential.difference(self.B @ z, self.B @ d, a)

    def gradient(self, z):
        """(d,) ``B^T g(B z)``."""
        return self.B.T @ self.potential.gradient(self.B @ z)

    def hessian(self, z):
        """(d, d) ``B^T H(B z) B``, the element Hessians projected PSD."""
        H = self.potential.hessian(self.B @ z, project="psd")
        HB = sp.csr_matrix(H) @ self.B
        R = self.B.T @ HB
        return 0.5 * (R + R.T)
