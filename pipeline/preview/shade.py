"""Lighting a visibility buffer: the colour of every pixel of a preview.

`_shade` turns the rasteriser's buffers (per sample: the nearest triangle, its
barycentric coordinates and depth) into the final 8-bit sRGB image, multisampling
style: a pixel whose samples all see the same triangle (or none) is shaded once, only
pixels on an edge shade every sample and average them (in linear light).

Each sample (`_shade_sample`) is one of
* the mesh, lit by a rig fixed to the camera (`LIGHTS`: a warm key from the upper left,
  a cool fill from the right, a rim light from behind; a sky / ground-bounce ambient
  `SKY`, `BOUNCE`; a Blinn highlight on the key), with flat or smooth normals; faces
  seen from behind are lit on their back side;
* the ground plane: a grid whose lines stay about a pixel wide (anti-aliased from the
  sample's footprint, faded out where cells get smaller than a few pixels), a soft
  contact shadow, and a fade into the background away from the camera's target; the
  falloffs are compact, ``(1 - d^2 / R^2)^2``, so that far ground costs nothing;
* the background's vertical gradient.

Camera space is (right, up, forward), depth along forward; colours are linear RGB.

Note on ``parallel=True``: `_shade` runs its rows on numba's threads (as many as
``numba.set_num_threads`` gives the caller; previews use one by default, see
`PreviewOptions.threads`). Measured on this code, the same kernel compiled without
``parallel=True`` was about 8 times slower even on one thread (2.5 ms against 24 ms for
an empty 512 x 512 frame), so it keeps the flag whatever the thread count.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = ["LIGHTS", "SKY", "BOUNCE"]


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


#: The light rig in camera space (right, up, forward): direction towards the light,
#: linear colour, specular weight.
LIGHTS = np.array([
    [*_unit([-0.55, 0.65, -0.55]), 0.95, 0.90, 0.82, 0.35],   # key: upper left, warm
    [*_unit([0.85, 0.10, -0.35]), 0.18, 0.21, 0.26, 0.0],     # fill: right, cool
    [*_unit([0.25, 0.45, 0.85]), 0.45, 0.47, 0.50, 0.0],      # rim: behind, above
])
#: Ambient: sky and ground-bounce colours (linear).
SKY = (0.16, 0.18, 0.21)
BOUNCE = (0.07, 0.06, 0.05)


@njit(cache=True, fastmath=True, inline="always")
def _shade_sample(xs, ys, t, b1, b2, depth, faces, FN, VN, VC, smooth, fpx, cx, cy, lights,
                  hemi, bgr, bgg, bgb, gvec, gsc):
    """Linear RGB of one sample at supersampled pixel position (xs, ys): the mesh's
    triangle t (barycentrics b1, b2, depth along forward; t < 0 for none), else the
    ground, else the background colour (bgr, bgg, bgb). See `_shade` for the arrays."""
    rx = (xs - cx) / fpx
    ry = -(ys - cy) / fpx
    r, g, b = bgr, bgg, bgb
    if gsc[0] > 0.5:
        gnx, gny, gnz = gvec[1, 0], gvec[1, 1], gvec[1, 2]
        den = gnx * rx + gny * ry + gnz
        if den != 0.0:
            gpx, gpy, gpz = gvec[0, 0], gvec[0, 1], gvec[0, 2]
            th = (gnx * gpx + gny * gpy + gnz * gpz) / den
            if th > 1e-6 and th < depth:  # the ground is in front of any mesh here
                hx, hy, hz = th * rx, th * ry, th
                fx, fy, fz = hx - gvec[7, 0], hy - gvec[7, 1], hz - gvec[7, 2]
                fade = 1.0 - (fx * fx + fy * fy + fz * fz) * gsc[4]  # 1 / fade radius^2
                if fade <= 0.0:
                    return r, g, b
                fade *= fade
                qx, qy, qz = hx - gpx, hy - gpy, hz - gpz
                u = (qx * gvec[2, 0] + qy * gvec[2, 1] + qz * gvec[2, 2]) * gsc[1]
                v = (qx * gvec[3, 0] + qy * gvec[3, 1] + qz * gvec[3, 2]) * gsc[1]
                # a sample's footprint on the plane, in cells: depth / (focal * cos)
                rl2 = rx * rx + ry * ry + 1.0
                cosf = max(den * den, 0.0004 * rl2)
                du = min(abs(u - np.floor(u + 0.5)), abs(v - np.floor(v + 0.5)))
                # line = 1 - du / (half line width in cells), fading where cells get small
                wl = 0.5 * gsc[5] * th * gsc[1] * np.sqrt(rl2 * rl2 / cosf) / fpx
                line = min(max(1.0 - du / wl, 0.0), 1.0) * min(max(2.0 - 12.0 * wl / gsc[5],
                                                                    0.0), 1.0)
                sx, sy, sz = hx - gvec[6, 0], hy - gvec[6, 1], hz - gvec[6, 2]
                sh = 1.0 - (sx * sx + sy * sy + sz * sz) * gsc[2]  # 1 / shadow radius^2
                sh = 1.0 - gsc[3] * sh * sh if sh > 0.0 else 1.0
                k = sh * fade
                cr = gvec[4, 0] + (gvec[5, 0] - gvec[4, 0]) * line
                cg = gvec[4, 1] + (gvec[5, 1] - gvec[4, 1]) * line
                cb = gvec[4, 2] + (gvec[5, 2] - gvec[4, 2]) * line
                return (bgr + (cr * k - bgr * fade)), (bgg + (cg * k - bgg * fade)), \
                    (bgb + (cb * k - bgb * fade))
    if t < 0:
        return r, g, b
    i0, i1, i2 = faces[t, 0], faces[t, 1], faces[t, 2]
    b0 = 1.0 - b1 - b2
    vl = np.sqrt(rx * rx + ry * ry + 1.0)
    vx, vy, vz = -rx / vl, -ry / vl, -1.0 / vl  # surface to eye, unit
    fnx, fny, fnz = FN[t, 0], FN[t, 1], FN[t, 2]
    nx, ny, nz = fnx, fny, fnz
    if smooth:
        mx = b0 * VN[i0, 0] + b1 * VN[i1, 0] + b2 * VN[i2, 0]
        my = b0 * VN[i0, 1] + b1 * VN[i1, 1] + b2 * VN[i2, 1]
        mz = b0 * VN[i0, 2] + b1 * VN[i1, 2] + b2 * VN[i2, 2]
        ln = np.sqrt(mx * mx + my * my + mz * mz)
        if ln > 0.0:
            nx, ny, nz = mx / ln, my / ln, mz / ln
    if fnx * vx + fny * vy + fnz * vz < 0.0:  # seen from behind: light its back side
        nx, ny, nz = -nx, -ny, -nz
    ar = b0 * VC[i0, 0] + b1 * VC[i1, 0] + b2 * VC[i2, 0]
    ag = b0 * VC[i0, 1] + b1 * VC[i1, 1] + b2 * VC[i2, 1]
    ab = b0 * VC[i0, 2] + b1 * VC[i1, 2] + b2 * VC[i2, 2]
    ws = 0.5 + 0.5 * (nx * hemi[2, 0] + ny * hemi[2, 1] + nz * hemi[2, 2])
    lr = hemi[0, 0] * ws + hemi[1, 0] * (1.0 - ws)
    lg = hemi[0, 1] * ws + hemi[1, 1] * (1.0 - ws)
    lb = hemi[0, 2] * ws + hemi[1, 2] * (1.0 - ws)
    sr = 0.0
    sg = 0.0
    sb = 0.0
    for k in range(lights.shape[0]):
        lx, ly, lz = lights[k, 0], lights[k, 1], lights[k, 2]
        nd = nx * lx + ny * ly + nz * lz
        if nd <= 0.0:
            continue
        lr += lights[k, 3] * nd
        lg += lights[k, 4] * nd
        lb += lights[k, 5] * nd
        if lights[k, 6] > 0.0:
            hx, hy, hz = lx + vx, ly + vy, lz + vz
            hl = np.sqrt(hx * hx + hy * hy + hz * hz)
            if hl > 0.0:
                nh = max((nx * hx + ny * hy + nz * hz) / hl, 0.0)
                n2 = nh * nh
                n8 = n2 * n2
                n8 = n8 * n8
                n32 = n8 * n8
                n32 = n32 * n32
                sp = lights[k, 6] * n32 * n8  # Blinn, exponent 40
                sr += sp * lights[k, 3]
                sg += sp * lights[k, 4]
                sb += sp * lights[k, 5]
    return ar * lr + sr, ag * lg + sg, ab * lb + sb


@njit(cache=True, fastmath=True, parallel=True)
def _shade(zbuf, tid, bary, s, faces, FN, VN, VC, smooth, fpx, cx, cy, lights, hemi, bg,
           gvec, gsc, table, rgb, cov):
    """The final image rgb (H, W, 3) uint8 (sRGB through `table`) and coverage cov (H, W)
    from the visibility buffers (sH, sW) of s x s samples per pixel.

    Like multisampling: a pixel whose samples all see the same triangle (or none) is
    shaded once, at its first sample; only pixels on an edge shade every sample.
    lights (k, 7): direction to the light (camera space, unit), colour, specular weight.
    hemi (3, 3): sky colour, ground-bounce colour, world up in camera space.
    bg (2, 3): background top and bottom colours.
    gvec (8, 3): ground point, normal, axis 1, axis 2 (camera space), ground colour,
    grid colour, shadow centre, fade centre. gsc (6,): enabled, 1 / cell, 1 / shadow radius^2,
    shadow strength, 1 / fade radius^2, grid line width in samples.
    """
    H, W = rgb.shape[0], rgb.shape[1]
    n = table.shape[0] - 1
    inv = 1.0 / (s * s)
    for y in prange(H):  # rows in parallel (numba's thread count)
        fy = (y + 0.5) / H
        bgr = bg[0, 0] + (bg[1, 0] - bg[0, 0]) * fy
        bgg = bg[0, 1] + (bg[1, 1] - bg[0, 1]) * fy
        bgb = bg[0, 2] + (bg[1, 2] - bg[0, 2]) * fy
        for x in range(W):
            y0 = y * s
            x0 = x * s
            t0 = tid[y0, x0]
            same = True
            c = 0
            for j in range(s):
                for i in range(s):
                    ti = tid[y0 + j, x0 + i]
                    if ti != t0:
                        same = False
                    if ti >= 0:
                        c += 1
            cov[y, x] = c * inv
            # one sample where every sample sees the same triangle (or none), else all
            m = 1 if same else s
            w = 1.0 / (m * m)
            off = 0.5 * s if same else 0.5
            r = 0.0
            g = 0.0
            b = 0.0
            for q in range(m * m):
                j = q // m
                i = q - j * m
                yy = y0 + j
                xx = x0 + i
                ti = tid[yy, xx]
                d = 1.0 / zbuf[yy, xx] if ti >= 0 else 1e300
                sr, sg, sb = _shade_sample(
                    xx + off, yy + off, ti, bary[yy, xx, 0], bary[yy, xx, 1], d, faces, FN,
                    VN, VC, smooth, fpx, cx, cy, lights, hemi, bgr, bgg, bgb, gvec, gsc)
                r += sr * w
                g += sg * w
                b += sb * w
            rgb[y, x, 0] = table[int(min(max(r, 0.0), 1.0) * n + 0.5)]
            rgb[y, x, 1] = table[int(min(max(g, 0.0), 1.0) * n + 0.5)]
            rgb[y, x, 2] = table[int(min(max(b, 0.0), 1.0) * n + 0.5)]
