"""The backward-Euler step energy in a skinning-eigenmode subspace, with cluster cubature.

With ``u_c = B z``, ``B = kron(Y, I_3)`` M-orthonormal and ``Z = z.reshape(q, 3)``, the
incremental potential of :class:`secondary.IncrementalPotential` becomes

    E(Z) = 1/2 |Z - Zp|^2 + h alpha/2 |Z - Z_n|^2 + h beta/2 |z - z_n|^2_{B^T K0 B}
           + h^2 [ 1/2 tr(Z^T Lq Z) + tr(Z^T (l - g)) + sum_c s_c r(Fbar_c(Z)) ]

(constants dropped; the damping with the rest stiffness ``K0``, where the full space
turns each tet's with its rotation): ``Zp = B^T M (u_n + h v_n - u_r)`` the inertial
prediction, ``Lq`` the exact quadratic part of the elastic energy, ``l`` its coupling to
the rig, ``g = B^T M gravity``, and the cluster remainder of :class:`ClusterCubature`,
with ``Sigma_c(Z) = Sigma0_c + Z^T H_c`` (``Fbar = Sigma / s``). Everything the rig enters
(``Zp``'s ``B^T M u_r``, ``l``, ``Sigma0``) is linear in the rig's positions
``x_r = X + u_r`` and comes from one ``(2q + 3K) x n`` operator, or from the rig's
parameters when ``x_r = J p``. Only ``q x q``, ``12m`` and ``K``-sized arrays are
touched per iteration: the cost of a frame does not depend on the tet count.

``rest_shape="rig"``: each cluster measures strain from the rig's shape through its
mean rig deformation gradient, ``F -> I + F(u_c) Fbar_r,c^-1`` (exactly zero elastic
energy at ``u_c = 0``); ``Lq`` is then rebuilt per step from stored cluster moments.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from secondary import ElasticEnergy
from secondary.kernels import active_kernels
from secondary.materials import ARAP
from secondary.tolerances import FLATTENED_VOLUME_FRACTION, SYSTEM_SINGLE_ABOVE

from .cubature import ClusterCubature
from .cubature_gap import CubatureGap, body_rotation
from .rotations import closest_rotations, ritz_rotations

__all__ = ["ClusteredEnergy"]


class ClusteredEnergy:
    """Reduced step energy of a skinning-eigenmode subspace (see the module docstring).

    Parameters
    ----------
    mesh : TetMesh
    material : Material
    subspace : Subspace
        Skinning eigenmodes (``subspace.Y``, ``subspace.labels``).
    M : (3n, 3n) sparse
        The solver's mass matrix (``kron(Mv, I_3)``).
    settings : SolverSettings
    J : (3n, p) rig Jacobian, optional
        For :meth:`rig_terms_from_parameters`.
    gap_correction : bool
        Subtract the cubature's second-order stiffness gap (:class:`CubatureGap`) in the
        body's frame (``rest_shape="rest"`` with fewer clusters than tets; otherwise
        ignored). Its rig term costs ``O(p q)`` a frame from the rig's parameters, ``O(n q)``
        from the rig's displacement.
    """

    def __init__(self, mesh, material, subspace, M, settings, J=None, gap_correction=False):
        Y = subspace.Y
        self.q = Y.shape[1]
        self.n = mesh.n_vertices
        self.cub = cub = ClusterCubature(mesh, Y, subspace.labels, material)
        self.K = cub.K
        self.rest_shape = settings.rest_shape
        Mv = sp.csr_matrix(M)[0::3, 0::3]
        self.YtM = np.ascontiguousarray((Mv @ Y).T)
        YtL = (cub.La @ Y).T if cub.La is not None else np.zeros_like(self.YtM)
        self._rig_op = np.ascontiguousarray(np.vstack([self.YtM, YtL]))  # (2q, n)
        self.X = np.ascontiguousarray(mesh.X)
        self.YtMX = self.YtM @ self.X
        self.g = np.zeros((self.q, 3))
        if settings.gravity is not None:
            self.g = np.outer(self.YtM.sum(axis=1), np.asarray(settings.gravity, float))
        self.alpha = float(settings.mass_damping)
        self.beta = float(settings.stiffness_damping)
        self.K0r = None
        if self.beta > 0:
            K0 = ElasticEnergy(mesh, material).hessian(mesh.X.ravel(), project=True)
            B = sp.csr_matrix(np.kron(Y, np.eye(3)))
            self.K0r = np.asarray((B.T @ (K0 @ B)).todense())
        HHs = (cub.Hc_flat.reshape(self.q, self.K, 3) / cub.s[None, :, None]).reshape(self.q, -1)
        self.D0_rest = cub.Lq - cub.c * (HHs @ cub.Hc_flat.T)
        self._J_terms = None
        if J is not None:
            self._J_terms = self._parameter_operator(J)
        self.gap = None
        if gap_correction and self.rest_shape == "rest" and cub.K < mesh.n_tets:
            self.gap = CubatureGap(mesh, Y, cub, J, material)
        self.Q = np.eye(3)
        self.g_gap = np.zeros((self.q, 3))
        self.lg_ready = _is_arap(material) and cub.c == 1.0
        if self.rest_shape == "rig":
            cub.moments()  # the per-cluster moments, once (not in the first frame)
        self._h = None
        self._body_rotation_of = None  # (sigma0, its body rotation)
        self._singles = {}  # name -> (the float64 array, its float32 copy) of the loop
        self.reset()

    # ------------------------------------------------------------------ rig terms

    def rig_terms(self, u_r: np.ndarray):
        """The rig's terms (B^T M x_r (q, 3), l (q, 3), Sigma0 (K, 3, 3)) for ``u_r`` (3n,)."""
        x = self.X + np.asarray(u_r, dtype=float).reshape(self.n, 3)
        ML = self._rig_op @ x
        terms = (ML[:self.q], ML[self.q:], self.cub.sigma(x))
        if self.gap is not None:
            Q = body_rotation(terms[2])
            terms = terms + (self.gap.rig_term_from_positions(x, terms[2], Q)
                             .reshape(self.q, 3),)
        return terms

    def _parameter_operator(self, J):
        J = sp.csr_matrix(J)
        P = J.shape[1]
        mr = np.empty((self.q, 3, P))
        lin = np.empty((self.q, 3, P))
        sig = np.empty((self.K, 3, 3, P))
        for r in range(3):
            Jr = J[r::3]  # (n, P): coordinate r of the rig positions
            ML = np.asarray((Jr.T @ self._rig_op.T).T)  # (2q, P)
            mr[:, r], lin[:, r] = ML[:self.q], ML[self.q:]
            S = (Jr.T @ self.cub.Gc).toarray().T.reshape(self.K, 3, P)  # [c, j, P]
            sig[:, r] = S
        return mr.reshape(-1, P), lin.reshape(-1, P), sig.reshape(-1, P)

    def rig_terms_from_parameters(self, p: np.ndarray):
        """The same terms for rig positions ``x_r = J p`` (costs O(p (q + K)))."""
        if self._J_terms is None:
            raise ValueError("rig parameters need the rig Jacobian at construction")
        mr, lin, sig = self._J_terms
        terms = ((mr @ p).reshape(self.q, 3), (lin @ p).reshape(self.q, 3),
                 (sig @ p).reshape(self.K, 3, 3))
        if self.gap is not None:
            if not self.gap.has_rig_term:
                raise ValueError("the cubature gap was built without the rig Jacobian")
            Q = self._body_rotation(terms[2])
            terms = terms + (self.gap.rig_term(p, Q).reshape(self.q, 3),)
        return terms

    def _body_rotation(self, sigma0: np.ndarray) -> np.ndarray:
        """:func:`body_rotation` of ``sigma0``, remembered for the same array (a frame's
        rig terms and its step ask for it in turn)."""
        last = self._body_rotation_of
        if last is None or last[0] is not sigma0:
            self._body_rotation_of = (sigma0, body_rotation(sigma0))
        return self._body_rotation_of[1]

    # ------------------------------------------------------------------ state

    def reset(self, terms=None):
        """At rest on the rig pose of ``terms`` (from :meth:`rig_terms`), zero velocity."""
        self.Z = np.zeros((self.q, 3))
        self.Z_prev = np.zeros((self.q, 3))
        self.bu = np.zeros((self.q, 3)) if terms is None else terms[0] - self.YtMX
        self.bv = np.zeros((self.q, 3))
        self.quat = np.tile([1.0, 0.0, 0.0, 0.0], (self.K, 1))

    def state(self):
        return tuple(a.copy() for a in (self.Z, self.Z_prev, self.bu, self.bv, self.quat))

    def restore(self, state):
        self.Z, self.Z_prev, self.bu, self.bv, self.quat = (a.copy() for a in state)

    def begin_step(self, h: float, terms) -> np.ndarray:
        """Fix one step's rig terms; returns the warm start ``Z`` (velocity extrapolation)."""
        mrx, lin, sigma0 = terms[:3]
        cub = self.cub
        if self.gap is not None:
            self.Q = self._body_rotation(sigma0)
            self.g_gap = terms[3] if len(terms) > 3 else np.zeros((self.q, 3))
        self.mr = mrx - self.YtMX
        self.Zp = self.bu + h * self.bv - self.mr
        self.Zn = self.Z
        if self.rest_shape == "rig":
            # det of a mean F: a volume ratio; below the floor the cluster is flattened
            if active_kernels() == "numba":
                from ..kernels.local_global import rig_frame_terms

                Gref, ok, self.Heff_flat, self.lin = rig_frame_terms(
                    cub.Hc, np.ascontiguousarray(sigma0, dtype=float), cub.s,
                    FLATTENED_VOLUME_FRACTION)
            else:
                Fr = sigma0 / cub.s[:, None, None]
                ok = np.abs(np.linalg.det(Fr)) > FLATTENED_VOLUME_FRACTION
                Gref = np.zeros_like(Fr)
                Gref[ok] = np.linalg.inv(Fr[ok])
                Heff = np.matmul(cub.Hc, Gref)  # (K, q, 3)
                self.Heff_flat = np.ascontiguousarray(Heff.transpose(1, 0, 2)
                                                      .reshape(self.q, -1))
                self.lin = Heff.sum(axis=0)
            self.flattened = int(np.sum(~ok))
            self.sigma0 = np.where(ok[:, None, None], cub.s[:, None, None] * np.eye(3), 0.0)
            self.Lq = cub.rig_quadratic(Gref)
            self._D0 = None  # Newton's constant part, formed when a Hessian asks for it
            self._system = None
        else:
            self.flattened = 0
            self.Heff_flat, self.sigma0, self.lin = cub.Hc_flat, sigma0, lin
            self.Lq, self._D0 = cub.Lq, self.D0_rest
            if h != self._h:
                self._system = None
        self._h = h
        if self._system is None or (self.gap is not None and self.K0r is not None):
            self._system = self._system_inverse(h)
        self.rhs0 = self.Zp + h * self.alpha * self.Zn - h * h * (self.lin - self.g)
        if self.K0r is not None:
            self.rhs0 = self.rhs0 + h * self.beta * (self.K0r @ self.Zn.ravel()).reshape(self.q, 3)
        return 2.0 * self.Z - self.Z_prev

    @property
    def D0(self) -> np.ndarray:
        """(q, q) the constant part of the Hessian: ``Lq - c H_s H^T``."""
        if self._D0 is None:
            cub = self.cub
            HHs = (self.Heff_flat.reshape(self.q, self.K, 3)
                   / cub.s[None, :, None]).reshape(self.q, -1)
            self._D0 = self.Lq - cub.c * (HHs @ self.Heff_flat.T)
        return self._D0

    def _system_inverse(self, h):
        """Inverse of the local-global system matrix (q, q), or (3q, 3q) with beta."""
        A = (1.0 + h * self.alpha) * np.eye(self.q) + h * h * self.Lq
        if self.gap is not None:
            # in the body's frame (kron(A, I) commutes with the rotation), or with the
            # rest damping in the world frame, refactored each step
            A = np.kron(A, np.eye(3))
            if self.K0r is not None:
                Rq = np.kron(np.eye(self.q), self.Q)
                A = A + h * self.beta * self.K0r - h * h * (Rq @ self.gap.dK @ Rq.T)
            else:
                A = A - h * h * self.gap.dK
        elif self.K0r is not None:
            A = np.kron(A, np.eye(3)) + h * self.beta * self.K0r
        return _spd_inverse(A)

    # ------------------------------------------------------------------ the gap

    def _gap_value(self, Z) -> float:
        """The subtracted gap ``1/2 z'^T dK z' + z'^T g`` at ``Z`` (body frame)."""
        zb = (Z @ self.Q).ravel()
        return float(0.5 * zb @ (self.gap.dK @ zb) + zb @ self.g_gap.ravel())

    def _gap_gradient(self, Z) -> np.ndarray:
        """(q, 3) the gap's gradient in ``Z`` (world frame)."""
        zb = (Z @ self.Q).ravel()
        gb = (self.gap.dK @ zb).reshape(self.q, 3) + self.g_gap
        return gb @ self.Q.T

    def end_step(self, Z: np.ndarray, h: float) -> None:
        bu = self.mr + Z
        self.bv = (bu - self.bu) / h
        self.bu = bu
        self.Z_prev = self.Z
        self.Z = Z

    # ------------------------------------------------------------------ the energy

    def sigma(self, Z):
        """(K, 3, 3) cluster sums ``Sigma_c(Z)``."""
        S = (Z.T @ self.Heff_flat).reshape(3, self.K, 3).transpose(1, 0, 2)
        return self.sigma0 + S

    def energy(self, Z) -> float:
        """The step energy at ``Z`` (q, 3), constants dropped."""
        h = self._h
        d = Z - self.Zp
        E = 0.5 * np.sum(d * d)
        dn = Z - self.Zn
        E += 0.5 * h * self.alpha * np.sum(dn * dn)
        if self.K0r is not None:
            E += 0.5 * h * self.beta * dn.ravel() @ (self.K0r @ dn.ravel())
        Fbar = self.sigma(Z) / self.cub.s[:, None, None]
        E += h * h * (0.5 * np.sum(Z * (self.Lq @ Z)) + np.sum(Z * (self.lin - self.g))
                      + self.cub.remainder(Fbar))
        if self.gap is not None:
            E -= h * h * self._gap_value(Z)
        return float(E)

    def difference(self, Z, D, a: float) -> float:
        """``E(Z + a D) - E(Z)`` term by term (the quadratic terms exactly, the remainder
        cluster by cluster), so that a line search still sees decreases near convergence."""
        h, s = self._h, self.cub.s[:, None, None]
        aD = a * D
        dE = np.sum(aD * (Z - self.Zp)) + 0.5 * np.sum(aD * aD)
        dE += h * self.alpha * (np.sum(aD * (Z - self.Zn)) + 0.5 * np.sum(aD * aD))
        if self.K0r is not None:
            KD = (self.K0r @ aD.ravel()).reshape(self.q, 3)
            dE += h * self.beta * (np.sum(KD * (Z - self.Zn)) + 0.5 * np.sum(KD * aD))
        LD = self.Lq @ aD
        dE += h * h * (np.sum(LD * Z) + 0.5 * np.sum(LD * aD) + np.sum(aD * (self.lin - self.g)))
        F0 = self.sigma(Z) / s
        dF = (aD.T @ self.Heff_flat).reshape(3, self.K, 3).transpose(1, 0, 2) / s
        dE += h * h * self.cub.remainder_difference(F0, dF)
        if self.gap is not None:
            zb, db = (Z @ self.Q).ravel(), (aD @ self.Q).ravel()
            Kd = self.gap.dK @ db
            dE -= h * h * (zb @ Kd + 0.5 * db @ Kd + db @ self.g_gap.ravel())
        return float(dE)

    def gradient(self, Z) -> np.ndarray:
        """(q, 3) dE/dZ."""
        h = self._h
        Fbar = self.sigma(Z) / self.cub.s[:, None, None]
        P = self.cub.remainder_gradient(Fbar)  # (K, 3, 3) [c, i, j]
        Pf = P.transpose(0, 2, 1).reshape(-1, 3)  # [(c, j), i]
        g = (1.0 + h * self.alpha) * Z + h * h * (self.Lq @ Z) - self.rhs0
        g += h * h * (self.Heff_flat @ Pf)
        if self.K0r is not None:
            g += h * self.beta * (self.K0r @ Z.ravel()).reshape(self.q, 3)
        if self.gap is not None:
            g -= h * h * self._gap_gradient(Z)
        return g

    def hessian(self, Z) -> np.ndarray:
        """(3q, 3q) d2E/dz2 on ``z = Z.ravel()``, the remainder's projected PSD."""
        h, q, K = self._h, self.q, self.K
        Fbar = self.sigma(Z) / self.cub.s[:, None, None]
        Hr = self.cub.remainder_hessian(Fbar).reshape(K, 3, 3, 3, 3)  # c,i,j,i',j'
        He = self.Heff_flat.reshape(q, K, 3)  # k, c, j
        T = np.einsum("cijab,kcb->cjiak", Hr, He, optimize=True)  # c, j, i, i', k'
        Hz = (He.reshape(q, -1) @ T.reshape(3 * K, -1)).reshape(q, 3, 3, q)  # k, i, i', k'
        H = h * h * Hz.transpose(0, 1, 3, 2).reshape(3 * q, 3 * q)
        H += np.kron((1.0 + h * self.alpha) * np.eye(q) + h * h * self.D0, np.eye(3))
        if self.K0r is not None:
            H += h * self.beta * self.K0r
        if self.gap is not None:
            Rq = np.kron(np.eye(q), self.Q)
            H -= h * h * (Rq @ self.gap.dK @ Rq.T)
        return 0.5 * (H + H.T)

    # ------------------------------------------------------------------ local-global

    def kernel_arguments(self):
        """What the compiled loop (:func:`secondary.kernels.local_global.
        local_global_solve`) takes of this step: ``(H, Sigma0, quat, rhs0, h^2, A^-1, Q,
        g)`` with ``Q`` the frame the linear solve is in and ``g`` the gap's rig term in
        it (see that module); ``quat`` is this energy's own, updated in place."""
        h2 = self._h ** 2
        Q, g = np.eye(3), np.zeros((self.q, 3))
        if self.gap is not None and self.K0r is None:
            Q, g = self.Q, self.g_gap
        elif self.gap is not None:
            g = self.g_gap @ self.Q.T
        if not self.quat.flags.c_contiguous:
            self.quat = np.ascontiguousarray(self.quat)
        c = np.ascontiguousarray
        # past SYSTEM_SINGLE_ABOVE rows the loop reads the system's inverse and the
        # cluster matrix in float32 (its products are summed in float64): the gap's 3q x 3q
        # inverse at 64 modes is 4.7 MB of float64 read every iteration, Heff_flat 1.9 MB
        # read twice at 300 clusters, both out of cache; their rounding, 6e-8 of each
        # entry, is that of a nearby system, so the loop converges as before, to a fixed
        # point that moves by that much relative to the step
        single = self._system.shape[0] > SYSTEM_SINGLE_ABOVE
        return (self._single("Heff_flat", single), c(self.sigma0, dtype=float), self.quat,
                c(self.rhs0), float(h2), self._single("_system", single), c(Q), c(g))

    def _single(self, name: str, single: bool) -> np.ndarray:
        """The array ``self.<name>`` as the compiled loop reads it: its float32 copy
        (kept while the array is the same) when ``single``, else contiguous float64."""
        A = getattr(self, name)
        if not single:
            return np.ascontiguousarray(A)
        kept = self._singles.get(name)
        if kept is None or kept[0] is not A:
            kept = self._singles[name] = (A, np.ascontiguousarray(A, dtype=np.float32))
        return kept[1]

    def local_global(self, Z, exact_rotations=False):
        """One local-global iteration (ARAP): cluster rotations (exact, or one warm-started
        Rayleigh-Ritz step), then the linear solve."""
        S = self.sigma(Z)
        if exact_rotations:
            R = closest_rotations(S)
        else:
            R, self.quat = ritz_rotations(S, self.quat)
        rhs = self.rhs0 + (self._h ** 2) * (self.Heff_flat @ R.transpose(0, 2, 1).reshape(-1, 3))
        if self.gap is not None and self.K0r is None:
            rb = rhs @ self.Q + (self._h ** 2) * self.g_gap  # the body's frame
            return (self._system @ rb.ravel()).reshape(self.q, 3) @ self.Q.T
        if self.gap is not None:
            rhs = rhs + (self._h ** 2) * (self.g_gap @ self.Q.T)
        if self._system.shape[0] == self.q:
            return self._system @ rhs
        return (self._system @ rhs.ravel()).reshape(self.q, 3)


def _spd_inverse(A: np.ndarray) -> np.ndarray:
    """The inverse of a symmetric positive definite ``A`` by its Cholesky factor
    (LAPACK ``potrf`` and ``potri``: a third of a general inverse's work, and none of
    the wrappers' overhead, which at 64 x 64 is most of the cost).

    Raises
    ------
    numpy.linalg.LinAlgError
        When ``A`` is not positive definite.
    """
    c, info = sla.lapack.dpotrf(A, lower=False, clean=True)
    if info == 0:
        inv, info = sla.lapack.dpotri(c, lower=False)
    if info != 0:
        raise np.linalg.LinAlgError(f"the reduced system is not positive definite "
                                    f"(LAPACK info {info})")
    return np.triu(inv) + np.triu(inv, 1).T


def _is_arap(material) -> bool:
    return isinstance(material, ARAP)
