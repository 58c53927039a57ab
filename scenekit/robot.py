"""The robot every part of dynnav models: one :class:`RobotSpec`, the paper's LoCoBot by default.

The navmesh (clearance and erosion), the environment (speeds, mass), the crowd (pedestrian speeds
and collision radius) and the depth sensor (camera mount) all read their robot figures from here,
so a different robot is one object, not six defaults to keep in step.

Frames: the camera mount is given in the robot's base frame (z up, x forward, right-handed).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import asdict, dataclass

from scenekit.settings import check_real, checked_keys

__all__ = ["LOCOBOT", "RobotError", "RobotSpec"]


class RobotError(ValueError):
    """A bad robot setting: the message names the field, its range and the value."""


@dataclass(frozen=True)
class RobotSpec:
    """A differential-drive robot: body cylinder, speed limits, mass and depth-camera mount.

    Attributes
    ----------
    radius : body radius, meters, (0, 5]; LoCoBot 0.18 (paper).
    height : body height, meters, (0, 5]; LoCoBot 0.8 (paper): the headroom a navmesh cell needs.
    max_linear_speed : forward / backward speed limit, m/s, (0, 5]; 0.5 (paper).
    max_angular_speed : turning speed limit, rad/s, (0, 2 pi]; pi / 2 = 90 deg/s (paper).
    mass : kilograms, (0, 1000]; 2.4, the iGibson LoCoBot's (InteractiveNav's effort metrics).
    camera_height : depth camera height above the floor, meters, (0, 5]; 0.88, the LoCoBot camera
        of Habitat's PointNav challenge 2021 config (the paper's 0.8 m is the body, not the camera).
    camera_pitch_deg : camera tilt about its right axis, degrees, [-89, 89]; negative looks down.
        Default 0 (level; the authors used -20).
    """

    radius: float = 0.18
    height: float = 0.8
    max_linear_speed: float = 0.5
    max_angular_speed: float = math.pi / 2
    mass: float = 2.4
    camera_height: float = 0.88
    camera_pitch_deg: float = 0.0

    def __post_init__(self) -> None:
        for name, low, high, low_open in (
            ("radius", 0, 5, True),
            ("height", 0, 5, True),
            ("max_linear_speed", 0, 5, True),
            ("max_angular_speed", 0, 2 * math.pi, True),
            ("mass", 0, 1000, True),
            ("camera_height", 0, 5, True),
            ("camera_pitch_deg", -89, 89, False),
        ):
            value = check_real("RobotSpec", name, getattr(self, name), low, high, RobotError, low_open=low_open)
            object.__setattr__(self, name, value)

    @classmethod
    def from_dict(cls, values: Mapping) -> RobotSpec:
        """A robot from a mapping (YAML section); unknown keys raise :class:`RobotError`."""
        return cls(**checked_keys(values, cls, RobotError))

    def to_dict(self) -> dict:
        """The fields as a plain dict (``from_dict(to_dict())`` round-trips)."""
        return asdict(self)


LOCOBOT = RobotSpec()
"""The paper's robot (LoCoBot: radius 0.18 m, height 0.8 m, 0.5 m/s, 90 deg/s, 2.4 kg)."""
