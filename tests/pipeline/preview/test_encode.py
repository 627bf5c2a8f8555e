"""Writing previews: MP4 and GIF decode back to the frames written; PNG sequences are named
as farm tools expect; failures leave nothing half-written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.pipeline.preview.conftest import require_preview_extra

require_preview_extra()

from pipeline.errors import InputError  # noqa: E402
from pipeline.preview import PreviewOptions, preview_frames, render_preview  # noqa: E402
from pipeline.preview.encode import open_writer, output_format, png_frame_path  # noqa: E402
from tests.pipeline.preview.helpers import sphere, write_cache  # noqa: E402

PIL = pytest.importorskip("PIL.Image")


def _cache(tmp_path, frames=7):
    X, F = sphere(2)
    f = np.arange(1, frames + 1, dtype=float)
    P = X[None] + np.stack([0.1 * f, 0 * f, 0 * f], axis=1)[:, None]
    return write_cache(tmp_path / "c.usdc", P, F, f)


#: mean absolute error (levels of 255) of a decoded frame against the frame written.
#: MP4 (H.264 at crf 18, 4:2:0 chroma): measured 2.3 to 2.9 on these 96 x 64 frames, most
#: of it at the text's and the sphere's edges.
MP4_MEAN_ERROR = 4.0
#: GIF (one 255-colour palette for the shot, Floyd-Steinberg dithered): measured 1.9 to
#: 2.0; dithering spreads the palette's error over neighbours (single pixels are off by
#: up to about 20) but keeps the mean near half a palette step.
GIF_MEAN_ERROR = 3.0


def _check_decoded(decoded, written, bound):
    """Each decoded frame is within `bound` of the frame written in its place, and nearer
    to it than to any other frame of the shot (consecutive frames differ by 3 to 4
    levels on average, so a dropped, repeated or reordered frame is seen)."""
    d = np.stack(decoded).astype(int)
    w = np.stack(written).astype(int)
    assert d.shape == w.shape
    err = np.abs(d[:, None] - w[None]).mean(axis=(2, 3, 4))  # (decoded, written)
    assert np.all(np.diag(err) < bound), np.diag(err)
    np.testing.assert_array_equal(np.argmin(err, axis=1), np.arange(len(d)))
    # no colour cast: the mean error per channel is far below a range or matrix mix-up
    assert np.all(np.abs((d - w).mean(axis=(0, 1, 2))) < 2.0)


def test_mp4_decodes_to_the_frames_written(tmp_path):
    ffmpeg = pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "p.mp4"
    cache, options = _cache(tmp_path), PreviewOptions(size=(96, 64))
    res = render_preview(cache, out, options=options)
    assert res.files == [out] and res.frames.size == 7
    gen = ffmpeg.read_frames(str(out))
    meta = gen.__next__()
    frames = [np.frombuffer(f, np.uint8) for f in gen]
    assert tuple(meta["size"]) == (96, 64)
    assert len(frames) == 7 and all(f.size == 96 * 64 * 3 for f in frames)
    assert meta["codec"] == "h264"
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files
    written = [im for _, im in preview_frames(cache, None, options)]
    _check_decoded([f.reshape(64, 96, 3) for f in frames], written, MP4_MEAN_ERROR)


def test_gif_decodes_to_the_frames_written(tmp_path):
    from PIL import Image, ImageSequence

    out = tmp_path / "p.gif"
    cache, options = _cache(tmp_path), PreviewOptions(size=(80, 60))
    render_preview(cache, out, options=options)
    with Image.open(out) as im:
        assert im.size == (80, 60)
        assert im.n_frames == 7
        assert im.info["loop"] == 0
        frames = [np.asarray(f.convert("RGB")) for f in ImageSequence.Iterator(im)]
    assert not np.array_equal(frames[0], frames[-1])  # it moves
    _check_decoded(frames, [im for _, im in preview_frames(cache, None, options)],
                   GIF_MEAN_ERROR)


def test_png_frames_are_numbered(tmp_path):
    render_preview(_cache(tmp_path, 3), tmp_path / "shot.####.png",
                   options=PreviewOptions(size=(32, 32)))
    names = sorted(p.name for p in tmp_path.glob("shot.*.png"))
    assert names == ["shot.0001.png", "shot.0002.png", "shot.0003.png"]
    with PIL.open(tmp_path / "shot.0002.png") as im:
        assert im.size == (32, 32)


@pytest.mark.parametrize("name, frame, single, expected", [
    ("a/shot.####.png", 12, False, "a/shot.0012.png"),
    ("shot.#.png", 12, False, "shot.12.png"),
    ("shot.%04d.png", 7, False, "shot.0007.png"),
    ("shot.png", 7, False, "shot.0007.png"),
    ("shot.png", 7, True, "shot.png"),
    ("shot.####.png", 7.5, False, "shot.7.5.png"),
])
def test_png_frame_names(name, frame, single, expected):
    assert png_frame_path(name, frame, single) == Path(expected)


def test_unknown_extension_and_odd_mp4_size_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="unsupported preview format '.avi'"):
        output_format(tmp_path / "p.avi")
    pytest.importorskip("imageio_ffmpeg")
    with pytest.raises(InputError, match="even width and height"):
        open_writer(tmp_path / "p.mp4", 33, 32, 24.0, 2)


def test_a_failed_preview_leaves_no_file(tmp_path):
    pytest.importorskip("imageio_ffmpeg")
    out = tmp_path / "p.mp4"
    with pytest.raises(RuntimeError):
        with open_writer(out, 32, 32, 24.0, 3) as w:
            w.write(np.zeros((32, 32, 3), np.uint8), 1.0)
            raise RuntimeError("the farm killed it")
    assert list(tmp_path.iterdir()) == []
