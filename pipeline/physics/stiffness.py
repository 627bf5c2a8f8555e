"""Whether a material is too stiff for its body to move at all: the report's warning.

A body of size ``L`` (m), Young's modulus ``E`` (Pa) and density ``rho`` (kg/m^3) rings at
about ``omega ~ sqrt(E / rho) / L``; over a frame of ``dt`` seconds its secondary motion
is of the order of the rig's acceleration over ``omega^2``, so the dimensionless number

    R = rho L^2 / (E dt^2) = 1 / (omega dt)^2

says how much it can show: near 1 and above, a visible jiggle (the bundled demo: 7);
far below, the body follows the rig as if rigid, and the motion that remains scales as
``1 / E``. A 1.3 mm character of E = 5 kPa at 24 fps has R = 2e-4 and moves by less than
1e-6 of its size: almost certainly a unit slip (a material chosen for a character in
metres put on one in millimetres). The warning names the size and a modulus that would
show motion.
"""

from __future__ import annotations

import math

__all__ = ["stiffness_warning", "material_range_error", "effective_range_error", "STILL_MOTION", "STIFF_RESPONSE",
           "VISIBLE_MOTION", "STIFFNESS_RANGE", "SCALE_RANGE", "DENSITIES", "AREAL_DENSITIES"]

#: a largest secondary displacement below this fraction of the body's size is no motion
STILL_MOTION = 1e-6
#: ... and it is the material's doing when ``R = rho L^2 / (E dt^2)`` is below this
STIFF_RESPONSE = 1e-2
#: the motion (fraction of the size) that the suggested modulus would give
VISIBLE_MOTION = 1e-3


def stiffness_warning(displacements, material: dict, size: float, time_step: float):
    """The warning for a character that hardly moves because its material is stiff for
    its size, or None.

    Parameters
    ----------
    displacements : sequence of float
        The report's ``secondary_displacement`` per frame (fractions of the size).
    material : dict
        The report's ``material`` (``youngs_modulus`` in Pa, ``density`` in kg/m^3);
        models without a Young's modulus (mass_spring) get no warning.
    size : float
        The body's size (bounding-box diagonal, m; normalised units for a reference
        scene, as its material is).
    time_step : float
        Seconds per frame.
    """
    E, rho = material.get("youngs_modulus"), material.get("density")
    if not displacements or not E or not rho or not size > 0 or not time_step > 0:
        return None
    moved = max(displacements)
    response = rho * size * size / (E * time_step * time_step)
    if moved >= STILL_MOTION or response >= STIFF_RESPONSE:
        return None
    # in this regime the motion scales as 1 / E; where it is lost in round-off, aim at
    # R = 1 (the body rings about once a frame)
    target = E * moved / VISIBLE_MOTION if moved > 1e-12 else rho * size * size / time_step ** 2
    return (f"the material is so stiff for the body's size that it hardly moves: largest "
            f"secondary displacement {moved:.2g} of the size ({size:.3g} m, E = {E:.3g} Pa, "
            f"density {rho:.3g} kg/m^3, rho L^2 / (E dt^2) = {response:.2g}); a "
            f"youngs_modulus near {target:.2g} Pa would show motion (check the stage's "
            "metersPerUnit if the character is meant to be larger)")


#: the range of the dimensionless stiffness ``S = E dt^2 / (rho L^2) = (omega dt)^2``
#: (``1 / R`` above) a material must lie in. Above: the mass term of the Hessian is below
#: 1e-12 of the elastic one, so the secondary motion (about ``1 / S`` of the rig's
#: acceleration times dt^2) is lost in round-off and the solve loses the inertia that
#: makes it well posed (steel of 1 mm at 24 fps has S = 4e10). Below: the elastic forces
#: are under 1e-12 of the inertia, so the body does not hold its shape at all (E = 10 Pa
#: on a 100 m body at 240 fps has S = 2e-11).
STIFFNESS_RANGE = (1e-12, 1e12)
#: the range of the body's elastic energy scale ``E L^3`` (J) and of its mass ``rho L^3``
#: (kg) (``k L^2`` and ``rho_a L^2`` for mass_spring): beyond, energies and their squares
#: overflow or underflow double precision
SCALE_RANGE = (1e-100, 1e100)
#: densities of real solids (kg/m^3: aerogel to osmium) and of fabrics and sheets
#: (kg/m^2): outside, a material out of range is the density's slip, named in the message
DENSITIES = (1.0, 3e4)
AREAL_DENSITIES = (1e-3, 1e2)


def material_range_error(material: dict, size: float, time_step: float):
    """Why a material cannot be simulated on a body of this size and time step, or None.

    The test is dimensionless, so that it scales with the body: a 1 mm body rightly needs
    E near 0.1 Pa where a 1 m one needs 1e5 Pa.

    Parameters
    ----------
    material : dict
        The resolved material: ``model``, ``youngs_modulus`` (Pa) and ``density``
        (kg/m^3), or for ``mass_spring`` ``stretch_stiffness`` (N/m) and ``density``
        (kg/m^2).
    size : float
        The body's size (bounding-box diagonal at rest, m; a reference scene's
        normalised units).
    time_step : float
        Seconds per frame.

    Returns
    -------
    (key, message) or None
        The material key at fault (``"material"`` when it is the combination) and a
        message that gives ``S`` and its bound, and a value in range.
    """
    spring = material.get("model") == "mass_spring"
    name, unit = ("stretch_stiffness", "N/m") if spring else ("youngs_modulus", "Pa")
    E, rho = material.get(name), material.get("density")
    rho_unit, power = ("kg/m^2", 2) if spring else ("kg/m^3", 3)
    if not E or not rho or not size > 0 or not time_step > 0:
        return None
    L, dt = float(size), float(time_step)
    facts = (f"{name} {E:.3g} {unit}, density {rho:.3g} {rho_unit}, a body of {L:.3g} m, "
             f"a frame of {dt:.3g} s")
    # in logarithms: the products themselves may overflow
    lE, lrho, lL, ldt = (math.log10(v) for v in (E, rho, L, dt))
    lS = lE + 2 * ldt - lrho - 2 * lL
    s_lo, s_hi = STIFFNESS_RANGE
    if math.log10(s_lo) <= lS <= math.log10(s_hi):
        return _scale_error(lE, lrho, lL, spring, name, power, facts)
    S = _power_of_ten(lS)
    lo_rho, hi_rho = AREAL_DENSITIES if spring else DENSITIES
    if not lo_rho <= rho <= hi_rho:  # the density is the slip: say what it would need
        fix = (f"the density is far from any {'fabric' if spring else 'solid'}'s "
               f"({lo_rho:g} to {hi_rho:g} {rho_unit}); a density near "
               f"{_power_of_ten(lE + 2 * ldt - 2 * lL)} {rho_unit} rings about once a frame")
    else:  # the stiffness at which the body rings once a frame
        fix = (f"a {name} near {_power_of_ten(lrho + 2 * lL - 2 * ldt)} {unit} rings about "
               "once a frame (check the stage's metersPerUnit)")
    if lS > 0:
        return ("material", f"too stiff for the body: {name} dt^2 / (density L^2) = {S}, "
                f"above {s_hi:.0e}, so its secondary motion would be lost in round-off "
                f"({facts}); {fix}")
    return ("material", f"too soft for the body: {name} dt^2 / (density L^2) = {S}, below "
            f"{s_lo:.0e}, so the body would not hold its shape ({facts}); {fix}")


def effective_range_error(material: dict, effective: dict, size: float, time_step: float,
                          sources: str = "the paint maps, regions and dials"):
    """:func:`material_range_error` for the moduli the elements really get.

    A stiffness map, regions and the ``jiggle`` dial make a modulus per element (the
    report's ``material_effective``); each of its smallest and largest is held to the
    same range as a config's own ``youngs_modulus`` (``stretch_stiffness`` for
    mass_spring), so a painted factor of 1e30 is refused as ``youngs_modulus: 1e35`` is.

    Parameters
    ----------
    material : dict
        The resolved material, as for :func:`material_range_error`.
    effective : dict
        ``material_effective``: ``youngs_modulus`` (or ``stretch_stiffness``), a float
        or ``{"min", "max", "mean"}``; a material without one is not checked.
    size, time_step : float
        As for :func:`material_range_error`.
    sources : str
        What made the per-element values, for the message.

    Returns
    -------
    (key, message) or None
    """
    name = "stretch_stiffness" if material.get("model") == "mass_spring" else "youngs_modulus"
    v = effective.get(name)
    if v is None:
        return None
    values = (v["min"], v["max"]) if isinstance(v, dict) else (v,)
    for x in values:
        if not x > 0 or not math.isfinite(x):
            return ("material", f"{sources} give elements a {name} of {x:g}: it must be "
                    "positive and finite")
        bad = material_range_error(dict(material, **{name: x}), size, time_step)
        if bad is not None:
            span = (f"{values[0]:.3g} to {values[1]:.3g}" if len(values) == 2
                    else f"{values[0]:.3g}")
            return (bad[0], f"with {sources}, elements get a {name} of {span}: at {x:.3g}, "
                    f"{bad[1]}")
    return None


def _scale_error(lE, lrho, lL, spring, name, power, facts):
    """The message for an energy or mass scale that double precision cannot hold."""
    lo, hi = (math.log10(v) for v in SCALE_RANGE)
    for what, lv, key in ((f"{name} x L^{power - 1}" if spring else f"{name} x L^3",
                           lE + (power - 1 if spring else 3) * lL, name),
                          (f"density x L^{power}", lrho + power * lL, "density")):
        if not lo <= lv <= hi:
            return (f"material.{key}", f"{what} = 1e{lv:.0f} is outside "
                    f"[{SCALE_RANGE[0]:.0e}, {SCALE_RANGE[1]:.0e}], beyond what double "
                    f"precision simulates ({facts})")
    return None


def _power_of_ten(lx: float) -> str:
    """``10 ** lx`` written with 3 digits (as ``1eN`` where a float cannot hold it)."""
    return f"{10 ** lx:.3g}" if abs(lx) < 300 else f"1e{lx:.0f}"
