"""Point-cache displacements carried onto the sim vertices."""

from __future__ import annotations

import numpy as np


def test_displacement_transfer_is_exact_for_affine_motions():
    import trimesh

    from pipeline.simmesh import DisplacementTransfer, embed, voxel_tet_mesh

    s = trimesh.creation.icosphere(subdivisions=2)
    V, F = np.asarray(s.vertices), np.asarray(s.faces)
    X, T = voxel_tet_mesh(V, F, 8)
    E = embed(X, T, V).matrix
    transfer = DisplacementTransfer(X, T, E, V)
    rng = np.random.default_rng(3)
    A = np.eye(3) + 0.3 * rng.normal(size=(3, 3))
    b = rng.normal(size=3)
    u_sim = transfer(V @ A.T + b - V)
    np.testing.assert_allclose(u_sim, X @ A.T + b - X, atol=1e-7)
    # a non-affine field is carried smoothly and boundedly
    u = np.sin(3 * V)
    w = transfer(u)
    assert np.all(np.isfinite(w)) and np.abs(w).max() <= 1.5 * np.abs(u).max()
