"""The map from reduced coordinates to render-vertex displacements, composed once.

With the render embedding ``E`` (r, n) (each render vertex a combination of sim
vertices), the render displacement of ``u_c = B z`` is ``E B z``. For skinning
eigenmodes ``B = kron(Y, I_3)``, so ``E B z = (E Y) Z`` with ``E Y`` (r, q) dense and
``Z = z.reshape(q, 3)``: one small matrix product per frame (three columns), in float32
where the output is float32. Linear modes compose ``kron(E, I_3) B`` (3r, d) instead.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["RenderMap"]


class RenderMap:
    """Render-vertex displacements (r, 3) of reduced coordinates ``z`` (d,).

    Parameters
    ----------
    subspace : Subspace
    E : (r, n) sparse or dense
        Render vertices from sim vertices.
    dtype : numpy dtype
        ``np.float32`` (default) or ``np.float64``: of the stored matrix and the output.
    """

    def __init__(self, subspace, E, dtype=np.float32):
        E = sp.csr_matrix(E)
        if E.shape[1] != subspace.n_vertices:
            raise ValueError(f"the render embedding has {E.shape[1]} columns, the subspace "
                             f"has {subspace.n_vertices} sim vertices")
        self.dtype = np.dtype(dtype)
        self.n_render = E.shape[0]
        self.kron = subspace.kron
        if self.kron:
            self.matrix = np.ascontiguousarray(np.asarray(E @ subspace.Y), dtype=self.dtype)
        else:
            E3 = sp.kron(E, sp.identity(3), format="csr")
            self.matrix = np.ascontiguousarray(np.asarray(E3 @ subspace.B), dtype=self.dtype)

    @property
    def nbytes(self) -> int:
        return self.matrix.nbytes

    def __call__(self, z: np.ndarray) -> np.ndarray:
        """(r, 3) displacements of the render vertices."""
        z = np.asarray(z, dtype=self.dtype)
        if self.kron:
            return self.matrix @ z.reshape(-1, 3)
        return (self.matrix @ z).reshape(-1, 3)
