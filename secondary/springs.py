"""Mass-spring energy of a triangle surface mesh (cloth, ears, capes).

The mesh is a :class:`secondary.surface.SurfaceMesh`; its masses are in
:mod:`secondary.mass`.

Springs are the unique edges of the triangles (stretch) and, optionally, one spring per
interior edge between the two vertices opposite it (bending). A spring ``s`` between
vertices ``(i, j)`` with rest length ``L_s`` stores

    E_s = 1/2 k_s (l_s - L_s)^2,    l_s = |x_i - x_j|,    k_s = stiffness * A_s / L_s^2

where ``A_s`` is a third of the rest area of each triangle adjacent to the spring's edge.
With ``stiffness`` a membrane modulus (N/m), ``sum_s A_s`` is the total area, so a
uniform strain ``eps`` stores ``~1/2 stiffness eps^2 * area`` at any resolution.

:class:`SpringEnergy` has the interface of :class:`secondary.elastic.ElasticEnergy`
(value, gradient, projected Hessian over all springs at once, on the same dof layout:
``x.reshape(n, 3)``, interleaved xyz), so :class:`IncrementalPotential` takes it as is.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .assembly import SparseAssembler
from .surface import SurfaceMesh
from .tolerances import COLLAPSED_LENGTH, COLLAPSED_REFERENCE_LENGTH, ZERO_REST_LENGTH

__all__ = ["SpringEnergy", "MassSpring", "COLLAPSED_LENGTH"]


def _per_spring(value, count: int, name: str) -> np.ndarray:
    v = np.asarray(value, dtype=float)
    try:
        v = np.broadcast_to(v, (count,))
    except ValueError:
        raise ValueError(f"{name} must be a float or one value per spring ({count}), "
                         f"got shape {v.shape}") from None
    if not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ValueError(f"{name} must be nonnegative and finite")
    return v


class SpringEnergy:
    """Mass-spring energy of a surface mesh, vectorised over springs.

    Parameters
    ----------
    mesh : SurfaceMesh
        Rest shape (metres).
    stretch_stiffness : float or (e,) float
        Membrane modulus of the edge springs (N/m), one per ``mesh.edges`` row.
    bending_stiffness : float or (b,) float
        Modulus of the bending springs (N/m), one per ``mesh.bending_pairs`` row; the
        bending springs are only built when some value is positive.

    Attributes
    ----------
    springs : (s, 2) int
        Vertex pairs: the ``e`` edges first, then the bending pairs.
    rest_lengths : (s,) float
        ``L_s`` (m).
    spring_areas : (s,) float
        ``A_s`` (m^2).
    stiffness : (s,) float
        ``k_s = modulus * A_s / L_s^2`` (N/m).
    assembler : SparseAssembler
        Over spring dofs ``(s, 6)`` ordered ``[3i, 3i+1, 3i+2, 3j, 3j+1, 3j+2]``.

    Notes
    -----
    Positions ``x`` are dof vectors ``(3n,)`` (or ``(n, 3)``) of deformed positions.
    Energies are in joules. Springs cannot invert: :meth:`inverted` is always empty and
    :meth:`max_feasible_step` always 1.

    Raises
    ------
    ValueError
        On stiffnesses of the wrong shape, negative or non-finite, or a bending spring
        of zero rest length (two triangles folded flat onto each other).
    """

    def __init__(self, mesh: SurfaceMesh, stretch_stiffness, bending_stiffness=0.0):
        self.mesh = mesh
        e = len(mesh.edges)
        k_stretch = _per_spring(stretch_stiffness, e, "stretch_stiffness")
        springs, areas, moduli = [mesh.edges], [mesh.edge_areas], [k_stretch]
        b = np.asarray(bending_stiffness, dtype=float)
        self.bending = bool(np.any(b > 0))
        if self.bending:
            springs.append(mesh.bending_pairs)
            areas.append(mesh.bending_areas)
            moduli.append(_per_spring(b, len(mesh.bending_pairs), "bending_stiffness"))
        self.n_stretch = e
        self.springs = np.concatenate(springs, axis=0)
        self.spring_areas = np.concatenate(areas)
        d = mesh.X[self.springs[:, 0]] - mesh.X[self.springs[:, 1]]
        self.rest_lengths = np.linalg.norm(d, axis=1)
        short = np.flatnonzero(self.rest_lengths <= ZERO_REST_LENGTH * mesh.diameter)
        if len(short):
            raise ValueError(f"{len(short)} of {len(self.springs)} springs have zero rest "
                             f"length (first: {short[:5].tolist()}, the first {e} are "
                             "edges, the rest bending pairs): triangles folded onto each "
                             "other at rest; unfold them or disable bending")
        self.rest_directions = d / self.rest_lengths[:, None]
        self.stiffness = np.concatenate(moduli) * self.spring_areas / self.rest_lengths ** 2
        s = len(self.springs)
        self.element_dofs = (3 * self.springs[:, :, None] + np.arange(3)).reshape(s, 6)
        self.assembler = SparseAssembler(self.element_dofs, mesh.n_dofs)

        self._rest = (self.rest_lengths, self.rest_directions)

    def set_reference(self, x_ref) -> int:
        """Rest lengths from the shape ``x_ref`` (3n,) instead of the rest shape (None).

        The spring constants stay those of the rest shape. Springs that ``x_ref``
        collapses keep their rest length. Returns how many did.
        """
        L0, n0 = self._rest
        if x_ref is None:
            self.rest_lengths, self.rest_directions = L0, n0
            return 0
        x = np.asarray(x_ref, dtype=float).reshape(-1, 3)
        d = x[self.springs[:, 0]] - x[self.springs[:, 1]]
        L = np.linalg.norm(d, axis=1)
        ok = L > COLLAPSED_REFERENCE_LENGTH * L0
        self.rest_lengths = np.where(ok, L, L0)
        self.rest_directions = np.where(ok[:, None], d / np.where(ok, L, 1.0)[:, None], n0)
        return int(np.sum(~ok))

    @property
    def n_dofs(self) -> int:
        return self.mesh.n_dofs

    @property
    def n_springs(self) -> int:
        return len(self.springs)

    def _geometry(self, x: np.ndarray):
        """Lengths (s,), unit directions (s, 3) and the collapsed mask (s,) at ``x``."""
        x = np.asarray(x, dtype=float)
        if x.size != self.n_dofs:
            raise ValueError(f"positions have {x.size} values, the mesh has {self.n_dofs} "
                             "dofs (3 per vertex)")
        x = x.reshape(-1, 3)
        d = x[self.springs[:, 0]] - x[self.springs[:, 1]]
        l = np.linalg.norm(d, axis=1)
        collapsed = l <= COLLAPSED_LENGTH * self.rest_lengths
        n = np.where(collapsed[:, None], self.rest_directions,
                     d / np.where(collapsed, 1.0, l)[:, None])
        return l, n, collapsed

    def lengths(self, x: np.ndarray) -> np.ndarray:
        """(s,) deformed spring lengths ``l_s`` (m)."""
        return self._geometry(x)[0]

    def element_energies(self, x: np.ndarray) -> np.ndarray:
        """(s,) energies ``1/2 k_s (l_s - L_s)^2`` in joules."""
        l = self.lengths(x)
        return 0.5 * self.stiffness * (l - self.rest_lengths) ** 2

    def energy(self, x: np.ndarray) -> float:
        """Total spring energy (J)."""
        return float(np.sum(self.element_energies(x)))

    def element_gradients(self, x: np.ndarray) -> np.ndarray:
        """(s, 6) ``dE_s/dx_s``: ``[f, -f]`` with ``f = k (l - L) n`` (N)."""
        l, n, _ = self._geometry(x)
        f = (self.stiffness * (l - self.rest_lengths))[:, None] * n
        return np.concatenate([f, -f], axis=1)

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """(3n,) gradient dE/dx (N)."""
        return self.assembler.vector(self.element_gradients(x))

    def element_hessians(self, x: np.ndarray, project: bool = True) -> np.ndarray:
        """(s, 6, 6) spring Hessians ``[[K, -K], [-K, K]]`` (N/m).

        ``K = k [n n^T + (1 - L/l) (I - n n^T)]``; with ``project`` the factor
        ``1 - L/l`` is clamped at 0 (compressed springs), which makes every spring
        Hessian positive semi-definite. Collapsed springs (``l`` below
        ``COLLAPSED_LENGTH * L``) always get the projected form along their rest direction.
        """
        l, n, collapsed = self._geometry(x)
        t = 1.0 - self.rest_lengths / np.where(collapsed, 1.0, l)
        t[collapsed] = 0.0
        if project:
            np.maximum(t, 0.0, out=t)
        k = self.stiffness
        nn = n[:, :, None] * n[:, None, :]
        K = (k * (1.0 - t))[:, None, None] * nn + (k * t)[:, None, None] * np.eye(3)
        H = np.empty((len(K), 6, 6))
        H[:, :3, :3] = K
        H[:, 3:, 3:] = K
        H[:, :3, 3:] = -K
        H[:, 3:, :3] = -K
        return H

    def hessian(self, x: np.ndarray, project: bool = True, diagonal=None) -> sp.csr_matrix:
        """(3n, 3n) Hessian (N/m); ``diagonal`` (3n,) is added in place (a lumped mass)."""
        return self.assembler.assemble(self.element_hessians(x, project), diagonal=diagonal)

    def corotated_rest_hessians(self, x: np.ndarray) -> np.ndarray:
        """(s, 6, 6) each spring's rest stiffness turned with it: ``k n n^T`` blocks along
        its direction ``n`` at ``x`` (its rest Hessian is ``k n0 n0^T``), blind to rigid
        rotations of the spring (N/m)."""
        _, n, _ = self._geometry(x)
        K = self.stiffness[:, None, None] * (n[:, :, None] * n[:, None, :])
        H = np.empty((len(K), 6, 6))
        H[:, :3, :3] = K
        H[:, 3:, 3:] = K
        H[:, :3, 3:] = -K
        H[:, 3:, :3] = -K
        return H

    def inverted(self, x: np.ndarray) -> np.ndarray:
        """Always empty: springs cannot invert."""
        return np.empty(0, dtype=np.int64)

    def max_feasible_step(self, x: np.ndarray, dx: np.ndarray, eta: float = 0.1) -> float:
        """Always 1: no step inverts a spring."""
        return 1.0


@dataclass(frozen=True)
class MassSpring:
    """The material of a :class:`SurfaceMesh` body in :class:`secondary.Solver`.

    Attributes
    ----------
    stretch_stiffness : float or (e,) float
        Membrane modulus of the edge springs, N/m (per edge of the mesh: a painted map).
    bending_stiffness : float or (b,) float
        Modulus of the springs across interior edges, N/m (0: no bending springs; per
        bending pair of the mesh).
    """

    stretch_stiffness: float
    bending_stiffness: float = 0.0

    #: the mesh kind it goes with (see :func:`secondary.body.make_body`)
    element_kind = "triangle"

    def __post_init__(self):
        if not np.all(np.asarray(self.stretch_stiffness) > 0) or \
                not np.all(np.asarray(self.bending_stiffness) >= 0):
            raise ValueError("mass-spring stiffnesses must be positive (bending may be 0), "
                             f"got {self.stretch_stiffness}, {self.bending_stiffness}")
