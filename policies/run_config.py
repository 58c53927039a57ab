"""The settings of one ``policies train`` run: what to train on (task, scenes, split, augmentation) and how.

:class:`RunConfig` holds the run's own fields plus a :class:`policies.training.TrainConfig`
(steps, environments, seed, output folder, PPO, model). It is written to ``OUT/config.yaml``::

    task: pointnav            # policies.envs.tasks.TASKS
    scenes: procgen-mini      # a dataset card (name or .yaml) or a folder of meshes
    split: train
    num_train_scenes: null    # the first K scenes of the split (the paper's 1..72 sweep)
    augment: dyn:6+crop       # augment.parse_stack spec, canonical form
    preset: cpu               # model preset (policies.training.PRESETS)
    depth_size: 64            # depth frames are depth_size x depth_size pixels
    workers: 2                # environment worker processes (0: in the learner process)
    learner_threads: null     # torch threads of the learner; null: per phase (policies.train_run.PhaseThreads)
    data_dir: runs/data       # generated scenes and navmesh caches
    train: {...}              # TrainConfig.to_dict()
    resolved: {...}           # written for the record (scene files, pedestrians, versions); not read

and read back by ``policies train --config FILE`` and ``--resume`` (``resolved`` is ignored), so a
run's folder is enough to continue or repeat it.

:func:`preset_defaults` gives the per-preset defaults of the fields a preset decides
(``depth_size``, ``workers``, ``train.num_envs``, ``train.checkpoint_every``, ``train.total_steps``).
"""
from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Mapping

import yaml

from policies.envs.tasks import TASKS
from policies.train_config import PRESETS, ConfigError, TrainConfig
from scenekit.settings import checked_keys

PRESET_DEFAULTS = {
    "cpu": {"depth_size": 64, "workers": 2,
            "train": {"num_envs": 16, "checkpoint_every": 10, "total_steps": 5_000_000, "log_interval": 0}},
    "paper": {"depth_size": 128, "workers": None,
              "train": {"num_envs": 8, "checkpoint_every": 50, "total_steps": 500_000_000, "log_interval": 0}},
}  # fmt: skip
"""What each preset sets unless given: ``workers`` None = one per CPU core (at most ``num_envs``)."""

MIN_DEPTH_SIZE = 36
"""Smallest depth frame side the encoders take (the nature CNN's 8/4/3 kernels), pixels."""


def preset_defaults(preset: str) -> dict:
    """Run-config fields a preset decides (a nested dict, see :data:`PRESET_DEFAULTS`)."""
    if preset not in PRESET_DEFAULTS:
        raise ConfigError(f"unknown preset {preset!r}; valid presets: {sorted(PRESET_DEFAULTS)}")
    values = copy.deepcopy(PRESET_DEFAULTS[preset])
    if values["workers"] is None:
        values["workers"] = min(os.cpu_count() or 1, values["train"]["num_envs"])
    values["train"]["model"] = {"preset": preset}
    return values


@dataclass
class RunConfig:
    """One training run (module docstring).

    Attributes
    ----------
    task : one of ``policies.envs.tasks.TASKS`` ("pointnav", "socialnav"), default "pointnav".
    scenes : dataset card name / path (``datasets/*.yaml``) or a folder of mesh files.
    split : split of the card (e.g. "train"); for a folder, its sub-folder of that name if present.
    num_train_scenes : use only the first K scenes of the split (sorted ids), >= 1; None: all.
    augment : augmentation spec (``augment.parse_stack``); "none" for none.
    preset : "cpu" or "paper" (``ModelConfig.preset``; ``train.model.preset`` must agree).
    depth_size : depth frame side, pixels, 36..1024.
    workers : environment worker processes, >= 0 (0: environments step in the learner process).
    learner_threads : torch intra-op threads of the learner process in both phases, >= 1; None: the
        cores the workers leave (at least 1) during rollouts and every core during updates
        (:class:`policies.train_run.PhaseThreads`).
    data_dir : folder of generated scenes (``DATA/<card>/``) and navmesh caches.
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

    def __post_init__(self) -> None:
        if not isinstance(self.train, TrainConfig):
            raise ConfigError(f"RunConfig.train: expected a TrainConfig, got {type(self.train).__name__}")
        if self.task not in TASKS:
            raise ConfigError(f"unknown task {self.task!r}; valid tasks: {list(TASKS)}")
        if self.preset not in PRESETS:
            raise ConfigError(f"unknown preset {self.preset!r}; valid presets: {sorted(PRESETS)}")
        if self.train.model.preset != self.preset:
            raise ConfigError(f"preset {self.preset!r} but train.model.preset is {self.train.model.preset!r}; "
                              "give one preset")  # fmt: skip
        for name in ("scenes", "split", "augment", "data_dir"):
            if not isinstance(getattr(self, name), str) or not getattr(self, name):
                raise ConfigError(f"RunConfig.{name}: expected a non-empty string, got {getattr(self, name)!r}")
        _int(self, "depth_size", MIN_DEPTH_SIZE, 1024)
        _int(self, "workers", 0, 1024)
        if self.num_train_scenes is not None:
            _int(self, "num_train_scenes", 1, 10**6)
        if self.learner_threads is not None:
            _int(self, "learner_threads", 1, 1024)
        stack = self.augment_stack()
        self.augment = str(stack)
        seen = stack.image.output_shape((1, self.depth_size, self.depth_size))[1:]
        if min(seen) < MIN_DEPTH_SIZE:
            raise ConfigError(f"depth_size {self.depth_size} with augment {self.augment!r}: the encoder would see "
                              f"{seen[0]}x{seen[1]} frames, below {MIN_DEPTH_SIZE}x{MIN_DEPTH_SIZE}; use a larger depth_size")

    def augment_stack(self):
        """The parsed augmentation (``augment.AugmentStack``; curricula span ``train.total_steps``)."""
        from augment import AugmentSpecError, parse_stack

        try:
            return parse_stack(self.augment, total_steps=self.train.total_steps)
        except AugmentSpecError as error:
            raise ConfigError(str(error).splitlines()[0] + " (valid: none, crop[:F], cutout[:MIN-MAX], dyn:N, "
                              "dyn:A-B, joined with '+')") from None  # fmt: skip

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


def read_yaml(path: str | Path) -> dict:
    """A YAML mapping from ``path`` (ConfigError naming the file when missing or not a mapping)."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as error:
        raise ConfigError(f"{path}: cannot read the config: {error}") from None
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


def _int(config: RunConfig, name: str, low: int, high: int) -> None:
    value = getattr(config, name)
    if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= high:
        raise ConfigError(f"RunConfig.{name}: expected an int in [{low}, {high}], got {value!r}")


@dataclass
class RunDocument:
    """What ``config.yaml`` holds: the run config and the resolved facts written with it."""

    config: RunConfig
    resolved: dict = field(default_factory=dict)

    def write(self, path: str | Path) -> None:
        """Write ``config.yaml`` (atomically: temporary file, then rename)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
        temporary.write_text(yaml.safe_dump(self.config.to_dict(self.resolved), sort_keys=False))
        os.replace(temporary, path)


class RunTrainConfig(TrainConfig):
    """A TrainConfig whose ``to_yaml`` writes the whole run document.

    ``policies.training.train`` writes ``OUT/config.yaml`` through ``cfg.to_yaml``; handing it
    this subclass makes that file the complete run config (task, scenes, split, augmentation,
    seeds), not the PPO part alone. Everything else is TrainConfig's.
    """

    document = None  # a RunDocument, set per instance by for_training (not a dataclass field)

    def to_yaml(self, path: str | Path) -> None:
        """The run document (``RunConfig`` + ``resolved``), or TrainConfig's YAML without one."""
        if self.document is None:
            super().to_yaml(path)
        else:
            self.document.write(path)

    @classmethod
    def for_training(cls, document: RunDocument) -> RunTrainConfig:
        """The document's TrainConfig as this subclass, holding the document."""
        cfg = cls.from_dict(document.config.train.to_dict())
        cfg.document = document
        return cfg
