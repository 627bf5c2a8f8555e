"""A local worker process: ``python -m pipeline.batch.worker`` runs one job.

The supervisor (:mod:`pipeline.batch.local`) starts it with the BLAS thread settings in
its environment, writes the job (JSON) to its stdin and closes it, sends its stderr to
the shot's log file, and reads its stdout: one JSON object a line,

    {"event": "ready", "pid": 1234, "import_s": 0.61}
    {"event": "frames", "id": 3, "prim": "/Root/Body", "done": 24, "total": 48}
    {"event": "result", "id": 3, "result": {...summary entry...}}

A worker that ends without a result line died (SIGKILL, out of memory, SIGTERM: exit
code 143 after a log line); the supervisor runs its job again, and the shot resumes from
its checkpoint.
"""

from __future__ import annotations

import time

_T0 = time.perf_counter()

import json  # noqa: E402
import sys  # noqa: E402

import pipeline  # noqa: E402,F401  (first: the BLAS threads before numpy)

__all__ = ["main"]


def _emit(event: dict) -> None:
    sys.stdout.write(json.dumps(event, default=str) + "\n")
    sys.stdout.flush()


def main() -> int:
    from pipeline.output.signals import EXIT_TERMINATED, Terminated, sigterm_raises

    from .job import run_preview_job, run_shot_job

    job = json.loads(sys.stdin.read())
    attempt = int(job.get("attempt", 1))
    if job["kind"] == "shot":
        import pipeline.shot.run  # noqa: F401  (the imports are part of the fixed cost "ready" says)
    _emit({"event": "ready", "pid": __import__("os").getpid(),
           "import_s": round(time.perf_counter() - _T0, 3)})
    with sigterm_raises():
        try:
            if job["kind"] == "preview":
                result = run_preview_job(job, _emit)
            else:
                result = run_shot_job(job, _emit, attempt=attempt)
        except Terminated:
            return EXIT_TERMINATED
        except KeyboardInterrupt:
            return 130
    _emit({"event": "result", "id": job["id"], "kind": job["kind"], "result": result})
    return 0


if __name__ == "__main__":
    sys.exit(main())
