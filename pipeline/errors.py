"""The pipeline's exceptions, one base class mapped to exit codes by the command line.

=====================  =========  ==============================================
exception              exit code  meaning
=====================  =========  ==============================================
``InputError``         2          bad input or config: names the file, key or prim
``NotAFile``           2          a folder, pipe or device where a file is written
``MissingUsd``         2          USD's Python bindings (pxr) cannot be imported
``NumericalError``     3          a numerical failure that could not be recovered
``CheckFailed``        1          a comparison or check that failed
=====================  =========  ==============================================
"""

from __future__ import annotations

__all__ = ["SecondaryError", "InputError", "NotAFile", "MissingUsd", "NumericalError", "CheckFailed",
           "problems_error"]


class SecondaryError(Exception):
    """Base class of every error the pipeline reports to a user."""

    exit_code = 1


class InputError(SecondaryError, ValueError):
    """Bad input: a missing or malformed file, config key, prim or count.

    Parameters
    ----------
    message : str
        What is wrong and what to do about it.
    path : str or os.PathLike, optional
        The file the problem is in; prefixed to the message.
    key : str, optional
        The config key or prim path the problem is at; prefixed after the path.
    """

    exit_code = 2

    def __init__(self, message: str, path=None, key: str | None = None):
        self.path = None if path is None else str(path)
        self.key = key
        self.message = message
        where = ": ".join(s for s in (self.path, key) if s)
        super().__init__(f"{where}: {message}" if where else message)


def problems_error(problems, path=None, key: str | None = None) -> InputError:
    """One :class:`InputError` for every problem found at once: ``problems`` is a list of
    ``(key, message)`` (the key relative to ``key``; "" for ``key`` itself). One problem
    reads as ``FILE: KEY.SUB: message``; several as ``FILE: KEY: N problems`` followed by
    a line ``SUB: message`` for each."""
    problems = list(problems)
    if len(problems) == 1:
        sub, message = problems[0]
        return InputError(message, path, ": ".join(s for s in (key, sub) if s) or None)
    lines = [f"{len(problems)} problems:"] + [
        f"  - {sub}: {message}" if sub else f"  - {message}" for sub, message in problems]
    return InputError("\n".join(lines), path, key)


#: what to do without pxr (the usd-core wheel is the ``usd`` extra: a DCC brings its own)
USD_INSTALL_HINT = ("install secondary[usd] (pip install 'secondary[usd]': the usd-core "
                    "wheel), or run inside a DCC's Python, which brings its own pxr "
                    "(Houdini's hython, Maya's mayapy)")


class NotAFile(InputError, OSError):
    """A folder, named pipe, device or socket where a file is to be written: only a
    regular file is replaced. An :class:`InputError` (exit code 2) and an ``OSError``, so
    that a write that may fail without failing the run (a subspace cache) still only
    warns."""


class MissingUsd(SecondaryError, ImportError):
    """USD's Python bindings (``pxr``) cannot be imported: ``pipeline.usd`` raises it on
    import (an ImportError too, for code that guards imports)."""

    exit_code = 2


class NumericalError(SecondaryError, RuntimeError):
    """A numerical failure (NaN, divergence, no convergence) that could not be recovered."""

    exit_code = 3


class CheckFailed(SecondaryError):
    """A comparison or a check that ran and failed (exit code 1)."""

    exit_code = 1
