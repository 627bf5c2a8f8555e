"""The demo shot's character: a jelly bean with two soft ears, hopping and turning.

Everything here is plain numpy data, built by the project's own code (no pxr, no files):
``pipeline.usd`` writes it out as a UsdSkel character. The creature is a bean-shaped
body with two long drooping ears, about 0.43 m tall, on a three-joint skeleton ``root``
(on the ground), ``root/body`` (hips) and ``root/body/head``. There are no ear joints:
the ears are flesh skinned to the head, so under Complementary Dynamics they lag,
overshoot and wobble after every sharp change of the head's motion.

The 48 frames at 24 fps: a hold, an anticipation crouch (frames 5-12), a launch and a hop
of 0.35 m forward with a 45 degree turn in the air (frames 13-21; the joints reach about
2 m/s), a hard landing (frame 21: the root stops dead), a squash and a quick recovery, and
a still hold from frame 28 to the end, where only the secondary motion moves.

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
        world[..., j, :, :] = local[..., j, :, :]
        if p >= 0:
            world[..., j, :, :] = local[..., j, :, :] @ world[..., p, :, :]
    return world


# --------------------------------------------------------------------------------------
# the surface
# --------------------------------------------------------------------------------------

# body: an ellipsoid (semi-axes, meters) with a flattened bottom and a belly
_SEMI_AXES = np.array([0.15, 0.165, 0.13])
_CENTRE = np.array([0.0, 0.165, 0.0])
# ears: where they sit on the body (directions from the body's centre), the hole cut for
# each (angle around that direction), their length, cross-section semi-axes (wide across
# the ear, thin front to back), rings along them and vertices around each ring
_EAR_DIRS = np.array([[-0.45, 0.87, -0.05], [0.45, 0.87, -0.05]])
_EAR_HOLE = 0.27
_EAR_LENGTH = 0.21
_EAR_SECTION = (0.028, 0.016)
_EAR_RINGS = 14
_EAR_AROUND = 14
_EAR_SPLAY = 0.45  # radians from the vertical, outwards, at the root
_EAR_BACK = 0.12  # radians from the vertical, backwards (-Z), at the root
_EAR_DROOP = 0.07  # meters the tip bends outwards and down, beyond the straight line


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _body(d: np.ndarray) -> np.ndarray:
    """Body surface points of unit directions d (r, 3): a bean, bottom at y = 0."""
    y = d[:, 1]
    g = np.where(y < 0.0, y - 0.22 * y**3, y)  # flatter bottom, monotone in y
    p = _CENTRE + _SEMI_AXES * np.column_stack([d[:, 0], g, d[:, 2]])
    p[:, 2] += 0.025 * np.exp(-(((y + 0.15) / 0.45) ** 2)) * np.clip(d[:, 2], 0.0, None) ** 2
    p[:, 1] -= _CENTRE[1] - _SEMI_AXES[1] * 0.78  # y(-1) = -0.78 * semi-axis: stand on y = 0
    return p


def _boundary_loop(faces: np.ndarray) -> np.ndarray:
    """The boundary of a disk-like patch of faces as one loop, in the faces' edge direction."""
    e = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = e[:, 0] * (faces.max() + 1) + e[:, 1]
    rkey = e[:, 1] * (faces.max() + 1) + e[:, 0]
    border = e[~np.isin(key, rkey)]
    nxt = dict(zip(border[:, 0].tolist(), border[:, 1].tolist()))
    start = int(border[0, 0])
    loop = [start]
    while nxt[loop[-1]] != start:
        loop.append(nxt[loop[-1]])
        if len(loop) > len(border):
            raise RuntimeError("boundary is not a simple loop")
    if len(loop) != len(border):
        raise RuntimeError("more than one boundary loop")
    return np.array(loop)


def _ear(root_centre: np.ndarray, side: float):
    """Ring vertices (K, N, 3), the tip vertex (3,) and the root frame of one ear.

    The centre line leaves the root splayed outwards and tilted back, then bends further
    out and down (a quadratic droop); the rings are ellipses in planes normal to it,
    flared at the root and rounded at the tip.
    """
    up = np.array([0.0, 1.0, 0.0])
    out = np.array([side, 0.0, 0.0])
    back = np.array([0.0, 0.0, -1.0])
    n = _unit(np.cos(_EAR_SPLAY) * up + np.sin(_EAR_SPLAY) * out
              + np.sin(_EAR_BACK) * back)
    droop = _unit(out - 0.6 * up)
    s = np.linspace(0.0, 1.0, _EAR_RINGS + 1)[:-1]
    s = 1.0 - (1.0 - s) ** 1.15  # rings slightly closer towards the tip
    centre = root_centre + _EAR_LENGTH * s[:, None] * n + _EAR_DROOP * (s**2)[:, None] * droop
    tangent = _unit(_EAR_LENGTH * n + 2.0 * _EAR_DROOP * s[:, None] * droop)
    wide0 = _unit(np.cross(np.array([0.0, 0.0, 1.0]), n))  # across the ear, in x-y
    wide = _unit(wide0 - (tangent @ wide0)[:, None] * tangent)
    thin = np.cross(tangent, wide)
    flare = 1.0 + 0.45 * np.clip(1.0 - s / 0.3, 0.0, None) ** 2
    tip = np.sqrt(np.clip(1.0 - ((s - 0.72) / 0.28).clip(0.0, None) ** 2, 0.0, None))
    rho = flare * np.maximum(tip, 0.0)
    phi = 2.0 * np.pi * np.arange(_EAR_AROUND) / _EAR_AROUND
    ring = (
        centre[:, None, :]
        + (rho[:, None, None] * _EAR_SECTION[0] * np.cos(phi)[None, :, None]) * wide[:, None, :]
        + (rho[:, None, None] * _EAR_SECTION[1] * np.sin(phi)[None, :, None]) * thin[:, None, :]
    )
    tip_vertex = root_centre + _EAR_LENGTH * n + _EAR_DROOP * droop
    return ring, tip_vertex, (wide[0], thin[0])


def _zip(lower: np.ndarray, lower_phi: np.ndarray, upper: np.ndarray) -> list:
    """Triangles joining two closed loops, both ordered by increasing angle.

    lower : (M,) vertex ids with angles lower_phi (M,); upper : (N,) ids evenly spaced in
    angle from 0. Outward when the loops run anticlockwise seen from beyond ``upper``.
    """
    M, N = len(lower), len(upper)
    lphi = np.mod(lower_phi, 2.0 * np.pi)
    start = int(np.argmin(lphi))
    lower = np.roll(lower, -start)
    lphi = np.roll(lphi, -start)
    lphi = np.concatenate([lphi, [lphi[0] + 2.0 * np.pi]])
    uphi = 2.0 * np.pi * np.arange(N + 1) / N
    tris = []
    i = j = 0
    while i < M or j < N:
        if j == N or (i < M and lphi[i + 1] <= uphi[j + 1]):
            tris.append((lower[i], lower[(i + 1) % M], upper[j % N]))
            i += 1
        else:
            tris.append((lower[i % M], upper[(j + 1) % N], upper[j]))
            j += 1
    return tris


def _surface() -> tuple[np.ndarray, np.ndarray]:
    """The closed, outward-oriented surface: the bean with an ear tube on each hole."""
    sphere = trimesh.creation.icosphere(subdivisions=4)
    d = np.asarray(sphere.vertices, dtype=np.float64)
    faces = np.asarray(sphere.faces, dtype=np.int64)
    points = [_body(d)]
    count = len(d)
    new_faces = []
    for a in _unit(_EAR_DIRS):
        cut = np.any(d[faces] @ a > np.cos(_EAR_HOLE), axis=1)
        hole = faces[cut]
        faces = faces[~cut]
        loop = _boundary_loop(hole)[::-1]  # the hole's own border, reversed: anticlockwise
        rim = points[0][loop]
        centre = rim.mean(axis=0)
        ring, tip, (w, t) = _ear(centre, np.sign(a[0]))
        q = rim - centre
        phi = np.arctan2((q @ t) / _EAR_SECTION[1], (q @ w) / _EAR_SECTION[0])
        if np.sum(np.diff(np.unwrap(phi))) < 0:  # make sure the rim runs anticlockwise
            loop, phi = loop[::-1], phi[::-1]
        K, N = ring.shape[:2]
        ids = count + np.arange(K * N).reshape(K, N)
        tip_id = count + K * N
        points += [ring.reshape(-1, 3), tip[None]]
        count += K * N + 1
        tris = _zip(loop, phi, ids[0])
        for k in range(K - 1):
            A, B = ids[k], np.roll(ids[k], -1)
            C, D = np.roll(ids[k + 1], -1), ids[k + 1]
            tris += list(zip(A, B, C)) + list(zip(A, C, D))
        tris += list(zip(ids[-1], np.roll(ids[-1], -1), np.full(N, tip_id)))
        new_faces.append(np.array(tris, dtype=np.int64))
    faces = np.concatenate([faces] + new_faces)
    P = np.concatenate(points)
    P[:, 1] -= P[:, 1].min()  # stand on the ground
    used = np.zeros(len(P), dtype=bool)
    used[faces.ravel()] = True
    remap = np.cumsum(used) - 1
    return P[used], remap[faces]


# --------------------------------------------------------------------------------------
# the skeleton and the weights
# --------------------------------------------------------------------------------------


def _weights(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Three influences per vertex: root (the feet), body, head (and the ears)."""
    y = points[:, 1]
    a = _smoothstep(y / 0.12)  # root -> body
    b = _smoothstep((y - 0.12) / 0.17)  # body -> head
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
        [(1, 0, "linear"), (5, 0.0, "ease"), (12, -0.025, "linear"), (14, 0.02, "linear"),
         (21, 0.02, "linear"), (23, -0.025, "out"), (28, 0.0, "linear")],
        frames,
    )
    pitch = _curve(
        [(1, 0, "linear"), (5, 0.0, "ease"), (12, 8 * deg, "linear"), (14, -10 * deg, "ease"),
         (19, -4 * deg, "in"), (21, 0.0, "linear"), (23, 9 * deg, "out"), (28, 0.0, "linear")],
        frames,
    )
    # head: counter-rotations with a small lag, and a snap on landing
    hpitch = _curve(
        [(1, 0, "linear"), (5, 0.0, "ease"), (12, -14 * deg, "linear"), (14, 10 * deg, "ease"),
         (20, -6 * deg, "in"), (21, -6 * deg, "linear"), (23, 16 * deg, "out"),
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
