"""What one run of a shot carries besides its config: its provenance, its checkpoint and
the pair of files it publishes (:func:`pipeline.shot.run.run_shot` makes it; the runners of
:mod:`pipeline.shot.usd_shot` and :mod:`pipeline.shot.reference_shot` use it)."""

from __future__ import annotations

from dataclasses import dataclass

from ..output.versions import tool_version

__all__ = ["ShotRun"]


@dataclass
class ShotRun:
    """One run of a shot.

    Attributes
    ----------
    provenance : Provenance or None
        Recorded in the cache and the report (None: only the config digest).
    checkpoint : ShotCheckpoint or None
        Where frames are restored from and saved to (None: no checkpoints).
    pair : OutputPair or None
        Publishes the cache with its report (None: each written on its own).
    last_frame : float or None
        Set by the runner: the last frame of the shot's own range (its config's
        ``frames``, else the input's), to tell a complete run from a partial one.
    stage : Usd.Stage or None
        A USD shot's input stage, opened once for the run (None: the runner opens it).
    """

    provenance: object = None
    checkpoint: object = None
    pair: object = None
    last_frame: float | None = None
    stage: object = None

    def layer_data(self, shot) -> dict:
        """The cache's customLayerData."""
        data = {"secondary:input": str(shot.input), "secondary:config_sha256": shot.digest(),
                "secondary:version": tool_version()}
        if self.provenance is not None:
            data.update(self.provenance.layer_data())
        return data

    @property
    def publish_to(self):
        """The USD writers' ``publish_to`` hook (None: rename at once)."""
        return None if self.pair is None else self.pair.stage_cache

    def report_data(self) -> dict:
        """The report's ``provenance`` and ``checkpoint`` entries."""
        data = {}
        if self.provenance is not None:
            data["provenance"] = self.provenance.report_data()
        if self.checkpoint is not None:
            data["checkpoint"] = {"every": self.checkpoint.every,
                                  "path": str(self.checkpoint.path),
                                  "resumed_at": self.checkpoint.resumed_at}
        return data

    def set_last_frame(self, shot, input_last: float) -> None:
        """The shot's own last frame: its config's ``frames`` if it has them, else
        ``input_last`` (the input's last frame)."""
        own = (shot.raw or {}).get("frames")
        self.last_frame = float(own[1]) if isinstance(own, (list, tuple)) and len(own) == 2 \
            else float(input_last)
