"""Why constraint rows were dropped: the report's warning, with the cause and the remedy.

The constraint ``C u_c = 0`` has one row per rig parameter: ``C = (D M J)^T`` with ``J``
the LBS matrix (12 affine parameters per handle or joint), ``M`` the mass matrix and
``D`` the momentum-leaking weights (1 without leaking). The rows of handle ``i`` are
``sum_j d_j m_j w_ji [X_j, 1] (x) I_3``, so they span ``3 rank(A_i)`` dimensions, with
``A_i`` the ``(n, 4)`` matrix of rows ``d_j w_ji [X_j, 1]``: a handle pins all 12 of its
parameters only if it acts (with nonzero weight, and nonzero leaking weight) on at least
four sim vertices that are not coplanar. A coarse sim mesh leaves small joints (ears,
fingers) with fewer; momentum leaking, which is zero on the surface, leaves a handle
whose vertices are all on the surface with none. Rows left over after those are
combinations of other handles' rows (weights that are sums of others').
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

__all__ = ["dropped_rows_warning", "AFFINE_RANK_RTOL"]

#: singular values of ``A_i`` below this fraction of its largest count as zero
AFFINE_RANK_RTOL = 1e-10
#: handles named in the warning at most
_NAMED = 6


def _handle_ranks(J, leaking) -> tuple[np.ndarray, np.ndarray]:
    """(m,) rank of each handle's ``A_i`` and (m,) count of vertices it acts on."""
    Jx = sp.csc_matrix(sp.csr_matrix(J)[0::3])  # the x rows: w_ji [X_j, 1] in columns 12i..
    n, m = Jx.shape[0], J.shape[1] // 12
    d = np.ones(n) if leaking is None else np.asarray(leaking, dtype=float)
    ranks, counts = np.zeros(m, dtype=int), np.zeros(m, dtype=int)
    for i in range(m):  # one small SVD per handle (a rig has tens of them)
        block = Jx[:, 12 * i:12 * i + 4].toarray()
        A = d[:, None] * block
        A = A[np.any(A != 0, axis=1)]
        counts[i] = len(A)
        if len(A):
            s = np.linalg.svd(A, compute_uv=False)
            ranks[i] = int(np.sum(s > AFFINE_RANK_RTOL * s[0]))
    return ranks, counts


def dropped_rows_warning(J, leaking, dropped: int, kept: int, handle_names=(),
                         finer_mesh: str | None = None) -> str:
    """The warning for ``dropped`` constraint rows (of ``dropped + kept``).

    Parameters
    ----------
    J : (3n, p) sparse
        The rig Jacobian on the sim vertices (an LBS matrix when ``p`` is a multiple of
        12: then each handle's shortfall is named).
    leaking : (n,) float or None
        The momentum-leaking weight of each sim vertex (None: leaking off).
    handle_names : sequence of str
        The handles' names (joint paths, ``handles[i]``), in J's column order.
    finer_mesh : str, optional
        What to change on the sim mesh (said when handles have too few vertices).
    """
    total = dropped + kept
    head = f"{dropped} of {total} constraint rows depend on the others and were dropped"
    tail = ("; the secondary motion is then free along those rig parameters (their "
            "momentum is not kept)")
    if J.shape[1] % 12:
        return head + " (the rig's parameters are not independent on the sim mesh)" + tail
    ranks, counts = _handle_ranks(J, leaking)
    short = np.flatnonzero(ranks < 4)
    explained = int(np.sum(3 * (4 - ranks[short])))
    parts = []
    if short.size:
        names = list(handle_names) if len(handle_names) == len(ranks) else \
            [f"handle {i}" for i in range(len(ranks))]
        listed = ", ".join(f"{names[i]}: {counts[i]} vertices" for i in short[:_NAMED])
        more = f" and {short.size - _NAMED} more" if short.size > _NAMED else ""
        where = ("vertices inside the sim mesh (momentum leaking is zero on its surface)"
                 if leaking is not None else "sim vertices")
        parts.append(f"{short.size} of {len(ranks)} handles act on too few {where} to pin "
                     f"their 12 affine parameters, which needs 4 that are not coplanar "
                     f"({listed}{more})")
        if finer_mesh:
            parts.append(finer_mesh)
        elif leaking is not None:
            parts.append("a finer sim mesh, or momentum_leaking: false, gives them more")
    rest = dropped - explained
    if rest > 0:
        parts.append(f"{rest} row(s) are combinations of other handles' rows (handles whose "
                     "weights on the sim mesh are sums of others')")
    return head + (": " + "; ".join(parts) if parts else "") + tail
