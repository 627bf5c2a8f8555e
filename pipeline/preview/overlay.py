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
           "TextOverlay", "FrameText", "heat_bar", "composite", "fit_text", "Box"]

#: a text box drawn on a frame: (x0, y0, x1, y1) pixels, x1 and y1 exclusive
Box = tuple
#: lines a prim path may wrap onto before its middle is left out
PATH_LINES = 2
ELLIPSIS = "..."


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


def _stroke(font) -> int:
    return max(1, int(round(font.size / 9))) if hasattr(font, "size") else 1


def _patch_width(text: str, font) -> int:
    """Width in pixels of `_text_patch` of one line."""
    stroke = _stroke(font)
    return font.getbbox(text, stroke_width=stroke)[2] + 2 * stroke + 2


def _elide(text: str, n: int, where: str) -> str:
    """`text` with all but `n` of its characters left out: at its start, middle or end."""
    if where == "start":
        return ELLIPSIS + text[len(text) - n:]
    if where == "end":
        return text[:n] + ELLIPSIS
    head = (n + 1) // 2
    return text[:head] + ELLIPSIS + text[len(text) - (n - head):]


def _cut(text: str, font, width: int, where: str) -> str:
    """`text` cut to `width` pixels, an ellipsis where characters were left out."""
    if _patch_width(text, font) <= width:
        return text
    lo, hi = 0, len(text)
    while lo < hi:  # the most characters that fit with the ellipsis
        mid = (lo + hi + 1) // 2
        lo, hi = (mid, hi) if _patch_width(_elide(text, mid, where), font) <= width \
            else (lo, mid - 1)
    return _elide(text, lo, where)


def fit_text(text: str, font, width: int, path: bool = False) -> list:
    """`text` as lines that each fit `width` pixels in `font`.

    A prim path (``path``) wraps before a ``/`` onto at most `PATH_LINES` lines, the last
    losing its middle part if it must (the root and the leaf are what tell prims apart:
    ``/assets/characters/hero_fox_v012`` then ``...geo/render/body_hi``); other text loses
    its middle (``hero_fox_v0...secondary.usdc``)."""
    if _patch_width(text, font) <= width:
        return [text]
    if not path:
        return [_cut(text, font, width, "middle")]
    lines, cur = [], ""
    for piece in ("/" + p for p in text.split("/") if p):
        if cur and _patch_width(cur + piece, font) > width:
            lines.append(cur)
            cur = ""
        cur += piece
    lines.append(cur)
    if len(lines) > PATH_LINES:
        lines = lines[:PATH_LINES - 1] + ["".join(lines[PATH_LINES - 1:])]
    return [_cut(line, font, width, "start") for line in lines]


def _text_patch(lines, font, fill=(255, 255, 255), spacing: float = 1.25):
    """An RGBA uint8 patch with `lines` of text, outlined; (h, w, 4)."""
    if isinstance(lines, str):
        lines = [lines]
    stroke = _stroke(font)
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
        First line, top left (what the panel shows: the shot, or the input).
    lines : tuple of str
        Further lines under it (the file).
    corner : str
        Bottom right (e.g. the grid's spacing).
    paths : tuple of str
        Prim paths, under `lines`: wrapped at ``/`` to the panel's width.
    """

    title: str
    lines: tuple = ()
    corner: str = ""
    paths: tuple = ()


def panel_text(title: str, cache, corner: str = "") -> PanelText:
    """The text of the panel that draws `cache` (a `MeshCache`): `title`, the file's name
    and its prims (one prim as a path, several as `prim_text`)."""
    prims, name = list(cache.prims), Path(cache.path).name
    if len(prims) == 1:
        return PanelText(title, (name,), corner, paths=(prims[0],))
    return PanelText(title, (name, prim_text(prims)), corner)


class TextOverlay:
    """Draws a panel's text and its frame number onto frames of one size; every line is
    fitted to the panel's width (`fit_text`), so no text leaves its panel.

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
        room = self.width - 2 * self.margin
        top = [line for t in (text.title, *text.lines) if t
               for line in fit_text(t, self._font, room)]
        top += [line for p in text.paths for line in fit_text(p, self._font, room, path=True)]
        self.text, self.lines = text, top      # what was asked, and the lines drawn
        self._top = _text_patch(top, self._font) if text.title else None
        corner = fit_text(text.corner, self._small, room // 2)[0] if text.corner else ""
        self._corner = _text_patch(corner, self._small) if corner else None

    def label_patch(self, frame_label: str) -> np.ndarray | None:
        """The RGBA patch (h, w, 4) of a frame label; None for no label."""
        if not frame_label:
            return None
        room = self.width - 2 * self.margin
        if self._corner is not None:
            room -= self._corner.shape[1] + self.margin
        return _text_patch(fit_text(frame_label, self._font, max(room, 1))[0], self._font)

    def boxes(self, label: np.ndarray | None = None) -> list:
        """The `Box` of each patch drawn, in the panel's pixels: the top text, the corner
        and the frame label (`label_patch`), those present."""
        m, out = self.margin, []
        if self._top is not None:
            out.append((m, m, m + self._top.shape[1], m + self._top.shape[0]))
        if self._corner is not None:
            h, w = self._corner.shape[:2]
            out.append((self.width - w - m, self.height - h - m, self.width - m,
                        self.height - m))
        if label is not None:
            h, w = label.shape[:2]
            out.append((m, self.height - h - m, m + w, self.height - m))
        return out

    def reserve(self, label: np.ndarray | None = None) -> tuple:
        """(top, bottom): the rows the text takes at the top and at the bottom of the
        panel, margins included (the picture is framed between them)."""
        top = 2 * self.margin + self._top.shape[0] if self._top is not None else 0
        h = max([p.shape[0] for p in (self._corner, label) if p is not None], default=0)
        return top, 2 * self.margin + h if h else 0

    def apply(self, rgb: np.ndarray, frame_label, x0: int = 0) -> None:
        """Draw onto the panel of rgb (H, W, 3) uint8 that starts at column x0, in place.

        frame_label: the label's text, or its `label_patch` (drawn once for panels of
        the same size), or None."""
        p = self.label_patch(frame_label) if isinstance(frame_label, str) else frame_label
        patches = [q for q in (self._top, self._corner, p) if q is not None]
        for q, (bx, by, _, _) in zip(patches, self.boxes(p)):
            composite(rgb, q, x0 + bx, by)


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

    def _label(self, frame: float) -> np.ndarray | None:
        return self.panels[0].label_patch(f"frame {frame:g} / {self.last_frame:g}")

    @property
    def reserve(self) -> int:
        """Columns at the right of the image that the colour bar keeps clear (0 without)."""
        if self.bar is None:
            return 0
        return self.bar.shape[1] + 2 * max(4, int(round(self.height / 64)))

    @property
    def reserve_rows(self) -> tuple:
        """(top, bottom): rows of every panel that its text takes (`TextOverlay.reserve`
        with the longest frame label), kept clear of the picture."""
        label = self._label(self.last_frame)
        rows = [ov.reserve(label) for ov in self.panels]
        return max(r[0] for r in rows), max(r[1] for r in rows)

    def boxes(self, frame: float) -> list:
        """``(panel index, Box)`` of everything drawn on the frame, in the image's pixels:
        each panel's text boxes, and the colour bar (in the last panel)."""
        pw, label = self.panel_width, self._label(frame)
        out = [(j, (x0 + j * pw, y0, x1 + j * pw, y1))
               for j, ov in enumerate(self.panels) for x0, y0, x1, y1 in ov.boxes(label)]
        if self.bar is not None:
            m, (h, w) = self.panels[-1].margin, self.bar.shape[:2]
            W = pw * len(self.panels)
            y = (self.height - h) // 2
            out.append((len(self.panels) - 1, (W - w - m, y, W - m, y + h)))
        return out

    def apply(self, rgb: np.ndarray, frame: float) -> None:
        """Draw onto rgb (H, W, 3) uint8, the panels side by side, in place."""
        H, W = rgb.shape[:2]
        pw = self.panel_width
        label = self._label(frame)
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
