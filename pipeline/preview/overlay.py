"""What is drawn over a rendered frame: text (shot, file, prim, frame number, grid size),
the heat map's colour bar and the divider between panels.

Text uses Pillow's own bundled font (no system fonts needed on a farm machine), white
with a dark outline so that it reads on any background. Everything that does not change
from frame to frame is drawn once into RGBA patches; per frame only the frame number is
drawn (once, for every panel), and patches are alpha-composited with numpy.

The colour bar shows the heat map's colours (`pipeline.preview.heat`) from 0 to
``vmax``, labelled in metric units whatever the stage's units (``meters_per_unit``).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from pipeline.output.report import report_path

from .heat import HEAT_SRGB


__all__ = ["format_length", "shot_name", "prim_text", "panel_text", "PanelText",
           "TextOverlay", "FrameText", "heat_bar", "composite"]


def format_length(value: float, meters_per_unit: float) -> str:
    """A length in stage units as metric text: ``"12 mm"``, ``"2.5 cm"``, ``"1.2 m"``."""
    m = value * meters_per_unit
    if m == 0:
        return "0"
    for unit, scale in (("m", 1.0), ("cm", 1e-2), ("mm", 1e-3), ("um", 1e-6)):
        if abs(m) >= scale or unit == "um":
            return f"{m / scale:.3g} {unit}"
    return f"{m:.3g} m"


def shot_name(path) -> str:
    """The shot name from the report beside a cache, else the file's stem."""
    rp = report_path(path)
    try:
        name = json.loads(Path(rp).read_text()).get("shot")
        if isinstance(name, str) and name:
            return name
    except (OSError, ValueError, AttributeError):
        pass
    return Path(path).stem


def prim_text(prims) -> str:
    """The prims of a panel in one line: the prim, or the count and the first two."""
    if len(prims) == 1:
        return prims[0]
    shown = ", ".join(prims[:2])
    return f"{len(prims)} meshes: {shown}" + (", ..." if len(prims) > 2 else "")


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except (TypeError, OSError, ImportError):  # Pillow without FreeType: the bitmap font
        return ImageFont.load_default()


def _text_patch(lines, font, fill=(255, 255, 255), spacing: float = 1.25):
    """An RGBA uint8 patch with `lines` of text, outlined; (h, w, 4)."""
    if isinstance(lines, str):
        lines = [lines]
    stroke = max(1, int(round(font.size / 9))) if hasattr(font, "size") else 1
    boxes = [font.getbbox(s, stroke_width=stroke) for s in lines]
    step = int(math.ceil((getattr(font, "size", 11)) * spacing))
    w = max(b[2] for b in boxes) + 2 * stroke + 2
    h = step * (len(lines) - 1) + max(boxes[-1][3], step) + 2 * stroke + 2
    im = Image.new("RGBA", (w, h), (0, 0, 0, 0))
    d = ImageDraw.Draw(im)
    for k, s in enumerate(lines):
        col = fill if k == 0 else tuple(int(0.8 * c) for c in fill)
        d.text((stroke + 1, stroke + 1 + k * step), s, font=font, fill=col + (255,),
               stroke_width=stroke, stroke_fill=(15, 16, 18, 200))
    return np.asarray(im)


def composite(rgb: np.ndarray, patch: np.ndarray, x: int, y: int) -> None:
    """Alpha-composite an RGBA patch (h, w, 4) onto rgb (H, W, 3) uint8 at (x, y), in
    place, clipped to the image."""
    H, W = rgb.shape[:2]
    h, w = patch.shape[:2]
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
    if x0 >= x1 or y0 >= y1:
        return
    p = patch[y0 - y:y1 - y, x0 - x:x1 - x]
    a = p[..., 3:4].astype(np.float32) / 255.0
    dst = rgb[y0:y1, x0:x1]
    dst[:] = (p[..., :3] * a + dst * (1.0 - a) + 0.5).astype(np.uint8)


@dataclass(frozen=True)
class PanelText:
    """The text of one panel.

    Attributes
    ----------
    title : str
        First line, top left (the shot).
    lines : tuple of str
        Further lines under it (the file, the prim).
    corner : str
        Bottom right (e.g. the grid's spacing).
    """

    title: str
    lines: tuple = ()
    corner: str = ""


def panel_text(shot: str, cache, corner: str = "", input_path=None) -> PanelText:
    """The text of the panel that draws `cache` (a `MeshCache`): the shot, the file's
    name (marked as the input when it is the file `input_path`) and its prims."""
    name = Path(cache.path).name
    if input_path and Path(input_path).resolve() == Path(cache.path).resolve():
        name += "  (its input)"
    return PanelText(shot, (name, prim_text(cache.prims)), corner)


class TextOverlay:
    """Draws a panel's text and its frame number onto frames of one size.

    Parameters
    ----------
    width, height : int
        The panel's size in pixels.
    text : PanelText
    """

    def __init__(self, width: int, height: int, text: PanelText):
        self.width, self.height = int(width), int(height)
        self.size = max(10, int(round(self.height / 32)))
        self.margin = max(4, self.size // 2)
        self._font = _font(self.size)
        self._small = _font(max(9, int(round(self.size * 0.85))))
        top = [text.title, *text.lines]
        self._top = _text_patch(top, self._font) if text.title else None
        self._corner = _text_patch(text.corner, self._small) if text.corner else None

    def label_patch(self, frame_label: str) -> np.ndarray | None:
        """The RGBA patch (h, w, 4) of a frame label; None for no label."""
        return _text_patch(frame_label, self._font) if frame_label else None

    def apply(self, rgb: np.ndarray, frame_label, x0: int = 0) -> None:
        """Draw onto the panel of rgb (H, W, 3) uint8 that starts at column x0, in place.

        frame_label: the label's text, or its `label_patch` (drawn once for panels of
        the same size), or None."""
        m = self.margin
        if self._top is not None:
            composite(rgb, self._top, x0 + m, m)
        if self._corner is not None:
            h, w = self._corner.shape[:2]
            composite(rgb, self._corner, x0 + self.width - w - m, self.height - h - m)
        p = self.label_patch(frame_label) if isinstance(frame_label, str) else frame_label
        if p is not None:
            composite(rgb, p, x0 + m, self.height - p.shape[0] - m)


class FrameText:
    """Everything drawn over a frame of panels side by side: each panel's `TextOverlay`,
    the frame number (drawn once per frame, onto every panel), the colour bar at the
    right and a divider between the panels.

    Parameters
    ----------
    panel_width, height : int
        The size of each panel in pixels.
    texts : list of PanelText
        One per panel, left to right.
    last_frame : float
        The shot's last time code (the label reads ``frame 12 / 48``).
    bar : (h, w, 4) uint8, optional
        The colour bar (`heat_bar`).
    """

    def __init__(self, panel_width: int, height: int, texts, last_frame: float,
                 bar: np.ndarray | None = None):
        self.panel_width, self.height = int(panel_width), int(height)
        self.panels = [TextOverlay(panel_width, height, t) for t in texts]
        self.last_frame = last_frame
        self.bar = bar

    @property
    def reserve(self) -> int:
        """Columns at the right of the image that the colour bar keeps clear (0 without)."""
        if self.bar is None:
            return 0
        return self.bar.shape[1] + 2 * max(4, int(round(self.height / 64)))

    def apply(self, rgb: np.ndarray, frame: float) -> None:
        """Draw onto rgb (H, W, 3) uint8, the panels side by side, in place."""
        H, W = rgb.shape[:2]
        pw = self.panel_width
        label = self.panels[0].label_patch(f"frame {frame:g} / {self.last_frame:g}")
        for j, ov in enumerate(self.panels):
            ov.apply(rgb, label, x0=j * pw)
        if self.bar is not None:
            m = self.panels[-1].margin
            composite(rgb, self.bar, W - self.bar.shape[1] - m, (H - self.bar.shape[0]) // 2)
        if len(self.panels) > 1:
            rgb[:, pw - 1:pw + 1] = (12, 13, 14)


def heat_bar(height: int, vmax: float, meters_per_unit: float, label: str = "secondary") -> np.ndarray:
    """An RGBA patch (h, w, 4): the heat map's vertical colour bar from 0 (bottom) to
    `vmax` (top, in stage units), with its labels, for a panel `height` pixels tall."""
    size = max(9, int(round(height / 36)))
    font = _font(size)
    bar_h = int(round(height * 0.42))
    bar_w = max(8, size)
    ticks = [(1.0, format_length(vmax, meters_per_unit)),
             (0.5, format_length(vmax / 2, meters_per_unit)), (0.0, "0")]
    patches = [(_text_patch(s, font), t) for t, s in ticks]
    title = _text_patch(label, font)
    tw = max(p.shape[1] for p, _ in patches)
    w = max(bar_w + 4 + tw, title.shape[1]) + 2
    h = bar_h + title.shape[0] + size + 4
    out = np.zeros((h, w, 4), dtype=np.uint8)
    top = title.shape[0] + size // 2
    ramp = (HEAT_SRGB[::-1] * 255 + 0.5).astype(np.uint8)
    rows = np.round(np.linspace(0, ramp.shape[0] - 1, bar_h)).astype(int)
    out[top:top + bar_h, 1:1 + bar_w, :3] = ramp[rows][:, None]
    out[top:top + bar_h, 1:1 + bar_w, 3] = 255
    # a thin dark frame round the bar
    out[top - 1, 0:bar_w + 2] = (15, 16, 18, 220)
    out[top + bar_h, 0:bar_w + 2] = (15, 16, 18, 220)
    out[top - 1:top + bar_h + 1, 0] = (15, 16, 18, 220)
    out[top - 1:top + bar_h + 1, bar_w + 1] = (15, 16, 18, 220)
    tmp = Image.fromarray(out, "RGBA")
    for p, t in patches:
        y = int(round(top + (1.0 - t) * (bar_h - 1) - p.shape[0] / 2))
        y = min(max(y, 0), h - p.shape[0])
        tmp.alpha_composite(Image.fromarray(p, "RGBA"), (bar_w + 4, y))
    tmp.alpha_composite(Image.fromarray(title, "RGBA"), (0, 0))
    return np.asarray(tmp).copy()
