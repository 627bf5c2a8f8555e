"""The ``subspace`` key of a character: modal reduction (docs/config.md "subspace")."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ..errors import InputError, problems_error
from .reader import Reader as _Reader

__all__ = ["SubspaceConfig"]


@dataclass(frozen=True)
class SubspaceConfig:
    """Modal reduction (Fast Complementary Dynamics, docs/config.md "subspace").

    ``type``: ``skinning_eigenmodes`` (scalar modes that skin 12 affine dofs each, with
    ``clusters`` cubature clusters: one rotation per cluster) or ``linear_modes``
    (constrained displacement modes, exact energy over all tets; no clusters).
    ``method``: ``local_global`` (ARAP with clusters) or ``newton``; None picks
    local-global for ARAP skinning eigenmodes and Newton otherwise. ``iterations``: a
    fixed count per frame, or None to iterate until an iteration moves ``u_c`` by at most
    ``tolerance`` of the body's size (``max_iterations`` the cap). ``cache``: the folder
    of the precompute cache (None: ``$SECONDARY_CACHE``, else ``.secondary_cache`` beside
    the output). ``error``: instead of ``modes`` and ``clusters``, the smallest
    configuration whose error against the full solve stays under this fraction on the
    first ``calibration_frames`` frames (:func:`pipeline.physics.subspace.choose_by_error`).
    ``cubature_correction``, ``check_every``, ``check_correct``, ``full_modes``:
    docs/config.md.
    """

    type: str = "skinning_eigenmodes"
    modes: int = 16
    clusters: int | None = 100
    method: str | None = None
    iterations: int | None = None
    tolerance: float = 1e-6
    max_iterations: int = 200
    cache: Path | None = None
    error: float | None = None
    calibration_frames: int = 48
    cubature_correction: str = "gap"
    check_every: int = 0
    check_correct: bool = False
    full_modes: int = 0

    KEYS = ("type", "modes", "clusters", "method", "iterations", "tolerance",
            "max_iterations", "cache", "error", "calibration_frames", "cubature_correction",
            "check_every", "check_correct", "full_modes")
    TYPES = ("skinning_eigenmodes", "linear_modes")
    METHODS = ("local_global", "newton")
    CORRECTIONS = ("gap", "none")

    @classmethod
    def read(cls, r: _Reader) -> "SubspaceConfig":
        """The subspace mapping; every problem in it is reported at once."""
        r.check_keys(cls.KEYS)
        problems = []

        def value(read, *args, **kwargs):
            try:
                return read(*args, **kwargs)
            except InputError as err:
                problems.append(err)
                return None

        kind = value(r.string, "type", "skinning_eigenmodes", cls.TYPES)
        if kind == "linear_modes" and r.get("clusters") is not None:
            problems.append(r.error("clusters", "clusters belong to skinning_eigenmodes: "
                                                "linear_modes use the exact energy over all "
                                                "tets"))
        method = value(r.string, "method", None, cls.METHODS)
        if kind == "linear_modes" and method == "local_global":
            problems.append(r.error("method", "linear_modes are solved by Newton "
                                              "(local_global needs skinning eigenmodes with "
                                              "clusters)"))
        error = value(r.number, "error", None, positive=True)
        correction = value(r.string, "cubature_correction", "gap", cls.CORRECTIONS)
        check_every = value(r.integer, "check_every", 0, minimum=0)
        check_correct = value(r.boolean, "check_correct", False)
        if kind == "linear_modes" and check_every:
            problems.append(r.error("check_every", "the check needs skinning_eigenmodes"))
        full_modes = value(r.integer, "full_modes", 0, minimum=0)
        if kind == "linear_modes" and full_modes:
            problems.append(r.error("full_modes", "full_modes belong to skinning_eigenmodes "
                                                  "(linear_modes are full modes already)"))
        if check_correct and not check_every:
            problems.append(r.error("check_correct", "a correction needs check_every"))
        if error is not None:
            for name in ("modes", "clusters"):
                if r.get(name) is not None:
                    problems.append(r.error(name, "'error' picks the modes and clusters "
                                                  "itself: give either 'error' or "
                                                  "'modes'/'clusters'"))
        out = dict(
            type=kind, modes=value(r.integer, "modes", 16, minimum=1),
            clusters=value(r.integer, "clusters", 100, minimum=1)
            if kind == "skinning_eigenmodes" else None,
            method=method, iterations=value(r.integer, "iterations", None, minimum=1),
            tolerance=value(r.number, "tolerance", 1e-6, positive=True),
            max_iterations=value(r.integer, "max_iterations", 200, minimum=1),
            cache=value(r.path_value, "cache"), error=error,
            calibration_frames=value(r.integer, "calibration_frames", 48, minimum=2),
            cubature_correction=correction, check_every=check_every,
            check_correct=check_correct, full_modes=full_modes)
        if len(problems) == 1:
            raise problems[0]
        if problems:
            raise problems_error([(e.key, e.message) for e in problems], r.path)
        return cls(**out)
