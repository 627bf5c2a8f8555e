"""The demo shot's preview: its secondary motion beside its rig-only motion."""

from __future__ import annotations

from pathlib import Path

from .render import PreviewOptions, PreviewResult, render_preview

__all__ = ["DEMO_PREVIEW", "preview_demo"]

#: The file `preview_demo` writes in the demo's folder.
DEMO_PREVIEW = "demo_preview.mp4"


def preview_demo(out_dir, name: str = DEMO_PREVIEW, heat: bool = True, size=None,
                 progress=None) -> PreviewResult:
    """Render the demo's result beside its rig-only input.

    Parameters
    ----------
    out_dir : str or os.PathLike
        The folder `secondary demo` wrote: ``demo_anim.usdc`` (the rig-only input,
        drawn on the left) and ``demo_secondary.usdc`` (the result, on the right).
    name : str
        The file written in `out_dir`: ``.mp4`` (default), ``.gif`` or ``.png`` frames.
    heat : bool
        Colour the result by its secondary displacement, with a colour bar.
    size : (int, int), optional
        Width and height of the whole picture; default 512 x 512 per side.
    progress : callable, optional
        ``progress(done, total)`` after each frame.

    Returns
    -------
    PreviewResult

    Raises
    ------
    InputError
        The demo's caches are not in `out_dir`.
    MissingExtra
        The preview extra is not installed.
    """
    out_dir = Path(out_dir).resolve()  # absolute, as run_demo names its files
    return render_preview(out_dir / "demo_secondary.usdc", out_dir / name,
                          against=out_dir / "demo_anim.usdc",
                          options=PreviewOptions(heat=heat, size=size), progress=progress)
