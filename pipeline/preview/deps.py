"""The preview's optional dependencies (the ``preview`` extra), and what to do without them."""

from __future__ import annotations

import importlib

from pipeline.errors import SecondaryError

__all__ = ["INSTALL_HINT", "MissingExtra", "require", "check_preview_dependencies"]

INSTALL_HINT = "pip install 'secondary[preview]'"

#: module -> the package that provides it
PREVIEW_MODULES = {"numba": "numba", "PIL": "Pillow", "imageio_ffmpeg": "imageio-ffmpeg"}


class MissingExtra(SecondaryError):
    """An optional dependency is not installed (exit code 2: the set-up is incomplete)."""

    exit_code = 2


def require(module: str, package: str | None = None):
    """Import `module` (dotted names allowed) or raise MissingExtra with the install line."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        pkg = package or PREVIEW_MODULES.get(module.split(".")[0], module)
        raise MissingExtra(f"previews need {pkg}, which is not installed ({exc}); install "
                           f"the preview extra: {INSTALL_HINT}") from None


def check_preview_dependencies(formats=("mp4",)) -> None:
    """Raise MissingExtra unless numba and Pillow (and imageio-ffmpeg for MP4) import."""
    require("numba")
    require("PIL.Image", "Pillow")
    if "mp4" in formats:
        require("imageio_ffmpeg")
