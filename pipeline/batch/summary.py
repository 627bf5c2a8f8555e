"""The batch's summary: ``<stem>.summary.json`` beside the batch file and a table.

::

    {"batch": "/abs/night.yaml", "backend": "local", "workers": 2, "started": "...",
     "wall_s": 812.4, "counts": {"ok": 11, "failed": 1, "skipped": 4},
     "shots": [{"shot": "/abs/seq020/sh010.yaml", "status": "ok" | "failed" | "skipped",
                "output": "/abs/out/sh010.usdc", "frames": [1.0, 48.0], "wall_s": 61.2,
                "message": "", "ms_per_frame": 1275.0, "log": "...", "attempts": 1,
                "preview": "/abs/out/sh010.usdc.contact.png", ...}, ...]}

The shots are in the order the batch file lists them.
"""

from __future__ import annotations

from pathlib import Path

from pipeline.files.atomic import write_json_atomic

__all__ = ["summary_path", "counts", "write_summary", "summary_table", "STATUSES"]

#: the statuses a shot can end with
STATUSES = ("ok", "failed", "skipped")


def summary_path(batch_path) -> Path:
    """``night.yaml`` -> ``night.summary.json`` beside it."""
    p = Path(batch_path)
    return p.with_name(p.stem + ".summary.json")


def counts(entries: list) -> dict:
    return {s: sum(1 for e in entries if e["status"] == s) for s in STATUSES}


def write_summary(path, data: dict) -> Path:
    """Write the summary atomically; returns its path."""
    write_json_atomic(path, data)
    return Path(path)


def _frames(e: dict) -> str:
    f = e.get("frames")
    return f"{f[0]:g}-{f[1]:g}" if isinstance(f, list) and len(f) == 2 else "-"


def _short(text: str, width: int) -> str:
    text = " ".join(str(text or "").split())
    return text if len(text) <= width else text[:width - 3] + "..."


def _failures(entries: list, labels: dict) -> list[str]:
    """Each failed shot (or preview) with its whole message and its log."""
    out = []
    for e in entries:
        label = labels.get(e["shot"], e["shot"])
        why = []
        if e["status"] == "failed":
            why.append(("failed", e.get("message") or "(no message)"))
        if e.get("preview_status") == "failed":
            why.append(("preview failed", e.get("preview_message") or "(no message)"))
        for what, msg in why:
            out.append(f"{what} {label}: {msg}")
            if e.get("log"):
                out.append(f"  log: {e['log']}")
    return out


def summary_table(entries: list, labels: dict | None = None, message_width: int = 70) -> str:
    """The summary as a fixed-width table (shot, status, frames, wall time, ms per frame,
    output, message, cut to `message_width`), a count line under it, then every failure
    with its whole message and its log."""
    labels = labels or {}
    rows = [("shot", "status", "frames", "wall s", "ms/frame", "output", "message")]
    for e in entries:
        msg = e.get("message") or ""
        if msg.startswith(f"{e['shot']}: "):   # the shot column names the file already
            msg = msg[len(e["shot"]) + 2:]
        if e.get("preview_status") == "failed":
            msg = (msg + "; " if msg else "") + f"preview failed: {e.get('preview_message')}"
        ms = e.get("ms_per_frame")
        rows.append((labels.get(e["shot"], e["shot"]), e["status"], _frames(e),
                     f"{e.get('wall_s') or 0:.1f}", f"{ms:.0f}" if ms is not None else "-",
                     Path(e["output"]).name if e.get("output") else "-",
                     _short(msg, message_width)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    lines = ["  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip() for r in rows]
    lines.insert(1, "  ".join("-" * w for w in widths))
    c = counts(entries)
    lines.append(f"{len(entries)} shot(s): {c['ok']} ok, {c['failed']} failed, "
                 f"{c['skipped']} skipped")
    return "\n".join(lines + _failures(entries, labels))
