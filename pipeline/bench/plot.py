"""The plot of ``secondary bench``: ms per frame against error, log-log.

One panel per case (character and model): each subspace type, cluster count, constraint,
method and iteration count a line over its mode counts (labelled by the modes), the
full-space rows at their Newton tolerances as black squares, and the converged reference
(error 0) as a dotted line at its ms per frame. Needs matplotlib (the ``plot`` extra);
:func:`plot_cases` returns None without it.
"""

from __future__ import annotations

from pathlib import Path

from ..files.atomic import atomic_path

__all__ = ["plot_cases", "MISSING_MATPLOTLIB"]

MISSING_MATPLOTLIB = ("matplotlib is not installed: no plot (pip install 'secondary[plot]' "
                      "installs it); the table and the JSON are written")

#: errors below this are drawn at it (a log axis has no 0)
ERROR_FLOOR = 1e-12


def _panel(ax, case: dict) -> None:
    rows = [r for r in case["rows"] if "err" in r]
    groups = {}
    for r in rows:
        if r["type"] == "full":
            continue
        label = r["config"].split()[0] + (f", K={r['clusters']}" if r["clusters"] else "")
        if r.get("constraint") == "weights":
            label += ", weights"
        label += f" ({r['solve']['method'].replace('_', '-')}"
        label += f", {r['solve']['iterations']} it)" if r["solve"]["iterations"] else ")"
        groups.setdefault((r["type"] != "skinning_eigenmodes", r["clusters"] or 0, label),
                          []).append(r)
    for (*_, label), rs in sorted(groups.items()):
        rs = sorted(rs, key=lambda r: r["modes"])
        x = [max(r["err"], ERROR_FLOOR) for r in rs]
        y = [r["ms_with_map_median"] for r in rs]
        ax.loglog(x, y, "o-", ms=4, lw=1.2, label=label)
        for r, xi, yi in zip(rs, x, y):
            ax.annotate(str(r["modes"]), (xi, yi), fontsize=6, textcoords="offset points",
                        xytext=(3, 2))
    full = [r for r in rows if r["type"] == "full" and not r.get("reference")]
    if full:
        x = [max(r["err"], ERROR_FLOOR) for r in full]
        y = [r["ms_with_map_median"] for r in full]
        ax.loglog(x, y, "ks", ms=5, label="full space (Newton tolerances)")
        for r, xi, yi in zip(full, x, y):
            ax.annotate(f"{r['tolerance']:g}" + ("*" if r.get("shot_settings") else ""),
                        (xi, yi), fontsize=6, textcoords="offset points", xytext=(3, -8))
    for r in case["rows"]:
        if r.get("reference"):
            ax.axhline(r["ms_with_map_median"], color="k", ls=":", lw=1.0,
                       label=f"full space, converged reference ({r['tolerance']:g})")
    ax.set_xlabel("whole-shot error on the render vertices (relative L2)")
    ax.set_ylabel("ms per frame (median, with the map to the render vertices)")
    name = case["character"].rstrip("/").rsplit("/", 1)[-1]
    ax.set_title(f"{case['target']} {name} ({case['model']}): "
                 f"{case['tets'] or case['vertices']} {'tets' if case['tets'] else 'vertices'}, "
                 f"{case['frames']} frames", fontsize=9)
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=6, loc="best")


def plot_cases(cases: list, path: Path) -> Path | None:
    """Write the plot of ``cases`` (the ``cases`` of a results file) to ``path`` (.png)."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return None
    cases = [c for c in cases if c["rows"]]
    if not cases:
        return None
    fig, axes = plt.subplots(1, len(cases), figsize=(6.4 * len(cases), 4.6), squeeze=False)
    for ax, case in zip(axes[0], cases):
        _panel(ax, case)
    fig.tight_layout()
    path = Path(path)
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or None)
    finally:
        plt.close(fig)
    return path
