"""``Solver``: complementary dynamics of one body, stepped one frame at a time.

Each frame, given the rig displacement ``u_r`` of the sim vertices (and the rig
Jacobian ``J`` fixed at construction),

    u_c = argmin E(u_r + u_c)   subject to   C u_c = 0,   C = J^T M  (or J^T M Phi)

where ``E`` is the incremental potential of a backward-Euler or BDF2 step
(:mod:`secondary.integrators`). Everything that is constant over a shot (mass matrix,
rest shapes, the orthonormalised constraint, the sparsity pattern and symbolic
factorisation) is built once here; ``step`` is the cheap part.

Numerical trouble is handled, not written out, and every intervention is named in the
frame's :class:`StepResult` (``interventions``):

- ``"rig_cut"``: the rig jumped (a camera cut, a teleport: some sim vertex's rig
  displacement changed by more than ``rig_cut`` body sizes in one frame); the secondary
  motion restarts there, at rest on the rig, so that the jump's own velocity does not
  carry on.
- ``"substeps"``: a frame whose Newton solves failed (no convergence, NaN, a line search
  that cannot descend, a blow-up) was re-run from the same state with twice the
  substeps, up to ``max_substeps``.
- ``"unconverged"``: at ``max_substeps`` it still did not converge; its last (finite)
  iterate is kept. One that is not finite or blows up raises :class:`SimulationError`.

A blow-up is a secondary displacement larger than ``max_displacement`` times the rig's
deformed size in a solve that did not converge (or more than ``BLOW_UP_LIMIT`` times
that in any solve): a large, smooth, converged motion is kept.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .constraint import KKTSolver, OrthonormalConstraint
from .body import MASS_TYPES, make_body
from .incremental_potential import IncrementalPotential
from .integrators import INTEGRATORS, step_form
from .kernels import active_kernels, set_threads
from .interventions import describe_failure, rig_cut_note
from .leaking import leaking_weights
from .linsolve import make_spd_solver
from .newton import NewtonSettings, newton
from .solver_state import SolverState
from .stepping import StepResult, rig_displacement_of
from .tolerances import BLOW_UP_LIMIT, DEFAULT_RIG_CUT, ZERO_DISPLACEMENT

__all__ = ["Solver", "SolverSettings", "StepResult", "SimulationError"]




def check_rig_displacement(u_r, n_dofs: int) -> np.ndarray:
    """``u_r`` as a float (N,) vector, or ValueError naming what is wrong (its size, or
    NaN / infinite values)."""
    u_r = np.asarray(u_r, dtype=float).ravel()
    if u_r.shape != (n_dofs,):
        raise ValueError(f"rig displacement has {u_r.size} values, expected {n_dofs}")
    if not np.all(np.isfinite(u_r)):
        raise ValueError("rig displacement contains NaN or infinite values")
    return u_r


class SimulationError(RuntimeError):
    """A frame could not be simulated (NaN or blow-up even with the most substeps)."""


@dataclass(frozen=True)
class SolverSettings:
    """How a body is simulated.

    Attributes
    ----------
    time_step : float
        Seconds per frame (1 / frames per second).
    substeps : int
        Time steps per frame (the rig is interpolated linearly in between).
    max_substeps : int
        Substeps are doubled up to this many for a frame that fails.
    integrator : str
        ``"backward_euler"`` (default: first order, numerically damped, more so at low
        frame rates) or ``"bdf2"`` (second order, far less damped; see
        :mod:`secondary.integrators`).
    max_time_step : float or None
        Seconds: take at least ``ceil(time_step / max_time_step)`` substeps a frame, so
        that the damping of backward Euler does not depend on the frame rate. None: no
        bound. Retries still double up to ``max_substeps`` (none past it); a bound that
        asks for more than ``max_substeps`` substeps is refused (ValueError).
    rig_cut : float or None
        A rig displacement that changes by more than this many body sizes (bounding-box
        diagonals at rest) within one frame, at any sim vertex, is a jump: the secondary
        motion restarts (``"rig_cut"``). None: never.
    threads : int
        Threads of the compiled element loops (default 1, like the BLAS). Results are
        bit-identical for every count (each element is computed alone, sums are taken
        in element order afterwards); no effect on the numpy kernels.
    newton : NewtonSettings
    linear_solver : str
        ``"auto"``, ``"cholmod"`` or ``"superlu"``.
    density : float
        kg/m^3.
    mass : str
        ``"lumped"`` (default) or ``"consistent"``.
    momentum_leaking : bool
        Weight the constraint by the Poisson leaking weights (0 on the surface).
    gravity : (3,) float or None
        Acceleration in m/s^2; None (the default) for no gravity.
    mass_damping, stiffness_damping : float
        Rayleigh damping of the secondary motion: ``alpha`` (1/s), ``beta`` (s).
    max_displacement : float
        A secondary displacement above this fraction of the rig's deformed size (the
        bounding-box diagonal of the rig's shape, at least the rest one) in a solve that
        did not converge is a blow-up; so is one above ``BLOW_UP_LIMIT`` times it.
    rest_shape : str
        ``"rest"`` (default: the paper's) measures strain from the rest shape, so the
        physics also relaxes the rig's own deformation; ``"rig"`` measures it from the
        rig's shape of each step, so only the secondary motion is elastic.
    """

    time_step: float
    substeps: int = 1
    max_substeps: int = 16
    newton: NewtonSettings = NewtonSettings()
    linear_solver: str = "auto"
    density: float = 1000.0
    mass: str = "lumped"
    momentum_leaking: bool = False
    gravity: tuple | None = None
    mass_damping: float = 0.0
    stiffness_damping: float = 0.0
    max_displacement: float = 1.0
    rest_shape: str = "rest"
    integrator: str = "backward_euler"
    max_time_step: float | None = None
    rig_cut: float | None = DEFAULT_RIG_CUT
    threads: int = 1

    def __post_init__(self):
        if not self.time_step > 0:
            raise ValueError(f"time_step must be positive, got {self.time_step}")
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {', '.join(INTEGRATORS)}, got "
                             f"{self.integrator!r}")
        if self.max_time_step is not None and not self.max_time_step > 0:
            raise ValueError(f"max_time_step must be positive, got {self.max_time_step}")
        if self.rig_cut is not None and not self.rig_cut > 0:
            raise ValueError(f"rig_cut must be positive (or None), got {self.rig_cut}")
        if not (isinstance(self.threads, (int, np.integer)) and self.threads >= 1):
            raise ValueError(f"threads must be a whole number >= 1, got {self.threads!r}")
        if self.substeps < 1 or self.max_substeps < self.substeps:
            raise ValueError(f"need 1 <= substeps <= max_substeps, got {self.substeps}, "
                             f"{self.max_substeps}")
        if self.max_time_step is not None and self._bound_ratio > self.max_substeps:
            raise ValueError(f"max_time_step {self.max_time_step:g} s asks for more than "
                             f"max_substeps ({self.max_substeps}) substeps a frame")
        if self.mass not in MASS_TYPES:
            raise ValueError(f"mass must be 'lumped' or 'consistent', got {self.mass!r}")
        if self.mass_damping < 0 or self.stiffness_damping < 0:
            raise ValueError("damping coefficients must be nonnegative")
        if not np.all(np.asarray(self.density) > 0):
            raise ValueError("density must be positive")

    @property
    def _bound_ratio(self) -> float:
        # a ratio that is a whole number up to round-off stays that number
        return float(self.time_step) / self.max_time_step * (1.0 - 1e-12)

    @property
    def frame_substeps(self) -> int:
        """Substeps of a frame's first attempt: ``substeps``, or more (at most
        ``max_substeps``) where ``max_time_step`` asks for them."""
        if self.max_time_step is None:
            return self.substeps
        return max(self.substeps, int(np.ceil(self._bound_ratio)))

    def as_dict(self) -> dict:
        d = {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "newton"}
        d["newton"] = dict(vars(self.newton))
        d["kernels"] = active_kernels()  # numba or numpy: they agree to round-off
        if self.gravity is not None:
            d["gravity"] = [float(g) for g in self.gravity]
        if np.ndim(self.density):
            d["density"] = "per-element"
        return d


class Solver(SolverState):
    """Complementary dynamics of a tet mesh driven by a rig.

    Parameters
    ----------
    mesh : TetMesh or SurfaceMesh
        The sim mesh at rest (metres): a tet mesh (FEM), or a triangle surface (cloth,
        ears, capes) simulated as mass-springs.
    material : secondary.materials.Material, or MassSpring for a SurfaceMesh
        (``settings.density`` is then an areal density, kg/m^2)
    J : (3n, p) array or sparse matrix
        Rig Jacobian ``du_r/dp`` on the sim vertices (constant over the shot).
    settings : SolverSettings
    """

    def __init__(self, mesh, material, J, settings: SolverSettings):
        self.mesh = mesh
        self.material = material
        self.settings = settings
        self.body = make_body(mesh, material, settings.density, settings.mass)
        self.elastic = self.body.elastic
        self.M = self.body.M
        J = sp.csr_matrix(J) if sp.issparse(J) else np.asarray(J, dtype=float)
        if J.shape[0] != mesh.n_dofs:
            raise ValueError(f"rig Jacobian has {J.shape[0]} rows, the sim mesh has "
                             f"{mesh.n_dofs} dofs (3 per vertex)")
        self.J = J
        MJ = self.M @ J
        if settings.momentum_leaking:
            self.leaking = leaking_weights(mesh)
            MJ = sp.diags(np.repeat(self.leaking, 3)) @ MJ
        else:
            self.leaking = None
        C = MJ.T
        self.constraint = OrthonormalConstraint.from_matrix(C)
        self.linear_solver = make_spd_solver(settings.linear_solver)
        self.kkt = KKTSolver(self.constraint, self.linear_solver)
        f_ext = None
        if settings.gravity is not None:
            g = np.asarray(settings.gravity, dtype=float).reshape(3)
            f_ext = self.M @ np.tile(g, mesh.n_vertices)
        self.potential = IncrementalPotential(
            self.elastic, mesh.X.ravel(), self.M, external_force=f_ext,
            mass_damping=settings.mass_damping, stiffness_damping=settings.stiffness_damping,
            element_mass=self.body.element_mass, rest_shape=settings.rest_shape)
        self.size = mesh.diameter
        self._factored_h = None  # the effective step of the kept factorisation
        self.contact = None
        self.reset()

    def attach_contact(self, contact) -> None:
        """Add a contact term (:class:`secondary.contact.ContactPotential`) to every
        step's energy: each step then starts from the largest collision-free fraction of
        the last ``u_c`` and its line search from the largest collision-free step. Its
        stiffness rule takes the body's size and mean mass per dof from here."""
        self.contact = contact
        self.potential.contact = contact
        contact.mean_mass = float(np.mean(self.M.diagonal()))
        contact.size = max(contact.size, self.size)

    @property
    def backend(self) -> str:
        """Name of the sparse linear solver in use."""
        return self.linear_solver.name

    def reset(self, u_r0: np.ndarray | None = None, velocity: np.ndarray | None = None,
              intervention: str | None = None, note: str | None = None, *,
              rig_params: np.ndarray | None = None) -> None:
        """Start the secondary motion afresh: the body on the rig pose ``u_r0`` (N,) (m)
        or ``rig_params`` (:mod:`secondary.stepping`; neither: at rest),
        with no secondary displacement, moving with the rig at ``velocity`` (N,) (m/s;
        None: at rest). There is no earlier state (BDF2's first step is a
        backward-Euler one). ``intervention`` (a name) and ``note`` (its warning) are reported
        with the next frame (:meth:`note_intervention`).
        """
        N = self.mesh.n_dofs
        if rig_params is not None:
            u_r0 = rig_displacement_of(self.J, self.mesh.X, u_r0, rig_params)
        u_r0 = np.zeros(N) if u_r0 is None else self._check(u_r0)
        v0 = np.zeros(N) if velocity is None else self._check(velocity)
        self.u = u_r0.copy()
        self.v = v0.copy()
        self.u_c = np.zeros(N)
        self.u_r = u_r0.copy()
        self.u_prev, self.v_prev, self.u_c_prev = self.u.copy(), self.v.copy(), np.zeros(N)
        self.h_prev = 0.0
        self._pending, self._pending_notes = [], []
        self.note_intervention(intervention, note)
        if self.contact is not None:
            self.contact.hold()

    def note_intervention(self, intervention: str | None, note: str | None = None) -> None:
        """Report ``intervention`` (a name, for :attr:`StepResult.interventions`) and
        ``note`` (a warning) with the next frame (done by its caller, such as a restart
        after a rig cut)."""
        if intervention:
            self._pending.append(intervention)
        if note:
            self._pending_notes.append(note)

    def rig_jump(self, u_r: np.ndarray) -> float:
        """How far, in body sizes, the rig moves a sim vertex from the last frame to the
        rig displacement ``u_r`` (N,): ``max_i |u_r - u_r,n|_i / size``. Above
        ``settings.rig_cut`` :meth:`step` restarts."""
        off = np.asarray(u_r, dtype=float).ravel() - self.u_r
        return float(np.max(np.linalg.norm(off.reshape(-1, 3), axis=1))) / self.size

    def _check(self, u_r) -> np.ndarray:
        return check_rig_displacement(u_r, self.mesh.n_dofs)

    def _state(self):
        return {name: np.copy(getattr(self, name)) for name in self.STATE_FIELDS}

    def _restore(self, state):
        for name, a in state.items():
            setattr(self, name, np.copy(a) if np.ndim(a) else float(a))

    def _rig_size(self, ur: np.ndarray) -> float:
        """Bounding-box diagonal of the rig's shape ``X + ur``, at least the rest one (m)."""
        x = self.mesh.X + ur.reshape(-1, 3)
        return max(self.size, float(np.linalg.norm(x.max(axis=0) - x.min(axis=0))))

    def _advance(self, u_r: np.ndarray, substeps: int):
        """Advance one frame in ``substeps`` steps.

        Returns (Newton iterations, factorisations, failure reason or None, largest
        energy change of an accepted step)."""
        h = self.settings.time_step / substeps
        u_r0 = self.u_r
        iterations, factorizations, max_dE = 0, 0, -np.inf
        failure = None
        for s in range(1, substeps + 1):
            ur = u_r0 + (s / substeps) * (u_r - u_r0)
            form = step_form(self.settings.integrator, h, self.h_prev)
            u_pred = form.prediction(self.u, self.v, self.u_prev, self.v_prev)
            contact = self.contact
            if contact is not None:
                contact.begin_step(s / substeps, self.mesh.X.ravel(), ur)
            self.potential.begin_step(form.h, ur, u_pred, form.reference(self.u_c, self.u_c_prev))
            if form.h != self._factored_h:
                # a kept factorisation is of M + h_e^2 K at another effective step (BDF2
                # after its backward-Euler start, or other substeps): its steps would
                # contract slowly (BDF2 at 24 fps: 7 iterations a frame instead of 4)
                self.kkt.ready = False
                self._factored_h = form.h
            x0, res = self.u_c, None
            if contact is not None:
                res, kept = self._free_solve(x0)
                if not kept:
                    if res is not None:  # its work is the step's all the same
                        iterations += res.iterations
                        factorizations += res.factorizations
                    x0, _ = contact.feasible_start(self.u_c)
                    if not contact.kappa:
                        contact.init_stiffness(
                            self.potential.gradient(x0) - contact.gradient(x0), x0)
                    res = None
            if res is None:
                res = newton(self.potential, x0, self.kkt, self.size, self.settings.newton)
            iterations += res.iterations
            factorizations += res.factorizations
            if res.decreases:
                max_dE = max(max_dE, max(res.decreases))
            # Newton keeps Q^T u_c = 0 to the accuracy of its solves, which a stiff
            # material (an ill-conditioned Hessian) can leave at 1e-6; the orthogonal
            # projection onto the constraint restores it to round-off and moves u_c by
            # no more than that residual
            u_c = self.constraint.project(res.x) if self.constraint.n_rows else res.x
            if contact is not None and np.all(np.isfinite(u_c)):
                if contact.max_step(res.x, u_c - res.x) < 1.0:
                    u_c = res.x  # the projection's round-off would cross a collision
                contact.end_step(u_c)
                contact.record_constrained_share(u_c, self.constraint.Q)
            if not np.all(np.isfinite(u_c)):
                return iterations, factorizations, "not_finite", max_dE
            disp = np.max(np.linalg.norm(u_c.reshape(-1, 3), axis=1)) / self._rig_size(ur)
            limit = self.settings.max_displacement
            if disp > BLOW_UP_LIMIT * limit or (disp > limit and not res.converged):
                return iterations, factorizations, "blow_up", max_dE
            if not res.converged and failure is None:
                failure = res.reason
            u_new = ur + u_c
            v_new = form.velocity(u_new, self.u, self.u_prev)
            self.u_prev, self.v_prev, self.u_c_prev = self.u, self.v, self.u_c
            self.u, self.v, self.u_c, self.h_prev = u_new, v_new, u_c, h
        self.u_r = u_r.copy()
        return iterations, factorizations, failure, max_dE

    def _free_solve(self, x0: np.ndarray):
        """The step solved from ``x0`` without the contact term, where the last step
        ended clear of every pair (:meth:`ContactPotential.may_follow`), and whether
        the contact term keeps it as the step's solve with contact
        (:meth:`ContactPotential.follows`: nothing within the barrier's reach around
        it, and the path to it from the last step's end crosses no pair).
        ``(None, False)``: not tried. On the frames where nothing is near, most of a
        shot, this spares every Newton iteration its broad phase and CCD."""
        contact = self.contact
        if not contact.may_follow():
            return None, False
        self.potential.contact = None
        try:
            res = newton(self.potential, x0, self.kkt, self.size, self.settings.newton)
        finally:
            self.potential.contact = contact
        kept = bool(res.converged and np.all(np.isfinite(res.x)) and contact.follows(res.x))
        return res, kept

    def step(self, u_r: np.ndarray | None = None, rig_params: np.ndarray | None = None
             ) -> StepResult:
        """Simulate one frame to the rig displacement ``u_r`` (N,), or to the pose of
        ``rig_params`` (:mod:`secondary.stepping`), and return its result.

        Raises
        ------
        SimulationError
            When the frame is not finite or blows up even at ``max_substeps``.
        """
        t0 = time.perf_counter()
        set_threads(self.settings.threads)
        u_r = self._check(rig_displacement_of(self.J, self.mesh.X, u_r, rig_params))
        cut = self.settings.rig_cut
        if cut is not None:
            jump = self.rig_jump(u_r)
            if jump > cut:
                self.reset(u_r, intervention="rig_cut", note=rig_cut_note(jump, cut))
        interventions, warnings = self._pending, self._pending_notes
        self._pending, self._pending_notes = [], []
        start = self._state()
        if self.contact is not None:
            self.contact.reset_stats()
            kappa = (self.contact.kappa, self.contact.kappa_max)
        substeps = self.settings.frame_substeps
        total_iterations, factorizations = 0, 0
        while True:
            iterations, n_factor, failure, max_dE = self._advance(u_r, substeps)
            total_iterations += iterations
            factorizations += n_factor
            if failure is None:
                break
            if 2 * substeps <= self.settings.max_substeps:
                self._restore(start)
                if self.contact is not None:
                    self.contact.kappa, self.contact.kappa_max = kappa
                    self.contact.forget_path()
                warnings.append(f"{describe_failure(failure)} with {substeps} substep(s): "
                                f"retried with {2 * substeps}")
                if "substeps" not in interventions:
                    interventions.append("substeps")
                substeps *= 2
                continue
            if failure in ("not_finite", "blow_up"):
                self._restore(start)
                raise SimulationError(f"{describe_failure(failure)} even with {substeps} substeps")
            warnings.append(f"{describe_failure(failure)} with {substeps} substeps (the most "
                            "allowed): kept the last iterate")
            interventions.append("unconverged")
            break
        u_c = self.u_c.copy()
        inverted = len(self.elastic.inverted(self.mesh.X.ravel() + self.u))
        disp = float(np.max(np.linalg.norm(u_c.reshape(-1, 3), axis=1)) / self.size)
        # a u_c at round-off (a rigid or in-span motion) has no meaningful direction
        residual = self.constraint.residual(u_c) if disp > ZERO_DISPLACEMENT else 0.0
        return StepResult(
            u_c=u_c, iterations=total_iterations, converged=failure is None,
            substeps=substeps, constraint_residual=residual,
            secondary_displacement=disp, inverted=inverted,
            max_energy_change=float(max_dE) if np.isfinite(max_dE) else 0.0,
            seconds=time.perf_counter() - t0, warnings=warnings, factorizations=factorizations,
            flattened=int(self.potential.flattened), interventions=interventions,
            contact=None if self.contact is None else self.contact.frame_stats())
