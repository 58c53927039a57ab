"""The static collision geometry of one navmesh island: a coarse 2.5-D proxy of tall boxes.

World frame: right-handed, z up, meters. Built once per (scene, island) and cached by the caller
(``episode_source.SceneAssets.proxy``); :class:`policies.envs.world.World` collides the agent with it.

Why a proxy
-----------
Dynamics against the full scene mesh (185k triangles) ran at only 122-302 control steps/s. The
agent only needs to know what it bumps into within its height band, so each (scene, island) gets a
flat world of static boxes built once (:func:`build_collision_proxy`, cached by the caller):

1. :func:`island_floor` - the island's cells on a local grid (the navmesh grid, cropped to the
   island plus a margin), their floor height, filled outward to every other cell from the nearest
   island cell, so stairs and ramps get the floor of the step next to them.
2. :func:`obstacle_cells` - the scene triangles voxelized with the navmesh's own rasterizer
   (``scenekit.navmesh.heightfield.rasterize_triangles``, conservative); a cell is an obstacle where a
   solid span lies between ``local floor + max_climb`` and ``local floor + agent_height``: walls,
   furniture, low ceilings; not the floor, a low step or a lamp overhead.
3. :func:`blocked_cells` - on a grid ``subdivision`` times finer: the obstacles, plus every cell
   whose center lies farther than :func:`island_reach` (about ``agent_radius``) from the island;
   never an island cell. The island is the navmesh eroded by the agent radius, so the agent's
   body against these boxes keeps its center on the island, less than one fine cell inside its
   edge (5 mm for the LoCoBot radius and 2.5 cm fine cells) -- Habitat's model, where the agent's
   center slides along the navmesh edge -- and drop-offs without geometry (a platform edge, a
   stairwell) block as walls do. The obstacles are the safety net for a navmesh built for a
   smaller agent.
4. :func:`merge_rectangles` - blocked cells merged into rectangles: runs along each row, then
   equal runs of consecutive rows; each rectangle becomes one tall static box body (a few hundred
   for an apartment); a query asks the broadphase for the boxes near the agent
   (``getOverlappingObjects``), then ``getClosestPoints`` for each.

:func:`box_clearance` bounds from below the distance from each grid cell to the rectangles, so
that the world skips the pybullet query where no box can touch the agent (most of its moves).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from scenekit.navmesh.heightfield import rasterize_triangles

__all__ = [
    "CollisionProxyError",
    "CollisionProxy",
    "build_collision_proxy",
    "island_floor",
    "obstacle_cells",
    "island_reach",
    "blocked_cells",
    "merge_rectangles",
    "box_clearance",
]


class CollisionProxyError(ValueError):
    """A collision proxy cannot be built: the message names the scene / island and why."""


@dataclass(frozen=True, eq=False)
class CollisionProxy:
    """The static collision geometry of one navmesh island (see the module docstring).

    Attributes
    ----------
    scene_name : str
    island : int
        Navmesh island id.
    origin : (2,) float64
        World (x, y) of the local grid corner, meters (a navmesh grid corner).
    cell_size : float
        Meters (the navmesh's).
    island_mask : (h, w) bool
        Island cells, ``[j, i]`` = column (i, j) of the local grid.
    floor : (h, w) float64
        Floor height, meters: the island's on island cells, the nearest island cell's elsewhere.
    nearest : (2, h, w) int32
        Local (j, i) of the nearest island cell of every cell (itself on the island).
    rectangles : (k, 4) float64
        Blocked rectangles (x_min, y_min, x_max, y_max), meters, world frame.
    stats : dict
        cells, island_cells, obstacle_cells, blocked_cells, rectangles, build_seconds.
    """

    scene_name: str
    island: int
    origin: np.ndarray
    cell_size: float
    island_mask: np.ndarray
    floor: np.ndarray
    nearest: np.ndarray
    rectangles: np.ndarray
    stats: dict = field(default_factory=dict)

    def cell(self, x: float, y: float) -> tuple[int, int] | None:
        """Local (i, j) of the cell holding world (x, y), None outside the grid."""
        i = math.floor((x - self.origin[0]) / self.cell_size)
        j = math.floor((y - self.origin[1]) / self.cell_size)
        h, w = self.island_mask.shape
        return (i, j) if 0 <= i < w and 0 <= j < h else None

    def on_island(self, x: float, y: float) -> bool:
        """(x, y) meters lies in an island cell."""
        ij = self.cell(x, y)
        return ij is not None and bool(self.island_mask[ij[1], ij[0]])

    def project(self, x: float, y: float) -> tuple[float, float]:
        """(x, y) moved into its nearest island cell (unchanged on the island), meters."""
        h, w = self.island_mask.shape
        cs, (x0, y0) = self.cell_size, self.origin
        i = min(max(math.floor((x - x0) / cs), 0), w - 1)
        j = min(max(math.floor((y - y0) / cs), 0), h - 1)
        if self.island_mask[j, i] and x0 <= x < x0 + w * cs and y0 <= y < y0 + h * cs:
            return x, y
        # the nearest island cell center can lie in the wrong row of a cell staircase: clamp into every
        # island cell of the 5 x 5 window (and the nearest one) and keep the closest point
        nj, ni = int(self.nearest[0, j, i]), int(self.nearest[1, j, i])
        window = self.island_mask[max(j - 2, 0) : j + 3, max(i - 2, 0) : i + 3]
        wj, wi = np.nonzero(window)
        cj = np.append(wj + max(j - 2, 0), nj)
        ci = np.append(wi + max(i - 2, 0), ni)
        inset = 1e-6 * cs
        px = np.clip(x, x0 + ci * cs + inset, x0 + (ci + 1) * cs - inset)
        py = np.clip(y, y0 + cj * cs + inset, y0 + (cj + 1) * cs - inset)
        k = int(np.argmin((px - x) ** 2 + (py - y) ** 2))
        return float(px[k]), float(py[k])

    def floor_z(self, x: float, y: float) -> float:
        """Floor height under (x, y), meters (the nearest grid cell's outside the grid)."""
        h, w = self.floor.shape
        i = min(max(math.floor((x - self.origin[0]) / self.cell_size), 0), w - 1)
        j = min(max(math.floor((y - self.origin[1]) / self.cell_size), 0), h - 1)
        return float(self.floor[j, i])


# --------------------------------------------------------------------------------- build stages
def build_collision_proxy(scene, navmesh, island: int, subdivision: int = 2) -> CollisionProxy:
    """The collision proxy of ``island`` of ``navmesh`` (built from ``scene``), stages 1-4 in order.

    Agent radius and height, max climb, cell size and height come from ``navmesh.settings``;
    ``subdivision`` (1..8) fine cells per navmesh cell side make the boxes.

    Raises
    ------
    CollisionProxyError
        ``island`` is not an island of the navmesh.
    """
    t0 = time.perf_counter()
    s = navmesh.settings
    if isinstance(island, bool) or not isinstance(island, (int, np.integer)) or not 0 <= island < len(navmesh.islands):
        raise CollisionProxyError(
            f"scene {navmesh.scene_name!r}: island must be an int in 0..{len(navmesh.islands) - 1}, got {island!r}"
        )
    if isinstance(subdivision, bool) or not isinstance(subdivision, (int, np.integer)) or not 1 <= subdivision <= 8:
        raise CollisionProxyError(f"subdivision must be an int in 1..8, got {subdivision!r}")
    margin = int(math.ceil((s.agent_radius + s.cell_size) / s.cell_size)) + 2
    origin, mask, floor, nearest = island_floor(navmesh, int(island), margin)
    obstacles = obstacle_cells(
        scene.triangles, origin, s.cell_size, s.cell_height, floor, s.max_climb, s.agent_height, s.max_slope_deg
    )
    blocked = blocked_cells(obstacles, mask, s.cell_size, s.agent_radius, int(subdivision))
    fine = s.cell_size / subdivision
    cells = merge_rectangles(blocked)
    rectangles = np.concatenate([origin + cells[:, :2] * fine, origin + cells[:, 2:] * fine], axis=1)
    stats = {
        "cells": int(mask.size),
        "island_cells": int(mask.sum()),
        "obstacle_cells": int(obstacles.sum()),
        "blocked_fine_cells": int(blocked.sum()),
        "rectangles": int(len(rectangles)),
        "build_seconds": round(time.perf_counter() - t0, 4),
    }
    return CollisionProxy(
        navmesh.scene_name, int(island), origin, float(s.cell_size), mask, floor, nearest, rectangles, stats
    )


def island_floor(navmesh, island: int, margin: int):
    """Stage 1: the island on a local grid.

    Returns
    -------
    origin : (2,) float64, world (x, y) of the local grid corner, meters.
    mask : (h, w) bool, island cells (the local grid is the island's bounding box + ``margin`` cells).
    floor : (h, w) float64, floor height, meters; the lowest island cell of a column on the island,
        the nearest island cell's elsewhere.
    nearest : (2, h, w) int32, local (j, i) of the nearest island cell.
    """
    cs = navmesh.cell_size
    ours = navmesh.cell_island == island
    ci, cj, cz = navmesh.cell_i[ours], navmesh.cell_j[ours], navmesh.cell_z[ours]
    i0, j0 = int(ci.min()) - margin, int(cj.min()) - margin
    w, h = int(ci.max()) - i0 + 1 + margin, int(cj.max()) - j0 + 1 + margin
    floor = np.full((h, w), np.inf)
    np.minimum.at(floor, (cj - j0, ci - i0), cz)
    mask = np.isfinite(floor)
    nearest = ndimage.distance_transform_edt(~mask, return_distances=False, return_indices=True).astype(np.int32)
    origin = navmesh.origin + np.array([i0, j0], dtype=np.float64) * cs
    return origin, mask, floor[nearest[0], nearest[1]], nearest


def obstacle_cells(
    triangles,
    origin,
    cell_size: float,
    cell_height: float,
    floor,
    max_climb: float,
    agent_height: float,
    max_slope_deg: float = 45.0,
) -> np.ndarray:
    """Stage 2: (h, w) bool, cells with solid geometry in ``(floor + max_climb, floor + agent_height)``.

    Parameters
    ----------
    triangles : (m, 3, 3) float64, meters, world frame (z up).
    origin : (2,) float64, world (x, y) of the grid corner, meters.
    cell_size, cell_height : float, meters.
    floor : (h, w) float64, local floor height per cell, meters.
    max_climb, agent_height : float, meters: the band that blocks the agent.
    """
    h, w = floor.shape
    tri = np.asarray(triangles, dtype=np.float64)
    lo, hi = tri.min(axis=1), tri.max(axis=1)
    x0, y0 = float(origin[0]), float(origin[1])
    near = (
        (hi[:, 0] >= x0)
        & (lo[:, 0] <= x0 + w * cell_size)
        & (hi[:, 1] >= y0)
        & (lo[:, 1] <= y0 + h * cell_size)
        & (hi[:, 2] > floor.min() + max_climb)
        & (lo[:, 2] < floor.max() + agent_height)
    )
    blocked = np.zeros(h * w, dtype=bool)
    if not near.any():
        return blocked.reshape(h, w)
    hf = rasterize_triangles(tri[near], x0, y0, w, h, cell_size, cell_height, max_slope_deg, max_climb)
    local = floor.reshape(-1)[hf.column]
    hit = (hf.bottom * cell_height < local + agent_height) & (hf.top_z > local + max_climb)
    blocked[hf.column[hit]] = True
    return blocked.reshape(h, w)


def island_reach(agent_radius: float, fine: float) -> float:
    """Center distance (m) from the island's fine cells beyond which a fine cell is blocked.

    The first blocked ring lies ``k = floor(r / fine) + 1`` fine cells out, so its near face is
    ``floor(r / fine) * fine <= r`` beyond the island edge: the body's center stops within one fine
    cell inside the island, never outside (along the grid axes).
    """
    return (math.floor(agent_radius / fine + 1e-9) + 0.5) * fine


def blocked_cells(obstacles, island_mask, cell_size: float, agent_radius: float, subdivision: int) -> np.ndarray:
    """Stage 3: (h * subdivision, w * subdivision) bool fine cells: obstacles and cells beyond the island's reach.

    Parameters
    ----------
    obstacles, island_mask : (h, w) bool, navmesh-resolution cells.
    cell_size : float, navmesh cell side, meters; agent_radius : float, meters.
    subdivision : int, fine cells per cell side.
    """
    f = int(subdivision)
    fine = cell_size / f
    island = np.repeat(np.repeat(island_mask, f, axis=0), f, axis=1)
    solid = np.repeat(np.repeat(obstacles, f, axis=0), f, axis=1)
    distance = ndimage.distance_transform_edt(~island, sampling=fine)
    return (solid | (distance > island_reach(agent_radius, fine))) & ~island


def merge_rectangles(blocked) -> np.ndarray:
    """Stage 4: (k, 4) int64 rectangles (i0, j0, i1, j1), end-exclusive, covering exactly the True cells.

    Runs of consecutive True cells along each row, then runs with the same (i0, i1) on consecutive
    rows merged into one rectangle. Vectorized (no loop over cells).
    """
    b = np.asarray(blocked, dtype=bool)
    h, w = b.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = b
    step = np.diff(padded, axis=1)
    rows, starts = np.nonzero(step == 1)
    _, ends = np.nonzero(step == -1)  # row-major order: pairs with the starts
    if len(rows) == 0:
        return np.zeros((0, 4), dtype=np.int64)
    order = np.lexsort((rows, ends, starts))
    rows, starts, ends = rows[order], starts[order], ends[order]
    new = np.ones(len(rows), dtype=bool)
    new[1:] = (starts[1:] != starts[:-1]) | (ends[1:] != ends[:-1]) | (rows[1:] != rows[:-1] + 1)
    first = np.flatnonzero(new)
    last = np.append(first[1:], len(rows)) - 1
    return np.stack([starts[first], rows[first], ends[first], rows[last] + 1], axis=1).astype(np.int64)


def box_clearance(proxy: CollisionProxy) -> np.ndarray:
    """(h, w) float64, meters: a lower bound of the distance from any point of each local grid cell
    (``proxy.origin``, ``proxy.cell_size``, ``[j, i]`` as ``island_mask``) to the nearest blocked rectangle.

    The rectangles are rasterized conservatively (every cell they overlap), and the bound is the distance
    between cell centers to the nearest such cell minus one cell diagonal (half for the point's
    cell, half for the rectangle's). 0 in and next to rectangles; the grid's size when there is none.
    """
    h, w = proxy.island_mask.shape
    cs, (x0, y0) = proxy.cell_size, proxy.origin
    touched = np.zeros((h, w), dtype=bool)
    rect = proxy.rectangles
    if len(rect) == 0:
        return np.full((h, w), float(max(h, w)) * cs)
    i0 = np.clip(np.floor((rect[:, 0] - x0) / cs).astype(np.int64) - 1, 0, w - 1)
    j0 = np.clip(np.floor((rect[:, 1] - y0) / cs).astype(np.int64) - 1, 0, h - 1)
    i1 = np.clip(np.ceil((rect[:, 2] - x0) / cs).astype(np.int64) + 1, 0, w)
    j1 = np.clip(np.ceil((rect[:, 3] - y0) / cs).astype(np.int64) + 1, 0, h)
    for a, b, c, d in zip(i0.tolist(), j0.tolist(), i1.tolist(), j1.tolist()):  # one slice a rectangle
        touched[b:d, a:c] = True
    centers = ndimage.distance_transform_edt(~touched, sampling=cs)
    return np.maximum(centers - math.sqrt(2.0) * cs, 0.0)
