"""The one tolerance that decides when a mesh element is degenerate.

Every place that rejects flat tets or zero-area triangles (``TetMesh``, ``SurfaceMesh``,
the tet-mesh file checks of ``pipeline.simmesh``, the reference-scene reader, the
gradients of ``rigs.weights``) asks :func:`degenerate_threshold`.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DEGENERATE_RTOL", "degenerate_threshold"]

#: An element (tet or triangle) is degenerate when its measure (|volume| or area) is at
#: most this fraction of the mesh's mean measure. The reference scenes' smallest tets are
#: 1.7e-3 (fish), 6.0e-2 (elephant) and 0.24 (sphere) of their mean, and a voxel
#: lattice's are all equal, so any tolerance from 1e-12 up to 1e-4 decides alike on every
#: bundled shot (tests/secondary/mesh/test_volumes.py). It was 1e-10 in the
#: reference-scene reader and 1e-12 everywhere else.
DEGENERATE_RTOL = 1e-12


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
