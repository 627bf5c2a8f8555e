"""A preview of a cache: its frames rendered, labelled and written to a file.

`preview_frames` yields the finished images of a shot: the cache's meshes (and, with
``against``, a second cache beside them under the same camera), lit on a ground grid,
optionally coloured by the secondary displacement, with the text on top.
`render_preview` writes them as PNG frames, an MP4 or a GIF (by the file name).

How a shot is drawn
-------------------
* Frames: the cache's (its stage range), cut to ``options.frames``; ``against`` and the
  heat map's source are read at the same time codes.
* Camera: `pipeline.preview.camera` from the points of every frame of every panel, so
  nothing leaves the picture; fixed, following or orbiting.
* Ground: a plane through the lowest point of the whole animation along the stage's up
  axis, with a grid whose spacing is a power of ten metres (in stage units through
  ``metersPerUnit``, labelled), and a soft shadow under each frame's meshes that fades
  as they leave the ground.
* Heat: per point, the distance between the cache and its input (an augmented layer's
  customLayerData ``secondary:input``, or ``against``), coloured from 0 to a round
  number above the largest distance of the shot, the same scale on every frame.
* Exaggeration (`pipeline.preview.exaggerate`): the cache drawn as its primary (the same
  input, or ``against``) plus ``exaggerate`` times its secondary motion, the frame's
  title saying ``secondary x5``; framed on what is drawn, the heat map on the real motion.
* Text: each panel headed with what it shows (the shot; the input, or the other cache's
  own name, on the left), every line fitted to its panel, and the picture framed between
  the text at the top and at the bottom.
* Long shots are read a chunk of frames at a time (`pipeline.preview.chunks`), twice:
  once for the framing and the heat scale, once to draw; a shot that fits in one chunk is
  read once.

Each of these is a module of its own (`chunks`, `camera`, `ground`, `heat`, `overlay`);
this one puts them together and writes the frames.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Callable, Iterator

import numpy as np

from pipeline.errors import InputError

from .camera import MODES, Bounds, ViewSpec, shot_cameras
from .chunks import ChunkReader, Source, select_frames
from .deps import check_preview_dependencies
from .ground import ShotGround

if TYPE_CHECKING:
    from .overlay import FrameText
    from .raster import Rasteriser

__all__ = ["PreviewOptions", "PreviewResult", "preview_frames", "render_preview",
           "DEFAULT_PANEL"]

log = logging.getLogger(__name__)

#: Size of one panel when none is given.
DEFAULT_PANEL = (512, 512)


@dataclass(frozen=True)
class PreviewOptions:
    """What a preview shows.

    Attributes
    ----------
    size : (int, int) or None
        Width and height of the whole image in pixels (side by side: both panels);
        None: 512 x 512 per panel.
    camera : str
        ``"fixed"`` (framed on the whole animation), ``"follow"`` or ``"turntable"``.
    heat : bool
        Colour by the secondary displacement, with a colour bar: the distance of each
        point to the same point of ``against`` when given, else of the layer's input
        (its customLayerData ``secondary:input``).
    text : bool
        Draw the text, the colour bar and the panels' divider.
    frames : (float, float) or None
        First and last time code, inclusive; None: the cache's range.
    shading : str
        ``"smooth"`` or ``"flat"``.
    ground : bool
        Draw the ground grid and the contact shadow.
    view : ViewSpec
        Camera direction and framing.
    supersample : int
        Anti-aliasing samples per pixel along each axis.
    fps : float or None
        Playback rate; None: the stage's framesPerSecond.
    orbit_frames : int or None
        Turntable: frames per full turn; None: the shot's frame count (one turn).
    threads : int or None
        numba threads that shade each frame; None: numba's default (``NUMBA_NUM_THREADS``,
        else every core). One (the default) leaves the other cores to the MP4 encoder,
        which runs in its own process, and to the farm machine's other jobs: measured on
        2 cores, one render thread was faster with encoding than two.
    exaggerate : float
        Draw the cache as its primary plus this many times its secondary motion (the
        primary: ``against`` when given, else the layer's input); 1: as it is.
    """

    size: tuple | None = None
    camera: str = "fixed"
    heat: bool = False
    text: bool = True
    frames: tuple | None = None
    shading: str = "smooth"
    ground: bool = True
    view: ViewSpec = field(default_factory=ViewSpec)
    supersample: int = 2
    fps: float | None = None
    orbit_frames: int | None = None
    threads: int | None = 1
    exaggerate: float = 1.0

    def __post_init__(self):
        if self.camera not in MODES:
            raise ValueError(f"camera must be one of {MODES}, got {self.camera!r}")
        if self.size is not None:
            w, h = self.size
            if int(w) < 16 or int(h) < 16:
                raise ValueError(f"size {w}x{h} is too small (at least 16x16)")


@dataclass(frozen=True)
class PreviewResult:
    """What `render_preview` wrote.

    Attributes
    ----------
    files : list of Path
    frames : (F,) float
    size : (int, int)
        Width, height.
    render_ms : float
        Mean time to render and label one frame after the first (encoding excluded), ms.
    setup_s : float
        Time to the first frame: reading the caches, framing, loading (or compiling) the
        kernels and rendering it, s.
    total_s : float
        Wall time of the whole preview, reading and encoding included, s.
    heat_max : float or None
        The top of the heat scale, stage units.
    """

    files: list
    frames: np.ndarray
    size: tuple
    render_ms: float
    total_s: float
    heat_max: float | None = None
    setup_s: float = 0.0


def preview_frames(cache, against=None, options: PreviewOptions = PreviewOptions(),
                   info: dict | None = None) -> Iterator:
    """Render a preview frame by frame.

    Parameters
    ----------
    cache : str or os.PathLike
        The cache to preview (right-hand panel when side by side).
    against : str or os.PathLike, optional
        A second cache drawn on the left with the same camera (e.g. the rig-only input).
    options : PreviewOptions
    info : dict, optional
        Filled before the first frame with ``frames``, ``size`` (width, height), ``fps``,
        ``heat_max`` (stage units, or None), ``cameras`` (one `Camera` per frame),
        ``panel_width`` and ``text`` (the `FrameText` drawn, or None: its ``boxes``).

    Yields
    ------
    (frame, rgb) : (float, (H, W, 3) uint8)

    Raises
    ------
    InputError
        Unreadable caches, frames outside the cache, no heat source, mismatched meshes.
    MissingExtra
        numba or Pillow are not installed.
    """
    check_preview_dependencies(formats=())
    from pipeline.usd.meshes import open_mesh_cache

    from .exaggerate import check_factor, exaggerated, factor_text
    from .heat import heat_pairs, nice_ceiling, point_distances
    from .overlay import FrameText, format_length, panel_text
    from .raster import Look, Rasteriser

    factor = check_factor(options.exaggerate)

    main_c = open_mesh_cache(cache)
    frames = select_frames(main_c.frames, options.frames, cache)
    if frames.size != main_c.frames.size:
        main_c = open_mesh_cache(cache, frames)
    main = Source.of(main_c)
    other = Source.of(open_mesh_cache(against, frames)) if against is not None else None
    if other is not None:
        oc = other.cache
        if (oc.up_axis, oc.meters_per_unit) != (main_c.up_axis, main_c.meters_per_unit):
            raise InputError(f"has upAxis {oc.up_axis} and metersPerUnit {oc.meters_per_unit:g} "
                             f"but {cache} has {main_c.up_axis} and "
                             f"{main_c.meters_per_unit:g}: side by side they share one camera "
                             "and one scale", path=against)
    # the primary: what the heat map measures from and the exaggeration scales from
    heat_src = None
    if options.heat or factor != 1.0:
        if other is not None:
            heat_src = other
        elif main_c.input_path is not None:
            heat_src = Source.of(open_mesh_cache(main_c.input_path, frames))
        else:
            what = "the heat map" if options.heat else "--exaggerate"
            raise InputError("is not an augmented layer (no customLayerData "
                             f"'secondary:input'): give --against INPUT.usd for {what}",
                             path=cache)
    pairs = heat_pairs(main, heat_src) if heat_src is not None else None

    panels = [p for p in (other, main) if p is not None]
    if options.size is None:
        W, H = DEFAULT_PANEL[0] * len(panels), DEFAULT_PANEL[1]
    else:
        W, H = int(options.size[0]), int(options.size[1])
    if W % len(panels):
        raise InputError(f"the width {W} must split into {len(panels)} equal panels: "
                         "choose an even width", key="--size")
    pw = W // len(panels)

    reader = ChunkReader([main, other, heat_src if heat_src is not other else None], frames)
    bounds = Bounds()
    heat_max = 0.0
    for _, (P, Q, S) in reader:
        if pairs is not None:
            B = Q if S is None else S
            if options.heat:
                heat_max = max(heat_max, float(point_distances(P, B, pairs).max()))
            P = exaggerated(P, B, pairs, factor)
        bounds.add(P if Q is None else np.concatenate([P, Q], axis=1))
    up_axis, mpu = main_c.up_axis, main_c.meters_per_unit
    ground = ShotGround.of(bounds, up_axis, mpu)
    vmax = nice_ceiling(heat_max) if options.heat else None
    text = None
    if options.text:
        corner = f"grid {format_length(ground.cell, mpu)}" if options.ground else ""
        titles = _titles(cache, against, main_c.input_path, factor_text(factor))
        texts = [panel_text(t, src.cache, corner) for t, src in zip(titles, panels)]
        bar = _colour_bar(H, pw, vmax, mpu, factor) if vmax is not None else None
        text = FrameText(pw, H, texts, frames[-1], bar)
    # the picture framed left of the colour bar and between the text rows
    cams = shot_cameras(bounds, up_axis, options.camera, pw, H, options.view,
                        reserve=0 if text is None else text.reserve,
                        n_frames=options.orbit_frames,
                        rows=(0, 0) if text is None else text.reserve_rows)
    fps = options.fps or main_c.frames_per_second or 24.0
    if info is not None:
        info.update(frames=frames, size=(W, H), fps=fps, heat_max=vmax, cameras=cams,
                    panel_width=pw, text=text)

    raster = Rasteriser(pw, H, Look(shading=options.shading, supersample=options.supersample))
    yield from _draw(_Plan(reader=reader, main=main, other=other, pairs=pairs, vmax=vmax,
                           cameras=cams, raster=raster,
                           ground=ground if options.ground else None, text=text,
                           threads=options.threads, factor=factor))


def _colour_bar(H: int, pw: int, vmax: float, mpu: float, factor: float):
    """The heat map's colour bar, made smaller until it takes at most half a panel's
    width (a narrow panel: it stays inside its panel). Exaggerated, the picture moves more than the colours measure:
    the bar says which is real."""
    from .overlay import heat_bar

    label = "secondary" if factor == 1.0 else "real secondary"
    room = pw // 2
    size = H
    bar = heat_bar(size, vmax, mpu, label)
    for _ in range(4):
        if bar.shape[1] <= room or size <= 16:
            break
        size = max(16, int(size * room / bar.shape[1]))
        bar = heat_bar(size, vmax, mpu, label)
    return bar


def _titles(cache, against, input_path, factor_note: str) -> list:
    """Each panel's heading, left to right: the other cache's (``input`` when it is the
    cache's input, else its own shot name), then the cache's shot, with the
    exaggeration's note."""
    from .overlay import shot_name

    main = shot_name(cache) + (f"  {factor_note}" if factor_note else "")
    if against is None:
        return [main]
    same = input_path is not None and Path(input_path).resolve() == Path(against).resolve()
    return ["input (no secondary motion)" if same else shot_name(against), main]


@dataclass(frozen=True)
class _Plan:
    """What `_draw` needs from `preview_frames`: everything that stays the same over
    the shot.

    Attributes
    ----------
    reader : ChunkReader
        Yields the points of `main`, `other` and the heat map's own source (or None).
    main, other : Source, Source or None
        The cache (right panel) and the one beside it (left panel).
    pairs : list or None
        `heat_pairs` of `main` and the heat map's source; None: no heat map.
    vmax : float or None
        The top of the heat scale, stage units.
    cameras : list of Camera
        One per frame.
    raster : Rasteriser
        One panel's size.
    ground : ShotGround or None
    text : FrameText or None
    threads : int or None
        numba threads to render with (`PreviewOptions.threads`).
    factor : float
        The exaggeration of the secondary motion (`PreviewOptions.exaggerate`).
    """

    reader: ChunkReader
    main: Source
    other: Source | None
    pairs: list | None
    vmax: float | None
    cameras: list
    raster: Rasteriser
    ground: ShotGround | None
    text: FrameText | None
    threads: int | None
    factor: float = 1.0


def _draw(p: _Plan) -> Iterator:
    """The frames of `preview_frames`, once everything is set up."""
    import numba

    from .exaggerate import exaggerated
    from .heat import heat_colours, point_distances

    panels = [s for s in (p.other, p.main) if s is not None]
    pw, H = p.raster.width, p.raster.height
    i = 0
    for fr, (P, Q, S) in p.reader:
        heat = None
        if p.pairs is not None:
            B = Q if S is None else S
            if p.vmax is not None:
                heat = point_distances(P, B, p.pairs)   # the real motion
            P = exaggerated(P, B, p.pairs, p.factor)
        for k in range(fr.size):
            img = np.empty((H, pw * len(panels), 3), dtype=np.uint8)
            cam = p.cameras[i]
            before = numba.get_num_threads()  # numba's setting is per calling thread
            if p.threads is not None:
                numba.set_num_threads(max(1, min(int(p.threads), numba.config.NUMBA_NUM_THREADS)))
            try:
                for j, src in enumerate(panels):
                    pts = (Q if src is p.other else P)[k]
                    colours = None
                    if heat is not None and src is p.main:
                        colours = heat_colours(heat[k], p.vmax)
                    ground = p.ground.under(pts, cam) if p.ground is not None else None
                    frame = p.raster.render(pts, src.faces, cam, colours, ground,
                                            cull=src.cull_for(pts))
                    img[:, j * pw:(j + 1) * pw] = frame.rgb
            finally:
                numba.set_num_threads(before)
            if p.text is not None:
                p.text.apply(img, fr[k])
            yield float(fr[k]), img
            i += 1


def render_preview(cache, out, against=None, options: PreviewOptions = PreviewOptions(),
                   progress: Callable | None = None) -> PreviewResult:
    """Render a preview of `cache` into `out` (``.mp4``, ``.gif`` or ``.png`` frames).

    Parameters
    ----------
    cache, against, options
        As for `preview_frames`.
    out : str or os.PathLike
        The file; its extension picks the format (`pipeline.preview.encode`).
    progress : callable, optional
        ``progress(done, total)`` after each frame.

    Returns
    -------
    PreviewResult
    """
    from .encode import open_writer, output_format

    t0 = time.perf_counter()
    fmt = output_format(out)
    check_preview_dependencies(formats=(fmt,))
    info: dict = {}
    frames_iter = preview_frames(cache, against, options, info)
    writer = None
    render_s, setup_s = 0.0, 0.0
    try:
        t = time.perf_counter()
        for frame, rgb in frames_iter:
            if writer is None:  # reading, framing, compiling and the first frame
                setup_s = time.perf_counter() - t0
                W, H = info["size"]
                writer = open_writer(out, W, H, info["fps"], info["frames"].size)
            else:
                render_s += time.perf_counter() - t
            writer.write(rgb, frame)
            if progress is not None:
                progress(writer.count, info["frames"].size)
            t = time.perf_counter()
        files = writer.close() if writer is not None else []
    except BaseException:
        if writer is not None:
            writer.abort()
        raise
    n = info["frames"].size
    return PreviewResult(files=files, frames=info["frames"], size=info["size"],
                         render_ms=1000.0 * render_s / max(n - 1, 1), setup_s=setup_s,
                         total_s=time.perf_counter() - t0, heat_max=info.get("heat_max"))
