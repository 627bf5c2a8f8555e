"""Progress: tqdm bars on a terminal, plain timestamped lines (no carriage returns) in a
log, for one shot's frames and for a batch."""

from __future__ import annotations

import io
import re

from pipeline.batch.progress import BatchProgress
from pipeline.progress import FrameProgress

STAMP = re.compile(r"^\d{4}-\d\d-\d\d \d\d:\d\d:\d\d ")


class Terminal(io.StringIO):
    def isatty(self):
        return True


def _batch(stream):
    p = BatchProgress(2, stream=stream)
    job = {"kind": "shot", "id": 0, "label": "seq/sh010.yaml"}
    p.started(job, 1)
    for d in range(1, 11):
        p.frames(job, "/Root/Body", d, 10)
    p.retrying(job, "the worker was killed by SIGKILL")
    p.finished(job, {"status": "ok", "wall_s": 1.5, "message": ""})
    p.close()
    return stream.getvalue()


def test_log_lines_are_timestamped_and_every_tenth_of_the_way():
    out = io.StringIO()
    progress = FrameProgress("/Root/Body", out)
    for d in range(1, 101):
        progress(d, 100)
    lines = out.getvalue().splitlines()
    assert len(lines) == 11 and "\r" not in out.getvalue()  # the first, then every 10%
    assert all(STAMP.match(line) for line in lines)
    assert lines[-1].split(" ", 2)[2].startswith("/Root/Body 100/100 frames")


def test_batch_log_lines():
    text = _batch(io.StringIO())
    assert "\r" not in text
    lines = text.splitlines()
    assert all(STAMP.match(line) for line in lines)
    assert any("start seq/sh010.yaml" in line for line in lines)
    assert any("/Root/Body 10/10 frames" in line for line in lines)
    assert any("retry seq/sh010.yaml: the worker was killed" in line for line in lines)
    assert lines[-1].endswith("ok seq/sh010.yaml in 1.5s (1/2 shots done)")


def test_bars_on_a_terminal():
    text = _batch(Terminal())
    assert "shots:" in text and "seq/sh010.yaml /Root/Body" in text and "\r" in text
    out = Terminal()
    progress = FrameProgress("/Root/Body", out)
    for d in range(1, 6):
        progress(d, 5)
    assert "5/5" in out.getvalue() and "\r" in out.getvalue()
