"""``ReducedSolver``: complementary dynamics in a subspace, with ``Solver``'s interface.

Per frame ``u_c = B z`` with ``z`` minimising the backward-Euler step energy restricted
to the subspace; ``C B = 0``, so the constraint holds by construction (no KKT solve).
Two energies (:class:`ReducedSettings` ``cubature``):

``"clusters"`` (skinning eigenmodes)
    :class:`ClusteredEnergy`: the exact quadratic part plus one cubature point per
    cluster; a frame costs ``O(d^2 + K)`` per iteration, independent of the tet count.
``"all_tets"``
    :class:`ProjectedEnergy`: every tet, exact, ``O(t d + n d^2)`` per iteration.

and two solves (``method``): ``"local_global"`` (ARAP with clusters: cluster rotations,
then one prefactored ``q x q`` solve with three right-hand sides) and ``"newton"``
(projected Newton with a backtracking line search, any material). The iteration
policy is a fixed count (``iterations``) or a threshold on the change of the reduced
coordinates (``tolerance``: the root-mean-square change of ``u_c`` over the body's
size, ``|dz| / sqrt(mass) / size`` since ``B`` is M-orthonormal).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..constraint import OrthonormalConstraint
from ..elastic import inverted_elements
from ..interventions import describe_failure
from ..leaking import leaking_weights
from ..solver import SimulationError, check_rig_displacement
from ..tolerances import ZERO_DISPLACEMENT

from .basis import Subspace, SubspaceError, constraint_image, constraint_matrix
from .iterations import local_global, newton
from .projected_energy import ProjectedEnergy
from .reduced_energy import ClusteredEnergy
from .reduced_frame import ReducedFrame, ReducedStepResult

__all__ = ["ReducedSolver", "ReducedSettings", "ReducedFrame", "ReducedStepResult",
           "RIG_FIT_TOLERANCE"]

#: a rig displacement is taken as ``J p - X`` (the cheap route of the rig's terms) when
#: the least-squares ``p`` reproduces the rig's positions to this fraction (as
#: ``secondary bench`` decides which rigs have parameters)
RIG_FIT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ReducedSettings:
    """How the reduced problem of each step is solved.

    Attributes
    ----------
    method : str
        ``"local_global"`` (ARAP with cluster cubature only) or ``"newton"``.
    cubature : str
        ``"clusters"`` (skinning eigenmodes) or ``"all_tets"`` (any subspace, exact).
    iterations : int or None
        A fixed number of iterations per step; None iterates to ``tolerance``.
    tolerance : float
        Stop when an iteration changes ``u_c`` by at most this fraction of the body's
        size (root mean square over the mass).
    max_iterations : int
        Cap when iterating to the tolerance.
    exact_rotations : bool
        Local-global: cluster rotations by SVD at every iteration instead of the
        warm-started Rayleigh-Ritz step (same fixed point, slower).
    acceleration : int
        Local-global: Anderson acceleration over this many past iterates (0: plain).
    armijo : float
        Newton's sufficient-decrease constant (the line search gives up below
        ``SolverSettings.newton.min_step``, as in the full space).
    gap_correction : bool
        Cluster cubature (default on): subtract its second-order stiffness gap against the
        exact energy (:class:`~secondary.subspace.cubature_gap.CubatureGap`), measured once
        when the solver is built; no cost per iteration beyond a ``3q x 3q`` product.
    """

    method: str = "local_global"
    cubature: str = "clusters"
    iterations: int | None = None
    tolerance: float = 1e-6
    max_iterations: int = 200
    exact_rotations: bool = False
    acceleration: int = 5
    armijo: float = 1e-4
    gap_correction: bool = True

    def __post_init__(self):
        if self.method not in ("local_global", "newton"):
            raise ValueError(f"method must be 'local_global' or 'newton', got {self.method!r}")
        if self.cubature not in ("clusters", "all_tets"):
            raise ValueError(f"cubature must be 'clusters' or 'all_tets', got {self.cubature!r}")
        if self.iterations is not None and self.iterations < 1:
            raise ValueError(f"iterations must be positive or None, got {self.iterations}")
        if not self.tolerance > 0 or self.max_iterations < 1:
            raise ValueError("tolerance must be positive and max_iterations at least 1")

    @property
    def policy(self) -> str:
        """The iteration policy as the report says it."""
        if self.iterations is not None:
            return f"fixed {self.iterations} iterations"
        return (f"until change <= {self.tolerance:g} of the body size "
                f"(at most {self.max_iterations})")

    def as_dict(self) -> dict:
        return {k: getattr(self, k) for k in self.__dataclass_fields__} | {"policy": self.policy}


class ReducedSolver:
    """Complementary dynamics of a tet mesh in a reduced subspace.

    :meth:`step` (``u_r`` and/or the rig parameters ``p``) returns a
    :class:`ReducedStepResult` like :meth:`secondary.Solver.step` (``u_c`` in full
    space); :meth:`advance` is the same frame without any full-space vector (a
    :class:`ReducedFrame` with ``z``; map it with :class:`RenderMap`). Given ``p`` with
    ``u_r = J p - X`` (an LBS rig with affine handles), a frame costs ``O(p (d + K))`` for
    the rig's terms; given ``u_r`` alone, its parameters are fitted (``O(nnz J)``) and used
    when they reproduce it (:data:`RIG_FIT_TOLERANCE`), else ``O(n d)``.

    With stiffness damping (``settings.stiffness_damping``, e.g. from a damping ratio)
    the cluster cubature damps with the rest reduced stiffness ``B^T K0 B``, not turned
    with each cluster as the full space turns each tet's (``K_R``), so where the rig
    turns the body far from its rest pose the secondary motion is damped differently:
    with one cluster per tet in the whole constrained space, otherwise equal to the full
    solve to 1e-8, a twisting bar's motion differs by 2e-2 of its size (0.16 with
    ``rest_shape="rig"``). Turning it per cluster would cost ``O(K q^2)`` a step (the
    contraction alone 5.5 ms at 16 modes and 100 clusters, where a whole local-global
    frame takes 0.7 ms). ``"all_tets"`` is the full space's incremental potential and
    damps as it does.

    Parameters
    ----------
    mesh : TetMesh
    material : secondary.materials.Material
    J : (3n, p) array or sparse matrix
        Rig Jacobian (also lets :meth:`step` take the rig's parameters).
    settings : SolverSettings
        As for :class:`secondary.Solver` (``linear_solver`` unused; of ``newton`` only
        ``min_step``, the line search's).
    subspace : Subspace
        Built for this mesh, rig and settings (checked: ``C B = 0``).
    reduced : ReducedSettings

    Raises
    ------
    SubspaceError
        When the subspace does not fit the mesh or violates this rig's constraint.
    """

    def __init__(self, mesh, material, J, settings, subspace: Subspace,
                 reduced: ReducedSettings = ReducedSettings()):
        if (subspace.n_vertices, subspace.n_tets) != (mesh.n_vertices, mesh.n_tets):
            raise SubspaceError(f"the subspace was built on a mesh of {subspace.n_vertices} "
                                f"vertices and {subspace.n_tets} tets, this one has "
                                f"{mesh.n_vertices} and {mesh.n_tets}: rebuild it")
        if settings.integrator != "backward_euler":
            raise ValueError(f"the reduced solve integrates with backward Euler only, the "
                             f"settings ask for {settings.integrator!r}")
        self.mesh, self.material, self.settings = mesh, material, settings
        self.subspace, self.reduced = subspace, reduced
        self.substeps = settings.frame_substeps
        self.leaking = leaking_weights(mesh) if settings.momentum_leaking else None
        C, self.M, masses = constraint_matrix(mesh, J, settings, leaking=self.leaking)
        # the constraint as the full-space solver reports it (rows kept, rows dropped),
        # its norm and C B computed once
        self.constraint = OrthonormalConstraint.from_matrix(C)
        self._C_norm = self.constraint.C_norm
        self._CB = constraint_image(C, subspace.Y if subspace.kron else subspace.B,
                                    subspace.kron)
        self.basis_residual = subspace.check_constraint(C, C_norm=self._C_norm, CB=self._CB)
        self.J = sp.csr_matrix(J)
        self._X = mesh.X.ravel()
        clusters = reduced.cubature == "clusters"
        if clusters and not subspace.kron:
            raise SubspaceError("cluster cubature needs a skinning-eigenmode subspace: use "
                                "cubature 'all_tets' with linear modes")
        if clusters:
            self.energy = ClusteredEnergy(mesh, material, subspace, self.M, settings, self.J,
                                          gap_correction=reduced.gap_correction)
        else:
            self.energy = ProjectedEnergy(mesh, material, subspace, self.M, settings)
        if reduced.method == "local_global" and not self.energy.lg_ready:
            raise ValueError("local-global steps need the ARAP material and cluster cubature: "
                             "use method 'newton'")
        self._fit = None  # pinv(J^T J), for rig parameters from a rig displacement
        self.size = mesh.diameter
        self._scale = np.sqrt(masses.sum()) * self.size  # |dz| -> rms change / size
        basis = subspace.Y if subspace.kron else subspace.B
        self._gram = basis.T @ basis
        self.reset()

    @property
    def backend(self) -> str:
        """What solves each step: a dense solve in the reduced coordinates."""
        return f"dense {self.subspace.dim}-dof subspace ({self.reduced.method})"

    # ------------------------------------------------------------------ state

    def _rig(self, u_r, rig_params):
        """The rig's terms for the energy, from ``u_r`` or from ``J p - X``."""
        if rig_params is not None:
            p = np.asarray(rig_params, dtype=float).ravel()
            if p.shape != (self.J.shape[1],):
                raise ValueError(f"rig parameters have {p.size} values, the rig Jacobian has "
                                 f"{self.J.shape[1]} columns")
            if u_r is not None and not self._checked:
                ur = self._check(u_r)
                dev = np.linalg.norm(self.J @ p - self._X - ur)
                if dev > 1e-9 * (np.linalg.norm(ur) + self.size):
                    raise ValueError("the rig parameters do not give the rig displacement "
                                     f"(|J p - X - u_r| = {dev:.3e}): pass u_r alone")
                self._checked = True
            if isinstance(self.energy, ClusteredEnergy):
                return self.energy.rig_terms_from_parameters(p)
            u_r = self.J @ p - self._X
        u_r = self._check(u_r)
        if isinstance(self.energy, ClusteredEnergy):
            p = self._parameters_of(u_r)
            if p is not None:  # the rig's shape is J p: the O(p (q + K)) route
                return self.energy.rig_terms_from_parameters(p)
        return self.energy.rig_terms(u_r)

    def _parameters_of(self, u_r: np.ndarray):
        """(p,) the rig parameters with ``J p = X + u_r`` (least squares through the
        normal equations, ``O(nnz J)``), or None when that leaves more than
        :data:`RIG_FIT_TOLERANCE` of the positions (a point cache outside the rig's span:
        then the rig's terms come from ``u_r`` through an ``O(n q)`` operator)."""
        if self._fit is None:
            JtJ = np.asarray((self.J.T @ self.J).todense())
            w, V = np.linalg.eigh(JtJ)
            keep = w > 1e-12 * max(w.max(), np.finfo(float).tiny)
            self._fit = (V[:, keep] / w[keep]) @ V[:, keep].T  # pinv(J^T J)
        x = self._X + u_r
        p = self._fit @ (self.J.T @ x)
        if np.linalg.norm(self.J @ p - x) <= RIG_FIT_TOLERANCE * np.linalg.norm(x):
            return p
        return None

    def _check(self, u_r) -> np.ndarray:
        return check_rig_displacement(u_r, self.mesh.n_dofs)

    def reset(self, u_r0=None, rig_params=None, velocity=None, intervention=None,
              note=None) -> None:
        """Start at rest on the rig pose (``u_r0`` or ``J p - X``), zero velocity;
        ``intervention`` and ``note`` are reported with the next frame (as
        :meth:`secondary.Solver.reset`).

        Raises
        ------
        ValueError
            For a ``velocity``: the subspace starts at rest only (use ``preroll``).
        """
        if velocity is not None and np.any(np.asarray(velocity) != 0):
            raise ValueError("the reduced solve starts at rest only: use preroll instead of "
                             "initial_velocity 'rig' with a subspace")
        self._pending, self._pending_notes = [], []
        self.note_intervention(intervention, note)
        self._checked = False
        if u_r0 is None and rig_params is None:
            u_r0 = np.zeros(self.mesh.n_dofs)
        self._last_rig = _copies(u_r0, rig_params)
        terms = self._rig(u_r0, rig_params)
        self.energy.reset(terms)
        self._terms = terms

    # ------------------------------------------------------------------ stepping

    def advance(self, u_r=None, rig_params=None) -> ReducedFrame:
        """Simulate one frame in reduced coordinates only (no full-space vector)."""
        t0 = time.perf_counter()
        if u_r is None and rig_params is None:
            raise ValueError("give the rig displacement u_r or the rig parameters")
        terms = self._rig(u_r, rig_params)
        substeps = self.substeps
        h = self.settings.time_step / substeps
        its, failure, change, max_dE, flattened = 0, None, 0.0, -np.inf, 0
        for s in range(1, substeps + 1):
            w = s / substeps
            step_terms = terms if s == substeps else _lerp(self._terms, terms, w)
            z0 = self.energy.begin_step(h, step_terms)
            flattened = max(flattened, self.energy.flattened)
            if self.reduced.method == "local_global":
                z, k, reason, change = self._local_global(z0)
            else:
                z, k, reason, change, dE = self._newton(z0)
                max_dE = max(max_dE, dE)
            if not np.all(np.isfinite(z)):
                raise SimulationError("the reduced solve produced NaN or infinite values")
            self.energy.end_step(z, h)
            its += k
            failure = failure or reason
        self._terms = terms
        self._last_rig = _copies(u_r, rig_params)  # for rig_jump, computed when asked
        z = self.energy.Z.ravel().copy() if isinstance(self.energy, ClusteredEnergy) \
            else self.energy.z.copy()
        return ReducedFrame(z=z, iterations=its, converged=failure is None, change=change,
                            max_energy_change=float(max_dE) if np.isfinite(max_dE) else 0.0,
                            flattened=flattened, seconds=time.perf_counter() - t0,
                            failure=failure)

    def _local_global(self, Z):
        """:func:`.iterations.local_global` on this solver's energy and policy."""
        return local_global(self.energy, Z, self.reduced, self._scale)

    def _newton(self, z):
        """:func:`.iterations.newton` on this solver's energy and policy."""
        return newton(self.energy, z, self.reduced, self._scale,
                      self.settings.newton.min_step)

    def note_intervention(self, intervention, note=None) -> None:
        """Report ``intervention`` (a name) and ``note`` (a warning) with the next frame."""
        if intervention:
            self._pending.append(intervention)
        if note:
            self._pending_notes.append(note)

    def rig_jump(self, u_r) -> float:
        """How far, in body sizes, the rig moves a sim vertex since the last frame (of
        :meth:`step` or :meth:`advance`, or the pose of :meth:`reset`)."""
        off = np.asarray(u_r, dtype=float).ravel() - self._rig_displacement(*self._last_rig)
        return float(np.max(np.linalg.norm(off.reshape(-1, 3), axis=1))) / self.size

    def step(self, u_r=None, rig_params=None):
        """Simulate one frame; a :class:`secondary.StepResult` with ``u_c`` (3n,).

        Raises
        ------
        SimulationError
            When the reduced solve gives NaN or a displacement larger than allowed.
        """
        t0 = time.perf_counter()
        frame = self.advance(u_r, rig_params)
        u_c = self.subspace.displacement(frame.z)
        disp = float(np.max(np.linalg.norm(u_c.reshape(-1, 3), axis=1))) / self.size
        if not disp <= self.settings.max_displacement:
            raise SimulationError("the secondary motion grew larger than the body "
                                  f"({disp:.3g} of its size) in the subspace")
        # a u_c at round-off (a rigid or in-span motion) has no meaningful direction
        residual = self.constraint_residual(frame.z) if disp > ZERO_DISPLACEMENT else 0.0
        rig = (u_r, rig_params)
        interventions, warnings = self._pending, self._pending_notes
        self._pending, self._pending_notes = [], []
        if frame.failure == "line_search":
            interventions.append("unconverged")
            warnings.append(f"{describe_failure('line_search')} in the reduced Newton solve "
                            f"(a step of {frame.change:.2e} of the body size): kept the last "
                            "iterate")
        elif frame.failure is not None:
            interventions.append("unconverged")
            warnings.append(
                f"the reduced solve did not reach its tolerance within {frame.iterations} "
                f"iterations (last change {frame.change:.2e} of the body size)")
        return ReducedStepResult(
            z=frame.z, change=frame.change, inverted_count=lambda: self._inverted(u_c, rig),
            u_c=u_c, iterations=frame.iterations, converged=frame.converged,
            substeps=self.substeps, constraint_residual=residual,
            secondary_displacement=disp, max_energy_change=frame.max_energy_change,
            seconds=time.perf_counter() - t0, factorizations=0, flattened=frame.flattened,
            warnings=warnings, interventions=interventions, indicator=frame.indicator,
            corrected=frame.corrected)

    # ------------------------------------------------------------------ checkpoints

    def get_state(self) -> dict:
        """Everything the next frame depends on, ``{name: array}`` (copies)."""
        arrays = self.energy.state()
        terms = self._terms if isinstance(self._terms, tuple) else (self._terms,)
        state = {f"energy_{i}": a for i, a in enumerate(arrays)}
        state.update({f"rig_{i}": np.array(a, dtype=float) for i, a in enumerate(terms)})
        return state

    def set_state(self, state: dict) -> None:
        """Continue from a state of :meth:`get_state` (of a solver built the same way).

        Raises
        ------
        ValueError
            A field is missing, has the wrong shape or non-finite values.
        """
        current = self.get_state()
        for name, a in current.items():
            if name not in state:
                raise ValueError(f"reduced solver state: missing {name!r}")
            b = np.asarray(state[name], dtype=float)
            if b.shape != a.shape or not np.all(np.isfinite(b)):
                raise ValueError(f"reduced solver state: {name!r} has shape {b.shape} "
                                 f"(expected {a.shape}) or non-finite values")
        n_energy = sum(1 for k in current if k.startswith("energy_"))
        self.energy.restore([np.asarray(state[f"energy_{i}"], float) for i in range(n_energy)])
        terms = [np.array(state[k], dtype=float) for k in current if k.startswith("rig_")]
        self._terms = tuple(terms) if isinstance(self._terms, tuple) else terms[0]

    def drop_factorization(self) -> None:
        """Nothing to drop: the reduced system is refactorised only when ``h`` changes."""

    def constraint_residual(self, z) -> float:
        """``|C B z| / (|C| |B z|)`` from small precomputed matrices."""
        nb = float(np.sqrt(max(self._quadratic_gram(z), 0.0)))
        if nb == 0.0 or self._C_norm == 0.0:
            return 0.0
        return float(np.linalg.norm(self._CB @ z) / (self._C_norm * nb))

    def _quadratic_gram(self, z):
        if self.subspace.kron:
            Z = z.reshape(-1, 3)
            return float(np.sum(Z * (self._gram @ Z)))
        return float(z @ (self._gram @ z))

    def _rig_displacement(self, u_r, rig_params) -> np.ndarray:
        """(3n,) ``u_r``, or ``J p - X`` from the rig parameters."""
        if u_r is not None:
            return self._check(u_r)
        return self.J @ np.asarray(rig_params, dtype=float).ravel() - self._X

    def _inverted(self, u_c, rig) -> int:
        """Tets with ``det F <= 0`` at the end of the frame, counted as the full space
        counts them (:func:`secondary.elastic.inverted_elements`): from the rest shape,
        or from the rig's shape with ``rest_shape="rig"`` (so that a tet the rig itself
        turns inside out is not counted, nor one it flattens)."""
        u_r = self._rig_displacement(*rig)
        x_r = self._X + u_r
        x_ref = x_r if self.settings.rest_shape == "rig" else None
        return len(inverted_elements(self.mesh, x_r + u_c, x_ref))

    def describe(self) -> dict:
        """What the report should say about this solver."""
        if self.reduced.cubature == "clusters":
            energy = "exact quadratic part over all tets, remainder at one point per cluster"
            if self.energy.gap is not None:
                energy += ("; the clusters' second-order stiffness gap against the exact "
                           "energy subtracted in the body's frame")
            if self.settings.stiffness_damping > 0:
                energy += ("; stiffness damping with the rest stiffness (not turned with "
                           "each cluster as the full space turns each tet's)")
        else:
            energy = "every tet (exact)"
        return self.subspace.describe() | {
            "solve": self.reduced.as_dict(), "energy": energy,
            "basis_constraint_residual": self.basis_residual}


def _copies(*arrays):
    return tuple(None if a is None else np.array(a, dtype=float) for a in arrays)


def _lerp(a, b, w):
    if isinstance(a, tuple):
        return tuple((1.0 - w) * x + w * y for x, y in zip(a, b))
    return (1.0 - w) * a + w * b
