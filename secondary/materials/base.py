"""Shared pieces of the per-element hyperelastic kernels.

Every material works on a batch of deformation gradients ``F : (t, 3, 3) float`` (one per
element) and returns per-element values; nothing here loops over elements in Python.

Conventions used by every material in this package:

* ``vec(F)`` is ROW-MAJOR: ``vec(F)[3 * i + j] = F[i, j]``, i.e. ``F.reshape(t, 9)``. A
  Hessian ``H : (t, 9, 9)`` is ``d2 psi / dvec(F)^2`` in that ordering.
* Energies are densities per unit rest volume. With stiffness parameters in Pa the energy
  density is in Pa = J/m^3, the first Piola-Kirchhoff stress in Pa and the Hessian in Pa
  (per unit strain squared).
* The singular value decomposition is rotation-variant (``svd_rv``): ``U`` and ``V`` are
  rotations and an inversion shows up as a negative smallest singular value.

Projected Hessians come from the analytic eigensystem of each energy (Smith, De Goes, Kim
2019): 3 twist and 3 flip modes with closed-form eigenvalues plus a 3x3 scaling block.
The materials give the twist and flip eigenvalues as closed forms in which the ratios
``(psi_i -+ psi_j) / (sigma_i -+ sigma_j)`` have been divided out, so repeated singular
values are exact, not a special case. The one remaining singularity, ``sigma_i + sigma_j
-> 0`` in the ARAP-like twist term, is where the exact Hessian is unbounded (the rotation
is not differentiable); its eigenvalue goes to -infinity and the projection clamps it to
0. The 3x3 scaling blocks that are not positive definite are projected by vectorised
Jacobi sweeps (``np.linalg.eigh`` for any that do not converge), so the projection
equals the ``eigh`` projection of the exact 9x9 Hessian to rounding.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

__all__ = ["lame", "Material", "svd_rv", "project_psd"]

_TINY = 1e-300
# The three twist/flip pairs (i, j), indexed by the complementary singular value k:
# pair k couples sigma_i and sigma_j with (i, j) = ((k + 1) % 3, (k + 2) % 3).
_PAIRS = ((1, 2), (2, 0), (0, 1))
_SQRT_HALF = np.sqrt(0.5)
_JACOBI_PAIRS = ((0, 1), (0, 2), (1, 2))


def lame(youngs_modulus, poisson_ratio):
    """Lame parameters from Young's modulus and Poisson's ratio.

    Parameters
    ----------
    youngs_modulus : float or (t,) float
        Young's modulus E in Pa; must be > 0.
    poisson_ratio : float or (t,) float
        Poisson's ratio nu, dimensionless; must satisfy -1 < nu < 0.5.

    Returns
    -------
    mu : float or (t,) float
        Shear modulus E / (2 (1 + nu)) in Pa.
    lam : float or (t,) float
        First Lame parameter E nu / ((1 + nu) (1 - 2 nu)) in Pa (negative for nu < 0).

    Raises
    ------
    ValueError
        If E is not positive and finite or nu is outside (-1, 0.5).
    """
    E = np.asarray(youngs_modulus, dtype=float)
    nu = np.asarray(poisson_ratio, dtype=float)
    if not np.all(np.isfinite(E)) or not np.all(E > 0):
        raise ValueError(
            f"youngs_modulus must be positive and finite (in Pa), got {youngs_modulus!r}"
        )
    if not np.all(np.isfinite(nu)) or not np.all((nu > -1.0) & (nu < 0.5)):
        raise ValueError(
            f"poisson_ratio must satisfy -1 < nu < 0.5 (0.5 is incompressible and has no "
            f"finite lambda), got {poisson_ratio!r}"
        )
    mu = E / (2.0 * (1.0 + nu))
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    if mu.ndim == 0:
        return float(mu), float(lam)
    return mu, lam


class Material(ABC):
    """A hyperelastic energy density evaluated on all elements at once.

    Subclasses are frozen dataclasses whose stiffness parameters are floats or ``(t,)``
    arrays (one value per element), broadcast against the elements of ``F``.
    """

    @abstractmethod
    def energy(self, F: np.ndarray) -> np.ndarray:
        """Energy density per unit rest volume.

        Parameters
        ----------
        F : (t, 3, 3) float
            Deformation gradients.

        Returns
        -------
        (t,) float
            psi(F) in Pa (J/m^3) when the stiffness parameters are in Pa.
        """

    @abstractmethod
    def gradient(self, F: np.ndarray) -> np.ndarray:
        """First Piola-Kirchhoff stress dpsi/dF.

        Parameters
        ----------
        F : (t, 3, 3) float
            Deformation gradients.

        Returns
        -------
        (t, 3, 3) float
            P[e, i, j] = dpsi_e / dF[e, i, j], in Pa.
        """

    @abstractmethod
    def hessian(self, F: np.ndarray, project: bool = True) -> np.ndarray:
        """Second derivative d2psi/dvec(F)^2 with row-major vec (``F.reshape(t, 9)``).

        Parameters
        ----------
        F : (t, 3, 3) float
            Deformation gradients.
        project : bool
            If True return the per-element positive semi-definite projection (negative
            eigenvalues clamped to zero) instead of the exact Hessian.

        Returns
        -------
        (t, 9, 9) float
            Symmetric per-element Hessians in Pa.
        """


# ----------------------------------------------------------------------------------------
# parameters and inputs


def _as_parameter(value, name: str, nonnegative: bool):
    """A validated stiffness parameter: a float or a read-only (t,) float array."""
    arr = np.array(value, dtype=float)
    if arr.ndim > 1:
        raise ValueError(
            f"{name} must be a float or a (t,) array of per-element values, got shape "
            f"{arr.shape}"
        )
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    if nonnegative and not np.all(arr >= 0):
        raise ValueError(f"{name} must be >= 0 (a stiffness in Pa), got {value!r}")
    if arr.ndim == 0:
        return float(arr)
    arr.setflags(write=False)
    return arr


def _per_element(value, t: int, name: str) -> np.ndarray:
    """The parameter as a (t,) array, checking a per-element array has length t."""
    if isinstance(value, np.ndarray) and value.shape != (t,):
        raise ValueError(
            f"{name} has {value.shape[0]} per-element values but F has {t} elements"
        )
    return np.broadcast_to(value, (t,))


def _check_F(F) -> np.ndarray:
    F = np.asarray(F, dtype=float)
    if F.ndim != 3 or F.shape[1:] != (3, 3):
        raise ValueError(f"F must have shape (t, 3, 3), got {F.shape}")
    return F


def _det3(F: np.ndarray) -> np.ndarray:
    """det F : (t,) of F : (t, 3, 3)."""
    a, b, c = F[:, 0, 0], F[:, 0, 1], F[:, 0, 2]
    d, e, f = F[:, 1, 0], F[:, 1, 1], F[:, 1, 2]
    g, h, i = F[:, 2, 0], F[:, 2, 1], F[:, 2, 2]
    return a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g)


def _cofactor(F: np.ndarray) -> np.ndarray:
    """dJ/dF = J F^-T : (t, 3, 3), defined for singular F too."""
    a, b, c = F[:, 0, 0], F[:, 0, 1], F[:, 0, 2]
    d, e, f = F[:, 1, 0], F[:, 1, 1], F[:, 1, 2]
    g, h, i = F[:, 2, 0], F[:, 2, 1], F[:, 2, 2]
    C = np.empty_like(F)
    C[:, 0, 0] = e * i - f * h
    C[:, 0, 1] = f * g - d * i
    C[:, 0, 2] = d * h - e * g
    C[:, 1, 0] = c * h - b * i
    C[:, 1, 1] = a * i - c * g
    C[:, 1, 2] = b * g - a * h
    C[:, 2, 0] = b * f - c * e
    C[:, 2, 1] = c * d - a * f
    C[:, 2, 2] = a * e - b * d
    return C


def _det_hessian_pattern():
    """Sparsity of d2J/dvec(F)^2: entry ``rows[n]`` (of 81) is ``signs[n] * vec(F)[cols[n]]``.

    d2J / dF_ij dF_kl = eps_ikm eps_jln F_mn: 36 non-zeros, each +-one entry of F.
    """
    eps = np.zeros((3, 3, 3))
    eps[0, 1, 2] = eps[1, 2, 0] = eps[2, 0, 1] = 1.0
    eps[0, 2, 1] = eps[2, 1, 0] = eps[1, 0, 2] = -1.0
    C = np.einsum("ikm,jln->ijklmn", eps, eps).reshape(81, 9)
    rows, cols = np.nonzero(C)
    return rows, cols, C[rows, cols]


_HJ_ROWS, _HJ_COLS, _HJ_SIGNS = _det_hessian_pattern()


def _hessian_of_det(F: np.ndarray) -> np.ndarray:
    """d2J/dvec(F)^2 : (t, 9, 9), row-major vec; linear in F.

    A gather, not a matrix product: a 2-D BLAS call here would start OpenBLAS threads.
    """
    H = np.zeros((F.shape[0], 81))
    H[:, _HJ_ROWS] = F.reshape(-1, 9)[:, _HJ_COLS] * _HJ_SIGNS
    return H.reshape(-1, 9, 9)


# Elements per block in _chunked: small enough that the (block, 9, 9) temporaries stay in
# cache and are recycled by the allocator instead of page-faulting fresh memory each call.
_CHUNK = 2048


def _chunked(func, out, *arrays):
    """Evaluate ``func`` on consecutive blocks of elements, writing into ``out``.

    A loop over blocks of ``_CHUNK`` elements, not over elements: ``func`` is vectorised.

    Parameters
    ----------
    func : callable
        ``func(*blocks) -> (b, ...)`` for blocks of the arrays below.
    out : (t, ...) float
        Preallocated result.
    *arrays : (t, ...) arrays
        Per-element inputs, sliced along their first axis.
    """
    t = out.shape[0]
    for s in range(0, t, _CHUNK):
        e = min(s + _CHUNK, t)
        out[s:e] = func(*(a[s:e] for a in arrays))
    return out


# ----------------------------------------------------------------------------------------
# rotation-variant SVD


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _jacobi_rotation(alpha, beta, gamma):
    """Cosine and sine of the plane rotation that makes two columns orthogonal.

    alpha, beta are the squared norms of the columns p, q and gamma their inner product;
    the rotation p' = c p - s q, q' = s p + c q is the smaller of the two that zero gamma.
    """
    d = beta - alpha
    g2 = 2.0 * gamma
    r = np.sqrt(d * d + g2 * g2) + _TINY
    tan = g2 / (d + np.copysign(r, d))
    c = 1.0 / np.sqrt(1.0 + tan * tan)
    return tan, c, c * tan


def _rotate(X: np.ndarray, p: int, q: int, c: np.ndarray, s: np.ndarray) -> None:
    xp = X[p]
    xq = X[q]
    xp_new = c * xp - s * xq
    X[q] = s * xp + c * xq
    X[p] = xp_new


def _jacobi_sweeps(G: dict, W: np.ndarray, sweeps: int) -> None:
    """Cyclic two-sided Jacobi sweeps on batched symmetric 3x3 matrices, in place.

    G maps (i, j), i <= j, to the (t,) entries of the matrices; W : (3, 3, t) accumulates
    the rotations (W[p] is the p-th eigenvector estimate). G tends to W^T G0 W, diagonal.
    """
    zero = np.zeros(W.shape[2])
    for _ in range(sweeps):
        for p, q in _JACOBI_PAIRS:
            r = 3 - p - q
            tan, c, s = _jacobi_rotation(G[p, p], G[q, q], G[p, q])
            tg = tan * G[p, q]
            G[p, p] = G[p, p] - tg
            G[q, q] = G[q, q] + tg
            G[p, q] = zero
            krp, krq = (min(r, p), max(r, p)), (min(r, q), max(r, q))
            grp, grq = G[krp], G[krq]
            G[krp] = c * grp - s * grq
            G[krq] = s * grp + c * grq
            _rotate(W, p, q, c, s)


def _svd_rv_lapack(F: np.ndarray):
    """Reference rotation-variant SVD through np.linalg.svd (slower, same contract)."""
    U, S, Vt = np.linalg.svd(F)
    fu = np.sign(_det3(U))
    fv = np.sign(_det3(Vt))
    U[:, :, 2] *= fu[:, None]
    Vt[:, 2, :] *= fv[:, None]
    S[:, 2] *= fu * fv
    return U, S, Vt


def _svd_rv(F: np.ndarray, tol: float = 1e-14, gram_sweeps: int = 3, max_sweeps: int = 12):
    t = F.shape[0]
    if t == 0:
        return np.zeros((0, 3, 3)), np.zeros((0, 3)), np.zeros((0, 3, 3))
    scale = np.abs(F).max(axis=(1, 2))
    scale[scale == 0] = 1.0
    # Fc[p, i] = F[:, i, p] / scale: the columns of the scaled F, component-major
    Fc = F.transpose(2, 1, 0) / scale

    # Arrays are component-major, (3, 3, t) or (3, t), so that every operation below is a
    # contiguous vector operation over the elements. W[p] is column p of V.
    W = np.zeros((3, 3, t))
    W[0, 0] = W[1, 1] = W[2, 2] = 1.0

    # 1. A few cheap two-sided Jacobi sweeps on the Gram matrix Fs^T Fs give V roughly.
    G = {(i, j): _dot(Fc[i], Fc[j]) for i in range(3) for j in range(i, 3)}
    _jacobi_sweeps(G, W, gram_sweeps)

    # 2. One-sided (Hestenes) Jacobi on the columns of A = Fs V until they are orthogonal
    #    to `tol`: accurate for small singular values, and V stays a product of rotations.
    A = np.empty((3, 3, t))  # A[p] = Fs v_p
    for p in range(3):
        A[p] = Fc[0] * W[p, 0] + Fc[1] * W[p, 1] + Fc[2] * W[p, 2]
    tol2 = tol * tol
    for sweep in range(max_sweeps + 1):
        n2 = (A * A).sum(axis=1)
        excess = [_dot(A[p], A[q]) ** 2 - tol2 * n2[p] * n2[q] for p, q in _JACOBI_PAIRS]
        converged = max(e.max() for e in excess) <= 0
        if converged or sweep == max_sweeps:
            break
        for p, q in _JACOBI_PAIRS:
            ap, aq = A[p], A[q]
            _, c, s = _jacobi_rotation(_dot(ap, ap), _dot(aq, aq), _dot(ap, aq))
            _rotate(A, p, q, c, s)
            _rotate(W, p, q, c, s)
    bad = None if converged else (excess[0] > 0) | (excess[1] > 0) | (excess[2] > 0)

    # 3. Sort columns by norm, descending. A swap of two columns of both A and V, with one
    #    of them negated, keeps A V^T and det V = +1. Exact 0/1 blends, no np.where.
    for p, q in ((0, 1), (1, 2), (0, 1)):
        m = (n2[q] > n2[p]).astype(float)
        k = 1.0 - m
        for X in (A, W):
            xp = X[p].copy()
            xq = X[q]
            X[p] = m * xq + k * xp
            X[q] = k * xq - m * xp
        np_, nq = n2[p].copy(), n2[q]
        n2[p] = m * nq + k * np_
        n2[q] = m * np_ + k * nq

    # 4. U from the columns: u1, u2 normalised (Gram-Schmidt), u3 = u1 x u2 so det U = +1;
    #    sigma_3 = u3 . a3 then carries the sign of det F.
    s1 = np.sqrt(n2[0])
    ok1 = s1 > np.finfo(float).tiny
    with np.errstate(invalid="ignore", divide="ignore"):
        u1 = A[0] / s1
    if not ok1.all():
        u1[:, ~ok1] = np.array([[1.0], [0.0], [0.0]])
    a2 = A[1] - _dot(u1, A[1]) * u1
    s2 = np.sqrt(_dot(a2, a2))
    ok2 = s2 > 1e-30 * s1
    with np.errstate(invalid="ignore", divide="ignore"):
        u2 = a2 / s2
    if not ok2.all():
        # rank <= 1: any unit vector orthogonal to u1 (u1 x e_x or u1 x e_y, the longer)
        bad2 = ~ok2
        v = u1[:, bad2]
        nb = v.shape[1]
        cx = np.stack([np.zeros(nb), v[2], -v[1]])
        cy = np.stack([-v[2], np.zeros(nb), v[0]])
        cc = np.where(v[0] ** 2 < v[1] ** 2, cx, cy)
        u2[:, bad2] = cc / np.sqrt(_dot(cc, cc))
        s2[bad2] = np.sqrt(n2[1][bad2])
    u3 = np.stack(
        [
            u1[1] * u2[2] - u1[2] * u2[1],
            u1[2] * u2[0] - u1[0] * u2[2],
            u1[0] * u2[1] - u1[1] * u2[0],
        ]
    )
    s3 = _dot(u3, A[2])

    U = np.ascontiguousarray(np.stack([u1, u2, u3]).transpose(2, 1, 0))
    S = np.stack([s1, s2, s3], axis=1) * scale[:, None]
    Vt = np.ascontiguousarray(W.transpose(2, 0, 1))
    if bad is not None:
        U[bad], S[bad], Vt[bad] = _svd_rv_lapack(F[bad])
    return U, S, Vt


def svd_rv(F: np.ndarray):
    """Batched rotation-variant singular value decomposition of 3x3 matrices.

    ``F[e] = U[e] @ diag(S[e]) @ Vt[e]`` with ``det U = det V = +1``. The singular values
    are ordered ``S[:, 0] >= S[:, 1] >= |S[:, 2]|`` (up to rounding) and the sign of
    ``det F`` is carried by the smallest one, so an inverted element has ``S[:, 2] < 0``.

    Computed by a vectorised Jacobi method (a few two-sided sweeps on ``F^T F``, then
    one-sided sweeps on the columns of ``F V`` to full accuracy); elements that do not
    converge in 12 sweeps fall back to ``np.linalg.svd``. Each matrix is scaled by its
    largest entry first, so any finite magnitude is fine.

    Parameters
    ----------
    F : (t, 3, 3) float
        Matrices to decompose (deformation gradients); must be finite.

    Returns
    -------
    U : (t, 3, 3) float
        Left singular vectors as columns, rotations.
    S : (t, 3) float
        Signed singular values, same units as F.
    Vt : (t, 3, 3) float
        Right singular vectors as rows (V transposed), rotations.

    Raises
    ------
    ValueError
        If F does not have shape (t, 3, 3) or has non-finite entries.
    """
    F = _check_F(F)
    if not np.all(np.isfinite(F)):
        bad = np.flatnonzero(~np.isfinite(F).all(axis=(1, 2)))
        raise ValueError(
            f"F has non-finite entries in {bad.size} element(s), first at element {bad[0]}"
        )
    return _svd_rv(F)


# ----------------------------------------------------------------------------------------
# positive semi-definite projection


def project_psd(H: np.ndarray) -> np.ndarray:
    """Batched projection of symmetric matrices onto the positive semi-definite cone.

    Eigen-decomposes each matrix (``np.linalg.eigh``) and clamps negative eigenvalues to
    zero: the nearest PSD matrix in the Frobenius norm.

    Parameters
    ----------
    H : (t, k, k) float
        Symmetric matrices (only the lower triangle is read by ``eigh``).

    Returns
    -------
    (t, k, k) float
        ``Q @ diag(max(w, 0)) @ Q^T``, exactly symmetric, same units as H.
    """
    H = np.asarray(H, dtype=float)
    if H.ndim < 2 or H.shape[-1] != H.shape[-2]:
        raise ValueError(f"H must have shape (t, k, k), got {H.shape}")
    w, Q = np.linalg.eigh(H)
    P = (Q * np.maximum(w, 0.0)[..., None, :]) @ np.swapaxes(Q, -1, -2)
    return 0.5 * (P + np.swapaxes(P, -1, -2))


def _project_psd3(A: np.ndarray, tol: float = 1e-15, max_sweeps: int = 10) -> np.ndarray:
    """PSD projection of (t, 3, 3) symmetric blocks.

    Positive definiteness is tested in closed form (leading principal minors) and those
    blocks are returned unchanged. The others are diagonalised by vectorised Jacobi sweeps
    until their off-diagonal part is below ``tol`` times their norm (``np.linalg.eigh``
    for any that do not converge in ``max_sweeps``), and their negative eigenvalues
    clamped to zero.
    """
    a, b, c = A[:, 0, 0], A[:, 0, 1], A[:, 0, 2]
    d, e, f = A[:, 1, 1], A[:, 1, 2], A[:, 2, 2]
    m2 = a * d - b * b
    m3 = a * (d * f - e * e) - b * (b * f - e * c) + c * (b * e - d * c)
    pd = (a > 0) & (m2 > 0) & (m3 > 0)
    if pd.all():
        return A
    out = A.copy()
    sub = np.flatnonzero(~pd)
    Ac = A[sub].transpose(1, 2, 0)  # (3, 3, n)
    n = sub.size
    G = {(i, j): Ac[i, j].copy() for i in range(3) for j in range(i, 3)}
    W = np.zeros((3, 3, n))
    W[0, 0] = W[1, 1] = W[2, 2] = 1.0
    norm2 = (Ac * Ac).sum(axis=(0, 1))
    for _ in range(max_sweeps):
        _jacobi_sweeps(G, W, 1)
        off2 = G[0, 1] ** 2 + G[0, 2] ** 2 + G[1, 2] ** 2
        converged = off2 <= tol * tol * norm2
        if converged.all():
            break
    w = np.maximum(np.stack([G[0, 0], G[1, 1], G[2, 2]]), 0.0)  # (3, n)
    out[sub] = np.einsum("pn,pin,pjn->nij", w, W, W)
    if not converged.all():
        bad = sub[~converged]
        out[bad] = project_psd(A[bad])
    return out


def _eigensystem_hessian(U, Vt, A, twist, flip, project):
    """Hessian of an isotropic energy from its analytic eigensystem.

    With ``F = U diag(sigma) V^T`` and ``psi_i = dpsi/dsigma_i`` the Hessian is
    (Smith, De Goes, Kim 2019) the 3x3 scaling block ``A = d2psi/dsigma^2`` acting on
    ``U diag(.) V^T`` plus, for each pair (i, j), a twist mode ``U (e_i e_j^T - e_j e_i^T)
    V^T / sqrt 2`` with eigenvalue ``(psi_i + psi_j) / (sigma_i + sigma_j)`` and a flip mode
    ``U (e_i e_j^T + e_j e_i^T) V^T / sqrt 2`` with eigenvalue ``(psi_i - psi_j) / (sigma_i -
    sigma_j)``. Materials pass those eigenvalues in closed form, so repeated singular
    values need no special case.

    Parameters
    ----------
    U, Vt : (t, 3, 3) float
        Rotation-variant SVD factors of F.
    A : (t, 3, 3) float
        Symmetric scaling block.
    twist, flip : (t, 3) float
        Eigenvalues of pair k, which couples sigma_i, sigma_j with
        (i, j) = ((k + 1) % 3, (k + 2) % 3).
    project : bool
        Clamp negative eigenvalues to zero (PSD projection).

    Returns
    -------
    (t, 9, 9) float
        Symmetric Hessian in row-major vec(F) coordinates.
    """
    if project:
        A = _project_psd3(A)
        twist = np.maximum(twist, 0.0)
        flip = np.maximum(flip, 0.0)
    out = np.empty((U.shape[0], 9, 9))
    return _chunked(_assemble_eigensystem, out, U, Vt, A, twist, flip)


def _assemble_eigensystem(U, Vt, A, twist, flip):
    """H = M^T C M for one block of elements; see _eigensystem_hessian."""
    t = U.shape[0]
    # Work component-major (elements last, contiguous) until the single batched matmul.
    Uc = np.ascontiguousarray(U.transpose(2, 1, 0))  # Uc[a, i] = U[:, i, a]
    Vc = np.ascontiguousarray(Vt.transpose(1, 2, 0))  # Vc[b, j] = V[:, j, b]
    # P[a, b, 3 i + j] = vec(u_a v_b^T)[3 i + j] = U[i, a] V[j, b]
    P = (Uc[:, None, :, None, :] * Vc[None, :, None, :, :]).reshape(3, 3, 9, t)
    # Modes (rows): scaling u_a v_a^T, then twist and flip of each pair k.
    M = np.empty((9, 9, t))
    for a in range(3):
        M[a] = P[a, a]
    for k, (i, j) in enumerate(_PAIRS):
        M[3 + k] = (P[i, j] - P[j, i]) * _SQRT_HALF
        M[6 + k] = (P[i, j] + P[j, i]) * _SQRT_HALF
    # N = C M with the core C = blockdiag(A, diag(twist), diag(flip)) acting on the modes
    Ac = np.ascontiguousarray(A.transpose(1, 2, 0))
    N = np.empty((9, 9, t))
    for a in range(3):
        N[a] = Ac[a, 0] * M[0] + Ac[a, 1] * M[1] + Ac[a, 2] * M[2]
    N[3:6] = twist.T[:, None, :] * M[3:6]
    N[6:9] = flip.T[:, None, :] * M[6:9]
    # H = M^T C M, elements first
    H = np.ascontiguousarray(N.transpose(2, 1, 0)) @ np.ascontiguousarray(M.transpose(2, 0, 1))
    H += np.swapaxes(H, 1, 2).copy()
    H *= 0.5
    return H
