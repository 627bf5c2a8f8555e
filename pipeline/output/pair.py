"""Publishing a cache and its report together, so that a report always describes the
cache beside it.

Both are written to temporary files beside their final paths first (the USD writer and
the report writer hand theirs over instead of renaming them), the report gets the sha256
of the cache's bytes (``cache_sha256``), and :meth:`OutputPair.commit` then, with SIGTERM
and SIGINT held back, removes the previous report, renames the cache and renames the
report. An interruption before the commit leaves the previous pair as it was and no
temporary file; a SIGKILL inside the commit can at worst leave the new cache without a
report (never beside a report of another cache), which the next run sees as not up to
date. Temporaries that a killed run of this tool left beside the output are removed when
the next run starts (:meth:`OutputPair.clean_stale`). A file system error (a full disk)
while staging or publishing is an :class:`pipeline.errors.InputError` (exit code 2)
naming the file and the error in one line; the previous pair stays as it was.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path

from ..errors import InputError
from ..files.atomic import os_error_text, publish, stale_temporaries, staged_path, write_staged
from ..files.digest import file_sha256
from .report import report_path
from .signals import deferred_signals

__all__ = ["OutputPair"]

log = logging.getLogger(__name__)


class OutputPair:
    """A shot's cache and its report on their way into place.

    Parameters
    ----------
    output : path
        The cache; the report is :func:`pipeline.output.report.report_path` of it.
    """

    def __init__(self, output):
        self.output = Path(output)
        self.report = report_path(self.output)
        self.cache_sha256 = None
        self._cache_tmp = None
        self._report_tmp = None
        self.committed = False

    def clean_stale(self) -> list:
        """Remove temporaries of this output and report whose writer is gone (a killed
        run on this host: :func:`pipeline.files.atomic.stale_temporaries`); a live run's
        temporaries, and another host's, are left alone. Returns the paths removed."""
        removed = []
        for p in stale_temporaries(self.output) + stale_temporaries(self.report):
            if p in (self._cache_tmp, self._report_tmp):
                continue
            try:
                p.unlink()
                removed.append(p)
            except OSError:
                pass
        if removed:
            log.info("removed %d stale temporary file(s) beside %s", len(removed), self.output)
        return removed

    def stage_cache(self, tmp, out) -> None:
        """Take over a finished temporary cache (the ``publish`` hook of the USD writers)."""
        if Path(out).resolve() != self.output.resolve():
            raise ValueError(f"OutputPair for {self.output} was given {out}")
        self._cache_tmp = Path(tmp)
        self.cache_sha256 = file_sha256(tmp)

    def stage_report(self, data: dict) -> dict:
        """Write the report (with ``cache_sha256``) to a temporary file; returns the data."""
        if self._cache_tmp is None:
            raise RuntimeError("the cache must be staged before its report")
        data = dict(data)
        data["cache_sha256"] = self.cache_sha256
        text = json.dumps(data, indent=1, allow_nan=False) + "\n"
        try:
            tmp = staged_path(self.report)
            write_staged(tmp, text.encode("utf-8"))
        except OSError as exc:
            raise InputError(f"cannot write the report ({os_error_text(exc)}); the previous "
                             "cache and report are kept", path=self.report) from None
        self._report_tmp = tmp
        return data

    def commit(self) -> None:
        """Put the cache and its report in place together (signals held back)."""
        if self._cache_tmp is None or self._report_tmp is None:
            raise RuntimeError("commit needs both the cache and its report staged")
        with deferred_signals():
            try:
                self.report.unlink(missing_ok=True)
                publish(self._cache_tmp, self.output)
                self._cache_tmp = None
                publish(self._report_tmp, self.report)
                self._report_tmp = None
            except OSError as exc:
                raise InputError(f"cannot put the output in place ({os_error_text(exc)})",
                                 path=self.output if self._cache_tmp else self.report) \
                    from None
            self.committed = True

    def abort(self) -> None:
        """Remove whatever was staged; the previous cache and report stay as they were."""
        for tmp in (self._cache_tmp, self._report_tmp):
            if tmp is not None:
                tmp.unlink(missing_ok=True)
        self._cache_tmp = self._report_tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if not self.committed:
            self.abort()
        return False
