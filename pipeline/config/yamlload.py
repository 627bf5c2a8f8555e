"""YAML config files read as bounded data, and values echoed into messages at a bounded
length.

``yaml.safe_load`` builds plain data only, but YAML aliases let a few hundred bytes
stand for a structure of billions of values (a "billion laughs": each anchor a list of
nine aliases of the one before), or for a structure that contains itself. PyYAML builds
those without expanding them (the aliases share one object), so loading is cheap; what
comes after is not: hashing the config (its digest, in every output), printing a value
in a message, or walking it. :func:`load_yaml` therefore measures the data as it would
be expanded (each shared value counted once per reference, in time linear in the
distinct values) and refuses more than :data:`MAX_VALUES` values, more than
:data:`MAX_DEPTH` levels of nesting, or a structure that contains itself. :func:`echo`
quotes a value in a message at most :data:`ECHO_CHARS` characters long, whatever its
size.

A key given twice in one mapping is refused (PyYAML would keep the last value
silently), naming the key and both lines; a merge key (``<<: *base``) may still be
overridden, as YAML means it to be. Every YAML file the tool reads (shot configs, batch
files, the shots of a batch) goes through :func:`load_yaml`.
"""

from __future__ import annotations

import reprlib
from pathlib import Path

import yaml

from ..errors import InputError

__all__ = ["load_yaml", "parse_yaml", "measure", "echo", "MAX_VALUES", "MAX_DEPTH", "MAX_BYTES",
           "ECHO_CHARS"]

#: most values (scalars, lists and mappings, counting every reference of an alias) a
#: config may expand to; a shot config with a thousand characters has about 1e5
MAX_VALUES = 1_000_000
#: most levels of nesting (a shot config has about 5)
MAX_DEPTH = 50
#: largest config file read, bytes
MAX_BYTES = 16 << 20
#: longest quotation of a value in a message, characters
ECHO_CHARS = 80

_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxdict, _REPR.maxlist, _REPR.maxtuple = 2, 4, 6, 6
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 60, 60, 40


def echo(value, limit: int = ECHO_CHARS) -> str:
    """``repr(value)`` cut to at most ``limit`` characters (bounded work for any value,
    an expanded alias bomb included)."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


class DuplicateKey(yaml.YAMLError):
    """A mapping gives one key twice (``key``, ``lines``: 1-based, first and second)."""

    def __init__(self, key, lines: tuple):
        self.key, self.lines = key, lines
        super().__init__(f"key {echo(key)} is given twice in one mapping (lines {lines[0]} "
                         f"and {lines[1]}): YAML would keep only the last; remove one")


class _Loader(yaml.SafeLoader):
    """``yaml.SafeLoader`` that refuses a key given twice in a mapping."""

    def construct_mapping(self, node, deep=False):
        if isinstance(node, yaml.MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                key = self.construct_object(key_node, deep=True)
                line = key_node.start_mark.line + 1
                try:
                    if key in seen:
                        raise DuplicateKey(key, (seen[key], line))
                    seen[key] = line
                except TypeError:  # an unhashable key: construct_mapping refuses it
                    continue
        return super().construct_mapping(node, deep)


def parse_yaml(text: str):
    """``yaml.safe_load(text)`` refusing duplicate keys (:class:`DuplicateKey`)."""
    loader = _Loader(text)
    try:
        return loader.get_single_data()
    finally:
        loader.dispose()


class _TooLarge(Exception):
    def __init__(self, what: str):
        self.what = what


def measure(data) -> tuple[int, int]:
    """(values, depth) of ``data`` as expanded: every reference of a shared list or
    mapping counted in full. Stops early past :data:`MAX_VALUES` or :data:`MAX_DEPTH`.

    Raises
    ------
    ValueError
        The data contains itself, is nested deeper than MAX_DEPTH, or expands to more
        than MAX_VALUES values (the message says which).
    """
    memo: dict = {}
    active: set = set()

    def walk(x, level: int):
        if not isinstance(x, (list, dict)):
            return 1, 0
        key = id(x)
        if key in memo:
            if level + memo[key][1] > MAX_DEPTH:
                raise _TooLarge(f"nested more than {MAX_DEPTH} levels deep")
            return memo[key]
        if key in active:
            raise _TooLarge("a YAML alias refers to a structure that contains it (a "
                            "recursive structure)")
        if level >= MAX_DEPTH:
            raise _TooLarge(f"nested more than {MAX_DEPTH} levels deep")
        active.add(key)
        items = list(x.keys()) + list(x.values()) if isinstance(x, dict) else x
        count, depth = 1, 0
        for item in items:
            c, d = walk(item, level + 1)
            count += c
            depth = max(depth, d + 1)
            if count > MAX_VALUES:
                raise _TooLarge(f"expands to more than {MAX_VALUES:,} values (YAML aliases "
                                "repeated inside each other)")
        active.discard(key)
        memo[key] = (count, depth)
        return count, depth

    try:
        return walk(data, 0)
    except _TooLarge as err:
        raise ValueError(err.what) from None


def load_yaml(path, what: str = "config"):
    """The data of a YAML file (``yaml.safe_load``), refused with an :class:`InputError`
    naming ``path`` when it cannot be read, is not YAML, is larger than
    :data:`MAX_BYTES`, or expands (through aliases) past :func:`measure`'s bounds."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise InputError(f"the {what} is {size / 2**20:.1f} MiB ({size:,} bytes), larger "
                             f"than the {MAX_BYTES >> 20} MiB a {what} may be", path)
        if not path.is_file() and path.exists():
            raise InputError(f"the {what} is not a file", path)
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{what} not found", path) from None
    except UnicodeDecodeError:
        raise InputError(f"the {what} is not a text file (not UTF-8)", path) from None
    except OSError as err:
        raise InputError(f"cannot read the {what}: {err.strerror or err}", path) from None
    try:
        data = parse_yaml(text)
    except DuplicateKey as err:
        raise InputError(str(err), path) from None
    except yaml.YAMLError as err:
        raise InputError(f"not valid YAML: {_cut(str(err), 400)}", path) from None
    except RecursionError:
        raise InputError(f"not a usable {what}: nested too deeply", path) from None
    try:
        measure(data)
    except ValueError as err:
        raise InputError(f"not a usable {what}: {err}", path) from None
    return data


def _cut(text: str, limit: int) -> str:
    return text if len(text) <= limit else text[:limit - 3] + "..."
