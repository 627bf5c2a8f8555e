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
* Long shots are read a chunk of frames at a time (`CHUNK_POINTS`), twice: once for the
  framing and the heat scale, once to draw; a shot that fits in one chunk is read once.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

from pipeline.errors import InputError
from pipeline.report import report_path

from .camera import Bounds, ViewSpec, fixed_camera, follow_cameras, turntable_cameras, up_vector
from .deps import check_preview_dependencies

__all__ = ["PreviewOptions", "PreviewResult", "preview_frames", "render_preview",
           "CHUNK_POINTS", "DEFAULT_PANEL"]

log = logging.getLogger(__name__)

#: Points (all meshes of all caches times frames) read at once; bounds memory on long shots.
CHUNK_POINTS = 4_000_000
#: Size of one panel when none is given.
DEFAULT_PANEL = (512, 512)
_MODES = ("fixed", "follow", "turntable")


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

    def __post_init__(self):
        if self.camera not in _MODES:
            raise ValueError(f"camera must be one of {_MODES}, got {self.camera!r}")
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


@dataclass
class _Source:
    """One cache to draw: its meshes concatenated."""

    cache: object
    faces: np.ndarray
    offsets: np.ndarray
    cull: np.ndarray | None = None

    @classmethod
    def of(cls, cache):
        n = np.cumsum([0, *cache.n_points])
        faces = np.concatenate([f + o for f, o in zip(cache.faces, n[:-1])])
        return cls(cache, np.ascontiguousarray(faces), n)

    def cull_for(self, points: np.ndarray) -> np.ndarray:
        """(f,) int8 back-face culling per face (`cull_mask` of each mesh), from the
        first points seen (N, 3)."""
        if self.cull is None:
            from .raster import cull_mask

            parts = [np.full(f.shape[0], cull_mask(points[a:b], f), np.int8)
                     for f, a, b in zip(self.cache.faces, self.offsets[:-1], self.offsets[1:])]
            self.cull = np.concatenate(parts)
        return self.cull

    def stack(self, pts: dict) -> np.ndarray:
        """(F, N, 3) points of all meshes from read_mesh_points' dict."""
        return np.concatenate([pts[p] for p in self.cache.prims], axis=1)


def _shot_name(path) -> str:
    """The shot name from the report beside a cache, else the file's stem."""
    rp = report_path(path)
    try:
        name = json.loads(Path(rp).read_text()).get("shot")
        if isinstance(name, str) and name:
            return name
    except (OSError, ValueError, AttributeError):
        pass
    return Path(path).stem


def _select_frames(frames: np.ndarray, rng, path) -> np.ndarray:
    if rng is None:
        return frames
    a, b = float(rng[0]), float(rng[1])
    sel = frames[(frames >= a - 1e-9) & (frames <= b + 1e-9)]
    if sel.size == 0:
        raise InputError(f"no frames in {a:g}:{b:g}; the cache has {frames[0]:g} to "
                         f"{frames[-1]:g}", path=path)
    return sel


def _prim_text(prims) -> str:
    if len(prims) == 1:
        return prims[0]
    shown = ", ".join(prims[:2])
    return f"{len(prims)} meshes: {shown}" + (", ..." if len(prims) > 2 else "")


def _heat_pairs(main, src) -> list:
    """(index in main's points, index in src's points) slices of the prims they share."""
    pairs = []
    for i, p in enumerate(main.cache.prims):
        if p not in src.cache.prims:
            continue
        j = src.cache.prims.index(p)
        if main.cache.n_points[i] != src.cache.n_points[j]:
            raise InputError(f"has {main.cache.n_points[i]} points in {main.cache.path} but "
                             f"{src.cache.n_points[j]} in {src.cache.path}: the heat map needs "
                             "the same mesh", path=src.cache.path, key=p)
        pairs.append((slice(main.offsets[i], main.offsets[i + 1]),
                      slice(src.offsets[j], src.offsets[j + 1])))
    if not pairs:
        raise InputError(f"shares no mesh with {main.cache.path}: the heat map compares the "
                         "same prims", path=src.cache.path)
    return pairs


def _magnitude(P, Q, pairs, n: int) -> np.ndarray:
    """(F, n) distance per point between P (F, n, 3) and the matching points of Q."""
    out = np.zeros(P.shape[:2])
    for a, b in pairs:
        out[:, a] = np.linalg.norm(P[:, a] - Q[:, b], axis=2)
    return out


class _Reader:
    """Reads the caches a chunk of frames at a time, keeping the chunk if it is the only one."""

    def __init__(self, sources, frames):
        from pipeline.usd.meshes import read_mesh_points

        self._read = read_mesh_points
        self.sources = sources
        self.frames = frames
        total = sum(s.offsets[-1] for s in sources if s is not None)
        step = max(1, int(CHUNK_POINTS // max(total, 1)))
        self.chunks = [frames[i:i + step] for i in range(0, frames.size, step)]
        self._kept = None

    def __iter__(self):
        if self._kept is not None:
            yield self._kept
            return
        for fr in self.chunks:
            data = [None if s is None else s.stack(self._read(s.cache, fr)) for s in self.sources]
            if len(self.chunks) == 1:
                self._kept = (fr, data)
            yield fr, data


def _ground_cell(size_units: float, mpu: float) -> float:
    """Grid spacing (stage units): a power of ten metres, about a quarter of the size."""
    m = max(size_units * mpu, 1e-9) / 4.0
    return 10.0 ** math.floor(math.log10(m)) / mpu


def _ground_for(P: np.ndarray, up: np.ndarray, height: float, cell: float, camera,
                fade: float):
    """The Ground under one frame's points P (n, 3): a plane at `height` along `up`,
    brightest under the camera's target."""
    from .raster import Ground

    lo, hi = P.min(axis=0), P.max(axis=0)
    centre = 0.5 * (lo + hi)
    k = int(np.argmax(np.abs(up)))
    flat = np.delete(hi - lo, k)
    radius = max(0.5 * float(np.linalg.norm(flat)) * 0.8, 1e-9)
    lift = float(lo[k] - height)
    strength = 0.6 * float(np.clip(1.0 - lift / (2.5 * radius), 0.0, 1.0))
    shadow = centre.copy()
    shadow[k] = height
    point = np.zeros(3)
    point[k] = height
    spot = np.array(camera.target, dtype=np.float64)
    spot[k] = height
    return Ground(point=tuple(point), normal=tuple(up), cell=cell,
                  shadow_centre=tuple(shadow), shadow_radius=radius, shadow_strength=strength,
                  fade_centre=tuple(spot), fade_radius=fade)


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
        ``heat_max`` (stage units, or None), ``cameras`` (one `Camera` per frame) and
        ``panel_width``.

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

    from .overlay import PanelText, TextOverlay, format_length, heat_bar, nice_ceiling
    from .raster import Look, Rasteriser

    main_c = open_mesh_cache(cache)
    frames = _select_frames(main_c.frames, options.frames, cache)
    if frames.size != main_c.frames.size:
        main_c = open_mesh_cache(cache, frames)
    main = _Source.of(main_c)
    other = _Source.of(open_mesh_cache(against, frames)) if against is not None else None
    if other is not None:
        oc = other.cache
        if (oc.up_axis, oc.meters_per_unit) != (main_c.up_axis, main_c.meters_per_unit):
            raise InputError(f"has upAxis {oc.up_axis} and metersPerUnit {oc.meters_per_unit:g} "
                             f"but {cache} has {main_c.up_axis} and "
                             f"{main_c.meters_per_unit:g}: side by side they share one camera "
                             "and one scale", path=against)
    heat_src = None
    if options.heat:
        if other is not None:
            heat_src = other
        elif main_c.input_path is not None:
            heat_src = _Source.of(open_mesh_cache(main_c.input_path, frames))
        else:
            raise InputError("is not an augmented layer (no customLayerData "
                             "'secondary:input'): give --against INPUT.usd for the heat map",
                             path=cache)
    pairs = _heat_pairs(main, heat_src) if heat_src is not None else None

    panels = [p for p in (other, main) if p is not None]
    if options.size is None:
        W, H = DEFAULT_PANEL[0] * len(panels), DEFAULT_PANEL[1]
    else:
        W, H = int(options.size[0]), int(options.size[1])
    if W % len(panels):
        raise InputError(f"the width {W} must split into {len(panels)} equal panels: "
                         "choose an even width", key="--size")
    pw = W // len(panels)

    sources = [main, other, heat_src if heat_src is not other else None]
    reader = _Reader(sources, frames)
    bounds = Bounds()
    heat_max = 0.0
    for _, (P, Q, S) in reader:
        both = P if Q is None else np.concatenate([P, Q], axis=1)
        bounds.add(both)
        if pairs is not None:
            ref = S if S is not None else Q
            heat_max = max(heat_max, float(_magnitude(P, ref, pairs, P.shape[1]).max()))
    up_axis, mpu = main_c.up_axis, main_c.meters_per_unit
    up = up_vector(up_axis)
    cell = _ground_cell(bounds.size, mpu)
    height = float(bounds.frame_lo[:, int(np.argmax(up))].min())
    vmax = nice_ceiling(heat_max) if pairs is not None else None
    bar = heat_bar(H, vmax, mpu) if (options.text and vmax is not None) else None
    # frame the picture left of the colour bar: fit a narrower image, shift the lens
    reserve = 0 if bar is None else bar.shape[1] + 2 * max(4, int(round(H / 64)))
    fw = max(pw - reserve, pw // 2)
    view = options.view
    if options.camera == "fixed":
        cams = [fixed_camera(bounds, up_axis, fw, H, view)] * frames.size
    elif options.camera == "follow":
        cams = follow_cameras(bounds, up_axis, fw, H, view)
    else:
        cams = turntable_cameras(bounds, up_axis, fw, H, view, n_frames=options.orbit_frames)
    if fw != pw:
        f = fw / pw  # same vertical field of view, the optical axis at the framed centre
        cams = [replace(c, shift=(0.5 * f - 0.5, 0.0)) for c in cams]

    raster = Rasteriser(pw, H, Look(shading=options.shading, supersample=options.supersample))
    shot = _shot_name(cache)
    overlays = []
    if options.text:
        for src in panels:
            c = src.cache
            name = Path(c.path).name
            if src is other and main_c.input_path and Path(main_c.input_path).resolve() == \
                    Path(c.path).resolve():
                name += "  (its input)"
            corner = f"grid {format_length(cell, mpu)}" if options.ground else ""
            overlays.append(TextOverlay(pw, H, PanelText(shot, (name, _prim_text(c.prims)),
                                                         corner)))
    fps = options.fps or main_c.frames_per_second or 24.0
    if info is not None:
        info.update(frames=frames, size=(W, H), fps=fps, heat_max=vmax, cameras=cams,
                    panel_width=pw)

    plan = _Plan(reader=reader, panels=panels, main=main, other=other, pairs=pairs,
                 vmax=vmax, cameras=cams, raster=raster, overlays=overlays, bar=bar,
                 frames=frames, up=up, height=height, cell=cell, fade=1.2 * bounds.size,
                 size=(W, H), panel_width=pw, options=options)
    yield from _draw(plan)


@dataclass
class _Plan:
    """Everything `_draw` needs, set up by `preview_frames`."""

    reader: _Reader
    panels: list
    main: _Source
    other: _Source | None
    pairs: list | None
    vmax: float | None
    cameras: list
    raster: object
    overlays: list
    bar: np.ndarray | None
    frames: np.ndarray
    up: np.ndarray
    height: float
    cell: float
    fade: float
    size: tuple
    panel_width: int
    options: PreviewOptions


def _draw(p: _Plan) -> Iterator:
    """The frames of `preview_frames`, once everything is set up."""
    import numba

    from .overlay import composite, heat_colours

    W, H = p.size
    pw = p.panel_width
    threads = p.options.threads
    i = 0
    for fr, (P, Q, S) in p.reader:
        heat = None
        if p.pairs is not None:
            heat = _magnitude(P, S if S is not None else Q, p.pairs, P.shape[1])
        for k in range(fr.size):
            img = np.empty((H, W, 3), dtype=np.uint8)
            before = numba.get_num_threads()  # numba's setting is per calling thread
            if threads is not None:
                numba.set_num_threads(max(1, min(int(threads), numba.config.NUMBA_NUM_THREADS)))
            try:
                for j, src in enumerate(p.panels):
                    pts = (Q if src is p.other else P)[k]
                    colours = None
                    if heat is not None and src is p.main:
                        colours = heat_colours(heat[k], p.vmax)
                    ground = (_ground_for(pts, p.up, p.height, p.cell, p.cameras[i], p.fade)
                              if p.options.ground else None)
                    frame = p.raster.render(pts, src.faces, p.cameras[i], colours, ground,
                                            cull=src.cull_for(pts))
                    img[:, j * pw:(j + 1) * pw] = frame.rgb
            finally:
                numba.set_num_threads(before)
            if p.options.text:
                label = f"frame {fr[k]:g} / {p.frames[-1]:g}"
                for j, ov in enumerate(p.overlays):
                    ov.apply(img, label, x0=j * pw)
                if p.bar is not None:
                    m = p.overlays[-1].margin
                    composite(img, p.bar, W - p.bar.shape[1] - m, (H - p.bar.shape[0]) // 2)
                if len(p.panels) > 1:
                    img[:, pw - 1:pw + 1] = (12, 13, 14)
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
            else:
                render_s += time.perf_counter() - t
            if writer is None:
                W, H = info["size"]
                writer = open_writer(out, W, H, info["fps"], info["frames"].size)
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
