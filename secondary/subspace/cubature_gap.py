"""The cluster cubature's stiffness gap, measured once and taken out of the reduced step.

With one cubature point per cluster the remainder ``r`` of the elastic energy is
evaluated at the cluster's mean deformation gradient. To second order about the rest
shape, with ``D = F - I`` and ``Hr = r''(I)`` (9 x 9; for ARAP minus the projection onto
the skew part: the clusters' energy is a sum of ``-|F|_*``),

    gap(u) = sum_c s_c 1/2 Dbar_c : Hr : Dbar_c - sum_e w_e 1/2 D_e : Hr : D_e,

the cluster energy minus the exact one: for ARAP the within-cluster variance of the
tets' infinitesimal rotations (Jensen: ``gap >= 0``, which is why a clustered step is too
stiff, its motion too small and too fast). The gap is a quadratic form in ``u`` that
vanishes on every field whose gradient is the same over each cluster (rigid motions,
affine fields) and is exactly zero with one cluster per tet.

The reduced step subtracts it, in the body's frame: the displacement ``Q^T (x_r + B z)
- X`` with ``Q`` the rotation of the rig's mean deformation gradient, so that a rig that
turns the whole body turns the correction with it. Its parts in the reduced coordinates:

    gap = 1/2 z'^T dK z' + z'^T g(p, Q) + const,   z' = B^T-rotated z (``Z' = Z Q``),

``dK`` (3q, 3q) PSD, and ``g`` linear in the rig's deformation gradients, precomputed
per rig parameter when the rig has parameters (``T`` (3q, 3, 3, p)), else from the
cluster sums the step already has (then only the part the clusters see, not the
per-tet rig strain). Measured on the fish in ``docs/subspace.md``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..kernels import active_kernels
from .cubature import _cluster_material

__all__ = ["CubatureGap", "GAP_CHUNK"]

#: tets per block when accumulating over all tets (memory: block x q x 81 floats)
GAP_CHUNK = 512


def _remainder_hessians(cub, material=None, vol=None) -> np.ndarray:
    """(K, 9, 9) ``r''(I)`` of every cluster's (normalised) material, row-major vec; with
    the tets' own ``material`` and volumes ``vol``, (t, 9, 9) of every tet's."""
    if material is None:
        m, n = cub.material, cub.K
    else:
        n = len(cub.labels)
        m = _cluster_material(material, cub.scale, vol * cub.scale, np.arange(n), n)
    I = np.broadcast_to(np.eye(3), (n, 3, 3)).copy()
    H = np.asarray(m.hessian(I, project=False), dtype=float).reshape(n, 9, 9)
    return H - cub.c * np.eye(9)[None]


class CubatureGap:
    """The second-order gap between the cluster cubature and the exact energy.

    Parameters
    ----------
    mesh : TetMesh
    Y : (n, q) float
        The vertex basis (``B = kron(Y, I_3)``).
    cub : ClusterCubature
    J : (3n, p) sparse or dense, optional
        The rig Jacobian, for the rig's strain term from its parameters.
    material : Material, optional
        The tets' own material, when its parameters' ratios vary over the mesh (the
        clusters then carry averaged ones): the exact part takes every tet's ``r''(I)``.

    Attributes
    ----------
    dK : (3q, 3q) float
        Hessian of the gap in ``z`` (ordered as ``Z.ravel()``), PSD up to round-off.
    T : (3q, 3, 3, p) float or None
        ``g[(k, i)] = sum_{a, r, P} T[(k, i), a, r, P] Q[r, a] p_P - g0``.
    g0 : (3q,) float
        The same at the rest shape (so that ``g = 0`` at rest).
    """

    def __init__(self, mesh, Y: np.ndarray, cub, J=None, material=None):
        q = Y.shape[1]
        self.q = q
        Hr = _remainder_hessians(cub)  # (K, 9, 9)
        Hr4 = Hr.reshape(cub.K, 3, 3, 3, 3)  # c, i, j, a, b
        uniform = bool(np.all(Hr == Hr[:1]))
        # the exact energy's r''(I) per tet: the clusters' when they share one, else each
        # tet's own (a material whose parameter ratios vary over the mesh)
        HrT = None if uniform or material is None else \
            _remainder_hessians(cub, material, mesh.volumes).reshape(-1, 3, 3, 3, 3)
        labels, w = cub.labels, cub.omega
        G = mesh.shape_gradients
        T = mesh.T
        dK = np.zeros((q, 3, q, 3))
        P = None
        if J is not None:
            Jd = J.toarray() if sp.issparse(J) else np.asarray(J, dtype=float)
            P = Jd.shape[1]
            Jr = [np.ascontiguousarray(Jd[r::3]) for r in range(3)]  # (n, P)
            Tex = np.zeros((q, 3, 3, 3, P))  # k, i, a, r, P
        # exact part: sum_e w_e L_e^T Hr L_e, and its cross term with the rig, as Hr
        # contracted with the moments sum_e w_e H_e (x) H_e and sum_e w_e H_e (x) D_e of
        # each group of tets sharing one Hr (all of them for a uniform material): matrix
        # products over the tets, then small contractions
        if uniform:
            groups = [(slice(s, min(s + GAP_CHUNK, mesh.n_tets)), 0)
                      for s in range(0, mesh.n_tets, GAP_CHUNK)]
        else:
            groups = [(slice(s, min(s + GAP_CHUNK // 8, mesh.n_tets)), None)
                      for s in range(0, mesh.n_tets, GAP_CHUNK // 8)]
        Me = np.zeros((q, 3, q, 3))
        Ce = np.zeros((q, 3, 3, 3, P)) if P is not None else None
        for e, c in groups:
            H = np.einsum("taq,taj->tqj", Y[T[e]], G[e])  # (tc, q, 3)
            tc = H.shape[0]
            if tc == 0:
                continue
            Hw = (H * w[e, None, None]).reshape(tc, -1)
            if P is not None:
                D = np.stack([np.einsum("tap,taj->tjp", Jr[r][T[e]], G[e]) for r in range(3)],
                             axis=1)  # (tc, r, b, P)
            if uniform:
                Me += (Hw.T @ H.reshape(tc, -1)).reshape(q, 3, q, 3)  # k, j, l, b
                if P is not None:
                    Ce += (Hw.T @ D.reshape(tc, -1)).reshape(q, 3, 3, 3, P)  # k, j, r, b, P
            else:  # one Hr per tet: the contraction tet by tet
                He = HrT[e] if HrT is not None else Hr4[labels[e]]
                X1 = np.einsum("tkj,tijab->tkiab", Hw.reshape(tc, q, 3), He, optimize=True)
                dK -= np.einsum("tkiab,tlb->kila", X1, H, optimize=True)
                if P is not None:
                    Tex += np.einsum("tkiab,trbp->kiarp", X1, D, optimize=True)
        if uniform:
            dK -= np.einsum("ijab,kjlb->kila", Hr4[0], Me, optimize=True)
            if P is not None:
                Tex += np.einsum("ijab,kjrbp->kiarp", Hr4[0], Ce, optimize=True)
        # cluster part: sum_c (1/s_c) Lc^T Hr_c Lc (Hc = sum_e w_e H_e)
        Hc = cub.Hc  # (K, q, 3)
        Xc = np.einsum("ckj,cijab->ckiab", Hc / cub.s[:, None, None], Hr4, optimize=True)
        self._Xc = Xc
        self._build = (mesh, Y, cub, Hr4)
        self._HrT = HrT
        self._W = None
        dK += np.einsum("ckiab,clb->kila", Xc, Hc, optimize=True)
        dK = dK.reshape(3 * q, 3 * q)
        self.dK = 0.5 * (dK + dK.T)
        self.T = None
        self.g0 = np.zeros(3 * q)
        if P is not None:
            # cluster sums of the rig's deformation gradients: sum_e w_e D_e per cluster
            Dc = np.stack([np.asarray((sp.csr_matrix(Jr[r]).T @ cub.Gc).todense()).T
                           .reshape(cub.K, 3, P) for r in range(3)], axis=1)  # c, r, b, P
            Tcl = np.einsum("ckiab,crbp->kiarp", Xc, Dc, optimize=True)
            self.T = (Tcl - Tex).reshape(3 * q, 3, 3, P)
        # the constant D = -I: -sum_e w_e L_e^T Hr vec(I) + cluster, i.e. T at F = I
        self.g0 = self._rest_term(mesh, Y, cub, Hr4)
        self._P = P

    def _rest_term(self, mesh, Y, cub, Hr4) -> np.ndarray:
        """(3q,) the gap's gradient term of ``F = I`` (cluster minus exact), so that the
        rig term is zero at the rest shape."""
        q = self.q
        g = np.zeros((q, 3))
        I = np.eye(3)
        for s in range(0, mesh.n_tets, GAP_CHUNK):
            e = slice(s, min(s + GAP_CHUNK, mesh.n_tets))
            H = np.einsum("taq,taj->tqj", Y[mesh.T[e]], mesh.shape_gradients[e])
            Hw = H * cub.omega[e, None, None]
            He = self._HrT[e] if self._HrT is not None else Hr4[cub.labels[e]]
            HrI = np.einsum("tijab,ab->tij", He, I)
            g -= np.einsum("tkj,tij->ki", Hw, HrI)
        HrIc = np.einsum("cijab,ab->cij", Hr4, I)
        g += np.einsum("ckj,cij->ki", cub.Hc, HrIc)  # s_c Fbar = Sigma = s_c I: Hc / s * s
        return g.ravel()

    @property
    def has_rig_term(self) -> bool:
        return self.T is not None

    def rig_term(self, p: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """(3q,) the gap's linear term in the body's frame for rig parameters ``p``."""
        P = self.T.shape[-1]
        Tp = self.T.reshape(-1, P) @ p  # (3q * 9,) [(k, i), a, r]: one matrix-vector
        return Tp.reshape(len(self.g0), 9) @ Q.T.ravel() - self.g0  # sum_ar Tp Q[r, a]


    def rig_term_from_positions(self, x: np.ndarray, sigma0: np.ndarray,
                                Q: np.ndarray) -> np.ndarray:
        """(3q,) :meth:`rig_term` from the rig's positions ``x`` (n, 3) and their cluster
        sums ``sigma0`` (K, 3, 3), for a rig given as displacements: ``O(n q)`` a frame
        through a ``(3q, 3n)`` operator built at the first call."""
        if self._W is None:
            self._W = self._position_operator()
        y = np.asarray(x, dtype=float) @ Q  # Q^T x per vertex
        exact = self._W @ y.ravel()
        cluster = np.einsum("ckiab,cab->ki", self._Xc, np.einsum("ra,crb->cab", Q, sigma0),
                            optimize=True).ravel()
        return cluster - exact - self.g0

    def _position_operator(self) -> np.ndarray:
        """(3q, 3n) the exact part of the rig term on body-frame positions:
        ``sum_e w_e L_e^T Hr vec(F_e(y))``."""
        mesh, Y, cub, Hr4 = self._build
        q, n = self.q, mesh.n_vertices
        W = np.zeros((3 * q, n, 3))
        for s in range(0, mesh.n_tets, GAP_CHUNK):
            e = slice(s, min(s + GAP_CHUNK, mesh.n_tets))
            G = mesh.shape_gradients[e]
            H = np.einsum("taq,taj->tqj", Y[mesh.T[e]], G)
            X1 = np.einsum("tkj,tijab->tkiab", H * cub.omega[e, None, None],
                           self._HrT[e] if self._HrT is not None else Hr4[cub.labels[e]],
                           optimize=True)
            C = np.einsum("tkiab,tvb->tvkia", X1, G, optimize=True)  # (tc, 4, q, 3, 3)
            tc = C.shape[0]
            C = C.reshape(tc * 4, 3 * q, 3)
            rows = mesh.T[e].ravel()
            S = sp.csr_matrix((np.ones(tc * 4), (rows, np.arange(tc * 4))), shape=(n, tc * 4))
            for a in range(3):
                W[:, :, a] += (S @ C[:, :, a]).T
        return W.reshape(3 * q, 3 * n)


def body_rotation(sigma0: np.ndarray) -> np.ndarray:
    """(3, 3) the rotation of the summed cluster deformation gradients (K, 3, 3)."""
    S = np.sum(sigma0, axis=0)
    if active_kernels() == "numba":
        from ..kernels.local_global import polar_rotation

        return polar_rotation(S)
    U, _, Vt = np.linalg.svd(S)
    if np.linalg.det(U @ Vt) < 0:
        U[:, -1] = -U[:, -1]
    return U @ Vt
