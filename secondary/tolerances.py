"""The numerical tolerances and tuning constants of ``secondary``, in one place.

Each is a dimensionless ratio (relative to the quantity named) unless its comment says
otherwise. Modules import them from here by name; a change here is a change of the
numbers the bundled shots produce, so each says what it trades.
"""

from __future__ import annotations

__all__ = [
    "ENERGY_ROUND_OFF", "ZERO_DISPLACEMENT", "MIN_SAFE_STEP", "STALE_RATE_CAP",
    "RANK_TOLERANCE", "MASS_FLOOR_MARGIN", "FLATTENED_VOLUME_FRACTION",
    "CUBIC_LEADING_TOL", "REAL_ROOT_TOL", "ELEMENT_BLOCK", "DEGENERATE_RTOL",
    "COLLAPSED_LENGTH", "ZERO_REST_LENGTH", "COLLAPSED_REFERENCE_LENGTH",
]

# -- meshes -----------------------------------------------------------------------------

#: An element (tet or triangle) is degenerate when its measure (|volume| or area) is at
#: most this fraction of the mesh's mean measure (:func:`secondary.mesh.degenerate_threshold`).
#: The reference scenes' smallest tets are 1.7e-3 (fish), 6.0e-2 (elephant) and 0.24
#: (sphere) of their mean, and a voxel lattice's are all equal, so any tolerance from
#: 1e-12 up to 1e-4 decides alike on every bundled shot (tests/secondary/mesh/). It was
#: 1e-10 in the reference-scene reader and 1e-12 everywhere else.
DEGENERATE_RTOL = 1e-12

# -- springs ----------------------------------------------------------------------------

#: a spring shorter than this fraction of its rest length is collapsed: its direction is
#: taken from the rest shape and its Hessian is the projected (compression-free) one
COLLAPSED_LENGTH = 1e-10
#: a spring whose rest length is at most this fraction of the surface's size is of zero
#: length: triangles folded onto each other at rest (refused)
ZERO_REST_LENGTH = 1e-12
#: with ``rest_shape="rig"``, a spring the rig shortens below this fraction of its rest
#: length keeps its rest length as reference
COLLAPSED_REFERENCE_LENGTH = 1e-3

# -- Newton ---------------------------------------------------------------------------

#: a Newton decrease below this fraction of the energy is lost in round-off: the solve is
#: as converged as double precision allows
ENERGY_ROUND_OFF = 1e-13

#: an inversion-free first step shorter than this fraction of the Newton step is not
#: taken (it would stall Newton where the rig itself drives elements through inversion)
MIN_SAFE_STEP = 1e-2

#: the largest contraction rate of a stale (reused) Hessian that the convergence test
#: corrects for: with rate r the distance left is at most step * r / (1 - r)
STALE_RATE_CAP = 0.9

# -- the solver's report ----------------------------------------------------------------

#: secondary displacements below this fraction of the body's size are round-off of zero
#: (a rigid or in-span rig motion): they have no meaningful constraint residual
ZERO_DISPLACEMENT = 1e-13

# -- the constraint ---------------------------------------------------------------------

#: pivots of the row-normalised QR below this fraction of the largest are exact
#: dependencies (a handle that moves too few vertices to use all 12 of its parameters)
RANK_TOLERANCE = 1e-13

# -- the incremental potential and elastic energy ---------------------------------------

#: the "mass" projection keeps each element's stiffness plus mass at least this fraction
#: of its mass (positive definite with room for round-off)
MASS_FLOOR_MARGIN = 0.05

#: with ``rest_shape="rig"``, an element whose rig shape has |det| below this fraction of
#: its rest volume is flattened: no reference shape, no elastic energy for that step
FLATTENED_VOLUME_FRACTION = 1e-3

#: the inversion-free step solves a cubic per element: a leading coefficient below this
#: (after scaling the coefficients to at most 1) makes it a quadratic
CUBIC_LEADING_TOL = 1e-14
#: roots with an imaginary part below this are real
REAL_ROOT_TOL = 1e-12

# -- performance ------------------------------------------------------------------------

#: elements per block in batched small-matrix work (Hessians, assembly): the
#: (block, 9, 9) and (block, 12, 12) temporaries stay in cache (2.5x faster than one
#: pass over 20k elements here)
ELEMENT_BLOCK = 2048
