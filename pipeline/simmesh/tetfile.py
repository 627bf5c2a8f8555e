"""Tet mesh files: MEDIT (``.mesh``, ``.meshb``), gmsh (``.msh`` 2 and 4, ASCII or binary)
and VTK (``.vtk``, ``.vtu``).

Ascii MEDIT goes through the project's own strict reader (:mod:`.medit`, double precision
whatever the file's version); every other format through meshio. Whatever the format,
the same checks follow: finite coordinates, indices in range, at least one tet, tets
reoriented to positive volume, degenerate tets refused; every error is an
:class:`InputError` naming the file.
"""

from __future__ import annotations

import contextlib
import io
import logging
import os
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from secondary.mesh import orient_tets

from .checks import cells_array, check_tets, points_array
from .medit import read_medit

__all__ = ["tet_mesh_from_file", "TET_MESH_FORMATS"]

log = logging.getLogger(__name__)

#: file extension -> (meshio format, what to call it in messages); ``.mesh`` is read by
#: :func:`read_medit`
TET_MESH_FORMATS = {
    ".mesh": (None, "MEDIT ascii"),
    ".meshb": ("medit", "MEDIT binary"),
    ".msh": ("gmsh", "gmsh 2.2 or 4.1 (ASCII or binary)"),
    ".vtk": ("vtk", "legacy VTK"),
    ".vtu": ("vtu", "VTK XML unstructured grid"),
}


def tet_mesh_from_file(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a tet mesh file, checked and positively oriented.

    Formats by extension (:data:`TET_MESH_FORMATS`): MEDIT ``.mesh`` (1-based
    ``Vertices`` and ``Tetrahedra``; other known sections are skipped, an unknown keyword
    is an error) and ``.meshb``; gmsh ``.msh`` format 2.2 or 4.1, ASCII or binary; VTK
    ``.vtk`` and ``.vtu``. Only linear tets are read (gmsh element type 4, VTK cell type
    10); other cells are skipped. Vertices are returned in file order, unused ones
    included (reference data such as per-vertex weights indexes them; a warning is
    logged).

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    X : (n, 3) float
        Vertex positions, in the file's units.
    T : (t, 4) int64
        0-based tets, every one positively oriented (:func:`secondary.mesh.orient_tets`
        swapped two vertices of the negative ones).

    Raises
    ------
    InputError
        Naming the file: missing or unreadable, unknown extension, malformed, no tets,
        indices out of range, non-finite coordinates, degenerate (zero-volume) tets.
    """
    p = Path(os.fspath(path))
    ext = p.suffix.lower()
    if ext not in TET_MESH_FORMATS:
        known = ", ".join(f"{e} ({d})" for e, (_, d) in TET_MESH_FORMATS.items())
        raise InputError(f"unknown tet mesh extension {p.suffix!r}: use one of {known}", path=p)
    if not p.is_file():
        from pipeline.files.atomic import not_a_regular_file

        kind = not_a_regular_file(p)
        raise InputError("tet mesh file not found" if kind is None else
                         f"the tet mesh file is {kind}, not a regular file", path=p)
    fmt, desc = TET_MESH_FORMATS[ext]
    if fmt is None:
        mesh = read_medit(p)
        X, T = mesh["V"], mesh["T"]
    else:
        X, T = _read_with_meshio(p, fmt, desc)
    X = points_array(X, "vertices", p)
    T = cells_array(T, len(X), 4, "tetrahedra", p)
    if len(T) == 0:
        raise InputError(f"no tetrahedra in this {desc} file", path=p)
    unused = len(X) - np.unique(T).size
    if unused:
        log.warning("%s: %d of %d vertices are in no tetrahedron", p, unused, len(X))
    T = orient_tets(X, T)
    check_tets(X, T, path=p)
    return X, T


def _read_with_meshio(path: Path, fmt: str, desc: str):
    """Vertices (n, 3) and linear tets (t, 4) of a file meshio reads as ``fmt``.

    meshio's format readers are called directly (``meshio.read`` exits the process on a
    file it cannot read); what they print is logged instead.
    """
    import meshio  # a dependency; imported on use so that importing the pipeline stays quick

    reader = {"gmsh": meshio.gmsh.read, "vtk": meshio.vtk.read, "vtu": meshio.vtu.read,
              "medit": meshio.medit.read}[fmt]
    printed = io.StringIO()
    try:
        with contextlib.redirect_stdout(printed), contextlib.redirect_stderr(printed):
            mesh = reader(str(path))
    except OSError as exc:
        raise InputError(f"cannot read tet mesh file ({exc.strerror or exc})", path=path) from None
    except Exception as exc:  # noqa: BLE001  meshio raises ReadError, or whatever numpy
        # raised on the malformed bytes (ValueError, IndexError, KeyError, struct.error...)
        detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        if fmt == "gmsh" and isinstance(exc, (IndexError, KeyError)):
            detail += "; an element refers to node tags or entities the file does not define"
        raise InputError(f"cannot read this file as {desc} ({detail})", path=path) from None
    finally:
        for line in printed.getvalue().splitlines():
            if line.strip():
                log.warning("%s: meshio: %s", path, line.strip())
    tets = [np.asarray(c.data, dtype=np.int64) for c in mesh.cells if c.type == "tetra"]
    if not tets:
        found = ", ".join(sorted({c.type for c in mesh.cells})) or "no cells"
        raise InputError(f"no tetrahedra (linear tets: gmsh element type 4, VTK cell type "
                         f"10) in this {desc} file; it has {found}", path=path)
    T = np.concatenate(tets)
    if fmt == "gmsh" and T.size and T.min() < 0:
        bad = np.flatnonzero(np.any(T < 0, axis=1))
        raise InputError(f"{bad.size} tetrahedra use node tags not in $Nodes "
                         f"(first elements: {bad[:5].tolist()})", path=path)
    return np.asarray(mesh.points, dtype=np.float64), T
