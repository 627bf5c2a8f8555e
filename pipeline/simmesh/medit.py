"""Reader of MEDIT ascii ``.mesh`` files (the reference scenes' tet meshes, TetGen's and
fTetWild's output).

One strict reader for the whole project (:func:`pipeline.simmesh.tet_mesh_from_file` and
the reference scenes): every section is counted, an unknown keyword or a count that
disagrees with the numbers that follow is an error naming the file. Coordinates are read
in double precision whatever ``MeshVersionFormatted`` says (meshio reads version-1
files in single precision, which would move the reference scenes' vertices by up to
4e-6 of their units).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.files.textparse import check_range, is_number, read_text, to_float, to_index

__all__ = ["read_medit", "MEDIT_SECTIONS"]

#: MEDIT sections: numbers per entry (beyond the entries' count); Vertices depends on
#: Dimension.
MEDIT_SECTIONS = {
    "Edges": 3, "Triangles": 4, "Quadrilaterals": 5, "Tetrahedra": 5, "Prisms": 7,
    "Pyramids": 6, "Hexahedra": 9, "Hexaedra": 9,
    "Corners": 1, "Ridges": 1, "RequiredVertices": 1, "RequiredEdges": 1,
    "RequiredTriangles": 1, "Normals": 3, "NormalAtVertices": 2, "Tangents": 3,
    "TangentAtVertices": 2,
}


def read_medit(path) -> dict:
    """Read a MEDIT ascii ``.mesh`` file.

    Keywords and numbers may be laid out on lines in any way; ``#`` starts a comment;
    ``End`` (optional) ends the file. Only ``Dimension 3`` is supported.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    mesh : dict
        ``"V"`` (n, 3) float, ``"T"`` (t, 4) int 0-based, ``"F"`` (f, 3) int 0-based
        (empty without a ``Triangles`` section). Reference numbers are dropped. The
        vertices are in file order, unused ones included.

    Raises
    ------
    InputError
        Naming the file: unreadable, an unknown keyword, a count that disagrees with
        the numbers that follow, non-numeric or non-finite values, fractional or
        out-of-range indices, no ``Vertices`` or no ``Tetrahedra`` section.
    """
    path = Path(path)
    lines = [ln.split("#", 1)[0] for ln in read_text(path).splitlines()]
    tokens = " ".join(lines).split()
    sections: dict = {}
    dim = 3
    i = 0
    while i < len(tokens):
        key = tokens[i]
        i += 1
        if key == "End":
            break
        if key in ("MeshVersionFormatted", "Dimension"):
            if i >= len(tokens):
                raise InputError(f"{key} has no value", path=path)
            if key == "Dimension":
                if tokens[i] != "3":
                    raise InputError(f"Dimension {tokens[i]} is not supported (need 3)", path=path)
                dim = 3
            i += 1
            continue
        if key == "Vertices":
            width = dim + 1
        elif key in MEDIT_SECTIONS:
            width = MEDIT_SECTIONS[key]
        else:
            raise InputError(f"unknown MEDIT keyword {key!r} (token {i})", path=path)
        if i >= len(tokens) or not tokens[i].isdigit():
            raise InputError(f"section {key} has no element count", path=path)
        count = int(tokens[i])
        i += 1
        need = count * width
        if i + need > len(tokens):
            raise InputError(
                f"section {key} declares {count} elements (expected {count} lines of {width} "
                f"numbers) but only {len(tokens) - i} numbers follow",
                path=path,
            )
        block = tokens[i:i + need]
        i += need
        # the next token must be a keyword, not a stray number
        if i < len(tokens) and is_number(tokens[i]):
            raise InputError(
                f"section {key} declares {count} elements but more numbers follow "
                f"(token {tokens[i]!r})",
                path=path,
            )
        sections[key] = to_float(block, path, f"section {key}").reshape(count, width)
    if "Vertices" not in sections:
        raise InputError("no Vertices section", path=path)
    if "Tetrahedra" not in sections:
        raise InputError("no Tetrahedra section (not a tet mesh)", path=path)
    V = sections["Vertices"][:, :3].copy()
    n = V.shape[0]
    T = to_index(sections["Tetrahedra"][:, :4], path, "Tetrahedra") - 1
    check_range(T, 0, n, path, "Tetrahedra", base=1)
    F = np.zeros((0, 3), dtype=np.int64)
    if "Triangles" in sections:
        F = to_index(sections["Triangles"][:, :3], path, "Triangles") - 1
        check_range(F, 0, n, path, "Triangles", base=1)
    return {"V": V, "T": T, "F": F}
