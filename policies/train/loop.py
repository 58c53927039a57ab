"""The training loop body: one rollout and one PPO update per call, on rsl-rl's runner.

:class:`NavRunner` is rsl-rl's ``OnPolicyRunner`` with :meth:`NavRunner.run_iteration` (one rollout +
update, returning :class:`IterationStats` for callbacks), finite checks at every step, atomic
checkpoint writes and torch.distributed on CPU (gloo) as well as CUDA (NCCL). :func:`build_runner`
makes one; :class:`PhaseThreads` gives the learner its torch threads per phase. Which checkpoints
exist, resuming and the process rank are decided by :mod:`policies.train.runner` alone.
"""

from __future__ import annotations

import contextlib
import io
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Protocol

import torch
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner

from policies.config import TrainConfig
from policies.errors import CheckpointError, ConfigError
from policies.models import ImageAugment, export_policy
from policies.train.augmentation import AugmentedObservations
from policies.train.checkpoints import read_checkpoint
from policies.train.distributed import Distributed
from policies.train.ppo import check_finite, check_observations
from policies.train.wrapper import VecEnvWrapper
from scenekit.seeding import augment_seed

__all__ = ["IterationCallback", "IterationStats", "NavRunner", "PhaseThreads", "build_runner"]


@dataclass
class IterationStats:
    """What one update did, handed to callbacks.

    Attributes
    ----------
    iteration : updates completed so far (1 after the first); total_iterations : planned updates.
    env_steps : environment steps so far, all processes.
    steps_per_second : this update's environment steps (all processes) / its wall time.
    collect_seconds, update_seconds : wall time of the rollout and of the PPO update.
    losses : rsl-rl's mean losses ("value", "surrogate", "entropy").
    mean_return : mean return of the episodes that ended in this rollout (this process), or None.
    episode : per-key mean of ``extras["log"]`` over this rollout (e.g. "success"), this process.
    diagnostics : :func:`policies.train.diagnostics.rollout_diagnostics` of this rollout (action std,
        saturation, stop probability near the goal, explained variance), this process.
    """

    iteration: int
    total_iterations: int
    env_steps: int
    steps_per_second: float
    collect_seconds: float
    update_seconds: float
    losses: dict[str, float]
    mean_return: float | None
    episode: dict[str, float]
    diagnostics: dict[str, float] = field(default_factory=dict)


class IterationCallback(Protocol):
    """An extension :func:`train` calls after every update (progress bar, curriculum, metrics)."""

    def on_iteration(self, stats: IterationStats) -> None: ...

    def close(self) -> None: ...


class NavRunner(OnPolicyRunner):
    """rsl-rl ``OnPolicyRunner`` with a per-update step, finite checks, atomic saves and gloo.

    ``current_learning_iteration`` counts completed updates (saved as ``iter`` in checkpoints).
    """

    def start(self, total_iterations: int) -> None:
        """Prepare to iterate: first observations, train mode, parameter broadcast, log writer."""
        self._obs = self.env.get_observations().to(self.device)
        check_observations(self._obs, "from get_observations()")
        self._start_iteration, self._total_iterations = self.current_learning_iteration, total_iterations
        self._episodes = _EpisodeStats(self.env.num_envs, self.device)
        self.alg.train_mode()
        if self.is_distributed:
            self.alg.broadcast_parameters()
        self.logger.init_logging_writer()

    def run_iteration(self) -> IterationStats:
        """One rollout of ``num_steps_per_env`` steps and one PPO update (call :meth:`start` first)."""
        start = time.perf_counter()
        actor = self.alg.actor
        if getattr(actor, "stop_head", None) is not None:  # TrainConfig.stop_warmup_steps, resume-safe
            done = self.current_learning_iteration * self.cfg["num_steps_per_env"] * self.env.num_envs
            actor.stop_enabled = done * self.gpu_world_size >= self.cfg.get("stop_warmup_steps", 0)
        episodes = self._episodes
        episodes.new_rollout()
        obs = self._obs

        def logged(obs, rewards, dones, extras):
            self.logger.process_env_step(rewards, dones, extras, None)
            episodes.add(rewards, dones, extras.get("log"))

        with torch.inference_mode():
            for _ in range(self.cfg["num_steps_per_env"]):
                actions = self.alg.act(obs)
                check_finite("actions", actions, "from the policy")
                obs, rewards, dones, extras = self.env.step(actions.to(self.env.device))
                check_observations(obs, "from step()")
                check_finite("rewards", rewards, "from step()")
                obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                self.alg.process_env_step(obs, rewards, dones, extras)
                logged(obs, rewards, dones, extras)
            self.alg.compute_returns(obs)
        self._obs = obs
        collected = time.perf_counter()
        if hasattr(self.alg, "decay_learning_rate"):
            self.alg.decay_learning_rate(self.current_learning_iteration, self._total_iterations)
        losses = self.alg.update()
        updated = time.perf_counter()
        self.current_learning_iteration += 1
        interval = self.cfg.get("log_interval", 1)
        loud = interval > 0 and self.current_learning_iteration % interval == 0
        with contextlib.nullcontext() if loud else contextlib.redirect_stdout(io.StringIO()):
            self.logger.log(
                it=self.current_learning_iteration - 1,
                start_it=self._start_iteration,
                total_it=self._total_iterations,
                collect_time=collected - start,
                learn_time=updated - collected,
                loss_dict=losses,
                learning_rate=self.alg.learning_rate,
                action_std=self.alg.get_policy().output_std,
                rnd_weight=None,
            )
        steps = self.cfg["num_steps_per_env"] * self.env.num_envs * self.gpu_world_size
        diagnostics = dict(getattr(self.alg, "diagnostics", {}))
        if self.logger.writer is not None:
            for key, value in diagnostics.items():
                self.logger.writer.add_scalar(f"Diagnostics/{key}", value, self.current_learning_iteration)
        return IterationStats(
            iteration=self.current_learning_iteration,
            total_iterations=self._total_iterations,
            env_steps=self.current_learning_iteration * steps,
            steps_per_second=steps / (updated - start),
            collect_seconds=collected - start,
            update_seconds=updated - collected,
            losses=losses,
            mean_return=episodes.mean_return(),
            episode=episodes.means(),
            diagnostics=diagnostics,
        )

    def learn(self, num_learning_iterations: int, init_at_random_ep_len: bool = False) -> None:
        """rsl-rl's entry point, as :meth:`run_iteration` repeated (no checkpoints: see :func:`train`)."""
        if init_at_random_ep_len:
            raise ConfigError("init_at_random_ep_len is not supported by NavRunner")
        self.start(self.current_learning_iteration + num_learning_iterations)
        for _ in range(num_learning_iterations):
            self.run_iteration()

    def save(self, path: str, infos: dict | None = None) -> None:
        """Write the checkpoint atomically: a temporary file in the same folder, then a rename."""
        saved = self.alg.save()
        saved["iter"] = self.current_learning_iteration
        saved["infos"] = infos
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        with open(temporary, "wb") as handle:
            torch.save(saved, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(temporary, path)
        self.logger.save_model(str(path), self.current_learning_iteration)

    def load(
        self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None
    ) -> dict:
        """Load a checkpoint (``map_location`` defaults to this runner's device), as rsl-rl's ``load``
        but through :func:`~policies.train.checkpoints.read_checkpoint` (tensors only, corrupt files named).

        Raises
        ------
        CheckpointError
            The file is corrupt or unreadable, or holds another model's weights ("does not fit").
        """
        loaded = read_checkpoint(path, map_location or self.device)
        try:
            load_iteration = self.alg.load(loaded, load_cfg, strict)
        except (RuntimeError, KeyError, ValueError) as error:
            raise CheckpointError(f"{path}: checkpoint does not fit this model / config: {error}") from None
        if load_iteration:
            self.current_learning_iteration = loaded["iter"]
        return loaded.get("infos")

    def export_policy_to_jit(self, path: str, filename: str = "policy.pt") -> None:
        """Save the deterministic policy (encoder included) as TorchScript: :func:`policies.models.export_policy`."""
        export_policy(self.alg.get_policy(), Path(path) / filename)

    def close(self) -> None:
        """Flush and close the TensorBoard writer."""
        if self.logger.writer is not None:
            self.logger.writer.close()

    def _configure_multi_gpu(self) -> None:
        """torch.distributed for the runner dict's ``distributed`` (:func:`build_runner`), NCCL on CUDA and
        gloo on CPU."""
        dist: Distributed = self.cfg["distributed"]
        self.gpu_world_size, self.is_distributed = dist.world_size, dist.is_distributed
        self.gpu_local_rank, self.gpu_global_rank = dist.local_rank, dist.rank
        if not self.is_distributed:
            self.cfg["multi_gpu"] = None
            return
        self.cfg["multi_gpu"] = {
            "global_rank": self.gpu_global_rank,
            "local_rank": self.gpu_local_rank,
            "world_size": self.gpu_world_size,
        }
        cuda = torch.device(self.device).type == "cuda"
        if cuda and torch.device(self.device) != torch.device(f"cuda:{self.gpu_local_rank}"):
            raise ConfigError(
                f"device {self.device!r}: process of local rank {self.gpu_local_rank} must use "
                f"'cuda:{self.gpu_local_rank}' (or 'cuda')"
            )
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(
                backend="nccl" if cuda else "gloo", rank=self.gpu_global_rank, world_size=self.gpu_world_size
            )
        if cuda:
            torch.cuda.set_device(self.gpu_local_rank)


class _EpisodeStats:
    """Returns and ``extras["log"]`` means of the episodes ending in the current rollout."""

    def __init__(self, num_envs: int, device: torch.device | str) -> None:
        self.running = torch.zeros(num_envs, device=device)  # returns so far of the running episodes
        self.new_rollout()

    def new_rollout(self) -> None:
        self.returns: list[torch.Tensor] = []
        self.logs: dict[str, list[torch.Tensor]] = {}

    def add(self, rewards: torch.Tensor, dones: torch.Tensor, log: Mapping | None) -> None:
        self.running += rewards
        ended = dones.bool()
        self.returns.append(self.running[ended])
        self.running[ended] = 0.0
        for key, value in (log or {}).items():
            self.logs.setdefault(key, []).append(torch.as_tensor(value, dtype=torch.float32).reshape(-1).cpu())

    def mean_return(self) -> float | None:
        ended = torch.cat(self.returns)
        return float(ended.mean()) if ended.numel() else None

    def means(self) -> dict[str, float]:
        return {key: float(torch.cat(values).mean()) for key, values in self.logs.items() if sum(map(len, values))}


def build_runner(
    env: VecEnv,
    cfg: TrainConfig,
    log_dir: str | Path | None = None,
    image_augment: ImageAugment | None = None,
    dist: Distributed | None = None,
) -> NavRunner:
    """A :class:`NavRunner` for ``env`` (``cfg.num_envs`` environments, groups :data:`OBS_GROUPS`).

    Weights are initialized from ``cfg.seed`` (same on every process) without touching torch's global
    generator; ``image_augment`` (e.g. ``augment.parse_stack(spec).image``) sizes the encoder, is
    drawn once per collected frame (:class:`policies.train.augmentation.AugmentedObservations` wraps
    ``env``; rollout and update see the same frame) and gives the network its evaluation transform.
    ``log_dir``: TensorBoard folder, None for no logging.
    ``dist``: this process's torchrun place (default: read from the environment).
    """
    if env.num_envs != cfg.num_envs:
        raise ConfigError(f"TrainConfig.num_envs is {cfg.num_envs} but the environment has {env.num_envs}")
    dist = Distributed.from_env() if dist is None else dist
    if image_augment is not None:  # one draw per collected frame, replayed by the update
        env = AugmentedObservations(env, image_augment, augment_seed(cfg.seed, dist.rank))
    runner_cfg = cfg.to_rsl_rl_dict(rank=dist.rank)
    runner_cfg["actor"]["image_augment"] = image_augment
    runner_cfg["distributed"] = dist
    device = dist.device(cfg.device)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        return NavRunner(env, runner_cfg, None if log_dir is None else str(log_dir), device)


class PhaseThreads(VecEnvWrapper):
    """A VecEnv wrapper that gives the learner ``collect`` torch threads during rollouts and ``update``
    threads during the PPO update.

    During a rollout the environment workers need the cores (spinning learner threads starve
    them); during the update they idle. The wrapper counts steps: before the first step of each
    rollout it sets ``collect`` threads, after the rollout's last (``steps_per_rollout``-th) step
    ``update`` threads, which hold until the next rollout (``bench/train_throughput.py`` measures the
    choice on a machine). Everything else is the wrapped env's.
    """

    def __init__(self, env, steps_per_rollout: int, collect: int, update: int) -> None:
        super().__init__(env, steps=int(steps_per_rollout), collect=int(collect), update=int(update), done=0)

    def step(self, actions):
        if self.done == 0:
            torch.set_num_threads(self.collect)
        result = self.env.step(actions)
        self._stepped()
        return result

    def _stepped(self) -> None:
        self.done += 1
        if self.done == self.steps:
            self.done = 0
            torch.set_num_threads(self.update)
