"""PPO training of dynnav policies on rsl-rl 5.5.1: settings, runner, loop, checkpoints.

Settings are three dataclasses in :mod:`policies.train_config` (re-exported here):
:class:`PPOConfig` (DD-PPO hyperparameters, the paper's), :class:`ModelConfig` (``preset`` "paper" or
"cpu", sizes, precision) and :class:`TrainConfig` (steps, envs, seed, output, checkpoints, device,
pipelined collection; holds the other two). ``TrainConfig.to_rsl_rl_dict()`` derives the rsl-rl
runner dict from them; nothing is written twice.

:func:`build_runner` returns a :class:`NavRunner` (an ``OnPolicyRunner``) running
:class:`SharedEncoderPPO`: rsl-rl's PPO over one :class:`policies.models.DepthLSTMModel` network
whose critic is a parameterless :class:`policies.models.SharedCritic` view (design in
:mod:`policies.models`). What the runner adds to rsl-rl:

- ``run_iteration()``: one rollout + update, the loop body, so :func:`train` can call extensions
  (progress bar, curricula: objects with ``on_iteration(stats)`` / ``close()``) between updates;
- finite checks on observations, rewards and actions at every step and on gradients before every
  optimizer step (:class:`TrainingError` naming the group, the environments and the likely cause);
- atomic checkpoints (temporary file + ``os.replace``): a kill never leaves a corrupt file;
- torch.distributed on CPU (gloo) as well as CUDA (NCCL): ``torchrun --nproc_per_node=N`` works
  with ``device: cpu``; rank 0 logs and checkpoints, every rank resumes from the same file.

Output layout of :func:`train`: ``OUT/config.yaml``, ``OUT/tensorboard/`` (rsl-rl's TensorBoard
scalars), ``OUT/checkpoints/model_0050.pt`` (number = completed updates).
"""
from __future__ import annotations

import contextlib
import io
import os
import re
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Protocol, Sequence

import torch
from tensordict import TensorDict
from tqdm import tqdm

from policies.collection import PipelinedRollout, can_pipeline
from policies.models import ImageAugment, export_policy
from policies.train_config import (  # noqa: F401  re-exported: the settings live there
    OBS_GROUPS, PRESETS, ConfigError, ModelConfig, PPOConfig, TrainConfig, derive_seed,
)
from rsl_rl.algorithms import PPO
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import resolve_callable, resolve_class, resolve_obs_groups

CAUSES = {
    "depth": "the depth sensor (a ray hitting nothing, a degenerate mesh, normalization by zero range)",
    "state": "the goal distance / heading (an infinite geodesic to a goal on another navmesh island, "
    "an unset goal) or the previous action",
    "rewards": "the reward (a geodesic distance change with an infinite geodesic, a bad success bonus)",
    "actions": "the policy network itself (weights diverged: learning rate too high or a non-finite "
    "input that reached the update)",
}


class TrainingError(RuntimeError):
    """Training cannot go on (a non-finite observation, reward, action or gradient)."""


# ----- finite checks -----
def check_finite(name: str, tensor: torch.Tensor, where: str) -> None:
    """Raise :class:`TrainingError` if floating ``tensor`` [num_envs, ...] holds NaN or inf."""
    if not tensor.is_floating_point():
        return
    bad = ~torch.isfinite(tensor)
    if bad.any():
        envs = bad.reshape(bad.shape[0], -1).any(dim=1).nonzero().flatten().tolist()
        raise TrainingError(
            f"{name} {where} contains NaN or inf in environment(s) {envs[:16]}"
            f"{' ...' if len(envs) > 16 else ''}; likely cause: {CAUSES.get(name, 'the environment')}"
        )


def _check_arrival(name: str, value, where: str) -> None:
    """The pipelined rollout's checks: observations with :func:`check_observations`, tensors finite."""
    if name == "observations":
        check_observations(value, where)
    else:
        check_finite(name, value, where)


def check_observations(obs: TensorDict, where: str) -> None:
    """Finite check of every observation group."""
    for group, tensor in obs.items():
        check_finite(group, tensor, where)


def _check_gradients(optimizer: torch.optim.Optimizer, args: tuple, kwargs: dict) -> None:
    """Optimizer pre-step hook: refuse a step on non-finite gradients (weights stay as they were)."""
    grads = [p.grad for group in optimizer.param_groups for p in group["params"] if p.grad is not None]
    if grads and not torch.stack([torch.isfinite(g).all() for g in grads]).all():
        raise TrainingError(
            "the PPO loss or its gradient is NaN or inf, so the update was refused; likely causes: "
            "learning rate too high, returns far beyond the value scale (reward too large), or a "
            "non-finite observation / reward in the rollout"
        )


# ----- rsl-rl algorithm and runner -----
class SharedEncoderPPO(PPO):
    """rsl-rl PPO over one actor-critic network: a ``DepthLSTMModel`` and its ``SharedCritic`` view.

    Only construction differs from rsl-rl: the critic is built from the actor (so the optimizer
    holds each parameter once and clipping covers the whole network), the observation sets of actor
    and critic must agree, and the optimizer refuses steps on non-finite gradients.
    """

    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> SharedEncoderPPO:
        """Build from the runner dict (see ``TrainConfig.to_rsl_rl_dict``); ``cfg["actor"]`` may hold
        an ``image_augment`` object, passed on as is (not copied)."""
        alg_class, alg_cfg = resolve_class(cfg["algorithm"])
        actor_cfg = dict(cfg["actor"])
        actor_class = resolve_callable(actor_cfg.pop("class_name"))
        critic_class = resolve_callable(cfg["critic"]["class_name"])
        cfg["obs_groups"] = resolve_obs_groups(obs, cfg["obs_groups"], ["actor", "critic"])
        if cfg["obs_groups"]["actor"] != cfg["obs_groups"]["critic"]:
            raise ConfigError(f"obs_groups: actor and critic share one network, so they must read the same "
                              f"groups, got {cfg['obs_groups']}")  # fmt: skip
        actor = actor_class(obs, cfg["obs_groups"], "actor", env.num_actions, **actor_cfg).to(device)
        critic = critic_class(actor)
        storage = RolloutStorage("rl", env.num_envs, cfg["num_steps_per_env"], obs, [env.num_actions], device)
        alg = alg_class(actor, critic, storage, device=device, **alg_cfg, multi_gpu_cfg=cfg["multi_gpu"])
        alg.optimizer.register_step_pre_hook(_check_gradients)
        return alg

    def update(self) -> dict[str, float]:
        """rsl-rl's update, without its warning that the (parameterless) critic has nothing to clip."""
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*empty generator, no gradient clipping", category=UserWarning)
            return super().update()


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


class IterationCallback(Protocol):
    """An extension :func:`train` calls after every update (progress bar, curriculum, metrics)."""

    def on_iteration(self, stats: IterationStats) -> None: ...

    def close(self) -> None: ...


class NavRunner(OnPolicyRunner):
    """rsl-rl ``OnPolicyRunner`` with a per-update step, finite checks, atomic saves and gloo.

    ``current_learning_iteration`` counts completed updates (saved as ``iter`` in checkpoints).
    """

    pipelined: bool = False
    """Collect with :class:`policies.collection.PipelinedRollout` (set by :meth:`start` when the env
    allows it and ``TrainConfig.pipelined_collection`` is on)."""

    def start(self, total_iterations: int) -> None:
        """Prepare to iterate: first observations, train mode, parameter broadcast, log writer."""
        self._obs = self.env.get_observations().to(self.device)
        check_observations(self._obs, "from get_observations()")
        self._start_iteration, self._total_iterations = self.current_learning_iteration, total_iterations
        self._episodes = _EpisodeStats(self.env.num_envs, self.device)
        self.pipelined = bool(self.cfg.get("pipelined_collection", False)) and can_pipeline(self.alg, self.env)
        self.alg.train_mode()
        if self.is_distributed:
            self.alg.broadcast_parameters()
        self.logger.init_logging_writer()

    def run_iteration(self) -> IterationStats:
        """One rollout of ``num_steps_per_env`` steps and one PPO update (call :meth:`start` first)."""
        start = time.perf_counter()
        episodes = self._episodes
        episodes.new_rollout()
        obs = self._obs

        def logged(obs, rewards, dones, extras):
            self.logger.process_env_step(rewards, dones, extras, None)
            episodes.add(rewards, dones, extras.get("log"))

        with torch.inference_mode():
            if self.pipelined:
                obs = PipelinedRollout(self.alg, self.env, self.device).collect(
                    obs, self.cfg["num_steps_per_env"], logged, _check_arrival)
            else:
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
        losses = self.alg.update()
        updated = time.perf_counter()
        self.current_learning_iteration += 1
        interval = self.cfg.get("log_interval", 1)
        loud = interval > 0 and self.current_learning_iteration % interval == 0
        with contextlib.nullcontext() if loud else contextlib.redirect_stdout(io.StringIO()):
            self.logger.log(it=self.current_learning_iteration - 1, start_it=self._start_iteration,
                            total_it=self._total_iterations, collect_time=collected - start,
                            learn_time=updated - collected, loss_dict=losses, learning_rate=self.alg.learning_rate,
                            action_std=self.alg.get_policy().output_std, rnd_weight=None)  # fmt: skip
        steps = self.cfg["num_steps_per_env"] * self.env.num_envs * self.gpu_world_size
        return IterationStats(
            iteration=self.current_learning_iteration, total_iterations=self._total_iterations,
            env_steps=self.current_learning_iteration * steps, steps_per_second=steps / (updated - start),
            collect_seconds=collected - start, update_seconds=updated - collected, losses=losses,
            mean_return=episodes.mean_return(), episode=episodes.means(),
        )  # fmt: skip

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

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True,
             map_location: str | None = None) -> dict:  # fmt: skip
        """Load a checkpoint (``map_location`` defaults to this runner's device)."""
        try:
            return super().load(path, load_cfg, strict, map_location or self.device)
        except (RuntimeError, KeyError) as error:
            raise ConfigError(f"{path}: checkpoint does not fit this model / config: {error}") from None

    def export_policy_to_jit(self, path: str, filename: str = "policy.pt") -> None:
        """Save the deterministic policy (encoder included) as TorchScript: :func:`policies.models.export_policy`."""
        export_policy(self.alg.get_policy(), Path(path) / filename)

    def close(self) -> None:
        """Flush and close the TensorBoard writer."""
        if self.logger.writer is not None:
            self.logger.writer.close()

    def _configure_multi_gpu(self) -> None:
        """torch.distributed from torchrun's environment, NCCL on CUDA and gloo on CPU."""
        self.gpu_world_size = int(os.getenv("WORLD_SIZE", "1"))
        self.is_distributed = self.gpu_world_size > 1
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0")) if self.is_distributed else 0
        self.gpu_global_rank = int(os.getenv("RANK", "0")) if self.is_distributed else 0
        if not self.is_distributed:
            self.cfg["multi_gpu"] = None
            return
        self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                                 "world_size": self.gpu_world_size}  # fmt: skip
        cuda = torch.device(self.device).type == "cuda"
        if cuda and torch.device(self.device) != torch.device(f"cuda:{self.gpu_local_rank}"):
            raise ConfigError(f"device {self.device!r}: process of local rank {self.gpu_local_rank} must use "
                              f"'cuda:{self.gpu_local_rank}' (or 'cuda')")  # fmt: skip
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


# ----- entry points -----
def build_runner(
    env: VecEnv, cfg: TrainConfig, log_dir: str | Path | None = None, image_augment: ImageAugment | None = None
) -> NavRunner:
    """A :class:`NavRunner` for ``env`` (``cfg.num_envs`` environments, groups :data:`OBS_GROUPS`).

    Weights are initialized from ``cfg.seed`` (same on every process) without touching torch's global
    generator; ``image_augment`` (e.g. ``augment.parse_stack(spec).image``) sizes the encoder and
    runs on the depth frames in training. ``log_dir``: TensorBoard folder, None for no logging.
    """
    if env.num_envs != cfg.num_envs:
        raise ConfigError(f"TrainConfig.num_envs is {cfg.num_envs} but the environment has {env.num_envs}")
    world_size = int(os.getenv("WORLD_SIZE", "1"))
    device = cfg.device
    if device == "cuda" and world_size > 1:
        device = f"cuda:{int(os.getenv('LOCAL_RANK', '0'))}"
    runner_cfg = cfg.to_rsl_rl_dict(rank=int(os.getenv("RANK", "0")) if world_size > 1 else 0)
    runner_cfg["actor"]["image_augment"] = image_augment
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(cfg.seed)
        return NavRunner(env, runner_cfg, None if log_dir is None else str(log_dir), device)


def checkpoint_path(out_dir: str | Path, iteration: int) -> Path:
    """``OUT/checkpoints/model_XXXX.pt`` for ``iteration`` completed updates."""
    return Path(out_dir) / "checkpoints" / f"model_{iteration:04d}.pt"


def latest_checkpoint(out_dir: str | Path) -> Path | None:
    """The checkpoint with the most updates in ``OUT/checkpoints``, or None."""
    found = [(int(m.group(1)), p) for p in (Path(out_dir) / "checkpoints").glob("model_*.pt")
             if (m := re.fullmatch(r"model_(\d+)\.pt", p.name))]  # fmt: skip
    return max(found)[1] if found else None


def train(
    env: VecEnv,
    cfg: TrainConfig,
    image_augment: ImageAugment | None = None,
    callbacks: Sequence[IterationCallback] = (),
    resume: bool = False,
) -> NavRunner:
    """Train until ``cfg.total_steps``; checkpoints every ``cfg.checkpoint_every`` updates and at the end.

    ``resume=True`` continues from the latest checkpoint in ``cfg.out_dir`` (from scratch if there
    is none); without it an ``out_dir`` that already holds checkpoints raises :class:`ConfigError`.
    After every update each callback's ``on_iteration(stats)`` runs (this process's statistics), and
    ``close()`` at the end. Under torchrun every process calls this; rank 0 writes the files.
    """
    out = Path(cfg.out_dir)
    latest = latest_checkpoint(out)
    if latest is not None and not resume:
        raise ConfigError(f"{out} already holds checkpoints (latest {latest.name}); resume or pick another out_dir")
    runner = build_runner(env, cfg, out / "tensorboard", image_augment)
    runner.add_git_repo_to_log(__file__)  # the dynnav commit and diff go to tensorboard/git/
    if resume and latest is not None:
        runner.load(str(latest))
        runner.alg.get_policy().reseed(derive_seed(cfg.seed, runner.gpu_global_rank, runner.current_learning_iteration))
    writer = runner.gpu_global_rank == 0
    if writer:
        out.mkdir(parents=True, exist_ok=True)
        cfg.to_yaml(out / "config.yaml")
    total = cfg.num_updates(runner.gpu_world_size)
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


class ProgressBar:
    """tqdm bar over environment steps showing steps/s, success rate and mean return.

    Parameters
    ----------
    cfg : the run's settings (for the total); disable : no bar (e.g. on ranks other than 0).
    """

    def __init__(self, cfg: TrainConfig, disable: bool = False) -> None:
        self.bar = tqdm(total=cfg.total_steps, unit="step", unit_scale=True, dynamic_ncols=True, disable=disable)

    def on_iteration(self, stats: IterationStats) -> None:
        """Advance to ``stats.env_steps`` and show the latest figures."""
        self.bar.update(min(stats.env_steps, self.bar.total) - self.bar.n)
        postfix = {"steps/s": f"{stats.steps_per_second:.0f}"}
        if "success" in stats.episode:
            postfix["success"] = f"{stats.episode['success']:.2f}"
        if stats.mean_return is not None:
            postfix["return"] = f"{stats.mean_return:.2f}"
        self.bar.set_postfix(postfix, refresh=False)

    def close(self) -> None:
        """Close the bar."""
        self.bar.close()
