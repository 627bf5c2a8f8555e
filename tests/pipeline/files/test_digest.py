"""Digests that outputs and caches on disk record must not change by accident: a changed
``config_sha256`` makes every shot of a studio's farm out of date, a changed subspace key
rebuilds every cached subspace. The values below were computed by the code before the
pipeline was regrouped (and before the one value hasher, :mod:`pipeline.files.digest`);
change one only on purpose, with the tool's version and a note."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest
import scipy.sparse as sp

from pipeline.config import load_shot
from tests.conftest import REPO

SHOT_DIGESTS = {
    "demo": "4e3539861a64770349f570915890ebd48e902aa491980884bb27a40d19f59f1f",
    "demo_dials": "510a7277b88b98fa730e1dc9e7f6715ece02c2ea67bcfe0d29ea8ef6228d4855",
    "elephant_reference": "a5f08ad4d78d399fb0f35f53a0761542c7413067b593845ab50b076f558c557c",
    "cesium_walk": "68229f14d4e2b66f60116b9256bde2c84ad4bae50b06c7e20c094193d883484f",
}


@pytest.mark.parametrize("name", sorted(SHOT_DIGESTS))
def test_bundled_shot_config_digests_are_unchanged(name):
    assert load_shot(REPO / "shots" / f"{name}.yaml").digest() == SHOT_DIGESTS[name]


def test_subspace_cache_key_is_unchanged(monkeypatch):
    from rigs.lbs import lbs_jacobian
    from secondary.materials import ARAP
    from secondary.solver import SolverSettings
    from secondary.subspace import SubspaceSpec
    from secondary.tetmesh import TetMesh
    import pipeline.physics.subspace as subspace

    monkeypatch.setattr(subspace, "tool_version", lambda: "0.1.0")
    X = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]], float)
    mesh = TetMesh(X, np.array([[0, 1, 2, 3], [1, 2, 3, 4]]))
    J = lbs_jacobian(X, np.stack([1 - X[:, 0] / 2, X[:, 0] / 2], axis=1))
    key = subspace.subspace_key(mesh, J, ARAP(k=np.array([1.0e5, 2.0e5])),
                                SolverSettings(time_step=1 / 24),
                                SubspaceSpec(modes=4, clusters=2))
    assert key == "920efa9377b06e20c2e66528b8586bab55db82939b16961bec23bad22a1efba7"


def test_the_value_hasher_tells_kinds_shapes_and_orders_apart():
    from pipeline.files.digest import value_digest

    a = np.arange(6.0)
    assert value_digest(a) == value_digest(a.copy())
    assert value_digest(a) != value_digest(a.reshape(2, 3))
    assert value_digest(a) != value_digest(a.astype(np.float32))
    assert value_digest([1, 2]) != value_digest([2, 1])
    assert value_digest({"a": 1, "b": 2}) == value_digest({"b": 2, "a": 1})
    assert value_digest({"a": 1}) != value_digest([("a", 1)])
    m = sp.random(5, 5, density=0.4, random_state=0, format="csr")
    assert value_digest(m) == value_digest(m.tocoo()) != value_digest(m.toarray())
    assert value_digest("x") == hashlib.sha256(b"'x'").hexdigest()
