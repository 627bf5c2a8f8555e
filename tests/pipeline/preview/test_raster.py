"""The rasteriser on shapes whose picture is known: a unit cube at a known pose and camera
lights exactly the pixels of its projected silhouette, its faces shade as they face."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from tests.pipeline.preview.conftest import require_preview_extra

require_preview_extra()

from pipeline.preview.camera import Camera  # noqa: E402
from pipeline.preview.raster import Look, Rasteriser, cull_mask  # noqa: E402

W, H = 160, 120
EYE = np.array([2.6, 1.9, 3.4])
FOV = 30.0


def _cube(angle_deg: float = 20.0):
    """A unit cube centred at the origin, turned `angle_deg` about y: (points, faces)."""
    m = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    a = np.radians(angle_deg)
    R = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    return np.asarray(m.vertices) @ R.T, np.asarray(m.faces)


def _pinhole(P):
    """Pixel coordinates (n, 2) of world points through a look-at pinhole written out
    here independently of the camera module: eye EYE, looking at the origin, y up."""
    f = -EYE / np.linalg.norm(EYE)
    r = np.cross(f, [0, 1.0, 0])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = P - EYE
    x, y, z = d @ r, d @ u, d @ f
    focal = 0.5 * H / np.tan(np.radians(FOV) / 2)
    return np.stack([W / 2 + focal * x / z, H / 2 - focal * y / z], axis=1)


def _hull_distance(poly, pts):
    """Signed distance (negative inside) of points (m, 2) to a convex polygon (k, 2)."""
    hull = poly[_convex_hull(poly)]
    d = np.full(len(pts), -np.inf)
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        e = b - a
        n = np.array([e[1], -e[0]]) / np.linalg.norm(e)  # outward for counter-clockwise
        d = np.maximum(d, (pts - a) @ n)
    return d


def _convex_hull(p):
    """Indices of the convex hull of 2-D points, counter-clockwise (in y-up terms)."""
    order = np.lexsort((p[:, 1], p[:, 0]))

    def half(idx):
        out = []
        for i in idx:
            while len(out) >= 2:
                a, b = p[out[-2]], p[out[-1]]
                if (b[0] - a[0]) * (p[i][1] - a[1]) - (b[1] - a[1]) * (p[i][0] - a[0]) > 0:
                    break
                out.pop()
            out.append(i)
        return out

    lower, upper = half(order), half(order[::-1])
    return np.array(lower[:-1] + upper[:-1])


@pytest.mark.parametrize("supersample", [1, 2])
def test_unit_cube_lights_its_silhouette(supersample):
    P, F = _cube()
    cam = Camera(tuple(EYE), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), FOV)
    frame = Rasteriser(W, H, Look(shading="flat", supersample=supersample)).render(P, F, cam)
    centres = np.stack(np.meshgrid(np.arange(W) + 0.5, np.arange(H) + 0.5), -1).reshape(-1, 2)
    dist = _hull_distance(_pinhole(P), centres).reshape(H, W)
    inside, outside = dist < -1.0, dist > 1.0
    assert inside.sum() > 2000  # the cube is well inside the picture
    cov = frame.coverage
    assert np.all(cov[inside] == 1.0)
    assert np.all(cov[outside] == 0.0)
    # lit pixels differ from the background; the background is the gradient
    bg = frame.rgb[outside].astype(int)
    lit = frame.rgb[inside].astype(int)
    assert np.abs(lit.mean(axis=0) - bg.mean(axis=0)).max() > 30
    # the covered area matches the silhouette's (anti-aliasing or not) to a few pixels
    area = np.sum(dist < 0)
    assert abs(cov.sum() - area) < 0.02 * area + 10


def test_cube_faces_shade_flat_and_by_orientation():
    P, F = _cube()
    cam = Camera(tuple(EYE), (0.0, 0.0, 0.0), (0.0, 1.0, 0.0), FOV)
    rgb = Rasteriser(W, H, Look(shading="flat", supersample=1)).render(P, F, cam).rgb
    # the three faces towards the eye: +x turned, +y, +z turned
    a = np.radians(20.0)
    normals = {"x": np.array([np.cos(a), 0, -np.sin(a)]), "y": np.array([0, 1.0, 0]),
               "z": np.array([np.sin(a), 0, np.cos(a)])}
    colours = {}
    for name, n in normals.items():
        assert n @ (EYE - 0.5 * n) > 0  # faces the eye
        # pixels well inside that face: project a small patch of its centre
        t1 = np.cross(n, [0.3, 0.7, 0.2])
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        g = np.linspace(-0.3, 0.3, 7)
        patch = 0.5 * n + g[:, None, None] * t1 + g[None, :, None] * t2
        px = np.floor(_pinhole(patch.reshape(-1, 3))).astype(int)
        c = rgb[px[:, 1], px[:, 0]].astype(int)
        assert np.ptp(c, axis=0).max() <= 2, name  # flat: one colour per face
        colours[name] = c.mean(axis=0)
    # three orientations, three clearly different shades
    keys = list(colours)
    for i in range(3):
        for j in range(i + 1, 3):
            assert np.abs(colours[keys[i]] - colours[keys[j]]).max() > 8
    # the top faces the sky and the key light (upper left): brighter than the right side
    assert colours["y"].sum() > colours["x"].sum()


def test_smooth_shading_varies_across_a_face_of_a_sphere():
    m = trimesh.creation.icosphere(subdivisions=3)
    cam = Camera((0, 0, 4.0), (0, 0, 0), (0, 1.0, 0), FOV)
    flat = Rasteriser(W, H, Look(shading="flat")).render(m.vertices, m.faces, cam).rgb
    smooth = Rasteriser(W, H, Look(shading="smooth")).render(m.vertices, m.faces, cam).rgb
    assert not np.array_equal(flat, smooth)
    # smooth shading has no facet steps: neighbouring pixels differ less
    row = H // 2
    assert np.abs(np.diff(smooth[row, 40:120].astype(int), axis=0)).max() < \
        np.abs(np.diff(flat[row, 40:120].astype(int), axis=0)).max()


def test_cull_mask_knows_closed_open_and_inverted_meshes():
    m = trimesh.creation.box()
    P, F = np.asarray(m.vertices), np.asarray(m.faces)
    assert cull_mask(P, F) == 1
    assert cull_mask(P, F[:, ::-1]) == -1
    assert cull_mask(P, F[:-1]) == 0  # a hole: nothing may be culled


@pytest.mark.parametrize("flip", [False, True])
def test_open_and_inside_out_meshes_still_draw(flip):
    """A single quad is drawn from both sides; a closed cube, wound either way, draws the
    same picture culled as unculled (culling follows the winding and skips only hidden
    faces), while the opposite cull sign shows its inside."""
    quad = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    if flip:
        faces = faces[:, ::-1]
    cam = Camera((0, 0, 5.0), (0, 0, 0), (0, 1.0, 0), FOV)
    r = Rasteriser(64, 64, Look())
    assert r.render(quad, faces, cam, cull=np.full(2, cull_mask(quad, faces))).coverage.sum() > 300
    P, F = _cube()
    F = F[:, ::-1] if flip else F

    def draw(sign):
        frame = r.render(P, F, cam, cull=None if sign is None else np.full(len(F), sign, np.int8))
        return frame.rgb.copy(), frame.coverage.copy()

    sign = cull_mask(P, F)
    assert sign == (-1 if flip else 1)
    culled, unculled, wrong = draw(sign), draw(None), draw(-sign)
    assert unculled[1].sum() > 100  # the cube is in the picture
    assert np.array_equal(culled[0], unculled[0])
    assert np.array_equal(culled[1], unculled[1])
    # the wrong sign culls the faces towards the eye: same silhouette, the inside shows
    assert not np.array_equal(wrong[0], unculled[0])


def test_points_behind_the_camera_are_not_drawn():
    P, F = _cube()
    cam = Camera((0, 0, 5.0), (0, 0, 10.0), (0, 1.0, 0), FOV)  # looking away
    assert Rasteriser(64, 64).render(P, F, cam).coverage.sum() == 0
