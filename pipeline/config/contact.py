"""The ``contact`` key of a character: what its secondary motion must not pass through.

    contact:
      ground: {height: 0.0}        # an infinite plane normal to the stage's up axis
      colliders: [/World/Floor]    # mesh prims of the stage
      self: true                   # distant parts of the same surface
      distance: 0.005              # the barrier's reach d_hat, in stage units

Replaced whole when a character sets it over ``defaults`` (as ``subspace``).
"""

from __future__ import annotations

from dataclasses import dataclass

from .reader import Reader as _Reader

__all__ = ["ContactConfig"]


@dataclass(frozen=True)
class ContactConfig:
    """A character's contact (docs/config.md "contact").

    ``ground_height``: the ground plane's height along the up axis (stage units), None:
    no ground. ``colliders``: mesh prim paths. ``self_contact``: the body's own distant
    parts collide. ``distance``: ``d_hat`` in stage units, None: the default (a fraction
    of the body's size, :data:`secondary.contact.DEFAULT_DISTANCE_FRACTION`).
    """

    ground_height: float | None = None
    colliders: tuple = ()
    self_contact: bool = False
    distance: float | None = None

    KEYS = ("ground", "colliders", "self", "distance")

    @classmethod
    def read(cls, r: _Reader) -> "ContactConfig":
        r.check_keys(cls.KEYS)
        height = None
        if r.get("ground") is not None:
            g = r.sub("ground")
            g.check_keys(("height",))
            height = g.number("height", 0.0)
        cols = r.get("colliders", [])
        if not isinstance(cols, list) or not all(isinstance(c, str) and c.startswith("/")
                                                 for c in cols):
            raise r.error("colliders", "expected a list of mesh prim paths such as "
                                       "[/World/Floor]")
        return cls(ground_height=height, colliders=tuple(cols),
                   self_contact=r.boolean("self", False),
                   distance=r.number("distance", None, positive=True))
