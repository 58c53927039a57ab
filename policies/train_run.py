"""``policies train`` as a function: a :class:`~policies.run_config.RunConfig` in, a trained run folder out.

:func:`run_training` resolves and prepares the scenes, builds the training VecNavEnv (or the
environment a caller hands in), and calls :func:`policies.training.train` with the image part of
the augmentation and these extensions, called after every PPO update:

- :class:`policies.training.ProgressBar` - steps/s, success, return (rank 0);
- :class:`ProgressLog` - one ``progress.csv`` row per update (the learning curve; rank 0);
- :class:`PedestrianCurriculum` - the pedestrian count of the training environments from the
  augmentation's dynamic part (``dyn:N`` or the ``dyn:A-B`` ramp) and the task's minimum
  (SocialNav trains among at least its 3 pedestrians);
- :class:`TimeLimit` - optional wall-clock budget (its bar replaces the step bar);

and the environment wrapped in :class:`PhaseThreads` (learner threads per phase).

Run folder: ``config.yaml`` (:mod:`policies.run_config`), ``progress.csv``, ``tensorboard/``,
``checkpoints/model_XXXX.pt``. ``resume=True`` continues from the newest checkpoint; a killed run
loses at most ``checkpoint_every`` updates.
"""
from __future__ import annotations

import csv
import os
import platform
import time
from pathlib import Path
from typing import Callable

import torch

from policies.envs.tasks import TASKS
from policies.report import PROGRESS_COLUMNS
from policies.run_config import RunConfig, RunDocument, RunTrainConfig
from policies.run_setup import SceneSet, nav_env_config, prepare_scenes, resolve_scenes
from policies.training import ConfigError, IterationStats, ProgressBar, derive_seed, latest_checkpoint, train


class TimeLimitReached(Exception):
    """Raised by :class:`TimeLimit` after the update that used up the budget (caught by run_training)."""


class PedestrianCurriculum:
    """Sets the pedestrians of the training environments from the step count.

    count(step) = max(task minimum, ``dynamic.pedestrians(step, training=True)``), or the task
    minimum without a dynamic part. Changes go through ``env.set_pedestrian_count`` (effective from
    each environment's next episode) only when the count changes.

    Parameters
    ----------
    env : the training VecEnv (needs ``set_pedestrian_count`` once the count changes).
    dynamic : ``augment.DynamicObstacles`` or None.
    minimum : pedestrians the task always has in training (SocialNav 3, PointNav 0).
    start_step : environment steps already done (resume), all processes.
    """

    def __init__(self, env, dynamic, minimum: int, start_step: int = 0) -> None:
        self.env, self.dynamic, self.minimum = env, dynamic, int(minimum)
        self.count = self.count_at(start_step)

    def count_at(self, step: int) -> int:
        """Training pedestrians per episode at environment step ``step``."""
        if self.dynamic is None:
            return self.minimum
        return max(self.minimum, self.dynamic.pedestrians(int(step), training=True))

    def on_iteration(self, stats: IterationStats) -> None:
        count = self.count_at(stats.env_steps)
        if count != self.count:
            self.env.set_pedestrian_count(count)
            self.count = count

    def close(self) -> None:
        """Nothing to release."""


class ProgressLog:
    """Appends one :data:`policies.report.PROGRESS_COLUMNS` row per update to ``OUT/progress.csv``.

    On resume, rows after the resumed update (written before a crash, never checkpointed) are
    dropped first, and ``wall_seconds`` continues from the last kept row.
    """

    def __init__(self, out_dir: str | Path, start_iteration: int, pedestrians: Callable[[], int]) -> None:
        self.path = Path(out_dir) / "progress.csv"
        self.pedestrians = pedestrians
        kept = []
        if self.path.is_file():
            with open(self.path, newline="") as handle:
                kept = [row for row in csv.DictReader(handle) if int(row["iteration"]) <= start_iteration]
        self.offset = float(kept[-1]["wall_seconds"]) if kept else 0.0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.handle = open(self.path, "w", newline="")
        self.writer = csv.DictWriter(self.handle, fieldnames=PROGRESS_COLUMNS, extrasaction="ignore")
        self.writer.writeheader()
        self.writer.writerows(kept)
        self.handle.flush()
        self.start = time.perf_counter()

    def on_iteration(self, stats: IterationStats) -> None:
        episode = stats.episode
        self.writer.writerow({
            "iteration": stats.iteration, "env_steps": stats.env_steps,
            "wall_seconds": f"{self.offset + time.perf_counter() - self.start:.2f}",
            "steps_per_second": f"{stats.steps_per_second:.1f}", "collect_seconds": f"{stats.collect_seconds:.3f}",
            "update_seconds": f"{stats.update_seconds:.3f}",
            "mean_return": "" if stats.mean_return is None else f"{stats.mean_return:.4f}",
            "success": _cell(episode.get("success")), "spl": _cell(episode.get("spl")),
            "collisions": _cell(episode.get("collisions")), "episode_steps": _cell(episode.get("steps")),
            "pedestrians": self.pedestrians(),
            "loss_value": _cell(stats.losses.get("value")), "loss_surrogate": _cell(stats.losses.get("surrogate")),
            "loss_entropy": _cell(stats.losses.get("entropy")),
        })  # fmt: skip
        self.handle.flush()

    def close(self) -> None:
        self.handle.close()


def _cell(value: float | None) -> str:
    return "" if value is None else f"{value:.4f}"


class TimeLimit:
    """Stops training (:class:`TimeLimitReached`) at the first checkpoint at least ``minutes`` after start,
    with a tqdm bar over the budget's seconds (steps, steps/s, success, return) unless ``disable``.

    Stopping only right after a checkpoint (every ``checkpoint_every`` updates) loses no update.
    """

    def __init__(self, minutes: float, checkpoint_every: int = 1, disable: bool = True) -> None:
        from tqdm import tqdm

        self.start = time.monotonic()
        self.seconds = 60.0 * float(minutes)
        self.every = int(checkpoint_every)
        self.bar = tqdm(total=round(self.seconds), desc="training", dynamic_ncols=True, disable=disable,
                        bar_format="{desc}: {percentage:3.0f}%|{bar}| {n}/{total} s{postfix}")

    def on_iteration(self, stats: IterationStats) -> None:
        elapsed = time.monotonic() - self.start
        self.bar.update(min(round(elapsed), self.bar.total) - self.bar.n)
        postfix = {"steps": stats.env_steps, "steps/s": f"{stats.steps_per_second:.0f}"}
        if "success" in stats.episode:
            postfix["success"] = f"{stats.episode['success']:.2f}"
        if stats.mean_return is not None:
            postfix["return"] = f"{stats.mean_return:.2f}"
        self.bar.set_postfix(postfix, refresh=False)
        if elapsed >= self.seconds and stats.iteration % self.every == 0:
            raise TimeLimitReached(f"time budget reached after update {stats.iteration}")

    def close(self) -> None:
        """Close the bar."""
        self.bar.close()


class PhaseThreads:
    """A VecEnv wrapper that gives the learner ``collect`` torch threads during rollouts and ``update``
    threads during the PPO update.

    During a rollout the environment workers need the cores (spinning learner threads starve
    them); during the update they idle. The wrapper counts steps: before the first step of each
    rollout it sets ``collect`` threads, after the rollout's last (``steps_per_rollout``-th) step
    ``update`` threads, which hold until the next rollout. Measured on 2 cores with 2 workers (cpu
    preset): 1 thread collects ~10% faster than 2, 2 threads update ~1.8x faster than 1; on a machine
    loaded by other jobs, 2 threads during rollouts were 3x slower overall. Everything else is the
    wrapped env's.
    """

    def __init__(self, env, steps_per_rollout: int, collect: int, update: int) -> None:
        self.__dict__.update(env=env, steps=int(steps_per_rollout), collect=int(collect), update=int(update), done=0)

    def step(self, actions):
        if self.done == 0:
            torch.set_num_threads(self.collect)
        result = self.env.step(actions)
        self._stepped()
        return result

    def step_async(self, group: int, actions) -> None:
        """The pipelined rollout's half step (policies.collection): a step starts with group 0."""
        if self.done == 0 and group == 0:
            torch.set_num_threads(self.collect)
        self.env.step_async(group, actions)

    def step_wait(self, group: int):
        """... and ends with the last group's result."""
        result = self.env.step_wait(group)
        if group == len(self.env.step_groups) - 1:
            self._stepped()
        return result

    def _stepped(self) -> None:
        self.done += 1
        if self.done == self.steps:
            self.done = 0
            torch.set_num_threads(self.update)

    def get_observations(self):
        return self.env.get_observations()

    def __getattr__(self, name: str):
        return getattr(self.env, name)

    def __setattr__(self, name: str, value) -> None:
        if name in self.__dict__:
            self.__dict__[name] = value
        else:  # e.g. episode_length_buf: the wrapped env's
            setattr(self.env, name, value)


def distributed_rank() -> tuple[int, int]:
    """(rank, world size) of this process under torchrun ((0, 1) otherwise)."""
    world = int(os.getenv("WORLD_SIZE", "1"))
    return (int(os.getenv("RANK", "0")) if world > 1 else 0), world


def environment_seed(config: RunConfig, rank: int = 0) -> int:
    """Seed of process ``rank``'s training environments (scene schedules, episodes, pedestrians)."""
    return derive_seed(config.train.seed, 7919, rank)


def build_training_env(config: RunConfig, scenes: SceneSet, pedestrians: int, progress: bool = True):
    """The training VecNavEnv: ``train.num_envs`` NavEnvs over ``workers`` processes (this process's share).

    Episode ``e`` of env ``i`` is reset with ``policies.envs.workers.episode_seed(environment_seed, i, e)``.
    """
    from policies.env_factory import ShardedEnvFactory
    from policies.envs.vec_env import VecNavEnv

    rank, world = distributed_rank()
    prepare_scenes(scenes, progress=progress)
    seed = environment_seed(config, rank)
    env_config = nav_env_config(scenes, config.task, config.depth_size, seed, pedestrians=pedestrians)
    num_envs = config.train.num_envs
    factory = ShardedEnvFactory(env_config, rank * num_envs, world * num_envs)
    return VecNavEnv(factory, num_envs, num_workers=config.workers, seed=seed, device=config.train.device,
                     max_episode_length=env_config.task_settings.max_steps)  # fmt: skip


def run_training(
    config: RunConfig,
    resume: bool = False,
    make_env: Callable | None = None,
    max_minutes: float | None = None,
    progress: bool = True,
    command: str = "",
):
    """Train one run (module docstring); returns the runner, or None when ``max_minutes`` stopped it.

    Parameters
    ----------
    config : the run.
    resume : continue from the newest checkpoint in ``config.train.out_dir`` (from scratch if none).
    make_env : ``make_env(config, scenes, pedestrians) -> VecEnv`` instead of the real environments
        (tests: the fake env); None builds :func:`build_training_env`.
    max_minutes : stop at the first checkpoint written this many minutes after the start (one process
        only: under torchrun the processes could stop at different updates).
    progress : show progress bars.
    command : the command line, recorded in ``config.yaml``.
    """
    rank, world = distributed_rank()
    if max_minutes is not None and world > 1:
        raise ConfigError("max_minutes: not supported under torchrun (processes must stop together); give steps")
    out = Path(config.train.out_dir)
    scenes = resolve_scenes(config.scenes, config.split, config.data_dir, config.num_train_scenes)
    stack = config.augment_stack()
    latest = latest_checkpoint(out) if resume else None
    start_iteration = int(latest.stem.split("_")[1]) if latest is not None else 0
    steps_per_update = config.train.ppo.num_steps_per_env * config.train.num_envs * world
    minimum = TASKS[config.task].default_pedestrians
    pedestrians = PedestrianCurriculum(None, stack.dynamic, minimum, start_iteration * steps_per_update).count
    if make_env is None:
        env = build_training_env(config, scenes, pedestrians, progress)
    else:
        env = make_env(config, scenes, pedestrians)
    try:
        resolved = {
            "scenes": scenes.describe(), "world_size": world, "steps_per_update": steps_per_update,
            "seeds": {"run": config.train.seed, "environments": [environment_seed(config, r) for r in range(world)]},
            "pedestrians": {"task_minimum": minimum, "augment": repr(stack.dynamic), "at_start": pedestrians},
            "image_augment": repr(stack.image), "python": platform.python_version(), "command": command,
        }  # fmt: skip
        cfg = RunTrainConfig.for_training(RunDocument(config, resolved))
        curriculum = PedestrianCurriculum(env, stack.dynamic, minimum, start_iteration * steps_per_update)
        callbacks = []
        if rank == 0:
            bar = ProgressBar(cfg, disable=not progress or max_minutes is not None)  # a time budget has its own
            callbacks += [bar, ProgressLog(out, start_iteration, lambda: curriculum.count)]
        callbacks.append(curriculum)
        if max_minutes is not None:
            callbacks.append(TimeLimit(max_minutes, config.train.checkpoint_every, disable=not progress))
        image_augment = stack.image if stack.image.operators else None
        threads = torch.get_num_threads()
        collect, update = config.threads()
        torch.set_num_threads(update)
        try:
            phased = PhaseThreads(env, config.train.ppo.num_steps_per_env, collect, update)
            return train(phased, cfg, image_augment=image_augment, callbacks=callbacks, resume=resume)
        except TimeLimitReached:
            return None
        finally:
            torch.set_num_threads(threads)
    finally:
        close = getattr(env, "close", None)
        if close is not None:
            close()
