"""The demo shot's character: a jelly bean with two soft ears, hopping and turning.

Everything here is plain numpy data, built by the project's own code (no pxr, no files):
``pipeline.usd_io`` writes it out as a UsdSkel character. The creature is a bean-shaped
body about 0.46 m tall with two long ears, on a three-joint skeleton ``root`` (on the
ground), ``root/body`` (hips) and ``root/body/head``. There are no ear joints: the ears
are flesh skinned to the head, so under Complementary Dynamics they lag, overshoot and
wobble after every sharp change of the head's motion.

The 48 frames at 24 fps: a hold, an anticipation crouch (frames 5-12), a launch and a
hop of 0.35 m forward with a 45 degree turn in the air (frames 13-21, at up to about
1.8 m/s), a hard landing (frame 21: the root stops dead), a squash and a quick recovery,
and a still hold from frame 28 to the end, where only the secondary motion moves.

Transform convention (UsdSkel's)
--------------------------------
All 4x4 matrices act on ROW vectors, ``p_world = [x, y, z, 1] @ M``: the 3x3 block is the
transpose of the usual column-vector rotation and the translation is in the last ROW
(``M[3, :3]``). A joint's world transform is its local transform times its parent's
world transform, ``world[j] = local[j] @ world[parent[j]]`` (the root's world transform
is its local one). Linear blend skinning of a rest point ``p`` is then
``sum_j w_j * [p, 1] @ inv(bind[j]) @ world[j]``; at frame 1 the world transforms equal
the bind transforms, so the skinned surface is the rest surface.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

__all__ = ["DemoCharacter", "build_demo_character", "compose_world_transforms"]

FPS = 24.0
FRAMES = (1, 48)
JOINT_NAMES = ("root", "root/body", "root/body/head")
PARENTS = (-1, 0, 1)
#: Joint positions at the bind pose, in meters (Y up, the creature faces +Z).
BODY_HEIGHT = 0.10
HEAD_HEIGHT = 0.24


@dataclass(frozen=True)
class DemoCharacter:
    """A skinned character as plain arrays (read-only), in meters, Y up.

    Attributes
    ----------
    name : str
        A prim-friendly name.
    points : (r, 3) float64
        Rest surface vertices, meters.
    face_vertex_counts : (f,) int32
        All 3: triangles.
    face_vertex_indices : (3 f,) int32
        Closed, consistently (outward) oriented triangle mesh.
    joint_names : tuple of str, (m,)
        UsdSkel joint paths: ``"root"``, ``"root/body"``, ``"root/body/head"``.
    parents : (m,) int64
        Parent joint index, -1 for the root.
    bind_transforms : (m, 4, 4) float64
        World-space bind matrices, row-vector convention (translation in the last row).
    rest_transforms : (m, 4, 4) float64
        Local rest matrices (UsdSkel ``restTransforms``), the same as frame 1.
    local_transforms : (F, m, 4, 4) float64
        Per-frame local joint transforms, row-vector convention, frames
        ``frames[0] .. frames[1]``.
    joint_indices : (r, k) int32
        Influences per vertex (UsdSkel ``primvars:skel:jointIndices``, elementSize k).
    joint_weights : (r, k) float64
        Smooth weights, nonnegative, each row sums to 1.
    frames : (int, int)
        First and last frame, inclusive.
    fps : float
        Frames per second.
    meters_per_unit : float
    up_axis : str
    """

    name: str
    points: np.ndarray
    face_vertex_counts: np.ndarray
    face_vertex_indices: np.ndarray
    joint_names: tuple[str, ...]
    parents: np.ndarray
    bind_transforms: np.ndarray
    rest_transforms: np.ndarray
    local_transforms: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray
    frames: tuple[int, int] = FRAMES
    fps: float = FPS
    meters_per_unit: float = 1.0
    up_axis: str = "Y"

    @property
    def faces(self) -> np.ndarray:
        """(f, 3) int32 triangles."""
        return self.face_vertex_indices.reshape(-1, 3)

    @property
    def times(self) -> np.ndarray:
        """(F,) float frame numbers (USD time codes) of ``local_transforms``."""
        return np.arange(self.frames[0], self.frames[1] + 1, dtype=np.float64)

    def world_transforms(self) -> np.ndarray:
        """(F, m, 4, 4) per-frame world joint transforms (row-vector convention)."""
        return compose_world_transforms(self.local_transforms, self.parents)


def compose_world_transforms(local: np.ndarray, parents) -> np.ndarray:
    """World transforms from local ones: ``world[j] = local[j] @ world[parents[j]]``.

    Parameters
    ----------
    local : (..., m, 4, 4) float
        Row-vector convention; parents must come before their children.
    parents : (m,) int
        -1 for roots.

    Returns
    -------
    world : (..., m, 4, 4) float
    """
    local = np.asarray(local, dtype=np.float64)
    world = np.empty_like(local)
    for j, p in enumerate(parents):
        world[..., j, :, :] = local[..., j, :, :] if p < 0 else local[..., j, :, :] @ world[..., p, :, :]
    return world


# --------------------------------------------------------------------------------------
# the surface
# --------------------------------------------------------------------------------------

# body: an ellipsoid (semi-axes, meters) with a flattened bottom and a belly
_SEMI_AXES = np.array([0.15, 0.165, 0.13])
_CENTRE = np.array([0.0, 0.165, 0.0])
# ears: directions on the parameter sphere, length, angular half-widths (width, thickness)
_EAR_DIRS = np.array([[-0.6, 0.8, 0.05], [0.6, 0.8, 0.05]])
_EAR_LENGTH = 0.17
_EAR_SIGMA = (0.26, 0.13)
_EAR_TILT = 0.35  # the ear axes lean from the body's normal this far towards the vertical
_EAR_DROOP = 1.2  # 1/m: outward droop of the tips, per squared extension
# vertex concentration around the ears on the parameter sphere
_WARP_RADIUS = 0.6
_WARP_SCALE = 0.4


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _concentrate(d: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Pull unit directions towards ``axis`` inside a cap, for finer ears.

    The angle to the axis maps as ``a -> a (s + (1 - s) smoothstep(a / a0))``: monotone,
    C1 at the cap's rim, the identity outside it; density rises by 1/s^2 at the axis.
    """
    c = np.clip(d @ axis, -1.0, 1.0)
    a = np.arccos(c)
    inside = a < _WARP_RADIUS
    t = a / _WARP_RADIUS
    a2 = a * (_WARP_SCALE + (1.0 - _WARP_SCALE) * _smoothstep(t))
    perp = d - c[:, None] * axis
    norm = np.linalg.norm(perp, axis=1, keepdims=True)
    u = np.divide(perp, norm, out=np.zeros_like(perp), where=norm > 1e-12)
    out = np.cos(a2)[:, None] * axis + np.sin(a2)[:, None] * u
    return np.where(inside[:, None], out, d)


def _ear_base_normal(axis: np.ndarray) -> np.ndarray:
    """Outward normal of the body ellipsoid where the parameter direction ``axis`` lands."""
    return _unit(axis / _SEMI_AXES)


def _surface() -> tuple[np.ndarray, np.ndarray]:
    sphere = trimesh.creation.icosphere(subdivisions=4)
    d = np.asarray(sphere.vertices, dtype=np.float64)
    faces = np.asarray(sphere.faces, dtype=np.int64)
    axes = _unit(_EAR_DIRS)
    for a in axes:
        d = _concentrate(d, a)

    # body: ellipsoid, bottom flattened (y scaled down smoothly below the equator),
    # a belly bulging forward below the middle
    y = d[:, 1]
    g = np.where(y < 0.0, y - 0.22 * y**3, y)
    p = _CENTRE + _SEMI_AXES * np.column_stack([d[:, 0], g, d[:, 2]])
    belly = 0.025 * np.exp(-(((y + 0.15) / 0.45) ** 2)) * np.clip(d[:, 2], 0.0, None) ** 2
    p[:, 2] += belly

    # ears: a bump over the body around each ear direction, pushed out along an axis
    # between the body's normal and the vertical; its angular profile is wide in the
    # ear's plane (x-y) and thin front to back (z), like a long flat ear
    up = np.array([0.0, 1.0, 0.0])
    for a in axes:
        t_thin = _unit(np.cross(a, up))  # ~ +-z
        t_wide = np.cross(t_thin, a)  # in the x-y plane, across the ear
        ca = d @ a
        u = np.arctan2(d @ t_wide, ca)
        v = np.arctan2(d @ t_thin, ca)
        r2 = (u / _EAR_SIGMA[0]) ** 2 + (v / _EAR_SIGMA[1]) ** 2
        h = np.where(ca > 0.0, np.exp(-r2), 0.0)  # 1 at the tip, fading to 0 on the body
        normal = _ear_base_normal(a)
        axis = _unit(normal + _EAR_TILT * (up - normal))
        ext = _EAR_LENGTH * h
        p += ext[:, None] * axis[None, :]
        # a slight droop of the tip outwards, quadratic in the extension
        p[:, 0] += np.sign(a[0]) * _EAR_DROOP * ext**2
    p[:, 1] -= p[:, 1].min()  # stand on the ground
    return p, faces


# --------------------------------------------------------------------------------------
# the skeleton and the weights
# --------------------------------------------------------------------------------------


def _weights(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Three influences per vertex: root (the feet), body, head (and the ears)."""
    y = points[:, 1]
    a = _smoothstep(y / 0.07)  # root -> body
    b = _smoothstep((y - 0.13) / 0.13)  # body -> head
    W = np.column_stack([1.0 - a, a * (1.0 - b), a * b])
    W /= W.sum(axis=1, keepdims=True)
    idx = np.tile(np.arange(3, dtype=np.int32), (len(points), 1))
    return idx, W


def _rot_x(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def _rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _row_matrix(R: np.ndarray, t) -> np.ndarray:
    """Row-vector 4x4 matrix of ``p -> R p + t`` (column-vector rotation R)."""
    M = np.eye(4)
    M[:3, :3] = R.T
    M[3, :3] = t
    return M


# --------------------------------------------------------------------------------------
# the animation
# --------------------------------------------------------------------------------------


def _ease(mode: str, s: np.ndarray) -> np.ndarray:
    if mode == "linear":  # constant speed: hard start and hard stop
        return s
    if mode == "ease":  # zero speed at both ends
        return s * s * (3.0 - 2.0 * s)
    if mode == "in":  # starts gently, arrives at full speed (a hard stop)
        return s * s
    if mode == "out":  # leaves at full speed (a hard start), settles gently
        return 1.0 - (1.0 - s) ** 2
    raise ValueError(mode)


def _curve(keys, frames: np.ndarray) -> np.ndarray:
    """Evaluate ``[(frame, value, mode_to_next), ...]``; constant before and after."""
    f = np.asarray(frames, dtype=np.float64)
    out = np.full(f.shape, float(keys[0][1]))
    for (f0, v0, mode), (f1, v1, _) in zip(keys[:-1], keys[1:]):
        seg = (f >= f0) & (f <= f1)
        s = (f[seg] - f0) / (f1 - f0)
        out[seg] = v0 + (v1 - v0) * _ease(mode, s)
    out[f > keys[-1][0]] = keys[-1][1]
    return out


def _hop_arc(frames, f0, f1, height):
    s = np.clip((np.asarray(frames, float) - f0) / (f1 - f0), 0.0, 1.0)
    return 4.0 * height * s * (1.0 - s)


def _animation(frames: np.ndarray) -> np.ndarray:
    """(F, 3, 4, 4) local joint transforms of the hop."""
    deg = np.pi / 180.0
    # root: the hop, frames 13 to 21, with a turn; a dead stop on landing
    tz = _curve([(1, 0, "linear"), (13, 0.0, "linear"), (21, 0.35, "linear")], frames)
    ty = _hop_arc(frames, 13, 21, 0.12)
    yaw = _curve([(1, 0, "linear"), (13, 0.0, "linear"), (21, 45 * deg, "linear")], frames)
    # body: crouch (down, lean forward), launch (up, lean back), landing squash, recovery
    dy = _curve(
        [(1, 0, "linear"), (5, 0.0, "ease"), (12, -0.035, "linear"), (14, 0.02, "linear"),
         (21, 0.02, "linear"), (23, -0.03, "out"), (28, 0.0, "linear")],
        frames,
    )
    pitch = _curve(
        [(1, 0, "linear"), (5, 0.0, "ease"), (12, 14 * deg, "linear"), (14, -10 * deg, "ease"),
         (19, -4 * deg, "in"), (21, 0.0, "linear"), (23, 16 * deg, "out"), (28, 0.0, "linear")],
        frames,
    )
    # head: counter-rotations with a small lag, and a snap on landing
    hpitch = _curve(
        [(1, 0, "linear"), (5, 0.0, "ease"), (12, -12 * deg, "linear"), (14, 10 * deg, "ease"),
         (20, -6 * deg, "in"), (21, -6 * deg, "linear"), (23, 14 * deg, "out"),
         (28, 0.0, "linear")],
        frames,
    )
    hroll = _curve(
        [(1, 0, "linear"), (13, 0.0, "linear"), (17, 10 * deg, "in"), (21, -6 * deg, "linear"),
         (24, 0.0, "out"), (28, 0.0, "linear")],
        frames,
    )
    F = len(frames)
    L = np.empty((F, 3, 4, 4))
    for i in range(F):
        L[i, 0] = _row_matrix(_rot_y(yaw[i]), [0.0, ty[i], tz[i]])
        L[i, 1] = _row_matrix(_rot_x(pitch[i]), [0.0, BODY_HEIGHT + dy[i], 0.0])
        L[i, 2] = _row_matrix(_rot_x(hpitch[i]) @ _rot_z(hroll[i]),
                              [0.0, HEAD_HEIGHT - BODY_HEIGHT, 0.0])
    return L


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def build_demo_character() -> DemoCharacter:
    """Build the demo character: surface, skeleton, weights and its 48-frame hop.

    Returns
    -------
    DemoCharacter
        About 2.6k vertices, 5.1k triangles, 3 joints, frames 1 to 48 at 24 fps.
    """
    points, faces = _surface()
    idx, W = _weights(points)
    frames = np.arange(FRAMES[0], FRAMES[1] + 1)
    local = _animation(frames)
    parents = np.array(PARENTS, dtype=np.int64)
    rest = local[0].copy()
    bind = compose_world_transforms(rest, parents)
    return DemoCharacter(
        name="blob",
        points=_frozen(points),
        face_vertex_counts=_frozen(np.full(len(faces), 3, dtype=np.int32)),
        face_vertex_indices=_frozen(faces.astype(np.int32).ravel()),
        joint_names=JOINT_NAMES,
        parents=_frozen(parents),
        bind_transforms=_frozen(bind),
        rest_transforms=_frozen(rest),
        local_transforms=_frozen(local),
        joint_indices=_frozen(idx),
        joint_weights=_frozen(W),
        frames=FRAMES,
        fps=FPS,
    )
