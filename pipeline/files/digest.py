"""The one value hasher: sha256 of what a cache or result depends on, by value.

:func:`feed` writes a value's bytes into a ``hashlib`` object with a tag for its kind,
so that equal values give equal digests in any process and on any machine, and values
of different kinds or shapes never collide by accident:

=====================  ==================================================================
value                  fed as
=====================  ==================================================================
scipy sparse matrix    ``csr<shape>``, then its sorted CSR ``indptr``, ``indices``, ``data``
numpy array            ``<dtype.str><shape>``, then its C-order bytes
dataclass instance     its class name, then each field's name and value
list, tuple            ``seq<len>``, then each item
dict                   ``map<len>``, then each ``str(key)`` (sorted) and its value
anything else          ``repr(value)`` (str, int, float, bool, None)
=====================  ==================================================================

The subspace cache keys (:func:`pipeline.physics.subspace.subspace_key`) are digests of
this stream, and existing caches on disk hold them: the byte stream of every kind above
but ``dict`` is fixed, and a test pins a key computed before this module existed.
"""

from __future__ import annotations

import hashlib
from dataclasses import fields, is_dataclass

import numpy as np
import scipy.sparse as sp

__all__ = ["feed", "value_digest", "file_sha256"]

#: bytes read at a time when hashing a file
_CHUNK = 1 << 20


def feed(h, value) -> None:
    """Feed ``value`` (arrays, sparse matrices, dataclasses, sequences, dicts, plain
    data) into the hash object ``h``."""
    if sp.issparse(value):
        m = sp.csr_matrix(value)
        m.sort_indices()
        h.update(f"csr{m.shape}".encode())
        for a in (m.indptr, m.indices, m.data):
            feed(h, a)
    elif isinstance(value, np.ndarray):
        a = np.ascontiguousarray(value)
        h.update(f"{a.dtype.str}{a.shape}".encode())
        h.update(a.tobytes())
    elif is_dataclass(value) and not isinstance(value, type):
        h.update(type(value).__name__.encode())
        # a dataclass may name the fields its digest covers (new fields at their
        # defaults left out, so that keys from before them stay valid)
        named = getattr(value, "digest_fields", None)
        pairs = named() if named is not None else \
            [(f.name, getattr(value, f.name)) for f in fields(value)]
        for name, v in pairs:
            h.update(name.encode())
            feed(h, v)
    elif isinstance(value, (list, tuple)):
        h.update(f"seq{len(value)}".encode())
        for v in value:
            feed(h, v)
    elif isinstance(value, dict):
        h.update(f"map{len(value)}".encode())
        for k in sorted(value, key=str):
            h.update(str(k).encode())
            feed(h, value[k])
    else:
        h.update(repr(value).encode())


def value_digest(*parts) -> str:
    """Hex sha256 of ``parts`` fed in order."""
    h = hashlib.sha256()
    for part in parts:
        feed(h, part)
    return h.hexdigest()


def file_sha256(path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(_CHUNK):
            h.update(chunk)
    return h.hexdigest()
