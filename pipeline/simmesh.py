"""The simulation tet mesh of a character and the embedding of its render vertices.

A character's render surface is rarely a clean closed manifold: production meshes are open
(eyes, mouths, cut-off necks), non-manifold, or made of overlapping shells. The voxel mesh
here never needs an inside test on the surface itself: it marks the lattice cells the
surface touches (exact triangle / box overlap), floods the outside from the lattice
boundary, and keeps every cell the flood did not reach. A hole in the surface only lets the
flood in and makes fewer inside cells; the surface cells are always kept, so every render
vertex lies in a kept cell. The render vertices are then embedded in the tets
(barycentric coordinates, one sparse matrix), and per-vertex skinning weights are carried
onto the sim vertices.

Conventions
-----------
``X`` : (n, 3) float
    Sim vertex positions, in the units of the input surface.
``T`` : (t, 4) int
    Tetrahedra, positively oriented: ``det([x1 - x0, x2 - x0, x3 - x0]) / 6 > 0``.
Dof vectors are vertex-major interleaved xyz (``u.reshape(n, 3)``), as in :mod:`rigs`.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
from scipy import ndimage
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import factorized
from scipy.spatial import cKDTree

from pipeline.errors import InputError
from secondary.tetmesh import signed_volumes  # noqa: F401  (re-exported)

__all__ = [
    "Embedding",
    "voxel_tet_mesh",
    "tet_mesh_from_file",
    "orient_tets",
    "check_tets",
    "signed_volumes",
    "embed",
    "transfer_weights",
    "tetrahedralize",
    "DisplacementTransfer",
]

log = logging.getLogger(__name__)

#: Relative tolerance of the triangle / cell overlap test: a triangle that touches a cell
#: within this fraction of the cell size counts as touching it (conservative on purpose).
OVERLAP_TOL = 1e-7
#: A tet is degenerate when ``|vol| <= ZERO_VOLUME_TOL * mean(|vol|)``.
ZERO_VOLUME_TOL = 1e-12
#: A point is inside a tet when its smallest barycentric coordinate is at least ``-INSIDE_TOL``.
INSIDE_TOL = 1e-10
#: Most (triangle, cell) pairs tested at once, to bound memory.
_CHUNK = 1 << 20

# The six tets of the Kuhn (Freudenthal) split of the unit cube, as corner numbers
# ``c = i + 2 j + 4 k`` of the corner (i, j, k). Each walks from corner 0 to corner 7 along
# the axes in the order of one permutation; odd permutations are reordered so that every
# tet has positive volume. The split is the same in every cell, so it is conforming.
_KUHN = np.array(
    [
        [0, 1, 3, 7],  # x, y, z (corner c = i + 2 j + 4 k)
        [0, 2, 6, 7],  # y, z, x
        [0, 4, 5, 7],  # z, x, y
        [0, 5, 1, 7],  # x, z, y: 0 1 5 7 with its middle pair swapped
        [0, 3, 2, 7],  # y, x, z: 0 2 3 7 swapped
        [0, 6, 4, 7],  # z, y, x: 0 4 6 7 swapped
    ],
    dtype=np.int64,
)
_CORNERS = np.array([[c & 1, (c >> 1) & 1, (c >> 2) & 1] for c in range(8)], dtype=np.int64)


# --------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------


def _as_points(a, name: str, path=None) -> np.ndarray:
    try:
        a = np.asarray(a, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name} is not an array of numbers ({exc})", path=path) from None
    if a.ndim != 2 or a.shape[1] != 3:
        raise InputError(f"{name} must have shape (n, 3), got {a.shape}", path=path)
    if not np.all(np.isfinite(a)):
        bad = np.flatnonzero(~np.all(np.isfinite(a), axis=1))
        raise InputError(
            f"{name} has {bad.size} non-finite rows (first: {bad[:5].tolist()})", path=path
        )
    return a


def _as_cells(a, n: int, width: int, name: str, path=None) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 2 or a.shape[1] != width:
        raise InputError(f"{name} must have shape (k, {width}), got {a.shape}", path=path)
    if a.size and not np.issubdtype(a.dtype, np.integer):
        if not np.all(np.isfinite(a)) or np.any(a != np.round(a)):
            raise InputError(f"{name} must hold integer vertex indices", path=path)
    a = a.astype(np.int64)
    if a.size and (a.min() < 0 or a.max() >= n):
        bad = np.flatnonzero(np.any((a < 0) | (a >= n), axis=1))
        raise InputError(
            f"{name} has {bad.size} rows with vertex indices outside [0, {n}) "
            f"(first rows: {bad[:5].tolist()})",
            path=path,
        )
    return a


def orient_tets(X: np.ndarray, T: np.ndarray) -> np.ndarray:
    """Reorder the vertices of negatively oriented tets so that every volume is >= 0.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int

    Returns
    -------
    T : (t, 4) int64, a copy with columns 2 and 3 swapped where the volume was negative.
    """
    T = np.array(T, dtype=np.int64, copy=True)
    neg = signed_volumes(X, T) < 0
    T[neg, 2], T[neg, 3] = T[neg, 3], T[neg, 2].copy()
    return T


def check_tets(X: np.ndarray, T: np.ndarray, path=None) -> np.ndarray:
    """Raise :class:`InputError` for degenerate tets; return the signed volumes.

    A tet is degenerate when ``|vol| <= ZERO_VOLUME_TOL * mean(|vol|)``.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
    path : str or os.PathLike, optional
        The file the mesh came from, named in the message.

    Returns
    -------
    vol : (t,) float, signed volumes (negative ones are not an error here: see
        :func:`orient_tets`).
    """
    X = _as_points(X, "tet mesh vertices", path)
    T = _as_cells(T, len(X), 4, "tetrahedra", path)
    if len(T) == 0:
        raise InputError("the tet mesh has no tetrahedra", path=path)
    vol = signed_volumes(X, T)
    absvol = np.abs(vol)
    bad = np.flatnonzero(absvol <= ZERO_VOLUME_TOL * absvol.mean())
    if bad.size:
        raise InputError(
            f"{bad.size} of {len(T)} tetrahedra have zero volume "
            f"(first indices: {bad[:10].tolist()}); remesh or remove them",
            path=path,
        )
    return vol


# --------------------------------------------------------------------------------------
# voxel lattice
# --------------------------------------------------------------------------------------


def _split_long_triangles(tri: np.ndarray, max_edge: float) -> np.ndarray:
    """Bisect triangles on their longest edge until every edge is at most ``max_edge``.

    tri : (f, 3, 3) float corner positions. The union of the pieces is the same point set.
    """
    done = []
    while len(tri):
        e = np.stack(
            [tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 1], tri[:, 0] - tri[:, 2]], axis=1
        )
        elen = np.linalg.norm(e, axis=2)  # (f, 3): edge k runs from corner k to k+1
        longest = elen.max(axis=1)
        small = longest <= max_edge
        done.append(tri[small])
        tri = tri[~small]
        if not len(tri):
            break
        k = elen[~small].argmax(axis=1)
        idx = np.arange(len(tri))
        a = tri[idx, k]
        b = tri[idx, (k + 1) % 3]
        c = tri[idx, (k + 2) % 3]
        m = 0.5 * (a + b)
        tri = np.concatenate([np.stack([a, m, c], 1), np.stack([m, b, c], 1)])
    return np.concatenate(done) if done else np.zeros((0, 3, 3))


def _tri_box_overlap(v0, v1, v2, centre, half) -> np.ndarray:
    """Separating-axis test (Akenine-Moeller) of triangles against axis-aligned cubes.

    v0, v1, v2, centre : (k, 3) float; half : float half-width. Returns (k,) bool, True
    where the closed triangle and the closed cube intersect. Degenerate triangles fall back
    to their bounding box (conservative).
    """
    a, b, c = v0 - centre, v1 - centre, v2 - centre
    ok = np.ones(len(a), dtype=bool)
    # the three box face normals: bounding boxes
    lo = np.minimum(np.minimum(a, b), c)
    hi = np.maximum(np.maximum(a, b), c)
    ok &= np.all((lo <= half) & (hi >= -half), axis=1)
    # the triangle normal
    e0, e1, e2 = b - a, c - b, a - c
    n = np.cross(e0, -e2)
    d = np.einsum("ij,ij->i", n, a)
    ok &= np.abs(d) <= half * np.abs(n).sum(axis=1)
    # the nine cross products of box axes and triangle edges
    for e in (e0, e1, e2):
        for i in range(3):
            axis = np.zeros_like(e)
            j, k = (i + 1) % 3, (i + 2) % 3
            # cross(unit_i, e) = (0, -e_k, e_j) rotated into place
            axis[:, j] = -e[:, k]
            axis[:, k] = e[:, j]
            pa = np.einsum("ij,ij->i", axis, a)
            pb = np.einsum("ij,ij->i", axis, b)
            pc = np.einsum("ij,ij->i", axis, c)
            r = half * np.abs(axis).sum(axis=1)
            pmin = np.minimum(np.minimum(pa, pb), pc)
            pmax = np.maximum(np.maximum(pa, pb), pc)
            ok &= (pmin <= r) & (pmax >= -r)
    return ok


def _lattice(vertices: np.ndarray, resolution: int):
    lo = vertices.min(axis=0)
    hi = vertices.max(axis=0)
    extent = hi - lo
    longest = float(extent.max())
    if not longest > 0:
        raise InputError("the surface has zero extent: all its vertices coincide")
    h = longest / resolution
    shape = np.maximum(1, np.ceil(extent / h - 1e-9)).astype(np.int64)
    origin = 0.5 * (lo + hi) - 0.5 * h * shape
    return origin, h, shape


def _surface_cells(vertices, faces, origin, h, shape) -> np.ndarray:
    """(nx, ny, nz) bool: the cells the closed triangles touch, plus each vertex's cell."""
    occ = np.zeros(tuple(shape), dtype=bool)
    # every vertex's own cell: the triangle test finds these too, this guards round-off
    # (and keeps isolated vertices)
    vc = np.clip(np.floor((vertices - origin) / h).astype(np.int64), 0, shape - 1)
    occ[vc[:, 0], vc[:, 1], vc[:, 2]] = True
    if len(faces) == 0:
        return occ
    tri = _split_long_triangles(vertices[faces], 0.9 * h)
    half = 0.5 * h * (1.0 + OVERLAP_TOL)
    tol = OVERLAP_TOL
    tmin = np.floor((tri.min(axis=1) - origin) / h - tol).astype(np.int64)
    tmax = np.floor((tri.max(axis=1) - origin) / h + tol).astype(np.int64)
    tmin = np.clip(tmin, 0, shape - 1)
    tmax = np.clip(tmax, 0, shape - 1)
    # bounding boxes span at most two cells per axis (edges <= 0.9 h): 8 candidates each
    per_chunk = max(1, _CHUNK // 8)
    for s in range(0, len(tri), per_chunk):
        t = tri[s : s + per_chunk]
        cmin, cmax = tmin[s : s + per_chunk], tmax[s : s + per_chunk]
        cand = cmin[:, None, :] + _CORNERS[None, :, :]  # (k, 8, 3)
        valid = np.all(cand <= cmax[:, None, :], axis=2)
        ti, ci = np.nonzero(valid)
        cells = cand[ti, ci]
        centre = origin + (cells + 0.5) * h
        hit = _tri_box_overlap(t[ti, 0], t[ti, 1], t[ti, 2], centre, half)
        cells = cells[hit]
        occ[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    return occ


def voxel_tet_mesh(vertices, faces, resolution: int, *, return_cells: bool = False):
    """A tet mesh of the voxel cells a surface touches or encloses.

    The lattice spans the surface's bounding box with ``resolution`` cubic cells along its
    longest axis (centred on the box along the others). Cells the surface touches are
    found by an exact triangle / cube overlap test; the outside is flood-filled
    (6-connected) from beyond the lattice boundary through the untouched cells, and every
    cell it does not reach is inside. Open, non-manifold and self-intersecting surfaces
    are fine: no inside test of the surface itself is used. Each kept cell is split into
    six tets (Kuhn split, conforming between cells); unused lattice vertices are dropped.

    Parameters
    ----------
    vertices : (r, 3) float
        Render surface vertices.
    faces : (f, 3) int
        Triangles (orientation does not matter).
    resolution : int
        Cells along the longest bounding-box axis, >= 1.
    return_cells : bool
        Also return the kept cells' lattice indices and the lattice (see Returns).

    Returns
    -------
    X : (n, 3) float
        Lattice vertices used by the tets.
    T : (6 c, 4) int64
        Positively oriented tets, six per kept cell, in cell order.
    cells : (c, 3) int64, only with ``return_cells``
        Lattice indices ``(i, j, k)`` of the kept cells.
    lattice : dict, only with ``return_cells``
        ``origin`` (3,), ``h`` cell size, ``shape`` (3,) cells per axis, ``surface``
        (c,) bool: True for the cells the surface touches.
    """
    vertices = _as_points(vertices, "surface vertices")
    faces = _as_cells(faces, len(vertices), 3, "surface faces")
    if len(vertices) == 0:
        raise InputError("the surface has no vertices")
    if not isinstance(resolution, (int, np.integer)) or isinstance(resolution, bool) \
            or resolution < 1:
        raise InputError(f"voxel resolution must be a positive integer, got {resolution!r}")
    resolution = int(resolution)

    origin, h, shape = _lattice(vertices, resolution)
    surf = _surface_cells(vertices, faces, origin, h, shape)

    # flood the outside through untouched cells from a padding layer around the lattice
    empty = np.pad(~surf, 1, constant_values=True)
    labels, _ = ndimage.label(empty)  # default structure: 6-connectivity
    outside = labels == labels[0, 0, 0]
    keep = ~outside[1:-1, 1:-1, 1:-1]

    cells = np.argwhere(keep)  # (c, 3), C order
    nv = shape + 1
    corner = cells[:, None, :] + _CORNERS[None, :, :]  # (c, 8, 3)
    gid = (corner[..., 0] * nv[1] + corner[..., 1]) * nv[2] + corner[..., 2]  # (c, 8)
    used = np.zeros(int(np.prod(nv)), dtype=bool)
    used[gid.ravel()] = True
    remap = np.cumsum(used) - 1
    T = remap[gid[:, _KUHN]].reshape(-1, 4)
    ijk = np.stack(np.unravel_index(np.flatnonzero(used), tuple(nv)), axis=1)
    X = origin + ijk * h
    if not return_cells:
        return X, T
    lattice = {
        "origin": origin,
        "h": h,
        "shape": shape,
        "surface": surf[cells[:, 0], cells[:, 1], cells[:, 2]],
    }
    return X, T, cells, lattice


# --------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------

def _is_keyword(tok: str) -> bool:
    c = tok[0]
    return (c.isalpha() or c == "_") and tok.lower() not in ("nan", "inf", "infinity")


def _numbers(tokens, path, what) -> np.ndarray:
    try:
        return np.array(tokens, dtype=np.float64)
    except ValueError:
        raise InputError(f"non-numeric value in {what}", path=path) from None


def _read_medit(text: str, path) -> tuple[np.ndarray, np.ndarray]:
    lines = [ln.split("#", 1)[0] for ln in text.splitlines()]
    tokens = " ".join(lines).split()
    kw = [i for i, t in enumerate(tokens) if _is_keyword(t)]
    kw.append(len(tokens))
    dim = 3
    X = None
    T = None
    for a, b in zip(kw[:-1], kw[1:]):
        name = tokens[a].lower()
        body = tokens[a + 1 : b]
        if name == "end":
            break
        if name == "dimension":
            if len(body) != 1 or body[0] not in ("2", "3"):
                raise InputError(f"bad Dimension {' '.join(body)!r}", path=path, key="Dimension")
            dim = int(body[0])
            if dim != 3:
                raise InputError("only 3D meshes are supported (Dimension 2)", path=path)
            continue
        if name in ("vertices", "tetrahedra"):
            width = dim + 1 if name == "vertices" else 5
            key = tokens[a]
            if not body:
                raise InputError("section has no count", path=path, key=key)
            try:
                count = int(body[0])
            except ValueError:
                raise InputError(f"bad count {body[0]!r}", path=path, key=key) from None
            data = body[1:]
            if count < 0 or len(data) != count * width:
                raise InputError(
                    f"expected {count} lines of {width} numbers, found {len(data)} numbers",
                    path=path,
                    key=key,
                )
            arr = _numbers(data, path, key).reshape(count, width)
            if name == "vertices":
                X = arr[:, :dim]
            else:
                if not np.all(np.isfinite(arr)) or np.any(arr != np.round(arr)):
                    raise InputError("tetrahedra must hold integer indices", path=path, key=key)
                T = arr[:, :4].astype(np.int64) - 1
        # every other section (MeshVersionFormatted, Triangles, Edges, Corners, ...)
        # is not needed and skipped whole: its tokens run to the next keyword
    if X is None:
        raise InputError("no Vertices section", path=path)
    if T is None or len(T) == 0:
        raise InputError("no tetrahedra (a Tetrahedra section with at least one)", path=path)
    return X, T


def _gmsh_sections(text: str, path) -> dict[str, list[list[str]]]:
    sections: dict[str, list[list[str]]] = {}
    cur = None
    for ln in text.splitlines():
        s = ln.strip()
        if not s:
            continue
        if s.startswith("$"):
            if s.startswith("$End"):
                cur = None
            else:
                cur = s[1:]
                sections.setdefault(cur, [])
            continue
        if cur is not None:
            sections[cur].append(s.split())
    return sections


def _read_gmsh(text: str, path) -> tuple[np.ndarray, np.ndarray]:
    sec = _gmsh_sections(text, path)
    fmt = sec.get("MeshFormat")
    if not fmt or len(fmt[0]) < 2:
        raise InputError("no $MeshFormat section", path=path)
    version, ftype = fmt[0][0], fmt[0][1]
    if ftype != "0":
        raise InputError("binary gmsh files are not supported: save as ASCII", path=path)
    if "Nodes" not in sec:
        raise InputError("no $Nodes section", path=path)
    if "Elements" not in sec:
        raise InputError("no $Elements section", path=path)
    nodes, elems = sec["Nodes"], sec["Elements"]
    try:
        major = version.split(".")[0]
        if major == "2":
            tags, X, tets = _gmsh2(nodes, elems)
        elif version.startswith("4.1"):
            tags, X, tets = _gmsh41(nodes, elems)
        else:
            raise InputError(
                f"gmsh format {version} is not supported (use 2.2 or 4.1, ASCII)", path=path
            )
    except (ValueError, IndexError) as exc:
        if isinstance(exc, InputError):
            raise
        raise InputError(f"malformed gmsh file ({exc})", path=path) from None
    if tets is None or len(tets) == 0:
        raise InputError("no tetrahedra (element type 4)", path=path)
    # node tags to indices
    order = np.argsort(tags, kind="stable")
    stags = tags[order]
    if np.any(stags[1:] == stags[:-1]):
        raise InputError("duplicate node tags in $Nodes", path=path)
    pos = np.searchsorted(stags, tets)
    pos = np.clip(pos, 0, len(stags) - 1)
    missing = stags[pos] != tets
    if np.any(missing):
        bad = np.flatnonzero(np.any(missing, axis=1))
        raise InputError(
            f"{bad.size} tetrahedra use node tags not in $Nodes "
            f"(first elements: {bad[:5].tolist()})",
            path=path,
        )
    return X, order[pos]


def _gmsh2(nodes, elems):
    n = int(nodes[0][0])
    rows = nodes[1 : 1 + n]
    if len(rows) != n:
        raise ValueError(f"$Nodes announces {n} nodes, has {len(rows)}")
    arr = np.array([r[:4] for r in rows], dtype=np.float64)
    tags = arr[:, 0].astype(np.int64)
    X = arr[:, 1:4]
    m = int(elems[0][0])
    rows = elems[1 : 1 + m]
    if len(rows) != m:
        raise ValueError(f"$Elements announces {m} elements, has {len(rows)}")
    tets = []
    for r in rows:
        if r[1] == "4":
            nt = int(r[2])
            tets.append(r[3 + nt : 7 + nt])
    tets = np.array(tets, dtype=np.int64).reshape(-1, 4)
    return tags, X, tets


def _gmsh41(nodes, elems):
    nblocks = int(nodes[0][0])
    i = 1
    tags, coords = [], []
    for _ in range(nblocks):
        dim, _tag, param, count = (int(v) for v in nodes[i][:4])
        i += 1
        tags.extend(int(r[0]) for r in nodes[i : i + count])
        i += count
        ncoord = 3 + (dim if param else 0)
        block = nodes[i : i + count]
        if len(block) != count or any(len(r) < ncoord for r in block):
            raise ValueError("truncated $Nodes block")
        coords.extend(r[:3] for r in block)
        i += count
    X = np.array(coords, dtype=np.float64).reshape(-1, 3)
    tags = np.array(tags, dtype=np.int64)
    nblocks = int(elems[0][0])
    i = 1
    tets = []
    for _ in range(nblocks):
        _dim, _tag, etype, count = (int(v) for v in elems[i][:4])
        i += 1
        block = elems[i : i + count]
        if len(block) != count:
            raise ValueError("truncated $Elements block")
        if etype == 4:
            tets.append(np.array([r[1:5] for r in block], dtype=np.int64).reshape(-1, 4))
        i += count
    tets = np.concatenate(tets) if tets else None
    return tags, X, tets


def tet_mesh_from_file(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a tet mesh from a MEDIT ``.mesh`` or a gmsh ``.msh`` file (ASCII).

    MEDIT: 1-based ``Vertices`` and ``Tetrahedra`` sections; other sections (``Triangles``,
    ``Edges``, ``Corners``, ...) and ``End`` are skipped. gmsh: format 2.2 or 4.1, element
    type 4 (linear tets); other elements are skipped. Vertices are returned in file order,
    unused ones included (reference data such as per-vertex weights indexes them), and the
    tets as stored: call :func:`orient_tets` and :func:`check_tets` before simulating.

    Parameters
    ----------
    path : str or os.PathLike

    Returns
    -------
    X : (n, 3) float
    T : (t, 4) int64, 0-based

    Raises
    ------
    InputError
        Naming the file: missing or unreadable, unknown extension, no tets, indices out of
        range, non-finite coordinates.
    """
    p = Path(os.fspath(path))
    ext = p.suffix.lower()
    if ext not in (".mesh", ".msh"):
        raise InputError(
            f"unknown tet mesh extension {p.suffix!r}: use .mesh (MEDIT) or .msh (gmsh)",
            path=p,
        )
    try:
        text = p.read_text(encoding="utf-8", errors="replace")
    except FileNotFoundError:
        raise InputError("tet mesh file not found", path=p) from None
    except OSError as exc:
        raise InputError(f"cannot read tet mesh file ({exc.strerror or exc})", path=p) from None
    X, T = _read_medit(text, p) if ext == ".mesh" else _read_gmsh(text, p)
    X = _as_points(X, "vertices", p)
    T = _as_cells(T, len(X), 4, "tetrahedra", p)
    unused = len(X) - np.unique(T).size
    if unused:
        log.warning("%s: %d of %d vertices are in no tetrahedron", p, unused, len(X))
    return X, T


# --------------------------------------------------------------------------------------
# embedding
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Embedding:
    """Render points as affine combinations of sim vertices: ``points = matrix @ X``.

    Attributes
    ----------
    tet : (r,) int64
        The tet each point is embedded in (for outside points: the nearest tet).
    bary : (r, 4) float
        Barycentric coordinates in that tet; they sum to 1, and are in [0, 1] up to
        round-off for points inside the tet mesh. Outside points extrapolate the nearest
        tet's affine map, so some coordinates are then slightly negative.
    matrix : (r, n) scipy.sparse.csr_matrix
        Four entries a row: ``matrix @ X`` reproduces the points, and ``matrix @ u``
        carries a vertex displacement ``u`` (n, 3) to the points.
    distance : (r,) float
        Distance from each point to its tet, 0 for points inside.
    """

    tet: np.ndarray
    bary: np.ndarray
    matrix: sp.csr_matrix
    distance: np.ndarray

    @property
    def outside(self) -> np.ndarray:
        """(r,) bool: points outside the tet mesh (embedded by extrapolation)."""
        return self.distance > 0

    def dof_matrix(self) -> sp.csr_matrix:
        """(3 r, 3 n) operator on interleaved xyz dof vectors: ``kron(matrix, I3)``."""
        return sp.kron(self.matrix, sp.identity(3, format="csr"), format="csr")


def _point_triangle_distance(p, a, b, c) -> np.ndarray:
    """Distance from points to triangles (Ericson's closest-point regions), all (k, 3)."""
    ab, ac, ap = b - a, c - a, p - a
    d1 = np.einsum("ij,ij->i", ab, ap)
    d2 = np.einsum("ij,ij->i", ac, ap)
    bp = p - b
    d3 = np.einsum("ij,ij->i", ab, bp)
    d4 = np.einsum("ij,ij->i", ac, bp)
    cp = p - c
    d5 = np.einsum("ij,ij->i", ab, cp)
    d6 = np.einsum("ij,ij->i", ac, cp)
    va = d3 * d6 - d5 * d4
    vb = d5 * d2 - d1 * d6
    vc = d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        v = vb / denom
        w = vc / denom
        q = a + ab * v[:, None] + ac * w[:, None]  # face region
        # edge regions
        t_ab = d1 / (d1 - d3)
        t_ac = d2 / (d2 - d6)
        t_bc = (d4 - d3) / ((d4 - d3) + (d5 - d6))
    r_a = (d1 <= 0) & (d2 <= 0)
    r_b = (d3 >= 0) & (d4 <= d3)
    r_c = (d6 >= 0) & (d5 <= d6)
    r_ab = (vc <= 0) & (d1 >= 0) & (d3 <= 0)
    r_ac = (vb <= 0) & (d2 >= 0) & (d6 <= 0)
    r_bc = (va <= 0) & ((d4 - d3) >= 0) & ((d5 - d6) >= 0)
    q = np.where(r_bc[:, None], b + (c - b) * t_bc[:, None], q)
    q = np.where(r_ac[:, None], a + ac * t_ac[:, None], q)
    q = np.where(r_ab[:, None], a + ab * t_ab[:, None], q)
    q = np.where(r_c[:, None], c, q)
    q = np.where(r_b[:, None], b, q)
    q = np.where(r_a[:, None], a, q)
    return np.linalg.norm(p - q, axis=1)


def _point_tet_distance(p, corners) -> np.ndarray:
    """Distance from points (k, 3) to the faces of tets (k, 4, 3) (0 is not implied)."""
    faces = ((1, 2, 3), (0, 2, 3), (0, 1, 3), (0, 1, 2))
    d = [
        _point_triangle_distance(p, corners[:, i], corners[:, j], corners[:, k])
        for i, j, k in faces
    ]
    return np.min(d, axis=0)


class _TetLocator:
    """Barycentric coordinates of points in candidate tets (per-tet data made on demand)."""

    def __init__(self, X, T):
        self.X, self.T = X, T
        self.centroid = 0.25 * (X[T[:, 0]] + X[T[:, 1]] + X[T[:, 2]] + X[T[:, 3]])
        self.tree = cKDTree(self.centroid)
        self._rmax = None

    def corners(self, tets) -> np.ndarray:
        return self.X[self.T[tets]]  # (k, 4, 3)

    @property
    def rmax(self) -> float:
        """The largest distance from a tet's centroid to its corners."""
        if self._rmax is None:
            r = 0.0
            for i in range(4):
                d = self.X[self.T[:, i]] - self.centroid
                r = max(r, float(np.sqrt(np.einsum("ij,ij->i", d, d).max())))
            self._rmax = r
        return self._rmax

    def bary(self, p, tets) -> np.ndarray:
        """p (k, 3), tets (k,) -> (k, 4), refined so that bary @ corners == p."""
        C = self.corners(tets)
        D = (C[:, 1:] - C[:, :1]).transpose(0, 2, 1)  # columns x1 - x0, x2 - x0, x3 - x0
        try:
            Dinv = np.linalg.inv(D)
        except np.linalg.LinAlgError:
            raise InputError(
                "the tet mesh has zero-volume tetrahedra: check it with check_tets"
            ) from None
        lam = np.einsum("kij,kj->ki", Dinv, p - C[:, 0])
        # iterative refinement against the residual of the affine map
        for _ in range(2):
            full = np.concatenate([1.0 - lam.sum(axis=1, keepdims=True), lam], axis=1)
            res = p - np.einsum("ki,kij->kj", full, C)
            lam = lam + np.einsum("kij,kj->ki", Dinv, res)
        return np.concatenate([1.0 - lam.sum(axis=1, keepdims=True), lam], axis=1)


def embed(X, T, points, *, k: int = 16) -> Embedding:
    """Embed points in a tet mesh: the containing tet, or the nearest one outside it.

    Candidates are the ``k`` tets with the nearest centroids; among them the tet with the
    largest smallest barycentric coordinate wins when that coordinate is
    ``>= -INSIDE_TOL``. Points no candidate contains get an exhaustive search among the
    tets that could contain them or be nearest (bounding spheres); outside points take
    the nearest tet (ties broken by the largest smallest coordinate) and extrapolate it.

    Parameters
    ----------
    X : (n, 3) float
    T : (t, 4) int
        Non-degenerate tets (see :func:`check_tets`); orientation does not matter.
    points : (r, 3) float
    k : int
        Candidates per point in the first pass.

    Returns
    -------
    Embedding
    """
    X = _as_points(X, "tet mesh vertices")
    T = _as_cells(T, len(X), 4, "tetrahedra")
    points = _as_points(points, "points")
    if len(T) == 0:
        raise InputError("cannot embed in a tet mesh with no tetrahedra")
    r = len(points)
    loc = _TetLocator(X, T)
    k = int(min(max(1, k), len(T)))

    tet = np.zeros(r, dtype=np.int64)
    bary = np.zeros((r, 4))
    dist = np.zeros(r)
    if r:
        _, cand = loc.tree.query(points, k=k)
        cand = cand.reshape(r, k)
        lam = loc.bary(np.repeat(points, k, axis=0), cand.ravel()).reshape(r, k, 4)
        score = lam.min(axis=2)
        best = score.argmax(axis=1)
        rows = np.arange(r)
        tet[:] = cand[rows, best]
        bary[:] = lam[rows, best]
        found = score[rows, best] >= -INSIDE_TOL
        rest = np.flatnonzero(~found)
        for s in range(0, rest.size, 256):  # chunks bound the exhaustive search's memory
            part = rest[s : s + 256]
            _search(loc, points, part, cand[part], tet, bary, dist)

    rows = np.repeat(np.arange(r), 4)
    matrix = sp.csr_matrix((bary.ravel(), (rows, T[tet].ravel())), shape=(r, len(X)))
    # duplicate indices cannot occur (tets have four distinct vertices), so no summing
    return Embedding(tet=tet, bary=bary, matrix=matrix, distance=dist)


def _search(loc: _TetLocator, points, rest, cand, tet, bary, dist):
    """Exhaustive containment / nearest-tet search for the points the first pass missed."""
    p = points[rest]
    kk = cand.shape[1]
    # an upper bound on each point's distance to the mesh, from its first-pass candidates
    d0 = _point_tet_distance(np.repeat(p, kk, axis=0), loc.corners(cand.ravel()))
    upper = d0.reshape(-1, kk).min(axis=1)
    rmax = loc.rmax
    # any tet containing p, or within `upper` of it, has its centroid within upper + rmax
    balls = loc.tree.query_ball_point(p, upper + rmax + 1e-12 * (1.0 + rmax))
    counts = np.array([len(b) for b in balls])
    pi = np.repeat(np.arange(len(p)), counts)
    ti = np.concatenate([np.asarray(b, dtype=np.int64) for b in balls])
    lam = loc.bary(p[pi], ti)
    score = lam.min(axis=1)
    d = np.where(score >= -INSIDE_TOL, 0.0, _point_tet_distance(p[pi], loc.corners(ti)))
    # per point: smallest distance, then (among ties) the largest smallest coordinate
    dmin = np.full(len(p), np.inf)
    np.minimum.at(dmin, pi, d)
    scale = 1e-9 * (1.0 + rmax)
    near = d <= dmin[pi] + scale
    key = np.where(near, score, -np.inf)
    order = np.lexsort((-key, pi))  # by point, then best key first
    first = order[np.r_[True, pi[order][1:] != pi[order][:-1]]]
    sel_p = pi[first]
    tet[rest[sel_p]] = ti[first]
    bary[rest[sel_p]] = lam[first]
    dist[rest[sel_p]] = d[first]


# --------------------------------------------------------------------------------------
# skinning weights
# --------------------------------------------------------------------------------------


def transfer_weights(render_points, render_weights, X, *, T=None, k: int = 8,
                     power: float = 2.0) -> np.ndarray:
    """Carry per-render-vertex skinning weights onto the sim vertices.

    Without ``T``: each sim vertex takes the inverse-distance average (``1 / d**power``) of
    its ``k`` nearest render vertices (a coincident render vertex wins outright). With
    ``T``: that average is kept only on the vertices of the tets that hold render points
    (the shell around the surface), and the weights of the other sim vertices are the
    harmonic extension of the shell's (graph Laplacian of the tet edges, each weighted by
    the number of tets around it; solved by CG); components with no shell vertex keep
    the average. The extension obeys the maximum principle, so it needs no clipping and
    is smooth through the inside, where the average of the nearest surface vertices is
    lopsided. Either way rows are nonnegative and sum to 1 (negative input weights are
    clipped to 0 first). Pass ``T`` for sim meshes with an inside (voxel lattices).

    Parameters
    ----------
    render_points : (r, 3) float
    render_weights : (r, m) float
        Dense per-vertex weights (one column per joint or handle).
    X : (n, 3) float
        Sim vertices.
    T : (t, 4) int, optional
        Sim tets, for the harmonic extension.
    k : int
        Nearest render vertices averaged.
    power : float
        Inverse-distance exponent.

    Returns
    -------
    W : (n, m) float
    """
    P = _as_points(render_points, "render points")
    X = _as_points(X, "sim vertices")
    Wr = np.asarray(render_weights, dtype=np.float64)
    if Wr.ndim != 2 or Wr.shape[0] != len(P):
        raise InputError(
            f"render weights must have shape ({len(P)}, m), got {Wr.shape}"
        )
    if not np.all(np.isfinite(Wr)):
        raise InputError("render weights have non-finite values")
    if len(P) == 0:
        raise InputError("no render points to carry weights from")
    Wr = np.clip(Wr, 0.0, None)
    if not np.any(Wr.sum(axis=1) > 0):
        raise InputError("every render vertex has zero total weight")
    k = int(min(max(1, k), len(P)))
    tree = cKDTree(P)

    def idw(Q):
        d, idx = tree.query(Q, k=k)
        d, idx = d.reshape(len(Q), k), idx.reshape(len(Q), k)
        scale = max(float(np.ptp(P, axis=0).max()), 1e-300)
        exact = d[:, 0] <= 1e-12 * scale
        with np.errstate(divide="ignore"):
            w = 1.0 / np.maximum(d, 1e-12 * scale) ** power
        w[exact] = 0.0
        w[exact, 0] = 1.0
        W = np.einsum("qk,qkm->qm", w, Wr[idx])
        s = W.sum(axis=1)
        bad = s <= 0
        if np.any(bad):  # all neighbours had zero weight: widen to the nearest weighted
            weighted = np.flatnonzero(Wr.sum(axis=1) > 0)
            _, j = cKDTree(P[weighted]).query(Q[bad])
            W[bad] = Wr[weighted[j]]
            s = W.sum(axis=1)
        return W / s[:, None]

    if T is None:
        return idw(X)

    T = _as_cells(T, len(X), 4, "tetrahedra")
    n = len(X)
    emb = embed(X, T, P)
    shell = np.zeros(n, dtype=bool)
    shell[T[emb.tet].ravel()] = True
    used = np.zeros(n, dtype=bool)
    used[T.ravel()] = True
    W = idw(X)
    free = np.flatnonzero(used & ~shell)
    if free.size == 0:
        return W
    # graph Laplacian of the tet edges, each weighted by the number of tets around it
    e = T[:, [[0, 1], [0, 2], [0, 3], [1, 2], [1, 3], [2, 3]]].reshape(-1, 2)
    A = sp.csr_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    A = (A + A.T).tocsr()
    L = sp.diags(np.asarray(A.sum(axis=1)).ravel()) - A
    # components of free vertices that touch no shell vertex keep the average
    ncomp, comp = connected_components(A, directed=False)
    has_shell = np.zeros(ncomp, dtype=bool)
    has_shell[comp[shell]] = True
    free = free[has_shell[comp[free]]]
    if free.size == 0:
        return W
    fixed = np.flatnonzero(~np.isin(np.arange(n), free))
    Lf = L[free]
    Lff = Lf[:, free].tocsr()
    rhs = -(Lf[:, fixed] @ W[fixed])
    Wf = _block_cg(Lff, rhs, W[free])
    Wf = np.clip(Wf, 0.0, None)
    W[free] = Wf / Wf.sum(axis=1, keepdims=True)
    return W


def _block_cg(A, B, X0, rtol: float = 1e-9, maxiter: int = 5000) -> np.ndarray:
    """Jacobi-preconditioned conjugate gradients on all columns of ``A X = B`` at once.

    A : (n, n) sparse SPD; B, X0 : (n, m). A direct factorisation of a 3D Laplacian fills
    in badly (minutes at 100k vertices); CG on the lattice takes a few hundred iterations.
    """
    dinv = 1.0 / A.diagonal()
    X = np.array(X0, dtype=np.float64, copy=True)
    R = B - A @ X
    Z = dinv[:, None] * R
    P = Z.copy()
    rz = np.einsum("ij,ij->j", R, Z)
    bnorm = np.maximum(np.linalg.norm(B, axis=0), 1e-300)
    for _ in range(maxiter):
        if np.all(np.linalg.norm(R, axis=0) <= rtol * bnorm):
            break
        AP = A @ P
        pap = np.einsum("ij,ij->j", P, AP)
        alpha = np.divide(rz, pap, out=np.zeros_like(rz), where=pap > 0)
        X += alpha * P
        R -= alpha * AP
        Z = dinv[:, None] * R
        rz_new = np.einsum("ij,ij->j", R, Z)
        beta = np.divide(rz_new, rz, out=np.zeros_like(rz), where=rz > 0)
        P = Z + beta * P
        rz = rz_new
    else:
        log.warning("weight extension: CG stopped after %d iterations", maxiter)
    return X


# --------------------------------------------------------------------------------------
# optional: conforming tetrahedralisation of the surface
# --------------------------------------------------------------------------------------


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
    """
    import wildmeshing  # optional dependency: raises its own ImportError here

    V = _as_points(vertices, "surface vertices")
    F = _as_cells(faces, len(V), 3, "surface faces")
    with _native_output_silenced():  # its C++ logger writes to the process's stdout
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


class DisplacementTransfer:
    """Carries displacements of the render vertices onto the sim vertices, exactly for
    affine (so rigid) motions.

    Each frame, the best affine fit of the render displacements is carried exactly
    (``[X 1] A``), and what is left over by the smooth least-squares fit
    ``min |E u - rest|^2 + mu u^T K u`` (``E`` the embedding, ``K`` the FEM Laplacian,
    factorised once), which works whether the render surface is finer or coarser than
    the sim mesh and fills the inside.

    Parameters
    ----------
    X : (n, 3) float
        Sim vertices.
    T : (t, 4) int
        Sim tets.
    embedding : (r, n) sparse
        ``Embedding.matrix`` of the render vertices.
    points : (r, 3) float
        The render vertices at rest.
    """

    #: weight of the smoothness term against the fit, relative to their diagonals
    SMOOTHING = 1e-2

    def __init__(self, X, T, embedding, points):
        from rigs.weights import tet_laplacian  # the FEM stiffness matrix

        E = sp.csr_matrix(embedding)
        P = np.asarray(points, dtype=float)
        X = np.asarray(X, dtype=float)
        self._Pr_pinv = np.linalg.pinv(np.column_stack([P, np.ones(len(P))]))
        self._Px = np.column_stack([X, np.ones(len(X))])
        self._Pr = np.column_stack([P, np.ones(len(P))])
        K = tet_laplacian(X, T)
        EtE = (E.T @ E).tocsc()
        mu = self.SMOOTHING * EtE.diagonal().mean() / max(K.diagonal().mean(), 1e-300)
        self._E = E
        self._solve = factorized((EtE + mu * K).tocsc())

    def __call__(self, u_render: np.ndarray) -> np.ndarray:
        """(r, 3) render displacements -> (n, 3) sim displacements."""
        u = np.asarray(u_render, dtype=float)
        A = self._Pr_pinv @ u                       # (4, 3) best affine fit
        rest = u - self._Pr @ A
        b = self._E.T @ rest
        smooth = np.column_stack([self._solve(b[:, k]) for k in range(3)])
        return self._Px @ A + smooth
