"""The shot report: ``<output>.report.json`` beside every output (every key and unit: docs/report.md)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ..files.atomic import os_error_text, write_json_atomic
from .versions import versions

__all__ = ["report_path", "CharacterReport", "assemble_report", "write_report",
           "finish_report"]


def report_path(output) -> Path:
    """``out/sh020.usdc`` -> ``out/sh020.usdc.report.json``."""
    output = Path(output)
    return output.with_name(output.name + ".report.json")


#: the per-frame lists of a character's ``contact`` in the report (docs/report.md)
CONTACT_KEYS = ("active_pairs", "min_distance", "excluded_pairs", "ccd_cuts", "start_cuts",
                "ccd_refused", "ccd_clipped", "ms", "broad_phase_ms", "ccd_ms", "barrier_ms",
                "stiffness", "free_steps", "free_misses", "start_holds", "constrained_share")


class CharacterReport:
    """Collects one character's per-frame numbers (the report's public keys and more)."""

    def __init__(self, prim: str, **info):
        self.prim = prim
        self.info = info
        self.ms_per_frame, self.newton_iterations = [], []
        self.constraint_residual, self.secondary_displacement = [], []
        self.substeps, self.converged, self.inverted_elements = [], [], []
        self.factorizations = []
        self.flattened = []
        self.interventions = []   # per frame: what the solver did to get it through
        self.reduced_change = []  # per frame, in a subspace: the last iteration's change
        self.subspace_indicator = []  # per frame, in a checked subspace: the check or None
        self.frame_numbers = []   # the time code of each frame (for the warnings)
        self.warnings = []        # about the setup, said before the frames' warnings
        self.frame_warnings = []  # "frame 12: ..."
        self.contact = None       # with contact: per-frame lists (CONTACT_KEYS)

    def add(self, frame, result, secondary_displacement: float) -> None:
        """Record a frame's :class:`secondary.StepResult`."""
        self.ms_per_frame.append(round(1000.0 * result.seconds, 3))
        self.newton_iterations.append(int(result.iterations))
        self.constraint_residual.append(float(result.constraint_residual))
        self.secondary_displacement.append(float(secondary_displacement))
        self.substeps.append(int(result.substeps))
        self.converged.append(bool(result.converged))
        inverted = result.inverted  # None: not counted this frame (a subspace's fast path)
        self.inverted_elements.append(None if inverted is None else int(inverted))
        self.factorizations.append(int(result.factorizations))
        self.flattened.append(int(result.flattened))
        self.interventions.append([str(k) for k in getattr(result, "interventions", ())])
        change = getattr(result, "change", None)
        self.reduced_change.append(None if change is None else float(change))
        indicator = getattr(result, "indicator", None)
        self.subspace_indicator.append(None if indicator is None else float(indicator))
        self.frame_numbers.append(float(frame))
        self.frame_warnings.extend(f"frame {frame:g}: {w}" for w in result.warnings)
        stats = getattr(result, "contact", None)
        if stats is not None:
            self._add_contact(stats)

    def _add_contact(self, stats: dict) -> None:
        """A frame's contact numbers (``secondary.contact.ContactPotential.frame_stats``;
        distances from metres to stage units)."""
        to_units = 1.0 / self.info.get("contact", {}).get("meters_per_unit", 1.0)
        if self.contact is None:
            self.contact = {k: [] for k in CONTACT_KEYS}
        d = stats["min_distance"]
        row = {"active_pairs": int(stats["active_pairs"]),
               "min_distance": None if not np.isfinite(d) else float(d) * to_units,
               "excluded_pairs": int(stats["excluded"]), "ccd_cuts": int(stats["ccd_cuts"]),
               "start_cuts": int(stats["start_cuts"]),
               "ccd_refused": int(stats.get("ccd_refused", 0)),
               "ccd_clipped": int(stats.get("ccd_clipped", 0)),
               "ms": round(1000.0 * stats["seconds"], 3),
               "broad_phase_ms": round(1000.0 * stats["broad_phase_seconds"], 3),
               "ccd_ms": round(1000.0 * stats["ccd_seconds"], 3),
               "barrier_ms": round(1000.0 * stats["barrier_seconds"], 3),
               "stiffness": float(stats["kappa"]),
               "free_steps": int(stats.get("free_steps", 0)),
               "free_misses": int(stats.get("free_misses", 0)),
               "start_holds": int(stats.get("start_holds", 0)),
               "constrained_share": stats.get("constrained_share")}
        for k in CONTACT_KEYS:
            self.contact[k].append(row[k])

    def add_idle(self, frame) -> None:
        """Record a frame of a character whose secondary motion is switched off."""
        self.ms_per_frame.append(0.0)
        self.newton_iterations.append(0)
        self.constraint_residual.append(0.0)
        self.secondary_displacement.append(0.0)
        self.substeps.append(0)
        self.converged.append(True)
        self.inverted_elements.append(0)
        self.factorizations.append(0)
        self.flattened.append(0)
        self.interventions.append([])
        self.reduced_change.append(None)
        self.subspace_indicator.append(None)
        self.frame_numbers.append(float(frame))

    def frame_records(self) -> dict:
        """The per-frame lists so far (plain data, for a checkpoint): every list
        attribute but the setup ``warnings``."""
        out = {k: list(v) for k, v in vars(self).items()
               if isinstance(v, list) and k != "warnings"}
        if self.contact is not None:
            out["contact"] = {k: list(v) for k, v in self.contact.items()}
        return out

    def restore_frames(self, records: dict) -> None:
        """Continue after the frames of :meth:`frame_records` (from a checkpoint)."""
        for k, v in records.items():
            if k != "warnings" and isinstance(getattr(self, k, None), list):
                setattr(self, k, list(v))
        if "contact" in records:
            self.contact = {k: list(v) for k, v in records["contact"].items()}

    def summary_warnings(self) -> list:
        """Per-frame conditions that are not failures, said once for the shot."""
        out = []
        for name, counts, what in (
                ("inverted_elements", self.inverted_elements,
                 "end with inverted elements (det F <= 0, F measured from the rest shape, "
                 "or from the rig's shape with rest_shape: rig)"),
                ("flattened_elements", self.flattened,
                 "have elements that the rig flattens, which carry no elastic energy")):
            frames = [c for c in counts if c]
            if frames:
                which = _frame_list([t for t, c in zip(self.frame_numbers, counts) if c])
                out.append(f"{len(frames)} of {len(counts)} frames {what} (up to "
                           f"{max(frames)} a frame; {which}; per frame: '{name}')")
        return out

    def as_dict(self) -> dict:
        d = {"prim": self.prim,
             "ms_per_frame": self.ms_per_frame,
             "newton_iterations": self.newton_iterations,
             "constraint_residual": self.constraint_residual,
             "secondary_displacement": self.secondary_displacement,
             "warnings": self.warnings + self.frame_warnings + self.summary_warnings(),
             "substeps": self.substeps,
             "converged": self.converged,
             "inverted_elements": self.inverted_elements,
             "factorizations": self.factorizations,
             "flattened_elements": self.flattened,
             "interventions": self.interventions}
        if any(c is not None for c in self.reduced_change):  # the character ran in a subspace
            d["reduced_change"] = self.reduced_change
        if any(c is not None for c in self.subspace_indicator):  # checked in the full space
            d["subspace_indicator"] = self.subspace_indicator
            worst = max(range(len(self.subspace_indicator)),
                        key=lambda i: -1.0 if self.subspace_indicator[i] is None
                        else self.subspace_indicator[i])
            d["subspace_indicator_worst"] = {"frame": self.frame_numbers[worst],
                                             "indicator": self.subspace_indicator[worst]}
        d.update(self.info)
        if self.contact is not None:
            d["contact"] = dict(d.get("contact", {})) | self.contact
        return d


def _frame_list(frames, most: int = 8) -> str:
    """``[1, 2, 3, 7, 9, 10]`` -> ``"frames 1-3, 7, 9-10"`` (runs of consecutive frame
    numbers; after ``most`` runs, "and N more")."""
    runs = []
    for t in frames:
        if runs and abs(t - runs[-1][1] - 1.0) < 1e-6:
            runs[-1][1] = t
        else:
            runs.append([t, t])
    text = [f"{a:g}" if a == b else f"{a:g}-{b:g}" for a, b in runs[:most]]
    more = f" and {len(runs) - most} more" if len(runs) > most else ""
    return ("frame " if len(frames) == 1 else "frames ") + ", ".join(text) + more


def assemble_report(shot, frames, reports, solver_info: dict, extra=None) -> dict:
    """The report of a shot as data (nothing written): ``output`` is null when the shot
    has none (the in-process API)."""
    data = {"shot": shot.name, "input": str(shot.input),
            "output": None if shot.output is None else str(shot.output),
            "frames": [float(frames[0]), float(frames[-1])],
            "characters": [r.as_dict() for r in reports],
            "solver": solver_info, "versions": versions()}
    if extra:
        data.update(extra)
    return data


def write_report(shot, data: dict, pair=None) -> dict:
    """Write an assembled report beside the shot's output.

    With ``pair`` (a :class:`pipeline.output.pair.OutputPair` holding the staged cache) the
    report gets the cache's digest and is staged beside it, to be published with it by
    ``pair.commit()``; without, it is written at once.
    """
    if pair is not None:
        return pair.stage_report(data)
    try:
        write_json_atomic(report_path(shot.output), data)
    except OSError as exc:
        raise InputError(f"cannot write the report ({os_error_text(exc)})",
                         path=report_path(shot.output)) from None
    return data


def finish_report(shot, frames, reports, solver_info: dict, extra=None, pair=None) -> dict:
    """Assemble the report and write it beside the output (`assemble_report`, then
    `write_report`)."""
    return write_report(shot, assemble_report(shot, frames, reports, solver_info, extra),
                        pair)
