"""Reader for the reference implementation's scenes (complementary-dynamics-cpp).

A scene is a JSON file naming a tet mesh (``.mesh``, MEDIT ascii), its handles
(``.tgf``), skinning weights (``.dmat``) and an animation (``*_anim.txt``)::

    {"mesh_file": "sphere.mesh", "handle_file": "sphere.tgf",
     "weight_file": "sphere.dmat", "anim_file": "sphere_anim.txt",
     "dt": 0.01, "YM": 5e4, "pr": 0.4, "scale": 1, "model": "arap"}

A render surface ``<name>.obj`` beside the JSON is read too when present.

:func:`read_reference_scene` reproduces the reference implementation's conventions
exactly (``read_data_from_json.cpp``):

- Units: the tet vertices are centred on their bounding box and divided by their
  largest coordinate after centring (the elephant by 63.67); handles and the render
  surface get the same map. The JSON ``scale`` field is never used (neither is it by
  the reference). ``center`` and ``scale`` are kept so results can be mapped back.
- Point handles (a ``.tgf`` without bone edges): per handle and frame,
  ``A = [q | tran - rest_tran + C - q C]`` with ``q = R_rest^T * euler(frame, R_rest)``.
- Bones (``.tgf`` bone edges): libigl forward kinematics of per-bone rotations
  ``euler(frame, R_rest_bone)``, the roots also rotated by the root rotation when the
  skeleton has several root bones, and translated by ``root_tran - root_rest_tran``.

Here ``euler(e, F) = AngleAxis(e2, F[:,2]) AngleAxis(e1, F[:,1]) AngleAxis(e0, F[:,0])``
(angles in degrees in the files). Every count, index and value is checked; bad input
raises :class:`pipeline.errors.InputError` naming the file.
"""

from __future__ import annotations

import json
import logging
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from pipeline.errors import InputError
from rigs.handles import euler_about_frame, euler_to_matrix
from rigs.lbs import LBSRig, lbs_jacobian
from rigs.skeleton import bone_forward_kinematics, directed_edge_parents

__all__ = [
    "ReferenceScene",
    "read_reference_scene",
    "assets_dir",
    "reference_scene_path",
    "REFERENCE_SCENES",
    "read_medit",
    "read_obj",
    "read_tgf",
    "read_dmat",
    "point_handle_transforms",
    "bone_transforms",
]

log = logging.getLogger(__name__)

#: The scenes shipped with the reference implementation, in ``assets_dir()``.
REFERENCE_SCENES = ("sphere", "elephant", "fish")

#: A tet whose signed volume is at most this fraction of the mean |volume| is degenerate
#: or inverted.
DEGENERATE_VOLUME_RTOL = 1e-10

_JSON_FILE_KEYS = ("mesh_file", "handle_file", "weight_file", "anim_file")
_JSON_KEYS = _JSON_FILE_KEYS + ("dt", "YM", "pr", "model", "scale")


# --------------------------------------------------------------------------- locations


def assets_dir() -> Path:
    """The shared assets folder: ``$SECONDARY_ASSETS`` if set, else ``<repo>/../shared/assets``.

    The reference scenes are in ``assets_dir() / "complementary-dynamics-cpp"``.
    """
    env = os.environ.get("SECONDARY_ASSETS")
    if env:
        return Path(env).expanduser()
    return (Path(__file__).resolve().parents[1] / ".." / "shared" / "assets").resolve()


def reference_scene_path(name: str) -> Path:
    """Path of a reference scene's JSON, e.g. ``reference_scene_path("elephant")``."""
    return assets_dir() / "complementary-dynamics-cpp" / name / f"{name}.json"


# --------------------------------------------------------------------------- the scene


@dataclass(frozen=True, eq=False)
class ReferenceScene:
    """A reference scene, in the reference implementation's normalised units.

    Attributes
    ----------
    name : str
        The JSON file's stem.
    json_path : Path
    X : (n, 3) float
        Normalised tet-mesh vertices.
    T : (t, 4) int
        Tets, 0-based, positively oriented (``det[b-a, c-a, d-a] > 0``).
    render_vertices : (r, 3) float
        Normalised render-surface vertices (``(0, 3)`` without an ``.obj``).
    render_faces : (f, 3) int
        Render-surface triangles, 0-based (polygons fan-triangulated).
    handles : (h, 3) float
        Normalised handle points (point handles) or joint positions (bones), ``C``.
    bone_edges : (b, 2) int
        Bone edges between joints (``(0, 2)`` for point handles), ``BE``.
    bone_parents : (b,) int
        Parent bone of each bone, ``-1`` for roots (libigl ``directed_edge_parents``).
    weights : (n, m) float
        Skinning weights, one column per point handle or bone.
    transforms : (frames, m, 3, 4) float
        Per-frame affine matrices ``[R | t]`` of every handle or bone.
    dt, youngs_modulus, poisson_ratio : float
    model : str
        The material model named in the JSON (``"arap"`` for all three scenes).
    center : (3,) float
    scale : float
        Normalisation: ``X = (X_file - center) / scale``.
    J : (3n, 12m) scipy.sparse.csr_matrix
        The LBS Jacobian of ``X`` and ``weights``.
    reoriented : bool
        Whether the file's tets were uniformly negative and two indices were swapped.
    """

    name: str
    json_path: Path
    X: np.ndarray
    T: np.ndarray
    render_vertices: np.ndarray
    render_faces: np.ndarray
    handles: np.ndarray
    bone_edges: np.ndarray
    bone_parents: np.ndarray
    weights: np.ndarray
    transforms: np.ndarray
    dt: float
    youngs_modulus: float
    poisson_ratio: float
    model: str
    center: np.ndarray
    scale: float
    reoriented: bool = False
    J: sp.csr_matrix = field(init=False, repr=False)

    def __post_init__(self):
        for name in ("X", "T", "render_vertices", "render_faces", "handles", "bone_edges",
                     "bone_parents", "weights", "transforms", "center"):
            a = np.asarray(getattr(self, name))
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "J", lbs_jacobian(self.X, self.weights))

    @property
    def kind(self) -> str:
        """``"bones"`` or ``"points"``."""
        return "bones" if len(self.bone_edges) else "points"

    @property
    def n_frames(self) -> int:
        return self.transforms.shape[0]

    @property
    def n_handles(self) -> int:
        """Number of LBS transforms (point handles or bones)."""
        return self.weights.shape[1]

    def rig(self) -> LBSRig:
        """The scene's LBS rig on the tet vertices."""
        return LBSRig(self.X, self.weights)

    def rig_params(self, frame: int) -> np.ndarray:
        """Affine parameters ``p (12m,)`` of a frame (0-based)."""
        return self.transforms[self._frame(frame)].reshape(-1).copy()

    def rig_displacement(self, frame: int) -> np.ndarray:
        """Rig displacement ``u_r = J @ p - X.ravel()`` of a frame, shape ``(3n,)``."""
        return self.J @ self.transforms[self._frame(frame)].reshape(-1) - self.X.ravel()

    def rig_positions(self, frame: int) -> np.ndarray:
        """Rig-deformed tet vertices ``(n, 3)`` of a frame, normalised units."""
        return (self.J @ self.transforms[self._frame(frame)].reshape(-1)).reshape(-1, 3)

    def to_original_units(self, x) -> np.ndarray:
        """Map normalised positions ``(..., 3)`` back to the files' units."""
        return np.asarray(x, dtype=float) * self.scale + self.center

    def _frame(self, frame: int) -> int:
        f = int(frame)
        if not 0 <= f < self.n_frames:
            raise IndexError(f"frame {frame} outside [0, {self.n_frames}) of scene {self.name}")
        return f


# --------------------------------------------------------------------------- file readers


def _read_text(path: Path) -> str:
    try:
        return path.read_text()
    except UnicodeDecodeError as e:
        raise InputError(f"not a text file ({e})", path=path) from None
    except OSError as e:
        raise InputError(f"cannot read file: {e.strerror or e}", path=path) from None


def _to_float(tokens, path: Path, what: str) -> np.ndarray:
    try:
        a = np.array(tokens, dtype=float)
    except ValueError:
        flat = [t for row in tokens for t in (row if isinstance(row, (list, tuple)) else [row])]
        bad = next((t for t in flat if not _is_number(t)), "?")
        raise InputError(f"non-numeric value {bad!r} in {what}", path=path) from None
    _check_finite(a, path, what)
    return a


def _is_number(t) -> bool:
    try:
        float(t)
        return True
    except ValueError:
        return False


def _check_finite(a: np.ndarray, path: Path, what: str) -> None:
    bad = ~np.isfinite(a)
    if bad.any():
        first = np.argwhere(bad)[0].tolist()
        raise InputError(
            f"{int(bad.sum())} non-finite values (NaN or inf) in {what}, first at index {first}",
            path=path,
        )


def _to_index(a: np.ndarray, path: Path, what: str) -> np.ndarray:
    if not np.all(a == np.round(a)):
        raise InputError(f"non-integer index in {what}", path=path)
    return a.astype(np.int64)


def _check_range(idx: np.ndarray, lo: int, hi: int, path: Path, what: str, base: int = 0) -> None:
    """Indices must lie in ``[lo, hi)``; messages quote them in the file's ``base``."""
    bad = (idx < lo) | (idx >= hi)
    if bad.any():
        rows = np.flatnonzero(bad.reshape(len(idx), -1).any(axis=1)) if idx.ndim > 1 else np.flatnonzero(bad)
        raise InputError(
            f"{int(bad.sum())} indices in {what} out of range [{lo + base}, {hi - 1 + base}] "
            f"(first: element {int(rows[0])}, value {int(idx[bad][0]) + base})",
            path=path,
        )


# MEDIT sections: numbers per entry (beyond the entries' count); Vertices depends on Dimension.
_MEDIT_SECTIONS = {
    "Edges": 3, "Triangles": 4, "Quadrilaterals": 5, "Tetrahedra": 5, "Hexahedra": 9,
    "Corners": 1, "Ridges": 1, "RequiredVertices": 1, "RequiredEdges": 1,
    "RequiredTriangles": 1, "Normals": 3, "NormalAtVertices": 2, "Tangents": 3,
    "TangentAtVertices": 2,
}


def read_medit(path) -> dict:
    """Read a MEDIT ascii ``.mesh`` file.

    Parameters
    ----------
    path : str or Path

    Returns
    -------
    mesh : dict
        ``"V"`` (n, 3) float, ``"T"`` (t, 4) int 0-based, ``"F"`` (f, 3) int 0-based
        (empty without a ``Triangles`` section). Reference numbers are dropped.
    """
    path = Path(path)
    lines = [ln.split("#", 1)[0] for ln in _read_text(path).splitlines()]
    tokens = " ".join(lines).split()
    sections: dict = {}
    dim = 3
    i = 0
    while i < len(tokens):
        key = tokens[i]
        i += 1
        if key == "End":
            break
        if key in ("MeshVersionFormatted", "Dimension"):
            if i >= len(tokens):
                raise InputError(f"{key} has no value", path=path)
            if key == "Dimension":
                if tokens[i] != "3":
                    raise InputError(f"Dimension {tokens[i]} is not supported (need 3)", path=path)
                dim = 3
            i += 1
            continue
        if key == "Vertices":
            width = dim + 1
        elif key in _MEDIT_SECTIONS:
            width = _MEDIT_SECTIONS[key]
        else:
            raise InputError(f"unknown MEDIT keyword {key!r} (token {i})", path=path)
        if i >= len(tokens) or not tokens[i].isdigit():
            raise InputError(f"section {key} has no element count", path=path)
        count = int(tokens[i])
        i += 1
        need = count * width
        if i + need > len(tokens):
            raise InputError(
                f"section {key} declares {count} elements ({need} numbers) but only "
                f"{len(tokens) - i} numbers follow",
                path=path,
            )
        block = tokens[i:i + need]
        i += need
        # the next token must be a keyword, not a stray number
        if i < len(tokens) and _is_number(tokens[i]):
            raise InputError(
                f"section {key} declares {count} elements but more numbers follow "
                f"(token {tokens[i]!r})",
                path=path,
            )
        sections[key] = _to_float(block, path, f"section {key}").reshape(count, width)
    if "Vertices" not in sections:
        raise InputError("no Vertices section", path=path)
    if "Tetrahedra" not in sections:
        raise InputError("no Tetrahedra section (not a tet mesh)", path=path)
    V = sections["Vertices"][:, :3].copy()
    n = V.shape[0]
    T = _to_index(sections["Tetrahedra"][:, :4], path, "Tetrahedra") - 1
    _check_range(T, 0, n, path, "Tetrahedra", base=1)
    F = np.zeros((0, 3), dtype=np.int64)
    if "Triangles" in sections:
        F = _to_index(sections["Triangles"][:, :3], path, "Triangles") - 1
        _check_range(F, 0, n, path, "Triangles", base=1)
    return {"V": V, "T": T, "F": F}


def read_obj(path):
    """Read the vertices and faces of a Wavefront ``.obj``.

    Faces may be ``a``, ``a/t``, ``a//n`` or ``a/t/n``, with negative (relative)
    indices; polygons are triangulated as fans. Other statements are ignored.

    Returns
    -------
    V : (r, 3) float
    F : (f, 3) int, 0-based
    """
    path = Path(path)
    verts, faces = [], []
    for lineno, line in enumerate(_read_text(path).splitlines(), 1):
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "v":
            if len(parts) < 4:
                raise InputError(f"line {lineno}: vertex with fewer than 3 coordinates", path=path)
            verts.append(parts[1:4])
        elif parts[0] == "f":
            if len(parts) < 4:
                raise InputError(f"line {lineno}: face with fewer than 3 vertices", path=path)
            try:
                idx = [int(p.split("/", 1)[0]) for p in parts[1:]]
            except ValueError:
                raise InputError(f"line {lineno}: bad face index in {line.strip()!r}", path=path) from None
            nv = len(verts)
            idx0 = []
            for k in idx:
                if k == 0:
                    raise InputError(f"line {lineno}: face index 0 (OBJ indices are 1-based)", path=path)
                j = k - 1 if k > 0 else nv + k
                if not 0 <= j < nv:
                    raise InputError(
                        f"line {lineno}: face index {k} out of range ({nv} vertices so far)", path=path
                    )
                idx0.append(j)
            for a in range(1, len(idx0) - 1):
                faces.append((idx0[0], idx0[a], idx0[a + 1]))
    V = _to_float(verts, path, "vertices").reshape(-1, 3)
    F = np.array(faces, dtype=np.int64).reshape(-1, 3)
    return V, F


def read_tgf(path):
    """Read a ``.tgf`` skeleton as libigl's ``readTGF``.

    Vertex lines ``index x y z`` (the index is ignored: vertices are in order), a ``#``
    line, edge lines ``a b [bone [pseudo [cage]]]`` (1-based), a ``#`` line; anything
    after is ignored. An edge is a bone when its third field is 1 (libigl).

    Returns
    -------
    C : (nc, 3) float
        The vertices: point handles, or joints when there are bones.
    E : (e, 2) int
        All edges, 0-based.
    BE : (b, 2) int
        Bone edges, 0-based.
    """
    path = Path(path)
    C, E, BE = [], [], []
    section = "vertices"
    for lineno, line in enumerate(_read_text(path).splitlines(), 1):
        if line.startswith("#"):
            section = {"vertices": "edges", "edges": "rest"}.get(section, "rest")
            continue
        parts = line.split()
        if not parts or section == "rest":
            continue
        if section == "vertices":
            if len(parts) < 4:
                raise InputError(f"line {lineno}: vertex line needs 'index x y z'", path=path)
            C.append(parts[1:4])
        else:
            try:
                nums = [int(p) for p in parts[:5]]
            except ValueError:
                raise InputError(f"line {lineno}: edge line needs integers 'a b [flags]'", path=path) from None
            if len(nums) < 2:
                raise InputError(f"line {lineno}: edge line needs 'a b'", path=path)
            e = (nums[0] - 1, nums[1] - 1)
            E.append(e)
            if len(nums) > 2 and nums[2] == 1:
                BE.append(e)
    C = _to_float(C, path, "vertices").reshape(-1, 3)
    E = np.array(E, dtype=np.int64).reshape(-1, 2)
    BE = np.array(BE, dtype=np.int64).reshape(-1, 2)
    _check_range(E, 0, len(C), path, "edges", base=1)
    if len(E) and not len(BE):
        log.warning("%s: %d edges but none flagged as bones: using point handles", path, len(E))
    return C, E, BE


def read_dmat(path) -> np.ndarray:
    """Read a libigl ascii ``.dmat`` matrix (header ``cols rows``, values column by column).

    Returns
    -------
    M : (rows, cols) float
    """
    path = Path(path)
    tokens = _read_text(path).split()
    if len(tokens) < 2 or not (tokens[0].isdigit() and tokens[1].isdigit()):
        raise InputError("header must be two non-negative integers 'cols rows'", path=path)
    cols, rows = int(tokens[0]), int(tokens[1])
    if cols == 0 and rows == 0:
        raise InputError("binary .dmat files are not supported: write it as text", path=path)
    values = tokens[2:]
    if len(values) != cols * rows:
        raise InputError(
            f"header says {rows} rows x {cols} columns ({rows * cols} values) but the file has "
            f"{len(values)} values",
            path=path,
        )
    return _to_float(values, path, "values").reshape(cols, rows).T.copy()


# --------------------------------------------------------------------------- animation


def _anim_tokens(path: Path, count_label: str):
    tokens = _read_text(path).split()
    if len(tokens) < 2 or not (tokens[0].isdigit() and tokens[1].isdigit()):
        raise InputError(f"header must be two non-negative integers '{count_label} num_frames'", path=path)
    m, frames = int(tokens[0]), int(tokens[1])
    if frames < 1:
        raise InputError("header says 0 frames", path=path)
    return m, frames, tokens[2:]


def _check_count(values, expected: int, path: Path, detail: str) -> None:
    if len(values) != expected:
        word = "too few" if len(values) < expected else "too many"
        raise InputError(
            f"{word} numbers: {detail} needs {expected} numbers after the header, the file has "
            f"{len(values)}",
            path=path,
        )


def point_handle_transforms(path, C, center, scale) -> np.ndarray:
    """Per-frame affine matrices of point handles (the reference's ``read_pnt_anim``).

    Parameters
    ----------
    path : Path
        The ``*_anim.txt``: ``m frames``, per handle rest translation and Euler angles
        (degrees), then per frame and handle translation and Euler angles.
    C : (m, 3) float
        Normalised handle positions.
    center : (3,) float
    scale : float

    Returns
    -------
    A : (frames, m, 3, 4) float
    """
    path = Path(path)
    m, frames, values = _anim_tokens(path, "num_handles")
    if m != len(C):
        raise InputError(
            f"header says {m} handles but the handle file has {len(C)} point handles", path=path
        )
    _check_count(values, 6 * m + 6 * m * frames, path, f"{m} handles x {frames} frames")
    a = _to_float(values, path, "animation")
    rest = a[: 6 * m].reshape(m, 6)
    anim = a[6 * m:].reshape(frames, m, 6)
    deg = math.pi / 180.0
    rest_tran = (rest[:, :3] - center) / scale
    R_rest = euler_to_matrix(rest[:, 3:] * deg)  # (m, 3, 3)
    q = euler_about_frame(anim[..., 3:] * deg, R_rest[None])  # (frames, m, 3, 3)
    q = np.swapaxes(R_rest, -1, -2)[None] @ q
    tran = (anim[..., :3] - center) / scale
    t = tran - rest_tran[None] + C[None] - np.einsum("fmij,mj->fmi", q, C)
    A = np.empty((frames, m, 3, 4))
    A[..., :3] = q
    A[..., 3] = t
    return A


def bone_transforms(path, C, BE, P, center, scale) -> np.ndarray:
    """Per-frame affine matrices of bones (the reference's ``read_bone_anim``).

    Parameters
    ----------
    path : Path
        The ``*_anim.txt``: ``b frames``; root rest translation (3) and Euler angles (3);
        each bone's rest Euler angles (3 each); then per frame the root rotation (3), the
        root translation (3) and each bone's Euler angles (3 each). Angles in degrees.
    C : (nj, 3) float
        Normalised joint positions.
    BE : (b, 2) int
        Bone edges.
    P : (b,) int
        Parent bones (``directed_edge_parents(BE)``).
    center : (3,) float
    scale : float

    Returns
    -------
    A : (frames, b, 3, 4) float
    """
    path = Path(path)
    b, frames, values = _anim_tokens(path, "num_bones")
    if b != len(BE):
        raise InputError(f"header says {b} bones but the handle file has {len(BE)} bone edges", path=path)
    _check_count(values, 6 + 3 * b + frames * (6 + 3 * b), path, f"{b} bones x {frames} frames")
    a = _to_float(values, path, "animation")
    deg = math.pi / 180.0
    root_rest_tran = (a[0:3] - center) / scale
    R_root = euler_to_matrix(a[3:6] * deg)
    R_rest = euler_to_matrix(a[6:6 + 3 * b].reshape(b, 3) * deg)  # (b, 3, 3)
    anim = a[6 + 3 * b:].reshape(frames, 6 + 3 * b)
    root_q = euler_about_frame(anim[:, 0:3] * deg, R_root[None])  # (frames, 3, 3)
    root_tran = (anim[:, 3:6] - center) / scale
    q = euler_about_frame(anim[:, 6:].reshape(frames, b, 3) * deg, R_rest[None])  # (frames, b, 3, 3)
    roots = P == -1
    if roots.sum() > 1:  # the reference applies the root rotation only then
        q[:, roots] = q[:, roots] @ root_q[:, None]
    dT = np.zeros((frames, b, 3))
    dT[:, roots] = (root_tran - root_rest_tran)[:, None]
    A = np.empty((frames, b, 3, 4))
    for k in range(frames):
        R, t = bone_forward_kinematics(C, BE, P, q[k], dT[k])
        A[k, :, :, :3] = R
        A[k, :, :, 3] = t
    return A


# --------------------------------------------------------------------------- the reader


def _json_number(cfg: dict, key: str, path: Path, lo=None, hi=None) -> float:
    if key not in cfg:
        raise InputError("missing key", path=path, key=key)
    v = cfg[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"must be a finite number, got {v!r}", path=path, key=key)
    if (lo is not None and v <= lo) or (hi is not None and v >= hi):
        raise InputError(f"must be in ({lo}, {hi}), got {v!r}", path=path, key=key)
    return float(v)


def _orient_tets(X: np.ndarray, T: np.ndarray, path: Path):
    """Canonical positive orientation; raise on degenerate or inverted tets."""
    P = X[T]
    vol = np.einsum("ti,ti->t", P[:, 1] - P[:, 0], np.cross(P[:, 2] - P[:, 0], P[:, 3] - P[:, 0])) / 6.0
    reoriented = False
    if np.count_nonzero(vol < 0) > np.count_nonzero(vol > 0):
        T = T[:, [1, 0, 2, 3]]
        vol = -vol
        reoriented = True
    tiny = DEGENERATE_VOLUME_RTOL * np.mean(np.abs(vol))
    bad = np.flatnonzero(vol <= tiny)
    if bad.size:
        n_zero = int(np.count_nonzero(np.abs(vol[bad]) <= tiny))
        raise InputError(
            f"{bad.size} of {len(T)} rest tets are degenerate or inverted against the majority "
            f"orientation ({n_zero} with ~zero volume, {bad.size - n_zero} inverted); "
            f"first (0-based tet index): {bad[:5].tolist()}",
            path=path,
        )
    return T, reoriented


def read_reference_scene(json_path) -> ReferenceScene:
    """Read a reference scene with the reference implementation's conventions.

    Parameters
    ----------
    json_path : str or Path
        The scene's ``.json``.

    Returns
    -------
    ReferenceScene

    Raises
    ------
    InputError
        A missing or malformed file, a count that disagrees between files, NaN or inf,
        indices out of range, or degenerate or inverted rest tets; the message names the
        file (and the JSON key for a missing file).
    """
    json_path = Path(json_path)
    if not json_path.is_file():
        raise InputError("scene file does not exist", path=json_path)
    try:
        cfg = json.loads(_read_text(json_path))
    except json.JSONDecodeError as e:
        raise InputError(f"invalid JSON: {e}", path=json_path) from None
    if not isinstance(cfg, dict):
        raise InputError("must be a JSON object", path=json_path)
    unknown = sorted(set(cfg) - set(_JSON_KEYS))
    if unknown:
        log.warning("%s: ignoring unknown keys %s", json_path, unknown)
    root = json_path.parent
    files = {}
    for key in _JSON_FILE_KEYS:
        if key not in cfg:
            raise InputError("missing key", path=json_path, key=key)
        if not isinstance(cfg[key], str) or not cfg[key]:
            raise InputError(f"must be a file name, got {cfg[key]!r}", path=json_path, key=key)
        p = root / cfg[key]
        if not p.is_file():
            raise InputError(f"file {p} does not exist", path=json_path, key=key)
        files[key] = p
    dt = _json_number(cfg, "dt", json_path, lo=0.0)
    ym = _json_number(cfg, "YM", json_path, lo=0.0)
    pr = _json_number(cfg, "pr", json_path, lo=-1.0, hi=0.5)
    if "model" not in cfg:
        raise InputError("missing key", path=json_path, key="model")
    model = cfg["model"]
    if not isinstance(model, str) or not model:
        raise InputError(f"must be a model name, got {model!r}", path=json_path, key="model")

    # tet mesh and normalisation
    mesh_path = files["mesh_file"]
    mesh = read_medit(mesh_path)
    V, T = mesh["V"], mesh["T"]
    if len(V) < 4 or len(T) < 1:
        raise InputError(f"needs at least 4 vertices and 1 tet, has {len(V)} and {len(T)}", path=mesh_path)
    unused = np.setdiff1d(np.arange(len(V)), T.ravel())
    if unused.size:
        raise InputError(
            f"{unused.size} vertices are in no tet (they would have no mass); first "
            f"(1-based): {(unused[:5] + 1).tolist()}",
            path=mesh_path,
        )
    center = (V.max(axis=0) + V.min(axis=0)) / 2.0
    X = V - center
    scale = float(X.max())
    if not scale > 0:
        raise InputError("the mesh has zero extent", path=mesh_path)
    X = X / scale
    T, reoriented = _orient_tets(X, T, mesh_path)

    # handles
    tgf_path = files["handle_file"]
    C, _, BE = read_tgf(tgf_path)
    if len(C) == 0:
        raise InputError("no handles", path=tgf_path)
    C = (C - center) / scale
    P = directed_edge_parents(BE) if len(BE) else np.zeros(0, dtype=np.int64)
    m = len(BE) if len(BE) else len(C)

    # weights
    dmat_path = files["weight_file"]
    W = read_dmat(dmat_path)
    if W.shape[0] != len(X):
        raise InputError(
            f"weights have {W.shape[0]} rows but the tet mesh {mesh_path.name} has {len(X)} vertices",
            path=dmat_path,
        )
    if W.shape[1] != m:
        what = f"{m} bones" if len(BE) else f"{m} point handles"
        raise InputError(
            f"weights have {W.shape[1]} columns but the handle file {tgf_path.name} has {what}",
            path=dmat_path,
        )
    dev = float(np.max(np.abs(W.sum(axis=1) - 1.0)))
    if dev > 1e-3 or W.min() < -1e-3 or W.max() > 1 + 1e-3:
        log.warning(
            "%s: weights are not a bounded partition of unity (row sums off by %.2e, range "
            "[%.3g, %.3g])", dmat_path, dev, W.min(), W.max(),
        )

    # animation
    anim_path = files["anim_file"]
    if len(BE):
        A = bone_transforms(anim_path, C, BE, P, center, scale)
    else:
        A = point_handle_transforms(anim_path, C, center, scale)

    # render surface (optional)
    obj_path = root / f"{json_path.stem}.obj"
    if obj_path.is_file():
        RV, RF = read_obj(obj_path)
        RV = (RV - center) / scale
    else:
        RV, RF = np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)

    return ReferenceScene(
        name=json_path.stem,
        json_path=json_path,
        X=X,
        T=T,
        render_vertices=RV,
        render_faces=RF,
        handles=C,
        bone_edges=BE,
        bone_parents=P,
        weights=W,
        transforms=A,
        dt=dt,
        youngs_modulus=ym,
        poisson_ratio=pr,
        model=model,
        center=center,
        scale=scale,
        reoriented=reoriented,
    )
