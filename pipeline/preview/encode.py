"""Writing preview frames, the format chosen by the file name.

=================  ===================================================================
file name          what is written
=================  ===================================================================
``*.mp4``          H.264 (yuv420p, CRF 18) through the ffmpeg that imageio-ffmpeg
                   bundles; width and height must be even
``*.gif``          an animated GIF with one palette for the whole shot (no flicker),
                   looping; the frames are held in memory until it is written
``*.png``          one PNG per frame: ``shot.####.png`` or ``shot.%04d.png`` put the
                   frame number in place of the hashes / the format; a plain
                   ``shot.png`` becomes ``shot.0001.png``, ``shot.0002.png``, ... (one
                   frame only: ``shot.png`` itself)
=================  ===================================================================

Every file is written under a temporary name in its folder and renamed into place when
complete, so a farm job that dies leaves no half-written preview behind.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from pipeline.errors import InputError
from pipeline.files.atomic import publish, staged_path, sync

from .deps import require

__all__ = ["FORMATS", "output_format", "png_frame_path", "FrameWriter", "open_writer"]

FORMATS = {".mp4": "mp4", ".gif": "gif", ".png": "png"}

#: x264 settings: visually lossless for previews, fast enough to keep up with rendering.
H264_PARAMS = ["-crf", "18", "-preset", "veryfast", "-movflags", "+faststart"]

_HASHES = re.compile(r"#+")
_PRINTF = re.compile(r"%0?(\d*)d")


def output_format(path) -> str:
    """``"mp4"``, ``"gif"`` or ``"png"`` from the file name, or an InputError naming it."""
    ext = Path(path).suffix.lower()
    if ext not in FORMATS:
        raise InputError(f"unsupported preview format {ext or '(no extension)'!r}: name the "
                         "output .mp4 (H.264), .gif or .png (one file per frame)", path=path)
    return FORMATS[ext]


def _frame_text(frame: float, width: int) -> str:
    if float(frame).is_integer():
        i = int(frame)
        return f"{i:0{width}d}" if i >= 0 else f"-{-i:0{width}d}"
    return f"{frame:g}"


def png_frame_path(path, frame: float, single: bool = False) -> Path:
    """The file of one frame of a PNG sequence named `path` (see the module docstring)."""
    p = Path(path)
    name = p.name
    if _HASHES.search(name):
        return p.with_name(_HASHES.sub(lambda m: _frame_text(frame, len(m.group())), name, 1))
    if _PRINTF.search(name):
        return p.with_name(_PRINTF.sub(lambda m: _frame_text(frame, int(m.group(1) or 1)),
                                       name, 1))
    if single:
        return p
    return p.with_name(f"{p.stem}.{_frame_text(frame, 4)}{p.suffix}")


class FrameWriter:
    """Takes frames one by one; `close` finishes the file(s). A context manager: leaving
    it on an exception removes what was being written."""

    def __init__(self, path: Path, width: int, height: int, fps: float):
        self.path, self.width, self.height, self.fps = Path(path), int(width), int(height), fps
        self.count = 0
        self.files: list[Path] = []

    def write(self, rgb: np.ndarray, frame: float) -> None:
        if rgb.shape != (self.height, self.width, 3) or rgb.dtype != np.uint8:
            raise ValueError(f"frame {rgb.shape} {rgb.dtype}: expected "
                             f"({self.height}, {self.width}, 3) uint8")
        self._write(np.ascontiguousarray(rgb), frame)
        self.count += 1

    def _write(self, rgb, frame):
        raise NotImplementedError

    def close(self) -> list:
        """Finish writing; returns the files written."""
        return self.files

    def abort(self) -> None:
        """Remove what was being written."""

    def __enter__(self):
        return self

    def __exit__(self, exc_type, exc, tb):
        if exc_type is None:
            self.close()
        else:
            self.abort()
        return False


class _PngWriter(FrameWriter):
    def __init__(self, path, width, height, fps, n_frames):
        super().__init__(path, width, height, fps)
        self.single = n_frames == 1
        self._image = require("PIL.Image", "Pillow")

    def _write(self, rgb, frame):
        out = png_frame_path(self.path, frame, self.single)
        tmp = staged_path(out)
        try:
            self._image.fromarray(rgb, "RGB").save(tmp, format="PNG", compress_level=3)
            sync(tmp)
            publish(tmp, out)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self.files.append(out)


class _Mp4Writer(FrameWriter):
    def __init__(self, path, width, height, fps, n_frames):
        super().__init__(path, width, height, fps)
        if width % 2 or height % 2:
            raise InputError(f"H.264 needs an even width and height, got {width}x{height}: "
                             "choose an even --size", path=path)
        ffmpeg = require("imageio_ffmpeg", "imageio-ffmpeg")
        self._tmp = staged_path(self.path)
        self._gen = ffmpeg.write_frames(
            str(self._tmp), (self.width, self.height), fps=float(fps), codec="libx264",
            quality=None, macro_block_size=1, pix_fmt_in="rgb24", pix_fmt_out="yuv420p",
            output_params=list(H264_PARAMS), ffmpeg_log_level="error")
        self._gen.send(None)

    def _write(self, rgb, frame):
        self._gen.send(rgb)

    def close(self):
        if self._gen is not None:
            gen, self._gen = self._gen, None
            try:
                gen.close()
            except (OSError, RuntimeError) as exc:
                Path(self._tmp).unlink(missing_ok=True)
                raise InputError(f"ffmpeg could not write the video ({exc})", path=self.path)
            sync(self._tmp)
            publish(self._tmp, self.path)
            self.files = [self.path]
        return self.files

    def abort(self):
        if self._gen is not None:
            gen, self._gen = self._gen, None
            try:
                gen.close()
            except Exception:  # noqa: BLE001 - already failing; the temp file goes anyway
                pass
        Path(self._tmp).unlink(missing_ok=True)


class _GifWriter(FrameWriter):
    #: frames sampled to build the shot's one palette
    PALETTE_SAMPLES = 12
    #: the palette index that means "as in the frame before"
    TRANSPARENT = 255

    def __init__(self, path, width, height, fps, n_frames):
        super().__init__(path, width, height, fps)
        self._image = require("PIL.Image", "Pillow")
        self._frames: list[np.ndarray] = []

    def _write(self, rgb, frame):
        self._frames.append(rgb.copy())

    def close(self):
        if not self._frames:
            return self.files
        frames, self._frames = self._frames, []
        Image = self._image
        pick = np.unique(np.linspace(0, len(frames) - 1,
                                     min(self.PALETTE_SAMPLES, len(frames))).astype(int))
        mosaic = Image.fromarray(np.concatenate([frames[i] for i in pick], axis=0), "RGB")
        palette = mosaic.quantize(colors=255, method=Image.Quantize.FASTOCTREE)
        # pixels equal to the previous frame's become the transparent index 255, so the
        # frame before shows through (disposal 1) and they compress to almost nothing
        images, prev = [], None
        for f in frames:
            q = np.asarray(Image.fromarray(f, "RGB").quantize(
                palette=palette, dither=Image.Dither.FLOYDSTEINBERG))
            out = q.copy()
            if prev is not None:
                out[q == prev] = self.TRANSPARENT
            prev = q
            im = Image.fromarray(out, "P")
            im.putpalette(palette.getpalette()[:3 * 255] + [0, 0, 0])
            images.append(im)
        tmp = staged_path(self.path)
        try:
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                           duration=int(round(1000.0 / self.fps)), loop=0, optimize=False,
                           disposal=1, transparency=self.TRANSPARENT)
            sync(tmp)
            publish(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        self.files = [self.path]
        return self.files

    def abort(self):
        self._frames = []


_WRITERS = {"png": _PngWriter, "mp4": _Mp4Writer, "gif": _GifWriter}


def open_writer(path, width: int, height: int, fps: float, n_frames: int) -> FrameWriter:
    """A writer for `path`'s format (`output_format`) of frames `width` x `height`.

    Parameters
    ----------
    path : str or os.PathLike
    width, height : int
        Pixels.
    fps : float
        Playback rate (MP4, GIF).
    n_frames : int
        How many frames will be written (a one-frame PNG keeps its plain name).
    """
    fmt = output_format(path)
    if not fps > 0:
        raise InputError(f"frames per second must be positive, got {fps}", path=path)
    return _WRITERS[fmt](Path(path), int(width), int(height), float(fps), int(n_frames))
