"""motionspec-capsules: the ``capsule_distance`` self-collision term, a motionspec plugin.

Registered through the ``motionspec.constraints`` entry point group (see this package's
``pyproject.toml``); nothing in motionspec knows about it.
"""

from motionspec_capsules.capsules import (
    CapsuleDistance,
    distance_candidates,
    interior_row,
    segment_distance_squared,
)

__all__ = ["CapsuleDistance", "distance_candidates", "interior_row", "segment_distance_squared"]
