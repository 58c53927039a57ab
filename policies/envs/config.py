"""NavEnvConfig: everything a :class:`~policies.envs.nav_env.NavEnv` is built from (picklable, YAML-loadable)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import NamedTuple

from crowd.orca import PEDESTRIAN_MODELS, OrcaSettings
from crowd.pedestrians import CrowdSettings
from policies.config import INT_RANGES
from policies.envs.challenge import CAMERAS
from policies.envs.dynamic_robot import SIMS, DynamicRobotSettings
from policies.envs.episode_source import EPISODE_ORDERS, SCENE_ORDERS
from policies.envs.interactive import InteractiveSettings
from policies.envs.tasks import TASKS, TaskSettings
from policies.envs.world import WorldSettings
from scenekit.episodes import EpisodeSettings
from scenekit.navmesh import NavMeshSettings
from scenekit.render.depth import DepthSensorSettings
from scenekit.robot import LOCOBOT, RobotSpec
from scenekit.seeding import env_shard_seed
from scenekit.settings import check_int, check_real, checked_keys

__all__ = ["NavEnvError", "NavEnvConfig", "Box", "DEPTH_SOURCES"]

DEPTH_SOURCES = ("raycast", "pybullet")


class NavEnvError(ValueError):
    """A bad NavEnv config or call, or a broken observation; the message names the value / scene / episode."""


class Box(NamedTuple):
    """An observation or action space: array shape, dtype and per-element bounds."""

    shape: tuple
    dtype: type
    low: tuple
    high: tuple


_NESTED = {
    "depth": DepthSensorSettings,
    "robot": RobotSpec,
    "navmesh": NavMeshSettings,
    "episode_settings": EpisodeSettings,
    "task_settings": TaskSettings,
    "crowd": CrowdSettings,
    "world": WorldSettings,
    "interactive": InteractiveSettings,
    "dynamic": DynamicRobotSettings,
    "orca": OrcaSettings,
}


@dataclass(frozen=True)
class NavEnvConfig:
    """Everything a :class:`~policies.envs.nav_env.NavEnv` is built from (picklable; ``from_dict`` /
    ``to_dict`` for YAML).

    Attributes
    ----------
    scenes : tuple of str
        Mesh files of this environment's scenes (``episode_source.card_scenes`` gives a dataset
        card's); may be empty when ``episodes`` names them.
    episodes : str or None
        A Habitat PointNav ``.json.gz``; None samples episodes on the fly (Habitat's rules).
    scene_dir : str or None
        Where the episodes' ``scene_id`` paths are resolved when ``scenes`` is empty.
    task : str
        One of ``policies.envs.tasks.TASKS``: "pointnav", "socialnav" or "interactivenav" (movable
        objects along the shortest path, ``interactive``).
    pedestrians : int or None
        Pedestrians per episode, 0..100 (``policies.config.INT_RANGES["pedestrians"]``, the one limit the
        command line and the augment specs check too); None = the task's default (pointnav 0, socialnav 3).
        Dynamic obstacle augmentation: e.g. 6 in training. ``NavEnv.set_pedestrian_count`` changes it.
    seed : int
        Seed of the first reset without a seed and of the scene schedule, >= 0.
    depth : DepthSensorSettings
        Camera (default 128 x 128, 90 deg, level, 0-10 m, ``num_threads=1`` for a worker process).
    depth_source : str
        "raycast" (scenekit's open3d DepthSensor) or "pybullet" (``getCameraImage``, for comparison).
    robot : RobotSpec
        The agent: body radius / height, speed limits (m/s and rad/s at action 1), mass, camera
        mount; default the LoCoBot (``scenekit.robot.LOCOBOT``). ``navmesh`` must agree with its body
        (``NavMeshSettings.for_robot``); ``depth`` takes its camera mount by default
        (``DepthSensorSettings.for_robot``) and may move the camera for experiments.
    navmesh : NavMeshSettings
        Navmesh build settings; agent_radius / agent_height must be the robot's.
    navmesh_dir : str or None
        Navmesh cache folder; None = next to each mesh.
    episode_settings : EpisodeSettings
        Rules for on-the-fly episodes.
    task_settings : TaskSettings
        Reward weights, success radius, 500-step limit, PSC radius.
    crowd : CrowdSettings
        Pedestrian placement and shape.
    world : WorldSettings
        Collision resolution (skin, iterations, tolerance).
    interactive : InteractiveSettings
        InteractiveNav's objects: spacing and jitter along the path, catalog, physics substeps,
        friction, sleeping (used only by ``task="interactivenav"``).
    step_seconds : float
        Control period, s, (0, 1]; 0.1 (10 Hz).
    stop_threshold : float
        Both |action| below this fraction of their maxima = stop, [0, 1); 0.1.
    egomotion_noise : float
        Relative std of the odometry increments (forward, sideways, turn), [0, 1]; 0 (exact).
    scene_order : str
        "shuffle" or "sequential" (episode_source).
    episode_order : str
        "random" or "sequential" (file episodes in order, for evaluation).
    episodes_per_scene : int
        Resets before switching to the next scene, >= 1; 50.
    scene_cache_size : int
        Scenes kept loaded, >= 1; 4.
    scene_up : str
        "auto", "y" or "z" (``load_scene``).
    scene_scale : float or None
        File units to meters; None detects.
    sim : str
        The motion model: "kinematic" (Habitat-like sliding, :mod:`policies.envs.world`; the
        training default) or "dynamic" (the iGibson-like wheeled robot, :mod:`policies.envs.dynamic_world`).
    dynamic : DynamicRobotSettings
        The dynamic robot's body, motors and physics rate (used only by ``sim="dynamic"``).
    camera : str
        "config" (``depth``) or "challenge" (the iGibson 2021 camera resized to ``depth``'s size,
        :mod:`policies.envs.challenge`).
    depth_noise : float
        Fraction of the challenge camera's pixels dropped per frame, [0, 1]; 0 (``camera="challenge"`` only).
    pedestrian_model : str
        "paper" (back-and-forth walkers, :class:`crowd.Crowd`; the training augmentation) or "orca"
        (:class:`crowd.orca.OrcaCrowd`, needs pyrvo).
    orca : OrcaSettings
        ORCA pedestrians (``pedestrian_model="orca"``).
    """

    scenes: tuple = ()
    episodes: str | None = None
    scene_dir: str | None = None
    task: str = "pointnav"
    pedestrians: int | None = None
    seed: int = 0
    depth: DepthSensorSettings = DepthSensorSettings(num_threads=1)
    depth_source: str = "raycast"
    robot: RobotSpec = LOCOBOT
    navmesh: NavMeshSettings = NavMeshSettings()
    navmesh_dir: str | None = None
    episode_settings: EpisodeSettings = EpisodeSettings()
    task_settings: TaskSettings = TaskSettings()
    crowd: CrowdSettings = CrowdSettings()
    world: WorldSettings = WorldSettings()
    interactive: InteractiveSettings = InteractiveSettings()
    step_seconds: float = 0.1
    stop_threshold: float = 0.1
    egomotion_noise: float = 0.0
    scene_order: str = "shuffle"
    episode_order: str = "random"
    episodes_per_scene: int = 50
    scene_cache_size: int = 4
    scene_up: str = "auto"
    scene_scale: float | None = None
    sim: str = "kinematic"
    dynamic: DynamicRobotSettings = DynamicRobotSettings()
    camera: str = "config"
    depth_noise: float = 0.0
    pedestrian_model: str = "paper"
    orca: OrcaSettings = OrcaSettings()

    def __post_init__(self):
        if isinstance(self.scenes, (str, bytes)) or not all(isinstance(p, str) for p in tuple(self.scenes)):
            raise NavEnvError(f"NavEnvConfig.scenes must be a sequence of mesh paths (str), got {self.scenes!r}")
        object.__setattr__(self, "scenes", tuple(self.scenes))
        for name in ("episodes", "scene_dir", "navmesh_dir"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, str(value))
        for name, choices in (
            ("task", tuple(TASKS)),
            ("depth_source", DEPTH_SOURCES),
            ("scene_order", SCENE_ORDERS),
            ("episode_order", EPISODE_ORDERS),
            ("scene_up", ("auto", "y", "z")),
            ("sim", SIMS),
            ("camera", CAMERAS),
            ("pedestrian_model", PEDESTRIAN_MODELS),
        ):
            if getattr(self, name) not in choices:
                raise NavEnvError(
                    f"NavEnvConfig.{name} must be one of {', '.join(choices)}; got {getattr(self, name)!r}"
                )
        for name, kind in _NESTED.items():
            if not isinstance(getattr(self, name), kind):
                raise NavEnvError(
                    f"NavEnvConfig.{name} must be {kind.__name__}, got {type(getattr(self, name)).__name__}"
                )
        robot, navmesh = self.robot, self.navmesh
        if (navmesh.agent_radius, navmesh.agent_height) != (robot.radius, robot.height):
            raise NavEnvError(
                f"NavEnvConfig.navmesh: agent_radius / agent_height {navmesh.agent_radius:g} / "
                f"{navmesh.agent_height:g} m differ from the robot's {robot.radius:g} / {robot.height:g} m "
                "(use NavMeshSettings.for_robot(robot))"
            )
        if self.pedestrians is not None:
            _integer("pedestrians", self.pedestrians, *INT_RANGES["pedestrians"])
        _integer("seed", self.seed, 0, 2**64 - 1)
        _integer("episodes_per_scene", self.episodes_per_scene, 1, 10**9)
        _integer("scene_cache_size", self.scene_cache_size, 1, 10**4)
        for name, low, high, low_open in (
            ("step_seconds", 0, 1, True),
            ("egomotion_noise", 0, 1, False),
            ("depth_noise", 0, 1, False),
        ):
            _real(name, getattr(self, name), low, high, low_open)
        check_real("NavEnvConfig", "stop_threshold", self.stop_threshold, 0, 1, NavEnvError, high_open=True)
        if self.scene_scale is not None:
            _real("scene_scale", self.scene_scale, 0, 1e6, True)

    @classmethod
    def from_dict(cls, values: dict) -> "NavEnvConfig":
        """A config from a mapping (YAML); nested sections are mappings; unknown keys raise, listing the valid ones."""
        values = checked_keys(values, cls, NavEnvError)
        for name, kind in _NESTED.items():
            if isinstance(values.get(name), dict):
                section = values[name]
                if kind is DepthSensorSettings and "num_threads" not in section:
                    section = {"num_threads": 1, **section}  # the env's default (a worker process)
                if kind is WorldSettings:  # no from_dict of its own
                    values[name] = kind(**checked_keys(section, kind, NavEnvError, f"NavEnvConfig.{name}"))
                else:
                    values[name] = kind.from_dict(section)
        if "scenes" in values:
            values["scenes"] = tuple(values["scenes"])
        return cls(**values)

    def to_dict(self) -> dict:
        """Plain-data dict (nested sections as dicts); ``from_dict(to_dict())`` round-trips."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}
        for name in _NESTED:
            out[name] = asdict(out[name])
        out["scenes"] = list(self.scenes)
        return out

    def shard(self, index: int, count: int) -> "NavEnvConfig":
        """The config of env ``index`` of ``count``: every count-th scene (all when fewer scenes than envs)
        and a seed of its own, so envs neither share scenes nor a scene schedule."""
        _integer("count", count, 1, 10**6)
        _integer("index", index, 0, count - 1)
        scenes = self.scenes[index::count] if len(self.scenes) >= count else self.scenes
        seed = env_shard_seed(self.seed, index)
        return replace(self, scenes=scenes, seed=seed)


def _integer(name, value, low, high) -> None:
    check_int("NavEnvConfig", name, value, low, high, NavEnvError)


def _real(name, value, low, high, low_open) -> None:
    check_real("NavEnvConfig", name, value, low, high, NavEnvError, low_open=low_open)
