"""Shared test helpers: generated meshes, and the location of ../shared/assets."""

from __future__ import annotations

import os

import pipeline  # noqa: F401  (first: sets the BLAS threads before numpy is imported)

import itertools  # noqa: E402
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def assets_dir() -> Path:
    """``../shared/assets`` beside the checkout (or ``$SECONDARY_ASSETS``)."""
    env = os.environ.get("SECONDARY_ASSETS")
    return Path(env) if env else REPO.parent / "shared" / "assets"


def require_asset(*parts) -> Path:
    """The asset's path, or skip the test with the reason."""
    p = assets_dir().joinpath(*parts)
    if not p.exists():
        pytest.skip(f"shared asset {p} not present (tests read third-party data from "
                    "../shared/assets)")
    return p


def sha256(path) -> str:
    """Hex digest of a file's bytes (to check that inputs are never modified)."""
    import hashlib

    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def write_shot(path: Path, **data) -> Path:
    """A shot YAML file (``None`` values left out; paths made strings)."""
    import yaml

    clean = {k: (str(v) if isinstance(v, Path) else v) for k, v in data.items() if v is not None}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(clean, sort_keys=False))
    return path


def box_tets(nx: int, ny: int, nz: int, size=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0)):
    """A box of ``nx * ny * nz`` cubes, each split into six positively oriented tets.

    Returns
    -------
    X : ((nx+1)(ny+1)(nz+1), 3) float
    T : (6 nx ny nz, 4) int
    """
    axes = [np.linspace(o, o + s, k + 1) for o, s, k in zip(origin, size, (nx, ny, nz))]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    idx = np.arange(len(X)).reshape(nx + 1, ny + 1, nz + 1)
    tets = []
    for i, j, k in itertools.product(range(nx), range(ny), range(nz)):
        for perm in itertools.permutations(range(3)):
            corner = [0, 0, 0]
            path = [idx[i, j, k]]
            for ax in perm:
                corner[ax] = 1
                path.append(idx[i + corner[0], j + corner[1], k + corner[2]])
            tets.append(path)
    T = np.array(tets)
    P = X[T]
    vol = np.linalg.det(P[:, 1:] - P[:, :1])
    T[vol < 0] = T[vol < 0][:, [1, 0, 2, 3]]
    return X, T


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
