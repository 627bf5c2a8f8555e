"""The command line's value types (argparse ``type=`` callables): frame ranges, counts,
image sizes and comma-separated lists, each refusing a bad value with the form it
expects (``secondary``'s overrides of a shot config, read as strictly as the config)."""

from __future__ import annotations

import argparse

__all__ = ["frame_range", "positive_count", "image_size", "list_of", "iteration_list"]


def frame_range(text: str):
    try:
        a, b = text.split(":")
        first, last = float(a), float(b)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST, got {text!r}") from None
    if not (abs(first) < float("inf") and abs(last) < float("inf")):
        raise argparse.ArgumentTypeError(f"frames must be finite time codes, got {text!r}")
    if first > last:
        raise argparse.ArgumentTypeError(f"first frame {first:g} is after last {last:g}")
    return (first, last)


def positive_count(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if n < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {n}")
    return n


def image_size(text: str):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"{text!r} is too small (at least 16x16)")
    return (w, h)


def list_of(kind, what: str, choices=None, minimum=None):
    """An argparse type: comma-separated values (``none``: an empty list), each positive
    (or at least ``minimum``)."""
    def parse(text: str) -> tuple:
        if text.strip().lower() == "none":
            return ()
        try:
            values = tuple(kind(v) for v in text.split(",") if v.strip())
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected comma-separated {what}, got {text!r}") from None
        for v in values:
            if choices is not None and v not in choices:
                raise argparse.ArgumentTypeError(f"{v!r} is not one of {', '.join(choices)}")
            if choices is None and minimum is not None and not v >= minimum:
                raise argparse.ArgumentTypeError(f"{what} must be at least {minimum}, got {v}")
            if choices is None and minimum is None and not v > 0:
                raise argparse.ArgumentTypeError(f"{what} must be positive, got {v}")
        return values
    return parse


def iteration_list(text: str) -> tuple:
    """An argparse type: comma-separated iteration counts, ``tolerance`` for None."""
    out = []
    for v in (v.strip() for v in text.split(",") if v.strip()):
        if v.lower() == "tolerance":
            out.append(None)
            continue
        try:
            n = int(v)
        except ValueError:
            n = 0
        if n < 1:
            raise argparse.ArgumentTypeError(
                f"expected whole numbers of at least 1 or 'tolerance', got {v!r}")
        out.append(n)
    if not out:
        raise argparse.ArgumentTypeError("expected at least one iteration count or 'tolerance'")
    return tuple(dict.fromkeys(out))
