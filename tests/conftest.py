"""Shared test helpers: generated meshes, and the location of ../shared/assets."""

from __future__ import annotations

import os

import pipeline  # noqa: F401  (first: sets the BLAS threads before numpy is imported)

from pathlib import Path

import numpy as np
import pytest

from secondary.mesh.box import box_tets  # noqa: F401  (the tests' generated meshes)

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


def assert_refused(capsys, argv, names=(), inputs=(), absent=(), code: int = 2,
                   command=None) -> str:
    """Run ``secondary argv``; assert that it exits with ``code``, that its message names
    every string of ``names`` with no traceback, that no path of ``absent`` exists
    afterwards (outputs, reports, temporaries: pass folders to check they gained no file),
    and that every file of ``inputs`` has its bytes unchanged. Returns the message.

    ``command`` (default :func:`pipeline.cli.main`) runs the argument list.
    """
    from pipeline.cli import main

    command = command or main
    before = {Path(p): sha256(p) for p in inputs}
    listing = {Path(p): sorted(Path(p).iterdir()) for p in absent
               if Path(p).is_dir()}
    capsys.readouterr()
    rc = command([str(a) for a in argv])
    err = capsys.readouterr().err
    assert rc == code, f"exit {rc}, expected {code}: {err}"
    assert "Traceback" not in err, err
    for name in names:
        assert str(name) in err, f"{name!r} not in the message {err!r}"
    for p in map(Path, absent):
        if p in listing:
            assert sorted(p.iterdir()) == listing[p], f"{p} gained files"
        else:
            assert not p.exists(), f"{p} was written"
    for p, digest in before.items():
        assert sha256(p) == digest, f"{p} was modified"
    return err


def write_shot(path: Path, **data) -> Path:
    """A shot YAML file (``None`` values left out; paths made strings)."""
    import yaml

    clean = {k: (str(v) if isinstance(v, Path) else v) for k, v in data.items() if v is not None}
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(clean, sort_keys=False))
    return path


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
