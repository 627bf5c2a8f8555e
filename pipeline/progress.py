"""Progress of frames and shots: tqdm bars on a terminal, plain timestamped lines in logs.

A farm's log must not fill with carriage returns, so when the stream is not a terminal a
bar becomes a line every 10% (and at the end)::

    2025-01-31 02:14:07 sh010 /Root/Body 24/48 frames 3.1s (129 ms/frame, 3s left)
"""

from __future__ import annotations

import sys
import time

__all__ = ["FrameProgress", "timestamp", "is_terminal"]


def timestamp() -> str:
    """Local time as ``YYYY-MM-DD HH:MM:SS``."""
    return time.strftime("%Y-%m-%d %H:%M:%S")


def is_terminal(stream) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class FrameProgress:
    """``progress(done, total)`` for the frames of one character.

    Parameters
    ----------
    label : str
        What is counted (a prim path, a shot).
    stream : file, optional
        Where it goes (default stderr).
    unit : str
        The thing counted ("frames", "shots").
    position : int, optional
        tqdm's line for several bars at once.
    """

    def __init__(self, label: str, stream=None, unit: str = "frames",
                 position: int | None = None):
        self.label = label
        self.stream = stream or sys.stderr
        self.unit = unit
        self.tty = is_terminal(self.stream)
        self.t0 = time.perf_counter()
        self._last_decile = -1
        self._bar = None
        self._position = position

    def __call__(self, done: int, total: int) -> None:
        if self.tty:
            self._draw(done, total)
        else:
            self._line(done, total)

    def _draw(self, done: int, total: int) -> None:
        from tqdm import tqdm

        if self._bar is None:
            self._bar = tqdm(total=total, desc=self.label, unit=self.unit[:-1] or self.unit,
                             file=self.stream, position=self._position, leave=True,
                             dynamic_ncols=True)
        self._bar.total = total
        self._bar.n = done
        self._bar.refresh()
        if done >= total:
            self.close()

    def text(self, done: int, total: int) -> str:
        """``label 24/48 frames 3.1s (129 ms/frame, 3s left)``."""
        elapsed = time.perf_counter() - self.t0
        frac = done / max(total, 1)
        eta = elapsed / frac - elapsed if frac > 0 else 0.0
        per = self.unit[:-1] if self.unit.endswith("s") else self.unit
        return (f"{self.label} {done}/{total} {self.unit} {elapsed:.1f}s"
                f" ({1000 * elapsed / max(done, 1):.0f} ms/{per}, {eta:.0f}s left)")

    def _line(self, done: int, total: int) -> None:
        decile = int(10 * done / max(total, 1))
        if decile != self._last_decile or done >= total:
            self.stream.write(f"{timestamp()} {self.text(done, total)}\n")
            self.stream.flush()
            self._last_decile = decile

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
            self._bar = None
