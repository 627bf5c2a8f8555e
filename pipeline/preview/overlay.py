"""What is drawn over a rendered frame: text (shot, file, prim, frame number, grid size)
and the heat map of the secondary displacement with its colour bar.

Text uses Pillow's own bundled font (no system fonts needed on a farm machine), white
with a dark outline so that it reads on any background. Everything that does not change
from frame to frame is drawn once into RGBA patches; per frame only the frame number is
drawn, and patches are alpha-composited with numpy.

The heat map goes from a muted blue (no secondary motion: the lighting still reads)
through green and amber to red at ``vmax``; the bar beside it is labelled in metric units
whatever the stage's units (``meters_per_unit``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from .raster import srgb_to_linear

__all__ = ["HEAT_STOPS", "heat_colours", "nice_ceiling", "format_length", "PanelText",
           "TextOverlay", "heat_bar", "composite"]

#: The heat map's colours (sRGB) at evenly spaced values from 0 to 1.
HEAT_STOPS = np.array([
    [0.50, 0.58, 0.70],
    [0.45, 0.70, 0.72],
    [0.72, 0.84, 0.45],
    [0.98, 0.80, 0.30],
    [0.95, 0.48, 0.20],
    [0.82, 0.14, 0.12],
])


def _heat_table(n: int = 256) -> np.ndarray:
    x = np.linspace(0.0, 1.0, n)
    k = HEAT_STOPS.shape[0] - 1
    pos = x * k
    i = np.minimum(pos.astype(int), k - 1)
    f = (pos - i)[:, None]
    return (1 - f) * HEAT_STOPS[i] + f * HEAT_STOPS[i + 1]


_HEAT_SRGB = _heat_table()
_HEAT_LINEAR = srgb_to_linear(_HEAT_SRGB).astype(np.float32)


def heat_colours(values, vmax: float, linear: bool = True) -> np.ndarray:
    """(n, 3) float32 colours of values (n,) on the heat map from 0 to `vmax`.

    linear: linear RGB (for the rasteriser), else sRGB in 0..1."""
    v = np.asarray(values, dtype=np.float64)
    t = np.clip(v / vmax, 0.0, 1.0) if vmax > 0 else np.zeros_like(v)
    idx = np.round(t * (_HEAT_SRGB.shape[0] - 1)).astype(np.int64)
    return (_HEAT_LINEAR if linear else _HEAT_SRGB.astype(np.float32))[idx]


#: Mantissas of the round numbers a heat scale ends at.
NICE = (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0)


def nice_ceiling(x: float) -> float:
    """The smallest round number (`NICE` times a power of ten) that is >= x (> 0)."""
    if not x > 0:
        return 1.0
    e = math.floor(math.log10(x))
    for m in NICE:
        if m * 10.0 ** e >= x * (1 - 1e-9):
            return float(f"{m * 10.0 ** e:.12g}")  # 0.3, not 0.30000000000000004
    return 10.0 ** (e + 1)


def format_length(value: float, meters_per_unit: float) -> str:
    """A length in stage units as metric text: ``"12 mm"``, ``"2.5 cm"``, ``"1.2 m"``."""
    m = value * meters_per_unit
    if m == 0:
        return "0"
    for unit, scale in (("m", 1.0), ("cm", 1e-2), ("mm", 1e-3), ("um", 1e-6)):
        if abs(m) >= scale or unit == "um":
            return f"{m / scale:.3g} {unit}"
    return f"{m:.3g} m"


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

    def apply(self, rgb: np.ndarray, frame_label: str, x0: int = 0) -> None:
        """Draw onto the panel of rgb (H, W, 3) uint8 that starts at column x0, in place."""
        m = self.margin
        if self._top is not None:
            composite(rgb, self._top, x0 + m, m)
        if self._corner is not None:
            h, w = self._corner.shape[:2]
            composite(rgb, self._corner, x0 + self.width - w - m, self.height - h - m)
        if frame_label:
            p = _text_patch(frame_label, self._font)
            composite(rgb, p, x0 + m, self.height - p.shape[0] - m)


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
    ramp = (_HEAT_SRGB[::-1] * 255 + 0.5).astype(np.uint8)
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
