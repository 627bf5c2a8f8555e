"""``secondary demo``: build the bundled demo shot from code and run it.

The demo character (:mod:`pipeline.demo.character`: a soft blob with floppy ears on a three-joint
skeleton, hopping and stopping hard) is written as a UsdSkel cache next to the shot
config ``shots/demo.yaml``, then the shot runs like any other.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from ..config.shot import load_shot
from .character import build_demo_character
from ..shot.run import run_shot
from ..usd import JointAnimation, SkelAsset, write_skel_asset

__all__ = ["DEMO_SHOT", "build_demo_cache", "build_teleported_demo_cache", "demo_asset",
           "run_demo"]

#: the demo's shot config, in the repository (its input path is relative to it)
DEMO_SHOT = Path(__file__).resolve().parents[2] / "shots" / "demo.yaml"


def demo_asset(**over) -> SkelAsset:
    """The demo character's :class:`SkelAsset`, with ``over`` replacing its fields (tests
    and benchmarks change its animation, units or rate)."""
    c = build_demo_character()
    animation = JointAnimation(local_transforms=c.local_transforms,
                               frames=list(range(c.frames[0], c.frames[1] + 1)))
    asset = SkelAsset(
        points=c.points, face_vertex_counts=c.face_vertex_counts,
        face_vertex_indices=c.face_vertex_indices, joints=c.joint_names,
        bind_transforms=c.bind_transforms, rest_transforms=c.rest_transforms,
        joint_indices=c.joint_indices, joint_weights=c.joint_weights, animation=animation,
        time_codes_per_second=c.fps, meters_per_unit=c.meters_per_unit, up_axis=c.up_axis,
        root_path="/Demo", mesh_name=c.name)
    return replace(asset, **over)


def build_demo_cache(path) -> str:
    """Write the demo character's animated UsdSkel cache to ``path``; returns the mesh prim."""
    return write_skel_asset(path, demo_asset())


def build_teleported_demo_cache(path, frames: int = 12, at: int = 6) -> str:
    """Write the demo character's first ``frames`` frames to ``path``, its root joint
    jumping by 10 body sizes (along x) from frame ``at`` on: a rig cut, for the tests and
    benchmarks of the solver's restart. Returns the mesh prim."""
    import numpy as np

    c = build_demo_character()
    local = np.array(c.local_transforms[:frames], dtype=float)
    size = float(np.linalg.norm(np.ptp(np.asarray(c.points), axis=0)))
    local[at - 1:, 0, 3, 0] += 10.0 * size  # the root's translation (row-vector matrices)
    return write_skel_asset(path, demo_asset(animation=JointAnimation(
        local_transforms=local, frames=list(range(1, frames + 1)))))


def run_demo(out_dir: Path, progress_factory=None, shot_path: Path = DEMO_SHOT) -> dict:
    """Build the demo's animated cache under ``out_dir`` and run the demo shot there.

    The cache is rebuilt every time (it takes a fraction of a second), so it always
    matches the code; nothing is written into the source tree.
    """
    out_dir = Path(out_dir).resolve()
    shot = load_shot(shot_path)
    cache = out_dir / shot.input.name
    build_demo_cache(cache)
    shot = replace(shot, input=cache, output=out_dir / shot.output.name)
    return run_shot(shot, progress_factory=progress_factory)
