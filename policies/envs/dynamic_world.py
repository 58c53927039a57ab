"""The world of ``--sim dynamic``: the wheeled robot, the static proxy and any movable objects in one
pybullet world, stepped at 40 Hz under 10 Hz actions.

World frame: right-handed, z up, meters, kilograms, seconds, radians. :class:`DynamicWorld` is a
:class:`~policies.envs.push_world.PushWorld` (the same flat floor, proxy boxes, InteractiveNav
objects, drawing and pose bookkeeping) whose agent is the differential-drive robot of
:mod:`policies.envs.dynamic_robot` instead of a kinematic cylinder, and whose static boxes collide
with the robot too: the robot stops, or turns, against a wall as a real base does; nothing slides
it along the wall (the kinematic simulator, :mod:`policies.envs.world`, does).

One control step (:meth:`DynamicWorld.drive`)
---------------------------------------------
``substeps`` physics steps (4, 40 Hz), the wheel motors re-commanded before each
(:func:`~policies.envs.dynamic_robot.wheel_targets`); the robot keeps its velocity from one control
step to the next (inertia), and its pose is what the physics made of it. Then:

- ``collided`` (the reward's I_col): the robot touched a proxy box in any of the physics steps;
- the robot's centre is kept on the navmesh island (the episode's geodesic needs it): the proxy
  blocks everything beyond about one fine cell (2.5 cm) of the island, so a centre off the island
  is at most that far out; it is moved to the nearest island point (``CollisionProxy.project``)
  and the physics continues from there (velocities kept). This is the one non-physical correction;
- Effort Efficiency, as iGibson's ``InteractiveNavRandomTask`` counts it: from the robot's contact
  points after the last physics step (iGibson reads ``collision_links`` after the simulator step),
  less those with the floor, ``force`` = |sum_c f_c n_c| (objects and the static scene alike, as
  iGibson's robot-scene contacts count), and ``displacement`` = sum over the objects among those
  contacts of mass x |delta position| (3-D, over the control step), objects moved by another object
  not counted. Remaining differences from iGibson: the static scene is the proxy's boxes (iGibson's
  scene objects, furniture included, are movable bodies, and touching them adds their displacement);
  iGibson's robot mass in the metric is one link's, here ``RobotSpec.mass`` (2.4 kg) as in the
  kinematic simulator.

Replay: every reset removes the objects and the robot, last created first, and builds them anew
(the proxy boxes are kept while the island is the same), so bullet's body arrays and contact caches
are those of a fresh world: the same episode replays bit for bit whatever ran before it.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from policies.envs.dynamic_robot import (
    DynamicRobotError,
    DynamicRobotSettings,
    build_robot,
    robot_shapes,
    wheel_targets,
)
from policies.envs.interactive import InteractiveSettings
from policies.envs.placement import Placement
from policies.envs.proxy import CollisionProxy
from policies.envs.push_world import _AGENT, _OBJECT, _STATIC, PushStep, PushWorld
from scenekit.robot import LOCOBOT, RobotSpec

__all__ = ["DynamicWorld", "EMPTY_PLACEMENT"]

#: No objects (PointNav, SocialNav).
EMPTY_PLACEMENT = Placement((), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64), 0, 0, 0)


class DynamicWorld(PushWorld):
    """The dynamic robot, the static proxy and the episode's objects (module docstring).

    Parameters
    ----------
    robot : RobotSpec
        Body radius and height (the chassis), speed limits (the commands' scale) and ``mass`` (the
        metrics'); default LoCoBot.
    step_seconds : float
        The control period, s (0.1).
    settings : DynamicRobotSettings
        The wheeled body, motors and physics rate.
    interactive : InteractiveSettings
        The objects' friction and catalog (its ``substeps`` and ``solver_iterations`` are replaced
        by the robot's: one physics rate for the whole world).

    Usage: :meth:`use` the episode's proxy, :meth:`reset` with its placement (``EMPTY_PLACEMENT``
    without objects) and the start pose, then :meth:`drive` every step.
    """

    def __init__(
        self,
        robot: RobotSpec = LOCOBOT,
        step_seconds: float = 0.1,
        settings: DynamicRobotSettings = DynamicRobotSettings(),
        interactive: InteractiveSettings = InteractiveSettings(),
    ):
        if not isinstance(settings, DynamicRobotSettings):
            raise DynamicRobotError(
                f"DynamicWorld settings must be DynamicRobotSettings, got {type(settings).__name__}"
            )
        if not isinstance(robot, RobotSpec):
            raise DynamicRobotError(f"DynamicWorld robot must be a scenekit RobotSpec, got {type(robot).__name__}")
        self.robot, self.robot_settings = robot, settings
        self._robot_shapes = None
        physics = replace(
            interactive, substeps=settings.substeps, solver_iterations=settings.solver_iterations, freeze_at_rest=False
        )
        super().__init__(robot.radius, robot.height, robot.mass, step_seconds, physics)
        self.yaw = 0.0
        self._ids: dict = {}  # object body id -> index

    # ----------------------------------------------------------------- the robot body
    def _create_agent(self) -> int:
        c = self._client
        if self._robot_shapes is None:
            self._robot_shapes = robot_shapes(c, self.robot, self.robot_settings)
        self._body = build_robot(c, self._robot_shapes, self.robot, self.robot_settings)
        for link in (-1, *self._body.wheels, *self._body.casters):
            c.setCollisionFilterGroupMask(self._body.body, link, _AGENT, _STATIC | _OBJECT)
        self._agent_z = self._body.base_z
        return self._body.body

    def _rebuild_agent(self) -> None:
        """Remove the robot and build it anew (its contact caches go with it)."""
        self._client.removeBody(self.agent)
        self.agent = self._create_agent()

    def _static_body(self, body: int) -> None:
        """The floor and the proxy boxes: static, touched by the objects and the robot."""
        self._client.setCollisionFilterGroupMask(body, -1, _STATIC, _OBJECT | _AGENT)
        self._client.changeDynamics(body, -1, lateralFriction=self.settings.floor_friction)

    def _place_agent(self, x: float, y: float, yaw: float) -> None:
        c = self._client
        c.resetBasePositionAndOrientation(
            self.agent, [x, y, self._agent_z], [0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)]
        )
        c.resetBaseVelocity(self.agent, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
        for joint in self._body.wheels:
            c.resetJointState(self.agent, joint, 0.0, 0.0)

    # ----------------------------------------------------------------- setup
    def use(self, proxy: CollisionProxy) -> None:
        """The static boxes of ``proxy`` from now on (rebuilt, with the robot, only when the proxy changes)."""
        if proxy is self.proxy:
            return
        self._clear_objects()
        self._client.removeBody(self.agent)  # created after the boxes: removed before them
        super().use(proxy)
        self._static = frozenset(self._boxes)  # drive's contact test, built once per proxy
        self.agent = self._create_agent()

    def reset(self, placement: Placement, agent_xy, agent_yaw: float) -> None:
        """A fresh robot at ``agent_xy`` facing ``agent_yaw`` (at rest) and ``placement``'s objects."""
        self._clear_objects()
        self._rebuild_agent()
        super().reset(placement, agent_xy, agent_yaw)
        self.yaw = float(agent_yaw)
        self._ids = {body: k for k, body in enumerate(self._bodies)}

    # ----------------------------------------------------------------- one step
    def drive(self, linear: float, angular: float) -> tuple[np.ndarray, float, bool, PushStep]:
        """One control step at commanded ``linear`` m/s and ``angular`` rad/s (module docstring).

        Returns
        -------
        position : (2,) float64, the robot's (x, y) after the step, on the island, meters.
        yaw : float, radians in [-pi, pi).
        collided : bool, it touched the static scene.
        step : PushStep, the iGibson effort counts (``force`` N, ``displacement`` kg m).
        """
        if self.proxy is None:
            raise DynamicRobotError("DynamicWorld: no collision proxy in use; call use(proxy) and reset() first")
        pb, c, body = self._pb, self._client, self.agent
        s = self.robot_settings
        left, right = wheel_targets(float(linear), float(angular), s)
        wheels, targets, torques = list(self._body.wheels), [left, right], [s.max_wheel_torque] * 2
        static, floor = self._static, self._floor
        collided = False
        before = self._position.copy()
        for _ in range(s.substeps):
            c.setJointMotorControlArray(body, wheels, pb.VELOCITY_CONTROL, targetVelocities=targets, forces=torques)
            c.stepSimulation()
            if not collided:
                collided = any(point[2] in static for point in c.getContactPoints(bodyA=body))
        fx = fy = fz = 0.0
        touched = set()
        for point in c.getContactPoints(bodyA=body):
            other = point[2]
            if other == floor:
                continue
            normal, magnitude = point[7], point[9]
            fx += magnitude * normal[0]
            fy += magnitude * normal[1]
            fz += magnitude * normal[2]
            if other in self._ids:
                touched.add(self._ids[other])
        (x, y, _), orientation = c.getBasePositionAndOrientation(body)
        qx, qy, qz, qw = orientation
        if not all(math.isfinite(v) for v in (x, y, qx, qy, qz, qw)):
            raise DynamicRobotError(f"DynamicWorld: the robot's pose became non-finite ({x}, {y}): unstable physics")
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        if not self.proxy.on_island(x, y):
            x, y = self.proxy.project(x, y)
            c.resetBasePositionAndOrientation(body, [x, y, c.getBasePositionAndOrientation(body)[0][2]], orientation)
        self.yaw = yaw
        displacement = 0.0
        if self._bodies:
            self._read_poses()
            self._moving[:] = True
            if touched:
                index = np.fromiter(sorted(touched), dtype=np.int64)
                moved = np.linalg.norm(self._position[index] - before[index], axis=1)
                displacement = float(np.dot(self._masses[index], moved))
        force = math.sqrt(fx * fx + fy * fy + fz * fz)
        return np.array([x, y]), yaw, collided, PushStep(force, displacement, bool(touched), True)

    def move(self, world, xy, delta, yaw0: float, turn: float):
        """The kinematic agent's step (:class:`PushWorld`); the dynamic robot is driven by :meth:`drive`."""
        raise DynamicRobotError("DynamicWorld moves by drive(linear, angular), not by the kinematic move()")

    @property
    def velocity(self) -> tuple[float, float]:
        """(forward speed m/s, yaw rate rad/s) of the robot's base now."""
        (vx, vy, _), (_, _, wz) = self._client.getBaseVelocity(self.agent)
        return math.cos(self.yaw) * vx + math.sin(self.yaw) * vy, wz
