"""``secondary demo``: build the bundled demo shot from code and run it.

The demo character (:mod:`pipeline.demo`: a soft blob with floppy ears on a three-joint
skeleton, hopping and stopping hard) is written as a UsdSkel cache next to the shot
config ``shots/demo.yaml``, then the shot runs like any other.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from .config import load_shot
from .demo import build_demo_character
from .run import run_shot
from .usd import JointAnimation, SkelAsset, write_skel_asset

__all__ = ["DEMO_SHOT", "build_demo_cache", "demo_asset", "run_demo"]

#: the demo's shot config, in the repository (its input path is relative to it)
DEMO_SHOT = Path(__file__).resolve().parents[1] / "shots" / "demo.yaml"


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
