"""``secondary compare --plot FILE``: the per-frame deviation between two caches as a plot.

One line per mesh: the largest distance between corresponding points at each frame, in
metric units (from cache A's ``metersPerUnit``), with the tolerance as a dashed line when
one is given and the worst frame marked. Needs matplotlib (the ``plot`` extra); the
format follows the file name (``.png``, ``.pdf``, ``.svg``).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError, SecondaryError
from ..files.atomic import atomic_path

__all__ = ["PLOT_HINT", "plot_deviation", "deviation_figure"]

PLOT_HINT = "pip install 'secondary[plot]'"


class _MissingPlot(SecondaryError):
    exit_code = 2


def _unit(max_m: float) -> tuple[str, float]:
    for name, scale in (("m", 1.0), ("cm", 1e-2), ("mm", 1e-3)):
        if max_m >= scale:
            return name, scale
    return "um", 1e-6


def _pyplot():
    """matplotlib's pyplot on the Agg backend (no display), or `_MissingPlot`."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise _MissingPlot(f"--plot needs matplotlib, which is not installed: {PLOT_HINT}") \
            from None
    return plt


#: room above the highest point, as a fraction of it, for the peak labels
HEADROOM = 0.22


def deviation_figure(result, meters_per_unit: float = 1.0, tol: float | None = None):
    """The figure of `plot_deviation` (matplotlib's ``Figure``, not saved): one line per
    mesh, its peak marked and labelled inside the axes, the legend under them, outside
    the data, so that no label hides under it.

    Returns
    -------
    fig : matplotlib.figure.Figure
        ``fig.peak_labels`` holds the peak labels (matplotlib ``Annotation``), and
        ``fig.legend_box`` the legend.
    """
    plt = _pyplot()
    peak = max(result.max_deviation, tol or 0.0) * meters_per_unit
    unit, scale = _unit(peak if peak > 0 else 1e-3)
    k = meters_per_unit / scale
    n = len(result.deviation) + (tol is not None)
    fig, ax = plt.subplots(figsize=(7, 3.6 + 0.22 * max(n - 1, 0)))
    labels = []
    first, last = float(result.frames[0]), float(result.frames[-1])
    for prim, d in result.deviation.items():
        ax.plot(result.frames, d * k, "-", lw=1.6, label=prim)
        i = int(np.argmax(d))
        x, y = float(result.frames[i]), float(d[i] * k)
        ax.plot([x], [y], "o", ms=5, color=ax.lines[-1].get_color())
        right = last > first and (x - first) / (last - first) > 0.7   # label on its left
        labels.append(ax.annotate(f"{y:.3g} {unit} at {x:g}", (x, y),
                                  textcoords="offset points",
                                  xytext=(-6 if right else 6, 5), fontsize=8,
                                  ha="right" if right else "left", va="bottom",
                                  annotation_clip=False))
    if tol is not None:
        ax.axhline(tol * k, ls="--", color="#c0392b", lw=1.2, label=f"tolerance {tol * k:.3g} {unit}")
    ax.set_xlabel("frame")
    ax.set_ylabel(f"largest point distance ({unit})")
    ax.set_title(f"{Path(result.a).name} against {Path(result.b).name}", fontsize=10)
    top = max(peak / scale, 1e-12)
    ax.set_ylim(bottom=0, top=top * (1 + HEADROOM))
    ax.grid(True, alpha=0.3)
    legend = ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(0.0, -0.2),
                       borderaxespad=0.0, frameon=False)
    fig.tight_layout()
    fig.peak_labels, fig.legend_box = labels, legend
    return fig


def plot_deviation(result, path, meters_per_unit: float = 1.0, tol: float | None = None) -> Path:
    """Write the per-frame deviation plot of a `pipeline.compare.caches.CacheComparison`.

    Parameters
    ----------
    result : CacheComparison
    path : str or os.PathLike
        The picture; written to a temporary file beside it, then renamed.
    meters_per_unit : float
        Of the caches' stage units.
    tol : float, optional
        The tolerance (stage units), drawn as a dashed line.

    Returns
    -------
    Path
    """
    plt = _pyplot()
    out = Path(path)
    ext = out.suffix.lower().lstrip(".")
    if ext not in ("png", "pdf", "svg"):
        raise InputError("the plot must be a .png, .pdf or .svg file", path=out)
    fig = deviation_figure(result, meters_per_unit, tol)
    try:
        with atomic_path(out) as tmp:
            fig.savefig(tmp, dpi=120, format=ext, bbox_inches="tight")
    finally:
        plt.close(fig)
    return out
