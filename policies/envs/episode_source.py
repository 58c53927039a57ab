"""Where a NavEnv's episodes come from: the scenes of one environment process and their PointNav episodes.

Scenes are mesh files (any format ``scenekit.load_scene`` reads). Each scene is loaded once and
kept with its navmesh (``scenekit.navmesh.cache.ensure_navmesh``: cached on disk, rebuilt when stale),
its depth source and its collision proxies (one per island, built on first use) in an LRU cache of
``cache_size`` scenes, so switching back to a recent scene costs nothing.

Episodes
--------
- From a Habitat PointNav ``.json.gz`` (``scenekit.episodes.load_episodes``): each episode's
  ``scene_id`` is matched to a configured scene by its name (the file name up to the first dot,
  ``data/gibson/Adrian.glb`` -> ``Adrian``). When a scene is loaded, all its episodes are
  validated (``validate_episodes``: start and goal navigable, same island, a stored geodesic distance
  -- SPL's shortest path -- matching the navmesh's), so a goal on another island or a wrong geodesic
  fails at once with one :class:`~scenekit.episodes.EpisodeError` naming the file and every bad
  episode with its problem.
- Or sampled on the fly with Habitat's rules (``scenekit.episodes.generate_episodes``), from a
  generator derived from (seed, scene id, episode index) (:func:`scenekit.seeding.episode_stream_rng`).

Which scene, which episode (:meth:`EpisodeSource.select`)
---------------------------------------------------------
The scene follows a schedule over the env's resets (``counter``, independent of reset seeds):
``episodes_per_scene`` consecutive episodes per scene, scenes in config order
(``scene_order="sequential"``) or in a fresh permutation per cycle drawn from the config seed
(``"shuffle"``). Within the scene, the episode is drawn from :func:`scenekit.seeding.episode_stream_rng` ``(seed, scene,
index)``: a file episode picked uniformly (``episode_order="random"``), or a generated one.
``episode_order="sequential"`` instead walks the file's episodes in order (evaluation), the scene
following the episode.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from scenekit.episodes import (
    EpisodeError,
    EpisodeSettings,
    PointNavEpisode,
    generate_episodes,
    load_episodes,
    validate_episode,
    validate_episodes,
)
from scenekit.navmesh import NavMeshSettings, build_navmesh
from scenekit.navmesh.cache import ensure_navmesh, scene_name
from scenekit.scene import load_scene
from scenekit.seeding import episode_stream_rng, scene_schedule_rng

__all__ = ["SCENE_ORDERS", "EPISODE_ORDERS", "SceneAssets", "EpisodeSource"]

SCENE_ORDERS = ("shuffle", "sequential")
EPISODE_ORDERS = ("random", "sequential")


@dataclass(eq=False)
class SceneAssets:
    """One loaded scene and what the environment needs of it.

    Attributes
    ----------
    scene_id : str
        The scene's name (``apt_000``).
    path : Path
        The mesh file.
    scene : scenekit.Scene
    navmesh : scenekit.navmesh.NavMesh
    depth : scenekit.render.depth.DepthSource
    episodes : list of PointNavEpisode
        This scene's episodes of the episodes file, validated ([] when sampled on the fly).
    """

    scene_id: str
    path: Path
    scene: object
    navmesh: object
    depth: object
    episodes: list = field(default_factory=list)
    proxies: dict = field(default_factory=dict)

    def proxy(self, island: int, subdivision: int = 2):
        """The collision proxy of ``island`` (``proxy.build_collision_proxy``; built on first use, then kept)."""
        from policies.envs.proxy import build_collision_proxy

        key = (int(island), int(subdivision))
        proxy = self.proxies.get(key)
        if proxy is None:
            proxy = self.proxies[key] = build_collision_proxy(self.scene, self.navmesh, island, subdivision)
        return proxy


class EpisodeSource:
    """The scenes and episodes of one environment (module docstring).

    Parameters
    ----------
    scenes : sequence of str or Path
        Mesh files; may be empty when ``episodes`` names the scenes (resolved under ``scene_dir``,
        then next to the episodes file).
    episodes : str or Path or None
        A Habitat PointNav ``.json.gz``; None samples episodes on the fly.
    make_depth : callable ``make_depth(scene) -> DepthSource``
    navmesh_settings : NavMeshSettings
    navmesh_dir : str or Path or None
        Navmesh cache folder; None = next to each mesh (built in memory when that folder is read-only).
    episode_settings : EpisodeSettings
        Generator rules for on-the-fly episodes.
    scene_order, episode_order : one of SCENE_ORDERS / EPISODE_ORDERS
    episodes_per_scene : int >= 1
    cache_size : int >= 1, scenes kept loaded.
    seed : int, the scene schedule's seed.
    scene_dir : str or Path or None
    up, scale : passed to ``load_scene``.

    Raises
    ------
    EpisodeError
        An unreadable episodes file, an episode whose scene is not configured (the configured
        ones are listed), a scene file that cannot be found.
    """

    def __init__(
        self,
        scenes: Sequence,
        episodes,
        make_depth: Callable,
        navmesh_settings: NavMeshSettings,
        navmesh_dir,
        episode_settings: EpisodeSettings,
        scene_order: str,
        episode_order: str,
        episodes_per_scene: int,
        cache_size: int,
        seed: int,
        scene_dir=None,
        up: str = "auto",
        scale: float | None = None,
    ):
        self._make_depth = make_depth
        self._navmesh_settings = navmesh_settings
        self._navmesh_dir = None if navmesh_dir is None else Path(navmesh_dir)
        self._episode_settings = episode_settings
        self._scene_order, self._episode_order = scene_order, episode_order
        self._per_scene, self._cache_size, self._seed = int(episodes_per_scene), int(cache_size), int(seed)
        self._up, self._scale = up, scale
        self.episodes_file = None if episodes is None else Path(episodes)
        self.file_episodes: list[PointNavEpisode] = [] if episodes is None else load_episodes(episodes)
        if self.episodes_file is not None and not self.file_episodes:
            raise EpisodeError(f"{self.episodes_file}: the file holds no episodes")
        paths = [Path(p) for p in scenes]
        if not paths:
            if self.episodes_file is None:
                raise EpisodeError("no scenes: give scene files, or an episodes file whose scene_ids name them")
            paths = self._resolve_scenes(scene_dir)
        self.paths: dict[str, Path] = {}
        for p in paths:
            name = scene_name(p)
            if name in self.paths and self.paths[name] != p:
                raise EpisodeError(f"two scenes are called {name!r}: {self.paths[name]} and {p}")
            self.paths[name] = p
        self.scene_ids = tuple(self.paths)
        self._by_scene: dict[str, list[int]] = {name: [] for name in self.scene_ids}
        for k, ep in enumerate(self.file_episodes):
            name = scene_name(ep.scene_id)
            if name not in self._by_scene:
                raise EpisodeError(
                    f"{self.episodes_file}: episode {ep.episode_id} is in scene {ep.scene_id!r}, "
                    f"which is not among the configured scenes ({', '.join(self.scene_ids)})"
                )
            self._by_scene[name].append(k)
        if self.file_episodes and self._episode_order == "random":
            self._scheduled = tuple(n for n in self.scene_ids if self._by_scene[n])
        else:
            self._scheduled = self.scene_ids
        self._cache: OrderedDict[str, SceneAssets] = OrderedDict()

    # ----------------------------------------------------------------- scenes
    def _resolve_scenes(self, scene_dir) -> list[Path]:
        found = []
        for scene_id in dict.fromkeys(ep.scene_id for ep in self.file_episodes):
            tries = [Path(scene_id)] if Path(scene_id).is_absolute() else []
            for root in ([Path(scene_dir)] if scene_dir is not None else []) + [self.episodes_file.parent]:
                tries += [root / scene_id, root / Path(scene_id).name]
            hit = next((t for t in tries if t.is_file()), None)
            if hit is None:
                raise EpisodeError(
                    f"{self.episodes_file}: scene {scene_id!r} not found (tried "
                    f"{', '.join(map(str, tries))}); set scene_dir or list the scenes"
                )
            found.append(hit)
        return found

    def assets(self, scene_id: str) -> SceneAssets:
        """The loaded scene ``scene_id`` (one of :attr:`scene_ids`), from the cache or loaded now."""
        entry = self._cache.get(scene_id)
        if entry is None:
            if scene_id not in self.paths:
                raise EpisodeError(f"unknown scene {scene_id!r}; configured: {', '.join(self.scene_ids)}")
            entry = self._load(scene_id)
            self._cache[scene_id] = entry
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        self._cache.move_to_end(scene_id)
        return entry

    def loaded(self) -> list[SceneAssets]:
        """The scenes in the cache, least recently used first."""
        return list(self._cache.values())

    def _load(self, scene_id: str) -> SceneAssets:
        path = self.paths[scene_id]
        try:
            scene, navmesh = ensure_navmesh(path, self._navmesh_settings, self._navmesh_dir, self._up, self._scale)
        except OSError as exc:  # a read-only scene folder: keep the navmesh in memory
            warnings.warn(
                f"{path}: cannot store its navmesh ({exc}); building it in memory (set navmesh_dir)", stacklevel=3
            )
            scene = load_scene(path, up=self._up, scale=self._scale)
            navmesh = build_navmesh(scene, self._navmesh_settings)
        episodes = [self.file_episodes[k] for k in self._by_scene[scene_id]]
        self._validate(episodes, navmesh)
        return SceneAssets(scene_id, path, scene, navmesh, self._make_depth(scene), episodes)

    def _validate(self, episodes: list[PointNavEpisode], navmesh) -> None:
        """Every episode of the scene on its navmesh (``validate_episodes``: scene, navigable start and
        goal on one island, the stored geodesic SPL uses); one EpisodeError naming the file and the bad ones."""
        if episodes:
            validate_episodes(episodes, navmesh, label=f"{self.episodes_file}: ")

    # ----------------------------------------------------------------- episodes
    @property
    def episode_count(self) -> int:
        """Episodes in the episodes file (0 when sampled on the fly)."""
        return len(self.file_episodes)

    def scheduled_scene(self, counter: int) -> str:
        """The scene of the env's ``counter``-th reset under the scene schedule."""
        n = len(self._scheduled)
        cycle, position = divmod(int(counter) // self._per_scene, n)
        if self._scene_order == "shuffle":
            rng = scene_schedule_rng(self._seed, cycle)
            position = int(rng.permutation(n)[position])
        return self._scheduled[position]

    def select(self, counter: int, seed: int, index: int) -> tuple[SceneAssets, PointNavEpisode]:
        """The scene and episode of reset number ``counter``, episode ``index`` under reset seed ``seed``."""
        if self.file_episodes and self._episode_order == "sequential":
            return self.by_index(int(counter) % len(self.file_episodes))
        assets = self.assets(self.scheduled_scene(counter))
        rng = episode_stream_rng(seed, assets.scene_id, index)
        if assets.episodes:
            return assets, assets.episodes[int(rng.integers(len(assets.episodes)))]
        found = generate_episodes(assets.navmesh, assets.path.name, 1, rng, self._episode_settings)
        return assets, dataclasses.replace(found[0], episode_id=f"s{seed}-{index}")

    def by_index(self, k: int) -> tuple[SceneAssets, PointNavEpisode]:
        """Episode ``k`` of the episodes file (in file order) and its scene."""
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 0 <= k < len(self.file_episodes):
            raise EpisodeError(
                f"episode_index must be an int in 0..{len(self.file_episodes) - 1} "
                f"({self.episodes_file or 'no episodes file'}), got {k!r}"
            )
        episode = self.file_episodes[int(k)]
        return self.assets(scene_name(episode.scene_id)), episode

    def by_episode(self, episode: PointNavEpisode) -> tuple[SceneAssets, PointNavEpisode]:
        """A given episode (its scene must be configured), validated on its scene's navmesh."""
        if not isinstance(episode, PointNavEpisode):
            raise EpisodeError(f"options['episode'] must be a PointNavEpisode, got {type(episode).__name__}")
        assets = self.assets(scene_name(episode.scene_id))
        validate_episode(episode, assets.navmesh, label="options['episode']: ")
        return assets, episode
