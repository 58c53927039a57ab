"""Agent-pedestrian collision checks: the paper's 0.3 m rule, analytic and through python-fcl.

The rule
--------
"A collision with a pedestrian is deemed to have occurred if the agent is within 0.3 m of
it" (paper, Success Criteria). As in iGibson's ``pedestrian_collision_threshold`` this is
the 2-D (horizontal) *center-to-center* distance: with ``c_i = |agent_xy - pedestrian_xy_i|``
(meters, world frame) the agent collides when ``min_i c_i <= collision_distance``
(:data:`COLLISION_DISTANCE`, 0.3 m). Heights play no part: pedestrians walk on the agent's island.

The same rule as geometry
-------------------------
An agent body of radius ``r_a = agent_radius`` (``LOCOBOT.radius``, 0.18 m) against pedestrian bodies
of radius ``r_c = collision_distance - agent_radius`` (0.12 m), all vertical, of the same
height and standing on the same plane: the surface distance is exactly ``c_i - 0.3``, so
collision <=> surface distance <= 0. :class:`PedestrianCollisions` with ``backend="fcl"``
builds these bodies in python-fcl (a ``DynamicAABBTreeCollisionManager`` over the
pedestrians, allocated once per episode; each step only moves them).

The fcl bodies are *vertical capsules*, not ``fcl.Cylinder``: both have the same
horizontal cross-section, and two parallel, equally tall capsules at the same height
are a cylinder pair as far as the horizontal distance goes, but fcl solves
cylinder-cylinder distance with GJK (errors up to ~3e-4 m measured, and -1 instead of a
signed value when they overlap), while capsule-capsule distance is closed-form
(segment-segment distance minus the radii): exact to ~1e-16 m and signed.

Cost and the default backend
----------------------------
``bench/crowd.py`` times both per step (``update`` + ``check``): fcl moves every object from
Python and runs pair distances and the manager's broad phase, several times the analytic
backend's one vectorized ``hypot``. So ``backend="analytic"`` is the default and ``"fcl"`` the
checked reference:
``tests/crowd/test_collision.py`` proves both agree to 1e-6 m (in practice ~1e-15) on
random configurations, with and without overlaps and with no pedestrians.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from scenekit.robot import LOCOBOT, RobotSpec
from scenekit.settings import check_choice, check_real

__all__ = ["BACKENDS", "COLLISION_DISTANCE", "CollisionCheck", "CrowdError", "PedestrianCollisions"]

#: Valid values of ``PedestrianCollisions(backend=...)``.
BACKENDS = ("analytic", "fcl")
#: The paper's rule: the agent collides when its center is within this 2-D distance of a
#: pedestrian's, meters. The pedestrian body radius is this minus the robot radius (0.12 m for LoCoBot).
COLLISION_DISTANCE = 0.3


class CrowdError(ValueError):
    """Bad crowd settings or inputs (raised by every ``crowd`` module); the message names the
    value, what was expected and, for an option, the valid choices."""


class CollisionCheck(NamedTuple):
    """Result of :meth:`PedestrianCollisions.check` (unpacks as a 3-tuple).

    Attributes
    ----------
    collided : bool
        ``min_center_distance <= collision_distance``.
    min_center_distance : float
        Smallest 2-D center-to-center distance, meters; inf with no pedestrians.
    center_distances : (n,) float64
        2-D center-to-center distance to each pedestrian, meters.
    """

    collided: bool
    min_center_distance: float
    center_distances: np.ndarray


def _positive(value, name: str, high: float) -> float:
    """A length in meters in (0, ``high``], else :class:`CrowdError` naming the field."""
    return check_real("PedestrianCollisions", name, value, 0.0, high, CrowdError, low_open=True)


def _xy(value, name: str, shape: tuple) -> np.ndarray:
    if (
        type(value) is np.ndarray and value.dtype == np.float64 and value.ndim == len(shape) and value.shape[-1] == 2
    ):  # the per-step case (the env's own arrays): only the finiteness check
        if not math.isfinite(np.add.reduce(value, axis=None)):
            raise CrowdError(f"{name} must be finite, got NaN or infinite values")
        return value
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise CrowdError(f"{name} must be numeric, got {value!r}") from None
    if arr.ndim != len(shape) or any(s != -1 and s != a for s, a in zip(shape, arr.shape)):
        want = "(2,)" if shape == (2,) else "(n, 2)"
        raise CrowdError(f"{name} must have shape {want} (x, y meters), got {arr.shape}")
    if not math.isfinite(np.add.reduce(arr, axis=None)):  # any NaN or inf makes the sum non-finite
        raise CrowdError(f"{name} must be finite, got NaN or infinite values")
    return arr


class PedestrianCollisions:
    """The paper's agent-pedestrian collision test (module docstring), one per environment.

    Parameters
    ----------
    agent_radius : float
        Agent radius r_a, meters, (0, collision_distance); default ``LOCOBOT.radius`` (0.18).
    agent_height : float
        Height of the agent and pedestrian bodies in the fcl backend, meters, (0, 5]; default
        ``LOCOBOT.height`` (0.8). The result does not depend on it (all bodies share it and stand
        on one plane).
    collision_distance : float
        Center-to-center distance at or below which the agent collides, meters, (0, 10];
        :data:`COLLISION_DISTANCE`, the paper's 0.3. The pedestrian body radius is
        ``collision_distance - agent_radius``.
    backend : {"analytic", "fcl"}
        ``"analytic"`` (default, fast) or ``"fcl"`` (python-fcl capsules, the reference).

    Usage: ``reset(n)`` at the start of an episode (allocates the fcl objects; :meth:`update`
    also re-allocates when the count changes), then every step ``update(agent_xy,
    pedestrian_xy)`` followed by ``check()``. Steps within 0.5 m of a pedestrian (PSC) are
    counted by the caller from ``check().min_center_distance``.

    Raises
    ------
    CrowdError
        A value out of range, an unknown backend (the message lists the valid ones), or
        arrays of the wrong shape.
    """

    def __init__(
        self,
        agent_radius: float = LOCOBOT.radius,
        agent_height: float = LOCOBOT.height,
        collision_distance: float = COLLISION_DISTANCE,
        backend: str = "analytic",
    ):
        self.collision_distance = _positive(collision_distance, "collision_distance", 10.0)
        self.agent_radius = _positive(agent_radius, "agent_radius", 10.0)
        self.agent_height = _positive(agent_height, "agent_height", 5.0)
        if self.agent_radius >= self.collision_distance:
            raise CrowdError(
                f"PedestrianCollisions.agent_radius ({self.agent_radius:g} m) must be below "
                f"collision_distance ({self.collision_distance:g} m): the pedestrian body "
                f"radius is their difference"
            )
        self.backend = check_choice("PedestrianCollisions", "backend", backend, BACKENDS, CrowdError)
        self._agent_xy = np.zeros(2)
        self._pedestrian_xy = np.zeros((0, 2))
        self._count = None
        self._fcl = None
        self.reset(0)

    @classmethod
    def for_robot(
        cls, robot: RobotSpec = LOCOBOT, collision_distance: float = COLLISION_DISTANCE, backend: str = "analytic"
    ) -> PedestrianCollisions:
        """The checker of ``robot``: its radius and height (meters) as the agent body."""
        if not isinstance(robot, RobotSpec):
            raise CrowdError(f"PedestrianCollisions.for_robot: expected a RobotSpec, got {type(robot).__name__}")
        return cls(robot.radius, robot.height, collision_distance, backend)

    def __repr__(self) -> str:
        return (
            f"PedestrianCollisions(agent_radius={self.agent_radius:g}, agent_height={self.agent_height:g}, "
            f"collision_distance={self.collision_distance:g}, backend={self.backend!r})"
        )

    @property
    def pedestrian_radius(self) -> float:
        """r_c = collision_distance - agent_radius, meters (0.3 - 0.18 = 0.12 by default)."""
        return self.collision_distance - self.agent_radius

    @property
    def count(self) -> int:
        """Number of pedestrians currently allocated."""
        return self._count

    def reset(self, count: int) -> None:
        """Allocate the bodies of ``count`` >= 0 pedestrians for a new episode."""
        if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 0:
            raise CrowdError(f"pedestrian count must be an int >= 0, got {count!r}")
        self._count = int(count)
        self._pedestrian_xy = np.zeros((self._count, 2))
        if self.backend == "fcl":
            self._fcl = _FclBodies(self._count, self.agent_radius, self.pedestrian_radius, self.agent_height)

    def update(self, agent_xy, pedestrian_xy) -> None:
        """Set this step's poses.

        Parameters
        ----------
        agent_xy : (2,) float
            Agent center (x, y), meters, world frame.
        pedestrian_xy : (n, 2) float
            Pedestrian centers (x, y), meters, world frame (``Crowd.positions[:, :2]``).
        """
        agent = _xy(agent_xy, "agent_xy", (2,))
        peds = _xy(pedestrian_xy, "pedestrian_xy", (-1, 2))
        if len(peds) != self._count:
            self.reset(len(peds))
        self._agent_xy = agent
        self._pedestrian_xy = peds
        if self._fcl is not None:
            self._fcl.move(agent, peds)

    def check(self) -> CollisionCheck:
        """Collision flag, minimum and per-pedestrian center distances for the last :meth:`update`."""
        if self._fcl is not None:
            surface, collided = self._fcl.query()
            distances = surface + self.collision_distance
        else:
            diff = self._pedestrian_xy - self._agent_xy
            distances = np.hypot(diff[:, 0], diff[:, 1])
            collided = None
        nearest = float(np.minimum.reduce(distances)) if len(distances) else math.inf
        if collided is None:
            collided = nearest <= self.collision_distance
        return CollisionCheck(bool(collided), nearest, distances)


class _FclBodies:
    """python-fcl capsules of one episode: the agent, the pedestrians and their manager."""

    def __init__(self, count: int, agent_radius: float, pedestrian_radius: float, height: float):
        import fcl

        self._fcl = fcl
        self.z = 0.5 * height  # capsule centers; the segments span [0, height]
        self.agent = fcl.CollisionObject(fcl.Capsule(agent_radius, height), fcl.Transform())
        shape = fcl.Capsule(pedestrian_radius, height)
        self.pedestrians = [fcl.CollisionObject(shape, fcl.Transform()) for _ in range(count)]
        self.manager = fcl.DynamicAABBTreeCollisionManager()
        if count:
            self.manager.registerObjects(self.pedestrians)
            self.manager.setup()
        self.request = fcl.DistanceRequest()
        self.result = fcl.DistanceResult()
        self._translation = np.zeros((count + 1, 3))
        self._translation[:, 2] = self.z

    def move(self, agent_xy: np.ndarray, pedestrian_xy: np.ndarray) -> None:
        t = self._translation
        t[0, :2] = agent_xy
        t[1:, :2] = pedestrian_xy
        self.agent.setTranslation(t[0])
        for body, position in zip(self.pedestrians, t[1:]):
            body.setTranslation(position)
        if self.pedestrians:
            self.manager.update()

    def query(self) -> tuple[np.ndarray, bool]:
        """(n,) signed surface distances (exact for capsules) and the manager's collision flag."""
        fcl = self._fcl
        surface = np.array(
            [fcl.distance(self.agent, body, self.request, self.result) for body in self.pedestrians], dtype=np.float64
        )
        if not self.pedestrians:
            return surface, False
        data = fcl.CollisionData()
        self.manager.collide(self.agent, data, fcl.defaultCollisionCallback)
        return surface, bool(data.result.is_collision)
