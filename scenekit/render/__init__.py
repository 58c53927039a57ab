"""scenekit.render: the egocentric depth camera (open3d ray casting) and the moving actors it draws.

Needs open3d (the ``render`` extra) to build a :class:`DepthSensor`; ``import scenekit`` does not
import this package (its names are loaded on first use). World frame: z up, meters, radians.

- :mod:`~scenekit.render.depth` - :class:`DepthSensor`, :class:`DepthSensorSettings`,
  :class:`DepthSource`, :class:`CameraPose`, :class:`DepthSensorError`.
- :mod:`~scenekit.render.actors` - :class:`ActorSet` (cylinders, boxes, humans) and their ray kernels.
"""

from scenekit.render.actors import HUMAN_HEIGHT_M, HUMAN_PARTS, HUMAN_RADIUS_M, ActorSet
from scenekit.render.depth import PRESETS, CameraPose, DepthSensor, DepthSensorError, DepthSensorSettings, DepthSource

__all__ = [
    "ActorSet",
    "HUMAN_HEIGHT_M",
    "HUMAN_PARTS",
    "HUMAN_RADIUS_M",
    "CameraPose",
    "DepthSensor",
    "DepthSensorError",
    "DepthSensorSettings",
    "DepthSource",
    "PRESETS",
]
