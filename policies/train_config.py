"""Training settings: :class:`PPOConfig`, :class:`ModelConfig` and :class:`TrainConfig` dataclasses.

Plain dataclasses with the paper's defaults (DD-PPO hyperparameters), loadable from and to dicts /
YAML; unknown keys and wrong types raise :class:`ConfigError` naming the key and the valid choices.
``TrainConfig.to_rsl_rl_dict()`` derives the rsl-rl runner dict; :mod:`policies.training` runs it.
"""
from __future__ import annotations

import math
import re
import types
import typing
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Mapping

import numpy as np
import yaml

from policies.models import ENCODERS, PRECISIONS
from scenekit.settings import checked_keys

OBS_GROUPS = ("depth", "state")
"""Observation groups the policy reads (actor and critic alike), in this order."""

PRESETS = {
    "paper": {"encoder": "resnet18", "encoder_width": 32, "visual_features": 512,
              "rnn_hidden_dim": 512, "rnn_num_layers": 2},
    "cpu": {"encoder": "nature_cnn", "encoder_width": 32, "visual_features": 256,
            "rnn_hidden_dim": 256, "rnn_num_layers": 1},
}  # fmt: skip
"""Model sizes of each ``ModelConfig.preset``."""


class ConfigError(ValueError):
    """A bad training setting: the message names the key, the value and the valid choices."""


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
        backward barely, the whole update 10-20%; end to end 625 against 577 steps/s
        (``bench/train_throughput.py --repeats 3``). Learning under bf16 has had one 30-minute
        run (``bench/learning.py --precision bf16``), too little to compare with fp32.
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
    data = checked_keys(data, cls, ConfigError, where)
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
