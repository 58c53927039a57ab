"""The pybullet dynamics of InteractiveNav: a dynamic agent pushing the episode's movable objects.

World frame: right-handed, z up, meters, kilograms, seconds, radians. One private pybullet DIRECT
client per environment holds a flat world:

- a static floor (a thick box, top face at z = 0: box-on-box contacts keep pushed boxes on the
  floor, a plane's single-point contacts let them sink), friction ``floor_friction``;
- the island's collision proxy boxes (:func:`policies.envs.world.proxy_boxes`, static), rebuilt
  when the island changes: pushed objects stop at walls and furniture;
- the agent: a dynamic cylinder of the agent's radius and the robot's mass (``TaskSettings.robot_mass``,
  LoCoBot 2.4 kg), z in [-0.4 m, agent_height]: it does not collide with the floor, and reaching
  below it makes its contacts with low objects side contacts with horizontal normals (a bottom rim
  at floor level pressed bowls and boxes into the floor);
- the objects of the episode (:mod:`policies.envs.interactive`): rigid bodies with their catalog
  masses, created at reset resting on the floor. A box is a box; a cylinder is an octagonal prism
  (two boxes of side = its diameter, one turned 45 degrees: corners at most 8% beyond the drawn
  radius): pybullet's cylinders, short wide ones above all (a tuna can, a bowl), sank up to 14 cm
  into the floor when pushed at 60 Hz, box contacts stay within millimeters.

Collision groups (every body's set explicitly: pybullet's defaults let everything collide): the
agent collides with the objects only; the objects with the floor, the proxy, the agent and each
other. The static scene stays the kinematic :class:`~policies.envs.world.World`'s
business, so the agent's motion against walls is exactly PointNav's.

One control step (:meth:`PushWorld.move`)
-----------------------------------------
1. ``World.move`` resolves the commanded motion against the static proxy (sliding, I_col), as in
   PointNav: a target position.
2. If every object rested in the last physics step (moved less than 0.1 mm) and none lies within
   reach of the agent's path (its disc swept from start to target, plus each object's bounding
   sphere), the physics is not stepped: the agent moves to the target and nothing else changes
   (``InteractiveSettings.freeze_at_rest``). Most steps are like this, so the physics costs little
   away from the objects.
3. Otherwise ``substeps`` physics steps of ``step_seconds / substeps``: before each, the agent's
   velocity is set (``resetBaseVelocity``): horizontally the straight move start -> target (the
   command), vertically ``g dt``, which gravity's step cancels, so it neither falls nor lifts,
   and the commanded turn rate. Contacts slow it down; it then gets back towards the command by
   at most ``traction * g * dt`` per physics step (and it starts the next control step at the
   velocity it had), so it pushes with at most ``traction`` x its weight, as wheels would (0.7:
   rubber on a hard floor), and a pile it cannot move stops it. Roll and pitch cannot build up:
   the agent's roll/pitch inertia is huge (1e4 kg m^2), its angular velocity is reset to a pure
   yaw rate every physics step, and after the control step its pose is reset upright (yaw = the
   commanded yaw, z fixed). Contacts and their normal forces come from pybullet
   (``getContactPoints`` after each physics step).
4. The agent ends at the target when it touched nothing; otherwise where the physics left it (a
   heavy or pinned object holds it back), resolved once more against the static proxy
   (``World.move`` from the start), so it never enters static obstacles.

Recorded per control step (:class:`PushStep`), as iGibson's ``InteractiveNavRandomTask`` does:

- ``force``: the norm of the net agent-object contact force, ``|sum_c f_c n_c|`` (f_c the normal
  force of contact point c, n_c its normal), N; iGibson samples it after the last physics step of
  the control step, here it is the mean over the ``substeps`` physics steps (the control step's
  mean force, the same in steady pushing, an impact is never missed);
- ``displacement``: ``sum_i mass_i * |delta xy_i|``, kg m, over all objects (2-D displacements in
  this control step; every object motion here is the agent's doing).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from policies.envs.interactive import InteractiveError, InteractiveSettings, drawing, in_view
from policies.envs.placement import Placement
from policies.envs.proxy import CollisionProxy
from policies.envs.tasks import GRAVITY
from policies.envs.world import World, disconnect_client, proxy_boxes, pybullet_client
from scenekit.render.actors import ActorSet
from scenekit.settings import check_real

__all__ = ["PushStep", "PushWorld"]

# collision filter groups; pybullet lets a pair collide when either body's group is in the other's mask
_STATIC, _OBJECT, _AGENT = 1, 2, 4
_TILT_INERTIA = 1.0e4  # kg m^2, the agent's roll and pitch inertia
_REST = 1.0e-4  # m (and quaternion units): a smaller change over a control step is rest (1 mm/s)
_MARGIN = 0.02  # m added to the reach test
_BELOW = 0.4  # m the agent's physics cylinder reaches below the floor (it does not collide with it)
_TURN_45 = [0.0, 0.0, math.sin(math.pi / 8), math.cos(math.pi / 8)]  # quaternion: 45 degrees about z


def _accelerate(velocity, command, limit: float) -> tuple[float, float]:
    """``velocity`` (2,) m/s moved towards ``command`` (2,) by at most ``limit`` m/s."""
    dx, dy = command[0] - velocity[0], command[1] - velocity[1]
    norm = math.hypot(dx, dy)
    if norm > limit:
        dx, dy = dx * limit / norm, dy * limit / norm
    return velocity[0] + dx, velocity[1] + dy


class PushStep(NamedTuple):
    """What the physics measured in one control step.

    Attributes
    ----------
    force : float
        Mean norm of the net agent-object contact force over the physics steps, N.
    displacement : float
        ``sum_i mass_i * |delta xy_i|`` over the objects, kg m.
    contact : bool
        The agent touched an object.
    simulated : bool
        The physics was stepped (module docstring, step 2).
    """

    force: float = 0.0
    displacement: float = 0.0
    contact: bool = False
    simulated: bool = False


class PushWorld:
    """The physics of InteractiveNav's objects and the agent that pushes them (module docstring).

    Parameters
    ----------
    agent_radius, agent_height : float
        The agent cylinder, meters (the navmesh's: LoCoBot 0.18 and 0.8).
    robot_mass : float
        The agent's mass, kg (``TaskSettings.robot_mass``).
    step_seconds : float
        The control period, s (0.1).
    settings : InteractiveSettings

    Usage: :meth:`use` the episode's proxy, :meth:`reset` with its placement, then :meth:`move`
    every step; :meth:`actors` for the depth camera.
    """

    def __init__(
        self,
        agent_radius: float,
        agent_height: float,
        robot_mass: float,
        step_seconds: float,
        settings: InteractiveSettings = InteractiveSettings(),
    ):
        import pybullet

        if not isinstance(settings, InteractiveSettings):
            raise InteractiveError(f"PushWorld settings must be InteractiveSettings, got {type(settings).__name__}")
        for name, value in (
            ("agent_radius", agent_radius),
            ("agent_height", agent_height),
            ("robot_mass", robot_mass),
            ("step_seconds", step_seconds),
        ):
            check_real("PushWorld", name, value, 0, 1e6, InteractiveError, low_open=True, high_open=True)
        self.settings = s = settings
        self.agent_radius, self.agent_height = float(agent_radius), float(agent_height)
        self.robot_mass, self.step_seconds = float(robot_mass), float(step_seconds)
        self._dt = self.step_seconds / s.substeps
        self._max_dv = s.traction * GRAVITY * self._dt  # m/s per physics step: traction x weight / mass
        self._carry = None  # the agent's velocity after the last step in which it touched an object
        self._pb = pybullet
        self._client = c = pybullet_client()
        c.setPhysicsEngineParameter(
            fixedTimeStep=self._dt,
            numSolverIterations=s.solver_iterations,
            deterministicOverlappingPairs=1,
            solverResidualThreshold=0.0,
        )
        c.setGravity(0.0, 0.0, -GRAVITY)
        floor = c.createMultiBody(
            0.0,
            c.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[1.0e3, 1.0e3, 0.5]),
            basePosition=[0.0, 0.0, -0.5],
            useMaximalCoordinates=True,
        )
        self._static_body(floor)
        self._floor = floor
        self.agent = self._create_agent()
        self._shapes: dict = {}  # catalog name -> collision shape
        self.proxy: CollisionProxy | None = None
        self._boxes: list[int] = []
        self._bodies: list[int] = []
        self.placement: Placement | None = None
        self._position = np.zeros((0, 3))
        self._orientation = np.zeros((0, 4))
        self._moving = np.zeros(0, dtype=bool)
        self._changed()

    def _create_agent(self) -> int:
        """The agent's physics body: a dynamic cylinder reaching below the floor (module docstring)."""
        pybullet, c, s = self._pb, self._client, self.settings
        r, h, m = self.agent_radius, self.agent_height, self.robot_mass
        self._agent_z = 0.5 * (h - _BELOW)
        agent = c.createMultiBody(
            m,
            c.createCollisionShape(pybullet.GEOM_CYLINDER, radius=r, height=h + _BELOW),
            basePosition=[0.0, 0.0, self._agent_z],
            useMaximalCoordinates=True,
        )
        c.setCollisionFilterGroupMask(agent, -1, _AGENT, _OBJECT)
        c.changeDynamics(
            agent,
            -1,
            mass=m,
            lateralFriction=s.agent_friction,
            linearDamping=0.0,
            angularDamping=0.0,
            localInertiaDiagonal=[_TILT_INERTIA, _TILT_INERTIA, 0.5 * m * r * r],
            activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING,
        )
        return agent

    def _static_body(self, body: int) -> None:
        """The floor and the proxy boxes: static, touched by the objects only, friction ``floor_friction``."""
        self._client.setCollisionFilterGroupMask(body, -1, _STATIC, _OBJECT)
        self._client.changeDynamics(body, -1, lateralFriction=self.settings.floor_friction)

    # ----------------------------------------------------------------- setup
    def use(self, proxy: CollisionProxy) -> None:
        """The static boxes of ``proxy`` from now on (rebuilt only when the proxy changes)."""
        if not isinstance(proxy, CollisionProxy):
            raise InteractiveError(f"PushWorld.use expects a CollisionProxy, got {type(proxy).__name__}")
        if proxy is self.proxy:
            return
        self._clear_objects()
        for body in reversed(self._boxes):
            self._client.removeBody(body)
        self._boxes = proxy_boxes(self._client, proxy, self.agent_height, maximal=True)
        for body in self._boxes:
            self._static_body(body)
        self.proxy = proxy

    def reset(self, placement: Placement, agent_xy, agent_yaw: float) -> None:
        """Replace the objects by ``placement``'s, resting on the floor; the agent at its start."""
        if self.proxy is None:
            raise InteractiveError("PushWorld: no collision proxy in use; call use(proxy) first")
        pb, c = self._pb, self._client
        self._clear_objects()
        s = self.settings
        for kind, (x, y), yaw in zip(placement.kinds, placement.xy.tolist(), placement.yaw.tolist()):
            shape = self._shapes.get(kind.name)
            if shape is None:
                hx, hy, hz = kind.half_extents
                shape = self._shapes[kind.name] = (
                    c.createCollisionShapeArray(
                        [pb.GEOM_BOX, pb.GEOM_BOX],
                        halfExtents=[[hx, hx, hz]] * 2,
                        collisionFramePositions=[[0.0, 0.0, 0.0]] * 2,
                        collisionFrameOrientations=[[0.0, 0.0, 0.0, 1.0], _TURN_45],
                    )
                    if kind.shape == "cylinder"
                    else c.createCollisionShape(pb.GEOM_BOX, halfExtents=[hx, hy, hz])
                )
            body = c.createMultiBody(
                kind.mass,
                shape,
                basePosition=[x, y, kind.half_extents[2]],
                baseOrientation=[0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)],
                useMaximalCoordinates=True,
            )
            c.setCollisionFilterGroupMask(body, -1, _OBJECT, _STATIC | _OBJECT | _AGENT)
            c.changeDynamics(
                body,
                -1,
                lateralFriction=s.object_friction,
                rollingFriction=0.001,
                spinningFriction=0.001,
                activationState=pb.ACTIVATION_STATE_DISABLE_SLEEPING,
            )
            self._bodies.append(body)
        self.placement = placement
        self._cylinder = np.array([kind.shape == "cylinder" for kind in placement.kinds], dtype=bool)
        self._half = np.array([kind.half_extents for kind in placement.kinds], dtype=np.float64).reshape(-1, 3)
        self._reach = np.array([kind.reach for kind in placement.kinds], dtype=np.float64)
        self._masses = placement.masses
        self._limit = self._reach + self.agent_radius + _MARGIN
        self._read_poses()
        self._moving = np.full(len(self._bodies), not s.freeze_at_rest)
        self._carry = None
        self._place_agent(float(agent_xy[0]), float(agent_xy[1]), float(agent_yaw))

    def _clear_objects(self) -> None:
        """Remove the objects, last created first: bullet removes a body by swapping the last one into its
        slot, so this order restores its body arrays exactly (floor, agent, proxy boxes), and an episode
        replays bit for bit whatever ran before it."""
        for body in reversed(self._bodies):
            self._client.removeBody(body)
        self._bodies = []
        self._position, self._orientation = np.zeros((0, 3)), np.zeros((0, 4))
        self._changed()

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        disconnect_client(self)

    # ----------------------------------------------------------------- state
    @property
    def count(self) -> int:
        """Objects in the episode."""
        return len(self._bodies)

    @property
    def positions(self) -> np.ndarray:
        """(k, 3) float64 object centers, meters, world frame (the scene's floor height added); a copy."""
        return self._world_positions().copy()

    @property
    def orientations(self) -> np.ndarray:
        """(k, 4) float64 object orientations, quaternions (x, y, z, w)."""
        return self._orientation.copy()

    def actors(self, position=None, yaw: float = 0.0, camera=None):
        """The objects as a :class:`scenekit.render.actors.ActorSet` for the depth camera, None without objects.

        With the camera's pose (``position`` (3,), the agent's floor point, and ``yaw``) and its
        ``camera`` settings (``DepthSensorSettings``), only the objects that may show in its image
        (:func:`~policies.envs.interactive.in_view`); the drawing is cached until an object moves.
        """
        if not self._bodies:
            return None
        if self._actors is None:
            self._actors, self._drawn = drawing(
                self._cylinder, self._half, self._position, self._orientation, self._floor_z(self._position[:, :2])
            )
        if camera is None:
            return self._actors
        visible = in_view(self._world_positions(), self._reach, position, yaw, camera)
        if visible.all():
            return self._actors
        key = visible.tobytes()
        if self._visible is None or self._visible[0] != key:
            keep = visible[self._drawn]
            a, n = self._actors, self._actors.cylinder_count
            cylinders, boxes = keep[:n], keep[n:]
            self._visible = (
                key,
                ActorSet.unchecked(  # a subset of a checked set
                    cylinder_xy=a.cylinder_xy[cylinders],
                    cylinder_base_z=a.cylinder_base_z[cylinders],
                    cylinder_height=a.cylinder_height[cylinders],
                    cylinder_radius=a.cylinder_radius[cylinders],
                    box_center=a.box_center[boxes],
                    box_half_extents=a.box_half_extents[boxes],
                    box_yaw=a.box_yaw[boxes],
                ),
            )
        return self._visible[1]

    # ----------------------------------------------------------------- one step
    def move(self, world: World, xy, delta, yaw0: float, turn: float) -> tuple[np.ndarray, bool, PushStep]:
        """One control step of the agent from ``xy`` by ``delta`` ((2,) meters) turning by ``turn``
        (radians, from ``yaw0``), pushing what it meets (module docstring).

        Returns
        -------
        position : (2,) float64, the agent's final (x, y), on the island, clear of the static proxy.
        collided : bool, the static scene cut the motion short (``World.move``; objects never set it).
        step : PushStep
        """
        target, collided = world.move(xy, delta)
        x0, y0 = float(xy[0]), float(xy[1])
        tx, ty = float(target[0]), float(target[1])
        if not self._bodies:
            return target, collided, PushStep()
        near = self._within_reach(x0, y0, tx, ty)
        if not (self._moving.any() or near.any()):
            self._carry = None
            return target, collided, PushStep()  # the physics agent is placed when next needed
        c, agent, dt = self._client, self.agent, self._dt
        seconds = self.step_seconds
        command = ((tx - x0) / seconds, (ty - y0) / seconds)
        vx, vy = command if self._carry is None else _accelerate(self._carry, command, self._max_dv)
        spin = [0.0, 0.0, turn / seconds]
        self._place_agent(x0, y0, yaw0)
        reset_velocity, step, contacts = c.resetBaseVelocity, c.stepSimulation, c.getContactPoints
        velocity = c.getBaseVelocity
        force, touched, lift = 0.0, False, GRAVITY * dt
        for _ in range(self.settings.substeps):
            reset_velocity(agent, [vx, vy, lift], spin)
            step()
            points = contacts(bodyA=agent)
            if points:
                touched = True
                fx = fy = fz = 0.0
                for point in points:
                    normal, magnitude = point[7], point[9]
                    fx += magnitude * normal[0]
                    fy += magnitude * normal[1]
                    fz += magnitude * normal[2]
                force += math.sqrt(fx * fx + fy * fy + fz * fz)
                actual = velocity(agent)[0]  # slowed by the contacts: the wheels' traction limits the comeback
                vx, vy = _accelerate((actual[0], actual[1]), command, self._max_dv)
        self._carry = (vx, vy) if touched else None
        position = target
        if touched:
            ax, ay, _ = c.getBasePositionAndOrientation(agent)[0]
            position, hit = world.move(xy, (ax - x0, ay - y0))
            collided = collided or hit
        self._place_agent(float(position[0]), float(position[1]), yaw0 + turn)
        displacement, moving = self._read_poses()
        self._moving = moving | (not self.settings.freeze_at_rest)
        return position, collided, PushStep(force / self.settings.substeps, displacement, touched, True)

    # ----------------------------------------------------------------- internals
    def _place_agent(self, x: float, y: float, yaw: float) -> None:
        c = self._client
        c.resetBasePositionAndOrientation(
            self.agent, [x, y, self._agent_z], [0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw)]
        )
        c.resetBaseVelocity(self.agent, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])

    def _world_positions(self) -> np.ndarray:
        """The cached world-frame centers (k, 3) (physics z + the floor height under each object)."""
        if self._world_position is None:
            self._world_position = self._position.copy()
            if len(self._world_position):
                self._world_position[:, 2] += self._floor_z(self._world_position[:, :2])
        return self._world_position

    def _changed(self) -> None:
        """Objects moved (or were replaced): drop the cached drawing and world positions."""
        self._actors = self._drawn = self._world_position = self._visible = None

    def _within_reach(self, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
        """(k,) bool: the object's bounding sphere comes within reach of the agent's disc swept from (x0, y0)
        to (x1, y1)."""
        px, py = self._position[:, 0] - x0, self._position[:, 1] - y0
        dx, dy = x1 - x0, y1 - y0
        length2 = dx * dx + dy * dy
        if length2 > 0:
            t = np.minimum(np.maximum((px * dx + py * dy) / length2, 0.0), 1.0)
            px, py = px - t * dx, py - t * dy
        return px * px + py * py < self._limit * self._limit

    def _read_poses(self) -> tuple[float, np.ndarray]:
        """Read every object's pose; returns this step's mass-weighted 2-D displacement (kg m) and (k,) bool:
        which objects are still moving (changed their pose by more than the rest threshold)."""
        get = self._client.getBasePositionAndOrientation
        poses = [get(body) for body in self._bodies]
        position = np.array([pose[0] for pose in poses], dtype=np.float64).reshape(-1, 3)
        orientation = np.array([pose[1] for pose in poses], dtype=np.float64).reshape(-1, 4)
        if not (np.isfinite(position).all() and np.isfinite(orientation).all()):
            bad = int(np.flatnonzero(~np.isfinite(position).all(axis=1) | ~np.isfinite(orientation).all(axis=1))[0])
            raise InteractiveError(
                f"PushWorld: object {bad} ({self.placement.kinds[bad].name}) has a non-finite pose "
                f"{position[bad].tolist()} {orientation[bad].tolist()} (unstable physics)"
            )
        displacement, moving = 0.0, np.zeros(len(position), dtype=bool)
        if len(self._position) == len(position):
            step = np.hypot(position[:, 0] - self._position[:, 0], position[:, 1] - self._position[:, 1])
            displacement = float(np.dot(self._masses, step))
            change = np.maximum(
                np.abs(position - self._position).max(axis=1, initial=0.0),
                np.abs(orientation - self._orientation).max(axis=1, initial=0.0),
            )
            moving = change > _REST
            if change.any():
                self._changed()
        self._position, self._orientation = position, orientation
        return displacement, moving

    def _floor_z(self, xy) -> np.ndarray:
        """(k,) floor height of the scene under each (x, y), meters (the proxy's floor grid)."""
        proxy = self.proxy
        h, w = proxy.floor.shape
        i = np.clip(np.floor((xy[:, 0] - proxy.origin[0]) / proxy.cell_size).astype(np.int64), 0, w - 1)
        j = np.clip(np.floor((xy[:, 1] - proxy.origin[1]) / proxy.cell_size).astype(np.int64), 0, h - 1)
        return proxy.floor[j, i]
