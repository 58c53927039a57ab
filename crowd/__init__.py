"""crowd: episode-seeded pedestrians walking navmesh shortest paths, and their collision checks.

- :class:`Crowd` / :class:`CrowdSettings` (``crowd.pedestrians``): per-episode endpoints,
  paths and speeds drawn from a ``numpy.random.Generator``; vectorized ping-pong motion;
  ``actors()`` for ``scenekit.render.depth.DepthSensor``.
- :class:`PedestrianCollisions` (``crowd.collision``): the paper's rule, a collision when the
  agent's center is within 0.3 m (2-D) of a pedestrian's; analytic (default) or python-fcl.
- :class:`OrcaCrowd` / :class:`OrcaSettings` (``crowd.orca``): pedestrians as the iGibson 2021
  challenge ran them, ORCA (pyrvo, the ``orca`` extra) among each other, the static scene and the robot.

Imports scenekit only.
"""

from crowd.collision import BACKENDS, CollisionCheck, CrowdError, PedestrianCollisions
from crowd.orca import PEDESTRIAN_MODELS, OrcaCrowd, OrcaSettings
from crowd.pedestrians import ACTOR_SHAPES, START_POSITIONS, Crowd, CrowdSettings

__all__ = [
    "ACTOR_SHAPES",
    "BACKENDS",
    "PEDESTRIAN_MODELS",
    "START_POSITIONS",
    "CollisionCheck",
    "Crowd",
    "CrowdError",
    "CrowdSettings",
    "OrcaCrowd",
    "OrcaSettings",
    "PedestrianCollisions",
]
