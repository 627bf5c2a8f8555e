"""The optional IPC Toolkit (``ipctk``): imported on first use, with the extra named."""

from __future__ import annotations

__all__ = ["require_ipctk", "ipctk_version"]

EXTRA = "pip install 'secondary[contact]'"


def require_ipctk():
    """The ``ipctk`` module, or ImportError naming the extra that installs it."""
    try:
        import ipctk
    except ImportError as err:
        raise ImportError(f"contact needs the IPC Toolkit's bindings (ipctk): {EXTRA}") from err
    return ipctk


def ipctk_version() -> str | None:
    """ipctk's version, or None when it is not installed."""
    try:
        import ipctk
    except ImportError:
        return None
    return str(getattr(ipctk, "__version__", "unknown"))
