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

__all__ = ["stiffness_warning", "STILL_MOTION", "STIFF_RESPONSE", "VISIBLE_MOTION"]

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
