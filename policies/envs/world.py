"""The pybullet world of one environment: the agent's sliding motion against a collision proxy.

World frame: right-handed, z up, meters, radians. The agent is a vertical cylinder (LoCoBot: radius
0.18 m, height 0.8 m) that moves in x/y on one navmesh island; its z (the floor under it, for the
camera and the geodesic lookups) comes from the island's floor height, not from the physics. The
static geometry is the island's :class:`~policies.envs.proxy.CollisionProxy` (tall boxes, built by
:func:`~policies.envs.proxy.build_collision_proxy`; see :mod:`policies.envs.proxy` for why a proxy).

Motion and sliding (:meth:`World.move`)
---------------------------------------
Kinematic, like Habitat's default "slide along the navmesh" agent, but against the proxy:

- the agent is placed at ``start + delta``; while pybullet's ``getClosestPoints`` reports a
  penetration, the agent is pushed out along the contact normal of the deepest one by its depth
  (+ ``skin``), at most ``max_iterations`` times. Pushing out along the normal removes exactly the
  motion component into the obstacle and keeps the tangential one (sliding along a wall, rounding
  a corner); the deepest-first order handles corners and adjacent coplanar boxes without
  doubling the push;
- the result must also lie on an island cell (the island guard). The boxes cannot encode the
  island's cell staircase exactly (along a diagonal wall they round off its notches), so a free
  point off the island is moved into its nearest island cell (a slide along the island's edge)
  and pushed out again. If that fails too, the axis-aligned parts of ``delta`` are tried the same
  way and the one that gets farthest along ``delta`` wins; if none is valid the agent stays;
- ``collided`` (the reward's I_col) is set when the final position differs from ``start + delta``
  by more than ``collision_tolerance`` (1e-5 m, Habitat's test on the filtered end position).

Where :func:`~policies.envs.proxy.box_clearance` puts every box farther than the agent's radius +
``CLEARANCE_MARGIN`` (5 cm), a position is free without a pybullet query (the query could only
find no contact there): most moves cost no pybullet call.

So the agent's center never leaves the island and its body never penetrates a proxy box (beyond
``skin``), except when an episode starts inside one (a start at the very edge of the island can
overlap the boxes by up to one fine cell): :meth:`World.place` pushes it out when that stays on the
island, and moves that would make it worse are refused. Turning in place never collides (the body
is round).
"""

from __future__ import annotations

import functools
import math
from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from policies.envs.proxy import CollisionProxy, box_clearance
from scenekit.robot import LOCOBOT
from scenekit.settings import check_int, check_real

__all__ = ["World", "WorldError", "WorldSettings", "disconnect_client", "proxy_boxes", "pybullet_client"]

#: Meters beyond the agent's radius that a proxy box must at least be away (``box_clearance``) for a
#: position to count as free without asking pybullet: its contact distances are exact to far less.
CLEARANCE_MARGIN = 0.05


def disconnect_client(owner) -> None:
    """Disconnect ``owner._client`` (a pybullet client or None) and set it to None; idempotent."""
    client, owner._client = getattr(owner, "_client", None), None
    if client is not None:
        try:
            client.disconnect()
        except Exception:  # already disconnected at interpreter exit
            pass


def pybullet_client():
    """A new pybullet DIRECT ``BulletClient``, without the ``argv[0]=`` line pybullet prints on connect.

    The C library writes it to file descriptor 1, so that descriptor points at /dev/null while
    connecting (C buffers flushed on both sides); where stdout has no descriptor (a captured test
    run) the client is made as is.
    """
    import ctypes
    import os
    import sys

    import pybullet
    from pybullet_utils.bullet_client import BulletClient

    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):
        return BulletClient(connection_mode=pybullet.DIRECT)
    libc = ctypes.CDLL(None)
    sys.stdout.flush()
    libc.fflush(None)
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), fd)
            try:
                return BulletClient(connection_mode=pybullet.DIRECT)
            finally:
                libc.fflush(None)
                os.dup2(saved, fd)
    finally:
        os.close(saved)


class WorldError(ValueError):
    """A collision world setting or use is bad; the message names the setting / scene and why."""


@dataclass(frozen=True)
class WorldSettings:
    """How the agent's motion is resolved against the proxy.

    Attributes
    ----------
    skin : float
        Extra push-out distance after a penetration, meters, (0, 0.01]; 1e-4. The agent rests this
        far from a wall, so sliding along it costs no further query.
    max_iterations : int
        Push-out iterations per tried position, 1..16; 4 ("a couple", corners need two).
    collision_tolerance : float
        Shortfall of the final position from the intended one that counts as a collision, meters,
        (0, 0.01]; 1e-5 (Habitat).
    cache_size : int
        Proxy bodies kept in the pybullet world (one per scene and island), 1..256; 8.
    proxy_subdivision : int
        Fine cells per navmesh cell side for the proxy's boxes, 1..8; 2 (2.5 cm cells).
    """

    skin: float = 1e-4
    max_iterations: int = 4
    collision_tolerance: float = 1e-5
    cache_size: int = 8
    proxy_subdivision: int = 2

    def __post_init__(self):
        for name, low, high in (("skin", 0.0, 0.01), ("collision_tolerance", 0.0, 0.01)):
            value = check_real("WorldSettings", name, getattr(self, name), low, high, WorldError, low_open=True)
            object.__setattr__(self, name, value)
        for name, low, high in (("max_iterations", 1, 16), ("cache_size", 1, 256), ("proxy_subdivision", 1, 8)):
            check_int("WorldSettings", name, getattr(self, name), low, high, WorldError)


def proxy_boxes(client, proxy: CollisionProxy, agent_height: float, maximal: bool = False) -> list[int]:
    """The static box bodies of ``proxy`` in pybullet ``client``: one per rectangle, z in
    ``[-agent_height / 2, 3 agent_height / 2]`` (the agent spans ``[0, agent_height]``).

    pybullet's compound shapes lose children in closest-point queries beyond ~16 children, so no
    compound; boxes of equal size share a collision shape. ``maximal``: rigid bodies in maximal
    coordinates (cheaper in ``stepSimulation``), created in batches of equal size (one
    ``createMultiBody`` call costs ~0.2 ms), instead of fixed multibodies in rectangle order.
    Returns the body ids.
    """
    import pybullet

    rect = proxy.rectangles
    half = np.round(0.5 * (rect[:, 2:] - rect[:, :2]), 9)
    center = 0.5 * (rect[:, 2:] + rect[:, :2])
    z = 0.5 * agent_height
    shapes: dict = {}
    bodies = []
    if not maximal:
        for (hx, hy), (cx, cy) in zip(half.tolist(), center.tolist()):
            shape = shapes.get((hx, hy))
            if shape is None:
                shape = shapes[(hx, hy)] = client.createCollisionShape(
                    pybullet.GEOM_BOX, halfExtents=[hx, hy, agent_height]
                )
            bodies.append(client.createMultiBody(baseMass=0.0, baseCollisionShapeIndex=shape, basePosition=[cx, cy, z]))
    else:
        for size, (cx, cy) in zip(map(tuple, half.tolist()), center.tolist()):
            shapes.setdefault(size, []).append([cx, cy, z])
        for (hx, hy), positions in shapes.items():
            shape = client.createCollisionShape(pybullet.GEOM_BOX, halfExtents=[hx, hy, agent_height])
            made = client.createMultiBody(
                baseMass=0.0, baseCollisionShapeIndex=shape, batchPositions=positions, useMaximalCoordinates=True
            )
            bodies.extend([made] if isinstance(made, int) else made)
    if min(bodies, default=0) < 0:
        raise WorldError(f"scene {proxy.scene_name!r} island {proxy.island}: pybullet refused a proxy box")
    return bodies


# --------------------------------------------------------------------------------- the world
class World:
    """One pybullet DIRECT world: the agent cylinder and the proxy bodies (module docstring).

    Parameters
    ----------
    agent_radius, agent_height : float
        The agent cylinder, meters (default the LoCoBot's, ``scenekit.robot.LOCOBOT``; the env passes its robot's).
    settings : WorldSettings

    Usage: :meth:`use` a proxy for the episode's island, :meth:`place` the start, then
    :meth:`move` every step. Positions are (2,) float64 (x, y), meters, world frame.
    """

    def __init__(
        self,
        agent_radius: float = LOCOBOT.radius,
        agent_height: float = LOCOBOT.height,
        settings: WorldSettings = WorldSettings(),
    ):
        import pybullet

        for name, value in (("agent_radius", agent_radius), ("agent_height", agent_height)):
            check_real("World", name, value, 0, 5, WorldError, low_open=True)
        if not isinstance(settings, WorldSettings):
            raise WorldError(f"World settings must be WorldSettings, got {type(settings).__name__}")
        self.agent_radius, self.agent_height, self.settings = float(agent_radius), float(agent_height), settings
        self._client = pybullet_client()
        cid = self._client._client
        self._closest = functools.partial(pybullet.getClosestPoints, physicsClientId=cid)
        self._reset_pose = functools.partial(pybullet.resetBasePositionAndOrientation, physicsClientId=cid)
        self._overlapping = functools.partial(pybullet.getOverlappingObjects, physicsClientId=cid)
        shape = self._client.createCollisionShape(
            pybullet.GEOM_CYLINDER, radius=self.agent_radius, height=self.agent_height
        )
        self._z = 0.5 * self.agent_height  # the agent's center height in the flat world
        self.agent = self._client.createMultiBody(
            baseMass=0.0, baseCollisionShapeIndex=shape, basePosition=[0.0, 0.0, self._z]
        )
        # id(proxy) -> (proxy, frozenset of its box bodies, (h, w) bool: cells no box can reach the agent in)
        self._bodies: OrderedDict = OrderedDict()
        self.proxy: CollisionProxy | None = None
        self._static: frozenset = frozenset()
        self._free = np.zeros((0, 0), dtype=bool)
        self._grid = (0.0, 0.0, 1.0, 0, 0)  # the proxy grid: x0, y0 (m), cell size (m), h, w

    # ----------------------------------------------------------------- setup
    def use(self, proxy: CollisionProxy) -> None:
        """Collide with ``proxy`` from now on (its bodies are built once and kept, LRU of ``cache_size``)."""
        if not isinstance(proxy, CollisionProxy):
            raise WorldError(f"World.use expects a CollisionProxy, got {type(proxy).__name__}")
        key = id(proxy)
        entry = self._bodies.get(key)
        if entry is None:
            free = box_clearance(proxy) > self.agent_radius + CLEARANCE_MARGIN  # (h, w) bool
            entry = self._bodies[key] = (proxy, self._build_bodies(proxy), free)
            while len(self._bodies) > self.settings.cache_size:
                _, (_, bodies, _) = self._bodies.popitem(last=False)
                for body in bodies:
                    self._client.removeBody(body)
        self._bodies.move_to_end(key)
        self.proxy, self._static, self._free = proxy, entry[1], entry[2]
        self._grid = (float(proxy.origin[0]), float(proxy.origin[1]), float(proxy.cell_size), *self._free.shape)

    def _build_bodies(self, proxy: CollisionProxy) -> frozenset:
        return frozenset(proxy_boxes(self._client, proxy, self.agent_height))

    def close(self) -> None:
        """Disconnect the pybullet client (idempotent)."""
        disconnect_client(self)

    # ----------------------------------------------------------------- queries
    def clearance(self, xy, search: float = 1.0) -> float:
        """Signed distance from the agent body at ``xy`` to the nearest proxy box, meters (``search`` if none
        nearer)."""
        self._require()
        contacts = self._query(float(xy[0]), float(xy[1]), search)
        return min((c[8] for c in contacts), default=float(search))

    def place(self, xy) -> tuple[np.ndarray, bool]:
        """A start for the agent at ``xy``: pushed out of the proxy when that keeps it on the island.

        Returns the (2,) position and whether it is free of penetration.
        """
        self._require()
        x, y = float(xy[0]), float(xy[1])
        px, py, free = self._depenetrate(x, y)
        if free and self.proxy.on_island(px, py):
            return np.array([px, py]), True
        return np.array([x, y]), False

    def move(self, xy, delta) -> tuple[np.ndarray, bool]:
        """Move the agent from ``xy`` by ``delta`` (both (2,) meters) with sliding (module docstring).

        Returns
        -------
        position : (2,) float64, the final (x, y), on the island.
        collided : bool, the final position differs from ``xy + delta`` by more than the tolerance.
        """
        self._require()
        x0, y0 = float(xy[0]), float(xy[1])
        dx, dy = float(delta[0]), float(delta[1])
        tx, ty = x0 + dx, y0 + dy
        px, py, free = self._depenetrate(tx, ty)
        on_island = self.proxy.on_island
        valid = free and on_island(px, py)
        if free and not valid:  # a notch of the island's cell staircase: slide along its edge
            px, py, free = self._depenetrate(*self.proxy.project(px, py))
            valid = free and on_island(px, py)
        if not valid:
            px, py = x0, y0
            best = 0.0
            for cx, cy in ((x0 + dx, y0), (x0, y0 + dy)):
                if cx == x0 and cy == y0:
                    continue
                qx, qy, ok = self._depenetrate(cx, cy)
                progress = (qx - x0) * dx + (qy - y0) * dy
                if ok and progress > best and on_island(qx, qy):
                    px, py, best = qx, qy, progress
        collided = math.hypot(px - tx, py - ty) > self.settings.collision_tolerance
        return np.array([px, py]), collided

    # ----------------------------------------------------------------- internals
    def _require(self) -> None:
        if self.proxy is None:
            raise WorldError("World: no collision proxy in use; call use(proxy) first")

    def _clear(self, x: float, y: float) -> bool:
        """The agent at (x, y) (meters) is farther than ``CLEARANCE_MARGIN`` from every proxy box."""
        x0, y0, cs, h, w = self._grid
        i, j = math.floor((x - x0) / cs), math.floor((y - y0) / cs)
        return 0 <= i < w and 0 <= j < h and bool(self._free[j, i])

    def _query(self, x: float, y: float, distance: float) -> list:
        """Closest points (pybullet tuples) between the agent at (x, y) and the proxy boxes nearer than ``distance``."""
        reach = self.agent_radius + distance
        near = self._overlapping((x - reach, y - reach, self._z - 1.0), (x + reach, y + reach, self._z + 1.0))
        static = self._static
        near = [body for body, _ in near or () if body in static]
        if not near:
            return near
        agent, closest = self.agent, self._closest
        self._reset_pose(agent, (x, y, self._z), (0.0, 0.0, 0.0, 1.0))
        out = []
        for body in near:
            out.extend(closest(bodyA=agent, bodyB=body, distance=distance))
        return out

    def _depenetrate(self, x: float, y: float) -> tuple[float, float, bool]:
        """Push (x, y) out of the boxes, deepest contact first; returns x, y and whether it ended free."""
        if self._clear(x, y):
            return x, y, True  # no box within reach: the query would find no contact
        skin, last = self.settings.skin, self.settings.max_iterations
        for iteration in range(last + 1):
            contacts = self._query(x, y, 0.0)
            depth, nx, ny = 0.0, 0.0, 0.0
            for c in contacts:
                if c[8] < depth:
                    depth, nx, ny = c[8], c[7][0], c[7][1]
            if depth >= 0.0:
                return x, y, True
            norm = math.hypot(nx, ny)
            if iteration == last or norm < 1e-9:
                return x, y, False
            push = (skin - depth) / norm
            x, y = x + nx * push, y + ny * push
        return x, y, False  # not reached
