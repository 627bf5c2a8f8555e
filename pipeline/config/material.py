"""The material keys of a shot config: ``material`` (a character's, or ``defaults``'),
and ``regions`` (materials for parts of a body). Every key, its unit and default:
``docs/config.md``.

Two ways to say how stiff a body is, never both in one mapping:

* ``youngs_modulus`` (Pa): the physicist's dial;
* ``jiggle`` (Hz): the frequency of the body's first constrained mode, the animator's
  dial; the modulus is derived for the body's size, density and rig
  (:mod:`pipeline.physics.material`), so a 1.3 mm and a 3 m character with the same dial move
  alike.

``damping_ratio`` (fraction of critical damping of that first mode) replaces the
character's ``damping`` the same way. A more specific mapping wins over an inherited one:
a character's ``jiggle`` replaces the ``youngs_modulus`` it would inherit from
``defaults`` (or from a reference scene's own file), and the other way round.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

from .reader import Reader, given

__all__ = ["MaterialConfig", "RegionConfig", "DEFAULT_MATERIAL", "MODELS", "TET_MODELS",
           "DEFAULT_AREAL_DENSITY", "DEFAULT_STRETCH_STIFFNESS"]

#: material models of a tet mesh, and all models (mass_spring simulates the surface)
TET_MODELS = ("linear", "arap", "corotated", "neohookean")
MODELS = TET_MODELS + ("mass_spring",)

#: areal density (kg/m^2) of a mass-spring surface when none is given: a light fabric
DEFAULT_AREAL_DENSITY = 0.3
#: stretch stiffness of a mass_spring surface (N/m) when the config gives none
DEFAULT_STRETCH_STIFFNESS = 100.0


@dataclass(frozen=True)
class MaterialConfig:
    """Elastic material: ``model`` one of linear, arap, corotated, neohookean (on a tet
    mesh) or mass_spring (on the render surface itself: cloth, ears, capes).

    ``youngs_modulus`` in Pa, or ``jiggle`` in Hz (the first constrained mode's
    frequency; tet models only); ``poisson_ratio`` in (-1, 0.5), ``density`` in kg/m^3
    (kg/m^2 for mass_spring, default :data:`DEFAULT_AREAL_DENSITY`);
    ``stretch_stiffness`` and ``bending_stiffness`` (N/m) for mass_spring;
    ``damping_ratio`` (of critical, for the first mode, by stiffness-proportional
    damping). A field left ``None`` takes the input's own value (a reference scene's
    JSON) or the default (:data:`DEFAULT_MATERIAL`) through :meth:`over`.
    """

    model: str | None = None
    youngs_modulus: float | None = None
    poisson_ratio: float | None = None
    density: float | None = None
    stretch_stiffness: float | None = None
    bending_stiffness: float | None = None
    jiggle: float | None = None
    damping_ratio: float | None = None

    KEYS = ("model", "youngs_modulus", "poisson_ratio", "density", "stretch_stiffness",
            "bending_stiffness", "jiggle", "damping_ratio")

    @classmethod
    def read(cls, r: Reader, base: "MaterialConfig") -> "MaterialConfig":
        r.check_keys(cls.KEYS)
        if "jiggle" in r.data and "youngs_modulus" in r.data:
            raise r.error("jiggle", "give either jiggle (Hz, the animator's dial) or "
                          "youngs_modulus (Pa), not both: the one is derived from the other")
        model = r.string("model", base.model, MODELS)
        density = r.number("density", None, positive=True)
        if density is None and (model == "mass_spring") == (base.model == "mass_spring"):
            density = base.density  # a volume density never becomes an areal one
        youngs, jiggle = base.youngs_modulus, base.jiggle
        ratio = r.number("damping_ratio", base.damping_ratio, nonnegative=True)
        if "jiggle" in r.data:
            youngs, jiggle = None, r.number("jiggle", positive=True)
        elif "youngs_modulus" in r.data:
            youngs, jiggle = r.number("youngs_modulus", positive=True), None
        if model == "mass_spring":  # a surface takes no inherited dial (a tet body's)
            jiggle = jiggle if "jiggle" in r.data else None
            ratio = ratio if "damping_ratio" in r.data else None
        return cls(
            model=model,
            youngs_modulus=youngs,
            poisson_ratio=r.number("poisson_ratio", base.poisson_ratio, lo=-1.0, hi=0.5),
            density=density,
            stretch_stiffness=r.number("stretch_stiffness", base.stretch_stiffness, positive=True),
            bending_stiffness=r.number("bending_stiffness", base.bending_stiffness,
                                       nonnegative=True),
            jiggle=jiggle,
            damping_ratio=ratio)

    def over(self, base: "MaterialConfig") -> "MaterialConfig":
        """These settings where given, ``base``'s elsewhere (a ``jiggle`` given here
        replaces ``base``'s ``youngs_modulus``, and the other way round)."""
        out = MaterialConfig(**{f.name: getattr(self, f.name) if getattr(self, f.name)
                                is not None else getattr(base, f.name) for f in fields(self)})
        if self.jiggle is not None:
            out = replace(out, youngs_modulus=None)
        elif self.youngs_modulus is not None:
            out = replace(out, jiggle=None)
        if out.model == "mass_spring":
            out = replace(out, youngs_modulus=None, poisson_ratio=None,
                          density=given(self.density, DEFAULT_AREAL_DENSITY),
                          stretch_stiffness=given(out.stretch_stiffness,
                                                  DEFAULT_STRETCH_STIFFNESS),
                          bending_stiffness=given(out.bending_stiffness, 0.0))
        return out

    @property
    def report(self) -> dict:
        """The keys that are set, for the report's ``material``."""
        return {k: v for k, v in vars(self).items() if v is not None}


#: what a character is made of when neither the config nor the input says: a soft,
#: cheap and stable flesh
DEFAULT_MATERIAL = MaterialConfig(model="arap", youngs_modulus=1.0e5, poisson_ratio=0.4,
                                  density=1000.0)


@dataclass(frozen=True)
class RegionConfig:
    """A part of a body with a material of its own: the sim elements whose vertices the
    ``joints`` dominate (their skinning weights sum to more than half, averaged over the
    element's vertices), or whose render vertices carry ``value`` in the id ``primvar``
    (carried onto the sim vertices like the weights, same rule). ``material`` holds
    ``youngs_modulus`` (when the character's material gives a modulus) or ``jiggle``
    (when it gives a jiggle: the region is as stiff as a body of that jiggle), and
    optionally ``poisson_ratio``. Later regions win where regions overlap."""

    joints: tuple | None = None
    primvar: str | None = None
    value: int | None = None
    material: MaterialConfig = MaterialConfig()

    KEYS = ("joints", "primvar", "value", "material")
    MATERIAL_KEYS = ("youngs_modulus", "jiggle", "poisson_ratio")

    @classmethod
    def read(cls, r: Reader) -> "RegionConfig":
        r.check_keys(cls.KEYS)
        joints = r.get("joints")
        if joints is not None:
            if (not isinstance(joints, list) or not joints
                    or not all(isinstance(j, str) and j for j in joints)):
                raise r.error("joints", "expected a list of joint names (as the skeleton's "
                              "joints list them, e.g. 'Root/Spine/Head' or 'Head')")
            joints = tuple(joints)
        primvar = r.string("primvar")
        if (joints is None) == (primvar is None):
            raise r.error("joints", "a region is given by 'joints' (a list of joint names) "
                          "or by 'primvar' (a primvar of region ids) with its 'value'; "
                          "give one of the two")
        value = None
        if primvar is not None:
            if "value" not in r.data:
                raise r.error("value", "a region by primvar needs the 'value' (the id its "
                              "vertices carry in that primvar)")
            value = r.integer("value")
        elif "value" in r.data:
            raise r.error("value", "'value' goes with 'primvar' (a region by joints has none)")
        mr = r.sub("material")
        if not mr.data:
            raise r.error("material", "a region needs a 'material' with youngs_modulus or "
                          "jiggle (and optionally poisson_ratio)")
        for k in mr.data:
            if k in MaterialConfig.KEYS and k not in cls.MATERIAL_KEYS:
                raise mr.error(k, f"a region's material sets {', '.join(cls.MATERIAL_KEYS)}; "
                               f"{k} is the character's (one model, density and damping a "
                               "body)")
        mr.check_keys(("youngs_modulus", "jiggle", "poisson_ratio"))  # MATERIAL_KEYS
        material = MaterialConfig.read(mr, MaterialConfig())
        if material.youngs_modulus is None and material.jiggle is None:
            raise mr.error("youngs_modulus", "a region's material needs youngs_modulus (Pa) "
                           "or jiggle (Hz)")
        return cls(joints=joints, primvar=primvar, value=value, material=material)
