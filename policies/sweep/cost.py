"""What a sweep costs: estimated from a spec's measured speeds, and measured from its trials' status files.

Estimate of one trial (:func:`estimate_trial`), from ``estimate.train_steps_per_second``,
``estimate.evaluation_episodes_per_second`` and ``estimate.dynamic_evaluation_episodes_per_second``::

    train seconds = steps / train_steps_per_second
    evaluation episodes = candidates x val1_episodes + the episodes of val2 and of each extra evaluation
    evaluation seconds = kinematic episodes / evaluation_episodes_per_second
                         + dynamic episodes / dynamic_evaluation_episodes_per_second

The dynamic speed defaults to :data:`DYNAMIC_SPEED` x the kinematic one. Selection on val1 runs in the
training's simulator. The pedestrian model is not counted (ORCA's cost is not measured).

An arm (a configuration over its seeds) costs the sum of its trials. The measured cost
(:func:`measured_trial`) is the wall time each stage took, summed over attempts.
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

from policies.sweep.spec import Arm, SweepSpec, Trial

__all__ = ["DYNAMIC_SPEED", "estimate_arms", "estimate_trial", "measured_trial"]

DYNAMIC_SPEED = 0.34
"""Steps/s of the dynamic environment with the challenge camera (what ``--sim dynamic`` runs) over the
kinematic one's (measured: 0.65 for the physics alone, 0.34 with the camera); taken as the ratio of
evaluation episodes/s too (episode lengths assumed alike)."""


def candidate_count(spec: SweepSpec, updates: int, checkpoint_every: int) -> int:
    """Checkpoints a trial selects among: the protocol's ``candidates``, at most the run's checkpoints."""
    checkpoints = math.ceil(updates / checkpoint_every)
    return checkpoints if spec.protocol.candidates is None else min(spec.protocol.candidates, checkpoints)


def estimate_trial(spec: SweepSpec, trial: Trial, run_config) -> dict:
    """``{"train_seconds", "evaluation_episodes", "dynamic_episodes", "eval_seconds", "seconds"}`` of one
    trial (None where the spec gives no speed); ``run_config``: the trial's :class:`policies.config.RunConfig`.
    ``dynamic_episodes``: those of ``evaluation_episodes`` run with ``sim: dynamic``."""
    train = run_config.train
    candidates = candidate_count(spec, train.num_updates(), train.checkpoint_every)
    selection = candidates * spec.protocol.val1_episodes
    counts = {"kinematic": 0, "dynamic": 0}
    counts[spec.fixed.sim] += selection
    for evaluation in trial.evaluations:
        counts[evaluation.sim] += evaluation.episodes or spec.protocol.val2_episodes
    rates = spec.estimate
    train_seconds = None if rates.train_steps_per_second is None else train.total_steps / rates.train_steps_per_second
    kinematic = rates.evaluation_episodes_per_second
    dynamic = rates.dynamic_evaluation_episodes_per_second
    if dynamic is None and kinematic is not None:
        dynamic = DYNAMIC_SPEED * kinematic
    eval_seconds = None
    if (kinematic is not None or not counts["kinematic"]) and (dynamic is not None or not counts["dynamic"]):
        eval_seconds = (counts["kinematic"] / kinematic if counts["kinematic"] else 0.0) + (
            counts["dynamic"] / dynamic if counts["dynamic"] else 0.0
        )
    total = None if train_seconds is None or eval_seconds is None else train_seconds + eval_seconds
    return {
        "train_seconds": train_seconds,
        "evaluation_episodes": counts["kinematic"] + counts["dynamic"],
        "dynamic_episodes": counts["dynamic"],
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
