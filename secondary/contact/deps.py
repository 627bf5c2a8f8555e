"""The optional IPC Toolkit (``ipctk``): imported on first use, with the extra named."""

from __future__ import annotations

__all__ = ["require_ipctk", "ipctk_version"]

EXTRA = "pip install 'secondary[contact]'"


#: the toolkit's threads. Its parallel loops (broad phase, collision sets, barrier sums)
#: give their results in an order that changes from run to run on more than one thread,
#: and the sums with it: the same shot's points then differ in their last bits between
#: runs (three runs of a small self-contact scene on two threads gave three results),
#: and a resumed shot from the uninterrupted one. One thread keeps them bit for bit
THREADS = 1


def require_ipctk():
    """The ``ipctk`` module (on ``THREADS`` threads), or ImportError naming the extra
    that installs it."""
    try:
        import ipctk
    except ImportError as err:
        raise ImportError(f"contact needs the IPC Toolkit's bindings (ipctk): {EXTRA}") from err
    if ipctk.get_num_threads() != THREADS:
        ipctk.set_num_threads(THREADS)
    return ipctk


def ipctk_version() -> str | None:
    """ipctk's version, or None when it is not installed."""
    try:
        import ipctk
    except ImportError:
        return None
    return str(getattr(ipctk, "__version__", "unknown"))
