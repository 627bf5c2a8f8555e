"""The incremental potential of one implicit time step, as a function of ``u_c``.

With ``u = u_r + u_c`` the total displacement and a prediction ``u_pred`` (plus nothing
else: gravity is a potential):

    E(u_c) = 1/2 |u - u_pred|_M^2 + h^2 (Psi(X + u) - f_ext . u)
             + h/2 |u_c - u_c,ref|^2_(alpha M + beta K_R)

The last term is Rayleigh damping of the secondary motion only (``alpha`` in 1/s on the
mass, ``beta`` in s on the rest stiffness turned with each element, ``K_R = sum_e R_e
K0_e R_e^T`` with ``R_e`` the element's rotation at the start of the step: rotation-aware,
so a rigid rotation of a turned body is not damped), so damping never resists the rig.
Minimising ``E`` is one backward-Euler step with ``u_pred = u_n + h v_n`` and
``u_c,ref = u_c,n``; a BDF2 step has the same form with its own ``h``, prediction and
reference (:mod:`secondary.integrators`). Differences ``E(u_c + a d) - E(u_c)`` are
computed term by term (exactly for the quadratic terms, element by element for the
elastic one) so that a line search can still see decreases near convergence, where
the total energy has no digits left to show them.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .kernels import active_kernels
from .linsolve import NotPositiveDefinite
from .tolerances import FLOOR_TEST_MARGIN, MASS_EIGH_FRACTION, MASS_FLOOR_MARGIN

__all__ = ["IncrementalPotential", "MASS_FLOOR_MARGIN"]



def candidate_elements(Ke: np.ndarray, floor: np.ndarray) -> np.ndarray:
    """Indices of the element matrices ``Ke`` (t, k, k) that may have an eigenvalue
    below ``floor`` (t,): all of them on the numpy path; with the compiled kernels those
    whose Cholesky test at ``floor + FLOOR_TEST_MARGIN |floor|`` fails (a margin far
    above the eigensolver's round-off, so that no element it would change is missed)."""
    if active_kernels() == "numba":
        from .kernels.tets import above_floor

        return np.flatnonzero(~above_floor(np.ascontiguousarray(Ke), np.ascontiguousarray(
            floor, dtype=float), FLOOR_TEST_MARGIN))
    return np.arange(len(Ke))


def floor_candidates(Ke: np.ndarray, floor: np.ndarray):
    """``(cand, w, V)``: the elements of :func:`candidate_elements` and, on the numpy
    path (which decomposes every element to find them), their eigenvalues and
    eigenvectors (None on the compiled path: not computed yet). Both paths give the
    same candidates: those with an eigenvalue at most ``floor + FLOOR_TEST_MARGIN
    |floor|``."""
    cand = candidate_elements(Ke, floor)
    if active_kernels() == "numba":
        return cand, None, None
    w, V = np.linalg.eigh(Ke)
    cand = np.flatnonzero(w.min(axis=1) <= floor + FLOOR_TEST_MARGIN * np.abs(floor))
    return cand, w[cand], V[cand]


class IncrementalPotential:
    """Backward-Euler step energy of a body driven by a rig.

    Parameters
    ----------
    elastic : ElasticEnergy (or any energy with the same methods)
        ``element_energies``, ``gradient``, ``element_hessians``, ``assembler``.
    X : (N,) float
        Rest positions as a dof vector.
    mass : (N, N) sparse matrix
        Mass matrix (kg), lumped (diagonal) or consistent.
    external_force : (N,) float, optional
        Constant external force (N), e.g. gravity ``M g``.
    mass_damping, stiffness_damping : float
        Rayleigh coefficients ``alpha`` (1/s) and ``beta`` (s) of the secondary motion.
    element_mass : (t,) float, optional
        Each element's share of the lumped mass per dof (``rho vol / 4``), for the
        ``"mass"`` projection of :meth:`hessian`.
    rest_shape : str
        ``"rest"``: strain from the rest shape, ``Psi(X + u_r + u_c)`` (the paper's and
        the reference implementation's choice: the physics also relaxes the rig's own
        deformation); ``"rig"``: strain from each step's rig shape ``X + u_r``, so that
        only the secondary motion is elastic (a stiff material follows the rig exactly).
    """

    def __init__(self, elastic, X, mass, external_force=None, mass_damping=0.0,
                 stiffness_damping=0.0, element_mass=None, rest_shape="rest"):
        self.elastic = elastic
        self.X = np.asarray(X, dtype=float).ravel()
        self.M = sp.csr_matrix(mass)
        diag = self.M.diagonal()
        self.lumped = (self.M - sp.diags(diag)).count_nonzero() == 0
        self.m = diag
        asm = elastic.assembler
        self._mass_pos = None if self.lumped else asm.positions(self.M)
        self.f_ext = None if external_force is None else np.asarray(external_force, float)
        self.alpha = float(mass_damping)
        self.beta = float(stiffness_damping)
        self.K0 = None
        self._K0_pos = None
        # rotation-aware stiffness damping needs an energy that can turn its rest
        # stiffness with each element; others keep the rest stiffness K0
        self.rotation_aware = self.beta > 0 and hasattr(elastic, "corotated_rest_hessians")
        self._Kd = None
        if self.beta > 0:
            self.K0 = elastic.hessian(self.X, project=True)
            self._K0_pos = asm.positions(self.K0)
            self._Kd = self.K0
        self.element_mass = None if element_mass is None else np.asarray(element_mass, float)
        if rest_shape not in ("rest", "rig"):
            raise ValueError(f"rest_shape must be 'rest' or 'rig', got {rest_shape!r}")
        if rest_shape == "rig" and not hasattr(elastic, "set_reference"):
            raise ValueError("rest_shape 'rig' needs an energy with a reference shape")
        self.rest_shape = rest_shape
        self.flattened = 0  # elements the rig flattens (no elastic energy this step)
        self.h = None
        self._E_elem = None
        self._trial = None
        #: an optional contact term (:class:`secondary.contact.ContactPotential`), summed
        #: into every value, gradient, Hessian and difference; None: no contact, no cost
        self.contact = None
        self.hessian_exact = True  # False where the last Hessian held a projected barrier
        self._exact = None

    def begin_step(self, h: float, u_r: np.ndarray, u_pred: np.ndarray, u_c_prev: np.ndarray):
        """Fix the step's time step ``h`` (s), rig displacement, prediction and the
        reference ``u_c`` of the damping term (the previous ``u_c`` for backward Euler).

        With ``rest_shape == "rig"`` the elastic energy is measured from the rig's
        deformed shape ``X + u_r`` of this step (see ``ElasticEnergy.set_reference``).
        With stiffness damping, each element's rest stiffness is turned by its rotation
        at ``X + u_r + u_c_prev``.
        """
        self.h = float(h)
        self.u_r = np.asarray(u_r, dtype=float)
        if self.rest_shape == "rig":
            self.flattened = self.elastic.set_reference(self.X + self.u_r)
        self.u_pred = np.asarray(u_pred, dtype=float)
        self.u_c_prev = np.asarray(u_c_prev, dtype=float)
        if self.rotation_aware:
            Ke = self.elastic.corotated_rest_hessians(self.X + self.u_r + self.u_c_prev)
            self._Kd = self.elastic.assembler.assemble(Ke)
        self._E_elem = None
        self._trial = None  # (u_c, element energies, elastic gradient) of the last trial
        self._exact = None  # (u_c, h^2 exact element Hessians) of the last exact Hessian

    # the damping metric D = alpha M + beta K_R, applied to a vector
    def _D(self, v: np.ndarray) -> np.ndarray:
        out = np.zeros_like(v)
        if self.alpha > 0:
            out += self.alpha * (self.M @ v)
        if self.beta > 0:
            out += self.beta * (self._Kd @ v)
        return out

    @property
    def mass_projection(self) -> bool:
        """Whether :meth:`hessian` offers the ``"mass"`` projection (lumped mass)."""
        return self.lumped and self.element_mass is not None

    @property
    def damped(self) -> bool:
        return self.alpha > 0 or self.beta > 0

    def energy(self, u_c: np.ndarray) -> float:
        """E(u_c) in J * s^2 / s^2 (an energy times h^2 where it is elastic)."""
        h = self.h
        w = self.u_r + u_c - self.u_pred
        E = 0.5 * w @ (self.M @ w)
        E += h * h * self.elastic.energy(self.X + self.u_r + u_c)
        if self.f_ext is not None:
            E -= h * h * (self.f_ext @ (self.u_r + u_c))
        if self.damped:
            dv = u_c - self.u_c_prev
            E += 0.5 * h * (dv @ self._D(dv))
        if self.contact is not None:
            E += self.contact.energy(u_c)
        return float(E)

    def gradient(self, u_c: np.ndarray) -> np.ndarray:
        """(N,) dE/du_c."""
        h = self.h
        w = self.u_r + u_c - self.u_pred
        trial = self._trial
        if trial is not None and np.array_equal(trial[0], u_c):
            # the line search's accepted trial point: its energies and gradient are known
            E, ge = trial[1], trial[2]
            self._E_elem = (u_c, E)
        elif getattr(self.elastic, "fused", False):
            # one pass gives the energies too: the line search's energies at u_c
            E, ge = self.elastic.energies_and_gradient(self.X + self.u_r + u_c)
            self._E_elem = (u_c, E)
        else:
            ge = self.elastic.gradient(self.X + self.u_r + u_c)
        g = self.M @ w + h * h * ge
        if self.f_ext is not None:
            g -= h * h * self.f_ext
        if self.damped:
            g += h * self._D(u_c - self.u_c_prev)
        if self.contact is not None:
            g += self.contact.gradient(u_c)
        return g

    def _exact_or_psd(self, u_c: np.ndarray, project: str) -> np.ndarray:
        """(t, 12, 12) ``h^2`` times the exact or PSD-projected element Hessians; the
        exact ones are kept for a ``"mass"`` projection at the same ``u_c`` (Newton
        asks for it right after the exact Hessian fails)."""
        h = self.h
        Ke = self.elastic.element_hessians(self.X + self.u_r + u_c, project=project == "psd")
        Ke *= h * h
        if project == "none":  # assembly reads Ke, never writes it
            self._exact = (u_c.copy(), Ke)
        return Ke

    def _mass_floored(self, u_c: np.ndarray) -> np.ndarray:
        """(t, 12, 12) ``h^2`` element Hessians of the ``"mass"`` projection.

        The elements whose stiffness plus mass share may not be positive definite (the
        candidates of :func:`candidate_elements`) have their eigenvalues raised to the
        floor ``-(1 - MASS_FLOOR_MARGIN) m_e (1 + h alpha)`` (a 12 x 12
        eigendecomposition each). Where more than ``MASS_EIGH_FRACTION`` of the elements
        are candidates (a soft body folded over: on the softer fish's hard frames three
        in four elements, whose eigendecompositions took 0.3 s of a 0.5 s
        factorisation), the candidates take the material's analytic PSD projection
        instead (one compiled pass): positive semi-definite, so the sum with the mass is
        positive definite as before; the other elements stay exact either way.
        """
        if not self.lumped or self.element_mass is None:
            raise ValueError("mass-floored projection needs a lumped mass and element masses")
        h = self.h
        kept = self._exact
        if kept is not None and np.array_equal(kept[0], u_c):
            Ke = kept[1]
            self._exact = None
        else:
            Ke = self.elastic.element_hessians(self.X + self.u_r + u_c, project=False)
            Ke *= h * h
        if not np.all(np.isfinite(Ke)):  # never hand eigh a NaN block
            raise NotPositiveDefinite("element Hessians with non-finite entries")
        floor = -(1.0 - MASS_FLOOR_MARGIN) * self.element_mass * (1.0 + h * self.alpha)
        # only elements with an eigenvalue near or below the floor can change: with
        # the compiled kernels a Cholesky test per element finds them (the others
        # skip the eigendecomposition; the result is the same)
        cand, w, V = floor_candidates(Ke, floor)
        if len(cand) > MASS_EIGH_FRACTION * len(Ke):
            Kp = self.elastic.element_hessians(self.X + self.u_r + u_c, project=True)
            Ke[cand] = (h * h) * Kp[cand]
            return Ke
        if w is None:
            w, V = np.linalg.eigh(Ke[cand])
        low = w < floor[cand, None]
        if np.any(low):
            sel = np.flatnonzero(low.any(axis=1))
            rows = cand[sel]
            w = np.where(low, floor[cand, None], w)[sel]
            Ke[rows] = np.einsum("tij,tj,tkj->tik", V[sel], w, V[sel])
        return Ke

    def hessian(self, u_c: np.ndarray, project="psd") -> sp.csr_matrix:
        """(N, N) d2E/du_c^2 (see :meth:`_hessian`), plus the contact term's Hessian:
        exact with ``project="none"`` (Newton tries it first and keeps it whenever the
        whole Hessian factorises: the mass term usually carries the barrier's negative
        curvature, and a clamped barrier Hessian made Newton linear at rate 0.96 over
        100 iterations of a contact frame of the demo), projected to PSD per collision
        otherwise, when the whole is no longer exact (``hessian_exact``)."""
        H = self._hessian(u_c, project)
        self.hessian_exact = True
        if self.contact is not None:
            exact = project in ("none", False)
            Hc = self.contact.hessian(u_c, project=not exact)
            if Hc is not None:
                H = sp.csr_matrix(H + Hc)
                self.hessian_exact = exact
        return H

    def collision_free_step(self, u_c: np.ndarray, d: np.ndarray) -> float:
        """The largest step in (0, 1] along ``d`` that no collision cuts (1 without
        contact): where the line search starts."""
        return 1.0 if self.contact is None else self.contact.max_step(u_c, d)

    def begin_iteration(self, u_c: np.ndarray) -> None:
        """Before each Newton iteration: the contact term's adaptive stiffness."""
        if self.contact is not None:
            self.contact.update_stiffness(u_c)

    def _hessian(self, u_c: np.ndarray, project="psd") -> sp.csr_matrix:
        """(N, N) d2E/du_c^2.

        ``project`` says what is done to the elastic element Hessians:

        ``"none"`` (or False)
            the exact Hessian;
        ``"psd"`` (or True)
            each made positive semi-definite (the analytic eigensystems of the material);
        ``"mass"``
            (lumped mass only) each element's eigenvalues raised to no less than
            ``-(1 - MASS_FLOOR_MARGIN)`` times its share of the mass term, so that every
            element's stiffness plus mass is positive definite: the sum is then positive
            definite while elements whose stiffness the mass can carry stay exact (in
            practice only the badly inverted ones change); where more than
            ``MASS_EIGH_FRACTION`` of the elements would change, those elements take the
            PSD projection instead (:meth:`_mass_floored`).
        """
        if project is True:
            project = "psd"
        elif project is False:
            project = "none"
        h = self.h
        Ke = self._mass_floored(u_c) if project == "mass" else self._exact_or_psd(u_c, project)
        diagonal, add = None, []
        if self.lumped:
            diagonal = self.m * (1.0 + h * self.alpha)
        else:
            add.append((self._mass_pos[0], self._mass_pos[1] * (1.0 + h * self.alpha)))
        if self.rotation_aware:  # the same pattern as the elastic Hessian: add its data
            H = self.elastic.assembler.assemble(Ke, diagonal=diagonal, add=add)
            H.data += (h * self.beta) * self._Kd.data
            return H
        if self.beta > 0:
            add.append((self._K0_pos[0], self._K0_pos[1] * (h * self.beta)))
        return self.elastic.assembler.assemble(Ke, diagonal=diagonal, add=add)

    def difference(self, u_c: np.ndarray, d: np.ndarray, a: float) -> float:
        """``E(u_c + a d) - E(u_c)``, accurate to round-off of the *difference*."""
        h = self.h
        w = self.u_r + u_c - self.u_pred
        Md = self.M @ d
        dE = a * (d @ (self.M @ w)) + 0.5 * a * a * (d @ Md)
        if self._E_elem is None or self._E_elem[0] is not u_c:
            self._E_elem = (u_c, self.elastic.element_energies(self.X + self.u_r + u_c))
        if getattr(self.elastic, "fused", False):
            # the gradient at the trial point comes with its energies: Newton's next
            # iteration starts there when the step is accepted (u_c + a d is how Newton
            # forms it, so gradient() recognises it bit for bit). The positions are
            # formed as the numpy path forms them, (X + u_r + u_c) + a d: within an ulp
            # of X + u_r + (u_c + a d), and the differences E1 - E0 keep their digits
            E1, g1 = self.elastic.energies_and_gradient(self.X + self.u_r + u_c + a * d)
            self._trial = (u_c + a * d, E1, g1)
        else:
            E1 = self.elastic.element_energies(self.X + self.u_r + u_c + a * d)
        dE += h * h * float(np.sum(E1 - self._E_elem[1]))
        if self.f_ext is not None:
            dE -= h * h * a * (self.f_ext @ d)
        if self.damped:
            dv = u_c - self.u_c_prev
            dE += h * (a * (d @ self._D(dv)) + 0.5 * a * a * (d @ self._D(d)))
        if self.contact is not None:
            dE += self.contact.difference(u_c, d, a)
        return float(dE)

    def max_step(self, u_c: np.ndarray, d: np.ndarray) -> float:
        """Largest step in (0, 1] that inverts no element (for inversion-aware models)."""
        return self.elastic.max_feasible_step(self.X + self.u_r + u_c, d)
