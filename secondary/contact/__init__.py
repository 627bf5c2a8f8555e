"""Contact: the IPC barrier as a term of the incremental potential (optional ``ipctk``).

- :mod:`.settings`: ``ContactSettings`` (the barrier's reach, self-contact, a ground);
- :mod:`.surface`: ``ContactSurface``, the colliding surface as an affine map of ``u_c``;
- :mod:`.barrier`: the barrier on squared distances and the ground plane's term and CCD;
- :mod:`.potential`: ``ContactPotential`` (energy, gradient, Hessian, the collision-free
  step, the exclusion rule, the adaptive stiffness);
- :mod:`.pairs`: primitive pairs of the broad phase (candidates less excluded pairs, the
  pairs closer than a distance, the vertex-pair filter of rest neighbours);
- :mod:`.candidate_cache`: ``CandidateCache``, one broad phase reused while the surface
  stays near where it ran;
- :mod:`.deps`: the optional import, with the extra named.
"""

from .deps import ipctk_version, require_ipctk
from .potential import ContactPotential
from .settings import DEFAULT_DISTANCE_FRACTION, ContactSettings
from .surface import ContactSurface, Obstacles

__all__ = ["ContactPotential", "ContactSettings", "ContactSurface", "Obstacles",
           "DEFAULT_DISTANCE_FRACTION", "require_ipctk", "ipctk_version"]
