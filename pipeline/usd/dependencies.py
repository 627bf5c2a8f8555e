"""The files a stage reads: every layer it opens, for up-to-date checks.

Opening a stage opens its root layer, sublayers, references, payloads (loaded, as the
pipeline opens them), value clips and USDZ packages; the digests of those files say
whether a shot's input changed. Anonymous layers (the session layer, generated clip
manifests) have no file and are left out; a layer inside a USDZ package counts as the
package file.
"""

from __future__ import annotations

from pathlib import Path

from pxr import Ar

from .stage import open_stage

__all__ = ["stage_files"]


def stage_files(path) -> list[Path]:
    """Every file opening the stage at ``path`` reads, resolved, sorted, each once.

    Raises
    ------
    InputError
        The file is missing or cannot be read as USD.
    """
    stage = open_stage(path)
    files = set()
    for layer in stage.GetUsedLayers(includeClipLayers=True):
        if layer.anonymous:
            continue
        real = layer.realPath or ""
        if Ar.IsPackageRelativePath(real):
            real = Ar.SplitPackageRelativePathOuter(real)[0]
        if real:
            files.add(Path(real).resolve())
    return sorted(files)
