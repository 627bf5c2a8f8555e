"""Headless previews of caches: lit, framed renders as PNG frames, MP4 or GIF, on any
machine (no display, no GPU).

==============  ====================================================================
module          what it does
==============  ====================================================================
``render``      a shot's frames: `preview_frames`, `render_preview`
``chunks``      the caches read a chunk of frames at a time (`CHUNK_POINTS`)
``camera``      framing on the whole animation, follow, turntable; up axis
``ground``      the ground plane under the shot: grid spacing, each frame's shadow
``heat``        the heat map: distances to the input, the scale, the colours
``exaggerate``  the secondary motion drawn scaled by a stated factor
``raster``      the numba z-buffer rasteriser: flat / smooth shading, lights, ground
``shade``       the rasteriser's lights and shading kernel
``overlay``     text (shot, file, prim, frame, grid size) fitted to its panel, colour bar,
                divider
``encode``      PNG frames / MP4 (H.264) / GIF writers, chosen by the file name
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
