"""A software z-buffer rasteriser: triangles to a lit RGB image, with no display and no GPU.

Each image goes through four numba kernels (compiled on first use and cached on disk,
``cache=True``):

1. `_project`: world points to camera space (right, up, forward) and to the screen
   (pixel x, pixel y, 1 / depth).
2. `_normals`: face normals and area-weighted vertex normals, in camera space.
3. `_rasterise`: for every sample (``supersample`` x ``supersample`` per pixel) the
   nearest triangle and its perspective-correct barycentric coordinates: a visibility
   buffer, so shading runs once per pixel whatever the overdraw. Faces of closed,
   consistently wound meshes that face away are skipped (`cull_mask`); every other
   face is drawn whichever way it faces.
4. `pipeline.preview.shade._shade`: lights the visibility buffer into 8-bit sRGB
   (anti-aliased on the edges), with the ground and the background.

Conventions: screen pixel (0, 0) is the top-left corner of the image, pixel centres
at half-integers; camera space is (right, up, forward) with depth along forward, a
left-handed frame, so normals computed there are negated to stay outward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .shade import BOUNCE, LIGHTS, SKY, _shade, _unit

__all__ = ["Look", "Ground", "Frame", "Rasteriser", "cull_mask", "srgb_to_linear", "NEAR"]

#: Points nearer than this to the camera's plane (stage units) are not drawn.
NEAR = 1e-6
#: Slack on the barycentric inside test, so that shared edges leave no cracks.
_EDGE_EPS = 1e-7


def srgb_to_linear(c) -> np.ndarray:
    """sRGB (0..1) colours to linear light, (..., 3) float64."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _srgb_table(n: int = 4096) -> np.ndarray:
    x = np.linspace(0.0, 1.0, n)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * x ** (1 / 2.4) - 0.055)
    return np.clip(np.round(255.0 * s), 0, 255).astype(np.uint8)


@dataclass(frozen=True)
class Look:
    """How things are drawn. Colours are sRGB in 0..1.

    Attributes
    ----------
    shading : str
        ``"smooth"`` (vertex normals interpolated per pixel) or ``"flat"`` (face normals).
    base_colour : (3,) float
        The mesh's colour where no per-vertex colours are given.
    background_top, background_bottom : (3,) float
        The background's vertical gradient.
    ground_colour, grid_colour : (3,) float
    supersample : int
        Samples per pixel along each axis (2: 4 samples, anti-aliased edges).
    """

    shading: str = "smooth"
    base_colour: tuple = (0.78, 0.72, 0.66)
    background_top: tuple = (0.30, 0.32, 0.35)
    background_bottom: tuple = (0.14, 0.15, 0.16)
    ground_colour: tuple = (0.40, 0.41, 0.43)
    grid_colour: tuple = (0.55, 0.57, 0.60)
    supersample: int = 2

    def __post_init__(self):
        if self.shading not in ("smooth", "flat"):
            raise ValueError(f"shading must be 'smooth' or 'flat', got {self.shading!r}")
        if not 1 <= int(self.supersample) <= 4:
            raise ValueError(f"supersample must be 1 to 4, got {self.supersample}")


@dataclass(frozen=True)
class Ground:
    """A ground plane under the character, in world space (stage units).

    Attributes
    ----------
    point : (3,) float
        A point of the plane (its grid's origin).
    normal : (3,) float
        The up direction (unit).
    cell : float
        Grid spacing.
    shadow_centre : (3,) float
        Centre of the soft contact shadow, on the plane.
    shadow_radius : float
    shadow_strength : float
        0 (none) to 1 (black at the centre).
    fade_centre : (3,) float
        Where the ground is brightest, on the plane.
    fade_radius : float
        Distance from `fade_centre` over which the ground fades into the background.
    """

    point: tuple
    normal: tuple
    cell: float
    shadow_centre: tuple
    shadow_radius: float
    shadow_strength: float
    fade_centre: tuple
    fade_radius: float


@dataclass(frozen=True)
class Frame:
    """A rendered image.

    Attributes
    ----------
    rgb : (H, W, 3) uint8
        sRGB.
    coverage : (H, W) float32
        Fraction of each pixel's samples that the meshes cover (0 to 1).
    """

    rgb: np.ndarray
    coverage: np.ndarray


# --------------------------------------------------------------------------------------
# Kernels
# --------------------------------------------------------------------------------------


@njit(cache=True, fastmath=True)
def _project(P, eye, R, fpx, cx, cy, C, S):
    """P (n, 3) world -> C (n, 3) camera (right, up, forward), S (n, 3) (x, y, 1/depth)."""
    for i in range(P.shape[0]):
        dx = P[i, 0] - eye[0]
        dy = P[i, 1] - eye[1]
        dz = P[i, 2] - eye[2]
        x = R[0, 0] * dx + R[0, 1] * dy + R[0, 2] * dz
        y = R[1, 0] * dx + R[1, 1] * dy + R[1, 2] * dz
        d = R[2, 0] * dx + R[2, 1] * dy + R[2, 2] * dz
        C[i, 0] = x
        C[i, 1] = y
        C[i, 2] = d
        if d > NEAR:
            w = 1.0 / d
            S[i, 0] = cx + fpx * x * w
            S[i, 1] = cy - fpx * y * w
            S[i, 2] = w
        else:
            S[i, 0] = 0.0
            S[i, 1] = 0.0
            S[i, 2] = -1.0


@njit(cache=True, fastmath=True)
def _normals(C, faces, FN, VN):
    """Unit face normals FN (f, 3) and area-weighted unit vertex normals VN (n, 3)."""
    VN[:] = 0.0
    for t in range(faces.shape[0]):
        a, b, c = faces[t, 0], faces[t, 1], faces[t, 2]
        ux = C[b, 0] - C[a, 0]
        uy = C[b, 1] - C[a, 1]
        uz = C[b, 2] - C[a, 2]
        vx = C[c, 0] - C[a, 0]
        vy = C[c, 1] - C[a, 1]
        vz = C[c, 2] - C[a, 2]
        # negated cross product: camera space is left-handed
        nx = -(uy * vz - uz * vy)
        ny = -(uz * vx - ux * vz)
        nz = -(ux * vy - uy * vx)
        for k in (a, b, c):
            VN[k, 0] += nx
            VN[k, 1] += ny
            VN[k, 2] += nz
        ln = np.sqrt(nx * nx + ny * ny + nz * nz)
        if ln > 0.0:
            ln = 1.0 / ln
        FN[t, 0] = nx * ln
        FN[t, 1] = ny * ln
        FN[t, 2] = nz * ln
    for i in range(VN.shape[0]):
        ln = np.sqrt(VN[i, 0] ** 2 + VN[i, 1] ** 2 + VN[i, 2] ** 2)
        if ln > 0.0:
            ln = 1.0 / ln
        VN[i, 0] *= ln
        VN[i, 1] *= ln
        VN[i, 2] *= ln


@njit(cache=True)
def _rasterise(S, C, FN, faces, cull, zbuf, tid, bary, rect):
    """Nearest triangle per pixel: zbuf (H, W) 1/depth (0 empty), tid (H, W) (-1 empty),
    bary (H, W, 2) perspective-correct weights of the triangle's 2nd and 3rd vertex.

    cull (f,) int8: 1 skips the face when it faces away from the camera, -1 when it
    faces the camera, 0 never. rect (4,) int64: rows and columns [y0, y1) x [x0, x1)
    that the previous call wrote (cleared first), set to what this call writes."""
    H, W = zbuf.shape
    for yy in range(max(rect[0], 0), min(rect[1], H)):
        for xx in range(max(rect[2], 0), min(rect[3], W)):
            zbuf[yy, xx] = 0.0
            tid[yy, xx] = -1
    rect[0] = H
    rect[1] = 0
    rect[2] = W
    rect[3] = 0
    r0 = 0
    r1 = H - 1
    for t in range(faces.shape[0]):
        i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
        w0, w1, w2 = S[i0, 2], S[i1, 2], S[i2, 2]
        if w0 <= 0.0 or w1 <= 0.0 or w2 <= 0.0:
            continue
        if cull[t] != 0:
            facing = -(FN[t, 0] * C[i0, 0] + FN[t, 1] * C[i0, 1] + FN[t, 2] * C[i0, 2])
            if facing * cull[t] < 0.0:
                continue
        x0, y0 = S[i0, 0], S[i0, 1]
        x1, y1 = S[i1, 0], S[i1, 1]
        x2, y2 = S[i2, 0], S[i2, 1]
        ymin = max(int(np.ceil(min(y0, y1, y2) - 0.5)), r0)
        ymax = min(int(np.floor(max(y0, y1, y2) - 0.5)), r1)
        if ymin > ymax:
            continue
        bxmin = max(int(np.ceil(min(x0, x1, x2) - 0.5)), 0)
        bxmax = min(int(np.floor(max(x0, x1, x2) - 0.5)), W - 1)
        if bxmin > bxmax:
            continue
        area = (x1 - x0) * (y2 - y0) - (x2 - x0) * (y1 - y0)
        if abs(area) < 1e-12:
            continue
        ia = 1.0 / area
        # l_k(x, y) = A_k x + B_k y + D_k: barycentric of vertex k (edge opposite it)
        A0 = (y1 - y2) * ia
        B0 = (x2 - x1) * ia
        D0 = (x1 * y2 - x2 * y1) * ia
        A1 = (y2 - y0) * ia
        B1 = (x0 - x2) * ia
        D1 = (x2 * y0 - x0 * y2) * ia
        A2 = (y0 - y1) * ia
        B2 = (x1 - x0) * ia
        D2 = (x0 * y1 - x1 * y0) * ia
        for py in range(ymin, ymax + 1):
            y = py + 0.5
            # the x interval where all three l_k >= -eps on this row
            lo = bxmin + 0.5
            hi = bxmax + 0.5
            e0 = B0 * y + D0 + _EDGE_EPS
            e1 = B1 * y + D1 + _EDGE_EPS
            e2 = B2 * y + D2 + _EDGE_EPS
            if A0 > 0.0:
                lo = max(lo, -e0 / A0)
            elif A0 < 0.0:
                hi = min(hi, -e0 / A0)
            elif e0 < 0.0:
                continue
            if A1 > 0.0:
                lo = max(lo, -e1 / A1)
            elif A1 < 0.0:
                hi = min(hi, -e1 / A1)
            elif e1 < 0.0:
                continue
            if A2 > 0.0:
                lo = max(lo, -e2 / A2)
            elif A2 < 0.0:
                hi = min(hi, -e2 / A2)
            elif e2 < 0.0:
                continue
            xa = max(int(np.ceil(lo - 0.5)), bxmin)
            xb = min(int(np.floor(hi - 0.5)), bxmax)
            if xa <= xb:
                rect[0] = min(rect[0], py)
                rect[1] = max(rect[1], py + 1)
                rect[2] = min(rect[2], xa)
                rect[3] = max(rect[3], xb + 1)
            for px in range(xa, xb + 1):
                x = px + 0.5
                l0 = A0 * x + B0 * y + D0
                l1 = A1 * x + B1 * y + D1
                l2 = A2 * x + B2 * y + D2
                if l0 < -_EDGE_EPS or l1 < -_EDGE_EPS or l2 < -_EDGE_EPS:
                    continue
                iz = l0 * w0 + l1 * w1 + l2 * w2
                if iz > zbuf[py, px]:
                    zbuf[py, px] = iz
                    tid[py, px] = t
                    bary[py, px, 0] = l1 * w1 / iz
                    bary[py, px, 1] = l2 * w2 / iz


# --------------------------------------------------------------------------------------
# Python side
# --------------------------------------------------------------------------------------


def cull_mask(points, faces) -> int:
    """Which faces of one mesh the rasteriser may skip: 1 for a closed mesh wound
    outward (every directed edge once and its reverse once, positive volume; faces seen
    from behind are hidden), -1 for a closed mesh wound inward, 0 otherwise (open or
    non-manifold: every face is drawn).

    Parameters
    ----------
    points : (n, 3) float
    faces : (f, 3) int

    Returns
    -------
    int
    """
    P = np.asarray(points, dtype=np.float64)
    Fc = np.asarray(faces, dtype=np.int64)
    if Fc.size == 0:
        return 0
    n = max(int(P.shape[0]), int(Fc.max()) + 1)
    e = np.concatenate([Fc[:, [0, 1]], Fc[:, [1, 2]], Fc[:, [2, 0]]])
    key = e[:, 0] * n + e[:, 1]
    skey = np.sort(key)
    if np.any(skey[1:] == skey[:-1]) or np.any(e[:, 0] == e[:, 1]):
        return 0
    rkey = e[:, 1] * n + e[:, 0]
    pos = np.searchsorted(skey, rkey)
    if np.any(pos >= skey.size) or np.any(skey[np.minimum(pos, skey.size - 1)] != rkey):
        return 0
    a, b, c = P[Fc[:, 0]], P[Fc[:, 1]], P[Fc[:, 2]]
    vol = float(np.einsum("ij,ij->", a, np.cross(b, c))) / 6.0
    scale = float(np.ptp(P, axis=0).max()) ** 3 if P.size else 0.0
    if not abs(vol) > 1e-9 * scale:
        return 0
    return 1 if vol > 0 else -1


class Rasteriser:
    """Renders meshes with a camera into `Frame` images of one size.

    Buffers are allocated once and reused for every frame. Not thread-safe.

    Parameters
    ----------
    width, height : int
        Output size in pixels.
    look : Look
    """

    def __init__(self, width: int, height: int, look: Look = Look()):
        self.width, self.height, self.look = int(width), int(height), look
        s = int(look.supersample)
        self._s = s
        H, W = self.height * s, self.width * s
        self._zbuf = np.zeros((H, W), dtype=np.float32)
        self._rect = np.array([0, H, 0, W], dtype=np.int64)  # written by the last frame
        self._tid = np.full((H, W), -1, dtype=np.int32)
        self._bary = np.zeros((H, W, 2), dtype=np.float32)
        self._table = _srgb_table()
        self._bg = srgb_to_linear([look.background_top, look.background_bottom])
        self._base = srgb_to_linear(look.base_colour).astype(np.float32)
        self._gcol = srgb_to_linear([look.ground_colour, look.grid_colour])

    def render(self, points, faces, camera, colours=None, ground: Ground | None = None,
               cull=None) -> Frame:
        """Draw one image.

        Parameters
        ----------
        points : (n, 3) float
            World space, stage units (several meshes: concatenated).
        faces : (f, 3) int
            Triangles indexing `points`.
        camera : pipeline.preview.camera.Camera
        colours : (n, 3) float, optional
            Linear RGB per point (e.g. a heat map); default the look's base colour.
        ground : Ground, optional
        cull : (f,) int8, optional
            Per face, from `cull_mask` of its mesh; default 0 (draw every face).

        Returns
        -------
        Frame
        """
        P = np.ascontiguousarray(points, dtype=np.float64)
        Fc = np.ascontiguousarray(faces, dtype=np.int64)
        n = P.shape[0]
        s = self._s
        R = camera.basis()
        eye = np.asarray(camera.eye, dtype=np.float64)
        fpx = camera.focal_pixels(self.height) * s
        cx, cy = camera.centre_pixels(self.width * s, self.height * s)
        C = np.empty((n, 3), dtype=np.float64)
        S = np.empty((n, 3), dtype=np.float64)
        _project(P, eye, R, fpx, cx, cy, C, S)
        FN = np.empty((Fc.shape[0], 3), dtype=np.float32)
        VN = np.empty((n, 3), dtype=np.float32)
        _normals(C, Fc, FN, VN)
        if colours is None:
            VC = np.broadcast_to(self._base, (n, 3))
            VC = np.ascontiguousarray(VC)
        else:
            VC = np.ascontiguousarray(colours, dtype=np.float32)
        cull = np.zeros(Fc.shape[0], np.int8) if cull is None else np.asarray(cull, np.int8)
        _rasterise(S, C, FN, Fc, cull, self._zbuf, self._tid, self._bary, self._rect)
        up_c = R @ np.asarray(camera.up, dtype=np.float64)
        hemi = np.array([SKY, BOUNCE, up_c], dtype=np.float64)
        gvec, gsc = self._ground(ground, R, eye)
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        cov = np.empty((self.height, self.width), dtype=np.float32)
        _shade(self._zbuf, self._tid, self._bary, s, Fc, FN, VN, VC,
               self.look.shading == "smooth", fpx, cx, cy, LIGHTS, hemi, self._bg, gvec, gsc,
               self._table, rgb, cov)
        return Frame(rgb, cov)

    def _ground(self, ground: Ground | None, R, eye):
        gvec = np.zeros((8, 3), dtype=np.float64)
        gsc = np.zeros(6, dtype=np.float64)
        if ground is None:
            return gvec, gsc
        nrm = _unit(ground.normal)
        a1 = np.cross(nrm, [1.0, 0.0, 0.0] if abs(nrm[0]) < 0.9 else [0.0, 1.0, 0.0])
        a1 = _unit(a1)
        a2 = np.cross(nrm, a1)
        gvec[0] = R @ (np.asarray(ground.point, dtype=np.float64) - eye)
        gvec[1] = R @ nrm
        gvec[2] = R @ a1
        gvec[3] = R @ a2
        gvec[4:6] = self._gcol
        gvec[6] = R @ (np.asarray(ground.shadow_centre, dtype=np.float64) - eye)
        gvec[7] = R @ (np.asarray(ground.fade_centre, dtype=np.float64) - eye)
        # compact falloffs (1 - d^2 / R^2)^2: the shadow over 1.3 its radius, the fade
        # over twice its radius
        gsc[:] = (1.0, 1.0 / ground.cell, 1.0 / (1.3 * max(ground.shadow_radius, 1e-12)) ** 2,
                  ground.shadow_strength, 1.0 / (2.0 * max(ground.fade_radius, 1e-12)) ** 2,
                  1.2 * self._s)
        return gvec, gsc
