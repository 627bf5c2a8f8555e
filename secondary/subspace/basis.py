"""Reduced subspaces of the secondary motion: building them and checking the constraint.

A :class:`Subspace` is a displacement basis ``B`` (3n, d) with ``C B = 0`` (so every
``u_c = B z`` keeps the complementarity constraint exactly) and ``B^T M B = I``:
M-orthonormal rather than plain orthonormal, so that the inertia term of the reduced
energy is the identity, the reduced system matrix ``I + h^2 B^T K B`` is as well
conditioned as the physics allows, and ``|z|`` is the kinetic-energy norm ``|u_c|_M``
(a tolerance on ``z`` then has a physical meaning).

- ``skinning_eigenmodes``: ``B = kron(Y, I_3)`` with ``Y`` (n, q) the M-orthonormalised
  columns ``w_i [X 1]_j`` of the modes' LBS Jacobian (``q <= 4m``: exactly dependent
  columns are dropped). Every operator is then a scalar field operator times ``I_3``.
  ``constraint="weights"`` (the authors'): every mode's affine displacements keep
  ``C u = 0`` (10 conditions per LBS handle on each weight). ``constraint="basis"``:
  the modes only keep the weaker per-column conditions (4 per handle), and the columns
  ``w_i [X 1]_j`` are then projected onto their null space: the same exactness
  (``C B = 0``) from a larger span; with momentum leaking on a mesh with few interior
  vertices the weight conditions pin every interior vertex, the basis conditions do not
  (measured: sphere 16 modes 16% -> 0% error, fish 16 modes 90% -> 78%, elephant 16
  modes 39% -> 41%).
  ``full_modes=k``: the three component fields of the ``k`` lowest constrained
  vibration modes of the full mesh at rest (the rest elasticity Hessian against the
  mass, as ``linear_modes``) are added to the columns first, so that ``B`` holds those
  modes exactly, with their energy: the fish's four lowest modes lie within 0.5% to 1.7%
  of the 16-mode skinning basis in the mass norm, but their projections carry 7.5x
  their stiffness (blended affine maps strain where the weights vary), and a step in
  the subspace is too stiff by that much along them.
- ``linear_modes``: ``B`` (3n, d) the lowest constrained eigenvectors of the rest
  elasticity Hessian against the mass.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from secondary import (ElasticEnergy, consistent_mass, leaking_weights, lumped_mass,
                       vertex_masses)
from secondary.constraint import orthonormal_rows

from .clusters import cluster_tets
from .constrained_eigs import constrained_lowest_modes
from .cubature import dirichlet_coefficient
from .eigenmodes import skinning_eigenmodes, vertex_conditions

__all__ = ["SubspaceSpec", "Subspace", "SubspaceError", "build_subspace",
           "constraint_matrix", "CONSTRAINT_TOLERANCE", "SUBSPACE_TYPES"]

log = logging.getLogger(__name__)

SUBSPACE_TYPES = ("skinning_eigenmodes", "linear_modes")

#: ``|C B| / (|C| |B|)`` a built or loaded basis must stay under
CONSTRAINT_TOLERANCE = 1e-10

#: columns of the modes' Jacobian with a relative pivot below this are dependent
COLUMN_TOLERANCE = 1e-10


class SubspaceError(ValueError):
    """A subspace that cannot be built, or a file that is not the subspace asked for."""


@dataclass(frozen=True)
class SubspaceSpec:
    """What subspace to build.

    Attributes
    ----------
    type : str
        ``"skinning_eigenmodes"`` or ``"linear_modes"``.
    modes : int
        Skinning modes (12 reduced coordinates each) or linear displacement modes.
    clusters : int
        Cubature clusters (skinning eigenmodes only); ``>= n_tets`` is one per tet.
    stiffness_weighted : bool
        Weight the Laplacian per tet by the material's stiffness (skinning eigenmodes).
    seed : int
        Seed of the k-means.
    cluster_features : int
        Modes used as clustering features (the authors use 10).
    constraint : str
        How skinning eigenmodes keep the rig constraint: ``"basis"`` (default) or
        ``"weights"`` (the authors'); see the module docstring.
    full_modes : int
        Skinning eigenmodes: the lowest constrained vibration modes of the full mesh
        added to the basis (3 vertex columns each; 0: none). Left out of the cache key
        when 0, so that the keys of subspaces without them are those from before.
    """

    type: str = "skinning_eigenmodes"
    modes: int = 16
    clusters: int = 100
    stiffness_weighted: bool = True
    seed: int = 0
    cluster_features: int = 10
    constraint: str = "basis"
    full_modes: int = 0

    def __post_init__(self):
        if self.type not in SUBSPACE_TYPES:
            raise ValueError(f"subspace type must be one of {SUBSPACE_TYPES}, got {self.type!r}")
        if self.constraint not in ("basis", "weights"):
            raise ValueError(f"constraint must be 'basis' or 'weights', got {self.constraint!r}")
        if self.modes < 1 or self.clusters < 1:
            raise ValueError(f"modes and clusters must be positive, got {self.modes}, "
                             f"{self.clusters}")
        if isinstance(self.full_modes, bool) or not isinstance(self.full_modes, int) \
                or self.full_modes < 0:
            raise ValueError(f"full_modes must be a whole number >= 0, got {self.full_modes!r}")
        if self.full_modes and self.type != "skinning_eigenmodes":
            raise ValueError("full_modes belong to skinning_eigenmodes (linear_modes are "
                             "full modes already)")

    def as_dict(self) -> dict:
        return asdict(self)

    def digest_fields(self) -> list:
        """``(name, value)`` of the fields a cache key hashes: all of them, less
        ``full_modes`` when it is 0 (keys from before it existed stay valid)."""
        return [(k, v) for k, v in asdict(self).items() if k != "full_modes" or v]


@dataclass(frozen=True, eq=False)
class Subspace:
    """A built subspace (see the module docstring).

    Attributes
    ----------
    spec : SubspaceSpec
    Y : (n, q) float or None
        Vertex basis of skinning eigenmodes, ``B = kron(Y, I_3)``.
    B : (3n, d) float or None
        Displacement basis of linear modes.
    eigenvalues : (m,) float
        Of the modes (Laplacian against mass, or elasticity against mass), ascending.
    weights : (n, m) float or None
        The skinning eigenmodes themselves (mass-orthonormal scalar fields).
    labels : (t,) int or None
        Cubature cluster of every tet (skinning eigenmodes).
    n_vertices, n_tets : int
        Of the mesh it was built on.
    constraint_residual : float
        ``|C B| / (|C| |B|)`` measured when built (or loaded).
    seconds : float
        Time the build took.
    key : str
        Whatever identifies it for a cache (stored in, and checked against, its file).
    """

    spec: SubspaceSpec
    Y: np.ndarray | None
    B: np.ndarray | None
    eigenvalues: np.ndarray
    weights: np.ndarray | None
    labels: np.ndarray | None
    n_vertices: int
    n_tets: int
    constraint_residual: float = 0.0
    seconds: float = 0.0
    key: str = ""
    info: dict = field(default_factory=dict)

    @property
    def kron(self) -> bool:
        """Whether ``B = kron(Y, I_3)`` (skinning eigenmodes)."""
        return self.Y is not None

    @property
    def dim(self) -> int:
        """Number of reduced coordinates ``d``."""
        return 3 * self.Y.shape[1] if self.kron else self.B.shape[1]

    @property
    def n_clusters(self) -> int:
        return 0 if self.labels is None else int(self.labels.max()) + 1

    def displacement(self, z: np.ndarray) -> np.ndarray:
        """(3n,) ``B z``."""
        if self.kron:
            return (self.Y @ np.asarray(z).reshape(-1, 3)).ravel()
        return self.B @ z

    def matrix(self) -> np.ndarray:
        """(3n, d) dense ``B`` (costly for big meshes: for tests and small problems)."""
        return np.kron(self.Y, np.eye(3)) if self.kron else self.B

    def describe(self) -> dict:
        """What the report says about it."""
        d = {"type": self.spec.type, "reduced_coordinates": self.dim,
             "modes": int(len(self.eigenvalues)),
             "constraint_residual": float(self.constraint_residual),
             "precompute_seconds": float(self.seconds)}
        if self.kron:
            d["clusters"] = self.n_clusters
        if self.spec.full_modes:
            d["full_modes"] = int(self.spec.full_modes)
        return d | self.info

    def check_constraint(self, C, C_norm: float | None = None, CB=None) -> float:
        """``|C B|_F / (|C|_2 |B|_2)``; raises :class:`SubspaceError` above tolerance.
        ``C_norm`` (``|C|_2``) and ``CB`` (:func:`constraint_image`) when already known."""
        res = constraint_residual_of_basis(C, self.Y if self.kron else self.B, self.kron,
                                           C_norm, CB)
        if not res <= CONSTRAINT_TOLERANCE:
            raise SubspaceError(f"the subspace basis violates the rig constraint: |C B| / "
                                f"(|C| |B|) = {res:.2e} > {CONSTRAINT_TOLERANCE:.0e} (it was "
                                "built for another rig, mass or momentum leaking: rebuild it)")
        return res


def constraint_matrix(mesh, J, settings, leaking=None):
    """The constraint ``C = J^T M`` (``J^T M Phi`` with momentum leaking) of a solver.

    ``leaking`` (n,): the momentum-leaking weights ``Phi`` when already computed.
    Returns (C (k, 3n), M (3n, 3n) sparse, lumped vertex masses (n,)), built exactly as
    :class:`secondary.Solver` builds them from ``settings``.
    """
    make_mass = lumped_mass if settings.mass == "lumped" else consistent_mass
    M = make_mass(mesh, settings.density)
    J = sp.csr_matrix(J) if sp.issparse(J) else np.asarray(J, dtype=float)
    if J.shape[0] != mesh.n_dofs:
        raise ValueError(f"rig Jacobian has {J.shape[0]} rows, the sim mesh has "
                         f"{mesh.n_dofs} dofs (3 per vertex)")
    MJ = M @ J
    if settings.momentum_leaking:
        phi = leaking_weights(mesh) if leaking is None else leaking
        MJ = sp.diags(np.repeat(phi, 3)) @ MJ
    C = MJ.T
    C = C.toarray() if sp.issparse(C) else np.asarray(C)
    return C, M, vertex_masses(mesh, settings.density)


def constraint_image(C, basis: np.ndarray, kron: bool) -> np.ndarray:
    """(k, d) ``C B`` for a basis ``B`` = ``basis`` (3n, d), or ``kron(basis, I_3)`` with
    ``basis`` (n, q) when ``kron`` (columns ordered as ``z = Z.ravel()``, ``Z`` (q, 3))."""
    C = C.toarray() if sp.issparse(C) else np.asarray(C, dtype=float)
    if kron:
        n = basis.shape[0]
        return np.einsum("kvr,vq->kqr", C.reshape(len(C), n, 3), basis).reshape(len(C), -1)
    return C @ basis


def constraint_residual_of_basis(C, basis: np.ndarray, kron: bool, C_norm=None,
                                 CB=None) -> float:
    """``|C B|_F / (|C|_2 |B|_2)``, from ``C_norm`` and ``CB`` when given."""
    if C_norm is None:
        C = C.toarray() if sp.issparse(C) else np.asarray(C, dtype=float)
        C_norm = np.linalg.norm(C, 2)
    if C_norm == 0 or basis.shape[1] == 0:
        return 0.0
    if CB is None:
        CB = constraint_image(C, basis, kron)
    return float(np.linalg.norm(CB) / (C_norm * np.linalg.norm(basis, 2)))


def _m_orthonormal(Y0: np.ndarray, ml: np.ndarray, M_vertex=None) -> np.ndarray:
    """Columns spanning ``Y0`` (dependent ones dropped) with ``Y^T M Y = I``."""
    s = np.sqrt(ml)
    Qf, R, _ = sla.qr(s[:, None] * Y0, mode="economic", pivoting=True)
    d = np.abs(np.diag(R))
    rank = int(np.sum(d > COLUMN_TOLERANCE * d[0]))
    Y = Qf[:, :rank] / s[:, None]
    if M_vertex is not None:  # consistent mass: orthonormalise in it
        L = np.linalg.cholesky(Y.T @ (M_vertex @ Y))
        Y = sla.solve_triangular(L, Y.T, lower=True).T
    return np.ascontiguousarray(Y)


def _rest_modes(mesh, material, C, ml: np.ndarray, k: int, what: str):
    """The ``k`` lowest constrained vibration modes of the mesh at rest (``K0 u = lambda
    M u``, ``C u = 0``, the lumped mass ``ml``): (values (k,), vectors (3n, k)). ``what``
    names them in the errors (``"linear modes"``, ``"full modes"``)."""
    if material is None:
        raise SubspaceError(f"{what} need the material (the rest Hessian's modes)")
    Q = orthonormal_rows(C)
    free = mesh.n_dofs - Q.shape[1]
    if k > free:
        raise SubspaceError(f"{k} {what} asked for, but the constraint leaves {free} dofs "
                            f"on this mesh: ask for at most {free}")
    K0 = ElasticEnergy(mesh, material).hessian(mesh.X.ravel(), project=True)
    return constrained_lowest_modes(K0, np.repeat(ml, 3), Q, k)


def build_subspace(mesh, J, settings, spec: SubspaceSpec, material=None) -> Subspace:
    """Build a subspace for a solver's mesh, rig Jacobian and settings.

    Parameters
    ----------
    mesh : TetMesh
    J : (3n, p) rig Jacobian
    settings : SolverSettings
        Its ``mass``, ``density`` and ``momentum_leaking`` define the constraint and
        the metric.
    spec : SubspaceSpec
    material : Material, optional
        For linear modes (the rest Hessian) and the stiffness weighting of the modes.
    """
    t0 = time.perf_counter()
    C, M, ml = constraint_matrix(mesh, J, settings)
    M_vertex = None if settings.mass == "lumped" else M[0::3, 0::3]
    if spec.type == "skinning_eigenmodes":
        stiffness = None
        if spec.stiffness_weighted and material is not None:
            a = dirichlet_coefficient(material, mesh.n_tets)
            if a is not None and np.ptp(a) > 0:
                stiffness = a / np.mean(a)
        conditions = "weights" if spec.constraint == "weights" else "vertex"
        try:
            W, values = skinning_eigenmodes(mesh, C, spec.modes, ml, stiffness,
                                            conditions=conditions)
        except ValueError as err:
            raise SubspaceError(str(err)) from None
        n = mesh.n_vertices
        X1 = np.hstack([mesh.X, np.ones((n, 1))])
        Y0 = (W[:, :, None] * X1[:, None, :]).reshape(n, -1)
        if spec.constraint == "basis" or spec.full_modes:
            Q = orthonormal_rows(vertex_conditions(C, n))  # the per-column conditions
        if spec.constraint == "basis":
            Y0 = Y0 - Q @ (Q.T @ Y0)
        if spec.full_modes:
            # the x, y and z fields of each full mode, projected onto the per-column
            # conditions too (an LBS rig's modes keep them by themselves, not every rig's)
            _, U = _rest_modes(mesh, material, C, ml, spec.full_modes, "full_modes")
            fields = U.reshape(n, 3 * spec.full_modes)
            Y0 = np.hstack([Y0, fields - Q @ (Q.T @ fields)])
        Y = _m_orthonormal(Y0, ml, M_vertex)
        labels = cluster_tets(mesh.T, W, values, spec.clusters, spec.seed, spec.cluster_features)
        parts = dict(Y=Y, B=None, eigenvalues=values, weights=W, labels=labels)
    else:
        values, B = _rest_modes(mesh, material, C, ml, spec.modes, "linear modes")
        if M_vertex is not None:
            L = np.linalg.cholesky(B.T @ (M @ B))
            B = sla.solve_triangular(L, B.T, lower=True).T
        parts = dict(Y=None, B=np.ascontiguousarray(B), eigenvalues=values, weights=None,
                     labels=None)
    sub = Subspace(spec=spec, n_vertices=mesh.n_vertices, n_tets=mesh.n_tets, **parts)
    res = sub.check_constraint(C)
    sub = Subspace(spec=spec, n_vertices=mesh.n_vertices, n_tets=mesh.n_tets,
                   constraint_residual=res, seconds=time.perf_counter() - t0, **parts)
    seconds = sub.seconds
    log.info("built %s: %d reduced coordinates, %d clusters, residual %.1e, %.2f s",
             spec.type, sub.dim, sub.n_clusters, res, seconds)
    return sub
