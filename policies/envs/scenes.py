"""Scenes for environments: the scenes of a split, their navmesh caches, evaluation episodes, env configs.

Stages, in the order ``policies train`` / ``policies eval`` call them:

1. :func:`resolve_scenes` (light: reads a dataset card or lists a folder, generates nothing) ->
   :class:`SceneSet`: the split's scene ids and the mesh files they will have;
2. :func:`prepare_scenes` - generates a card's missing scenes into ``DATA/<card>/`` and builds
   (or reuses) every navmesh in the set's cache folder, once, in this process, under a file lock
   (so torchrun's processes and env workers never build the same navmesh concurrently);
3. :func:`nav_env_config` - the :class:`policies.envs.nav_env.NavEnvConfig` of the set (the
   VecNavEnv's ``make_env`` is :class:`policies.envs.factory.ShardedEnvFactory`);
4. :func:`evaluation_episodes` - the fixed episodes of an evaluation (Habitat json.gz), generated
   once per (scenes, split, seed, count) with Habitat's rules and cached.

Scenes: ``--scenes`` names a dataset card (``procgen-mini``, or a ``.yaml`` path) whose split lists
the scene ids, or a folder of meshes: its sub-folder named like the split when there is one
(``scans/train/``, ``scans/val1/``), else every mesh under it, for any split, with a one-line warning
(training and evaluating on the same scenes). A scene id is the mesh's file name up to the first dot;
two meshes of one name are refused, naming both.
"""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from policies.errors import ConfigError
from scenekit.seeding import scene_sequence

SPLIT_FOLDERS = ("train", "val", "val1", "val2", "test")


@dataclass(frozen=True)
class SceneSet:
    """The scenes of one split.

    Attributes
    ----------
    source : the ``--scenes`` value as given.
    label : the card's name or the folder's name (names output files).
    split : the split name.
    scene_ids : scene names (mesh file names up to the first dot), sorted.
    paths : mesh file of each scene id (for a card: where :func:`prepare_scenes` writes it).
    navmesh_dir : the navmesh cache folder of the set.
    card_path : the dataset card file, or None for a folder.
    """

    source: str
    label: str
    split: str
    scene_ids: tuple[str, ...]
    paths: tuple[str, ...]
    navmesh_dir: str
    card_path: str | None = None

    def describe(self) -> dict:
        """Plain-data summary for config / metrics files."""
        return {
            "source": self.source,
            "label": self.label,
            "split": self.split,
            "scene_ids": list(self.scene_ids),
            "paths": list(self.paths),
            "navmesh_dir": self.navmesh_dir,
            "card": self.card_path,
        }


def resolve_scenes(scenes: str, split: str, data_dir: str | Path, limit: int | None = None) -> SceneSet:
    """The scenes of ``split`` of a dataset card or mesh folder (module docstring); generates nothing.

    Parameters
    ----------
    scenes : card name (``datasets/NAME.yaml``), card file, or a folder of meshes.
    split : split name; a card must have it.
    data_dir : where a card's scenes and every navmesh cache live.
    limit : keep only the first ``limit`` scene ids (sorted), >= 1; None keeps all.

    Raises
    ------
    ConfigError
        Unknown card or folder, a split the card does not have (its splits are listed), an empty
        folder, two meshes of one scene name (both named), more scenes asked for than the split holds.

    Warns
    -----
    UserWarning
        A folder without split sub-folders (used whole for every split), once a process.
    """
    from scenekit.navmesh.cache import find_meshes
    from scenekit.procgen.dataset_card import CARDS_DIR, DatasetCardError, load_card

    path, data_dir = Path(scenes), Path(data_dir)
    if path.is_dir():
        root = path / split if (path / split).is_dir() else path
        if root == path:
            present = sorted(p.name for p in path.iterdir() if p.is_dir() and p.name in SPLIT_FOLDERS)
            if present:
                raise ConfigError(f"scenes folder {path}: no split {split!r} (its split folders: {', '.join(present)})")
        meshes = find_meshes(root)
        if not meshes:
            raise ConfigError(f"scenes folder {root}: no mesh files (.glb .gltf .obj .ply .stl)")
        by_name = _by_scene_name(meshes)
        ids = tuple(sorted(by_name))
        if root == path:
            warnings.warn(  # stacklevel 1: one warning a process, however many callers resolve the set
                f"scenes folder {path}: no split sub-folders ({'/, '.join(SPLIT_FOLDERS)}/); all its {len(ids)} "
                f"scenes are used for split {split!r}, as for every split (add split folders to keep the "
                "evaluation scenes out of training)",
                stacklevel=1,
            )
        digest = hashlib.sha256(str(path.resolve()).encode()).hexdigest()[:8]
        navmesh_dir = data_dir / "navmesh" / f"{path.resolve().name}-{digest}"
        files = {i: str(by_name[i]) for i in ids}
        label, card_path = path.resolve().name, None
    else:
        looks_like_card = path.suffix in (".yaml", ".yml") or (
            path.suffix == "" and (CARDS_DIR / f"{path}.yaml").is_file()
        )
        if not looks_like_card:
            cards = sorted(p.stem for p in CARDS_DIR.glob("*.yaml"))
            raise ConfigError(f"--scenes {scenes!r}: no such folder or dataset card (cards: {', '.join(cards)})")
        try:
            card = load_card(path)
            ids = tuple(sorted(card.scene_ids(split)))
        except DatasetCardError as error:
            raise ConfigError(str(error)) from None
        folder = data_dir / card.name
        navmesh_dir = folder / "navmesh"
        files = {i: str(folder / f"{i}.glb") for i in ids}
        label, card_path = card.name, str(card.path)
    if limit is not None:
        if limit > len(ids):
            raise ConfigError(f"--num-train-scenes {limit}: split {split!r} of {label} holds only {len(ids)} scenes")
        ids = ids[:limit]
    return SceneSet(str(scenes), label, split, ids, tuple(files[i] for i in ids), str(navmesh_dir), card_path)


def _by_scene_name(meshes: list[Path]) -> dict[str, Path]:
    """Scene id -> mesh file; two meshes with one scene name (``room.glb`` and ``room.obj``, or
    ``a/room.glb`` and ``b/room.glb``) would share a scene id and a navmesh: ConfigError naming both."""
    from scenekit.navmesh.cache import scene_name, shared_names

    refused = shared_names(meshes)  # same folder: scenekit's message
    if refused:
        more = f" (and {len(refused) - 2} more meshes like it)" if len(refused) > 2 else ""
        raise ConfigError(f"{refused[min(refused)]}{more}")
    by_name: dict[str, Path] = {}
    for mesh in meshes:
        other = by_name.setdefault(scene_name(mesh), mesh)
        if other != mesh:
            raise ConfigError(
                f"{mesh}: scene name {scene_name(mesh)!r} is also that of {other} (a scene id is the file "
                "name up to the first dot; they would share one scene id and one navmesh); rename one"
            )
    return by_name


@contextlib.contextmanager
def _locked(folder: Path):
    """An exclusive lock on ``folder/.lock`` (processes preparing the same data wait for each other)."""
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / ".lock", "w") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def prepare_scenes(scenes: SceneSet, progress: bool = True) -> SceneSet:
    """Generate a card's missing scenes and build (or reuse) every navmesh of the set; returns it.

    Idempotent and safe to call from several processes at once (a file lock in the cache folder).
    """
    from tqdm import tqdm

    from scenekit.navmesh import NavMeshSettings
    from scenekit.navmesh.cache import ensure_navmesh
    from scenekit.procgen.dataset_card import DatasetCardError, DatasetSplit, load_card

    navmesh_dir = Path(scenes.navmesh_dir)
    with _locked(navmesh_dir):
        if scenes.card_path is not None:
            card = load_card(scenes.card_path)
            out = Path(scenes.paths[0]).parent
            try:
                DatasetSplit(card, scenes.split, scenes.scene_ids).materialize(out, progress=progress)
            except DatasetCardError as error:
                raise ConfigError(str(error)) from None
        for path in tqdm(
            scenes.paths,
            desc=f"navmeshes {scenes.label}/{scenes.split}",
            unit="scene",
            disable=not progress,
            leave=False,
        ):
            ensure_navmesh(path, NavMeshSettings(), navmesh_dir)
    return scenes


def nav_env_config(
    scenes: SceneSet,
    task: str,
    depth_size: int,
    seed: int,
    pedestrians: int | None = None,
    episodes: str | Path | None = None,
    sim: str = "kinematic",
    pedestrian_model: str = "paper",
    episode_settings=None,
):
    """The NavEnvConfig of ``scenes``: square depth frames of ``depth_size`` pixels, one render thread,
    episodes sampled on the fly under ``episode_settings`` (``scenekit.EpisodeSettings``; None:
    Habitat's rules) or read from ``episodes`` in file order (evaluation).

    ``pedestrians`` None: the task's default (pointnav 0, socialnav 3). ``sim`` "dynamic" is the
    iGibson side (:mod:`policies.envs.dynamic_world`): the wheeled robot, the challenge's camera
    resized to ``depth_size`` and InteractiveNav's objects placed as the challenge did
    (``InteractiveSettings.challenge()``). ``pedestrian_model``: "paper" or "orca" (``crowd.orca``).
    """
    from policies.envs import NavEnvConfig
    from policies.envs.interactive import InteractiveSettings
    from scenekit.episodes import EpisodeSettings
    from scenekit.render.depth import DepthSensorSettings

    depth = DepthSensorSettings(width=depth_size, height=depth_size, num_threads=1)
    dynamic = sim == "dynamic"
    return NavEnvConfig(
        scenes=scenes.paths,
        episodes=None if episodes is None else str(episodes),
        task=task,
        pedestrians=pedestrians,
        seed=int(seed),
        depth=depth,
        navmesh_dir=scenes.navmesh_dir,
        episode_order="random" if episodes is None else "sequential",
        sim=sim,
        camera="challenge" if dynamic else "config",
        interactive=InteractiveSettings.challenge() if dynamic else InteractiveSettings(),
        pedestrian_model=pedestrian_model,
        episode_settings=episode_settings or EpisodeSettings(),
    )


def evaluation_episodes(
    scenes: SceneSet,
    count: int,
    seed: int,
    folder: str | Path,
    progress: bool = True,
    max_geodesic: float | None = None,
) -> Path:
    """The file of ``count`` fixed evaluation episodes over ``scenes``, generated on first use.

    Scene ``k`` (sorted ids) gets ``count // n`` episodes, the first ``count % n`` scenes one more;
    each scene's episodes come from ``scenekit.seeding.scene_sequence(seed, scene_id)`` under Habitat's
    rules (``max_geodesic``: routes of at most that many meters instead of 30), so the file is the same
    bit for bit for the same (scenes, split, seed, count, max_geodesic), whichever checkpoint or
    baseline is evaluated. Cached as ``FOLDER/<label>-<split>-seed<seed>-n<count>.json.gz``, with
    ``-max<M>m`` before ``.json.gz`` when capped (scenes must be prepared).
    """
    from policies.config import route_rules
    from scenekit.episodes import EpisodeError, generate_episodes, save_episodes
    from scenekit.navmesh import NavMeshSettings
    from scenekit.navmesh.cache import ensure_navmesh

    if isinstance(count, bool) or not isinstance(count, int) or count < 1:
        raise ConfigError(f"--episodes: expected an int >= 1, got {count!r}")
    scope = (
        "" if len(scenes.scene_ids) == 1 else f"-{hashlib.sha256(','.join(scenes.scene_ids).encode()).hexdigest()[:6]}"
    )
    settings = route_rules(max_geodesic)
    cap = "" if max_geodesic is None else f"-max{settings.max_geodesic:g}m"
    path = Path(folder) / f"{scenes.label}-{scenes.split}{scope}-seed{seed}-n{count}{cap}.json.gz"
    if path.is_file():
        return path
    n = len(scenes.scene_ids)
    episodes = []
    with _locked(Path(folder)):
        if path.is_file():
            return path
        for k, (scene_id, mesh) in enumerate(zip(scenes.scene_ids, scenes.paths)):
            wanted = count // n + (k < count % n)
            if not wanted:
                continue
            _, navmesh = ensure_navmesh(mesh, NavMeshSettings(), scenes.navmesh_dir)
            rng = np.random.default_rng(scene_sequence(seed, scene_id))
            try:
                episodes += generate_episodes(navmesh, Path(mesh).name, wanted, rng, settings, first_id=len(episodes))
            except EpisodeError as error:
                raise ConfigError(f"evaluation episodes: {error}") from None
        save_episodes(episodes, path)
    return path
