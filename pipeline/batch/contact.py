"""A shot's contact sheet: its first, middle and last frames side by side, one PNG.

Rendered by the previewer (:func:`pipeline.preview.preview_frames`, the code behind
``secondary preview``) over the frames the shot simulated, under one camera framed on
all of them, so the three panels show how far the character moves; written to a
temporary file and renamed.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from pipeline.files.atomic import atomic_file
from pipeline.output.report import report_path

__all__ = ["contact_sheet", "PANEL", "GAP"]

#: size of each of the three panels, pixels
PANEL = (384, 384)
#: pixels between panels
GAP = 4


def _picks(n: int) -> list:
    """Indices of the first, middle and last of ``n`` frames (fewer when n < 3)."""
    return sorted({0, (n - 1) // 2, n - 1})


def _simulated_frames(cache):
    """The frame range of the report beside ``cache`` (what the shot simulated), or None."""
    try:
        frames = json.loads(report_path(cache).read_text()).get("frames")
    except (OSError, ValueError, AttributeError):
        return None
    return tuple(frames) if isinstance(frames, list) and len(frames) == 2 else None


def contact_sheet(cache, out, panel=PANEL, frames=None) -> Path:
    """Render the contact sheet of ``cache`` into ``out`` (PNG); returns ``out``.

    ``frames`` (first, last) defaults to the simulated range its report gives, else the
    cache's whole range.

    Raises
    ------
    InputError
        The cache cannot be read.
    MissingExtra
        The previewer's optional packages are not installed.
    """
    from pipeline.preview import PreviewOptions, preview_frames
    from pipeline.preview.deps import require

    image = require("PIL.Image", "Pillow")
    out = Path(out)
    info: dict = {}
    picked, want = [], None
    options = PreviewOptions(size=panel, frames=frames or _simulated_frames(cache))
    for i, (_, rgb) in enumerate(preview_frames(cache, options=options, info=info)):
        if want is None:
            want = set(_picks(info["frames"].size))
        if i in want:
            picked.append(rgb)
        if len(picked) == len(want):
            break
    h, w = picked[0].shape[:2]
    sheet = np.full((h, len(picked) * w + (len(picked) - 1) * GAP, 3), 12, dtype=np.uint8)
    for j, rgb in enumerate(picked):
        sheet[:, j * (w + GAP):j * (w + GAP) + w] = rgb
    with atomic_file(out, "wb") as f:
        image.fromarray(sheet).save(f, format="PNG")
    return out
