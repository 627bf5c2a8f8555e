"""Saving a built subspace to a ``.npz`` file and loading it back, never trusting the file.

The file holds the basis, the modes, their eigenvalues, the cluster labels, the spec,
the caller's key (the pipeline stores a hash of everything the subspace depends on) and
a SHA-256 digest of all of it. :func:`load_subspace` raises :class:`SubspaceCacheError`
(naming the file and what is wrong) for a missing, truncated or corrupt file, another
key, another format version, a digest that does not match, or arrays whose shapes do
not fit together or the mesh; the caller then rebuilds. :func:`save_subspace` writes to
an open file (or a path, in place): a caller that needs a crash-safe write hands it the
file of an atomic writer (the pipeline's ``pipeline.files.atomic.atomic_file``), and a
half-written file is caught by the digest on loading anyway.
"""

from __future__ import annotations

import hashlib
import json
import zipfile
from pathlib import Path

import numpy as np

from .basis import Subspace, SubspaceError, SubspaceSpec

__all__ = ["save_subspace", "load_subspace", "SubspaceCacheError", "FORMAT"]

#: the file format; files of another format are rejected
FORMAT = "secondary-subspace/1"

_ARRAYS = ("Y", "B", "eigenvalues", "weights", "labels")


class SubspaceCacheError(SubspaceError):
    """A subspace file that cannot be used (rebuild the subspace)."""

    def __init__(self, path, reason: str):
        self.path = Path(path)
        super().__init__(f"{path}: {reason}; rebuild the subspace")


def _digest(meta: str, arrays: dict) -> str:
    h = hashlib.sha256(meta.encode())
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def save_subspace(subspace: Subspace, file, key: str):
    """Write ``subspace`` with its cache ``key`` as ``.npz`` to ``file`` (a binary file
    opened for writing, or a path written in place); returns ``file``."""
    arrays = {name: getattr(subspace, name) for name in _ARRAYS
              if getattr(subspace, name) is not None}
    meta = json.dumps({"format": FORMAT, "key": str(key), "spec": subspace.spec.as_dict(),
                       "n_vertices": subspace.n_vertices, "n_tets": subspace.n_tets,
                       "constraint_residual": subspace.constraint_residual,
                       "seconds": subspace.seconds, "info": subspace.info}, sort_keys=True)
    if isinstance(file, (str, Path)):
        Path(file).parent.mkdir(parents=True, exist_ok=True)
    np.savez(file, meta=np.array(meta), digest=np.array(_digest(meta, arrays)), **arrays)
    return file


def load_subspace(path, key: str, mesh=None) -> Subspace:
    """Read a subspace written by :func:`save_subspace`, checking everything.

    Parameters
    ----------
    path : str or Path
    key : str
        The key it must have been saved with.
    mesh : TetMesh, optional
        The mesh it must fit (vertex and tet counts).

    Raises
    ------
    SubspaceCacheError
    """
    path = Path(path)
    if not path.is_file():
        raise SubspaceCacheError(path, "no such file")
    try:
        with np.load(path, allow_pickle=False) as f:
            names = set(f.files)
            if not {"meta", "digest"} <= names:
                raise SubspaceCacheError(path, "not a subspace file (no meta or digest)")
            meta = str(f["meta"][()])
            digest = str(f["digest"][()])
            arrays = {name: np.array(f[name]) for name in _ARRAYS if name in names}
    except SubspaceCacheError:
        raise
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile) as err:
        raise SubspaceCacheError(path, f"unreadable or truncated ({type(err).__name__}: "
                                       f"{err})") from None
    if _digest(meta, arrays) != digest:
        raise SubspaceCacheError(path, "its contents do not match their digest (corrupt)")
    try:
        info = json.loads(meta)
    except json.JSONDecodeError:
        raise SubspaceCacheError(path, "unreadable metadata") from None
    if info.get("format") != FORMAT:
        raise SubspaceCacheError(path, f"format {info.get('format')!r}, expected {FORMAT!r}")
    if info.get("key") != str(key):
        raise SubspaceCacheError(path, f"it was saved for key {info.get('key')!r}, not "
                                       f"{str(key)!r}")
    try:
        spec = SubspaceSpec(**info["spec"])
        n, t = int(info["n_vertices"]), int(info["n_tets"])
    except (KeyError, TypeError, ValueError) as err:
        raise SubspaceCacheError(path, f"bad metadata ({err})") from None
    _check_shapes(path, spec, n, t, arrays)
    if mesh is not None and (mesh.n_vertices, mesh.n_tets) != (n, t):
        raise SubspaceCacheError(path, f"built on a mesh of {n} vertices and {t} tets, this "
                                       f"one has {mesh.n_vertices} and {mesh.n_tets}")
    return Subspace(spec=spec, Y=arrays.get("Y"), B=arrays.get("B"),
                    eigenvalues=arrays["eigenvalues"], weights=arrays.get("weights"),
                    labels=arrays.get("labels"), n_vertices=n, n_tets=t,
                    constraint_residual=float(info.get("constraint_residual", 0.0)),
                    seconds=float(info.get("seconds", 0.0)), key=str(key),
                    info=dict(info.get("info", {})))


def _check_shapes(path, spec, n, t, arrays):
    def bad(what):
        raise SubspaceCacheError(path, f"inconsistent arrays: {what}")

    if "eigenvalues" not in arrays:
        bad("no eigenvalues")
    m = len(arrays["eigenvalues"])
    if m != spec.modes:
        bad(f"{m} eigenvalues for {spec.modes} modes")
    for name, a in arrays.items():
        if a.dtype.kind not in "fi" or (a.dtype.kind == "f" and not np.all(np.isfinite(a))):
            bad(f"{name} is not finite numbers")
    if spec.type == "skinning_eigenmodes":
        Y, W, lab = arrays.get("Y"), arrays.get("weights"), arrays.get("labels")
        if Y is None or W is None or lab is None or "B" in arrays:
            bad("skinning eigenmodes need Y, weights and labels (and no B)")
        most = 4 * m + 3 * spec.full_modes
        if Y.ndim != 2 or Y.shape[0] != n or not 0 < Y.shape[1] <= most:
            bad(f"Y has shape {Y.shape} for {n} vertices, {m} modes and "
                f"{spec.full_modes} full modes")
        if W.shape != (n, m):
            bad(f"weights have shape {W.shape}, expected {(n, m)}")
        if lab.shape != (t,) or lab.dtype.kind != "i" or lab.min() < 0 or \
                len(np.unique(lab)) != lab.max() + 1:
            bad("labels are not one cluster 0..K-1 per tet, every cluster used")
    else:
        B = arrays.get("B")
        if B is None or "Y" in arrays:
            bad("linear modes need B (and no Y)")
        if B.shape != (3 * n, m):
            bad(f"B has shape {B.shape}, expected {(3 * n, m)}")
