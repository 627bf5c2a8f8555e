"""The versions a result records: the tool's, and those of the packages that decide its numbers."""

from __future__ import annotations

import platform

__all__ = ["versions", "tool_version", "VERSIONED_PACKAGES"]

#: the distributions whose versions every report and bench result records
VERSIONED_PACKAGES = ("secondary", "numpy", "scipy", "usd-core", "trimesh", "pyyaml",
                      "scikit-sparse", "numba")
#: recorded only where installed (optional extras whose absence changes nothing)
OPTIONAL_PACKAGES = ("ipctk",)


def versions() -> dict:
    """Versions of the tool and the packages that decide its numbers."""
    from importlib import metadata

    out = {"python": platform.python_version()}
    for dist in VERSIONED_PACKAGES:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = None
    for dist in OPTIONAL_PACKAGES:
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    return out


def tool_version() -> str:
    """The installed version of ``secondary`` ("unknown" when run from a bare checkout)."""
    from importlib import metadata

    try:
        return metadata.version("secondary")
    except metadata.PackageNotFoundError:
        return "unknown"
