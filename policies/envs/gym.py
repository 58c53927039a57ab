"""Gymnasium environments: dynnav's navigation tasks for Gymnasium-based RL libraries.

``import dynnav`` (or ``import policies.envs.gym``) registers three environments::

    dynnav/PointNav-v0         task "pointnav"        (no pedestrians unless asked for)
    dynnav/SocialNav-v0        task "socialnav"       (3 pedestrians)
    dynnav/InteractiveNav-v0   task "interactivenav"  (movable objects along the shortest path)

    env = gymnasium.make("dynnav/PointNav-v0", scenes="procgen-mini", split="train", augment="dyn:6")

Each is a :class:`GymNavEnv` around one :class:`policies.envs.nav_env.NavEnv`: same observations,
actions, reward and episode ends (its docstring), with Gymnasium's spaces and seeding.
``gymnasium.make("dynnav:dynnav/PointNav-v0", ...)`` imports dynnav itself.

How it relates to training: ``policies train`` steps :class:`policies.envs.vec_env.VecNavEnv`
(rsl-rl's ``VecEnv``: torch tensors, NavEnvs in worker processes, PPO's pedestrian curriculum and
image augmentation applied around it). It stays the training path. A GymNavEnv is the same NavEnv for
other libraries (Stable-Baselines3, CleanRL, TorchRL, ``gymnasium.vector``): numpy in and out, one
environment per object, the augment spec applied inside it (below).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as error:  # pragma: no cover - depends on the installed extras
    raise ImportError("dynnav's Gymnasium environments need gymnasium: pip install 'dynnav[gym]'") from error

from policies.config import INT_RANGES
from policies.envs.tasks import TASKS
from policies.errors import ConfigError
from scenekit.settings import check_int

__all__ = ["ENV_IDS", "GymNavEnv", "register_envs"]

#: Registered id -> task (``policies.envs.tasks.TASKS``).
ENV_IDS = {
    "dynnav/PointNav-v0": "pointnav",
    "dynnav/SocialNav-v0": "socialnav",
    "dynnav/InteractiveNav-v0": "interactivenav",
}


class GymNavEnv(gymnasium.Env):
    """One dynnav navigation task as a Gymnasium environment.

    Parameters
    ----------
    task : str
        One of ``policies.envs.tasks.TASKS`` (set by the registered id).
    scenes : str
        Dataset card name or ``.yaml`` (``datasets/``), or a folder of meshes; a card's missing scenes
        are generated and every navmesh is built on first use (``policies.envs.scenes``).
    split : str
        Split of the card (or sub-folder of the folder), e.g. "train", "val1".
    augment : str
        Augment spec (``policies train --augment``): ``dyn:N`` gives every episode N pedestrians
        (at least the task's own: SocialNav 3); ``crop`` / ``cutout`` are drawn on every observation
        (the depth box shrinks to the crop's size). ``dyn:A-B`` is a curriculum over training steps
        that only a trainer knows: use ``dyn:N`` and call :meth:`set_pedestrian_count` instead.
    depth_size : int
        Depth frame side, pixels, 16..1024; default 64 (the cpu preset's).
    pedestrians : int or None
        Pedestrians per episode, 0..100 (``policies.config.INT_RANGES["pedestrians"]``), instead of the
        task's default (not together with ``dyn:N``).
    num_scenes : int or None
        Only the first K scenes of the split (sorted ids).
    episodes : str or None
        A Habitat PointNav ``.json.gz`` to draw episodes from (uniformly); None generates them with
        Habitat's rules.
    data_dir : str
        Generated scenes and navmesh caches (default ``runs/data``, as ``policies train``).
    render_mode : None or "rgb_array"
        ``render()`` returns ``(256, 512, 3)`` uint8: the depth frame beside the top-down map with the
        trajectory, pedestrians, objects and goal (:class:`policies.evaluate.video.EpisodeFrames`).

    Spaces
    ------
    ``observation_space`` = ``Dict(depth=Box(0, 1, (1, H, W), float32), state=Box((5,), float32))``:
    depth the normalized z-depth (0-10 m, 1 = far or no hit); state [goal distance m (>= 0),
    cos, sin of the goal heading (rad, agent frame, counter-clockwise), previous linear and angular
    action]. ``action_space`` = ``Box(-1, 1, (2,), float32)``: linear x 0.5 m/s, angular x pi/2 rad/s,
    both |a| < 0.1 = stop (ends the episode). Frames: world right-handed, z up, meters, radians.

    Reward and episode end
    ----------------------
    NavEnv's: ``-delta_geodesic - 0.002 - 0.02 (I_back + I_col) + 10 I_success``; ``terminated`` on a
    stop (success within 0.2 m or a failure) or a pedestrian collision; ``truncated`` after 500
    steps (the task's own time limit: no TimeLimit wrapper is registered;
    ``gymnasium.make(..., max_episode_steps=K)`` adds a shorter one). ``info``: NavEnv's per-step keys
    (``position``, ``yaw``, ``collided``, ``geodesic_distance``, ``scene_id``, ...); at the end
    ``termination`` and ``metrics`` (success, SPL, ...: NavEnv's ``info["episode"]``, renamed so that
    Gymnasium's and SB3's episode statistics can use ``info["episode"]``).

    Seeding
    -------
    ``reset(seed=s)`` seeds ``self.np_random``, which draws every episode from then on: the scene
    (kept for ``episodes_per_scene`` = 50 consecutive episodes, then drawn again), the episode and
    its pedestrians, objects and image augmentations. The same seed replays the same sequence of
    episodes bit for bit; ``reset()`` continues it. ``reset(options={"episode_index": k})`` runs
    episode k of the ``episodes`` file, ``options={"episode": PointNavEpisode}`` a given one.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task: str = "pointnav",
        scenes: str = "procgen-mini",
        split: str = "train",
        augment: str = "none",
        depth_size: int = 64,
        pedestrians: int | None = None,
        num_scenes: int | None = None,
        episodes: str | None = None,
        data_dir: str = "runs/data",
        render_mode: str | None = None,
    ) -> None:
        from augment import AugmentSpecError, parse_stack
        from policies.envs.nav_env import NavEnv
        from policies.envs.scenes import nav_env_config, prepare_scenes, resolve_scenes

        if task not in TASKS:
            raise ConfigError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ConfigError(f"render_mode {render_mode!r}: valid are None and 'rgb_array'")
        check_int("GymNavEnv", "depth_size", depth_size, 16, 1024, ConfigError)
        if pedestrians is not None:
            check_int("GymNavEnv", "pedestrians", pedestrians, *INT_RANGES["pedestrians"], ConfigError)
        try:
            stack = parse_stack(augment)
        except AugmentSpecError as error:
            first = str(error).splitlines()[0]
            if "total_steps" in str(error):
                first += "; in a Gymnasium env use dyn:N and env.unwrapped.set_pedestrian_count(k) for a curriculum"
            raise ConfigError(first) from None
        minimum = TASKS[task].default_pedestrians
        if stack.dynamic is not None:
            if pedestrians is not None:
                raise ConfigError(f"give pedestrians={pedestrians} or augment {augment!r} (dyn:N), not both")
            pedestrians = max(minimum, stack.dynamic.pedestrians(0, training=True))
        if episodes is not None and not Path(episodes).is_file():
            raise ConfigError(f"episodes {episodes!r}: no such file (a Habitat PointNav .json.gz)")
        scene_set = resolve_scenes(scenes, split, data_dir, num_scenes)
        missing = not all(Path(path).is_file() for path in scene_set.paths)  # a bar only when generating
        scene_set = prepare_scenes(scene_set, progress=missing)
        config = nav_env_config(scene_set, task, depth_size, 0, pedestrians, episodes)
        self.env = NavEnv(dataclasses.replace(config, episode_order="random"))
        self.task, self.augment, self.render_mode = task, str(stack), render_mode
        self.scene_ids = self.env.source.scene_ids
        self._image = stack.image if stack.image.operators else None
        self._generator = None  # torch.Generator of the image augmentation, drawn from np_random
        depth_shape = (1, depth_size, depth_size)
        if self._image is not None:
            depth_shape = tuple(self._image.output_shape(depth_shape))
        state = self.env.observation_space["state"]
        self.observation_space = spaces.Dict(
            {
                "depth": spaces.Box(0.0, 1.0, depth_shape, np.float32),
                "state": spaces.Box(
                    np.array(state.low, np.float32), np.array(state.high, np.float32), dtype=np.float32
                ),
            }
        )
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._scene: str | None = None
        self._in_scene = 0
        self._frames = None
        self._last: tuple[dict, dict] | None = None
        self._closed = False

    # ----------------------------------------------------------------- Gymnasium API
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode; returns ``(observation, info)`` (class docstring, "Seeding")."""
        super().reset(seed=seed)
        options = dict(options or {})
        unknown = sorted(set(options) - {"episode_index", "episode"})
        if unknown:
            raise ConfigError(f"reset: unknown options {unknown}; valid: episode_index, episode")
        rng = self.np_random
        if seed is not None:
            self._scene, self._in_scene = None, 0
            if self._image is not None:
                import torch

                self._generator = torch.Generator().manual_seed(int(rng.integers(2**63)))
        episode_seed = int(rng.integers(2**63))
        if not options and self.env.episode_count:
            options["episode_index"] = int(rng.integers(self.env.episode_count))
        elif not options:
            options["episode"] = self._generated_episode(rng, episode_seed)
        obs, info = self.env.reset(seed=episode_seed, options=options)
        if self.render_mode is not None:
            from policies.evaluate.video import episode_frames

            self._frames = episode_frames(self.env)
            self._frames.add_position(info["position"], info["yaw"])
        return self._out(obs, info)

    def step(self, action):
        """Advance 0.1 s; returns ``(observation, reward, terminated, truncated, info)``."""
        obs, reward, terminated, truncated, info = self.env.step(np.asarray(action, dtype=np.float64))
        if "episode" in info:
            info["metrics"] = info.pop("episode")
        if self._frames is not None:
            self._frames.add_position(info["position"], info["yaw"])
        out, info = self._out(obs, info)
        return out, float(reward), bool(terminated), bool(truncated), info

    def render(self):
        """``(256, 512, 3)`` uint8 RGB of the current state with ``render_mode="rgb_array"``, else None."""
        if self.render_mode is None:
            gymnasium.logger.warn("render() without render_mode; make the env with render_mode='rgb_array'")
            return None
        if self._last is None:
            raise ConfigError("render() before reset(); call reset() first")
        raw, info = self._last
        return self._frames.render(raw["depth"], info.get("pedestrian_positions"), info.get("object_positions"))

    def close(self) -> None:
        """Release the simulator (pybullet clients); closing twice is allowed."""
        if not self._closed:
            self._closed = True
            self.env.close()

    # ----------------------------------------------------------------- dynnav extras
    def set_pedestrian_count(self, count: int) -> None:
        """Pedestrians from the next reset on, 0..100 (a trainer's curriculum, like ``dyn:A-B``)."""
        self.env.set_pedestrian_count(count)

    # ----------------------------------------------------------------- internals
    def _generated_episode(self, rng: np.random.Generator, episode_seed: int):
        """A Habitat-rule episode in the current scene (drawn anew every ``episodes_per_scene`` episodes)."""
        from scenekit.episodes import generate_episodes
        from scenekit.seeding import episode_stream_rng

        if self._scene is None or self._in_scene >= self.env.config.episodes_per_scene:
            self._scene, self._in_scene = self.scene_ids[int(rng.integers(len(self.scene_ids)))], 0
        self._in_scene += 1
        assets = self.env.source.assets(self._scene)
        stream = episode_stream_rng(episode_seed, assets.scene_id, 0)
        found = generate_episodes(assets.navmesh, assets.path.name, 1, stream, self.env.config.episode_settings)
        return dataclasses.replace(found[0], episode_id=f"s{episode_seed}-0")

    def _out(self, obs: dict, info: dict) -> tuple[dict, dict]:
        """The observation handed out (image augmentation drawn here); the raw one is kept for render."""
        if self.render_mode is not None:
            self._last = (obs, info)
        depth = obs["depth"]
        if self._image is not None:
            import torch

            if self._generator is None:  # first reset without a seed: np_random exists now
                self._generator = torch.Generator().manual_seed(int(self.np_random.integers(2**63)))
            with torch.no_grad():
                frames = self._image(torch.from_numpy(depth).unsqueeze(0), generator=self._generator)
            depth = frames[0].numpy()
        return {"depth": np.array(depth, dtype=np.float32), "state": obs["state"].copy()}, info


def register_envs() -> tuple[str, ...]:
    """Register :data:`ENV_IDS` with Gymnasium (once; later calls change nothing); returns the ids."""
    for env_id, task in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="policies.envs.gym:GymNavEnv", kwargs={"task": task})
    return tuple(ENV_IDS)


register_envs()
