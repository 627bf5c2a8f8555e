"""A reduced solve's frames straight to the points written: Fast CD as a shot runs it.

:class:`FastFrames` steps a :class:`~secondary.subspace.ReducedSolver` of skinning
eigenmodes from the rig's parameters ``p`` (``X + u_r = J p``) and maps its reduced
coordinates to render-vertex displacements through one composed float32 map
(:class:`~secondary.subspace.RenderMap` of the embedding, with the output's paint mask
folded in). Nothing the size of the sim mesh is formed on an ordinary frame:

- the rig-cut test reads the rig at ``SAMPLE_VERTICES`` sim vertices spread over the body
  (farthest-point samples): ``J_s p`` and its change since the last frame;
- the blow-up guard reads ``|z|`` (the basis is M-orthonormal, so ``|z| = |u_c|_M``: the
  mass-weighted root mean square of the secondary motion) and ``u_c`` at the same sample
  vertices;
- the constraint residual comes from the precomputed ``C B``
  (:meth:`ReducedSolver.constraint_residual`);
- inverted elements are counted (one compiled pass over the tets, with ``u_c`` and the
  rig's shape formed for it) every ``INVERSION_EVERY``-th frame, on a frame checked in the
  full space and where the caller asks (the last frame of a shot); other frames report None.

A rig given as a displacement ``u_r`` (a point cache: no parameters) goes through the
solver's own route (its parameters fitted when they reproduce it, else an ``O(n q)``
operator), and the rig-cut test then reads ``u_r`` at the sample vertices.
"""

from __future__ import annotations

import time

import numpy as np

from ..kernels.warmup import warm_up_reduced
from .render_map import RenderMap

__all__ = ["FastFrames", "sample_vertices", "SAMPLE_VERTICES", "INVERSION_EVERY"]

#: sim vertices at which the rig-cut test and the blow-up guard read the motion
SAMPLE_VERTICES = 256

#: inverted elements are counted on every this-many-th frame (and on checked frames)
INVERSION_EVERY = 10


def sample_vertices(X: np.ndarray, count: int = SAMPLE_VERTICES) -> np.ndarray:
    """(k,) indices of ``min(count, n)`` vertices of ``X`` (n, 3) spread over it:
    farthest-point sampling from the vertex farthest from the centroid (deterministic)."""
    X = np.asarray(X, dtype=float)
    n = len(X)
    k = min(int(count), n)
    if k <= 0:
        return np.zeros(0, dtype=np.int64)
    first = int(np.argmax(np.sum((X - X.mean(axis=0)) ** 2, axis=1)))
    out = np.empty(k, dtype=np.int64)
    out[0] = first
    d = np.sum((X - X[first]) ** 2, axis=1)
    for i in range(1, k):
        out[i] = int(np.argmax(d))
        d = np.minimum(d, np.sum((X - X[out[i]]) ** 2, axis=1))
    return out


class FastFrames:
    """A :class:`ReducedSolver`'s frames as render-vertex displacements.

    Parameters
    ----------
    solver : ReducedSolver
        Of a skinning-eigenmode subspace (``subspace.kron``).
    E : (r, n) sparse
        Render vertices from sim vertices, the output's mask folded in (what is written
        is ``E u_c``).
    render_size : float
        The render surface's size (m) the report's ``secondary_displacement`` is over.
    samples : int
        Sample vertices of the rig-cut test and the guard.
    inversion_every : int
        Count inverted elements on every this-many-th frame (0: only where asked).

    Raises
    ------
    ValueError
        For a subspace that is not of skinning eigenmodes.
    """

    def __init__(self, solver, E, render_size: float, samples: int = SAMPLE_VERTICES,
                 inversion_every: int = INVERSION_EVERY):
        if not solver.subspace.kron:
            raise ValueError("the fast path needs a skinning-eigenmode subspace")
        self.solver = solver
        self.render = RenderMap(solver.subspace, E, np.float32)
        self.render_size = float(render_size)
        self.inversion_every = int(inversion_every)
        idx = sample_vertices(solver.mesh.X, samples)
        rows = (3 * idx[:, None] + np.arange(3)).ravel()
        self.samples = idx
        self._J = solver.J[rows]
        self._X = solver.mesh.X[idx].ravel()
        self._Y = np.ascontiguousarray(solver.subspace.Y[idx])
        self.frame_index = 0
        warm_up_reduced()  # the kernels compiled (or loaded) here, not in a frame's time

    def _positions(self, u_r, rig_params) -> np.ndarray:
        """(3k,) the rig's positions at the sample vertices."""
        if rig_params is not None:
            return self._J @ np.asarray(rig_params, dtype=float).ravel()
        u = np.asarray(u_r, dtype=float).reshape(-1, 3)[self.samples].ravel()
        return self._X + u

    def rig_jump(self, u_r=None, rig_params=None) -> float:
        """How far, in body sizes, the rig moves a sample vertex since the solver's last
        frame (or its reset pose): :meth:`ReducedSolver.rig_jump` at the samples."""
        s = self.solver
        s._started()
        off = self._positions(u_r, rig_params) - self._positions(*s._last_rig)
        return float(np.max(np.linalg.norm(off.reshape(-1, 3), axis=1))) / s.size

    def step(self, u_r=None, rig_params=None, count_inverted: bool = False):
        """One frame.

        Returns
        -------
        result : ReducedStepResult
            ``u_c`` None; ``inverted`` None on a frame where it was not counted.
        D : (r, 3) float32
            The render vertices' secondary displacement (m), as written.
        render_displacement : float
            ``max |D_i|`` over ``render_size``.

        Raises
        ------
        SimulationError
            As :meth:`ReducedSolver.step` (NaN, or the guard).
        """
        t0 = time.perf_counter()
        s = self.solver
        frame = s.advance(u_r, rig_params)
        self.frame_index += 1
        Z = frame.z.reshape(-1, 3)
        rms = float(np.linalg.norm(frame.z)) / s._scale
        Us = self._Y @ Z
        guard = max(rms, float(np.sqrt(np.max(np.einsum("ij,ij->i", Us, Us)))) / s.size)
        D = self.render(frame.z)
        render_disp = float(np.sqrt(np.max(np.einsum("ij,ij->i", D, D), initial=0.0))) \
            / self.render_size if len(D) else 0.0
        every = self.inversion_every
        count = None
        if count_inverted or frame.indicator is not None or \
                (every and self.frame_index % every == 0):
            count = self._counter(frame.z, u_r, rig_params)
        result = s.frame_result(frame, guard, t0=t0, inverted_count=count)
        if count is not None:
            result.inverted = int(count())
            result.seconds = time.perf_counter() - t0
        return result, D, render_disp

    def _counter(self, z, u_r, rig_params):
        s = self.solver
        rig = (None if u_r is None else np.asarray(u_r, dtype=float),
               None if rig_params is None else np.asarray(rig_params, dtype=float))
        return lambda: s._inverted(s.subspace.displacement(z), rig)

    def displacement(self, z) -> np.ndarray:
        """(r, 3) float32 render displacements of reduced coordinates ``z`` (a restored
        frame's: the same bits as when it was stepped)."""
        return self.render(z)
