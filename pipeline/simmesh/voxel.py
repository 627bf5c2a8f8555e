"""The voxel-lattice tet mesh of a render surface.

A character's render surface is rarely a clean closed manifold: production meshes are open
(eyes, mouths, cut-off necks), non-manifold, or made of overlapping shells. The voxel mesh
here never needs an inside test on the surface itself: it marks the lattice cells the
surface touches (exact triangle / box overlap), floods the outside from the lattice
boundary, and keeps every cell the flood did not reach. A hole in the surface only lets the
flood in and makes fewer inside cells; the surface cells are always kept, so every render
vertex lies in a kept cell.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from pipeline.errors import InputError

from .checks import cells_array, points_array

__all__ = ["voxel_tet_mesh", "OVERLAP_TOL", "MAX_LATTICE_CELLS", "MAX_VOXEL_TETS",
           "BYTES_PER_TET"]

#: Relative tolerance of the triangle / cell overlap test: a triangle that touches a cell
#: within this fraction of the cell size counts as touching it (conservative on purpose).
OVERLAP_TOL = 1e-7
#: Most (triangle, cell) pairs tested at once, to bound memory.
_CHUNK = 1 << 20
#: Most cells of the lattice (kept or not): flooding it takes about 8 bytes a cell.
MAX_LATTICE_CELLS = 20_000_000
#: Most tets of a voxel sim mesh. Simulating takes about :data:`BYTES_PER_TET` each and
#: grows in time about with their number (measured on the demo: 78k tets, 1.0 GB and
#: 2.5 s a frame; 248k tets, 3.0 GB and 9 s a frame), so this is about 12 GB and
#: a minute a frame.
MAX_VOXEL_TETS = 1_000_000
#: Memory a simulated tet takes (peak resident memory over tets, measured as above).
BYTES_PER_TET = 12_000
#: The resolution whose lattice estimates how much of a finer one a surface fills.
_PROBE_RESOLUTION = 16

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


def _kept_cells(vertices, faces, origin, h, shape):
    """(surface cells, kept cells), each (nx, ny, nz) bool: the cells the surface
    touches, and those with every cell the outside flood does not reach."""
    surf = _surface_cells(vertices, faces, origin, h, shape)
    # flood the outside through untouched cells from a padding layer around the lattice
    empty = np.pad(~surf, 1, constant_values=True)
    labels, _ = ndimage.label(empty)  # default structure: 6-connectivity
    outside = labels == labels[0, 0, 0]
    return surf, ~outside[1:-1, 1:-1, 1:-1]


def _estimated_tets(vertices, faces, resolution: int, n_cells: int) -> int:
    """Tets of the voxel mesh at ``resolution``: its lattice's cells times the fraction
    of a coarse lattice that the surface fills (an overestimate: surface cells fill more
    of a coarse lattice)."""
    probe = min(resolution, _PROBE_RESOLUTION)
    origin, h, shape = _lattice(vertices, probe)
    _, keep = _kept_cells(vertices, faces, origin, h, shape)
    fraction = np.count_nonzero(keep) / float(np.prod(shape))
    return int(6 * fraction * n_cells)


def _refuse(resolution: int, shape, n_tets: int, how: str) -> None:
    """The InputError of a voxel mesh too large to simulate (its size and memory)."""
    gib = n_tets * BYTES_PER_TET / 2 ** 30
    fit = max(1, int(resolution * (MAX_VOXEL_TETS / max(n_tets, 1)) ** (1.0 / 3.0)))
    grid = " x ".join(str(int(k)) for k in shape)
    raise InputError(
        f"resolution {resolution} makes a {grid} lattice and a sim mesh of "
        f"{'about ' if how else ''}{n_tets:.3g} tets{f' ({how})' if how else ''}, which "
        f"would take about {gib:.3g} GiB to simulate; the limit is {MAX_VOXEL_TETS:,} tets "
        f"(about {MAX_VOXEL_TETS * BYTES_PER_TET / 2 ** 30:.0f} GiB): use a resolution of "
        f"at most about {fit}", key="sim_mesh.resolution")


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
        Cells along the longest bounding-box axis, >= 1. A lattice of more than
        :data:`MAX_LATTICE_CELLS` cells, or a mesh of more than :data:`MAX_VOXEL_TETS`
        tets, is refused (an :class:`InputError` with key ``sim_mesh.resolution`` that
        gives the size and the memory it would take).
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
    vertices = points_array(vertices, "surface vertices")
    faces = cells_array(faces, len(vertices), 3, "surface faces")
    if len(vertices) == 0:
        raise InputError("the surface has no vertices")
    if not isinstance(resolution, (int, np.integer)) or isinstance(resolution, bool) \
            or resolution < 1:
        raise InputError(f"voxel resolution must be a positive integer, got {resolution!r}")
    resolution = int(resolution)

    origin, h, shape = _lattice(vertices, resolution)
    n_cells = int(np.prod(shape, dtype=object))
    if n_cells > MAX_LATTICE_CELLS:
        estimate = _estimated_tets(vertices, faces, resolution, n_cells)
        _refuse(resolution, shape, estimate, "estimated from the fraction of a coarser "
                f"lattice it fills; the lattice alone has {n_cells:.3g} cells, at most "
                f"{MAX_LATTICE_CELLS:.3g}")
    surf, keep = _kept_cells(vertices, faces, origin, h, shape)
    n_tets = 6 * int(np.count_nonzero(keep))
    if n_tets > MAX_VOXEL_TETS:
        _refuse(resolution, shape, n_tets, "")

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

