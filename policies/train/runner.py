"""``policies train`` as a function: a :class:`~policies.config.RunConfig` in, a trained run folder out.

This module alone decides which checkpoints exist, whether a run resumes and which process writes:

- :func:`resume_checkpoint` - the checkpoint a run continues from (a folder that holds checkpoints
  without ``resume`` is refused);
- :func:`train` - the loop over PPO updates on any rsl-rl VecEnv: loads the resume checkpoint,
  writes ``config.yaml`` and checkpoints (rank 0), calls the callbacks after every update;
- :func:`run_training` - the whole run: resolves and prepares the scenes, builds the training
  VecNavEnv (:func:`build_training_env`), the callbacks of :mod:`policies.train.callbacks`, the
  learner's per-phase threads (:class:`policies.train.loop.PhaseThreads`), and calls :func:`train`.

Run folder: ``config.yaml`` (:meth:`policies.config.RunConfig.write_yaml`), ``progress.csv``,
``tensorboard/``, ``checkpoints/model_XXXX.pt`` (number = completed updates). ``resume=True``
continues from the newest checkpoint; a killed run loses at most ``checkpoint_every`` updates.
The process's torchrun place (:class:`policies.train.distributed.Distributed`) is read once, here.
"""

from __future__ import annotations

import platform
from pathlib import Path
from typing import Callable, Mapping, Sequence

import torch
from rsl_rl.env import VecEnv

from policies.config import MAX_MINUTES, RunConfig, TrainConfig
from policies.envs.scenes import SceneSet, nav_env_config, prepare_scenes, resolve_scenes
from policies.envs.tasks import TASKS
from policies.errors import ConfigError
from policies.models import ImageAugment
from policies.train.callbacks import (
    PedestrianCurriculum,
    ProgressBar,
    ProgressLog,
    StopBoxWarmup,
    TimeLimit,
    TimeLimitReached,
)
from policies.train.checkpoints import (
    checkpoint_path,
    latest_checkpoint,
    remove_stale_temporaries,
    resume_checkpoint,
    set_aside_after,
)
from policies.train.distributed import Distributed
from policies.train.loop import IterationCallback, NavRunner, PhaseThreads, build_runner
from scenekit.seeding import augment_seed, derive_seed, environment_seed
from scenekit.settings import check_real

__all__ = ["build_training_env", "checkpoint_path", "latest_checkpoint", "resume_checkpoint", "run_training", "train"]


def train(
    env: VecEnv,
    cfg: TrainConfig,
    image_augment: ImageAugment | None = None,
    callbacks: Sequence[IterationCallback] = (),
    resume: bool = False,
    run: RunConfig | None = None,
    resolved: Mapping | None = None,
    dist: Distributed | None = None,
) -> NavRunner:
    """Train until ``cfg.total_steps``; checkpoints every ``cfg.checkpoint_every`` updates and at the end.

    ``resume=True`` continues from the newest readable checkpoint in ``cfg.out_dir`` (from scratch if
    there is none; newer corrupt ones are kept as ``model_XXXX.pt.corrupt``); without it an
    ``out_dir`` that already holds checkpoints raises :class:`ConfigError` (:func:`resume_checkpoint`).
    ``config.yaml`` is the whole ``run`` config with ``resolved`` when ``run`` is given, else ``cfg``
    alone. After every update each callback's ``on_iteration(stats)`` runs (this process's
    statistics), and ``close()`` at the end. Under torchrun every process calls
    this (``dist``, default read from the environment); rank 0 writes the files.
    """
    dist = Distributed.from_env() if dist is None else dist
    out = Path(cfg.out_dir)
    start = resume_checkpoint(out, resume)
    runner = build_runner(env, cfg, out / "tensorboard", image_augment, dist)
    runner.add_git_repo_to_log(__file__)  # the dynnav commit and diff go to tensorboard/git/
    if start is not None:
        runner.load(str(start))
        runner.alg.get_policy().reseed(derive_seed(cfg.seed, dist.rank, runner.current_learning_iteration))
        if image_augment is not None:  # the collection draws restart from a known state too
            runner.env.reseed(augment_seed(cfg.seed, dist.rank, runner.current_learning_iteration))
    writer = dist.rank == 0
    if writer:
        out.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(out)  # a checkpoint a killed run was writing
        if start is not None:
            set_aside_after(out, start)  # corrupt newer checkpoints: kept, not overwritten by this run
        if run is not None:
            run.write_yaml(out / "config.yaml", resolved or {})
        else:
            cfg.to_yaml(out / "config.yaml")
    total = cfg.num_updates(dist.world_size)
    runner.start(total)
    try:
        while runner.current_learning_iteration < total:
            stats = runner.run_iteration()
            if writer and (stats.iteration % cfg.checkpoint_every == 0 or stats.iteration == total):
                runner.save(str(checkpoint_path(out, stats.iteration)), {"train_config": cfg.to_dict()})
            for callback in callbacks:
                callback.on_iteration(stats)
    finally:
        for callback in callbacks:
            callback.close()
        runner.close()
    return runner


def build_training_env(
    config: RunConfig, scenes: SceneSet, pedestrians: int, progress: bool = True, dist: Distributed = Distributed()
):
    """The training VecNavEnv: ``train.num_envs`` NavEnvs over ``workers`` processes (this process's share).

    Episode ``e`` of env ``i`` is reset with ``scenekit.seeding.training_episode_seed(seed, i, e)``,
    ``seed`` = ``scenekit.seeding.environment_seed(run seed, rank)``.
    """
    from policies.envs.factory import ShardedEnvFactory
    from policies.envs.vec_env import VecNavEnv

    prepare_scenes(scenes, progress=progress)
    seed = environment_seed(config.train.seed, dist.rank)
    env_config = nav_env_config(
        scenes,
        config.task,
        config.depth_size,
        seed,
        pedestrians=pedestrians,
        sim=config.sim,
        pedestrian_model=config.pedestrian_model,
        episode_settings=config.episode_settings(),
    )
    num_envs = config.train.num_envs
    factory = ShardedEnvFactory(env_config, dist.rank * num_envs, dist.world_size * num_envs)
    return VecNavEnv(
        factory,
        num_envs,
        num_workers=config.workers,
        seed=seed,
        device=config.train.device,
        max_episode_length=env_config.task_settings.max_steps,
    )


def run_training(
    config: RunConfig,
    resume: bool = False,
    make_env: Callable | None = None,
    max_minutes: float | None = None,
    progress: bool = True,
    command: str = "",
) -> NavRunner | None:
    """Train one run (module docstring); returns the runner, or None when ``max_minutes`` stopped it.

    Parameters
    ----------
    config : the run.
    resume : continue from the newest checkpoint in ``config.train.out_dir`` (from scratch if none).
    make_env : ``make_env(config, scenes, pedestrians) -> VecEnv`` instead of the real environments
        (tests: the fake env); None builds :func:`build_training_env`.
    max_minutes : stop at the first checkpoint written this many minutes after the start, in (0, 1e6]
        (one process only: under torchrun the processes could stop at different updates).
    progress : show progress bars.
    command : the command line, recorded in ``config.yaml``.

    Raises
    ------
    ConfigError
        A bad scene set, a run folder with checkpoints and no ``resume``, ``max_minutes`` under torchrun.
    """
    dist = Distributed.from_env()
    if max_minutes is not None and dist.is_distributed:
        raise ConfigError("max_minutes: not supported under torchrun (processes must stop together); give steps")
    if max_minutes is not None:
        check_real("run_training", "max_minutes", max_minutes, 0, MAX_MINUTES, ConfigError, low_open=True)
    out = Path(config.train.out_dir)
    scenes = resolve_scenes(config.scenes, config.split, config.data_dir, config.num_train_scenes)
    start = resume_checkpoint(out, resume)  # before any heavy work
    stack = config.augment_stack()
    start_iteration = int(start.stem.split("_")[1]) if start is not None else 0
    steps_per_update = config.train.ppo.num_steps_per_env * config.train.num_envs * dist.world_size
    minimum = TASKS[config.task].default_pedestrians
    pedestrians = PedestrianCurriculum(None, stack.dynamic, minimum, start_iteration * steps_per_update).count
    if make_env is None:
        env = build_training_env(config, scenes, pedestrians, progress, dist)
    else:
        env = make_env(config, scenes, pedestrians)
    try:
        resolved = {
            "scenes": scenes.describe(),
            "world_size": dist.world_size,
            "steps_per_update": steps_per_update,
            "seeds": {
                "run": config.train.seed,
                "environments": [environment_seed(config.train.seed, r) for r in range(dist.world_size)],
            },
            "pedestrians": {"task_minimum": minimum, "augment": repr(stack.dynamic), "at_start": pedestrians},
            "image_augment": repr(stack.image),
            "python": platform.python_version(),
            "command": command,
        }
        curriculum = PedestrianCurriculum(env, stack.dynamic, minimum, start_iteration * steps_per_update)
        callbacks = []
        if dist.rank == 0:
            bar = ProgressBar(config.train, disable=not progress or max_minutes is not None)  # a budget has its own
            callbacks += [bar, ProgressLog(out, start_iteration, lambda: curriculum.count)]
        callbacks.append(curriculum)
        callbacks.append(StopBoxWarmup(env, config.train.stop_box_warmup_steps, start_iteration * steps_per_update))
        if max_minutes is not None:
            callbacks.append(TimeLimit(max_minutes, config.train.checkpoint_every, disable=not progress))
        image_augment = stack.image if stack.image.operators else None
        threads = torch.get_num_threads()
        collect, update = config.threads()
        torch.set_num_threads(update)
        try:
            phased = PhaseThreads(env, config.train.ppo.num_steps_per_env, collect, update)
            return train(
                phased,
                config.train,
                image_augment=image_augment,
                callbacks=callbacks,
                resume=resume,
                run=config,
                resolved=resolved,
                dist=dist,
            )
        except TimeLimitReached:
            return None
        finally:
            torch.set_num_threads(threads)
    finally:
        close = getattr(env, "close", None)
        if close is not None:
            close()
