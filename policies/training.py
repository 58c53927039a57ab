"""PPO training of dynnav policies on rsl-rl 5.5.1: settings, runner, loop, checkpoints.

Settings are three dataclasses, loadable from and to dicts / YAML (unknown keys raise
:class:`ConfigError` listing the valid ones): :class:`PPOConfig` (DD-PPO hyperparameters, the paper's),
:class:`ModelConfig` (``preset`` "paper" or "cpu", sizes) and :class:`TrainConfig` (steps, envs, seed,
output, checkpoints, device; holds the other two). ``TrainConfig.to_rsl_rl_dict()`` derives the
rsl-rl runner dict from them; nothing is written twice.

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
import math
import os
import re
import time
import types
import typing
import warnings
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Mapping, Protocol, Sequence

import numpy as np
import torch
import yaml
from tensordict import TensorDict
from tqdm import tqdm

from policies.collection import PipelinedRollout, can_pipeline
from policies.models import ENCODERS, PRECISIONS, ImageAugment, export_policy
from rsl_rl.algorithms import PPO
from rsl_rl.env import VecEnv
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.storage import RolloutStorage
from rsl_rl.utils import resolve_callable, resolve_class, resolve_obs_groups

OBS_GROUPS = ("depth", "state")
"""Observation groups the policy reads (actor and critic alike), in this order."""

PRESETS = {
    "paper": {"encoder": "resnet18", "encoder_width": 32, "visual_features": 512,
              "rnn_hidden_dim": 512, "rnn_num_layers": 2},
    "cpu": {"encoder": "nature_cnn", "encoder_width": 32, "visual_features": 256,
            "rnn_hidden_dim": 256, "rnn_num_layers": 1},
}  # fmt: skip
"""Model sizes of each ``ModelConfig.preset``."""

CAUSES = {
    "depth": "the depth sensor (a ray hitting nothing, a degenerate mesh, normalization by zero range)",
    "state": "the goal distance / heading (an infinite geodesic to a goal on another navmesh island, "
    "an unset goal) or the previous action",
    "rewards": "the reward (a geodesic distance change with an infinite geodesic, a bad success bonus)",
    "actions": "the policy network itself (weights diverged: learning rate too high or a non-finite "
    "input that reached the update)",
}


class ConfigError(ValueError):
    """A bad training setting: the message names the key, the value and the valid choices."""


class TrainingError(RuntimeError):
    """Training cannot go on (a non-finite observation, reward, action or gradient)."""


# ----- settings -----
@dataclass
class PPOConfig:
    """PPO hyperparameters (DD-PPO, Wijmans et al. 2019, used unchanged by the paper).

    Field names are rsl-rl's ``PPO`` arguments.

    Attributes
    ----------
    clip_param : ratio clip epsilon, (0, 1), default 0.2.
    num_learning_epochs : passes over each rollout, >= 1, default 2.
    num_mini_batches : minibatches per epoch (split by environment), >= 1, default 2.
    value_loss_coef : value loss weight, >= 0, default 0.5.
    entropy_coef : entropy bonus weight, >= 0, default 0.01.
    learning_rate : Adam step size, > 0, default 2.5e-4.
    max_grad_norm : gradient clipping (whole network), > 0, default 0.2.
    num_steps_per_env : rollout length in steps per environment, >= 1, default 128.
    gamma : discount per step (0.1 s), [0, 1], default 0.99.
    lam : GAE lambda, [0, 1], default 0.95.
    use_clipped_value_loss : clip the value update like the policy ratio, default True (DD-PPO).
    schedule : "fixed" (DD-PPO) or "adaptive" (rsl-rl: scale the learning rate to ``desired_kl``).
    desired_kl : target KL for the adaptive schedule, > 0, default 0.01.
    """

    clip_param: float = 0.2
    num_learning_epochs: int = 2
    num_mini_batches: int = 2
    value_loss_coef: float = 0.5
    entropy_coef: float = 0.01
    learning_rate: float = 2.5e-4
    max_grad_norm: float = 0.2
    num_steps_per_env: int = 128
    gamma: float = 0.99
    lam: float = 0.95
    use_clipped_value_loss: bool = True
    schedule: str = "fixed"
    desired_kl: float = 0.01

    def __post_init__(self) -> None:
        _check_types(self)
        _expect(self, "clip_param", 0 < self.clip_param < 1, "a number in (0, 1)")
        for name in ("num_learning_epochs", "num_mini_batches", "num_steps_per_env"):
            _expect(self, name, getattr(self, name) >= 1, "an int >= 1")
        for name in ("value_loss_coef", "entropy_coef"):
            _expect(self, name, getattr(self, name) >= 0, "a number >= 0")
        for name in ("learning_rate", "max_grad_norm", "desired_kl"):
            _expect(self, name, getattr(self, name) > 0, "a number > 0")
        for name in ("gamma", "lam"):
            _expect(self, name, 0 <= getattr(self, name) <= 1, "a number in [0, 1]")
        _expect(self, "schedule", self.schedule in ("fixed", "adaptive"), "one of ['fixed', 'adaptive']")


@dataclass
class ModelConfig:
    """Network sizes; fields left None take the ``preset``'s value (see :data:`PRESETS`).

    Attributes
    ----------
    preset : "paper" (ResNet-18 half width + 2-layer LSTM 512, for GPUs) or "cpu" (3-layer CNN
        32-64-64 + 1-layer LSTM 256, for 64x64 depth on a few CPU cores). Default "paper".
    encoder : one of :data:`policies.models.ENCODERS`.
    encoder_width : first-stage channels, even, >= 2 (ResNet base planes 32 = half width).
    visual_features : visual embedding size, >= 1.
    state_features : embedding size of the state vector, >= 1, default 64.
    rnn_hidden_dim : LSTM units, >= 1.
    rnn_num_layers : LSTM layers, >= 1.
    init_std : initial action standard deviation (actions in [-1, 1]), > 0, default 1.0.
    precision : encoder arithmetic, one of :data:`policies.models.PRECISIONS`; default "fp32" (the
        paper's). "bf16" / "auto" (bf16 where the device has it natively) run the encoder under
        autocast: on this 2-core AMX CPU the cpu preset's encoder forward is ~1.6x faster, its
        backward barely, the whole update ~10%.
    """

    preset: str = "paper"
    encoder: str | None = None
    encoder_width: int | None = None
    visual_features: int | None = None
    state_features: int = 64
    rnn_hidden_dim: int | None = None
    rnn_num_layers: int | None = None
    init_std: float = 1.0
    precision: str = "fp32"

    def __post_init__(self) -> None:
        _check_types(self)
        _expect(self, "preset", self.preset in PRESETS, f"one of {sorted(PRESETS)}")
        _expect(self, "precision", self.precision in PRECISIONS, f"one of {list(PRECISIONS)}")
        for name, value in PRESETS[self.preset].items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        _expect(self, "encoder", self.encoder in ENCODERS, f"one of {list(ENCODERS)}")
        _expect(self, "encoder_width", self.encoder_width >= 2 and self.encoder_width % 2 == 0, "an even int >= 2")
        for name in ("visual_features", "state_features", "rnn_hidden_dim", "rnn_num_layers"):
            _expect(self, name, getattr(self, name) >= 1, "an int >= 1")
        _expect(self, "init_std", self.init_std > 0, "a number > 0")

    def model_kwargs(self) -> dict:
        """Constructor arguments of :class:`policies.models.DepthLSTMModel` (all but ``preset``)."""
        kwargs = asdict(self)
        del kwargs["preset"]
        return kwargs


@dataclass
class TrainConfig:
    """One training run.

    Attributes
    ----------
    total_steps : environment steps to train for, all environments and processes together, >= 1;
        default 500M (paper). Rounded up to whole updates.
    num_envs : environments per process, >= 1 and a multiple of ``ppo.num_mini_batches``;
        default 8 (paper: 8 workers per GPU).
    seed : base seed (weights, augmentation, action noise; environments derive their own), >= 0.
    out_dir : output folder (config.yaml, tensorboard/, checkpoints/), default "runs/train".
    checkpoint_every : updates between checkpoints, >= 1, default 50 (the last update always saves).
    device : "cpu", "cuda" or "cuda:N"; under torchrun "cuda" means the process's local GPU.
    log_interval : updates between rsl-rl's console summaries, >= 0 (0: none; TensorBoard is
        written every update), default 10.
    pipelined_collection : act on one worker's envs while the others step
        (:mod:`policies.collection`) when the env has two or more workers; default True. False
        keeps rsl-rl's sequential rollout loop.
    ppo, model : :class:`PPOConfig`, :class:`ModelConfig`.
    """

    total_steps: int = 500_000_000
    num_envs: int = 8
    seed: int = 0
    out_dir: str = "runs/train"
    checkpoint_every: int = 50
    device: str = "cpu"
    log_interval: int = 10
    pipelined_collection: bool = True
    ppo: PPOConfig = field(default_factory=PPOConfig)
    model: ModelConfig = field(default_factory=ModelConfig)

    def __post_init__(self) -> None:
        _check_types(self)
        for name in ("total_steps", "num_envs", "checkpoint_every"):
            _expect(self, name, getattr(self, name) >= 1, "an int >= 1")
        for name in ("seed", "log_interval"):
            _expect(self, name, getattr(self, name) >= 0, "an int >= 0")
        _expect(self, "device", re.fullmatch(r"cpu|cuda(:\d+)?", self.device) is not None, "'cpu', 'cuda' or 'cuda:N'")
        _expect(self, "num_envs", self.num_envs % self.ppo.num_mini_batches == 0,
                f"a multiple of ppo.num_mini_batches ({self.ppo.num_mini_batches}): rsl-rl splits "
                "minibatches by environment and would drop the remainder")  # fmt: skip

    @classmethod
    def from_dict(cls, data: Mapping) -> TrainConfig:
        """Build from a (nested) mapping; unknown keys raise :class:`ConfigError`."""
        return _from_dict(cls, data, "TrainConfig")

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrainConfig:
        """Load from a YAML file holding a (nested) mapping of fields."""
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as error:
            raise ConfigError(f"{path}: cannot read a training config: {error}") from None
        try:
            return cls.from_dict({} if data is None else data)
        except ConfigError as error:
            raise ConfigError(f"{path}: {error}") from None

    def to_dict(self) -> dict:
        """Plain nested dict of every field (sizes resolved from the preset)."""
        return asdict(self)

    def to_yaml(self, path: str | Path) -> None:
        """Write :meth:`to_dict` as YAML (read back by :meth:`from_yaml`)."""
        Path(path).write_text(yaml.safe_dump(self.to_dict(), sort_keys=False))

    def num_updates(self, world_size: int = 1) -> int:
        """Updates needed for ``total_steps`` with ``world_size`` processes."""
        return math.ceil(self.total_steps / (self.ppo.num_steps_per_env * self.num_envs * world_size))

    def to_rsl_rl_dict(self, rank: int = 0) -> dict:
        """rsl-rl ``OnPolicyRunner`` configuration for process ``rank`` (seeds differ by rank)."""
        ppo = asdict(self.ppo)
        return {
            "num_steps_per_env": ppo.pop("num_steps_per_env"),
            "log_interval": self.log_interval,
            "pipelined_collection": self.pipelined_collection,
            "obs_groups": {"actor": list(OBS_GROUPS), "critic": list(OBS_GROUPS)},
            "algorithm": {"class_name": "policies.training:SharedEncoderPPO", "optimizer": "adam", **ppo},
            "actor": {"class_name": "policies.models:DepthLSTMModel", **self.model.model_kwargs(),
                      "seed": derive_seed(self.seed, rank)},
            "critic": {"class_name": "policies.models:SharedCritic"},
            "logger": "tensorboard",
        }  # fmt: skip


def _from_dict(cls: type, data: object, where: str) -> object:
    if not isinstance(data, Mapping):
        raise ConfigError(f"{where}: expected a mapping of {cls.__name__} fields, got {type(data).__name__}")
    names = [f.name for f in fields(cls)]
    unknown = sorted(str(key) for key in data if key not in names)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; valid keys: {names}")
    hints = typing.get_type_hints(cls)
    kwargs = {
        key: _from_dict(hints[key], value, f"{where}.{key}") if is_dataclass(hints[key]) else value
        for key, value in data.items()
    }
    return cls(**kwargs)


def _check_types(config: object) -> None:
    """Check (and widen int -> float) every field against its annotation."""
    hints = typing.get_type_hints(type(config))
    for item in fields(config):
        value, hint = getattr(config, item.name), hints[item.name]
        options = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
        if value is None and type(None) in options:
            continue
        kind = next(option for option in options if option is not type(None))
        if kind is float and isinstance(value, int) and not isinstance(value, bool):
            setattr(config, item.name, float(value))
        elif isinstance(value, bool) != (kind is bool) or not isinstance(value, kind):
            raise ConfigError(
                f"{type(config).__name__}.{item.name}: expected {kind.__name__}, got {value!r} ({type(value).__name__})"
            )


def _expect(config: object, name: str, ok: bool, expected: str) -> None:
    if not ok:
        raise ConfigError(f"{type(config).__name__}.{name}: expected {expected}, got {getattr(config, name)!r}")


def derive_seed(seed: int, *keys: int) -> int:
    """A 63-bit seed derived from ``seed`` and integer keys (process rank, update, ...)."""
    return int(np.random.SeedSequence([seed, *keys]).generate_state(2, np.uint64)[0] >> np.uint64(1))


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
