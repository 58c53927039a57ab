"""InteractiveNav's object placement (iGibson 2021): an episode's objects along its shortest path.

The catalog, the settings and what the camera draws of the objects are :mod:`policies.envs.interactive`'s;
the physics that pushes them is :mod:`policies.envs.push_world`. World frame: right-handed, z up, meters,
radians.

Placement (:func:`place_objects`), seeded by the episode's "objects" random stream
----------------------------------------------------------------------------------
``placement="filter"`` (the default, what training has used):

1. ``count = int(geodesic / spacing)`` candidates (iGibson: one object per 0.5 m of geodesic), at arc
   lengths ``spacing * k``, k = 1..count, along the navmesh's shortest path from start to goal
   (:func:`points_along`; the last one at most at the goal).
2. Draws, all ``count`` at once in this order: the kind of each (uniform over
   ``settings.objects``, with replacement), its jitter (x and y each uniform in
   ``[-jitter, jitter]``, 0.5 m), its yaw (uniform in [0, 2 pi)).
3. Kept only where navigable: the jittered point (at the path point's floor height) lies on the
   episode's navmesh island -- which also keeps every object clear of the static scene, as the
   island is the navmesh eroded by the agent radius, larger than any object's footprint.
4. Kept only where it fits (what iGibson's ``test_valid_position`` checks): its footprint circle
   (:attr:`policies.envs.interactive.ObjectKind.footprint`) at least ``clearance`` (1 cm) from the
   agent's start disc and from every object kept before it.

``placement="retry"`` (iGibson's ``reset_interactive_objects``, the challenge's density): the same
``count`` objects, their kinds drawn first (all at once, as above); then object by object up to
``max_tries`` (100) tries, each drawing a point at a uniform arc length of the shortest path, the
jitter (x, y) and the yaw, kept at the first try that passes stages 3 and 4. iGibson lands an object
whose 100 tries all failed where the last one put it, overlapping; here it is left out (counted in
``overlapping``), so every kept object is clear of the others, the agent and the static scene.
On two cad-style procedural apartments (40 episodes) "filter" kept 79% of the candidates, "retry"
all of them.

Same seed, same episode -> the same objects and poses, bit for bit.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from policies.envs.interactive import CATALOG, InteractiveError, InteractiveSettings

__all__ = ["Placement", "place_objects", "points_along"]


class Placement(NamedTuple):
    """The objects of one episode (module docstring).

    Attributes
    ----------
    kinds : tuple of ObjectKind
        One per kept object, in placement order.
    xy : (k, 2) float64
        Centers, meters, world frame.
    yaw : (k,) float64
        Rotation about +z, radians, in [0, 2 pi).
    index : (k,) int64
        Each kept object's candidate number (0-based: its path point is at ``spacing * (index + 1)``).
    candidates : int
        ``int(geodesic / spacing)``: objects before the filters.
    off_navmesh : int
        Candidates dropped off the island (stage 3).
    overlapping : int
        Candidates dropped for overlapping the agent's start or a kept object (stage 4).
    """

    kinds: tuple
    xy: np.ndarray
    yaw: np.ndarray
    index: np.ndarray
    candidates: int
    off_navmesh: int
    overlapping: int

    @property
    def masses(self) -> np.ndarray:
        """(k,) float64, kilograms."""
        return np.array([kind.mass for kind in self.kinds], dtype=np.float64)


def points_along(path, distances) -> np.ndarray:
    """(m, 3) float64 points of the polyline ``path`` (n, 3) at arc lengths ``distances`` (m,), meters.

    Arc length is measured in 3-D along the segments; distances beyond the end give the end point,
    below 0 the start.
    """
    path = np.asarray(path, dtype=np.float64)
    distances = np.asarray(distances, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] != 3 or len(path) == 0:
        raise InteractiveError(f"points_along: path must have shape (n, 3) with n >= 1, got {path.shape}")
    if len(path) == 1:
        return np.repeat(path, len(distances), axis=0)
    lengths = np.linalg.norm(np.diff(path, axis=0), axis=1)
    ends = np.concatenate([[0.0], np.cumsum(lengths)])
    s = np.clip(distances, 0.0, ends[-1])
    segment = np.clip(np.searchsorted(ends, s, side="right") - 1, 0, len(lengths) - 1)
    length = lengths[segment]
    fraction = np.where(length > 0, (s - ends[segment]) / np.where(length > 0, length, 1.0), 0.0)
    return path[segment] + fraction[:, None] * (path[segment + 1] - path[segment])


def place_objects(
    navmesh,
    start,
    goal,
    island: int,
    geodesic: float,
    rng: np.random.Generator,
    settings: InteractiveSettings,
    agent_xy,
    agent_radius: float,
) -> Placement:
    """The objects of one episode, stages 1-4 of the module docstring.

    Parameters
    ----------
    navmesh : scenekit.navmesh.NavMesh
    start, goal : (3,) float64
        The episode's start and goal, meters, world frame (navigable).
    island : int
        The episode's navmesh island.
    geodesic : float
        The episode's geodesic distance, meters (``count = int(geodesic / spacing)``).
    rng : numpy.random.Generator
        The episode's "objects" stream.
    settings : InteractiveSettings
    agent_xy : (2,) float64
        The agent's start (after placement in the world), meters.
    agent_radius : float
        Meters.
    """
    if not isinstance(rng, np.random.Generator):
        raise InteractiveError(f"place_objects: rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if not isinstance(settings, InteractiveSettings):
        raise InteractiveError(f"place_objects: settings must be InteractiveSettings, got {type(settings).__name__}")
    if not (isinstance(geodesic, (int, float)) and math.isfinite(geodesic) and geodesic >= 0):
        raise InteractiveError(f"place_objects: geodesic must be a finite distance >= 0 m, got {geodesic!r}")
    count = int(geodesic / settings.spacing)
    if count == 0:
        return Placement((), np.zeros((0, 2)), np.zeros(0), np.zeros(0, dtype=np.int64), 0, 0, 0)
    path = navmesh.shortest_path(start, goal)
    if settings.placement == "retry":
        return _place_retrying(navmesh, path, island, count, rng, settings, agent_xy, agent_radius)
    points = points_along(path, settings.spacing * np.arange(1, count + 1))
    kinds = rng.integers(len(settings.objects), size=count)
    offsets = rng.uniform(-settings.jitter, settings.jitter, size=(count, 2))
    yaws = rng.uniform(0.0, 2.0 * math.pi, size=count)
    xy = points[:, :2] + offsets
    on_island = np.asarray(navmesh.island_of(np.column_stack([xy, points[:, 2]]))) == int(island)
    kept: list[int] = []
    radii: list[float] = []
    overlapping = 0
    ax, ay = float(agent_xy[0]), float(agent_xy[1])
    for k in np.flatnonzero(on_island).tolist():
        radius = CATALOG[settings.objects[kinds[k]]].footprint
        x, y = xy[k]
        fits = math.hypot(x - ax, y - ay) >= agent_radius + radius + settings.clearance
        for j, other in zip(kept, radii):
            if not fits:
                break
            fits = math.hypot(x - xy[j, 0], y - xy[j, 1]) >= radius + other + settings.clearance
        if fits:
            kept.append(k)
            radii.append(radius)
        else:
            overlapping += 1
    index = np.array(kept, dtype=np.int64)
    return Placement(
        tuple(CATALOG[settings.objects[kinds[k]]] for k in kept),
        xy[index],
        yaws[index],
        index,
        count,
        int(count - on_island.sum()),
        overlapping,
    )


def _place_retrying(navmesh, path, island, count, rng, settings, agent_xy, agent_radius) -> Placement:
    """iGibson's placement: up to ``max_tries`` tries per object (module docstring, ``placement="retry"``).

    A try is navigable when its centre lies on the island and, for an object wider than the agent
    (the island is the navmesh eroded by the agent radius), so do 8 points around it at the excess
    of its footprint over the agent radius: the object stays clear of the static scene.
    """
    path = np.asarray(path, dtype=np.float64)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0
    kinds = rng.integers(len(settings.objects), size=count)
    ring = np.stack([np.cos(np.arange(8) * math.pi / 4), np.sin(np.arange(8) * math.pi / 4)], axis=1)
    ax, ay = float(agent_xy[0]), float(agent_xy[1])
    kept, xy, yaw, radii = [], [], [], []
    off_navmesh = overlapping = 0
    for k in range(count):
        kind = CATALOG[settings.objects[kinds[k]]]
        radius, excess = kind.footprint, max(kind.footprint - agent_radius, 0.0)
        placed, navigable = False, False
        for _ in range(settings.max_tries):
            point = points_along(path, [rng.uniform(0.0, length)])[0]
            x, y = point[:2] + rng.uniform(-settings.jitter, settings.jitter, size=2)
            turn = rng.uniform(0.0, 2.0 * math.pi)
            probes = np.array([[x, y]]) if excess == 0 else np.vstack([[x, y], [x, y] + excess * ring])
            on_floor = np.column_stack([probes, np.full(len(probes), point[2])])
            if not (np.asarray(navmesh.island_of(on_floor)) == int(island)).all():
                continue
            navigable = True
            fits = math.hypot(x - ax, y - ay) >= agent_radius + radius + settings.clearance and all(
                math.hypot(x - px, y - py) >= radius + other + settings.clearance for (px, py), other in zip(xy, radii)
            )
            if fits:
                placed = True
                break
        if placed:
            kept.append(k)
            xy.append((x, y))
            yaw.append(turn)
            radii.append(radius)
        elif navigable:
            overlapping += 1
        else:
            off_navmesh += 1
    return Placement(
        tuple(CATALOG[settings.objects[kinds[k]]] for k in kept),
        np.array(xy, dtype=np.float64).reshape(-1, 2),
        np.array(yaw, dtype=np.float64),
        np.array(kept, dtype=np.int64),
        count,
        off_navmesh,
        overlapping,
    )
