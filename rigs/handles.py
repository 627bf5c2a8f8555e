"""Point handles and the per-frame affine matrices that drive them.

A point handle is a point ``c_i`` carrying a full affine transform ``A_i = [L_i | t_i]``
(3x4); the handles deform a shape by linear blend skinning (:mod:`rigs.lbs`). Animation
is usually authored as a rotation about the handle's own position plus a translation:
``x -> R (x - c) + c + d``, i.e. ``A = [R | c + d - R c]``.

Rotation helpers follow Eigen's conventions so that reference scenes reproduce exactly:
``euler_to_matrix(e) = AngleAxis(e2, Z) * AngleAxis(e1, Y) * AngleAxis(e0, X)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "axis_angle_matrix",
    "euler_to_matrix",
    "euler_about_frame",
    "affine_from_rt",
    "rotation_about_point",
    "PointHandles",
]


def axis_angle_matrix(axis, angle) -> np.ndarray:
    """Rotation matrices of ``angle`` (radians) about ``axis`` (Rodrigues).

    Parameters
    ----------
    axis : (..., 3) float
        Rotation axes; normalised here (a zero axis gives the identity).
    angle : (...) float
        Angles in radians, broadcast against ``axis[..., 0]``.

    Returns
    -------
    R : (..., 3, 3) float
    """
    axis = np.asarray(axis, dtype=float)
    angle = np.asarray(angle, dtype=float)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    k = np.divide(axis, norm, out=np.zeros_like(axis), where=norm > 0)
    shape = np.broadcast_shapes(k.shape[:-1], angle.shape)
    k = np.broadcast_to(k, shape + (3,))
    angle = np.broadcast_to(angle, shape)
    K = np.zeros(shape + (3, 3))
    K[..., 0, 1] = -k[..., 2]
    K[..., 0, 2] = k[..., 1]
    K[..., 1, 0] = k[..., 2]
    K[..., 1, 2] = -k[..., 0]
    K[..., 2, 0] = -k[..., 1]
    K[..., 2, 1] = k[..., 0]
    s = np.sin(angle)[..., None, None]
    c = np.cos(angle)[..., None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def euler_about_frame(euler, frame) -> np.ndarray:
    """``AngleAxis(e2, F[:,2]) * AngleAxis(e1, F[:,1]) * AngleAxis(e0, F[:,0])``.

    Euler angles about the columns of a frame ``F`` (Eigen's ``a.rotation().col(k)``).

    Parameters
    ----------
    euler : (..., 3) float
        Angles in radians.
    frame : (..., 3, 3) float
        The axes, as columns.

    Returns
    -------
    R : (..., 3, 3) float
    """
    euler = np.asarray(euler, dtype=float)
    F = np.asarray(frame, dtype=float)
    Rz = axis_angle_matrix(F[..., :, 2], euler[..., 2])
    Ry = axis_angle_matrix(F[..., :, 1], euler[..., 1])
    Rx = axis_angle_matrix(F[..., :, 0], euler[..., 0])
    return Rz @ Ry @ Rx


def euler_to_matrix(euler) -> np.ndarray:
    """``Rz(e2) @ Ry(e1) @ Rx(e0)`` for Euler angles ``(..., 3)`` in radians -> ``(..., 3, 3)``."""
    euler = np.asarray(euler, dtype=float)
    return euler_about_frame(euler, np.broadcast_to(np.eye(3), euler.shape[:-1] + (3, 3)))


def affine_from_rt(R, t) -> np.ndarray:
    """Stack rotations (or any linear parts) ``(..., 3, 3)`` and translations ``(..., 3)``
    into affine matrices ``(..., 3, 4)``."""
    R = np.asarray(R, dtype=float)
    t = np.asarray(t, dtype=float)
    if R.shape[-2:] != (3, 3) or t.shape[-1] != 3:
        raise ValueError(f"R must be (..., 3, 3) and t (..., 3), got {R.shape} and {t.shape}")
    shape = np.broadcast_shapes(R.shape[:-2], t.shape[:-1])
    A = np.empty(shape + (3, 4))
    A[..., :3] = R
    A[..., 3] = t
    return A


def rotation_about_point(R, c, d=None) -> np.ndarray:
    """Affine matrices of ``x -> R (x - c) + c + d``.

    Parameters
    ----------
    R : (..., 3, 3) float
        Rotations (or linear parts).
    c : (..., 3) float
        Pivot points (a handle's rest position).
    d : (..., 3) float, optional
        Translations applied after the rotation; zero by default.

    Returns
    -------
    A : (..., 3, 4) float
        ``[R | c + d - R c]``.
    """
    R = np.asarray(R, dtype=float)
    c = np.asarray(c, dtype=float)
    t = c - np.einsum("...rc,...c->...r", R, c)
    if d is not None:
        t = t + np.asarray(d, dtype=float)
    return affine_from_rt(R, t)


@dataclass(frozen=True, eq=False)
class PointHandles:
    """Point handles at positions ``C (m, 3)``.

    Each handle carries a full affine transform; with skinning weights ``W (n, m)`` they
    drive a :class:`rigs.lbs.LBSRig`.
    """

    C: np.ndarray

    def __post_init__(self):
        C = np.asarray(self.C, dtype=float)
        if C.ndim != 2 or C.shape[1] != 3:
            raise ValueError(f"C must have shape (m, 3), got {C.shape}")
        if not np.all(np.isfinite(C)):
            raise ValueError("C has non-finite values")
        C.setflags(write=False)
        object.__setattr__(self, "C", C)

    @property
    def n_handles(self) -> int:
        return self.C.shape[0]

    def transforms(self, rotations=None, translations=None) -> np.ndarray:
        """Per-handle affine matrices for rotations about each handle plus translations.

        Parameters
        ----------
        rotations : (..., m, 3, 3) float, optional
            Identity if omitted.
        translations : (..., m, 3) float, optional
            Displacement of each handle; zero if omitted.

        Returns
        -------
        A : (..., m, 3, 4) float
            ``[R_i | c_i + d_i - R_i c_i]``; a leading frame axis is kept.
        """
        m = self.n_handles
        if rotations is None:
            lead = () if translations is None else np.shape(translations)[:-2]
            rotations = np.broadcast_to(np.eye(3), tuple(lead) + (m, 3, 3))
        R = np.asarray(rotations, dtype=float)
        if R.shape[-3:] != (m, 3, 3):
            raise ValueError(f"rotations must be (..., {m}, 3, 3), got {R.shape}")
        if translations is not None:
            d = np.asarray(translations, dtype=float)
            if d.shape[-2:] != (m, 3):
                raise ValueError(f"translations must be (..., {m}, 3), got {d.shape}")
        else:
            d = None
        return rotation_about_point(R, self.C, d)
