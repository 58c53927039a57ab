"""scenekit: mesh scenes -> navmeshes, geodesics, depth images and PointNav episodes.

World frame everywhere: right-handed, z up, meters. The core (ingestion, navmesh,
geodesics, episodes, procedural scenes) needs numpy, scipy and trimesh only; the
depth sensor (:mod:`scenekit.render`) additionally needs open3d (the ``render`` extra)
and is imported on first use.

Layout: :mod:`scenekit.scene` (meshes), :mod:`scenekit.orientation` (up axis and unit of a mesh
file), :mod:`scenekit.navmesh` (navmesh, geodesics, paths, cache), :mod:`scenekit.render` (depth
sensor, actors), :mod:`scenekit.procgen` (procedural apartments, dataset cards),
:mod:`scenekit.episodes` (PointNav json.gz), :mod:`scenekit.robot`, :mod:`scenekit.seeding`,
:mod:`scenekit.settings`, :mod:`scenekit.topdown`, :mod:`scenekit.cli`.
"""

from scenekit.episodes import (
    EpisodeError,
    EpisodeSettings,
    PointNavEpisode,
    generate_episodes,
    load_episodes,
    save_episodes,
)
from scenekit.lazy import lazy_exports
from scenekit.navmesh import NavMesh, NavMeshError, NavMeshSettings, build_navmesh
from scenekit.procgen import DatasetCardError, FloorPlanError, ProcgenError
from scenekit.robot import LOCOBOT, RobotError, RobotSpec
from scenekit.scene import Scene, SceneError, load_scene

__all__ = [
    "Scene",
    "SceneError",
    "load_scene",
    "NavMesh",
    "NavMeshError",
    "NavMeshSettings",
    "build_navmesh",
    "EpisodeError",
    "EpisodeSettings",
    "PointNavEpisode",
    "generate_episodes",
    "load_episodes",
    "save_episodes",
    "LOCOBOT",
    "RobotError",
    "RobotSpec",
    "ProcgenError",
    "FloorPlanError",
    "DatasetCardError",
    "DepthSensor",
    "DepthSensorSettings",
    "DepthSensorError",
    "DepthSource",
    "ActorSet",
]

_LAZY = {
    "DepthSensor": "scenekit.render.depth",
    "DepthSensorSettings": "scenekit.render.depth",
    "DepthSource": "scenekit.render.depth",
    "DepthSensorError": "scenekit.render.depth",
    "ActorSet": "scenekit.render.actors",
}

__getattr__ = lazy_exports(__name__, _LAZY)
