"""The numerical tolerances and tuning constants of ``secondary``, in one place.

Each is a dimensionless ratio (relative to the quantity named) unless its comment says
otherwise. Modules import them from here by name; a change here is a change of the
numbers the bundled shots produce, so each says what it trades.
"""

from __future__ import annotations

__all__ = [
    "ENERGY_ROUND_OFF", "ZERO_DISPLACEMENT", "MIN_SAFE_STEP",
    "DEFAULT_MAX_ITERATIONS", "STALL_CHECK_AFTER", "RATE_WINDOW",
    "RANK_TOLERANCE", "SECANT_CURVATURE", "STALE_MIN_ALPHA", "MASS_FLOOR_MARGIN",
    "MASS_EIGH_FRACTION", "SYSTEM_SINGLE_ABOVE",
    "FLOOR_TEST_MARGIN", "FLATTENED_VOLUME_FRACTION",
    "CUBIC_LEADING_TOL", "REAL_ROOT_TOL", "ELEMENT_BLOCK", "DEGENERATE_RTOL",
    "COLLAPSED_LENGTH", "ZERO_REST_LENGTH", "COLLAPSED_REFERENCE_LENGTH", "PAIR_SUM_FLOOR",
    "BDF2_MAX_STEP_RATIO", "DEFAULT_RIG_CUT", "BLOW_UP_LIMIT",
    "FREE_MODE_TOLERANCE", "MODE_SHIFT", "CONSISTENT_MODE_RTOL", "CONSISTENT_MODE_ITERATIONS",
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

#: Newton's iteration cap when the config sets none. A solve with the exact Hessian takes
#: 3 to 15; one with projected Hessians, converging linearly at rates of 0.9 to 0.96,
#: can need 60 to 150 to bound its error (on the neo-Hookean bar with rig-inverted
#: elements of tests/stability). With a cap of 50 such a frame reaches the cap and is re-run
#: with substeps, which moves its answer by 10% from the converged one-substep answer.
DEFAULT_MAX_ITERATIONS = 200
#: from this iteration on, a solve whose observed rate cannot reach the tolerance within
#: the cap stops early (and the frame is retried with substeps): a cap of 200 then costs
#: little more than a cap of 50 on a frame that does not converge
STALL_CHECK_AFTER = 50
#: steps over which that rate is observed (the geometric mean of their ratios)
RATE_WINDOW = 10

# -- the solver: integrators, rig cuts, blow-ups -----------------------------------------

#: BDF2 takes a backward-Euler step instead where a step is more than this many times
#: longer than the one before it (after a frame retried with more substeps): variable-step
#: BDF2 is zero-stable only for ratios below 1 + sqrt(2)
BDF2_MAX_STEP_RATIO = 2.0

#: ``SolverSettings.rig_cut``'s default: a rig that moves some sim vertex by more than
#: this many body sizes (bounding-box diagonals at rest) within one frame has jumped (a
#: camera cut, a teleport): the secondary motion restarts there. A turn about the body's
#: centre moves no point by more than the diagonal (spins of 180 degrees a frame stay
#: below it); a body that really travels more than its own size a frame (a thrown prop)
#: needs a larger value, or none
DEFAULT_RIG_CUT = 1.0

#: a secondary displacement above ``SolverSettings.max_displacement`` (of the rig's
#: deformed size) is a blow-up only when the solve also failed to converge; above this
#: many times ``max_displacement`` it is one whatever the solve says (a converged motion
#: that large folds the body through itself many times over)
BLOW_UP_LIMIT = 10.0

# -- the solver's report ----------------------------------------------------------------

#: secondary displacements below this fraction of the body's size are round-off of zero
#: (a rigid or in-span rig motion): they have no meaningful constraint residual
ZERO_DISPLACEMENT = 1e-13

# -- the constraint ---------------------------------------------------------------------

#: pivots of the row-normalised QR below this fraction of the largest are exact
#: dependencies (a handle that moves too few vertices to use all 12 of its parameters)
RANK_TOLERANCE = 1e-13

# -- the incremental potential and elastic energy ---------------------------------------

#: the compiled local-global loop reads the reduced system's inverse and the cluster
#: matrix in float32 past this many rows of the system (float64 below: they stay in
#: cache); see ``ClusteredEnergy.kernel_arguments``
SYSTEM_SINGLE_ABOVE = 256

#: the "mass" projection keeps each element's stiffness plus mass at least this fraction
#: of its mass (positive definite with room for round-off)
MASS_FLOOR_MARGIN = 0.05
#: the "mass" projection eigendecomposes its candidate elements (12 x 12) only while they
#: are at most this fraction of the elements; past it the candidates take the material's
#: analytic PSD projection (one compiled pass). On the softer fish's hard frames 75% of
#: the 21,708 elements are candidates (their eigendecompositions 0.3 s, the compiled pass
#: 35 ms); both projections leave the other elements exact and make the sum positive
#: definite, and the whole shot took 5,404 Newton iterations instead of 5,678
#: (bench/README.md). Below it (a few inverted elements: the bundled shots) the
#: projection is unchanged
MASS_EIGH_FRACTION = 0.1
#: the "mass" projection eigendecomposes only the elements whose Cholesky test at the
#: floor plus this fraction of |floor| fails (compiled kernels): far above the
#: eigensolver's round-off (1e-16 of the element's norm, at most 1e-12 of the floor
#: on the bundled shots), so the elements it changes are exactly those it changed when it
#: decomposed every element
FLOOR_TEST_MARGIN = 1e-6

#: with ``rest_shape="rig"``, an element whose rig shape has |det| below this fraction of
#: its rest volume is flattened: no reference shape, no elastic energy for that step (a
#: subspace's cubature cluster likewise, by the determinant of its mean rig deformation
#: gradient, the same ratio of volumes)
FLATTENED_VOLUME_FRACTION = 1e-3

#: the inversion-free step solves a cubic per element: a leading coefficient below this
#: (after scaling the coefficients to at most 1) makes it a quadratic
CUBIC_LEADING_TOL = 1e-14
#: roots with an imaginary part below this are real
REAL_ROOT_TOL = 1e-12

# -- materials --------------------------------------------------------------------------

#: the exact Hessians of ARAP and corotated are unbounded where two singular values of F
#: sum to 0 (an element the rig collapses: a joint scaled to zero gives F = 0, and the
#: twist eigenvalue 1 - 2 / (sigma_i + sigma_j) is -inf, then NaN); there the sum is
#: taken at this distance from 0 (dimensionless, like F), which leaves the eigenvalue at
#: about -2e8 times the stiffness: finite and indefinite, so Newton projects the element,
#: and small enough that the eigendecomposition of the "mass" projection keeps 8 digits
#: for its other eigenvalues. No bundled shot has a pair sum below 1e-3.
PAIR_SUM_FLOOR = 1e-8

# -- the dials (secondary/dials.py) ----------------------------------------------------

#: a constrained mode with ``w^2`` below this fraction of the largest ``K_ii / m_i`` is a
#: free (rigid) motion the rig does not hold: no jiggle frequency. Round-off leaves a
#: rigid mode within 2e-16 of it (measured, dense and Lanczos, on box beams of 351 and
#: 1875 dofs), and the first mode of a beam 8 times as long as it is thick, 12 tets
#: along, is at 3e-5; one a hundred times as finely meshed and a fifth as thick would
#: still be near 1e-10. Higher would refuse very slender, fine bodies; lower, mistake
#: round-off for a frequency
FREE_MODE_TOLERANCE = 1e-12
#: the consistent-mass mode's subspace iteration factorises ``K + sigma M`` with
#: ``sigma`` this fraction of the largest ``K_ii / m_i`` (positive definite where the
#: rig leaves a rigid motion, and too small to change the lowest mode's convergence);
#: the shift-inverse Lanczos of the constrained eigenmodes
#: (:func:`secondary.subspace.constrained_eigs.constrained_lowest_modes`) shifts by the same
MODE_SHIFT = 1e-8
#: that iteration stops when ``w^2`` changes by less than this fraction between
#: iterations (w^2 to about 10 digits, far more than a dial needs; looser would save an
#: iteration or two, and tests/secondary/test_dials.py asks 1e-9 of the dense answer) ...
CONSISTENT_MODE_RTOL = 1e-10
#: ... or after this many iterations (from the lumped-mass modes it takes a few)
CONSISTENT_MODE_ITERATIONS = 50

# -- performance ------------------------------------------------------------------------

#: elements per block in batched small-matrix work (Hessians, assembly): the
#: (block, 9, 9) and (block, 12, 12) temporaries stay in cache (2.5x faster than one
#: pass over 20k elements here)
ELEMENT_BLOCK = 2048

#: a secant pair ``(s, y)`` corrects a kept factorisation (``NewtonSettings.secant_memory``)
#: only where ``s.y > SECANT_CURVATURE |s| |y|``: positive curvature along the step, so the
#: corrected inverse stays positive definite (pairs across negative curvature are skipped)
SECANT_CURVATURE = 1e-12

#: a kept (stale) factorisation's step is not taken where less than this fraction of it
#: could be: where the inversion-free bound or the line search would cut it shorter, or
#: after it was taken that short, Newton refactorises instead. Each frame of a walking
#: character on a neo-Hookean voxel mesh started with 2 to 4 stale steps cut to 2e-4 to
#: 0.02 of their length before a fresh Hessian finished the frame (cesium_40k, frames
#: 1-12: 88 -> 70 iterations, the same 12 factorisations); on the softer fish the
#: largest frame went from 9.7 to 7.8 s (636 factorisations instead of 709). At 0.5 the
#: softer fish's largest frame took 11.2 s (bench/README.md)
STALE_MIN_ALPHA = 0.25
