"""When a mesh element is degenerate: the threshold from the one tolerance.

Every place that rejects flat tets or zero-area triangles (``TetMesh``, ``SurfaceMesh``,
the tet-mesh file checks of ``pipeline.simmesh``, the reference-scene reader, the
gradients of ``rigs.weights``) asks :func:`degenerate_threshold`.
"""

from __future__ import annotations

import numpy as np

from ..tolerances import DEGENERATE_RTOL

__all__ = ["DEGENERATE_RTOL", "degenerate_threshold"]


def degenerate_threshold(measures: np.ndarray, rtol: float = DEGENERATE_RTOL) -> float:
    """The measure at or below which an element is degenerate.

    Parameters
    ----------
    measures : (k,) float
        Signed volumes or areas of all elements (their absolute values are averaged).
    rtol : float
        Fraction of the mean absolute measure.

    Returns
    -------
    float
        ``rtol * max(mean(|measures|), tiny)``; 0-size input gives ``rtol * tiny``.
    """
    m = np.abs(np.asarray(measures, dtype=float))
    mean = float(np.mean(m)) if m.size else 0.0
    return rtol * max(mean, np.finfo(float).tiny)
