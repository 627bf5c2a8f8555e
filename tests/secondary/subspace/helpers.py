"""Small bodies and rig motions shared by the subspace tests."""

import numpy as np

from rigs import lbs_jacobian
from secondary import TetMesh
from tests.conftest import box_tets


def bar(nx=3, ny=2, nz=2, length=3.0, width=1.0):
    """A bar along x with two point handles at its ends (linear-ramp weights)."""
    X, T = box_tets(nx, ny, nz, size=(length, width, width),
                    origin=(0.0, -width / 2, -width / 2))
    w = np.clip(1.0 - X[:, 0] / length, 0, 1)
    W = np.column_stack([w, 1 - w])
    mesh = TetMesh(X, T)
    return mesh, lbs_jacobian(mesh.X, W)


def affine(R, t):
    return np.hstack([R, np.asarray(t, float)[:, None]])


def rotation(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K


def wave(mesh, J, frames=16, amplitude=0.8, bulge=0.0):
    """Handle 1 jerks up, sideways and twists, then stops; handle 0 stays put.

    ``bulge`` adds a displacement outside the span of the rig (a blend shape's kind): a
    bump along z of that height, quadratic across the bar (LBS is affine across it).

    Returns a list of (u_r (3n,), p (24,)) with ``u_r = J p - X`` (plus the bulge)."""
    X = mesh.X
    length = np.ptp(X[:, 0])
    bump = np.zeros_like(X)
    across = (X[:, 1] - X[:, 1].mean()) / np.ptp(X[:, 1])
    bump[:, 2] = np.sin(np.pi * (X[:, 0] - X[:, 0].min()) / length) * 4.0 * across ** 2
    out = []
    for f in range(frames):
        s = min(f / 5.0, 1.0)
        A = np.stack([affine(np.eye(3), [0, 0, 0]),
                      affine(rotation([1, 0, 0], 0.6 * s), [0, amplitude * s, 0.3 * s])])
        p = A.reshape(-1)
        out.append((J @ p - X.ravel() + bulge * s * bump.ravel(), p))
    return out
