"""scenekit.navmesh: navigable cells of a scene, their islands, geodesics, paths and the on-disk cache.

World frame: right-handed, z up, meters; query points lie on the floor. Modules:

- :mod:`~scenekit.navmesh.heightfield` - the voxel build stages (rasterize, walkable, link, erode, islands).
- :mod:`~scenekit.navmesh.mesh` - :class:`NavMesh`, :class:`NavMeshSettings`, :func:`build_navmesh`,
  :class:`NavMeshError` (build, queries, files).
- :mod:`~scenekit.navmesh.geodesic` - straight moves, line of sight, string pulling, :class:`DistanceField`.
- :mod:`~scenekit.navmesh.pathfinder` - :class:`PathFinder` (coarse graph, distance fields, shortest paths).
- :mod:`~scenekit.navmesh.cache` - folders of meshes -> navmeshes on disk (:func:`ensure_navmesh`, ...).
"""

from scenekit.navmesh.cache import BuildResult, build_navmeshes, ensure_navmesh, find_meshes, navmesh_base, scene_name
from scenekit.navmesh.geodesic import DistanceField
from scenekit.navmesh.mesh import (
    Island,
    LayerGrids,
    NavMesh,
    NavMeshError,
    NavMeshSettings,
    build_navmesh,
    drop_small_islands,
    label_islands,
)
from scenekit.navmesh.pathfinder import CoarseGraph, PathFinder

__all__ = [
    "NavMesh",
    "NavMeshError",
    "NavMeshSettings",
    "Island",
    "LayerGrids",
    "build_navmesh",
    "label_islands",
    "drop_small_islands",
    "DistanceField",
    "PathFinder",
    "CoarseGraph",
    "BuildResult",
    "build_navmeshes",
    "ensure_navmesh",
    "find_meshes",
    "navmesh_base",
    "scene_name",
]
