"""Skeletons: joint hierarchies, forward kinematics and skinning transforms.

Two flavours:

- Joint hierarchies (UsdSkel style): ``parents (m,)`` with ``-1`` for roots and local
  4x4 joint transforms; :func:`forward_kinematics` composes them into world transforms,
  and :meth:`Skeleton.skinning_transforms` gives ``world @ inv(bind)`` as the 3x4 affine
  matrices that LBS (:mod:`rigs.lbs`) takes.
- libigl-style bones (reference scenes): joint positions ``C``, directed bone edges
  ``BE`` and per-bone relative rotations and translations;
  :func:`bone_forward_kinematics` is exactly ``igl::forward_kinematics``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "joint_depths",
    "forward_kinematics",
    "Skeleton",
    "directed_edge_parents",
    "bone_forward_kinematics",
]

#: a bind transform whose linear part has |det| below this cannot be inverted (units^3)
SINGULAR_BIND_DET = 1e-12


def joint_depths(parents) -> np.ndarray:
    """Depth of every joint in its tree (roots have depth 0).

    Parameters
    ----------
    parents : (m,) int
        Parent index of each joint, ``-1`` for a root.

    Returns
    -------
    depth : (m,) int

    Raises
    ------
    ValueError
        A parent index out of range, or a cycle.
    """
    parents = np.asarray(parents)
    if parents.ndim != 1 or not np.issubdtype(parents.dtype, np.integer):
        raise ValueError(f"parents must be a 1-D integer array, got {parents.dtype} {parents.shape}")
    m = parents.shape[0]
    bad = np.flatnonzero((parents < -1) | (parents >= m))
    if bad.size:
        raise ValueError(
            f"parents has {bad.size} indices outside [-1, {m}): joints {bad[:5].tolist()}"
        )
    depth = np.full(m, -1, dtype=int)
    depth[parents < 0] = 0
    for _ in range(m):
        todo = depth < 0
        if not todo.any():
            break
        ready = todo & (depth[np.where(parents >= 0, parents, 0)] >= 0) & (parents >= 0)
        if not ready.any():
            break
        depth[ready] = depth[parents[ready]] + 1
    if np.any(depth < 0):
        cyc = np.flatnonzero(depth < 0)
        raise ValueError(f"parents has a cycle through joints {cyc[:5].tolist()}")
    return depth


def forward_kinematics(parents, local) -> np.ndarray:
    """Compose local joint transforms into world transforms.

    ``world[j] = world[parents[j]] @ local[j]`` (``local[j]`` for a root), vectorised
    over the joints at each depth of the tree.

    Parameters
    ----------
    parents : (m,) int
        Parent of each joint, ``-1`` for roots; any order (parents need not come first).
    local : (m, 4, 4) float or (frames, m, 4, 4) float
        Joint transforms relative to the parent.

    Returns
    -------
    world : same shape as ``local``
    """
    parents = np.asarray(parents)
    local = np.asarray(local, dtype=float)
    m = parents.shape[0] if parents.ndim == 1 else -1
    if local.ndim < 3 or local.shape[-3:] != (m, 4, 4):
        raise ValueError(f"local must be (..., {m}, 4, 4) to match parents, got {local.shape}")
    depth = joint_depths(parents)
    world = np.empty_like(local)
    for d in range(depth.max() + 1 if m else 0):
        idx = np.flatnonzero(depth == d)
        if d == 0:
            world[..., idx, :, :] = local[..., idx, :, :]
        else:
            world[..., idx, :, :] = world[..., parents[idx], :, :] @ local[..., idx, :, :]
    return world


@dataclass(frozen=True, eq=False)
class Skeleton:
    """A joint hierarchy with its bind pose.

    Parameters
    ----------
    parents : (m,) int
        Parent of each joint, ``-1`` for roots.
    names : tuple of str
        Joint names, ``m`` of them.
    bind : (m, 4, 4) float
        World-space rest (bind) transforms of the joints.
    """

    parents: np.ndarray
    names: tuple
    bind: np.ndarray

    def __post_init__(self):
        parents = np.asarray(self.parents, dtype=int)
        joint_depths(parents)
        m = parents.shape[0]
        names = tuple(str(s) for s in self.names)
        if len(names) != m:
            raise ValueError(f"Skeleton has {m} parents but {len(names)} names")
        bind = np.asarray(self.bind, dtype=float)
        if bind.shape != (m, 4, 4):
            raise ValueError(f"bind must be ({m}, 4, 4), got {bind.shape}")
        if not np.all(np.isfinite(bind)):
            raise ValueError("bind transforms have non-finite values")
        dets = np.linalg.det(bind[:, :3, :3])
        if np.any(np.abs(dets) < SINGULAR_BIND_DET):
            bad = np.flatnonzero(np.abs(dets) < SINGULAR_BIND_DET)
            raise ValueError(f"bind transforms of joints {bad[:5].tolist()} are singular")
        for a in (parents, bind):
            a.setflags(write=False)
        object.__setattr__(self, "parents", parents)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "bind", bind)
        inv = np.linalg.inv(bind)
        inv.setflags(write=False)
        object.__setattr__(self, "_inv_bind", inv)

    @classmethod
    def from_local_rest(cls, parents, names, local_rest) -> "Skeleton":
        """A skeleton whose bind pose is the forward kinematics of ``local_rest (m, 4, 4)``."""
        return cls(parents, names, forward_kinematics(parents, local_rest))

    @property
    def n_joints(self) -> int:
        return self.parents.shape[0]

    def world_transforms(self, local) -> np.ndarray:
        """Forward kinematics of local transforms ``(..., m, 4, 4)``."""
        return forward_kinematics(self.parents, local)

    def skinning_transforms(self, world) -> np.ndarray:
        """LBS matrices ``(world @ inv(bind))[..., :3, :]``.

        Parameters
        ----------
        world : (..., m, 4, 4) float
            World transforms of the joints.

        Returns
        -------
        A : (..., m, 3, 4) float
            Identity when ``world`` equals the bind pose.
        """
        world = np.asarray(world, dtype=float)
        if world.shape[-3:] != (self.n_joints, 4, 4):
            raise ValueError(
                f"world must be (..., {self.n_joints}, 4, 4), got {world.shape}"
            )
        return (world @ self._inv_bind)[..., :3, :]


def directed_edge_parents(BE) -> np.ndarray:
    """Parent edge of every directed edge, as ``igl::directed_edge_parents``.

    Parameters
    ----------
    BE : (b, 2) int
        Directed edges ``(source, destination)``.

    Returns
    -------
    P : (b,) int
        ``P[e]`` is the edge whose destination is ``e``'s source, ``-1`` if none (if
        several edges share that destination, the last one, as libigl).
    """
    BE = np.asarray(BE)
    if BE.ndim != 2 or BE.shape[1] != 2:
        raise ValueError(f"BE must have shape (b, 2), got {BE.shape}")
    if BE.shape[0] == 0:
        return np.zeros(0, dtype=int)
    BE = BE.astype(int)
    if BE.min() < 0:
        raise ValueError("BE has negative indices")
    index = np.full(BE.max() + 1, -1, dtype=int)
    # sequential assignment so that the last edge wins, as Eigen's I(E.col(1)) = 0:b-1
    for e, dst in enumerate(BE[:, 1]):
        index[dst] = e
    return index[BE[:, 0]]


def bone_forward_kinematics(C, BE, P, dQ, dT=None):
    """Bone forward kinematics, exactly ``igl::forward_kinematics`` (with ``dT``).

    For a root bone ``b`` (``P[b] == -1``)::

        vQ[b] = dQ[b];  r = C[BE[b, 0]];  vT[b] = r - dQ[b] @ r + dT[b]

    otherwise, with the parent ``p`` computed first::

        vQ[b] = vQ[p] @ dQ[b];  r = C[BE[b, 0]]
        vT[b] = vT[p] - vQ[b] @ r + vQ[p] @ (r + dT[b])

    Parameters
    ----------
    C : (nj, 3) float
        Joint positions.
    BE : (b, 2) int
        Bone edges (source joint, destination joint).
    P : (b,) int
        Parent bone of each bone, ``-1`` for roots (see :func:`directed_edge_parents`).
    dQ : (b, 3, 3) float
        Relative rotations of each bone about its source joint.
    dT : (b, 3) float, optional
        Relative translations; zero if omitted.

    Returns
    -------
    R : (b, 3, 3) float
    t : (b, 3) float
        Each bone's absolute transform ``x -> R x + t``.
    """
    C = np.asarray(C, dtype=float)
    BE = np.asarray(BE, dtype=int)
    P = np.asarray(P, dtype=int)
    dQ = np.asarray(dQ, dtype=float)
    b = BE.shape[0] if BE.ndim == 2 else -1
    if BE.ndim != 2 or BE.shape[1] != 2:
        raise ValueError(f"BE must have shape (b, 2), got {BE.shape}")
    if C.ndim != 2 or C.shape[1] != 3:
        raise ValueError(f"C must have shape (nj, 3), got {C.shape}")
    if b and (BE.min() < 0 or BE.max() >= C.shape[0]):
        raise ValueError(f"BE indexes joints outside [0, {C.shape[0]})")
    if P.shape != (b,):
        raise ValueError(f"P has shape {P.shape} but BE has {b} bones")
    if dQ.shape != (b, 3, 3):
        raise ValueError(f"dQ must be ({b}, 3, 3), got {dQ.shape}")
    dT = np.zeros((b, 3)) if dT is None else np.asarray(dT, dtype=float)
    if dT.shape != (b, 3):
        raise ValueError(f"dT must be ({b}, 3), got {dT.shape}")
    depth = joint_depths(P)
    R = np.empty((b, 3, 3))
    t = np.empty((b, 3))
    r = C[BE[:, 0]]
    for d in range(depth.max() + 1 if b else 0):
        idx = np.flatnonzero(depth == d)
        if d == 0:
            R[idx] = dQ[idx]
            t[idx] = r[idx] - np.einsum("bij,bj->bi", dQ[idx], r[idx]) + dT[idx]
        else:
            p = P[idx]
            R[idx] = R[p] @ dQ[idx]
            t[idx] = (
                t[p]
                - np.einsum("bij,bj->bi", R[idx], r[idx])
                + np.einsum("bij,bj->bi", R[p], r[idx] + dT[idx])
            )
    return R, t
