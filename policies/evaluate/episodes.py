"""Running a policy deterministically on fixed episodes: policies, episodes, worker processes.

The paper's protocol ("Evaluation Details"): the agent acts with the mean of its Gaussian (no
sampling), on fixed episodes (the same for every checkpoint and baseline: Habitat json.gz from
:func:`policies.envs.scenes.evaluation_episodes`), without pedestrians for PointNav and with three
for SocialNav (``pedestrians`` overrides).

Policies (:class:`PolicySpec`, picklable, built in each worker):

- ``checkpoint``: a :class:`policies.models.DeterministicPolicy` of a run's checkpoint (the image
  augment's evaluation transform, e.g. the center crop, included), LSTM state zeroed per episode;
- ``random``: uniform actions in [-1, 1]^2 from a generator seeded per episode;
- ``forward``: always full speed ahead (it never calls stop, so it never succeeds: a floor for SPL
  and collisions).

Episode ``k`` of the file is run with ``reset(seed=evaluation_episode_seed(seed, k),
options={"episode_index": k})`` (the seed draws its pedestrians), so results do not depend on how
episodes are spread over the ``workers`` processes.
"""

from __future__ import annotations

import math
import multiprocessing
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from policies.errors import ConfigError
from scenekit.seeding import evaluation_episode_seed

BASELINES = ("random", "forward")


@dataclass(frozen=True)
class PolicySpec:
    """What to evaluate (picklable).

    Attributes
    ----------
    kind : "checkpoint" or one of :data:`BASELINES`.
    checkpoint : the ``model_XXXX.pt`` file (kind "checkpoint").
    model : ``ModelConfig`` fields of the run (kind "checkpoint").
    augment : the run's augment spec (its image part sizes the encoder).
    depth_size : depth frame side the policy was trained on, pixels.
    """

    kind: str
    checkpoint: str | None = None
    model: Mapping | None = None
    augment: str = "none"
    depth_size: int = 64

    def __post_init__(self) -> None:
        if self.kind not in ("checkpoint", *BASELINES):
            raise ConfigError(f"unknown policy kind {self.kind!r}; valid: checkpoint, {', '.join(BASELINES)}")


class _CheckpointPolicy:
    def __init__(self, spec: PolicySpec) -> None:
        import torch

        from policies.models.export import DeterministicPolicy, load_checkpoint_model

        torch.set_num_threads(1)
        model = load_checkpoint_model(spec.checkpoint, spec.model, spec.augment, spec.depth_size)
        self.policy = DeterministicPolicy(model)
        self.torch = torch

    def begin(self, seed: int) -> None:
        self.hidden = self.policy.initial_hidden(1)

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        torch = self.torch
        with torch.inference_mode():
            depth = torch.from_numpy(obs["depth"]).unsqueeze(0)
            state = torch.from_numpy(obs["state"]).unsqueeze(0)
            action, self.hidden = self.policy(depth, state, self.hidden)
        return action[0].numpy().astype(np.float64)


class _RandomPolicy:
    def begin(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 2)


class _ForwardPolicy:
    def begin(self, seed: int) -> None:
        pass

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.array([1.0, 0.0])


def build_policy(spec: PolicySpec):
    """The acting object of ``spec``: ``begin(seed)`` at each episode start, ``act(obs) -> (2,) action``."""
    if spec.kind == "checkpoint":
        return _CheckpointPolicy(spec)
    return _RandomPolicy() if spec.kind == "random" else _ForwardPolicy()


def run_episodes(
    spec: PolicySpec,
    env_config,
    indices: Sequence[int],
    seed: int,
    keep: Sequence[int] = (),
    video: Sequence[int] = (),
    video_dir: str | None = None,
    observe: Callable[[Mapping[str, np.ndarray], np.ndarray], None] | None = None,
) -> list[dict]:
    """Run episodes ``indices`` of ``env_config.episodes`` with one NavEnv; their records.

    Records: ``index``, ``episode_id``, ``scene_id``, ``termination``, ``seed`` and the task's metrics;
    those in ``keep`` also hold ``agent_xy`` (T+1, 2), ``goal_xy`` (2,) and, with pedestrians,
    ``pedestrian_xy`` (T+1, n, 2), meters, world frame, as lists. Episodes in ``video`` are recorded
    into ``video_dir/episode_XXXX.mp4`` (or ``.gif``, :class:`policies.evaluate.video.EpisodeRecorder`),
    their records hold ``video``, the file's name; no frame is drawn for the others. ``observe(obs,
    action)``, if given, is called with each observation and the action the policy takes on it
    (in this process: :mod:`policies.evaluate.near_goal`).
    """
    from policies.envs import NavEnv

    policy = build_policy(spec)
    env = NavEnv(env_config)
    records = []
    try:
        for index in indices:
            reset_seed = evaluation_episode_seed(seed, index)
            obs, info = env.reset(seed=reset_seed, options={"episode_index": int(index)})
            policy.begin(reset_seed)
            recorder = _recorder(env, obs, info, video_dir, index) if index in video else None
            track, people = [info["position"][:2].tolist()], []
            if "pedestrian_positions" in info:
                people.append(info["pedestrian_positions"][:, :2].tolist())
            while True:
                action = policy.act(obs)
                if observe is not None:
                    observe(obs, action)
                obs, _, terminated, truncated, info = env.step(action)
                if recorder is not None:
                    recorder.add(obs, info)
                if index in keep:
                    track.append(info["position"][:2].tolist())
                    if "pedestrian_positions" in info:
                        people.append(info["pedestrian_positions"][:, :2].tolist())
                if terminated or truncated:
                    break
            record = {
                "index": int(index),
                "episode_id": str(info["episode_id"]),
                "scene_id": info["scene_id"],
                "termination": info.get("termination"),
                "seed": reset_seed,
                **info.get("episode", {}),
            }
            if recorder is not None:
                record["video"] = recorder.close().name
            if index in keep:
                record["agent_xy"] = track
                record["goal_xy"] = env.episode.goal_position[:2].tolist()
                if people:
                    record["pedestrian_xy"] = people
            records.append(record)
    finally:
        env.close()
    return records


def _recorder(env, obs, info, video_dir: str | None, index: int):
    """The video recorder of episode ``index``, its first frame (the reset's) added."""
    from policies.evaluate.video import EpisodeRecorder

    if video_dir is None:
        raise ConfigError("run_episodes: video episodes need a video_dir")
    recorder = EpisodeRecorder(env, Path(video_dir) / f"episode_{int(index):04d}")
    recorder.add(obs, info)
    return recorder


def evaluation_pool(workers: int) -> ProcessPoolExecutor | None:
    """A process pool for :func:`run_all` (None for ``workers`` 0); reuse it across evaluations.

    Its fork server imports the evaluation modules (torch, NavEnv) once; workers fork from it.
    """
    if workers <= 0:
        return None
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["policies.evaluate", "policies.envs"])
    return ProcessPoolExecutor(max_workers=workers, mp_context=context)


def run_all(
    spec: PolicySpec,
    env_config,
    count: int,
    seed: int,
    workers: int,
    keep: Sequence[int] = (),
    pool: ProcessPoolExecutor | None = None,
    video: Sequence[int] = (),
    video_dir: str | None = None,
) -> list[dict]:
    """Episodes ``0 .. count-1`` over ``workers`` processes (0: this process), records in index order.

    ``pool``: an :func:`evaluation_pool` to run in (made and shut down here when None); ``video``,
    ``video_dir``: episodes recorded as videos (:func:`run_episodes`).
    """
    chunks = split_evenly(count, max(1, workers))
    if workers <= 0 or len(chunks) == 1:
        return run_episodes(spec, env_config, range(count), seed, keep, video, video_dir)
    own = pool is None
    pool = evaluation_pool(len(chunks)) if own else pool
    try:
        futures = [
            pool.submit(run_episodes, spec, env_config, list(chunk), seed, list(keep), list(video), video_dir)
            for chunk in chunks
        ]
        return [record for future in futures for record in future.result()]
    finally:
        if own:
            pool.shutdown()


def split_evenly(count: int, parts: int) -> list[range]:
    """``range(count)`` cut into ``parts`` contiguous ranges of near-equal length (empty ones dropped)."""
    parts = max(1, min(parts, count))
    size = math.ceil(count / parts)
    return [range(start, min(start + size, count)) for start in range(0, count, size)]
