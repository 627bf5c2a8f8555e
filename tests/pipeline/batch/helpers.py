"""Small real shots for the batch tests: the demo character on a coarse voxel sim mesh."""

from __future__ import annotations

import hashlib
from pathlib import Path

import yaml

#: the demo's mesh prim (pipeline.demo.shot.build_demo_cache)
PRIM = "/Demo/blob"


def demo_cache(folder: Path) -> Path:
    """The demo's animated UsdSkel cache (48 frames) in ``folder``."""
    from pipeline.demo.shot import build_demo_cache

    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "anim.usdc"
    assert build_demo_cache(path) == PRIM
    return path


def write_yaml(path: Path, data: dict) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def shot_data(cache: Path, output: str, frames=(1, 6), resolution: int = 4, **extra) -> dict:
    return {"input": str(cache), "output": output, "frames": list(frames),
            "characters": [{"prim": PRIM, "sim_mesh": {"type": "voxel",
                                                       "resolution": resolution}}]} | extra


def sha(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def temporaries(folder: Path) -> list:
    """Temporary files this tool writes (``.NAME.XXXX.tmp...``), anywhere under folder."""
    return sorted(str(p) for p in Path(folder).rglob(".*.tmp*"))


def worker_pid(log: Path) -> int | None:
    """The pid of the last attempt that the shot's log names."""
    pids = [int(line.rsplit("pid ", 1)[1].rstrip(")\n")) for line in
            Path(log).read_text().splitlines() if "=== " in line and "(pid " in line] \
        if Path(log).exists() else []
    return pids[-1] if pids else None
