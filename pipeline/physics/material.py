"""A character's material: its config, paint maps, regions and dials turned into the
:mod:`secondary.materials` object the solver uses, and the effective values the report
gives.

Per element, the modulus is

    E_e = E_region(e) * stiffness_map(e)

with ``E_region`` the character's modulus, or its region's. With the animator's dials
(``jiggle`` in Hz, ``damping_ratio``; docs/config.md "Dials"):

* ``jiggle: f``: a region's ``jiggle: f_r`` makes it ``(f_r / f)^2`` as stiff as the rest
  of the body (the first mode's ``omega^2`` is linear in the modulus), then one factor
  ``s`` scales every element so that the body's first constrained mode, with its maps
  and regions, is at ``f`` (:func:`secondary.dials.stiffness_scale_for`). The modulus
  follows from the body's size, density and rig, so a 1.3 mm and a 3 m body with the same
  dial ring at the same rate.
* ``damping_ratio: z``: stiffness-proportional (Rayleigh ``beta``) damping that damps the
  first mode at ``z`` of critical (:func:`secondary.dials.stiffness_damping_for`); higher
  modes, stiffer, damp more.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from secondary import materials as mat
from secondary.springs import MassSpring

from ..config.shot import MaterialConfig
from ..errors import InputError

__all__ = ["make_material", "material_from_moduli", "CharacterMaterial",
           "character_material", "NYQUIST_SHARE"]

#: a jiggle above this share of the frame rate cannot be seen in the frames (Nyquist)
NYQUIST_SHARE = 0.5


def material_from_moduli(model: str, E, nu, arap_modulus: str = "2mu"):
    """A tet material from Young's modulus and Poisson's ratio (floats or per-element
    ``(t,)`` arrays). ``arap_modulus``: see :func:`make_material`."""
    makers = {"linear": lambda mu, lam: mat.Linear(mu=mu, lam=lam),
              "arap": lambda mu, lam: mat.ARAP(k=lam if arap_modulus == "lambda" else 2 * mu),
              "corotated": lambda mu, lam: mat.FixedCorotated(mu=mu, lam=lam),
              "neohookean": mat.StableNeoHookean.from_lame}
    if model not in makers:
        raise InputError(f"unknown material model {model!r}", key="material.model")
    try:  # a modulus near the float limit overflows lambda: the material refuses it
        mu, lam = mat.lame(E, nu)
        if np.ndim(mu) == 0:
            mu, lam = float(mu), float(lam)
        return makers[model](mu, lam)
    except ValueError as err:
        raise InputError(f"{err} (from youngs_modulus and poisson_ratio)",
                         key="material") from None


def make_material(cfg: MaterialConfig, arap_modulus: str = "2mu"):
    """The :mod:`secondary.materials` object for a material config with a modulus.

    ``arap_modulus`` picks the ARAP stiffness ``k`` in ``psi = k/2 sum (sigma_i - 1)^2``:
    ``"2mu"`` (matches linear elasticity's shear response; used for USD shots) or
    ``"lambda"`` (the reference implementation's convention, used for its scenes).
    """
    if cfg.model == "mass_spring":
        return MassSpring(stretch_stiffness=cfg.stretch_stiffness,
                          bending_stiffness=cfg.bending_stiffness)
    return material_from_moduli(cfg.model, cfg.youngs_modulus, cfg.poisson_ratio,
                                arap_modulus)


@dataclass
class CharacterMaterial:
    """The resolved material of a character.

    ``material`` for the solver; ``stiffness_damping`` (s) and ``mass_damping`` (1/s)
    replace the settings' when a ``damping_ratio`` is given (None: keep them);
    ``effective`` is the report's ``material_effective`` (empty without dials, maps or
    regions); ``warnings`` go to the report.
    """

    material: object
    stiffness_damping: float | None = None
    mass_damping: float | None = None
    effective: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)

    @property
    def mean_modulus(self) -> dict:
        """``{"youngs_modulus": E}`` with the (mean) modulus the dials or maps gave, for
        the report's ``material`` (the stiff-material warning reads it); {} where the
        config's own modulus is used as it is."""
        E = self.effective.get("youngs_modulus")
        if isinstance(E, dict):
            E = E["mean"]
        return {} if E is None else {"youngs_modulus": E}


def _uniform(a):
    """A per-element array that is one value everywhere as that float."""
    a = np.asarray(a, dtype=float)
    return float(a.flat[0]) if a.size and np.all(a == a.flat[0]) else a


def _summary(a) -> dict | float:
    a = np.asarray(a, dtype=float)
    if a.ndim == 0:
        return float(a)
    return {"min": float(a.min()), "max": float(a.max()), "mean": float(a.mean())}


def _jiggle_scale(jiggle: float, omega2: float, config_path, key: str) -> float:
    """The stiffness scale that makes the first mode ring at ``jiggle`` Hz, or an
    :class:`InputError` naming ``key`` when that scale is no float (a jiggle so far off
    that the modulus would overflow, or be zero)."""
    log_scale = 2.0 * math.log10(2.0 * math.pi * jiggle) - math.log10(omega2)
    if -300.0 < log_scale < 300.0:
        try:
            return (2.0 * math.pi * jiggle) ** 2 / omega2  # the bits shots have always had
        except OverflowError:
            pass
    hz = math.sqrt(omega2) / (2.0 * math.pi)
    which = "too stiff" if log_scale > 0 else "too soft"
    raise InputError(f"jiggle {jiggle:g} Hz is {which} for the body: it would need "
                     f"1e{log_scale:+.0f} times a modulus of 1 Pa (which rings at {hz:.3g} "
                     "Hz), beyond what a float holds; an animator's jiggle is a few Hz",
                     config_path, key)


def character_material(cfg: MaterialConfig, regions=(), paint=None, *, mesh=None, J=None,
                       settings=None, time_step: float | None = None, prim: str = "",
                       config_path=None, arap_modulus: str = "2mu") -> CharacterMaterial:
    """Resolve a character's material (``cfg`` already over the defaults).

    Without maps, regions or dials this is :func:`make_material` (the same object, so
    the same bits as before these controls existed). ``mesh``, ``J`` and ``settings``
    (the solver's: density, mass, momentum leaking) are needed for the dials, which
    solve the body's first constrained mode.
    """
    key = f"{prim}: material" if prim else "material"
    paint_stiffness = None if paint is None else paint.element_stiffness
    labels = None if paint is None else paint.element_region
    if regions and labels is None:
        raise ValueError("regions need the paint maps' element_region (read_paint_maps)")
    dials = cfg.jiggle is not None or cfg.damping_ratio is not None
    if cfg.model == "mass_spring":
        return _mass_spring(cfg, regions, paint, mesh, key, config_path)
    if not (dials or regions or paint_stiffness is not None):
        return CharacterMaterial(make_material(cfg, arap_modulus))
    n_el = mesh.n_tets
    jiggle = cfg.jiggle is not None
    base = 1.0 if jiggle else cfg.youngs_modulus
    E = np.full(n_el, float(base))
    nu = np.full(n_el, float(cfg.poisson_ratio))
    for i, region in enumerate(regions):
        rkey = f"{prim}: regions[{i}].material"
        rm = region.material
        if jiggle and rm.jiggle is None or not jiggle and rm.youngs_modulus is None:
            have, want = ("jiggle", "youngs_modulus") if jiggle else ("youngs_modulus",
                                                                       "jiggle")
            raise InputError(f"the character's material gives {have}, so its regions give "
                             f"{have} too (relative to it), not {want}", config_path, rkey)
        inside = labels == i
        try:
            E[inside] = (rm.jiggle / cfg.jiggle) ** 2 if jiggle else rm.youngs_modulus
        except OverflowError:
            raise InputError(f"jiggle {rm.jiggle:g} Hz against the body's {cfg.jiggle:g} Hz "
                             "is a stiffness ratio beyond what a float holds",
                             config_path, f"{rkey}.jiggle") from None
        if rm.poisson_ratio is not None:
            nu[inside] = rm.poisson_ratio
    if paint_stiffness is not None:
        E = E * paint_stiffness
    out = CharacterMaterial(None)
    if jiggle:
        from secondary.dials import first_constrained_mode, scale_stiffness

        unit = material_from_moduli(cfg.model, _uniform(E), _uniform(nu), arap_modulus)
        try:
            mode = first_constrained_mode(mesh, unit, J, settings)
        except ValueError as err:
            raise InputError(str(err), config_path, f"{key}.jiggle") from None
        scale = _jiggle_scale(cfg.jiggle, mode.omega2, config_path, f"{key}.jiggle")
        E = E * scale
        out.material = scale_stiffness(unit, scale)
        if mode.free_modes:
            out.warnings.append(_free_warning(mode.free_modes))
        if time_step and cfg.jiggle > NYQUIST_SHARE / time_step:
            out.warnings.append(
                f"jiggle {cfg.jiggle:g} Hz is above half the frame rate "
                f"({NYQUIST_SHARE / time_step:g} Hz): the frames cannot show it, and backward "
                f"Euler damps it away; use a jiggle below {NYQUIST_SHARE / time_step:g} Hz")
    else:
        out.material = material_from_moduli(cfg.model, _uniform(E), _uniform(nu), arap_modulus)
    out.effective = {"youngs_modulus": _summary(_uniform(E))}
    if regions or paint_stiffness is not None:
        out.effective["poisson_ratio"] = _summary(_uniform(nu))
    if dials:
        from secondary.dials import first_constrained_mode, stiffness_damping_for

        if jiggle:
            hz = cfg.jiggle
        else:
            try:
                mode = first_constrained_mode(mesh, out.material, J, settings)
            except ValueError as err:
                raise InputError(str(err), config_path, f"{key}.damping_ratio") from None
            hz = mode.hz
            if mode.free_modes:
                out.warnings.append(_free_warning(mode.free_modes))
        out.effective["first_mode_hz"] = float(hz)
        if cfg.damping_ratio is not None:
            out.stiffness_damping = stiffness_damping_for(cfg.damping_ratio, hz)
            out.mass_damping = 0.0
            out.effective["damping_ratio"] = cfg.damping_ratio
            out.effective["stiffness_damping"] = out.stiffness_damping
    return out


def _free_warning(count: int) -> str:
    return (f"the rig's constraint leaves {count} rigid motion(s) of the body free (no "
            "elastic energy, no rig hold: see the dropped constraint rows, if any): the "
            "dials use the first mode that deforms the body; a finer sim mesh holds them")


def _mass_spring(cfg, regions, paint, paint_mesh, key, config_path) -> CharacterMaterial:
    if cfg.jiggle is not None or cfg.damping_ratio is not None:
        name = "jiggle" if cfg.jiggle is not None else "damping_ratio"
        raise InputError(f"{name} needs a tet material (it dials the body's first mode; a "
                         "mass_spring surface has free bending modes): give "
                         "stretch_stiffness and the character's damping", config_path,
                         f"{key}.{name}")
    if regions:
        raise InputError("regions need a tet material; on a mass_spring surface paint a "
                         "stiffness map instead", config_path, key.replace("material",
                                                                           "regions"))
    if paint is None or paint.vertex_stiffness is None:
        return CharacterMaterial(make_material(cfg))
    stretch = paint.element_stiffness * cfg.stretch_stiffness  # per edge
    bending = cfg.bending_stiffness  # per bending pair: the mean of its two ends
    if bending > 0:
        bending = paint.vertex_stiffness[paint_mesh.bending_pairs].mean(axis=1) * bending
    return CharacterMaterial(MassSpring(stretch_stiffness=stretch, bending_stiffness=bending),
                             effective={"stretch_stiffness": _summary(stretch)})
