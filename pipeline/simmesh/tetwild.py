"""Optional: a conforming tetrahedralisation of the render surface with fTetWild
(the ``wildmeshing`` package, MPL-2.0, ``pip install 'secondary[tetra]'``).
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile

import numpy as np

from secondary.mesh import orient_tets

from .checks import cells_array, check_tets, points_array

__all__ = ["tetrahedralize"]


@contextlib.contextmanager
def _native_output_silenced():
    """Point file descriptors 1 and 2 at /dev/null while native code runs."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, null):
            os.close(fd)


@contextlib.contextmanager
def _in_temporary_directory():
    """Run with a fresh temporary directory as the current directory, then remove it.

    The current directory is process-wide: no other thread should rely on it meanwhile.
    """
    previous = os.getcwd()
    with tempfile.TemporaryDirectory(prefix="secondary-tetwild-") as tmp:
        os.chdir(tmp)
        try:
            yield tmp
        finally:
            os.chdir(previous)


def tetrahedralize(vertices, faces, *, edge_length_r: float = 0.05, epsilon: float = 1e-3,
                   stop_quality: float = 10.0, max_its: int = 80):
    """Tetrahedralise a surface with fTetWild through the optional ``wildmeshing`` package.

    ``wildmeshing`` (MPL-2.0, ``pip install wildmeshing``) is robust to open and
    self-intersecting input: it keeps the tets inside by generalised winding number.

    Parameters
    ----------
    vertices : (r, 3) float
    faces : (f, 3) int
    edge_length_r : float
        Target edge length relative to the bounding-box diagonal.
    epsilon : float
        Allowed surface deviation relative to the bounding-box diagonal.
    stop_quality, max_its : float, int
        fTetWild's optimisation stopping criteria.

    Returns
    -------
    X : (n, 3) float
    T : (t, 4) int64, positively oriented

    Raises
    ------
    ImportError
        If ``wildmeshing`` is not installed (the original error, raised on use).

    Notes
    -----
    fTetWild runs inside a fresh temporary directory (removed afterwards), so the debug
    files it writes never land in the caller's current directory.
    """
    import wildmeshing  # optional dependency: raises its own ImportError here

    V = points_array(vertices, "surface vertices")
    F = cells_array(faces, len(V), 3, "surface faces")
    # its C++ logger writes to the process's stdout, and it leaves a debug file
    # __tracked_surface.stl in the current directory
    with _native_output_silenced(), _in_temporary_directory():
        tz = wildmeshing.Tetrahedralizer(
            stop_quality=float(stop_quality),
            max_its=int(max_its),
            epsilon=float(epsilon),
            edge_length_r=float(edge_length_r),
        )
        tz.set_log_level(6)
        tz.set_mesh(V, F.astype(np.int32))
        tz.tetrahedralize()
        out = tz.get_tet_mesh()
    X = np.asarray(out[0], dtype=np.float64)
    T = orient_tets(X, np.asarray(out[1], dtype=np.int64))
    check_tets(X, T)
    return X, T
