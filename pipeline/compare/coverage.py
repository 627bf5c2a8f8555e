"""The frames two caches are compared over: those both cover.

Each cache covers the frames `pipeline.usd.coverage.covered_frames` gives (its time
range, less the frames past its points' samples). Two caches are compared over the
frames both cover and the frames only one covers are named: comparing a later frame of
one with the last, held sample of the other would measure the hold, not a difference.
An output compared with its own input (its layer sublayers the input, or its report
names it) is compared over the output's frames: the input covering more is expected.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..usd import covered_frames, sublayer_files

__all__ = ["Coverage", "frame_coverage", "frame_runs", "is_input_of"]

#: frames this close (time codes) are the same frame
SAME_FRAME = 1e-6


def frame_runs(frames, limit: int = 8) -> str:
    """Frames as runs of consecutive whole frames: ``"1-24, 30, 40-48"`` (the first
    `limit` runs, then how many more)."""
    f = np.asarray(frames, dtype=float)
    if f.size == 0:
        return "none"
    runs, start, prev = [], f[0], f[0]
    for x in f[1:]:
        if abs(x - prev - 1.0) > SAME_FRAME:
            runs.append((start, prev))
            start = x
        prev = x
    runs.append((start, prev))
    text = [f"{a:g}" if a == b else f"{a:g}-{b:g}" for a, b in runs]
    more = len(text) - limit
    return ", ".join(text[:limit]) + (f" and {more} more run(s)" if more > 0 else "")


def _report_input(cache: Path) -> Path | None:
    """The input a cache's report (``<cache>.report.json``) names, resolved, or None."""
    report = cache.with_name(cache.name + ".report.json")
    try:
        inp = json.loads(report.read_text()).get("input")
    except (OSError, ValueError, AttributeError):
        return None
    if not isinstance(inp, str) or not inp:
        return None
    return Path(os.path.realpath(report.parent / inp))


def is_input_of(inp, out) -> bool:
    """Whether the stage `inp` is the input of the output `out`: `out`'s root layer
    sublayers it, or `out`'s report names it as its input."""
    if not isinstance(inp, (str, os.PathLike)) or not isinstance(out, (str, os.PathLike)):
        return False
    real = Path(os.path.realpath(inp))
    if real == Path(os.path.realpath(out)):
        return False
    return real in sublayer_files(out) or _report_input(Path(out)) == real


def _minus(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """The frames of `x` not in `y` (within `SAME_FRAME`)."""
    if y.size == 0:
        return x
    j = np.clip(np.searchsorted(y, x), 1, max(len(y) - 1, 1))
    near = np.minimum(np.abs(x - y[j - 1]), np.abs(x - y[np.minimum(j, len(y) - 1)]))
    return x[near > SAME_FRAME]


@dataclass(frozen=True)
class Coverage:
    """The frames two caches A and B are compared over.

    Attributes
    ----------
    frames : (F,) float
        Compared: those both cover, or the output's where one is the other's input.
    only_a, only_b : float arrays
        Frames only A (only B) covers and that are not compared; the input's own extra
        frames are not among them when one cache is the other's input.
    output : str or None
        ``"a"`` or ``"b"`` where that cache is an output over the other, its input.
    """

    frames: np.ndarray
    only_a: np.ndarray
    only_b: np.ndarray
    output: str | None = None

    @property
    def differs(self) -> bool:
        return bool(self.only_a.size or self.only_b.size)

    def lines(self, a: str, b: str) -> list[str]:
        """What the comparison says about its frames (nothing when both cover the same)."""
        out = []
        if self.output is not None:
            o, i = (a, b) if self.output == "a" else (b, a)
            out.append(f"  {i} is the input of {o}: comparing the output's frames")
        for name, only in ((a, self.only_a), (b, self.only_b)):
            if only.size:
                out.append(f"  {len(only)} frame(s) only {name} covers, not compared: "
                           f"{frame_runs(only)}")
        return out


def frame_coverage(a, b) -> Coverage:
    """Which frames caches `a` and `b` (paths or open stages) are compared over."""
    fa, fb = covered_frames(a), covered_frames(b)
    output = "b" if is_input_of(a, b) else "a" if is_input_of(b, a) else None
    if output == "b":    # the output's frames; the input's other frames are expected
        return Coverage(_minus(fb, _minus(fb, fa)), np.empty(0), _minus(fb, fa), "b")
    if output == "a":
        return Coverage(_minus(fa, _minus(fa, fb)), _minus(fa, fb), np.empty(0), "a")
    return Coverage(_minus(fa, _minus(fa, fb)), _minus(fa, fb), _minus(fb, fa))
