"""The in-process API: secondary motion for an open USD stage, in a script or inside a DCC.

::

    from pipeline import augment
    from pipeline.api import apply_in_session

    layer = augment(stage, {"characters": [{"prim": "/Root/Body"}]})
    apply_in_session(stage, layer)   # the strongest sublayer of the session layer

`augment` takes an open ``Usd.Stage`` and a mapping of shot keys (``docs/config.md``,
without ``input`` and ``output``: the stage is the input and the returned layer the
output), simulates every character, and returns an anonymous ``Sdf.Layer`` of ``over``
specs: the points and extents per frame, skinning switched off, stale normals blocked,
as ``secondary run`` writes them (the same code: :func:`pipeline.shot.usd_shot.simulate_usd_stage`).
It writes no file: no checkpoint, no report, no provenance; the subspace cache goes
where the config's ``subspace.cache`` or ``$SECONDARY_CACHE`` says, else stays in
memory. The stage is read, never modified. USD stages only: a reference scene
(``.json``) runs through ``secondary run``.

See ``docs/api.md`` for applying the layer, progress and cancellation, the supported
Python and USD versions, installing into a DCC, and recipes for Houdini and Maya.
"""

from __future__ import annotations

import contextlib
import logging
import threading
from collections.abc import Mapping
from typing import Callable, NamedTuple

from . import usd
from .config.shot import shot_from_dict
from .config.yamlload import MAX_DEPTH, MAX_VALUES
from .errors import InputError
from .shot.context import ShotRun
from .usd import apply_in_session, apply_to_edit_target, stage_over
from .shot.usd_shot import simulate_usd_stage

__all__ = ["Augmented", "Cancelled", "augment", "augment_with_report", "apply_in_session",
           "apply_to_edit_target", "stage_over"]

#: ``progress(label, done, total)``: label the character's prim path, done and total
#: frames; returning ``False`` cancels the run (raises :class:`Cancelled`)
Progress = Callable[[str, int, int], object]


class Cancelled(Exception):
    """The progress callback returned ``False``: the run stopped after the frame it was
    told of; no layer is returned and nothing is written (a subspace cache already
    saved stays valid)."""


class Augmented(NamedTuple):
    """What :func:`augment_with_report` returns: unpack it (``layer, report = ...``) or
    read it by name."""

    #: anonymous ``Sdf.Layer`` of ``over`` specs, no sublayer
    layer: object
    #: the report as data (``docs/report.md``), with ``output`` null; not written
    report: dict


def augment(stage, config: Mapping, *, progress: Progress | None = None):
    """Simulate the shot `config` on the open `stage`; the anonymous layer of ``over``
    specs that adds the secondary motion.

    Parameters
    ----------
    stage : Usd.Stage
        Read, never modified (its layers and edit target are as they were).
    config : mapping
        Shot keys as in a shot YAML (``frames``, ``characters``, ``defaults``,
        ``solver``, ``name``); ``input``, ``output`` and ``flatten: true`` are refused.
        Relative paths in it (tet-mesh files, a subspace cache) resolve against the
        current folder.
    progress : callable, optional
        ``progress(label, done, total)`` after each simulated frame of each character
        (``label`` its prim path); returning ``False`` cancels.

    Returns
    -------
    Sdf.Layer
        Anonymous: keep a Python reference to it while a stage uses it. Apply it with
        :func:`apply_in_session`, :func:`stage_over` or :func:`apply_to_edit_target`
        (``docs/api.md``).

    Raises
    ------
    TypeError
        `stage` is not a ``Usd.Stage`` or `config` not a mapping.
    pipeline.errors.InputError
        A bad config key or value (naming it), or a stage the shot cannot run on
        (naming its root layer and the prim).
    pipeline.errors.NumericalError
        A frame that cannot be simulated even with the most substeps.
    Cancelled
        `progress` returned ``False``.
    """
    return augment_with_report(stage, config, progress=progress).layer


def augment_with_report(stage, config: Mapping, *,
                        progress: Progress | None = None) -> Augmented:
    """:func:`augment`, with the run's report (``docs/report.md``: per character and
    frame the solve time, Newton iterations, residuals, secondary displacement,
    warnings) as data, and under ``log_warnings`` every warning the run logged (which
    otherwise only Python logging sees: a subspace cache that could not be written, a
    tet-mesh file's unused vertices). Arguments and exceptions as for :func:`augment`."""
    if not usd.is_stage(stage):
        raise TypeError(f"augment() takes an open Usd.Stage, got {type(stage).__name__} "
                        "(open a file with pxr.Usd.Stage.Open(path), or run "
                        "`secondary run` on a shot file)")
    if not isinstance(config, Mapping):
        raise TypeError(f"augment() takes the shot config as a mapping of shot keys, got "
                        f"{type(config).__name__}")
    shot = shot_from_dict(_plain(config), in_memory=True)
    with _kept_warnings() as kept:
        layer, report = simulate_usd_stage(shot, stage, _progress_factory(progress),
                                           ShotRun())
    return Augmented(layer, report | {"log_warnings": kept})


#: the loggers whose warnings the API's report keeps
WARNING_LOGGERS = ("pipeline", "secondary", "rigs")


def _has_handlers(logger: logging.Logger) -> bool:
    while logger is not None:
        if logger.handlers:
            return True
        logger = logger.parent if logger.propagate else None
    return False


class _KeepWarnings(logging.Handler):
    """Keeps the WARNING-and-up records of one thread as ``"LEVEL logger: message"``.

    Python logging sends a record no handler takes to its last-resort handler (stderr);
    being a handler, this one would stop that, so for the loggers that had none it passes
    the records on to it, and logging shows what it showed without it."""

    def __init__(self, out: list, bare: set):
        super().__init__(logging.WARNING)
        self.out, self.bare, self.thread = out, bare, threading.get_ident()

    def emit(self, record: logging.LogRecord) -> None:
        if record.thread == self.thread:
            self.out.append(f"{record.levelname} {record.name}: {record.getMessage()}")
        last = logging.lastResort
        if record.name.split(".")[0] in self.bare and last is not None \
                and record.levelno >= last.level:
            last.handle(record)


@contextlib.contextmanager
def _kept_warnings():
    """The warnings the run logs (this thread's), kept for its report while they still go
    to Python logging as before: the handler is added beside the caller's, and the
    loggers' levels are not touched."""
    kept: list = []
    loggers = [logging.getLogger(n) for n in WARNING_LOGGERS]
    handler = _KeepWarnings(kept, {lg.name for lg in loggers if not _has_handlers(lg)})
    for lg in loggers:
        lg.addHandler(handler)
    try:
        yield kept
    finally:
        for lg in loggers:
            lg.removeHandler(handler)


def _plain(value, _active=None, _depth: int = 0):
    """The config as YAML would give it: mappings as dicts, tuples and numpy arrays as
    lists, numpy scalars (a DCC script's ``np.float32`` modulus) as Python numbers.

    Raises
    ------
    InputError
        The config contains itself (a mapping or list inside itself), is nested deeper
        than a YAML config may be, or expands to more values
        (:data:`pipeline.config.yamlload.MAX_DEPTH`, ``MAX_VALUES``).
    """
    if not isinstance(value, (Mapping, list, tuple)):
        if hasattr(value, "tolist") and hasattr(value, "dtype"):  # numpy array or scalar
            return _plain(value.tolist(), _active, _depth)
        return value
    _active = {"count": 0} if _active is None else _active
    _active["count"] += 1
    if _active["count"] > MAX_VALUES:
        raise InputError(f"the config holds more than {MAX_VALUES:,} values (the same "
                         "mapping or list referenced inside itself over and over)",
                         key="config")
    if id(value) in _active:
        raise InputError("the config contains itself (a mapping or list inside itself): "
                         "give plain data, as a YAML file would", key="config")
    if _depth >= MAX_DEPTH:
        raise InputError(f"the config is nested more than {MAX_DEPTH} levels deep",
                         key="config")
    _active[id(value)] = True
    try:
        if isinstance(value, Mapping):
            return {k: _plain(v, _active, _depth + 1) for k, v in value.items()}
        return [_plain(v, _active, _depth + 1) for v in value]
    finally:
        del _active[id(value)]


def _progress_factory(progress: Progress | None):
    """The runners' ``progress_factory(label) -> tick(done, total)`` over the API's
    ``progress(label, done, total)``, raising :class:`Cancelled` on ``False``."""
    if progress is None:
        return None

    def factory(label: str):
        def tick(done: int, total: int) -> None:
            if progress(label, done, total) is False:
                raise Cancelled(f"{label}: cancelled by the progress callback after "
                                f"{done} of {total} frames")
        return tick

    return factory
