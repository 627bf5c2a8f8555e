"""Reading one mapping of a config: typed values, unknown keys refused with the nearest
valid one, every error naming the file and the key path (``characters[0].material.jiggle``).
Used by the shot config (:mod:`pipeline.config.shot`), the material keys
(:mod:`pipeline.config.material`) and the batch config (:mod:`pipeline.batch.config`)."""

from __future__ import annotations

import difflib
from pathlib import Path

from ..errors import InputError
from .yamlload import echo

__all__ = ["Reader", "given", "nearest"]


def given(value, default):
    """``value`` unless it is absent (None): an explicit 0 is a value."""
    return default if value is None else value


def nearest(key: str, valid) -> str:
    close = difflib.get_close_matches(key, list(valid), n=1, cutoff=0.5)
    return f" (did you mean '{close[0]}'?)" if close else (
        " (valid keys: " + ", ".join(sorted(valid)) + ")")


class Reader:
    """Reads one mapping of a config, naming the file and the key path in every error."""

    def __init__(self, data, path, where: str):
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise InputError(f"expected a mapping, got {type(data).__name__}", path, where or None)
        self.data, self.path, self.where = data, path, where

    def key(self, name: str) -> str:
        return f"{self.where}.{name}" if self.where else name

    def check_keys(self, valid, nullable=()) -> None:
        """Refuse unknown keys, and ``null`` for a key that gives it no meaning (only
        the ``nullable`` ones do: leaving a key out takes its default)."""
        for k in self.data:
            if k not in valid:
                name = str(k) if len(str(k)) <= 60 else echo(str(k), 60)
                raise InputError(f"unknown key{nearest(name, valid)}", self.path,
                                 self.key(name))
            if self.data[k] is None and k not in nullable:
                raise InputError("null is not a value of this key: leave the key out to "
                                 "take its default", self.path, self.key(str(k)))

    def error(self, name, message):
        return InputError(message, self.path, self.key(name))

    def get(self, name, default=None):
        return self.data.get(name, default)

    def number(self, name, default=None, positive=False, nonnegative=False, lo=None, hi=None):
        v = self.data.get(name, default)
        if v is None:
            return None
        if isinstance(v, str):  # PyYAML reads 1e5 and 2.0e4 (no exponent sign) as strings
            try:
                v = float(v)
            except ValueError:
                raise self.error(name, f"expected a number, got {echo(v)}") from None
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self.error(name, f"expected a number, got {echo(v)}")
        v = float(v)
        if v != v or v in (float("inf"), float("-inf")):
            raise self.error(name, f"expected a finite number, got {v}")
        if positive and not v > 0:
            raise self.error(name, f"must be positive, got {v}")
        if nonnegative and v < 0:
            raise self.error(name, f"must be nonnegative, got {v}")
        if lo is not None and not v > lo or hi is not None and not v < hi:
            within = (f"strictly between {lo:g} and {hi:g}" if lo is not None and hi is not None
                      else f"above {lo:g}" if lo is not None else f"below {hi:g}")
            raise self.error(name, f"must lie {within}, got {v:g}")
        return v

    def integer(self, name, default=None, minimum=None, maximum=None, why=""):
        v = self.data.get(name, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int):
            raise self.error(name, f"expected a whole number, got {echo(v)}")
        if minimum is not None and v < minimum:
            raise self.error(name, f"must be at least {minimum}, got {echo(v)}")
        if maximum is not None and v > maximum:
            raise self.error(name, f"must be at most {maximum}{why}, got {echo(v)}")
        return v

    def boolean(self, name, default):
        v = self.data.get(name, default)
        if not isinstance(v, bool):
            raise self.error(name, f"expected true or false, got {echo(v)}")
        return v

    def string(self, name, default=None, choices=None):
        v = self.data.get(name, default)
        if v is None:
            return None
        if not isinstance(v, str):
            raise self.error(name, f"expected a string, got {echo(v)}")
        if choices is not None and v not in choices:
            raise self.error(name, f"must be one of {', '.join(choices)}, got {echo(v)}"
                             + nearest(v, choices).replace("valid keys", "choices"))
        return v

    def vector3(self, name, default=None):
        v = self.data.get(name, default)
        if v is None:
            return None
        if (not isinstance(v, (list, tuple)) or len(v) != 3
                or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in v)):
            raise self.error(name, f"expected three numbers [x, y, z], got {echo(v)}")
        if not all(abs(float(c)) < float("inf") for c in v):
            raise self.error(name, f"expected three finite numbers, got {echo(v)}")
        return tuple(float(c) for c in v)

    def path_value(self, name, required=False):
        v = self.data.get(name)
        if v is None:
            if required:
                raise InputError(f"missing required key '{name}'", self.path, self.key(name) if self.where else None)
            return None
        if not isinstance(v, str) or not v:
            raise self.error(name, f"expected a file path, got {echo(v)}")
        p = Path(v).expanduser()
        if not p.is_absolute() and self.path is not None:
            p = Path(self.path).resolve().parent / p
        return p.resolve()

    def sub(self, name):
        return Reader(self.data.get(name), self.path, self.key(name))
