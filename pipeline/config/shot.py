"""Shot and batch configs: YAML (``yaml.safe_load`` only) into frozen, validated dataclasses.

Every key of a shot config, its type, default and unit: ``docs/config.md``. Relative paths resolve against the YAML file. Unknown keys are errors that name the file
and the key and suggest the nearest valid one. Defaults model only what a scene needs:
no gravity, no damping, one substep, the full space.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field, replace
from pathlib import Path

from secondary.linsolve import SOLVER_NAMES
from secondary.tolerances import DEFAULT_RIG_CUT

from .reader import Reader as _Reader
from .contact import ContactConfig
from .subspace import SubspaceConfig  # noqa: F401 (re-exported)
from ..errors import InputError
from .material import (DEFAULT_AREAL_DENSITY, DEFAULT_MATERIAL,  # noqa: F401 (re-exported)
                             DEFAULT_STRETCH_STIFFNESS, MODELS, TET_MODELS, MaterialConfig,
                             RegionConfig)
from .yamlload import echo, load_yaml, measure

#: the paint maps read when the config names none (docs/config.md "Paint maps")
STIFFNESS_PRIMVAR = "secondary:stiffness"
MASK_PRIMVAR = "secondary:mask"
#: the most substeps a frame may take (``substeps``, ``max_substeps``): more would keep
#: one frame running for hours while the run looks alive
MAX_SUBSTEPS = 10_000
SUBSTEPS_WHY = " substeps a frame (more would keep one frame running for hours)"
#: the longest ``preroll``, in frames
MAX_PREROLL = 10_000

__all__ = ["ShotConfig", "CharacterConfig", "MaterialConfig", "SimMeshConfig",
           "SolverConfig", "SubspaceConfig", "HandleConfig", "load_shot", "shot_from_dict",
           "MODELS", "TET_MODELS", "LINEAR_SOLVERS", "DEFAULT_MATERIAL", "RegionConfig"]

#: sparse linear solver backends a config may name (``auto`` picks CHOLMOD if installed)
LINEAR_SOLVERS = SOLVER_NAMES

@dataclass(frozen=True)
class SimMeshConfig:
    """The sim mesh: ``voxel`` (a lattice ``resolution`` cells along the longest axis),
    ``file`` (a ``.mesh``/``.msh`` at ``path``), ``prim`` (a UsdGeom.TetMesh ``prim``),
    ``tetrahedralize`` (needs an optional package), or ``surface`` (the render surface
    itself, for mass_spring; chosen automatically for that model)."""

    type: str = "voxel"
    resolution: int = 12
    path: Path | None = None
    prim: str | None = None

    KEYS = ("type", "resolution", "path", "prim")
    TYPES = ("voxel", "file", "prim", "tetrahedralize", "surface")

    @classmethod
    def read(cls, r: _Reader, base: "SimMeshConfig") -> "SimMeshConfig":
        r.check_keys(cls.KEYS)
        c = cls(type=r.string("type", base.type, cls.TYPES),
                resolution=r.integer("resolution", base.resolution, minimum=1),
                path=r.path_value("path") or base.path, prim=r.string("prim", base.prim))
        if c.type == "file" and c.path is None:
            raise r.error("path", "sim_mesh of type 'file' needs a 'path' to a .mesh or .msh")
        if c.type == "prim" and c.prim is None:
            raise r.error("prim", "sim_mesh of type 'prim' needs the 'prim' path of a TetMesh")
        return c


@dataclass(frozen=True)
class HandleConfig:
    """A handle of a point-cache rig: a ``position`` with a ``radius`` (stage units)
    selecting the sim vertices it owns, or explicit sim ``vertices``."""

    position: tuple | None = None
    radius: float | None = None
    vertices: tuple | None = None

    KEYS = ("position", "radius", "vertices")

    @classmethod
    def read(cls, r: _Reader) -> "HandleConfig":
        r.check_keys(cls.KEYS)
        verts = r.get("vertices")
        if verts is not None and (not isinstance(verts, list) or not verts
                                  or not all(isinstance(v, int) and v >= 0 for v in verts)):
            raise r.error("vertices", "expected a list of vertex indices")
        c = cls(position=r.vector3("position"), radius=r.number("radius", positive=True),
                vertices=tuple(verts) if verts else None)
        if c.position is None and c.vertices is None:
            raise InputError("a handle needs a 'position' (with an optional 'radius') or "
                             "'vertices'", r.path, r.where)
        return c


@dataclass(frozen=True)
class CharacterConfig:
    """One simulated mesh and how it is simulated."""

    prim: str | None = None
    enabled: bool = True
    material: MaterialConfig = MaterialConfig()
    rig: str | None = None           # "skel" or "handles"; None: skel if bound, else handles
    handles: tuple = ()
    sim_mesh: SimMeshConfig = SimMeshConfig()
    damping: tuple = (0.0, 0.0)      # (mass 1/s, stiffness s)
    gravity: tuple | None = None     # m/s^2 in world axes; None: off
    substeps: int = 1
    max_substeps: int = 16
    momentum_leaking: bool | None = None   # None: the input's convention
    rest_shape: str | None = None          # "rig" or "rest"; None: the input's convention
    subspace: SubspaceConfig | None = None
    integrator: str = "backward_euler"     # or "bdf2"
    max_time_step: float | None = None     # s; None: no bound (substeps only)
    preroll: int = 0                       # frames simulated before the first, not written
    initial_velocity: str = "rest"         # "rest" or "rig": the velocity at the first frame
    rig_cut: float | None = DEFAULT_RIG_CUT  # body sizes a frame; None: never restart
    #: paint maps: primvar names on the render mesh; "" reads none (pipeline.physics.paint)
    stiffness_map: str = STIFFNESS_PRIMVAR
    mask_map: str = MASK_PRIMVAR
    regions: tuple = ()                    # RegionConfig, later ones win
    contact: ContactConfig | None = None   # None: no contact, no cost

    KEYS = ("prim", "enabled", "material", "rig", "handles", "sim_mesh", "damping", "gravity",
            "substeps", "max_substeps", "momentum_leaking", "rest_shape", "subspace",
            "integrator", "max_time_step", "preroll", "initial_velocity", "rig_cut",
            "stiffness_map", "mask_map", "regions", "contact")
    #: the keys whose ``null`` means something (off, never, no bound)
    NULLABLE = ("gravity", "rig_cut", "max_time_step", "stiffness_map", "mask_map")
    INTEGRATORS = ("backward_euler", "bdf2")      # secondary.INTEGRATORS
    INITIAL_VELOCITIES = ("rest", "rig")          # pipeline.shot.initial_state.INITIAL_VELOCITIES

    @classmethod
    def read(cls, r: _Reader, base: "CharacterConfig") -> "CharacterConfig":
        r.check_keys(cls.KEYS, nullable=cls.NULLABLE)
        damping = base.damping
        if "damping" in r.data:  # merged key by key, as material: unset keys are base's
            d = r.get("damping")
            if isinstance(d, (int, float, str)) and not isinstance(d, bool):
                damping = (r.number("damping", nonnegative=True), base.damping[1])
            else:
                dr = r.sub("damping")
                dr.check_keys(("mass", "stiffness"))
                damping = (dr.number("mass", base.damping[0], nonnegative=True),
                           dr.number("stiffness", base.damping[1], nonnegative=True))
        gravity = base.gravity
        if "gravity" in r.data:
            g = r.get("gravity")
            if g is False or g is None:
                gravity = None
            elif g is True:
                gravity = "down"
            else:
                gravity = r.vector3("gravity")
        handles = base.handles
        if "handles" in r.data:
            hs = r.get("handles")
            if not isinstance(hs, list) or not hs:
                raise r.error("handles", "expected a list of handles")
            handles = tuple(HandleConfig.read(_Reader(h, r.path, f"{r.key('handles')}[{i}]"))
                            for i, h in enumerate(hs))
        substeps = r.integer("substeps", base.substeps, minimum=1, maximum=MAX_SUBSTEPS,
                             why=SUBSTEPS_WHY)
        max_sub = r.integer("max_substeps", max(base.max_substeps, substeps), minimum=substeps,
                            maximum=MAX_SUBSTEPS, why=SUBSTEPS_WHY)
        leaking = r.get("momentum_leaking", base.momentum_leaking)
        if leaking is not None and not isinstance(leaking, bool):
            raise r.error("momentum_leaking", f"expected true or false, got {echo(leaking)}")
        rig_cut = base.rig_cut
        if "rig_cut" in r.data:  # null or false: never restart
            cut = r.get("rig_cut")
            rig_cut = None if cut is None or cut is False else r.number("rig_cut", positive=True)
        max_time_step = base.max_time_step
        if "max_time_step" in r.data:
            max_time_step = r.number("max_time_step", positive=True)
        material = MaterialConfig.read(r.sub("material"), base.material)
        if "damping_ratio" in (r.get("material") or {}):
            if "damping" in r.data:
                raise r.error("damping", "give either damping (Rayleigh coefficients) or "
                              "material.damping_ratio (of critical), not both: the one is "
                              "derived from the other")
            damping = (0.0, 0.0)
        elif "damping" in r.data:  # this character's damping replaces an inherited ratio
            material = replace(material, damping_ratio=None)
        regions = base.regions
        if material.model == "mass_spring" and "regions" not in r.data:
            regions = ()  # inherited regions are a tet body's (docs/config.md "regions")
        if "regions" in r.data:
            rs = r.get("regions")
            if not isinstance(rs, list):
                raise r.error("regions", "expected a list of regions ({joints: [...], "
                              "material: {...}} or {primvar: name, value: id, material: "
                              "{...}})")
            regions = tuple(RegionConfig.read(_Reader(x, r.path, f"{r.key('regions')}[{i}]"))
                            for i, x in enumerate(rs))
        return cls(
            prim=r.string("prim", base.prim),
            enabled=r.boolean("enabled", base.enabled),
            material=material,
            rig=r.string("rig", base.rig, ("skel", "handles")),
            handles=handles,
            sim_mesh=SimMeshConfig.read(r.sub("sim_mesh"), base.sim_mesh)
            if "sim_mesh" in r.data else base.sim_mesh,
            damping=damping, gravity=gravity, substeps=substeps, max_substeps=max_sub,
            momentum_leaking=leaking,
            rest_shape=r.string("rest_shape", base.rest_shape, ("rig", "rest")),
            subspace=SubspaceConfig.read(r.sub("subspace")) if r.get("subspace") is not None
            else base.subspace,
            integrator=r.string("integrator", base.integrator, cls.INTEGRATORS),
            max_time_step=max_time_step,
            preroll=r.integer("preroll", base.preroll, minimum=0, maximum=MAX_PREROLL,
                              why=" frames (about a second of frames settles a body)"),
            initial_velocity=r.string("initial_velocity", base.initial_velocity,
                                      cls.INITIAL_VELOCITIES),
            rig_cut=rig_cut,
            stiffness_map=_primvar_key(r, "stiffness_map", base.stiffness_map),
            mask_map=_primvar_key(r, "mask_map", base.mask_map),
            regions=regions,
            contact=ContactConfig.read(r.sub("contact")) if r.get("contact") is not None
            else base.contact)


def _primvar_key(r: _Reader, name: str, default: str) -> str:
    """A paint map's primvar name without its ``primvars:`` namespace; null or false:
    "" (read no map)."""
    if name not in r.data:
        return default
    v = r.get(name)
    if v is None or v is False:
        return ""
    v = r.string(name)
    v = v[len("primvars:"):] if v.startswith("primvars:") else v
    if not v or any(c.isspace() for c in v):
        raise r.error(name, f"expected a primvar name such as 'secondary:stiffness', got {v!r}")
    return v


@dataclass(frozen=True)
class SolverConfig:
    """Newton and linear-solver settings shared by every character of a shot."""

    tolerance: float = 1e-6
    max_iterations: int | None = None   # None: Newton's own cap (DEFAULT_MAX_ITERATIONS)
    linear_solver: str = "auto"
    reuse_factorization: bool = True
    threads: int = 1   # threads of the compiled element loops (results bit-identical)

    KEYS = ("tolerance", "max_iterations", "linear_solver", "reuse_factorization", "threads")

    @classmethod
    def read(cls, r: _Reader) -> "SolverConfig":
        r.check_keys(cls.KEYS)
        return cls(tolerance=r.number("tolerance", 1e-6, positive=True),
                   max_iterations=r.integer("max_iterations", None, minimum=1),
                   linear_solver=r.string("linear_solver", "auto", LINEAR_SOLVERS),
                   reuse_factorization=r.boolean("reuse_factorization", True),
                   threads=r.integer("threads", 1, minimum=1))


@dataclass(frozen=True)
class ShotConfig:
    """A validated shot. ``characters`` empty means every skinned mesh, each with
    ``defaults``."""

    path: Path | None
    #: the input file; None for the in-process API (``shot_from_dict(in_memory=True)``:
    #: the stage is the input, and runners name it by its root layer)
    input: Path | None
    #: the output file; None for the in-process API (the layer it returns is the output)
    output: Path | None
    frames: tuple | None = None
    characters: tuple = ()
    defaults: CharacterConfig = CharacterConfig()
    solver: SolverConfig = SolverConfig()
    flatten: bool = False
    name: str = ""
    #: what the layer holds outside ``frames`` (USD shots): "shot" (nothing: its samples
    #: are the simulated frames) or "rig" (every other frame of the stage, rig-only)
    outside_range: str = "shot"
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    #: frames between checkpoints (a run setting: ``secondary run --checkpoint-every``,
    #: a batch's ``checkpoint_every``); None: no checkpoints
    checkpoint_every: int | None = None
    #: what the command line changed: {"frames": [a, b], "output": str, "checkpoint_every": n}
    overrides: dict = field(default_factory=dict, compare=False, repr=False)

    KEYS = ("name", "input", "output", "frames", "characters", "defaults", "solver", "flatten",
            "outside_range")

    @property
    def is_reference_scene(self) -> bool:
        return self.input is not None and self.input.suffix.lower() == ".json"

    def effective_config(self) -> dict:
        """What decides the simulated result: the config's data with the command-line
        overrides applied (``frames`` as ``[first, last]`` floats, ``checkpoint_every``
        when set), and without ``output`` (where a result is written does not change it,
        so a cache that is moved stays up to date)."""
        data = {k: v for k, v in (self.raw or {}).items() if k not in ("output", "frames")}
        if self.frames is not None:
            data["frames"] = [float(self.frames[0]), float(self.frames[1])]
        if self.checkpoint_every is not None:
            data["checkpoint_every"] = int(self.checkpoint_every)
        return data

    def frames_origin(self) -> tuple:
        """``(path, key)`` to name in a message about the frame range: the config's
        ``frames``, or ``--frames`` when the command line gave the range."""
        return (None, "--frames") if "frames" in self.overrides else (self.path, "frames")

    def digest(self) -> str:
        """sha256 of :meth:`effective_config` (recorded in outputs and reports)."""
        return hashlib.sha256(json.dumps(self.effective_config(), sort_keys=True, default=str)
                              .encode()).hexdigest()

    def with_overrides(self, frames=None, output=None, checkpoint_every=None) -> "ShotConfig":
        """This shot with what the command line gives (None: keep the config's)."""
        given = {"frames": None if frames is None else [float(f) for f in frames],
                 "output": None if output is None else str(output),
                 "checkpoint_every": checkpoint_every}
        if checkpoint_every is not None and (isinstance(checkpoint_every, bool) or
                                             not isinstance(checkpoint_every, int)
                                             or checkpoint_every < 1):
            raise InputError(f"must be a whole number of frames, at least 1, got "
                             f"{checkpoint_every!r}", self.path, "checkpoint_every")
        return replace(
            self, frames=tuple(frames) if frames is not None else self.frames,
            output=Path(output) if output is not None else self.output,
            checkpoint_every=checkpoint_every if checkpoint_every is not None
            else self.checkpoint_every,
            overrides=self.overrides | {k: v for k, v in given.items() if v is not None})


#: what a USD shot's layer holds outside its ``frames`` (docs/config.md)
OUTSIDE_RANGE_CHOICES = ("shot", "rig")

#: keys the in-process API refuses (``shot_from_dict(in_memory=True)``), and why
IN_MEMORY_REFUSED = {
    "input": "not a key of the in-process API: the stage given to augment() is the input",
    "output": "not a key of the in-process API: augment() returns the layer (write it "
              "with layer.Export(path) if you want a file)",
    "flatten": "the in-process API returns a layer of over specs; flatten the composed "
               "stage yourself if you need a standalone one (stage.Flatten())",
}


def shot_from_dict(data, path=None, *, in_memory: bool = False) -> ShotConfig:
    """Validate a shot config already loaded as data (``path`` for messages and paths).

    ``in_memory``: the config of the in-process API (:mod:`pipeline.api`), whose input is
    an open stage and whose output is the layer it returns: ``input`` and ``output`` (and
    ``flatten: true``) are refused (:data:`IN_MEMORY_REFUSED`) and the shot's ``input``
    and ``output`` are None. Relative paths in it resolve against the current folder
    when ``path`` is None."""
    try:
        measure(data)  # an alias bomb, merged into a batch's shot, is refused here too
    except ValueError as err:
        raise InputError(f"not a usable shot config: {err}", path) from None
    r = _Reader(data, path, "")
    r.check_keys(ShotConfig.KEYS, nullable=("frames",))
    if in_memory:
        for key, why in IN_MEMORY_REFUSED.items():
            if key in r.data and (key != "flatten" or r.data[key] is not False):
                raise r.error(key, why)
        inp = out = None
    else:
        inp = r.path_value("input", required=True)
        out = r.path_value("output", required=True)
    frames = r.get("frames")
    if frames is not None:
        if (not isinstance(frames, list) or len(frames) != 2
                or not all(isinstance(f, (int, float)) and not isinstance(f, bool)
                           and abs(f) < float("inf") for f in frames)
                or not frames[0] <= frames[1]):
            raise r.error("frames", "expected [first, last], finite time codes with first "
                                    f"<= last, got {echo(frames)}")
        frames = (float(frames[0]), float(frames[1]))
    defaults = CharacterConfig()
    if r.get("defaults") is not None:
        defaults = CharacterConfig.read(r.sub("defaults"), defaults)
    chars = []
    cs = r.get("characters")
    if cs is not None:
        if not isinstance(cs, list):
            raise r.error("characters", "expected a list of characters")
        for i, c in enumerate(cs):
            cr = _Reader(c, path, f"characters[{i}]")
            cc = CharacterConfig.read(cr, defaults)
            if cc.prim is None and not str(inp).lower().endswith(".json"):
                raise InputError("each character needs a 'prim' path", path, f"characters[{i}]")
            chars.append(cc)
    solver = SolverConfig.read(r.sub("solver")) if r.get("solver") is not None else SolverConfig()
    name = r.string("name", Path(path).stem if path else inp.stem if inp else "")
    return ShotConfig(path=Path(path) if path else None, input=inp, output=out,
                      frames=frames, characters=tuple(chars), defaults=defaults,
                      solver=solver, flatten=r.boolean("flatten", False), name=name,
                      outside_range=r.string("outside_range", "shot",
                                             choices=OUTSIDE_RANGE_CHOICES),
                      raw=data)


def load_shot(path) -> ShotConfig:
    """Read and validate a shot YAML file (``yaml.safe_load`` only)."""
    path = Path(path)
    return shot_from_dict(load_yaml(path, "shot config"), path)
