"""Numbers out of text files, with errors that name the file.

Shared by the readers of small text formats (MEDIT ``.mesh``, ``.obj``, ``.tgf``,
``.dmat`` and the reference scenes' animations): each raises
:class:`pipeline.errors.InputError` with the file and what was wrong in it.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.errors import InputError

__all__ = ["read_text", "to_float", "is_number", "check_finite", "to_index", "check_range"]


def read_text(path: Path) -> str:
    """The file's text; :class:`InputError` if it cannot be read or is not text."""
    try:
        return path.read_text()
    except UnicodeDecodeError as e:
        raise InputError(f"not a text file ({e})", path=path) from None
    except OSError as e:
        raise InputError(f"cannot read file: {e.strerror or e}", path=path) from None


def to_float(tokens, path: Path, what: str) -> np.ndarray:
    """Tokens (a list, or a list of rows) as a finite float array; ``what`` names the part
    of the file in the message (the first non-numeric token is quoted)."""
    try:
        a = np.array(tokens, dtype=float)
    except ValueError:
        flat = [t for row in tokens for t in (row if isinstance(row, (list, tuple)) else [row])]
        bad = next((t for t in flat if not is_number(t)), "?")
        raise InputError(f"non-numeric value {bad!r} in {what}", path=path) from None
    check_finite(a, path, what)
    return a


def is_number(t) -> bool:
    """Whether ``float(t)`` parses."""
    try:
        float(t)
        return True
    except ValueError:
        return False


def check_finite(a: np.ndarray, path: Path, what: str) -> None:
    """:class:`InputError` if ``a`` holds NaN or inf (counted, the first index named)."""
    bad = ~np.isfinite(a)
    if bad.any():
        first = np.argwhere(bad)[0].tolist()
        raise InputError(
            f"{int(bad.sum())} non-finite values (NaN or inf) in {what}, first at index {first}",
            path=path,
        )


def to_index(a: np.ndarray, path: Path, what: str) -> np.ndarray:
    """Whole-number floats as int64; :class:`InputError` on a fractional one."""
    if not np.all(a == np.round(a)):
        raise InputError(f"non-integer index in {what}", path=path)
    return a.astype(np.int64)


def check_range(idx: np.ndarray, lo: int, hi: int, path: Path, what: str, base: int = 0) -> None:
    """Vertex indices must lie in ``[lo, hi)``; messages quote them in the file's ``base``."""
    bad = (idx < lo) | (idx >= hi)
    if bad.any():
        rows = np.flatnonzero(bad.reshape(len(idx), -1).any(axis=1)) if idx.ndim > 1 else np.flatnonzero(bad)
        raise InputError(
            f"{int(bad.sum())} indices in {what} out of range [{lo + base}, {hi - 1 + base}], "
            f"outside the {hi - lo} vertices "
            f"(first: element {int(rows[0])}, value {int(idx[bad][0]) + base})",
            path=path,
        )
