"""What a batch shows while it runs, and the results it collects.

On a terminal: a tqdm bar of the shots done and one bar of frames per running shot. Not
on a terminal (a farm log): plain timestamped lines, a shot's frames every 10%::

    2025-01-31 02:14:01 start seq020/sh010.yaml (attempt 1)
    2025-01-31 02:14:07 seq020/sh010.yaml /Root/Body 24/48 frames 3.1s (129 ms/frame, 3s left)
    2025-01-31 02:14:13 ok seq020/sh010.yaml in 12.3s (3/16 shots done)
"""

from __future__ import annotations

import sys

from pipeline.progress import FrameProgress, is_terminal, timestamp

__all__ = ["BatchProgress"]


class BatchProgress:
    """The :class:`~pipeline.batch.backend.Events` listener of a batch run.

    Parameters
    ----------
    n_shots : int
        Shots of the batch (the overall bar's total), those it runs and those decided
        before running (skipped, or failed at planning).
    stream : file, optional
        Where progress goes (default stderr).
    quiet : bool
        Only retries and failures.
    done : int
        Shots already done when it starts (decided before running).

    Attributes
    ----------
    results : dict
        ``{("shot" | "preview", job id): result}`` as jobs finish.
    """

    def __init__(self, n_shots: int, stream=None, quiet: bool = False, done: int = 0):
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.tty = is_terminal(self.stream) and not quiet
        self.n_shots = n_shots
        self.done = int(done)
        self.results: dict = {}
        self._bars: dict = {}
        self._lines: dict = {}
        self._free = []
        self._overall = None
        if self.tty:
            from tqdm import tqdm

            self._overall = tqdm(total=n_shots, initial=self.done, desc="shots", unit="shot",
                                 file=self.stream, position=0, leave=True,
                                 dynamic_ncols=True)

    def _say(self, text: str) -> None:
        if self.tty:
            from tqdm import tqdm

            tqdm.write(text, file=self.stream)
        else:
            self.stream.write(f"{timestamp()} {text}\n")
            self.stream.flush()

    def started(self, job: dict, attempt: int) -> None:
        if job["kind"] == "shot" and not self.quiet and not self.tty:
            self._say(f"start {job['label']}" + (f" (attempt {attempt})" if attempt > 1 else ""))

    def frames(self, job: dict, prim: str, done: int, total: int) -> None:
        if self.quiet:
            return
        key = (job["id"], prim)
        label = f"{job['label']} {prim}"
        if self.tty:
            bar = self._bars.get(key)
            if bar is None:
                from tqdm import tqdm

                pos = self._free.pop(0) if self._free else len(self._bars) + 1
                bar = tqdm(total=total, desc=label, unit="frame", file=self.stream,
                           position=pos, leave=False, dynamic_ncols=True)
                bar.slot = pos
                self._bars[key] = bar
            bar.total = total
            bar.n = done
            bar.refresh()
        else:
            line = self._lines.setdefault(key, FrameProgress(label, self.stream))
            line(done, total)

    def retrying(self, job: dict, reason: str) -> None:
        self._say(f"retry {job['label']}: {reason}")

    def _close_bars(self, job_id: int) -> None:
        for key in [k for k in self._bars if k[0] == job_id]:
            bar = self._bars.pop(key)
            self._free.append(bar.slot)
            bar.close()
        for key in [k for k in self._lines if k[0] == job_id]:
            self._lines.pop(key)

    def finished(self, job: dict, result: dict) -> None:
        self.results[(job["kind"], job["id"])] = result
        if job["kind"] == "preview":
            if result.get("preview_status") == "failed":
                self._say(f"preview failed {job['label']}: {result.get('preview_message')}")
            return
        self._close_bars(job["id"])
        self.done += 1
        status = result.get("status")
        if status == "failed" or not self.quiet:
            text = f"{status} {job['label']} in {result.get('wall_s') or 0:.1f}s"
            if result.get("message"):
                text += f": {result['message']}"
            self._say(text + f" ({self.done}/{self.n_shots} shots done)")
        if self._overall is not None:
            self._overall.update(1)

    def close(self) -> None:
        for key in list(self._bars):
            self._bars.pop(key).close()
        if self._overall is not None:
            self._overall.close()
            self._overall = None
