"""The iGibson-like robot of ``--sim dynamic``: a pybullet differential-drive LoCoBot driven by wheel motors.

World frame: right-handed, z up, meters, kilograms, seconds, radians. The robot's base frame: x
forward, y left, z up, origin on the floor under the body's axis.

The body (:func:`build_robot`), one pybullet multibody
-------------------------------------------------------
- the chassis: a cylinder of the robot's radius (``RobotSpec.radius``, 0.18 m) from
  ``ground_clearance`` (1.5 cm, the Kobuki base's) to its height (0.8 m), holding the mass less the
  wheels' and casters', its centre of mass ``com_height`` (0.1 m) above the floor (battery and
  motors sit low in the Kobuki base);
- two drive wheels on revolute joints about the base's y axis at y = +-``wheel_base / 2``
  (iGibson's LoCoBot model: wheel radius 0.038 m, axle length 0.230 m), collision spheres of the
  wheel radius (round in every direction: one stable contact point under the axle at 40 Hz; they
  roll like the real wheels and grip sideways like them);
- two ball casters (front and back, ``caster_offset`` 0.13 m from the axis, radius 1.5 cm,
  frictionless), which keep it level as the Kobuki's do.

Total mass ``mass`` = 9.2 kg, the challenge's robot (iGibsonChallenge2021 ``Parameters.md``).
``RobotSpec.mass`` (2.4 kg) stays what the InteractiveNav metrics read (the one base link iGibson's
metric reads), as in the kinematic simulator.

Control (:func:`wheel_targets`), as iGibson's differential drive
---------------------------------------------------------------
A commanded linear velocity v (m/s) and angular velocity w (rad/s, counter-clockwise) become wheel
angular velocities ``left = (v - w L / 2) / r``, ``right = (v + w L / 2) / r`` (L the wheel base,
r the wheel radius), tracked by pybullet's velocity motors with at most ``max_wheel_torque``
(N m) each, re-applied before each of the ``substeps`` physics steps of a control step (10 Hz
actions over 40 Hz physics, the challenge's ``action_timestep`` / ``physics_timestep``). The
torque limit bounds the robot's acceleration (about 2 tau / (r m) = 5.7 m/s^2) and its push (2 tau
/ r = 53 N): light clutter is pushed aside, furniture-sized masses are not.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

from scenekit.robot import LOCOBOT, RobotSpec
from scenekit.settings import check_int, check_real, checked_keys

__all__ = [
    "SIMS",
    "DynamicRobotError",
    "DynamicRobotSettings",
    "RobotBody",
    "build_robot",
    "robot_shapes",
    "wheel_targets",
]


#: ``NavEnvConfig.sim`` / ``--sim`` values: Habitat-like sliding (:mod:`policies.envs.world`) or this robot.
SIMS = ("kinematic", "dynamic")


class DynamicRobotError(ValueError):
    """A bad dynamic-robot setting or an unstable simulation; the message names the value."""


@dataclass(frozen=True)
class DynamicRobotSettings:
    """The dynamic robot's body, motors and physics (defaults: iGibson's LoCoBot and the 2021 challenge).

    Attributes
    ----------
    mass : float
        Total mass, kg, (0, 1000]; 9.2 (the challenge's Parameters.md).
    wheel_radius : float
        Drive wheel radius, m, (0, 0.5]; 0.038 (iGibson ``Locobot.wheel_radius``).
    wheel_base : float
        Distance between the drive wheels, m, (0, 2]; 0.230 (iGibson ``Locobot.wheel_axle_length``).
    wheel_mass : float
        Mass of each drive wheel, kg, (0, 10]; 0.25.
    caster_radius : float
        Ball caster radius, m, (0, 0.1]; 0.015.
    caster_offset : float
        Distance of the front and back casters from the base's axis, m, (0, 1]; 0.13.
    ground_clearance : float
        Height of the chassis' bottom above the floor, m, [0, 0.2]; 0.015 (Kobuki).
    com_height : float
        Height of the chassis' centre of mass above the floor, m, (0, 2]; 0.1.
    max_wheel_torque : float
        Torque limit of each wheel motor, N m, (0, 100]; 1.0.
    wheel_friction : float
        Friction coefficient of the wheels, [0, 10]; 2.0 (x 0.5 of the floor: 1.0, rubber on a hard floor).
    body_friction : float
        Friction coefficient of the chassis against walls and objects, [0, 10]; 0.5.
    substeps : int
        Physics steps per control step, 1..100; 4 (40 Hz physics at 10 Hz actions, the challenge's).
    solver_iterations : int
        pybullet constraint solver iterations per physics step, 1..500; 50.
    """

    mass: float = 9.2
    wheel_radius: float = 0.038
    wheel_base: float = 0.230
    wheel_mass: float = 0.25
    caster_radius: float = 0.015
    caster_offset: float = 0.13
    ground_clearance: float = 0.015
    com_height: float = 0.1
    max_wheel_torque: float = 1.0
    wheel_friction: float = 2.0
    body_friction: float = 0.5
    substeps: int = 4
    solver_iterations: int = 50

    def __post_init__(self):
        for name, low, high, low_open in (
            ("mass", 0.0, 1000.0, True),
            ("wheel_radius", 0.0, 0.5, True),
            ("wheel_base", 0.0, 2.0, True),
            ("wheel_mass", 0.0, 10.0, True),
            ("caster_radius", 0.0, 0.1, True),
            ("caster_offset", 0.0, 1.0, True),
            ("ground_clearance", 0.0, 0.2, False),
            ("com_height", 0.0, 2.0, True),
            ("max_wheel_torque", 0.0, 100.0, True),
            ("wheel_friction", 0.0, 10.0, False),
            ("body_friction", 0.0, 10.0, False),
        ):
            value = check_real(
                "DynamicRobotSettings", name, getattr(self, name), low, high, DynamicRobotError, low_open=low_open
            )
            object.__setattr__(self, name, value)
        for name, low, high in (("substeps", 1, 100), ("solver_iterations", 1, 500)):
            check_int("DynamicRobotSettings", name, getattr(self, name), low, high, DynamicRobotError)
        if 2 * self.wheel_mass + 2 * _CASTER_MASS >= self.mass:
            raise DynamicRobotError(
                f"DynamicRobotSettings: the wheels ({self.wheel_mass:g} kg each) and casters leave no mass for the "
                f"chassis of a {self.mass:g} kg robot"
            )

    @classmethod
    def from_dict(cls, values: dict) -> "DynamicRobotSettings":
        """Settings from a mapping (YAML); unknown keys raise, listing the valid ones."""
        return cls(**checked_keys(values, cls, DynamicRobotError))

    def to_dict(self) -> dict:
        return asdict(self)


_CASTER_MASS = 0.05  # kg each


@dataclass(frozen=True)
class RobotBody:
    """The robot's pybullet multibody.

    Attributes
    ----------
    body : int
        pybullet body id.
    wheels : tuple of int
        Joint (= link) indices of the left and right drive wheels.
    casters : tuple of int
        Link indices of the front and back casters.
    base_z : float
        Height of the base frame (the chassis' centre) above the floor when resting, m.
    """

    body: int
    wheels: tuple
    casters: tuple
    base_z: float


def robot_shapes(client, robot: RobotSpec, settings: DynamicRobotSettings) -> tuple[int, int, int]:
    """The chassis, wheel and caster collision shapes (created once per client, reused by :func:`build_robot`)."""
    import pybullet

    chassis_height = robot.height - settings.ground_clearance
    chassis = client.createCollisionShape(pybullet.GEOM_CYLINDER, radius=robot.radius, height=chassis_height)
    wheel = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=settings.wheel_radius)
    caster = client.createCollisionShape(pybullet.GEOM_SPHERE, radius=settings.caster_radius)
    return chassis, wheel, caster


def build_robot(
    client, shapes, robot: RobotSpec = LOCOBOT, settings: DynamicRobotSettings = DynamicRobotSettings()
) -> RobotBody:
    """The robot (module docstring) resting at the origin, facing +x; ``shapes`` from :func:`robot_shapes`."""
    import pybullet

    chassis, wheel, caster = shapes
    s = settings
    if s.wheel_base / 2 + s.wheel_radius > robot.radius or s.caster_offset + s.caster_radius > robot.radius:
        raise DynamicRobotError(
            f"DynamicRobotSettings: wheels (base {s.wheel_base:g} m) or casters (offset {s.caster_offset:g} m) "
            f"stick out of the {robot.radius:g} m body"
        )
    chassis_height = robot.height - s.ground_clearance
    base_z = s.ground_clearance + 0.5 * chassis_height
    chassis_mass = s.mass - 2 * s.wheel_mass - 2 * _CASTER_MASS
    half_base = 0.5 * s.wheel_base
    wheel_z = s.wheel_radius - base_z
    caster_z = s.caster_radius - base_z
    quarter = [math.sin(math.pi / 4), 0.0, 0.0, math.cos(math.pi / 4)]  # wheel frames: z axis along the base's y
    body = client.createMultiBody(
        baseMass=chassis_mass,
        baseCollisionShapeIndex=chassis,
        basePosition=[0.0, 0.0, base_z],
        baseInertialFramePosition=[0.0, 0.0, s.com_height - base_z],
        linkMasses=[s.wheel_mass, s.wheel_mass, _CASTER_MASS, _CASTER_MASS],
        linkCollisionShapeIndices=[wheel, wheel, caster, caster],
        linkVisualShapeIndices=[-1, -1, -1, -1],
        linkPositions=[
            [0.0, half_base, wheel_z],
            [0.0, -half_base, wheel_z],
            [s.caster_offset, 0.0, caster_z],
            [-s.caster_offset, 0.0, caster_z],
        ],  # fmt: skip
        linkOrientations=[quarter, quarter, [0, 0, 0, 1], [0, 0, 0, 1]],
        linkInertialFramePositions=[[0.0, 0.0, 0.0]] * 4,
        linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]] * 4,
        linkParentIndices=[0, 0, 0, 0],
        linkJointTypes=[pybullet.JOINT_REVOLUTE, pybullet.JOINT_REVOLUTE, pybullet.JOINT_FIXED, pybullet.JOINT_FIXED],
        linkJointAxis=[[0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0], [0.0, 0.0, 1.0]],
    )
    if body < 0:
        raise DynamicRobotError("pybullet refused the dynamic robot's body")
    # one call per link with friction only: pybullet ignores a whole link call that also sets damping
    # or the activation state (those are the base's)
    for link, friction in ((-1, s.body_friction), (0, s.wheel_friction), (1, s.wheel_friction), (2, 0.0), (3, 0.0)):
        client.changeDynamics(body, link, lateralFriction=friction, rollingFriction=0.0, spinningFriction=0.0)
    client.changeDynamics(
        body, -1, linearDamping=0.0, angularDamping=0.0, activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING
    )
    for link, friction in ((-1, s.body_friction), (0, s.wheel_friction), (2, 0.0)):
        if abs(client.getDynamicsInfo(body, link)[1] - friction) > 1e-9:
            raise DynamicRobotError(f"pybullet did not take the friction of the robot's link {link}")
    return RobotBody(body, (0, 1), (2, 3), base_z)


def wheel_targets(linear: float, angular: float, settings: DynamicRobotSettings) -> tuple[float, float]:
    """(left, right) wheel angular velocities, rad/s, for a base velocity ``linear`` m/s and ``angular``
    rad/s (counter-clockwise). The wheel frames' z axis points along the base's +y (left), so a wheel
    turning positively about it rolls the robot backwards: the signs are flipped here."""
    half = 0.5 * settings.wheel_base * angular
    r = settings.wheel_radius
    return -(linear - half) / r, -(linear + half) / r
