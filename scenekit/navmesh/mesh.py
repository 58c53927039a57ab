"""Navmesh of a scene: Recast-style navigable cells on a 2.5-D grid, islands, geodesics.

World frame: right-handed, z up, meters. Query points lie ON the floor: ``z`` is
the floor height (Habitat's agent position convention); a point matches a cell of
its column whose floor is within ``z_tolerance = max_climb + cell_height`` of ``z``.

Build stages (:func:`build_navmesh` calls them in this order)
-------------------------------------------------------------
1. ``heightfield.rasterize_triangles`` - triangles -> solid spans per column.
2. ``heightfield.filter_walkable_spans`` - walkable top (slope) and headroom >= agent height.
3. ``heightfield.link_neighbors`` - links to 4-neighbour spans within ``max_climb``.
4. ``heightfield.erode_walkable`` - drop spans closer than ``agent_radius`` to a boundary.
5. ``heightfield.label_islands`` - connected components of the links; floors above
   each other stay separate islands unless stairs or ramps join them.
6. ``heightfield.drop_small_islands`` - islands under ``min_island_area`` go; ids
   are renumbered by decreasing area (island 0 is the largest).

Layers: a column may hold several navigable cells (a floor under a bridge); layer
``k`` is the k-th lowest navigable cell of the column. ``layer_grids()`` gives the
(L, ny, nx) per-layer floor height and island id grids for top-down maps.

Files: ``NavMesh.save("out/apt")`` (or ``"out/apt.navmesh"``) writes
``out/apt.navmesh.npz`` (arrays) and ``out/apt.navmesh.json`` (version, settings,
stats, scene name, source hash).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from math import floor
from pathlib import Path

import numpy as np
import scipy.sparse

from scenekit.navmesh.geodesic import DistanceField
from scenekit.navmesh.heightfield import (
    column_rank,
    drop_small_islands,
    erode_walkable,
    filter_walkable_spans,
    label_islands,
    link_neighbors,
    rasterize_triangles,
)
from scenekit.navmesh.pathfinder import PathFinder
from scenekit.robot import LOCOBOT, RobotSpec
from scenekit.settings import check_numbers, check_real, checked_keys

__all__ = [
    "NavMeshSettings",
    "NavMeshError",
    "Island",
    "LayerGrids",
    "NavMesh",
    "build_navmesh",
    "label_islands",
    "drop_small_islands",
]

FORMAT_VERSION = 1
#: Fields and ranges of NavMeshSettings: name -> (low, high), inclusive.
_RANGES = {
    "cell_size": (0.005, 1.0),
    "cell_height": (0.005, 1.0),
    "agent_radius": (0.0, 5.0),
    "agent_height": (0.05, 5.0),
    "max_climb": (0.0, 5.0),
    "max_slope_deg": (0.0, 89.0),
    "min_island_area": (0.0, 1e6),
}


class NavMeshError(ValueError):
    """A navmesh cannot be built, loaded or queried; the message names what and why."""


@dataclass(frozen=True)
class NavMeshSettings:
    """How a navmesh is built (defaults: Habitat's cell size, the paper's LoCoBot agent).

    Attributes
    ----------
    cell_size : float
        Side of a grid column, meters, 0.005..1 (Habitat 0.05).
    cell_height : float
        Vertical voxel step for merging spans and headroom, meters, 0.005..1
        (Habitat uses 0.2; a finer 0.05 resolves low ceilings and steps).
    agent_radius : float
        Agent radius, meters, 0..5 (default ``LOCOBOT.radius``, 0.18); navigable cells keep this
        far from walls and drops.
    agent_height : float
        Agent height, meters, 0.05..5 (default ``LOCOBOT.height``, 0.8); the headroom a cell needs.
    max_climb : float
        Highest step between neighbouring cells, meters, 0..5 (Habitat 0.2).
    max_slope_deg : float
        Steepest walkable surface, degrees, 0..89 (Habitat 45).
    min_island_area : float
        Islands smaller than this are dropped, m^2, >= 0.
    """

    cell_size: float = 0.05
    cell_height: float = 0.05
    agent_radius: float = LOCOBOT.radius
    agent_height: float = LOCOBOT.height
    max_climb: float = 0.2
    max_slope_deg: float = 45.0
    min_island_area: float = 1.0

    def __post_init__(self):
        for name, (low, high) in _RANGES.items():
            value = check_real("NavMeshSettings", name, getattr(self, name), low, high, NavMeshError)
            object.__setattr__(self, name, value)

    @classmethod
    def for_robot(cls, robot: RobotSpec, **fields) -> NavMeshSettings:
        """Settings for ``robot``: its radius and height as ``agent_radius`` / ``agent_height``
        (meters), the other fields from ``fields`` or their defaults."""
        if not isinstance(robot, RobotSpec):
            raise NavMeshError(f"NavMeshSettings.for_robot: expected a RobotSpec, got {type(robot).__name__}")
        return cls(agent_radius=robot.radius, agent_height=robot.height, **fields)

    @classmethod
    def from_dict(cls, d: dict) -> "NavMeshSettings":
        """Settings from a dict (e.g. YAML); unknown keys raise NavMeshError listing the valid ones."""
        return cls(**checked_keys(d, cls, NavMeshError))

    def to_dict(self) -> dict:
        return asdict(self)

    @property
    def z_tolerance(self) -> float:
        """How far (m) a query point's z may be from the floor of its cell."""
        return self.max_climb + self.cell_height


@dataclass(frozen=True)
class Island:
    """A connected navigable region.

    Attributes
    ----------
    id : int
        Island id, 0 = largest.
    area_m2 : float
        Horizontal navigable area, m^2.
    radius_m : float
        Largest horizontal distance from the island centroid (mean cell center) to a
        cell center, meters (Habitat's island radius is a similar bounding radius).
    cell_count : int
        Number of cells.
    z_mean : float
        Mean floor height, meters.
    """

    id: int
    area_m2: float
    radius_m: float
    cell_count: int
    z_mean: float


@dataclass(frozen=True)
class LayerGrids:
    """Dense per-layer grids for top-down maps.

    Attributes
    ----------
    height : (L, ny, nx) float32
        Floor height of layer k's cell in column (i, j) at ``[k, j, i]``, meters; NaN where none.
    island : (L, ny, nx) int32
        Island id, -1 where none.
    origin : (2,) float64
        World (x, y) of the grid corner ``(i, j) = (0, 0)``, meters.
    cell_size : float
        Column side, meters.
    """

    height: np.ndarray
    island: np.ndarray
    origin: np.ndarray
    cell_size: float


def build_navmesh(scene, settings: NavMeshSettings = NavMeshSettings(), progress: bool = False) -> "NavMesh":
    """Build the navmesh of a scene (stages in the module docstring).

    Parameters
    ----------
    scene : scenekit.Scene
        Triangles in meters, z up.
    settings : NavMeshSettings
    progress : bool
        Show a tqdm bar over the stages.

    Raises
    ------
    NavMeshError
        When ``scene`` or ``settings`` is of the wrong type, or nothing is navigable (the message
        names the scene, what emptied it in user terms and which setting to change).
    """
    from tqdm import tqdm

    from scenekit.scene import Scene

    if not isinstance(scene, Scene):
        raise NavMeshError(
            f"build_navmesh: scene must be a scenekit.Scene (from load_scene(path) or Scene.from_arrays), "
            f"got {type(scene).__name__}"
        )
    if not isinstance(settings, NavMeshSettings):
        hint = "; build one with NavMeshSettings.from_dict(...)" if isinstance(settings, dict) else ""
        raise NavMeshError(f"build_navmesh: settings must be a NavMeshSettings, got {type(settings).__name__}{hint}")
    s = settings
    t_start = time.perf_counter()
    timing = {}
    lo, hi = scene.vertices.min(axis=0), scene.vertices.max(axis=0)
    # grid aligned to multiples of cell_size, one spare column on each side
    x0 = float((np.floor(lo[0] / s.cell_size) - 1) * s.cell_size)
    y0 = float((np.floor(lo[1] / s.cell_size) - 1) * s.cell_size)
    nx = int(np.ceil((hi[0] - x0) / s.cell_size - 1e-9)) + 1
    ny = int(np.ceil((hi[1] - y0) / s.cell_size - 1e-9)) + 1
    bar = tqdm(total=6, desc=f"navmesh {scene.name}", disable=not progress, leave=False)

    def stage(name, t0):
        timing[f"{name}_seconds"] = round(time.perf_counter() - t0, 4)
        bar.update(1)
        return time.perf_counter()

    t = time.perf_counter()
    hf = rasterize_triangles(
        scene.vertices[scene.faces], x0, y0, nx, ny, s.cell_size, s.cell_height, s.max_slope_deg, s.max_climb
    )
    t = stage("rasterize", t)
    spans = filter_walkable_spans(hf, s.agent_height, s.cell_height)
    t = stage("walkable", t)
    _require(
        len(spans.column),
        scene,
        "no upward-facing surface with enough headroom and slope "
        f"<= {s.max_slope_deg:g} deg (check the up axis and face winding)",
    )
    links = link_neighbors(spans, nx, ny, s.max_climb, s.agent_height, s.cell_height)
    t = stage("link", t)
    keep = erode_walkable(spans.column, links, nx, s.cell_size, s.agent_radius)
    t = stage("erode", t)
    _require(
        int(keep.sum()),
        scene,
        f"the floor is too narrow for the agent: every walkable place is closer than the agent radius "
        f"{s.agent_radius:g} m to a wall or edge ({len(spans.column) * s.cell_size**2:.2f} m^2 walkable before "
        f"that; a smaller agent_radius / --agent-radius fits more)",
    )
    labels = label_islands(links, keep)
    t = stage("islands", t)
    largest = float(np.bincount(labels[labels >= 0]).max()) * s.cell_size**2
    labels = drop_small_islands(labels, s.cell_size**2, s.min_island_area)
    t = stage("small_islands", t)
    bar.close()
    _require(
        int((labels >= 0).sum()),
        scene,
        f"the largest connected walkable area is {largest:.2f} m^2 (with the agent kept {s.agent_radius:g} m "
        f"from walls), smaller than the {s.min_island_area:g} m^2 a navigable area needs; "
        f"to keep it, lower NavMeshSettings.min_island_area (e.g. min_island_area={0.5 * largest:.2g})",
    )

    final = labels >= 0
    remap = np.full(len(final) + 1, -1, dtype=np.int64)
    remap[np.flatnonzero(final)] = np.arange(int(final.sum()))
    new_links = remap[np.where(links[final] >= 0, links[final], -1)]
    column = spans.column[final]
    stats = {
        "triangles": int(len(scene.faces)),
        "columns": int(nx * ny),
        "spans": int(len(hf.column)),
        "walkable_spans": int(len(spans.column)),
        **timing,
    }
    mesh = NavMesh(
        origin=(x0, y0),
        shape=(ny, nx),
        cell_i=column % nx,
        cell_j=column // nx,
        cell_z=spans.z[final],
        links=new_links,
        cell_island=labels[final],
        settings=s,
        scene_name=scene.name,
        source_hash=scene.source_hash,
        stats=stats,
    )
    mesh.stats["build_seconds"] = round(time.perf_counter() - t_start, 4)
    return mesh


def _require(count: int, scene, why: str) -> None:
    if count == 0:
        raise NavMeshError(f"scene {scene.name!r}: no walkable floor: {why}")


class NavMesh:
    """Navigable cells of a scene with island, sampling and geodesic queries.

    Build with :func:`build_navmesh` or :meth:`load`. All positions are world
    coordinates (x, y, z), meters, z up, points on the floor (module docstring).

    Attributes
    ----------
    settings : NavMeshSettings
    scene_name, source_hash : str
        The scene it was built from.
    origin : (2,) float64
        World (x, y) of the grid corner, meters.
    cell_size : float
    shape : (ny, nx)
        Grid size in columns.
    islands : list of Island
        Ordered by id (decreasing area).
    stats : dict
        cells, islands, area, build_seconds, triangles, per-stage seconds, ...
    cell_i, cell_j : (n,) int64
        Column of each navigable cell; ``cell_z`` : (n,) float64 floor height, meters;
        ``cell_layer`` : (n,) int64; ``cell_island`` : (n,) int64;
        ``links`` : (n, 4) int64 linked cell per ``heightfield.DIRECTIONS``, -1 none.
    """

    def __init__(
        self, origin, shape, cell_i, cell_j, cell_z, links, cell_island, settings, scene_name, source_hash, stats
    ):
        self.settings = settings
        self.scene_name = scene_name
        self.source_hash = source_hash
        self.origin = np.asarray(origin, dtype=np.float64)
        self.cell_size = settings.cell_size
        self.shape = (int(shape[0]), int(shape[1]))
        ny, nx = self.shape
        self.cell_i = np.asarray(cell_i, dtype=np.int64)
        self.cell_j = np.asarray(cell_j, dtype=np.int64)
        self.cell_z = np.asarray(cell_z, dtype=np.float64)
        self.links = np.asarray(links, dtype=np.int64)
        self.cell_island = np.asarray(cell_island, dtype=np.int64)
        if len(self.cell_z) == 0:
            raise NavMeshError(
                f"navmesh of {scene_name!r} has no navigable cells (an empty navmesh cannot answer queries; "
                f"build_navmesh raises instead of making one)"
            )
        column = self.cell_j * nx + self.cell_i
        self.cell_layer = column_rank(column)
        layers = int(self.cell_layer.max()) + 1
        self.cell_index = np.full((layers, ny, nx), -1, dtype=np.int32)
        self.cell_index[self.cell_layer, self.cell_j, self.cell_i] = np.arange(len(column))
        self._finder = PathFinder(
            self.cell_index,
            self.links,
            self.cell_i + 0.5,
            self.cell_j + 0.5,
            self.cell_z,
            self.cell_size,
            self.cell_island,
        )
        self.islands = self._island_table()
        self.stats = dict(stats)
        self.stats.update(
            cells=int(len(column)), islands=len(self.islands), layers=layers, area=round(self.navigable_area, 4)
        )
        self._kdtree = None
        self._island_cells = None

    # ------------------------------------------------------------------ grid
    @property
    def navigable_area(self) -> float:
        """Total horizontal navigable area, m^2."""
        return float(len(self.cell_z) * self.cell_size**2)

    def world_to_cell(self, points) -> np.ndarray:
        """(n, 2) int64 column (i, j) of each point's (x, y); (2,) for one point; may lie outside the grid.

        ``points`` : (2,), (3,), (n, 2) or (n, 3) float, meters, world frame."""
        p = _numbers(points, "world_to_cell", "points")
        if p.ndim not in (1, 2) or p.shape[-1] not in (2, 3) or not np.isfinite(p).all():
            raise NavMeshError(
                f"world_to_cell: points must be finite with shape (2,), (3,), (n, 2) or (n, 3), got {p.shape}"
            )
        ij = np.floor((p[..., :2] - self.origin) / self.cell_size).astype(np.int64)
        return ij

    def cell_to_world(self, cells, layer=None) -> np.ndarray:
        """Column centers: (n, 2) float64 (x, y) for (n, 2) int (i, j); with ``layer`` (n,) int,
        (n, 3) (x, y, floor z), z NaN where that layer has no cell."""
        ij = _indices(cells, "cell_to_world", "cells")
        if ij.ndim not in (1, 2) or ij.shape[-1] != 2:
            raise NavMeshError(f"cell_to_world: cells must have shape (2,) or (n, 2), got {ij.shape}")
        xy = self.origin + (ij + 0.5) * self.cell_size
        if layer is None:
            return xy
        ny, nx = self.shape
        inside = (ij[..., 0] >= 0) & (ij[..., 0] < nx) & (ij[..., 1] >= 0) & (ij[..., 1] < ny)
        layer = _indices(layer, "cell_to_world", "layer")
        inside &= (layer >= 0) & (layer < self.cell_index.shape[0])
        cell = self.cell_index[
            np.where(inside, layer, 0), np.where(inside, ij[..., 1], 0), np.where(inside, ij[..., 0], 0)
        ]
        z = self._finder.padded_z[np.where(inside, cell, -1)]
        return np.concatenate([xy, z[..., None]], axis=-1)

    def layer_grids(self) -> LayerGrids:
        """Dense (L, ny, nx) floor height and island grids (see :class:`LayerGrids`)."""
        height = np.full(self.cell_index.shape, np.nan, dtype=np.float32)
        island = np.full(self.cell_index.shape, -1, dtype=np.int32)
        height[self.cell_layer, self.cell_j, self.cell_i] = self.cell_z
        island[self.cell_layer, self.cell_j, self.cell_i] = self.cell_island
        return LayerGrids(height, island, self.origin.copy(), self.cell_size)

    def _points(self, p, what: str) -> tuple[np.ndarray, bool]:
        p = _numbers(p, what, "points")
        single = p.shape == (3,)
        if not single and (p.ndim != 2 or p.shape[1] != 3):
            raise NavMeshError(f"{what}: points must have shape (3,) or (n, 3), got {p.shape}")
        p = np.atleast_2d(p)
        if not np.isfinite(p).all():
            raise NavMeshError(f"{what}: points must be finite, got {p[~np.isfinite(p).all(axis=1)][0]}")
        return p, single

    def locate(self, p) -> np.ndarray:
        """(n,) int64 cell containing each point (floor within ``settings.z_tolerance``), -1 if none."""
        p, single = self._points(p, "locate")
        ny, nx = self.shape
        if single:  # the same arithmetic, without array overhead
            x, y, z = (float(c) for c in p[0])
            i, j = floor((x - self.origin[0]) / self.cell_size), floor((y - self.origin[1]) / self.cell_size)
            cell, gap = -1, np.inf
            if 0 <= i < nx and 0 <= j < ny:
                for c in self.cell_index[:, j, i].tolist():
                    g = abs(self.cell_z[c] - z) if c >= 0 else np.inf
                    if g <= self.settings.z_tolerance and g < gap:
                        cell, gap = c, g
            return np.int64(cell)
        i, j = self.world_to_cell(p).T
        inside = (i >= 0) & (i < nx) & (j >= 0) & (j < ny)
        cand = self.cell_index[:, np.clip(j, 0, ny - 1), np.clip(i, 0, nx - 1)].astype(np.int64)
        gap = np.abs(self._finder.padded_z[cand] - p[:, 2])
        gap = np.where(np.isnan(gap) | (gap > self.settings.z_tolerance), np.inf, gap)
        best = np.argmin(gap, axis=0)
        cell = np.where(inside & np.isfinite(gap.min(axis=0)), cand[best, np.arange(len(p))], -1)
        return cell[0] if single else cell

    # --------------------------------------------------------------- queries
    def is_navigable(self, p):
        """bool or (n,) bool: ``p`` lies in a navigable cell whose floor is within ``z_tolerance`` of its z."""
        cell = self.locate(p)
        return bool(cell >= 0) if np.ndim(cell) == 0 else cell >= 0

    def island_of(self, p):
        """int or (n,) int64: island id of ``p``, -1 where not navigable."""
        cell = self.locate(p)
        island = np.append(self.cell_island, -1)[cell]
        return int(island) if np.ndim(cell) == 0 else island

    def snap(self, p, radius: float = 2.0) -> np.ndarray:
        """Nearest navigable point on the floor, (3,) or (n, 3) float64.

        A navigable point keeps its (x, y) and gets the floor's z. Otherwise the
        nearest cell center (3-D distance) within ``radius`` meters is found and
        ``p`` is clamped into that cell's square.

        Raises
        ------
        NavMeshError
            When no navigable cell center lies within ``radius`` of a point.
        """
        p, single = self._points(p, "snap")
        if (
            isinstance(radius, bool)
            or not isinstance(radius, (int, float, np.integer, np.floating))
            or not (np.isfinite(radius) and radius > 0)
        ):
            raise NavMeshError(f"snap: radius must be a positive number of meters, got {radius!r}")
        cell = self.locate(p)
        if self._kdtree is None:
            from scipy.spatial import cKDTree

            centers = self.origin + (np.stack([self.cell_i, self.cell_j], axis=1) + 0.5) * self.cell_size
            self._kdtree = cKDTree(np.concatenate([centers, self.cell_z[:, None]], axis=1))
        missing = cell < 0
        if missing.any():
            dist, near = self._kdtree.query(p[missing], distance_upper_bound=radius)
            if np.isinf(dist).any():
                bad = p[missing][np.isinf(dist)][0]
                raise NavMeshError(
                    f"snap: no navigable point within {radius:g} m of {bad.tolist()} in navmesh of {self.scene_name!r}"
                )
            cell[missing] = near
        lo = self.origin + np.stack([self.cell_i[cell], self.cell_j[cell]], axis=1) * self.cell_size
        xy = np.clip(p[:, :2], lo + 1e-9 * self.cell_size, lo + (1 - 1e-9) * self.cell_size)
        out = np.concatenate([xy, self.cell_z[cell][:, None]], axis=1)
        return out[0] if single else out

    def sample_navigable(self, rng: np.random.Generator, island: int | None = None) -> np.ndarray:
        """(3,) float64 point drawn uniformly over the navigable (horizontal) area, on the floor.

        Deterministic for a given ``rng`` state; ``island`` restricts to one island.
        """
        if not isinstance(rng, np.random.Generator):
            raise NavMeshError(f"sample_navigable: rng must be a numpy.random.Generator, got {type(rng).__name__}")
        if island is None:
            cell = int(rng.integers(len(self.cell_z)))
        else:
            cells = self._cells_of_island(island)
            cell = int(cells[rng.integers(len(cells))])
        offset = rng.random(2)
        xy = self.origin + (np.array([self.cell_i[cell], self.cell_j[cell]]) + offset) * self.cell_size
        return np.array([xy[0], xy[1], self.cell_z[cell]])

    def geodesic_distance(self, a, b) -> float:
        """Length of the shortest path from ``a`` to ``b`` on the navmesh, meters (3-D).

        Like Habitat, the length of the string-pulled path (:meth:`shortest_path`),
        but measured along the floor: on flat floors the polyline's length, over
        hills and stairs including the climb (and the graph path it was pulled from
        when that is shorter, ``pathfinder.PathFinder.length``). Symmetric in ``a``
        and ``b``. inf when either point is not navigable or they lie on different
        islands. For many queries to one goal use :meth:`distance_field`.
        """
        a, b = self._one(a, "geodesic_distance"), self._one(b, "geodesic_distance")
        ca, cb = int(self.locate(a)), int(self.locate(b))
        if ca < 0 or cb < 0 or self.cell_island[ca] != self.cell_island[cb]:
            return float("inf")
        return self._finder.length(
            (a[:2] - self.origin) / self.cell_size, ca, (b[:2] - self.origin) / self.cell_size, cb
        )

    def shortest_path(self, a, b) -> np.ndarray:
        """(k, 3) float64 string-pulled path from ``a`` to ``b`` (both projected onto the floor).

        Inner vertices are the bends round obstacles (cell corners or centers, see
        ``scenekit.navmesh.pathfinder``); every segment is verified to stay on navigable
        cells. ``shortest_path(b, a)`` is this path reversed.

        Raises
        ------
        NavMeshError
            When a point is not navigable (use :meth:`snap`) or they lie on different islands.
        """
        a, b = self._one(a, "shortest_path"), self._one(b, "shortest_path")
        ca, cb = int(self.locate(a)), int(self.locate(b))
        for name, point, cell in (("start", a, ca), ("goal", b, cb)):
            if cell < 0:
                raise NavMeshError(
                    f"shortest_path: {name} {point.tolist()} is not navigable in {self.scene_name!r} (snap it first)"
                )
        if self.cell_island[ca] != self.cell_island[cb]:
            raise NavMeshError(
                f"shortest_path: no path from {a.tolist()} (island {self.cell_island[ca]}) "
                f"to {b.tolist()} (island {self.cell_island[cb]}): different islands"
            )
        return self._path(a, ca, b, cb)

    def distance_field(self, goal) -> DistanceField:
        """Geodesic distance to ``goal`` over its island, for cheap per-step lookups.

        Dijkstra on the coarse graph from the goal point, interpolated to the cells
        (``scenekit.navmesh.pathfinder``; within 2 % of the true geodesic in the tests' layouts).

        Raises
        ------
        NavMeshError
            When ``goal`` is not navigable.
        """
        goal = self._one(goal, "distance_field")
        cell = int(self.locate(goal))
        if cell < 0:
            raise NavMeshError(f"distance_field: goal {goal.tolist()} is not navigable in {self.scene_name!r}")
        values = self._finder.field((goal[:2] - self.origin) / self.cell_size, cell)
        return DistanceField(
            np.array([goal[0], goal[1], self.cell_z[cell]]),
            values,
            self.cell_index,
            self._finder.padded_links,
            self._finder.padded_z,
            self.origin,
            self.cell_size,
            self.settings.z_tolerance,
        )

    # ----------------------------------------------------------------- files
    def save(self, path) -> tuple[Path, Path]:
        """Write ``BASE.navmesh.npz`` and ``BASE.navmesh.json`` for ``path`` = ``BASE`` or ``BASE.navmesh``.

        Returns the two paths written.
        """
        npz, meta = _file_pair(path, "save")
        npz.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            npz,
            cell_i=self.cell_i.astype(np.int32),
            cell_j=self.cell_j.astype(np.int32),
            cell_z=self.cell_z,
            links=self.links.astype(np.int32),
            cell_island=self.cell_island.astype(np.int32),
        )
        info = {
            "version": FORMAT_VERSION,
            "scene_name": self.scene_name,
            "source_hash": self.source_hash,
            "origin": self.origin.tolist(),
            "shape": list(self.shape),
            "settings": self.settings.to_dict(),
            "stats": self.stats,
        }
        meta.write_text(json.dumps(info, indent=2))
        return npz, meta

    @classmethod
    def load(cls, path, scene=None) -> "NavMesh":
        """Read a navmesh written by :meth:`save`.

        Parameters
        ----------
        path : str or Path
            ``BASE`` or ``BASE.navmesh`` (as given to ``save``).
        scene : Scene or str or None
            The scene (or its source hash) the navmesh must have been built from.

        Raises
        ------
        NavMeshError
            A missing or corrupt file, an unknown version, or a stale navmesh (hash differs).
        """
        npz, meta = _file_pair(path, "load")
        for f in (meta, npz):
            if not f.is_file():
                raise NavMeshError(f"{f}: no such navmesh file")
        try:
            info = json.loads(meta.read_text())
            version = info["version"]
        except (ValueError, KeyError, TypeError) as exc:
            raise NavMeshError(f"{meta}: corrupt navmesh metadata ({type(exc).__name__}: {exc})") from None
        if version != FORMAT_VERSION:
            raise NavMeshError(f"{meta}: navmesh format version {version!r}, this code reads {FORMAT_VERSION}")
        if scene is not None:
            expected = scene if isinstance(scene, str) else getattr(scene, "source_hash", None)
            if not isinstance(expected, str):
                raise NavMeshError(f"{meta}: scene must be a Scene or a source hash string, got {type(scene).__name__}")
            if expected != info.get("source_hash"):
                raise NavMeshError(
                    f"{meta} is stale: built from {info.get('source_hash')} but source is "
                    f"{expected}; rebuild it with build_navmesh"
                )
        try:
            with np.load(npz) as data:
                arrays = {k: data[k] for k in ("cell_i", "cell_j", "cell_z", "links", "cell_island")}
            mesh = cls(
                origin=info["origin"],
                shape=info["shape"],
                settings=NavMeshSettings.from_dict(info["settings"]),
                scene_name=info["scene_name"],
                source_hash=info["source_hash"],
                stats=info["stats"],
                **arrays,
            )
        except Exception as exc:  # zip, pickle, shape and key errors of a damaged file
            raise NavMeshError(f"{npz}: corrupt navmesh arrays ({type(exc).__name__}: {exc})") from None
        return mesh

    # ------------------------------------------------------------- internals
    @property
    def graph(self) -> scipy.sparse.csr_matrix:
        """Stencil graph of the cells (``geodesic.stencil_graph``), built on first use.

        Queries run on ``pathfinder.CoarseGraph`` and use this graph only for islands
        that one does not cover."""
        return self._finder.graph

    def _one(self, p, what: str) -> np.ndarray:
        p, single = self._points(p, what)
        if not single:
            raise NavMeshError(f"{what}: expects one point of shape (3,), got {p.shape}")
        return p[0]

    def _cells_of_island(self, island: int) -> np.ndarray:
        if not (isinstance(island, (int, np.integer)) and 0 <= island < len(self.islands)):
            raise NavMeshError(f"island must be an int in 0..{len(self.islands) - 1}, got {island!r}")
        if self._island_cells is None:
            order = np.argsort(self.cell_island, kind="stable")
            bounds = np.searchsorted(self.cell_island[order], np.arange(len(self.islands) + 1))
            self._island_cells = (order, bounds)
        order, bounds = self._island_cells
        return order[bounds[island] : bounds[island + 1]]

    def _path(self, a: np.ndarray, ca: int, b: np.ndarray, cb: int) -> np.ndarray:
        uv, cells = self._finder.path(
            (a[:2] - self.origin) / self.cell_size, ca, (b[:2] - self.origin) / self.cell_size, cb
        )
        return np.concatenate([self.origin + uv * self.cell_size, self.cell_z[cells][:, None]], axis=1)

    def _island_table(self) -> list[Island]:
        count = np.bincount(self.cell_island)
        u, v = self.cell_i + 0.5, self.cell_j + 0.5
        cu = np.bincount(self.cell_island, weights=u) / count
        cv = np.bincount(self.cell_island, weights=v) / count
        zmean = np.bincount(self.cell_island, weights=self.cell_z) / count
        r = np.hypot(u - cu[self.cell_island], v - cv[self.cell_island]) * self.cell_size
        radius = np.zeros(len(count))
        np.maximum.at(radius, self.cell_island, r)
        return [
            Island(int(k), float(count[k] * self.cell_size**2), float(radius[k]), int(count[k]), float(zmean[k]))
            for k in range(len(count))
        ]


def _numbers(value, what: str, name: str, unit: str = "meters") -> np.ndarray:
    """``value`` as a float64 array, or a NavMeshError naming the call and the argument."""
    return check_numbers(what, name, value, f"numbers ({unit})", NavMeshError).astype(np.float64)


def _indices(value, what: str, name: str) -> np.ndarray:
    """``value`` as an int64 array of whole numbers; floats with a fraction are refused, not truncated."""
    array = _numbers(value, what, name, "integer indices")
    if not (np.isfinite(array).all() and (array == np.round(array)).all()):
        raise NavMeshError(f"{what}: {name} must be integers, got {np.asarray(value).tolist()!r:.80}")
    return array.astype(np.int64)


def _file_pair(path, what: str = "navmesh") -> tuple[Path, Path]:
    """(npz, json) paths for ``BASE`` or ``BASE.navmesh`` (also accepts the .npz/.json names)."""
    if not isinstance(path, (str, Path)) or not str(path):
        raise NavMeshError(f"NavMesh.{what}: path must be a non-empty str or pathlib.Path, got {path!r}")
    path = Path(path)
    name = path.name
    for suffix in (".navmesh.npz", ".navmesh.json", ".navmesh"):
        if name.endswith(suffix):
            name = name[: -len(suffix)]
            break
    base = path.with_name(name + ".navmesh")
    return base.with_name(base.name + ".npz"), base.with_name(base.name + ".json")
