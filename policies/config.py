"""All settings of a ``policies`` run, as plain dataclasses with the paper's defaults; no torch import.

- :class:`PPOConfig` - PPO hyperparameters (DD-PPO's, the paper's);
- :class:`ModelConfig` - network sizes from a preset, action std, precision;
- :class:`TrainConfig` - steps, environments, seed, output folder, checkpoints, device; holds the two above;
- :class:`RunConfig` - what to train on (task, scenes, split, augmentation, depth size, workers) and
  a TrainConfig: the whole ``policies train`` run, written to ``OUT/config.yaml``::

      task: pointnav            # policies.envs.tasks.TASKS
      scenes: procgen-mini      # a dataset card (name or .yaml) or a folder of meshes
      split: train
      num_train_scenes: null    # the first K scenes of the split (the paper's 1..72 sweep)
      augment: dyn:6+crop       # augment.parse_stack spec, canonical form
      preset: cpu               # a key of PRESETS
      depth_size: 64            # depth frames are depth_size x depth_size pixels
      workers: 2                # environment worker processes (0: in the learner process)
      learner_threads: null     # torch threads of the learner; null: per phase (policies.train.loop.PhaseThreads)
      data_dir: runs/data       # generated scenes and navmesh caches
      train: {...}              # TrainConfig.to_dict()
      resolved: {...}           # written for the record (scene files, pedestrians, versions); not read

  and read back by ``policies train --config FILE`` and ``--resume`` (``resolved`` is ignored).

:data:`PRESETS` is the one preset table: each preset's model sizes and the run fields it decides
(``depth_size``, ``workers``, ``train.num_envs``, ``train.checkpoint_every``, ``train.total_steps``,
``train.log_interval``); :func:`preset_defaults` gives the latter as a nested dict.

Unknown keys and wrong types raise :class:`policies.errors.ConfigError` naming the key and the valid
choices. ``TrainConfig.to_rsl_rl_dict()`` derives the rsl-rl runner dict (:mod:`policies.train`).
"""

from __future__ import annotations

import copy
import math
import os
import re
import types
import typing
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from pathlib import Path
from typing import Mapping

import yaml

from policies.envs.tasks import TASKS
from policies.errors import ConfigError
from scenekit.seeding import derive_seed
from scenekit.settings import check_int, checked_keys, yaml_read_problem

AUX_TASKS = ("inverse_dynamics", "cpca", "stop", "stop_box")
"""Auxiliary tasks ``ModelConfig.aux`` may name (:mod:`policies.models.auxiliary`)."""


def parse_aux(spec: str) -> tuple[str, ...]:
    """The task names of a comma-separated ``spec`` ("" or "none": no task); ValueError names a bad one."""
    names = tuple(part.strip() for part in spec.split(",") if part.strip() and part.strip() != "none")
    for name in names:
        if name not in AUX_TASKS:
            raise ValueError(f"unknown auxiliary task {name!r}; valid: {', '.join(AUX_TASKS)}")
    if len(set(names)) != len(names):
        raise ValueError(f"auxiliary task named twice in {spec!r}")
    return names


ACTION_MEANS = ("linear", "tanh")
"""Valid ``ModelConfig.action_mean`` values."""

SCHEDULES = ("fixed", "linear", "adaptive")
"""Valid ``PPOConfig.schedule`` values (learning-rate schedules)."""

ENCODERS = ("resnet18", "nature_cnn")
"""Valid ``ModelConfig.encoder`` names (built by :func:`policies.models.build_encoder`)."""

PRECISIONS = ("auto", "fp32", "bf16")
"""Encoder arithmetic: ``fp32``; ``bf16`` (autocast, fp32 weights and everything after the
encoder); ``auto`` = bf16 where the device computes it natively (CPUs with AVX-512 BF16 / AMX,
CUDA GPUs that support it), fp32 elsewhere."""

OBS_GROUPS = ("depth", "state")
"""Observation groups the policy reads (actor and critic alike), in this order."""

MIN_DEPTH_SIZE = 36
"""Smallest depth frame side the encoders take (the nature CNN's 8/4/3 kernels), pixels."""

MAX_STEPS = 10**12
"""Most environment steps a run may take (2000x the paper's 500M; rsl-rl's ETA overflows far beyond)."""

INT_RANGES = {
    # TrainConfig
    "total_steps": (1, MAX_STEPS),
    "num_envs": (1, 1024),
    "seed": (0, 2**32 - 1),
    "checkpoint_every": (1, 10**9),
    "log_interval": (0, 10**9),
    "stop_warmup_steps": (0, MAX_STEPS),
    "stop_box_warmup_steps": (0, MAX_STEPS),
    # PPOConfig
    "num_learning_epochs": (1, 10**4),
    "num_mini_batches": (1, 1024),
    "num_steps_per_env": (1, 10**6),
    # RunConfig
    "depth_size": (MIN_DEPTH_SIZE, 1024),
    "workers": (0, 1024),
    "num_train_scenes": (1, 10**6),
    "learner_threads": (1, 1024),
    # policies eval / select (policies.evaluate.request.EvalRequest)
    "episodes": (1, 10**6),
    "pedestrians": (0, 100),  # NavEnvConfig.pedestrians' range
    "plots": (0, 10**6),
    "average_last": (0, 10**6),
    "video": (0, 10**6),
}
"""Accepted ``[low, high]`` of every integer setting, by field name: checked by the settings'
``__post_init__`` and, naming the option, by the command line (:mod:`policies.cli`)."""

MAX_MINUTES = 10**6
"""Longest time budget of a run (``policies train --max-minutes``), minutes."""

PRESETS = {
    "cpu": {
        "model": {
            "encoder": "nature_cnn",
            "encoder_width": 32,
            "visual_features": 256,
            "rnn_hidden_dim": 256,
            "rnn_num_layers": 1,
            # the paper's action head. Measured against it at equal steps (1.3M, seed 0, README
            # "Learning recipe"): a tanh mean with init std 0.5 (0.45 vs 0.63 val1 success) and
            # habitat's head (tanh mean, state-dependent std) both learned slower
            "init_std": 1.0,
            "action_mean": "linear",
            # the paper's stop (velocities inside the box) and inputs. The learned stop
            # (stop_prob > 0, goal_proximity, aux "stop", stop_warmup_steps) is opt-in until it
            # beats this head at equal steps: results/learning/stop_head.md
            "stop_prob": 0.0,
            "goal_proximity": 0.0,
            "aux": "",
            "aux_coef": 0.1,
            # beyond the paper (issue 13's run R; the stop head's Gaussian keeps 1 and 0, ModelConfig):
            # Adam moves the log std 10x faster, so the std can fall (run J: 1.0 -> 0.46 in 1.3M steps,
            # where the paper's head moved it to 0.93), and a floor of 0.2 keeps the stop box sampled near
            # the goal (run K seed 1 collapsed under a std of 0.12)
            "log_std_scale": 10.0,
            "min_std": 0.2,
        },
        "run": {"depth_size": 64, "workers": 2},
        "train": {
            "num_envs": 16,
            "checkpoint_every": 10,
            # issue 13's run R: 2.4M steps are ~57 minutes at 700 steps/s on 2 cores; the linear rate
            # decay below runs over them
            "total_steps": 2_400_000,
            # beyond the paper: the stop box ends nothing for the first 200k steps. Without it the
            # recipe collapsed into stopping at once by 320k steps (run L), while the value of going
            # on was still negative
            "stop_box_warmup_steps": 200_000,
            "log_interval": 0,
            "ppo": {
                # departs from DD-PPO: rsl-rl's internals, which the cpu preset has always trained with
                "normalize_advantage": True,
                "half_squared_value_loss": False,
                "adam_eps": 1e-8,
                # departs from DD-PPO (run R): 4x its rate (its KL per update was 0.003-0.005, run K),
                # decaying linearly to 0 (habitat's use_linear_lr_decay), and a tenth of its entropy
                # bonus (run I)
                "learning_rate": 1e-3,
                "schedule": "linear",
                "entropy_coef": 1e-3,
            },
        },
    },
    "paper": {
        "model": {
            "encoder": "resnet18",
            "encoder_width": 32,
            "visual_features": 512,
            "rnn_hidden_dim": 512,
            "rnn_num_layers": 2,
            "init_std": 1.0,
            "action_mean": "linear",
            "stop_prob": 0.0,  # the paper's: velocities inside the stop box are the only stop
            "goal_proximity": 0.0,  # the paper's inputs: goal distance and heading as they are
            "aux": "",  # no auxiliary task (the paper's)
            "aux_coef": 0.1,
            "log_std_scale": 1.0,  # rsl-rl's Gaussian: the paper's head
            "min_std": 0.0,
        },
        "run": {"depth_size": 128, "workers": None},
        "train": {"num_envs": 8, "checkpoint_every": 50, "total_steps": 500_000_000, "log_interval": 0},
    },
}
"""The presets: ``model`` the :class:`ModelConfig` sizes, ``run`` / ``train`` the :class:`RunConfig`
and :class:`TrainConfig` fields the preset decides unless given (``workers`` None: one per CPU core,
at most ``num_envs``). "paper": the paper's network (ResNet-18 GroupNorm + 2-layer LSTM 512) and
DD-PPO's 8 envs per GPU; "cpu": a 3-layer CNN + LSTM 256 on 64x64 depth for 2 CPU cores, trained
with issue 13's run R (its departures from DD-PPO are commented above). Measured learning of the cpu
preset (procgen-scan, 8 training scenes, 2.4M steps, 3 seeds, selection on 100 val1 episodes): val2
success 0.59 +- 0.08 (SPL 0.50; results/learning/guard_and_average.md).

Measured speed (README "Training speed"; 2-core AMD EPYC, AVX2, fp32): the cpu preset trains at
about 660 environment steps/s end to end (``bench/train_throughput.py``), its learner alone at
about 1,270 (``bench/learner_throughput.py``); on a 2-core EPYC with AVX-512 and native bf16, about
960-1,030 end to end and 2,100-2,800 for the learner, bf16 1.01x fp32 end to end (bound by the
environment) and 48x48 depth 1.41x (but val2 0.41 against 0.59 at equal steps:
results/learning/depth48.md). The paper preset is meant for GPUs
(``bench/device_learner.sh``); its speed was not measured there."""


@dataclass
class PPOConfig:
    """PPO hyperparameters (DD-PPO, Wijmans et al. 2019, used unchanged by the paper).

    Field names are rsl-rl's ``PPO`` arguments.

    Attributes
    ----------
    clip_param : ratio clip epsilon, (0, 1), default 0.2.
    num_learning_epochs : passes over each rollout, in [1, 1e4], default 2.
    num_mini_batches : minibatches per epoch (split by environment), in [1, 1024], default 2.
    value_loss_coef : value loss weight, >= 0, default 0.5.
    entropy_coef : entropy bonus weight, >= 0, default 0.01.
    learning_rate : Adam step size, > 0, default 2.5e-4.
    max_grad_norm : gradient clipping (whole network), > 0, default 0.2.
    num_steps_per_env : rollout length in steps per environment, in [1, 1e6], default 128.
    gamma : discount per step (0.1 s), [0, 1], default 0.99.
    lam : GAE lambda, [0, 1], default 0.95.
    use_clipped_value_loss : clip the value update like the policy ratio, default True (DD-PPO).
    schedule : learning-rate schedule: "fixed" (DD-PPO), "linear" (decay to 0 over the run, habitat's
        ``use_linear_lr_decay``) or "adaptive" (rsl-rl: scale the rate to ``desired_kl``).
    desired_kl : target KL for the adaptive schedule, > 0, default 0.01.
    normalize_advantage : standardize the rollout's advantages (rsl-rl always does); default False,
        DD-PPO's ``use_normalized_advantage: False``.
    half_squared_value_loss : the value loss is 0.5 x the (clipped) squared error, as habitat-lab's
        ``ppo.py`` (rsl-rl drops the 0.5); default True.
    adam_eps : Adam's epsilon, > 0; default 1e-5 (DD-PPO's ``eps``; torch's default is 1e-8).

    The defaults are DD-PPO's (habitat-lab ``ddppo_pointnav.yaml`` and ``ppo.py``), the paper's
    "same learning hyperparameters"; where rsl-rl's internals differ (advantage normalization, the
    value loss's 0.5, Adam's epsilon) the fields above restore DD-PPO's.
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
    normalize_advantage: bool = False
    half_squared_value_loss: bool = True
    adam_eps: float = 1e-5

    def __post_init__(self) -> None:
        _check_types(self)
        _expect(self, "clip_param", 0 < self.clip_param < 1, "a number in (0, 1)")
        for name in ("num_learning_epochs", "num_mini_batches", "num_steps_per_env"):
            _check_range(self, name)
        for name in ("value_loss_coef", "entropy_coef"):
            _expect(self, name, getattr(self, name) >= 0, "a number >= 0")
        for name in ("learning_rate", "max_grad_norm", "desired_kl", "adam_eps"):
            _expect(self, name, getattr(self, name) > 0, "a number > 0")
        for name in ("gamma", "lam"):
            _expect(self, name, 0 <= getattr(self, name) <= 1, "a number in [0, 1]")
        _expect(self, "schedule", self.schedule in SCHEDULES, f"one of {list(SCHEDULES)}")


_GAUSSIAN_STD = {"log_std_scale": 1.0, "min_std": 0.0}
"""rsl-rl's Gaussian std settings, which a stop head (``ModelConfig.stop_prob`` > 0) keeps in every preset."""


@dataclass
class ModelConfig:
    """Network sizes; fields left None take the ``preset``'s value (see :data:`PRESETS`).

    Attributes
    ----------
    preset : "paper" (ResNet-18 half width + 2-layer LSTM 512, for GPUs) or "cpu" (3-layer CNN
        32-64-64 + 1-layer LSTM 256, for 64x64 depth on a few CPU cores). Default "paper".
    encoder : one of :data:`ENCODERS`.
    encoder_width : first-stage channels, even, >= 2 (ResNet base planes 32 = half width).
    visual_features : visual embedding size, >= 1.
    state_features : embedding size of the state vector, >= 1, default 64.
    rnn_hidden_dim : LSTM units, >= 1.
    rnn_num_layers : LSTM layers, >= 1.
    init_std : initial action standard deviation (actions in [-1, 1]), > 0 (paper preset 1.0).
    action_mean : "linear" (the paper's: the actor head's output is the Gaussian's mean) or "tanh"
        (the mean is ``tanh`` of it, so it stays inside the [-1, 1] action box the env clips to).
    log_std_scale : > 0; paper preset 1 (the paper's head), cpu preset 10. Beyond the paper: the learned log std is
        ``log_std_scale x`` its parameter, so Adam moves it ``log_std_scale`` times faster than the
        other weights (with the 2.5e-4 rate the std moved from 1.0 to 0.96 in 540k steps even with
        the entropy bonus cut to 0.001: ``results/learning/entropy.md``). Only with ``stop_prob`` 0: left
        None with a stop head it is 1 in both presets.
    min_std : the action std's floor, in [0, 1); paper preset 0 (the paper's head: rsl-rl's clamp at 1e-6),
        cpu preset 0.2.
        Beyond the paper: the log std is clamped at ``log(min_std)``, so training keeps sampling the
        stop box near the goal (with a std of ~0.12 a near-goal mean drifting 0.2 out of the box
        cuts the per-step stop probability to ~0.02% and with it every success and the signal that
        would pull the mean back: results/learning/guard_and_average.md). Only with ``stop_prob`` 0: left
        None with a stop head it is 0 in both presets.
    stop_prob : 0 (the paper's: the agent stops only by velocities inside the stop box) or, beyond the
        paper, the initial probability in (0, 1) of a learned stop action (a stop logit head; the stop
        reaches the env as zero velocities, inside the paper's box: :mod:`policies.models.distributions`).
    goal_proximity : 0 (the paper's) or, beyond the paper, a length scale in m (> 0): the state
        embedding also reads exp(-goal distance / scale), steep near the 0.2 m success radius.
    aux : auxiliary tasks beyond the paper (Ye et al. 2020), comma-separated (paper preset: none;
        cpu preset: none):
        "inverse_dynamics", "cpca", "stop" (:mod:`policies.models.auxiliary`; "stop" needs ``stop_prob > 0``),
        "stop_box" (the paper's head: the Gaussian's mean is pulled into the stop box near the goal);
        default "" (none, the paper's).
    aux_coef : weight of each auxiliary loss in the PPO loss, > 0 (both presets 0.1).
    aux_stop_radius : goal distance (m, > 0) under which the "stop" and "stop_box" tasks' target is "stop"; default
        0.2, the paper's success radius (a smaller one puts the learned boundary's soft edge inside it).
    precision : the network's arithmetic, one of :data:`PRECISIONS`; default "fp32" (the paper's).
        "bf16" / "auto" (bf16 where the device has it natively) run the whole network (encoder,
        fully connected layers, LSTM, heads) under bfloat16 autocast with fp32 master weights, an
        fp32 loss and an fp32 LSTM state between steps (``bench/train_throughput.py`` measures the
        gain on a machine: on an AVX2 CPU without native bf16 it is a 6x slowdown, so "auto" is fp32 there).
    """

    preset: str = "paper"
    encoder: str | None = None
    encoder_width: int | None = None
    visual_features: int | None = None
    state_features: int = 64
    rnn_hidden_dim: int | None = None
    rnn_num_layers: int | None = None
    init_std: float | None = None
    action_mean: str | None = None
    log_std_scale: float | None = None
    min_std: float | None = None
    stop_prob: float | None = None
    goal_proximity: float | None = None
    aux: str | None = None
    aux_coef: float | None = None
    aux_stop_radius: float = 0.2
    precision: str = "fp32"

    def __post_init__(self) -> None:
        _check_types(self)
        _expect(self, "preset", self.preset in PRESETS, f"one of {sorted(PRESETS)}")
        _expect(self, "precision", self.precision in PRECISIONS, f"one of {list(PRECISIONS)}")
        preset = PRESETS[self.preset]["model"]
        stop_head = (preset["stop_prob"] if self.stop_prob is None else self.stop_prob) > 0
        # a stop head's Gaussian is rsl-rl's (the std settings below need stop_prob 0)
        for name, value in ({**preset, **_GAUSSIAN_STD} if stop_head else preset).items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        _expect(self, "encoder", self.encoder in ENCODERS, f"one of {list(ENCODERS)}")
        _expect(self, "encoder_width", self.encoder_width >= 2 and self.encoder_width % 2 == 0, "an even int >= 2")
        for name in ("visual_features", "state_features", "rnn_hidden_dim", "rnn_num_layers"):
            _expect(self, name, getattr(self, name) >= 1, "an int >= 1")
        _expect(self, "init_std", self.init_std > 0, "a number > 0")
        _expect(self, "action_mean", self.action_mean in ACTION_MEANS, f"one of {list(ACTION_MEANS)}")
        _expect(self, "stop_prob", 0 <= self.stop_prob < 1, "a number in [0, 1)")
        _expect(self, "log_std_scale", self.log_std_scale > 0, "a number > 0")
        _expect(self, "min_std", 0 <= self.min_std < 1, "a number in [0, 1)")
        _expect(self, "min_std", self.min_std == 0 or self.stop_prob == 0, "0 with a stop head (stop_prob > 0)")
        _expect(
            self, "log_std_scale", self.log_std_scale == 1 or self.stop_prob == 0, "1 with a stop head (stop_prob > 0)"
        )
        _expect(self, "goal_proximity", self.goal_proximity >= 0, "a length in m >= 0")
        _expect(self, "aux_coef", self.aux_coef > 0, "a number > 0")
        _expect(self, "aux_stop_radius", self.aux_stop_radius > 0, "a length in m > 0")
        try:
            names = parse_aux(self.aux)
        except ValueError:
            names = None
        _expect(self, "aux", names is not None, f"comma-separated names of {list(AUX_TASKS)}, each once, or ''")
        self.aux = ",".join(names)
        _expect(
            self, "aux", "stop" not in names or self.stop_prob > 0, "no 'stop' task without a stop head (stop_prob > 0)"
        )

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
    total_steps : environment steps to train for, all environments and processes together, in [1, 1e12];
        default 500M (paper). Rounded up to whole updates.
    num_envs : environments per process, in [1, 1024] and a multiple of ``ppo.num_mini_batches``;
        default 8 (paper: 8 workers per GPU).
    seed : base seed (weights, augmentation, action noise; environments derive their own), in [0, 2^32 - 1].
    out_dir : output folder (config.yaml, tensorboard/, checkpoints/), not empty, default "runs/train".
    checkpoint_every : updates between checkpoints, in [1, 1e9], default 50 (the last update always saves).
    device : "cpu", "cuda" or "cuda:N"; under torchrun "cuda" means the process's local GPU.
    log_interval : updates between rsl-rl's console summaries, in [0, 1e9] (0: none; TensorBoard is
        written every update), default 10.
    stop_warmup_steps : with a learned stop (``model.stop_prob > 0``), the environment steps before
        it is on, in [0, 1e12], default 0. Until then the stop head neither stops nor learns (the agent
        stops only through the velocities' box, as the paper's), so it is not learned while the
        value of going on is still negative (an untrained agent pays the backward / collision
        penalties, and stopping at once would then look best).
    stop_box_warmup_steps : the environment steps before the velocities' stop box ends an episode,
        in [0, 1e12], default 0 (the paper: from the start). Until then an action inside the box
        drives slowly (``NavEnv.set_stop_enabled``), so no episode ends by a stop and none succeeds.
        Beyond the paper: a guard against the early collapse into stopping at once
        (results/learning/learning_rate.md, run L), which the same argument explains for the paper's head.
    ppo, model : :class:`PPOConfig`, :class:`ModelConfig`.
    """

    total_steps: int = 500_000_000
    num_envs: int = 8
    seed: int = 0
    out_dir: str = "runs/train"
    checkpoint_every: int = 50
    device: str = "cpu"
    log_interval: int = 10
    stop_warmup_steps: int = 0
    stop_box_warmup_steps: int = 0
    ppo: PPOConfig = field(default_factory=PPOConfig)
    model: ModelConfig = field(default_factory=ModelConfig)

    def __post_init__(self) -> None:
        _check_types(self)
        for name in (
            "total_steps",
            "num_envs",
            "checkpoint_every",
            "seed",
            "log_interval",
            "stop_warmup_steps",
            "stop_box_warmup_steps",
        ):
            _check_range(self, name)
        _expect(self, "out_dir", bool(self.out_dir), "a folder name")
        _expect(self, "device", re.fullmatch(r"cpu|cuda(:\d+)?", self.device) is not None, "'cpu', 'cuda' or 'cuda:N'")
        _expect(
            self,
            "num_envs",
            self.num_envs % self.ppo.num_mini_batches == 0,
            f"a multiple of ppo.num_mini_batches ({self.ppo.num_mini_batches}): rsl-rl splits "
            "minibatches by environment and would drop the remainder",
        )

    @classmethod
    def from_dict(cls, data: Mapping) -> TrainConfig:
        """Build from a (nested) mapping; unknown keys raise :class:`ConfigError`."""
        return _from_dict(cls, data, "TrainConfig")

    @classmethod
    def from_yaml(cls, path: str | Path) -> TrainConfig:
        """Load from a YAML file holding a (nested) mapping of fields."""
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
            raise ConfigError(f"{path}: cannot read a training config: {yaml_read_problem(error)}") from None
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
            "stop_warmup_steps": self.stop_warmup_steps,
            "obs_groups": {"actor": list(OBS_GROUPS), "critic": list(OBS_GROUPS)},
            "algorithm": {"class_name": "policies.train.ppo:SharedEncoderPPO", "optimizer": "adam", **ppo},
            "actor": {
                "class_name": "policies.models.actor_critic:DepthLSTMModel",
                **self.model.model_kwargs(),
                "seed": derive_seed(self.seed, rank),
            },
            "critic": {"class_name": "policies.models.actor_critic:SharedCritic"},
            "logger": "tensorboard",
        }


def _from_dict(cls: type, data: object, where: str) -> object:
    data = checked_keys(data, cls, ConfigError, where)
    hints = typing.get_type_hints(cls)
    kwargs = {
        key: _from_dict(hints[key], value, f"{where}.{key}") if is_dataclass(hints[key]) else value
        for key, value in data.items()
    }
    return cls(**kwargs)


def _check_types(config: object) -> None:
    """Check (and widen int -> float) every field against its annotation; floats must be finite."""
    hints = typing.get_type_hints(type(config))
    for item in fields(config):
        value, hint = getattr(config, item.name), hints[item.name]
        options = typing.get_args(hint) if isinstance(hint, types.UnionType) else (hint,)
        if value is None and type(None) in options:
            continue
        kind = next(option for option in options if option is not type(None))
        if kind is float and isinstance(value, (int, float)) and not isinstance(value, bool):
            if not (abs(value) < 1e308 and math.isfinite(value)):
                raise ConfigError(f"{type(config).__name__}.{item.name}: expected a finite number, got {value!r}")
            setattr(config, item.name, float(value))
        elif isinstance(value, bool) != (kind is bool) or not isinstance(value, kind):
            raise ConfigError(
                f"{type(config).__name__}.{item.name}: expected {kind.__name__}, got {value!r} ({type(value).__name__})"
            )


def _check_range(config: object, name: str) -> None:
    """The int field ``name`` of ``config`` lies in :data:`INT_RANGES` ``[name]``."""
    low, high = INT_RANGES[name]
    check_int(type(config).__name__, name, getattr(config, name), low, high, ConfigError)


def _expect(config: object, name: str, ok: bool, expected: str) -> None:
    if not ok:
        raise ConfigError(f"{type(config).__name__}.{name}: expected {expected}, got {getattr(config, name)!r}")


def preset_defaults(preset: str) -> dict:
    """Run-config fields a preset decides (a nested dict: :data:`PRESETS` ``run`` and ``train``)."""
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; valid presets: {sorted(PRESETS)}")
    values = {**copy.deepcopy(PRESETS[preset]["run"]), "train": copy.deepcopy(PRESETS[preset]["train"])}
    if values["workers"] is None:
        values["workers"] = min(os.cpu_count() or 1, values["train"]["num_envs"])
    values["preset"] = preset
    values["train"]["model"] = {"preset": preset}  # the sizes and action settings follow from it
    return values


@dataclass
class RunConfig:
    """One training run (module docstring).

    Attributes
    ----------
    task : one of ``policies.envs.tasks.TASKS`` ("pointnav", "socialnav"), default "pointnav".
    scenes : dataset card name / path (``datasets/*.yaml``) or a folder of mesh files.
    split : split of the card (e.g. "train"); for a folder, its sub-folder of that name if present.
    num_train_scenes : use only the first K scenes of the split (sorted ids), in [1, 1e6]; None: all.
    augment : augmentation spec (``augment.parse_stack``); "none" for none.
    preset : "cpu" or "paper" (``ModelConfig.preset``; ``train.model.preset`` must agree).
    depth_size : depth frame side, pixels, 36..1024.
    workers : environment worker processes, in [0, 1024] (0: environments step in the learner process).
    learner_threads : torch intra-op threads of the learner process in both phases, in [1, 1024]; None: the
        cores the workers leave (at least 1) during rollouts and every core during updates
        (:class:`policies.train.loop.PhaseThreads`).
    data_dir : folder of generated scenes (``DATA/<card>/``) and navmesh caches.
    sim : the motion model, "kinematic" (Habitat-like sliding, the paper's training) or "dynamic" (the
        iGibson-like wheeled robot, its camera and objects: ``policies.envs.scenes.nav_env_config``).
    pedestrian_model : "paper" (back-and-forth walkers, the augmentation) or "orca" (``crowd.orca``).
    max_geodesic : longest start-goal geodesic of the training episodes, meters, above
        ``EpisodeSettings.min_geodesic`` (1 m); None: Habitat's 30 m (``scenekit.EpisodeSettings``).
        Beyond the paper: 500 steps at 0.5 m/s drive at most 25 m, so a cap matches the routes to what
        an episode can drive. It shapes training only; evaluations pick their own (``policies eval
        --max-geodesic``), so fixed evaluation episodes stay the same whatever the run trained on.
    train : the PPO run (``train.out_dir`` is the run folder).
    """

    train: TrainConfig
    task: str = "pointnav"
    scenes: str = "procgen-mini"
    split: str = "train"
    num_train_scenes: int | None = None
    augment: str = "none"
    preset: str = "cpu"
    depth_size: int = 64
    workers: int = 2
    learner_threads: int | None = None
    data_dir: str = "runs/data"
    sim: str = "kinematic"
    pedestrian_model: str = "paper"
    max_geodesic: float | None = None

    def __post_init__(self) -> None:
        from crowd.orca import PEDESTRIAN_MODELS
        from policies.envs.dynamic_robot import SIMS

        for name, choices in (("sim", SIMS), ("pedestrian_model", PEDESTRIAN_MODELS)):
            if getattr(self, name) not in choices:
                raise ConfigError(f"unknown {name} {getattr(self, name)!r}; valid: {', '.join(choices)}")
        if not isinstance(self.train, TrainConfig):
            raise ConfigError(f"RunConfig.train: expected a TrainConfig, got {type(self.train).__name__}")
        if self.task not in TASKS:
            raise ConfigError(f"unknown task {self.task!r}; valid tasks: {list(TASKS)}")
        if self.preset not in PRESETS:
            raise ConfigError(f"unknown preset {self.preset!r}; valid presets: {sorted(PRESETS)}")
        if self.train.model.preset != self.preset:
            raise ConfigError(
                f"preset {self.preset!r} but train.model.preset is {self.train.model.preset!r}; give one preset"
            )
        for name in ("scenes", "split", "augment", "data_dir"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ConfigError(f"RunConfig.{name}: expected a non-empty string, got {getattr(self, name)!r}")
        for name in ("depth_size", "workers", "num_train_scenes", "learner_threads"):
            if getattr(self, name) is not None or name in ("depth_size", "workers"):
                _check_range(self, name)
        if self.max_geodesic is not None:
            self.max_geodesic = check_max_geodesic("RunConfig", self.max_geodesic)
        stack = self.augment_stack()
        self.augment = str(stack)
        most = INT_RANGES["pedestrians"][1]
        if stack.dynamic is not None and stack.dynamic.peak > most:
            raise ConfigError(
                f"augment {self.augment!r}: at most {most} pedestrians an episode (NavEnvConfig.pedestrians), "
                f"got up to {stack.dynamic.peak}"
            )
        seen = stack.image.output_shape((1, self.depth_size, self.depth_size))[1:]
        if min(seen) < MIN_DEPTH_SIZE:
            raise ConfigError(
                f"depth_size {self.depth_size} with augment {self.augment!r}: the encoder would see "
                f"{seen[0]}x{seen[1]} frames, below {MIN_DEPTH_SIZE}x{MIN_DEPTH_SIZE}; use a larger depth_size"
            )

    def episode_settings(self):
        """The training episodes' rules (:func:`route_rules` of ``max_geodesic``)."""
        return route_rules(self.max_geodesic)

    def augment_stack(self):
        """The parsed augmentation (``augment.AugmentStack``; curricula span ``train.total_steps``)."""
        from augment import AugmentSpecError, parse_stack

        try:
            return parse_stack(self.augment, total_steps=self.train.total_steps)
        except AugmentSpecError as error:
            raise ConfigError(
                str(error).splitlines()[0] + " (valid: none, crop[:F], cutout[:MIN-MAX], dyn:N, "
                "dyn:A-B, joined with '+')"
            ) from None

    @classmethod
    def from_dict(cls, data: Mapping) -> RunConfig:
        """Build from a mapping like ``config.yaml`` (``resolved`` ignored); unknown keys raise ConfigError."""
        values = checked_keys(data, cls, ConfigError, extra=("resolved",))
        values.pop("resolved", None)
        if "train" not in values:
            raise ConfigError("run config: missing 'train' (the TrainConfig: out_dir, total_steps, ...)")
        values["train"] = TrainConfig.from_dict(values["train"])
        return cls(**values)

    @classmethod
    def from_yaml(cls, path: str | Path) -> RunConfig:
        """Read ``config.yaml`` (errors name the file)."""
        try:
            return cls.from_dict(read_yaml(path))
        except ConfigError as error:
            raise ConfigError(f"{path}: {error}") from None

    def write_yaml(self, path: str | Path, resolved: Mapping | None = None) -> None:
        """Write ``config.yaml``: :meth:`to_dict` with ``resolved`` (atomically: temporary file, then rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        temporary.write_text(yaml.safe_dump(self.to_dict(resolved), sort_keys=False))
        os.replace(temporary, path)

    def to_dict(self, resolved: Mapping | None = None) -> dict:
        """Plain nested dict (``train`` as ``TrainConfig.to_dict()``), with ``resolved`` when given."""
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "train"}
        out["train"] = self.train.to_dict()
        if resolved is not None:
            out["resolved"] = dict(resolved)
        return out

    def threads(self) -> tuple[int, int]:
        """The learner's torch threads (during rollouts, during updates); see ``learner_threads``."""
        if self.learner_threads is not None:
            return self.learner_threads, self.learner_threads
        cores = os.cpu_count() or 1
        return (max(1, cores - self.workers) if self.workers else cores), cores


def check_max_geodesic(owner: str, value: object, error: type[Exception] = ConfigError) -> float:
    """``float(value)`` if it is a route cap above ``EpisodeSettings.min_geodesic`` (1 m), finite, meters;
    else ``error("OWNER.max_geodesic: expected a number in (1, inf), got VALUE")``."""
    from scenekit.episodes import EpisodeSettings
    from scenekit.settings import check_real

    return check_real(owner, "max_geodesic", value, EpisodeSettings.min_geodesic, math.inf, error, True, True)


def route_rules(max_geodesic: float | None = None):
    """Habitat's episode rules (``scenekit.EpisodeSettings``) with routes of at most ``max_geodesic``
    meters (checked; None: Habitat's 30)."""
    from scenekit.episodes import EpisodeSettings

    if max_geodesic is None:
        return EpisodeSettings()
    return EpisodeSettings(max_geodesic=check_max_geodesic("episodes", max_geodesic))


RESUMABLE_FIELDS = (
    "total_steps",
    "checkpoint_every",
    "device",
    "log_interval",
    "workers",
    "learner_threads",
    "data_dir",
    "out_dir",
)
"""RunConfig / TrainConfig fields that may change when a run resumes; every other must stay as stored."""


def changed_on_resume(stored: RunConfig, config: RunConfig, where: str | Path = "config.yaml") -> None:
    """Raise :class:`ConfigError` naming the fields of ``config`` that differ from the ``stored`` run's,
    other than :data:`RESUMABLE_FIELDS` (``where``: the stored file, for the message)."""
    old, new = stored.to_dict(), config.to_dict()
    changed = [k for k in old if k not in RESUMABLE_FIELDS and k != "train" and old[k] != new[k]]
    changed += [f"train.{k}" for k in old["train"] if k not in RESUMABLE_FIELDS and old["train"][k] != new["train"][k]]
    if changed:
        raise ConfigError(
            f"--resume: {', '.join(changed)} differ from {where}; only "
            f"{', '.join(RESUMABLE_FIELDS)} may change when resuming"
        )


def read_yaml(path: str | Path) -> dict:
    """A YAML mapping from ``path`` (ConfigError naming the file when missing or not a mapping)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as error:
        raise ConfigError(f"{path}: cannot read the config: {yaml_read_problem(error)}") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of run config keys, got {type(data).__name__}")
    return data


def merge(base: Mapping, overrides: Mapping) -> dict:
    """``base`` with ``overrides`` applied, nested mappings merged key by key (neither is changed)."""
    out = copy.deepcopy(dict(base))
    for key, value in overrides.items():
        if isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out
