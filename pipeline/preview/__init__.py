"""Headless previews of caches: lit, framed renders as PNG frames, MP4 or GIF, on any
machine (no display, no GPU).

==============  ====================================================================
module          what it does
==============  ====================================================================
``camera``      framing on the whole animation, follow, turntable; up axis
``raster``      the numba z-buffer rasteriser: flat / smooth shading, lights, ground
``overlay``     text (shot, file, prim, frame, grid size), heat map and colour bar
``encode``      PNG frames / MP4 (H.264) / GIF writers, chosen by the file name
``render``      a shot's frames: `preview_frames`, `render_preview`
``demo``        `preview_demo`: the demo shot beside its rig-only motion
``deps``        the optional ``preview`` extra and the message when it is missing
==============  ====================================================================

Needs the ``preview`` extra (numba, Pillow, imageio-ffmpeg): ``pip install
'secondary[preview]'``. Importing this package does not import them; rendering raises
`MissingExtra` (exit code 2) with that line when one is missing.
"""

from .camera import Camera, ViewSpec
from .deps import INSTALL_HINT, MissingExtra
from .demo import preview_demo
from .render import PreviewOptions, PreviewResult, preview_frames, render_preview

__all__ = ["Camera", "ViewSpec", "INSTALL_HINT", "MissingExtra", "PreviewOptions",
           "PreviewResult", "preview_frames", "render_preview", "preview_demo"]
