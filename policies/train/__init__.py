"""PPO training of dynnav policies on rsl-rl 5.5.1.

- :mod:`policies.train.runner` - :func:`run_training` (``policies train``), :func:`train` (the loop
  over updates on any VecEnv; owns checkpoints, resume and the process rank), checkpoint paths;
- :mod:`policies.train.loop` - :class:`NavRunner` (one rollout + update per call), :func:`build_runner`,
  :class:`PhaseThreads`;
- :mod:`policies.train.ppo` - :class:`SharedEncoderPPO` and the finite checks (:class:`TrainingError`);
- :mod:`policies.train.callbacks` - progress bar, ``progress.csv``, pedestrian curriculum, time limit;
- :mod:`policies.train.distributed` - :class:`Distributed` (torchrun rank and world size).

- :mod:`policies.train.checkpoints` - checkpoint paths, the newest one, whether a run may resume.

Settings are :mod:`policies.config`'s dataclasses. Names are imported on first use (importing
``policies.train.checkpoints`` or ``policies.train.callbacks`` does not import torch or rsl-rl).
"""

from scenekit.lazy import lazy_exports

_LAZY = {
    "PROGRESS_COLUMNS": "policies.train.callbacks",
    "PedestrianCurriculum": "policies.train.callbacks",
    "ProgressBar": "policies.train.callbacks",
    "ProgressLog": "policies.train.callbacks",
    "StopBoxWarmup": "policies.train.callbacks",
    "TimeLimit": "policies.train.callbacks",
    "TimeLimitReached": "policies.train.callbacks",
    "CHECKPOINT_NAME": "policies.train.checkpoints",
    "checkpoint_path": "policies.train.checkpoints",
    "latest_checkpoint": "policies.train.checkpoints",
    "resume_checkpoint": "policies.train.checkpoints",
    "Distributed": "policies.train.distributed",
    "IterationCallback": "policies.train.loop",
    "IterationStats": "policies.train.loop",
    "NavRunner": "policies.train.loop",
    "PhaseThreads": "policies.train.loop",
    "build_runner": "policies.train.loop",
    "SharedEncoderPPO": "policies.train.ppo",
    "TrainingError": "policies.train.ppo",
    "check_finite": "policies.train.ppo",
    "check_observations": "policies.train.ppo",
    "build_training_env": "policies.train.runner",
    "run_training": "policies.train.runner",
    "train": "policies.train.runner",
}
__all__ = sorted(_LAZY)

__getattr__ = lazy_exports(__name__, _LAZY)
