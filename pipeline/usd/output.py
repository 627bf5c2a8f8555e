"""Writing USD files: the format an output path asks for, checks before any simulating,
customLayerData values, and the atomic export every writer of the package uses."""

from __future__ import annotations

import errno
import os
import re
import stat
from pathlib import Path
from typing import Mapping

import numpy as np
from pxr import Sdf, Tf, Vt

from pipeline.errors import InputError
from pipeline.files.atomic import os_error_text, publish, staged_path, sync

__all__ = ["file_format", "check_output_path", "layer_data_value", "write_layer_atomically",
           "reload_layer"]


def file_format(out: Path) -> str:
    ext = out.suffix.lower()
    if ext in (".usdc", ".usd"):
        return "usdc"
    if ext == ".usda":
        return "usda"
    raise InputError(
        f"unsupported output extension {out.suffix!r}: use .usd or .usdc (binary) or .usda (text)",
        path=out,
    )


def check_output_path(out_path, input_path=None, stage=None) -> None:
    """Raise InputError now, before any simulating, for an output that cannot be written:
    an unsupported extension, the input itself or any layer the input stage opens
    (sublayers, references, payloads, value clips: overwriting one would destroy part of
    the input), an existing folder, named pipe, device or socket at the output's or its
    report's path (only a regular file is replaced), anything but a regular file at the
    path of its lock (``<output>.lock``), or a folder that cannot be made. ``stage``: the input stage when it is already open."""
    from pipeline.output.report import report_path

    out = Path(out_path)
    file_format(out)
    if input_path is not None:
        inp = Path(input_path)
        if same_file(out, inp):
            raise InputError("the output would overwrite the input; choose another output "
                             "path", path=out)
        if inp.suffix.lower() in USD_EXTENSIONS:
            from .dependencies import stage_files

            opened = stage_files(inp if stage is None else stage)
            layer = next((f for f in opened if same_file(out, f)), None)
            if layer is not None:
                raise InputError(
                    f"the output is a layer that the input {inp} opens (a sublayer, "
                    "reference, payload or value clip): writing it would overwrite part of "
                    "the input; choose another output path", path=out)
    for p, what in ((out, "the output"), (report_path(out), "its report")):
        if p.is_dir():
            raise InputError(f"{what} would go where a folder is ({p}); name a file",
                             path=out)
        kind = _special_kind(p)
        if kind is not None:
            raise InputError(f"{what} would replace {p}, which is {kind}, not a regular "
                             "file: choose another output path (or remove it)", path=out)
    from pipeline.output.lock import lock_path

    lock = lock_path(out)
    if os.path.lexists(lock) and _special_kind(lock) is not None or lock.is_dir():
        raise InputError(f"{lock} is in the way of the output's lock file (it is not a "
                         "regular file): remove it", path=out)
    parent = out.resolve().parent
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"cannot make the output's folder: {parent} is a file", path=out)
    if not os.access(parent, os.W_OK):
        raise InputError(f"cannot write the output: {parent} is not writable", path=out)


def _special_kind(path: Path) -> str | None:
    """What ``path`` is when it exists and is neither a regular file nor a folder (after
    symbolic links), else None."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return None  # absent (or a dangling link): nothing to replace
    if stat.S_ISREG(mode) or stat.S_ISDIR(mode):
        return None
    for test, kind in ((stat.S_ISFIFO, "a named pipe (FIFO)"),
                       (stat.S_ISCHR, "a character device"),
                       (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket")):
        if test(mode):
            return kind
    return "not a regular file"


#: extensions of the USD files a stage can be opened from
USD_EXTENSIONS = (".usd", ".usda", ".usdc", ".usdz")


def same_file(a: Path, b: Path) -> bool:
    """Whether two paths name one file (after symbolic links; hard links too when both
    exist)."""
    if a.resolve() == b.resolve():
        return True
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except OSError:
        return False


def layer_data_value(v):
    """A customLayerData value USD can store."""
    if isinstance(v, (bool, int, float, str)):
        return v
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, os.PathLike):
        return os.fspath(v)
    if isinstance(v, Mapping):
        return {str(k): layer_data_value(x) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        items = [x.item() if isinstance(x, np.generic) else x for x in v]
        if all(isinstance(x, str) for x in items):
            return Vt.StringArray(items)
        if all(isinstance(x, int) and not isinstance(x, bool) for x in items):
            return Vt.Int64Array(items)
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in items):
            return Vt.DoubleArray([float(x) for x in items])
        return Vt.StringArray([str(x) for x in items])
    if v is None:
        return ""
    return str(v)


#: most characters of USD's own words kept in a message
_USD_WORDS = 200


def usd_error_text(text: str) -> str:
    """One short line for what USD said when a write failed: the OS error it reports
    (``"No space left on device (ENOSPC)"``) when it names one, else its first message.
    USD repeats an error for every chunk it fails to write (tens of kilobytes for a
    large cache); none of that repetition belongs in a message."""
    for code, name in sorted(errno.errorcode.items()):
        words = os.strerror(code)
        if words and not words.startswith("Unknown error") and words in text:
            return f"{words} ({name})"
    said = re.findall(r" : '(.*?)'(?= Error in |$)", text)
    first = (said[0] if said else text).strip()
    return first if len(first) <= _USD_WORDS else first[:_USD_WORDS - 3] + "..."


def write_layer_atomically(layer: Sdf.Layer, out: Path, fmt: str, publish_to=None) -> None:
    """Export `layer` to a temporary file beside `out`, then rename it over `out`.

    On any failure the temporary file is removed and `out` is left as it was; OS and USD
    write errors become an InputError naming `out`. ``publish_to(tmp, out)``, when given,
    takes the finished temporary file over instead of the rename (a
    :class:`pipeline.output.pair.OutputPair` publishes the cache with its report; it then
    calls :func:`reload_layer` after its rename)."""
    tmp = None
    try:
        tmp = staged_path(out)
        try:
            ok = layer.Export(str(tmp), args={"format": fmt})
        except Tf.ErrorException as exc:
            said = usd_error_text(" ".join(str(exc).split()))
            raise InputError(f"cannot write the output ({said})", path=out) from None
        if not ok:
            raise InputError("cannot write the output (USD could not export the layer)",
                             path=out)
        sync(tmp)
        if publish_to is not None:
            publish_to(tmp, out)
            tmp = None
            return
        publish(tmp, out)
        tmp = None
    except OSError as exc:
        raise InputError(f"cannot write the output ({os_error_text(exc)})", path=out) \
            from None
    finally:
        if tmp is not None:
            try:
                os.unlink(tmp)
            except FileNotFoundError:
                pass
    reload_layer(out)


def reload_layer(path) -> None:
    """Reload a layer of that name already open in this process (it would be stale
    after its file was replaced)."""
    existing = Sdf.Layer.Find(str(path))
    if existing:
        existing.Reload(force=True)
