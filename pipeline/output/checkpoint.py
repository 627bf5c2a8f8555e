"""A shot's checkpoint: where a killed or pre-empted run picks up, bit for bit.

Every ``checkpoint_every`` frames (and when a character's frames are done) the run saves,
per character, everything the next frame depends on (:meth:`secondary.Solver.get_state`:
displacement, velocity, secondary and rig displacement), the secondary displacements of
the frames done so far, and the report's per-frame records. Then it drops the solver's
reused factorisation (:meth:`secondary.Solver.drop_factorization`); a resumed run
factorises afresh too (:meth:`secondary.Solver.set_state`), so a run that was killed and
resumed computes exactly what an uninterrupted run with the same ``checkpoint_every``
computes, and writes the same bytes.

The checkpoint is a folder beside the output, ``<output>.checkpoint/``: one ``.npy`` chunk
of secondary displacements per character and save (only the frames since the last save),
and ``state.npz`` (the solver states, and a JSON record naming the chunks). Every file is
written to a temporary name and renamed, ``state.npz`` last, so a checkpoint on disk is
always whole. It is valid for one key (:func:`checkpoint_key`: the effective config
without its frame range, the inputs' digest and the tool's version); any other is ignored
and replaced. The run removes it when the shot's whole frame range is done.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..files.atomic import TEMP_MARK, atomic_file, os_error_text

__all__ = ["ShotCheckpoint", "Restored", "checkpoint_path", "checkpoint_key", "FORMAT"]

log = logging.getLogger(__name__)

#: version of the checkpoint's layout
FORMAT = 1
_STATE = "state.npz"


def checkpoint_path(output) -> Path:
    """``out/sh020.usdc`` -> ``out/sh020.usdc.checkpoint`` (a folder)."""
    output = Path(output)
    return output.with_name(output.name + ".checkpoint")


def checkpoint_key(shot, provenance) -> str:
    """What a checkpoint is valid for: the effective config without its frame range (a
    later run may go on to more frames), the inputs' digest and the tool's version."""
    config = {k: v for k, v in shot.effective_config().items() if k != "frames"}
    text = json.dumps([config, provenance.inputs_sha256, provenance.tool_version],
                      sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


@dataclass
class Restored:
    """A character's frames restored from a checkpoint.

    Attributes
    ----------
    done : int
        Frames restored (the first ``done`` of the run's frames).
    u_c : (done, n, 3) float
        Their secondary displacements (m).
    report : dict
        Their per-frame report records (:meth:`CharacterReport.frame_records`).
    state : dict
        The solver state after the last of them (:meth:`Solver.get_state`).
    """

    done: int
    u_c: np.ndarray
    report: dict
    state: dict


#: what reading a damaged checkpoint raises (truncated, empty, garbled or a record of
#: the wrong shape)
_UNREADABLE = (OSError, EOFError, ValueError, KeyError, TypeError, IndexError,
               AttributeError, zipfile.BadZipFile, zlib.error)


def _reason(err: BaseException) -> str:
    text = str(err) or type(err).__name__
    return f"{type(err).__name__}: {text}" if isinstance(err, (KeyError, EOFError)) else text


def _read_state(path: Path):
    """The record and the arrays of a ``state.npz``; raises one of :data:`_UNREADABLE`."""
    with open(path, "rb") as f:
        head = f.read(4)
    if head != b"PK\x03\x04":  # np.load would take other bytes for a pickle
        raise ValueError("the file is empty" if not head else "not a NumPy .npz file")
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        arrays = {k: np.array(z[k]) for k in z.files if k != "meta"}
    if not isinstance(meta, dict):
        raise ValueError("its record is not a mapping")
    return meta, arrays


def _write_atomic(path: Path, write) -> None:
    """``write(file object)`` into ``path``, atomically; a file system error (a full
    disk) is an InputError naming the file (exit code 2: the run stops, the previous
    output and the checkpoint's earlier saves are kept)."""
    try:
        with atomic_file(path, "wb") as f:
            write(f)
    except OSError as exc:
        raise InputError(f"cannot save the checkpoint ({os_error_text(exc)})",
                         path=path) from None


class ShotCheckpoint:
    """The checkpoint of one shot's run (see the module docstring).

    Parameters
    ----------
    path : Path
        The checkpoint folder (:func:`checkpoint_path` of the output).
    key : str
        :func:`checkpoint_key` of the run.
    every : int or None
        Frames between saves; None saves only when a character's frames are done.
    """

    def __init__(self, path, key: str, every: int | None):
        self.path = Path(path)
        self.key = key
        self.every = every
        self._chars: dict = {}     # prim -> {"frames": [...], "chunks": [...], "report": {...}}
        self._states: dict = {}    # prim -> solver state
        self._fresh = True         # the folder on disk is not ours yet (missing or stale)
        self.resumed_at = None     # first frame simulated after a resume, for the report
        self._warnings: dict = {}  # prim (None: the whole checkpoint) -> discarded, why

    # -- reading ---------------------------------------------------------------------

    @classmethod
    def open(cls, output, key: str, every: int | None, resume: bool = True) -> "ShotCheckpoint":
        """The checkpoint beside ``output``: its saved frames when it is valid for ``key``
        (and ``resume``), else an empty one that replaces it at the first save."""
        ck = cls(checkpoint_path(output), key, every)
        if ck.path.exists() and not ck.path.is_dir():
            raise InputError(f"{ck.path} is in the way of the checkpoint folder (it is not a "
                             "folder): remove it", path=output)
        state = ck.path / _STATE
        if not (resume and state.exists()):
            return ck
        for tmp in ck.path.glob(f".*{TEMP_MARK}*"):
            tmp.unlink(missing_ok=True)
        try:
            meta, arrays = _read_state(state)
        except _UNREADABLE as err:
            ck.discard(f"its {_STATE} is unreadable ({_reason(err)})")
            return ck
        if meta.get("format") != FORMAT or meta.get("key") != key:
            log.warning("%s: checkpoint of another config, input or version ignored", ck.path)
            return ck
        try:
            for j, c in enumerate(meta["characters"]):
                prim = c["prim"]
                ck._chars[prim] = {"frames": [float(t) for t in c["frames"]],
                                   "chunks": [[str(n), int(a), int(b)] for n, a, b in c["chunks"]],
                                   "report": dict(c["report"]), "index": j}
                prefix = f"c{j}_s_"
                ck._states[prim] = {k[len(prefix):]: v for k, v in arrays.items()
                                    if k.startswith(prefix)}
        except _UNREADABLE as err:
            ck._chars, ck._states = {}, {}
            ck.discard(f"its record is damaged ({_reason(err)})")
            return ck
        ck._fresh = False
        return ck

    def discard(self, why: str, prim: str | None = None) -> None:
        """Say (in the log, and in the report through :meth:`warnings_for`) that the
        checkpoint, or ``prim``'s part of it, cannot be used: the shot (or that
        character) is simulated from the start and the checkpoint replaced at the next
        save. A damaged checkpoint never stops a run."""
        text = (f"the checkpoint {self.path} was discarded: {why}; "
                + ("this character was " if prim else "the shot was ")
                + "simulated from the start")
        log.warning("%s", text if prim is None else f"{prim}: {text}")
        self._warnings.setdefault(prim, []).append(text)

    def warnings_for(self, prim: str) -> list:
        """What the report of ``prim`` says about the checkpoint (a damaged one that was
        discarded), once per character."""
        return self._warnings.get(None, []) + self._warnings.get(prim, [])

    def span(self):
        """(first frame, last frame done by every character) saved, or None."""
        if not self._chars:
            return None
        first = next(iter(self._chars.values()))["frames"]
        if not first:
            return None
        return float(first[0]), float(min(c["frames"][-1] if c["frames"] else -np.inf
                                           for c in self._chars.values()))

    def frame_step(self) -> float:
        """Spacing of the saved frames (1 when fewer than two are saved)."""
        for c in self._chars.values():
            if len(c["frames"]) > 1:
                return float(c["frames"][1] - c["frames"][0])
        return 1.0

    def restore(self, prim: str, frames) -> Restored | None:
        """The saved frames of ``prim`` if they begin this run's ``frames`` (F,), else None."""
        c = self._chars.get(prim)
        if c is None or not c["frames"]:
            return None
        saved = np.asarray(c["frames"], dtype=float)
        frames = np.asarray(frames, dtype=float)
        k = saved.size
        if k > frames.size or not np.array_equal(saved, frames[:k]):
            log.warning("%s: %s: the checkpoint's frames do not begin this run's: "
                        "simulating from the start", self.path, prim)
            return None
        try:
            parts = [np.load(self.path / name, allow_pickle=False) for name, _, _ in c["chunks"]]
            u_c = np.concatenate(parts) if parts else np.zeros((0, 0, 3))
        except _UNREADABLE as err:
            self.discard(f"a chunk of its frames is unreadable ({_reason(err)})", prim)
            return None
        if u_c.ndim != 3 or u_c.shape[0] != k or u_c.shape[2] != 3:
            self.discard(f"it holds {u_c.shape[0] if u_c.ndim else 0} frames of "
                          f"displacements where its record says {k}", prim)
            return None
        if self.resumed_at is None and k < frames.size:
            self.resumed_at = float(frames[k])
        return Restored(done=k, u_c=u_c, report=c["report"], state=self._states[prim])

    # -- writing ---------------------------------------------------------------------

    def due(self, done: int) -> bool:
        """Whether to save after ``done`` frames of a character."""
        return bool(self.every) and done % self.every == 0

    def save(self, prim: str, frames, u_c: np.ndarray, report: dict, state: dict) -> None:
        """Save ``prim`` after its first ``len(frames)`` frames.

        Parameters
        ----------
        frames : (k,) float
            Time codes done.
        u_c : (k, n, 3) float
            Their secondary displacements; only the rows since the last save are written.
        report : dict
            Per-frame report records so far.
        state : dict
            The solver's state after frame ``k``.
        """
        if self._fresh:
            try:
                if self.path.exists():
                    shutil.rmtree(self.path)
                self.path.mkdir(parents=True)
            except OSError as exc:
                raise InputError(f"cannot make the checkpoint folder ({os_error_text(exc)})",
                                 path=self.path) from None
            self._fresh = False
        c = self._chars.setdefault(prim, {"frames": [], "chunks": [],
                                          "index": len(self._chars)})
        k = len(frames)
        have = sum(n for _, _, n in c["chunks"])
        if have > k or list(map(float, frames[:len(c["frames"])])) != c["frames"]:
            c["chunks"], have = [], 0   # a restart from the beginning: rewrite every chunk
        if k > have:
            name = f"c{c['index']}_f{have:06d}.npy"
            rows = np.ascontiguousarray(u_c[have:k], dtype=float)
            _write_atomic(self.path / name, lambda f: np.save(f, rows, allow_pickle=False))
            c["chunks"].append([name, have, k - have])
        c["frames"] = [float(t) for t in frames]
        c["report"] = report
        self._states[prim] = state
        self._write_state()
        log.info("checkpoint %s: %s at frame %g (%d frames)", self.path, prim, frames[-1], k)

    def _write_state(self) -> None:
        chars = sorted(self._chars.items(), key=lambda kv: kv[1]["index"])
        meta = {"format": FORMAT, "key": self.key, "every": self.every,
                "characters": [{"prim": p, "frames": c["frames"], "chunks": c["chunks"],
                                "report": c["report"]} for p, c in chars]}
        arrays = {"meta": np.array(json.dumps(meta))}
        for j, (prim, _) in enumerate(chars):
            for name, a in self._states.get(prim, {}).items():
                arrays[f"c{j}_s_{name}"] = np.asarray(a, dtype=float)
        _write_atomic(self.path / _STATE, lambda f: np.savez(f, **arrays))

    def remove(self) -> None:
        """Delete the checkpoint (the shot is done)."""
        if self.path.exists():
            shutil.rmtree(self.path, ignore_errors=True)
            log.info("checkpoint %s removed: the shot is complete", self.path)
