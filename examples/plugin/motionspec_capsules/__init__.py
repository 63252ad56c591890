"""motionspec-capsules: the ``capsule_distance`` self-collision term, a motionspec plugin.

Registered through the ``motionspec.constraints`` entry point group (see this package's
``pyproject.toml``); nothing in motionspec knows about it.
"""

from motionspec_capsules.capsules import CapsuleDistance, segment_distance_squared

__all__ = ["CapsuleDistance", "segment_distance_squared"]
