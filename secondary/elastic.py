"""Elastic potential of a tet mesh with a hyperelastic material (FEM, linear tets).

``Psi(x) = sum_e vol_e * psi(F_e(x))`` with ``psi`` a material from
:mod:`secondary.materials`; value, gradient and (projected) Hessian over all elements.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .assembly import (SparseAssembler, tet_element_forces, tet_element_hessians,
                       tet_gradient_blocks)
from .kernels import active_kernels, kernel_material
from .materials.svd import svd_rv
from .tetmesh import TetMesh
from .tolerances import CUBIC_LEADING_TOL, FLATTENED_VOLUME_FRACTION, REAL_ROOT_TOL

__all__ = ["ElasticEnergy", "rotate_element_blocks", "reference_gradients",
           "inverted_elements"]


class ElasticEnergy:
    """Finite-element elastic energy on a tet mesh.

    Parameters
    ----------
    mesh : TetMesh
        Rest shape (metres).
    material : secondary.materials.Material
        Energy density per unit rest volume, vectorised over elements.

    Notes
    -----
    Positions ``x`` are dof vectors ``(3n,)`` (or ``(n, 3)``) of deformed positions,
    ``x = X + u``. Energies are in joules when the material is in pascals.
    """

    def __init__(self, mesh: TetMesh, material):
        self.mesh = mesh
        self.material = material
        self.assembler = SparseAssembler(mesh.element_dofs, mesh.n_dofs)
        self._K0 = None
        self._kernel = (None, None)  # (material, its kernel_material) for the compiled path
        self.set_reference(None)

    @property
    def n_dofs(self) -> int:
        return self.mesh.n_dofs

    def set_reference(self, x_ref: np.ndarray | None) -> int:
        """Measure strain from the shape ``x_ref`` (3n,) instead of the rest shape.

        With the rig's deformed shape as the reference, the energy is zero wherever the
        secondary motion is: the elastic forces then act on the secondary motion only
        and never on the rig's own deformation. Energies stay per unit *rest* volume.
        Elements that the reference inverts keep it (strain is measured from the
        inverted shape, still zero at the rig); elements it flattens (|det| below
        ``FLATTENED_VOLUME_FRACTION`` of the rest volume) have no reference shape and carry no elastic
        energy for that step (they keep their mass). ``None``: the rest shape.

        Returns the number of flattened elements.
        """
        G, self._flat = reference_gradients(self.mesh, x_ref)
        self._x_ref = None if x_ref is None else np.array(x_ref, dtype=float)
        weight = self.mesh.volumes
        if self._flat is not None:
            weight = np.where(self._flat, 0.0, weight)
        self._G = G
        self._vol = weight
        self._kernel_arrays = None  # writable (T, G, vol) for the compiled loops
        self._D_blocks = None  # the numpy path's (t, 9, 12) maps, formed when it needs them
        return 0 if self._flat is None else int(np.sum(self._flat))

    def _compiled(self):
        """``(tets module, (x -> (n, 3)), code, p1, p2)`` when the compiled kernels are
        active and have this material, else None (the numpy definitions)."""
        if active_kernels() != "numba":
            return None
        if self._kernel[0] is not self.material:
            self._kernel = (self.material, kernel_material(self.material, self.mesh.n_tets))
        return self._kernel[1]

    def _kernel_args(self, x):
        from .kernels import tets

        code, p1, p2 = self._kernel[1]
        if self._kernel_arrays is None:
            # writable, contiguous copies (the mesh's arrays are read-only, and numba
            # compiles read-only arrays as another type: one compiled signature only)
            self._kernel_arrays = tuple(np.array(a, dtype=dt, order="C") for a, dt in
                                        ((self.mesh.T, np.int64), (self._G, float),
                                         (self._vol, float)))
        T, G, vol = self._kernel_arrays
        X = np.array(x, dtype=float, order="C").reshape(-1, 3) if not (
            isinstance(x, np.ndarray) and x.flags.writeable and x.flags.c_contiguous
            and x.dtype == float) else x.reshape(-1, 3)
        return tets, (X, T, G, vol, code, p1, p2)

    def deformation_gradients(self, x: np.ndarray) -> np.ndarray:
        """(t, 3, 3) deformation gradients at positions ``x`` (from the reference shape)."""
        return _deformation_gradients(self.mesh, x, self._G)

    def element_energies(self, x: np.ndarray) -> np.ndarray:
        """(t,) energies ``vol_e * psi(F_e)`` in joules."""
        if self._compiled() is not None:
            tets, args = self._kernel_args(x)
            return tets.energies(*args)
        return self._vol * self.material.energy(self.deformation_gradients(x))

    @property
    def fused(self) -> bool:
        """Whether :meth:`energies_and_gradient` gives both from one pass (the compiled
        kernels are active and have this material)."""
        return self._compiled() is not None

    def energies_and_gradient(self, x: np.ndarray):
        """``(element energies (t,) or None, gradient (3n,))``: with the compiled
        kernels both from one pass (one SVD per element); on the numpy path only the
        gradient (the energies are then None, computed where they are needed)."""
        if self._compiled() is not None:
            tets, args = self._kernel_args(x)
            E, fe = tets.energies_forces(*args)
            return E, self.assembler.vector(fe)
        return None, self.gradient(x)

    def energy(self, x: np.ndarray) -> float:
        """Total elastic energy (J)."""
        return float(np.sum(self.element_energies(x)))

    def gradient(self, x: np.ndarray) -> np.ndarray:
        """(3n,) gradient dPsi/dx (N)."""
        if self._compiled() is not None:
            return self.energies_and_gradient(x)[1]
        P = self.material.gradient(self.deformation_gradients(x))
        return self.assembler.vector(tet_element_forces(P, self._G, self._vol))

    def element_hessians(self, x: np.ndarray, project: bool = True) -> np.ndarray:
        """(t, 12, 12) element Hessians, per-element PSD when ``project``."""
        if self._compiled() is not None:
            tets, args = self._kernel_args(x)
            return tets.element_hessians(*args, bool(project))
        H = self.material.hessian(self.deformation_gradients(x), project=project)
        if self._D_blocks is None:
            # (t, 9, 12) per element: formed here, not per reference shape (with the
            # rig's shape as the reference, every step; the compiled loops never read it)
            self._D_blocks = tet_gradient_blocks(self._G, self._vol)
        return tet_element_hessians(H, self._G, self._vol, self._D_blocks)

    def hessian(self, x: np.ndarray, project: bool = True, diagonal=None) -> sp.csr_matrix:
        """(3n, 3n) Hessian (N/m); ``diagonal`` (3n,) is added in place (a lumped mass)."""
        return self.assembler.assemble(self.element_hessians(x, project), diagonal=diagonal)

    def inverted(self, x: np.ndarray) -> np.ndarray:
        """Indices of the elements inverted at ``x``: ``det F <= 0`` with ``F`` measured
        from the reference shape (the rest shape, or the rig's shape after
        :meth:`set_reference`, so that an element the rig itself turns inside out is
        not counted: only what the physics inverts is). Flattened elements (no reference
        shape) are not counted."""
        if self._compiled() is not None:
            # the signs of the edge determinants, one compiled pass (the numpy path's
            # deformation gradients and determinants took 6 ms a frame on the fish)
            return inverted_elements(self.mesh, x, self._x_ref)
        return _inverted(self.deformation_gradients(x), self._flat)

    def max_feasible_step(self, x: np.ndarray, dx: np.ndarray, eta: float = 0.1) -> float:
        """Largest ``alpha`` in (0, 1] keeping every non-inverted element non-inverted.

        For each element with ``det F > 0`` (``F`` from the reference shape, as in
        :meth:`inverted`) finds the smallest positive root of ``det(F + alpha dF) = eta
        * det F`` (a cubic in alpha) and returns the minimum over elements, capped at 1.
        Elements already inverted, and flattened ones, are not constrained. With the
        compiled kernels the cubics come from one pass over the elements (on 37k tets 3
        ms where the numpy passes took 32); the few that can reach the threshold take
        the same roots either way.
        """
        if self._compiled() is not None:
            tets, (X, T, G, *_) = self._kernel_args(x)
            dX = np.array(dx, dtype=float, order="C").reshape(-1, 3)
            flat = np.ascontiguousarray(self._flat if self._flat is not None
                                        else np.zeros(len(T), dtype=bool))
            idx, co, any_ok = tets.step_cubics(X, dX, T, G, flat, float(eta))
            if not any_ok:
                return 1.0
            alpha = _smallest_positive_roots(co)
            return float(min(1.0, np.min(alpha))) if len(alpha) else 1.0
        F = self.deformation_gradients(x)
        dF = self.deformation_gradients(dx)
        det0 = np.linalg.det(F)
        ok = det0 > 0
        if self._flat is not None:
            ok &= ~self._flat
        if not np.any(ok):
            return 1.0
        F, dF, det0 = F[ok], dF[ok], det0[ok]
        # det(F + a dF) = det0 + c1 a + c2 a^2 + c3 a^3
        c3 = np.linalg.det(dF)
        cof = lambda A: np.stack([np.cross(A[:, 1], A[:, 2]), np.cross(A[:, 2], A[:, 0]),
                                  np.cross(A[:, 0], A[:, 1])], axis=1)
        c1 = np.einsum("tij,tij->t", cof(F), dF)
        c2 = np.einsum("tij,tij->t", cof(dF), F)
        c0 = (1.0 - eta) * det0
        alpha = _smallest_positive_cubic_root(c3, c2, c1, c0)
        return float(min(1.0, np.min(alpha))) if len(alpha) else 1.0

    def corotated_rest_hessians(self, x: np.ndarray) -> np.ndarray:
        """(t, 12, 12) each element's rest stiffness ``K0_e`` (projected Hessian at the
        rest shape) turned with the element: ``R_e K0_e R_e^T`` on each vertex's 3 dofs,
        ``R_e`` the rotation of the polar decomposition of ``F_e`` (from the rest shape)
        at ``x``. It is blind to rigid rotations of the turned element, as ``K0_e`` is to
        those of the element at rest (N/m)."""
        if self._K0 is None:
            mesh = self.mesh
            I = np.broadcast_to(np.eye(3), (mesh.n_tets, 3, 3))
            H = self.material.hessian(np.ascontiguousarray(I), project=True)
            G, vol = mesh.shape_gradients, mesh.volumes
            self._K0 = tet_element_hessians(H, G, vol, tet_gradient_blocks(G, vol))
        U, _, Vt = svd_rv(self.mesh.deformation_gradients(x))
        return rotate_element_blocks(self._K0, U @ Vt)


def reference_gradients(mesh: TetMesh, x_ref: np.ndarray | None = None):
    """Shape gradients measuring strain from the shape ``x_ref`` (3n,) (None: the rest
    shape), as :meth:`ElasticEnergy.set_reference` uses them.

    Returns (G (t, 4, 3), flat): ``flat`` (t,) bool marks the elements ``x_ref`` flattens
    (|det| at most ``FLATTENED_VOLUME_FRACTION`` of the rest volume: no reference shape,
    their rows of ``G`` stay the rest ones), None when there are none.
    """
    G = mesh.shape_gradients
    if x_ref is None:
        return G, None
    if active_kernels() == "numba":
        from .kernels.orientation import reference_gradients as compiled

        G, ok = compiled(np.ascontiguousarray(np.asarray(x_ref, dtype=float).reshape(-1, 3)),
                         mesh.T, G, FLATTENED_VOLUME_FRACTION * 6.0 * mesh.volumes)
        return G, (None if np.all(ok) else ~ok)
    P = np.asarray(x_ref, dtype=float).reshape(-1, 3)[mesh.T]
    E = P[:, 1:, :] - P[:, :1, :]  # (t, 3, 3): row k is edge k, the columns of Dr
    # Dr^-1 from the cofactors: its row k is (e_k+1 x e_k+2) / det (a batched LAPACK
    # inverse took 70 ms a step on 37k tets with the rig's shape as the reference)
    C = np.stack([np.cross(E[:, 1], E[:, 2]), np.cross(E[:, 2], E[:, 0]),
                  np.cross(E[:, 0], E[:, 1])], axis=1)
    det = np.einsum("ti,ti->t", E[:, 0], C[:, 0])
    ok = np.abs(det) > FLATTENED_VOLUME_FRACTION * 6.0 * mesh.volumes
    G = G.copy()
    if np.any(ok):
        Dinv = C[ok] / det[ok, None, None]
        G[ok, 1:, :] = Dinv
        G[ok, 0, :] = -Dinv.sum(axis=1)
    return G, (None if np.all(ok) else ~ok)


def inverted_elements(mesh: TetMesh, x: np.ndarray, x_ref: np.ndarray | None = None):
    """Indices of the tets inverted at positions ``x`` (3n,): ``det F <= 0`` with ``F``
    measured from ``x_ref`` (None: the rest shape), the tets ``x_ref`` flattens not
    counted. The count of :attr:`secondary.StepResult.inverted`, the same as
    :meth:`ElasticEnergy.inverted` after ``set_reference(x_ref)``, without building the
    energy."""
    if active_kernels() == "numba":
        from .kernels.orientation import inverted_mask

        X = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(-1, 3))
        if x_ref is None:
            ref, floor = mesh.X, np.zeros(mesh.n_tets)
        else:
            ref = np.ascontiguousarray(np.asarray(x_ref, dtype=float).reshape(-1, 3))
            floor = FLATTENED_VOLUME_FRACTION * 6.0 * mesh.volumes
        return np.flatnonzero(inverted_mask(X, mesh.T, np.ascontiguousarray(ref), floor))
    G, flat = reference_gradients(mesh, x_ref)
    return _inverted(_deformation_gradients(mesh, x, G), flat)


def _deformation_gradients(mesh, x, G) -> np.ndarray:
    x = np.asarray(x).reshape(-1, 3)
    return np.einsum("tai,taj->tij", x[mesh.T], G, optimize=True)


def _inverted(F: np.ndarray, flat) -> np.ndarray:
    inv = np.linalg.det(F) <= 0
    if flat is not None:
        inv &= ~flat
    return np.flatnonzero(inv)


def rotate_element_blocks(K: np.ndarray, R: np.ndarray) -> np.ndarray:
    """``R_e K_e R_e^T`` blockwise: ``K`` (t, 3v, 3v) element matrices on v vertices of 3
    dofs each, ``R`` (t, 3, 3) one rotation per element."""
    t, n = K.shape[0], K.shape[1] // 3
    Kb = K.reshape(t, n, 3, n, 3)
    out = np.einsum("tik,takbl,tjl->taibj", R, Kb, R, optimize=True)
    return out.reshape(t, 3 * n, 3 * n)


def _smallest_positive_cubic_root(a, b, c, d) -> np.ndarray:
    """Per row, the smallest real root in (0, 1] of ``a x^3 + b x^2 + c x + d`` (else 1)."""
    out = np.ones(len(a))
    # only elements whose det can reach the threshold within the step need roots
    worst = d + np.minimum(0, c) + np.minimum(0, b) + np.minimum(0, a)
    idx = np.flatnonzero(worst <= 0)
    if len(idx):
        out[idx] = _smallest_positive_roots(np.stack([a[idx], b[idx], c[idx], d[idx]], axis=1))
    return out


def _smallest_positive_roots(coeffs: np.ndarray) -> np.ndarray:
    """Per row of ``coeffs`` (k, 4) = ``(a, b, c, d)``, the smallest real root in (0, 1] of
    ``a x^3 + b x^2 + c x + d`` (else 1)."""
    out = np.ones(len(coeffs))
    if not len(coeffs):
        return out
    coeffs = coeffs / np.max(np.abs(coeffs), axis=1, keepdims=True)
    for k, (ca, cb, cc, cd) in enumerate(coeffs):
        r = np.roots([ca, cb, cc, cd]) if abs(ca) > CUBIC_LEADING_TOL else np.roots([cb, cc, cd])
        r = r[np.abs(r.imag) < REAL_ROOT_TOL].real
        r = r[(r > 0) & (r <= 1)]
        if len(r):
            out[k] = r.min()
    return out
