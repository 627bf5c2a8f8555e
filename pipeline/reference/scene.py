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
raises :class:`pipeline.errors.InputError` naming the file. The files are read by
:func:`pipeline.simmesh.read_medit` (the project's one MEDIT reader) and
:mod:`pipeline.reference.files` (``.obj``, ``.tgf``, ``.dmat``).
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
from pipeline.reference.animation import bone_transforms, point_handle_transforms
from pipeline.reference.files import read_dmat, read_obj, read_tgf
from pipeline.simmesh.medit import read_medit
from pipeline.files.textparse import read_text
from rigs.lbs import LBSRig, lbs_jacobian
from rigs.skeleton import directed_edge_parents
from secondary.mesh import DEGENERATE_RTOL, degenerate_threshold, orient_to_majority, signed_volumes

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
    return (Path(__file__).resolve().parents[2] / ".." / "shared" / "assets").resolve()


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


# --------------------------------------------------------------------------- animation


def _json_number(cfg: dict, key: str, path: Path, lo=None, hi=None) -> float:
    if key not in cfg:
        raise InputError("missing key", path=path, key=key)
    v = cfg[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"must be a finite number, got {v!r}", path=path, key=key)
    if (lo is not None and v <= lo) or (hi is not None and v >= hi):
        raise InputError(f"must be {_bounds(lo, hi)}, got {v!r}", path=path, key=key)
    return float(v)


def _bounds(lo, hi) -> str:
    """``lo < v < hi`` in words: "positive", "above -1", "between -1 and 0.5"."""
    if hi is None:
        return "positive" if lo == 0 else f"above {lo:g}"
    if lo is None:
        return f"below {hi:g}"
    return f"strictly between {lo:g} and {hi:g}"


def _orient_tets(X: np.ndarray, T: np.ndarray, path: Path):
    """Canonical positive orientation; raise on degenerate or inverted tets.

    All tets are flipped when most are negative (:func:`secondary.mesh.orient_to_majority`);
    a tet left with a volume at most ``DEGENERATE_RTOL`` of the mean is refused.
    """
    T, vol, reoriented = orient_to_majority(T, signed_volumes(X, T))
    tiny = degenerate_threshold(vol, DEGENERATE_RTOL)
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
    cfg, files = _scene_json(json_path)
    dt = _json_number(cfg, "dt", json_path, lo=0.0)
    ym = _json_number(cfg, "YM", json_path, lo=0.0)
    pr = _json_number(cfg, "pr", json_path, lo=-1.0, hi=0.5)
    if "model" not in cfg:
        raise InputError("missing key", path=json_path, key="model")
    model = cfg["model"]
    if not isinstance(model, str) or not model:
        raise InputError(f"must be a model name, got {model!r}", path=json_path, key="model")
    X, T, center, scale, reoriented = _normalised_tets(files["mesh_file"])
    C, BE, P = _handles(files["handle_file"], center, scale)
    W = _weights(files["weight_file"], len(X), files["mesh_file"], files["handle_file"],
                 len(BE) if len(BE) else len(C), bones=bool(len(BE)))
    anim_path = files["anim_file"]
    if len(BE):
        A = bone_transforms(anim_path, C, BE, P, center, scale)
    else:
        A = point_handle_transforms(anim_path, C, center, scale)
    # the render surface (optional): <name>.obj beside the JSON
    obj_path = json_path.parent / f"{json_path.stem}.obj"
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


def _scene_json(json_path: Path):
    """The scene's JSON object and the files it names (each must exist)."""
    if not json_path.is_file():
        raise InputError("scene file does not exist", path=json_path)
    try:
        cfg = json.loads(read_text(json_path))
    except json.JSONDecodeError as e:
        raise InputError(f"invalid JSON: {e}", path=json_path) from None
    if not isinstance(cfg, dict):
        raise InputError("must be a JSON object", path=json_path)
    unknown = sorted(set(cfg) - set(_JSON_KEYS))
    if unknown:
        log.warning("%s: ignoring unknown keys %s", json_path, unknown)
    files = {}
    for key in _JSON_FILE_KEYS:
        if key not in cfg:
            raise InputError("missing key", path=json_path, key=key)
        if not isinstance(cfg[key], str) or not cfg[key]:
            raise InputError(f"must be a file name, got {cfg[key]!r}", path=json_path, key=key)
        p = json_path.parent / cfg[key]
        if not p.is_file():
            raise InputError(f"file {p} does not exist", path=json_path, key=key)
        files[key] = p
    return cfg, files


def _normalised_tets(mesh_path: Path):
    """The tet mesh centred on its bounding box and divided by its largest coordinate, as
    the reference implementation does: (X, T positively oriented, center, scale,
    how many tets were reoriented)."""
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
    return X, T, center, scale, reoriented


def _handles(tgf_path: Path, center, scale):
    """The handles (normalised like the mesh), bone edges and bone parents."""
    C, _, BE = read_tgf(tgf_path)
    if len(C) == 0:
        raise InputError("no handles", path=tgf_path)
    C = (C - center) / scale
    P = directed_edge_parents(BE) if len(BE) else np.zeros(0, dtype=np.int64)
    return C, BE, P


def _weights(dmat_path: Path, n: int, mesh_path: Path, tgf_path: Path, m: int,
             bones: bool) -> np.ndarray:
    """The (n, m) skinning weights, checked against the mesh and the handles (a warning
    where they are not a bounded partition of unity)."""
    W = read_dmat(dmat_path)
    if W.shape[0] != n:
        raise InputError(
            f"weights have {W.shape[0]} rows but the tet mesh {mesh_path.name} has {n} vertices",
            path=dmat_path,
        )
    if W.shape[1] != m:
        what = f"{m} bones" if bones else f"{m} point handles"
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
    return W
