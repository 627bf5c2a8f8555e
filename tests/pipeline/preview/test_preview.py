"""Whole previews of caches written by the pipeline: framing, turntable, side by side, heat."""

from __future__ import annotations

import numpy as np
import pytest

from tests.pipeline.preview.conftest import require_preview_extra

require_preview_extra()

from pipeline.errors import InputError  # noqa: E402
from pipeline.preview import PreviewOptions, preview_frames  # noqa: E402
from pipeline.preview.raster import Look, srgb_to_linear  # noqa: E402
from tests.pipeline.preview.helpers import sphere, write_cache, write_layer  # noqa: E402

SIZE = (128, 96)


def _frames(cache, against=None, **kw):
    info: dict = {}
    out = list(preview_frames(cache, against, PreviewOptions(**kw), info))
    return [f for f, _ in out], np.stack([im for _, im in out]), info


def _mask(rgb, tol=6):
    """Pixels that are not the background gradient (ground off): (H, W) bool. The
    gradient's colour per row is read from the look, as sRGB bytes."""
    look = Look()
    H = rgb.shape[0]
    fy = (np.arange(H) + 0.5) / H
    top, bot = srgb_to_linear(look.background_top), srgb_to_linear(look.background_bottom)
    lin = top[None] + (bot - top)[None] * fy[:, None]
    srgb = np.where(lin <= 0.0031308, 12.92 * lin, 1.055 * lin ** (1 / 2.4) - 0.055)
    bg = np.round(255 * srgb)
    return np.abs(rgb.astype(float) - bg[:, None, :]).max(axis=2) > tol


def _hopping_sphere(tmp_path, up_axis="Y"):
    X, F = sphere(3)
    f = np.arange(1, 13, dtype=float)
    k = 1 if up_axis == "Y" else 2
    offset = np.zeros((f.size, 3))
    offset[:, 0] = np.linspace(-1.5, 1.5, f.size)  # travels sideways
    offset[:, k] = 0.8 * np.abs(np.sin(np.pi * (f - 1) / 11))  # and hops
    P = X[None] * 0.5 + offset[:, None]
    return write_cache(tmp_path / "hop.usdc", P, F, f, up_axis=up_axis), P


@pytest.mark.parametrize("up_axis", ["Y", "Z"])
def test_fixed_camera_frames_the_whole_animation(tmp_path, up_axis):
    cache, P = _hopping_sphere(tmp_path, up_axis)
    frames, imgs, info = _frames(cache, size=SIZE, text=False, ground=False)
    assert frames == list(range(1, 13))
    assert imgs.shape == (12, SIZE[1], SIZE[0], 3)
    masks = np.stack([_mask(im) for im in imgs])
    for m in masks:
        assert 200 < m.sum() < 0.5 * m.size  # not blank, not all character
        # nothing touches the border: framed on the whole animation
        assert not (m[0].any() or m[-1].any() or m[:, 0].any() or m[:, -1].any())
    # the union over the shot fills most of the frame's width (it travels sideways)
    cols = np.nonzero(masks.any(axis=(0, 1)))[0]
    assert cols[-1] - cols[0] > 0.7 * SIZE[0]
    # the character covers where its points project (the camera the preview used)
    cam = info["cameras"][0]
    uv = cam.project(P[0], *SIZE)
    lo, hi = np.floor(uv[:, :2].min(axis=0)).astype(int), np.ceil(uv[:, :2].max(axis=0))
    ys, xs = np.nonzero(masks[0])
    assert xs.min() >= lo[0] - 1 and xs.max() <= hi[0] + 1
    assert ys.min() >= lo[1] - 1 and ys.max() <= hi[1] + 1
    # up is up: the hop moves the sphere to the top of the picture at mid-shot
    assert np.nonzero(masks[5])[0].min() < np.nonzero(masks[0])[0].min() - 5


def test_follow_keeps_the_character_centred(tmp_path):
    cache, _ = _hopping_sphere(tmp_path)
    _, imgs, _ = _frames(cache, size=SIZE, text=False, ground=False, camera="follow")
    centres = [np.nonzero(_mask(im))[1].mean() for im in imgs]
    assert np.ptp(centres) < 0.15 * SIZE[0]


def test_turntable_frames_differ_and_a_full_turn_returns(tmp_path):
    X, F = sphere(2)
    X = X * np.array([1.0, 0.6, 0.4])  # not round: every angle looks different
    X[X[:, 0] > 0.5, 1] += 0.5  # and not symmetric
    cache = write_cache(tmp_path / "static.usdc", X, F, np.arange(1, 10, dtype=float))
    _, imgs, _ = _frames(cache, size=SIZE, text=False, camera="turntable", orbit_frames=8)
    for i in range(8):
        for j in range(i + 1, 8):
            assert not np.array_equal(imgs[i], imgs[j]), (i, j)
    # frame 9 is the view after a full turn of 8 frames: the first frame again
    assert np.array_equal(imgs[8], imgs[0])
    # with the text on the frames are labelled, so they differ
    _, labelled, _ = _frames(cache, size=SIZE, camera="turntable", orbit_frames=8)
    assert not np.array_equal(labelled[8], labelled[0])


def _bumped(tmp_path, anim="anim.usdc", secondary="secondary.usdc"):
    """A static sphere and an augmented layer over it that pushes its +x cap outwards."""
    X, F = sphere(3)
    frames = np.arange(1, 4, dtype=float)
    base = write_cache(tmp_path / anim, X, F, frames)
    moved = X[:, 0] > 0.8
    Q = np.repeat(X[None], frames.size, axis=0)
    Q[:, moved] += np.array([0.25, 0.1, 0.0]) * (frames[:, None, None] / 3)
    layer = write_layer(tmp_path / secondary, base, "/Test/Mesh", Q, frames)
    return base, layer, X, Q, F, moved


def test_side_by_side_differs_only_where_the_motion_projects(tmp_path):
    base, layer, X, Q, F, moved = _bumped(tmp_path)
    _, imgs, info = _frames(layer, base, size=(2 * SIZE[0], SIZE[1]), text=False,
                            ground=False)
    pw = info["panel_width"]
    assert pw == SIZE[0]
    # points whose position or smooth normal changes: those of the faces round the moved
    # points; what they shade is the faces round them
    ring = np.unique(F[np.isin(F, np.nonzero(moved)[0]).any(axis=1)])
    touched = np.unique(F[np.isin(F, ring).any(axis=1)])
    for k in range(imgs.shape[0]):
        left, right = imgs[k][:, :pw], imgs[k][:, pw:]
        assert _mask(left).sum() > 500  # both panels show the sphere
        cam = info["cameras"][k]
        # where the secondary displacement is zero the halves agree exactly
        pts = np.concatenate([X[touched], Q[k][touched]])
        uv = cam.project(pts, pw, SIZE[1])[:, :2]
        x0, y0 = np.floor(uv.min(axis=0)).astype(int) - 2
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 2
        region = np.zeros((SIZE[1], pw), bool)
        region[max(y0, 0):y1, max(x0, 0):x1] = True
        diff = np.abs(left.astype(int) - right.astype(int)).max(axis=2) > 0
        assert not diff[~region].any()
        assert region.mean() < 0.5 and _mask(left)[~region].sum() > 300
        # every frame's motion projects to more than a pixel (about 4, 8 and 12), and
        # there they differ
        shift = np.linalg.norm(cam.project(Q[k][moved], pw, SIZE[1])[:, :2]
                               - cam.project(X[moved], pw, SIZE[1])[:, :2], axis=1)
        assert shift.max() > 1.0
        assert diff[region].sum() > 20


def test_heat_colours_the_moved_part_from_the_layers_input(tmp_path):
    base, layer, X, Q, F, moved = _bumped(tmp_path)
    _, imgs, info = _frames(layer, size=SIZE, ground=False, text=False, heat=True)
    assert info["heat_max"] == pytest.approx(0.3)  # |(0.25, 0.1, 0)| = 0.27, rounded up
    # last frame: the moved cap is warm (red above blue), the rest is the cold colour
    cam = info["cameras"][-1]
    im = imgs[-1].astype(int)
    cap = np.round(cam.project(Q[-1][X[:, 0] > 0.9], *SIZE)[:, :2]).astype(int)
    still = np.round(cam.project(X[(X[:, 0] < -0.3) & (X[:, 2] > 0.5)], *SIZE)[:, :2]).astype(int)
    warm = im[cap[:, 1], cap[:, 0]]
    cold = im[still[:, 1], still[:, 0]]
    assert np.median(warm[:, 0] - warm[:, 2]) > 0
    assert np.median(cold[:, 2] - cold[:, 0]) > 0
    # with the text on, the colour bar is drawn at the right edge
    _, barred, _ = _frames(layer, size=SIZE, ground=False, heat=True)
    assert not np.array_equal(barred[-1][:, -20:], imgs[-1][:, -20:])


def test_heat_needs_an_input(tmp_path):
    X, F = sphere(1)
    cache = write_cache(tmp_path / "plain.usdc", X, F)
    with pytest.raises(InputError, match="secondary:input.*--against"):
        _frames(cache, heat=True)


def test_frames_outside_the_cache_are_an_input_error(tmp_path):
    X, F = sphere(1)
    cache = write_cache(tmp_path / "plain.usdc", X, F, [1.0, 2.0])
    with pytest.raises(InputError, match="no frames in 5:9"):
        _frames(cache, frames=(5, 9))
    frames, _, _ = _frames(cache, frames=(2, 9), size=SIZE)
    assert frames == [2.0]


def test_preview_demo_draws_the_result_beside_the_rig_only_motion(tmp_path):
    from pipeline.preview import preview_demo

    _bumped(tmp_path, "demo_anim.usdc", "demo_secondary.usdc")
    with pytest.raises(InputError):
        preview_demo(tmp_path / "elsewhere", name="p.gif")
    res = preview_demo(tmp_path, name="p.gif", size=(160, 64))
    assert res.files == [tmp_path / "p.gif"] and res.size == (160, 64)
    assert res.heat_max == pytest.approx(0.3)


def test_side_by_side_needs_one_scale(tmp_path):
    X, F = sphere(1)
    a = write_cache(tmp_path / "m.usdc", X, F)
    b = write_cache(tmp_path / "cm.usdc", X * 100, F, meters_per_unit=0.01)
    with pytest.raises(InputError, match="cm.usdc: has upAxis Y and metersPerUnit 0.01"):
        _frames(a, b)


# -- text inside its panel, the character inside its frame (issue 16, defect 18) -----------

LONG_PRIM = "/assets/characters/hero_fox_v012/geo/render/body_hi_skinGeoShape"


def _tall(tmp_path):
    """A 1.9 m capsule and head under a long prim path, swaying 2 cm at the top, as a
    cache (the rig's motion) and an augmented layer over it (the result)."""
    import trimesh

    body = trimesh.creation.capsule(height=1.2, radius=0.25, count=[12, 12])
    head = trimesh.creation.icosphere(subdivisions=2, radius=0.18)
    head.apply_translation([0, 0, 1.0])
    m = trimesh.util.concatenate([body, head])
    V = np.asarray(m.vertices)[:, [0, 2, 1]]
    V[:, 1] -= V[:, 1].min()
    F = np.asarray(m.faces)[:, [0, 2, 1]]
    frames = np.arange(1.0, 9.0)
    P = np.repeat(V[None], frames.size, axis=0)
    P[:, :, 0] += 0.05 * frames[:, None]
    sway = 0.02 * np.sin(frames / 2.0)[:, None] * (V[:, 1] / V[:, 1].max())[None] ** 2
    Q = P.copy()
    Q[:, :, 0] += sway
    rig = write_cache(tmp_path / "rig.usdc", P, F, frames, prim=LONG_PRIM)
    sim = write_layer(tmp_path / "sim.usdc", rig, LONG_PRIM, Q, frames)
    return rig, sim, P, Q


def _inside(box, outer) -> bool:
    return outer[0] <= box[0] and outer[1] <= box[1] and box[2] <= outer[2] and box[3] <= outer[3]


def _overlap(a, b) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


def _check_layout(info, drawn, frames):
    """Every text box inside its panel; every panel's character inside it and clear of
    every text box (drawn: per panel, the (F, n, 3) points it draws)."""
    pw, (W, H) = info["panel_width"], info["size"]
    text = info["text"]
    for k, frame in enumerate(frames):
        boxes = text.boxes(frame)
        for j, box in boxes:
            assert _inside(box, (j * pw, 0, (j + 1) * pw, H)), (j, box)
        cam = info["cameras"][k]
        for j, pts in enumerate(drawn):
            uv = cam.project(pts[k], pw, H)[:, :2]
            char = (uv[:, 0].min() + j * pw, uv[:, 1].min(), uv[:, 0].max() + j * pw,
                    uv[:, 1].max())
            assert _inside(char, (j * pw, 0, (j + 1) * pw, H)), (j, char)
            for jj, box in boxes:
                if jj == j:
                    assert not _overlap(char, box), (frame, j, char, box)


def test_side_by_side_text_stays_in_its_panel_and_off_the_character(tmp_path):
    rig, sim, P, Q = _tall(tmp_path)
    frames, imgs, info = _frames(sim, rig, size=(640, 320), heat=True)
    _check_layout(info, [P, Q], frames)
    # each panel is headed with what it shows: the input on the left, the shot on the right
    titles = [ov_text.title for ov_text in _panel_texts(info)]
    assert titles[0].startswith("input") and titles[1] == "sim"
    # the whole prim path is there, wrapped at a "/"
    lines = _panel_texts(info)[0]
    assert "".join(lines.paths) == LONG_PRIM


def _panel_texts(info):
    return [ov.text for ov in info["text"].panels]


def test_a_contact_sheet_shows_the_whole_prim_and_the_whole_character(tmp_path):
    from PIL import Image

    from pipeline.batch.contact import PANEL, contact_sheet

    rig, sim, P, Q = _tall(tmp_path)
    frames, _, info = _frames(sim, size=PANEL)       # what contact_sheet draws per panel
    _check_layout(info, [Q], frames)
    out = contact_sheet(sim, tmp_path / "sheet.png")
    assert Image.open(out).size == (3 * PANEL[0] + 2 * 4, PANEL[1])


@pytest.mark.parametrize("width", [160, 256, 384])
def test_long_prim_paths_wrap_and_keep_their_leaf(width):
    from pipeline.preview.overlay import PanelText, TextOverlay

    ov = TextOverlay(width, width, PanelText("a_shot_name_that_is_long_too_for_a_panel",
                                             ("hero_fox_v012_sh020_secondary_final.usdc",),
                                             "grid 10 cm", paths=(LONG_PRIM,)))
    for box in ov.boxes(ov.label_patch("frame 1001 / 1096")):
        assert _inside(box, (0, 0, width, width)), box
    lines = ov.lines
    assert lines[-1].endswith("body_hi_skinGeoShape") and lines[-2].startswith("/assets")


# -- the secondary motion exaggerated (issue 16, "Previews: small motion made visible") ----

def test_exaggerated_draws_the_primary_plus_k_times_the_secondary(tmp_path):
    from pipeline.preview.heat import heat_pairs
    from pipeline.preview.chunks import Source
    from pipeline.usd.meshes import open_mesh_cache
    from tests.conftest import sha256

    rig, sim, P, Q = _tall(tmp_path)
    digests = sha256(rig), sha256(sim)
    # the same picture as a cache whose secondary motion is five times larger
    big = write_layer(tmp_path / "big.usdc", rig, LONG_PRIM, P + 5.0 * (Q - P),
                      np.arange(1.0, 9.0))
    kw = dict(size=(256, 256), text=False, ground=False)
    _, five, info5 = _frames(sim, rig, exaggerate=5, **kw)
    _, real, _ = _frames(big, rig, **kw)
    assert np.abs(five.astype(int) - real.astype(int)).max(axis=3).astype(bool).mean() < 1e-3
    # through the layer's input as well, and the heat map measures the real motion
    _, _, heat1 = _frames(sim, heat=True, size=(128, 128))
    _, _, heat5 = _frames(sim, heat=True, exaggerate=5, size=(128, 128))
    assert heat5["heat_max"] == heat1["heat_max"] == pytest.approx(0.02)
    # the frame says so; the caches are never written
    _, _, info = _frames(sim, rig, exaggerate=5, size=(512, 256))
    assert _panel_texts(info)[1].title == "sim  secondary x5"
    assert "x5" not in _panel_texts(info)[0].title
    assert (sha256(rig), sha256(sim)) == digests
    main_src = Source.of(open_mesh_cache(sim))
    pairs = heat_pairs(main_src, Source.of(open_mesh_cache(rig)))
    from pipeline.preview.exaggerate import exaggerated

    np.testing.assert_allclose(exaggerated(Q, P, pairs, 5.0), P + 5.0 * (Q - P), atol=1e-12)
    assert exaggerated(Q, P, pairs, 1.0) is Q


@pytest.mark.parametrize("factor", [0, -2, float("nan"), float("inf")])
def test_exaggeration_must_be_a_positive_number(tmp_path, factor):
    rig, sim, _, _ = _tall(tmp_path)
    with pytest.raises(InputError, match="--exaggerate"):
        _frames(sim, rig, exaggerate=factor, size=(64, 64))


def test_exaggeration_needs_the_primary(tmp_path):
    X, F = sphere(1)
    cache = write_cache(tmp_path / "plain.usdc", X, F)
    with pytest.raises(InputError, match="--against INPUT.usd for --exaggerate"):
        _frames(cache, exaggerate=5)
