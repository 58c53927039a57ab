"""What a sweep costs: estimated from a spec's measured speeds, and measured from its trials' status files.

Estimate of one trial (:func:`estimate_trial`), from ``estimate.train_steps_per_second`` and
``estimate.evaluation_episodes_per_second``::

    train seconds = steps / train_steps_per_second
    evaluation episodes = candidates x val1_episodes + the episodes of val2 and of each extra evaluation
    evaluation seconds = evaluation episodes / evaluation_episodes_per_second

An arm (a configuration over its seeds) costs the sum of its trials. The measured cost
(:func:`measured_trial`) is the wall time each stage took, summed over attempts.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from policies.sweep.spec import Arm, SweepSpec, Trial

__all__ = ["estimate_arms", "estimate_trial", "measured_trial"]


def candidate_count(spec: SweepSpec, updates: int, checkpoint_every: int) -> int:
    """Checkpoints a trial selects among: the protocol's ``candidates``, at most the run's checkpoints."""
    checkpoints = math.ceil(updates / checkpoint_every)
    return checkpoints if spec.protocol.candidates is None else min(spec.protocol.candidates, checkpoints)


def estimate_trial(spec: SweepSpec, trial: Trial, run_config) -> dict:
    """``{"train_seconds", "evaluation_episodes", "eval_seconds", "seconds"}`` of one trial (None where the
    spec gives no speed); ``run_config``: the trial's :class:`policies.config.RunConfig`."""
    train = run_config.train
    candidates = candidate_count(spec, train.num_updates(), train.checkpoint_every)
    episodes = candidates * spec.protocol.val1_episodes
    episodes += sum(e.episodes or spec.protocol.val2_episodes for e in trial.evaluations)
    rates = spec.estimate
    train_seconds = None if rates.train_steps_per_second is None else train.total_steps / rates.train_steps_per_second
    rate = rates.evaluation_episodes_per_second
    eval_seconds = None if rate is None else episodes / rate
    total = None if train_seconds is None or eval_seconds is None else train_seconds + eval_seconds
    return {
        "train_seconds": train_seconds,
        "evaluation_episodes": episodes,
        "eval_seconds": eval_seconds,
        "seconds": total,
    }


def estimate_arms(spec: SweepSpec, trials: Sequence[Trial], configs: Mapping[str, object]) -> dict[Arm, dict]:
    """Per arm: ``{"trials", "seeds", "seconds"}`` (None when unknown), from :func:`estimate_trial`."""
    arms: dict[Arm, dict] = {}
    for trial in trials:
        entry = arms.setdefault(trial.arm, {"trials": 0, "seeds": [], "seconds": 0.0})
        seconds = estimate_trial(spec, trial, configs[trial.id])["seconds"]
        entry["trials"] += 1
        entry["seeds"].append(trial.seed)
        entry["seconds"] = None if seconds is None or entry["seconds"] is None else entry["seconds"] + seconds
    return dict(sorted(arms.items()))


def measured_trial(stages: Mapping[str, Mapping]) -> dict:
    """A trial's measured cost from its status ``stages``: seconds of training, selection and
    evaluations, the total, env steps and training steps per second."""
    seconds = {name: float(entry.get("seconds") or 0.0) for name, entry in stages.items()}
    evaluation = sum(v for k, v in seconds.items() if k.startswith("eval:"))
    train = seconds.get("train", 0.0)
    steps = stages.get("train", {}).get("env_steps")
    return {
        "train_seconds": train,
        "select_seconds": seconds.get("select", 0.0),
        "eval_seconds": evaluation,
        "seconds": sum(seconds.values()),
        "env_steps": steps,
        "train_steps_per_second": steps / train if steps and train else None,
    }
