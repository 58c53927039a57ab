"""Planted sweep data for the sweep tests: records with known per-episode outcomes, and a fake trial runner.

:func:`planted_records` writes results records (the schema of :mod:`policies.sweep.results`) whose
per-episode successes are drawn with known probabilities, so statistics and verdicts have a known
answer. :class:`FakeRunner` is a :class:`~policies.sweep.trials.TrialRunner` that runs no policy: it
logs each call, records a "train" stage, fails or is interrupted where told, and returns planted records.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from policies.sweep.spec import Arm, Trial
from policies.sweep.trials import StatusFile

EVALUATED_TASKS = {
    "transfer-interactivenav": "interactivenav",
    "transfer-interactivenav-kinematic": "interactivenav",
    "socialnav": "socialnav",
}
"""The task an evaluation of that name runs (else the trial's own)."""

EVALUATED_SCENES = {"transfer-interactivenav": "procgen-cad", "transfer-interactivenav-kinematic": "procgen-cad"}
"""The scenes an evaluation of that name runs on (else procgen-scan)."""

EVALUATED_SIMS = {"transfer-interactivenav": "dynamic"}
"""The simulator an evaluation of that name runs in (else kinematic), as the shipped specs say."""


def record(
    arm: Arm,
    seed: int,
    evaluation: str,
    successes,
    sha: str | None = None,
    extra: dict | None = None,
    sim: str | None = None,
) -> dict:
    """One results record of ``arm`` / ``seed`` on ``evaluation`` with these per-episode successes
    (``sim`` None: :data:`EVALUATED_SIMS`'s)."""
    successes = [float(s) for s in successes]
    sha = sha or hashlib.sha256(f"{evaluation}-{len(successes)}".encode()).hexdigest()
    episodes = [
        {"index": k, "episode_id": str(k), "scene_id": "apt", "termination": "timeout", "success": s}
        for k, s in enumerate(successes)
    ]
    for name, values in (extra or {}).items():
        for episode, value in zip(episodes, values):
            episode[name] = float(value)
    metrics = {"success": float(np.mean(successes))}
    metrics.update({name: float(np.mean(values)) for name, values in (extra or {}).items()})
    trial = Trial(arm.task, arm.num_train_scenes, arm.pedestrians, arm.augment, seed)
    return {
        "sweep": "planted",
        "trial": trial.id,
        "grids": ["planted"],
        "axes": trial.axes(),
        "augment_stack": trial.augment_stack,
        "seed": seed,
        "evaluation": evaluation,
        "eval": {
            "task": EVALUATED_TASKS.get(evaluation, arm.task),
            "scenes": EVALUATED_SCENES.get(evaluation, "procgen-scan"),
            "split": "test" if evaluation in EVALUATED_SCENES else "val2",
            "pedestrians": 0,
            "episodes": len(successes),
            "episodes_sha256": sha,
            "sim": sim or EVALUATED_SIMS.get(evaluation, "kinematic"),
            "pedestrian_model": "paper",
        },
        "selected": {"checkpoint": "model_0010", "episodes": 4, "candidates": [{"checkpoint": "model_0010"}]},
        "metrics": metrics,
        "metrics_std": {"success": float(np.std(successes))},
        "terminations": {},
        "episodes": episodes,
        "config": {},
        "cost": {},
    }


def planted_records(
    rates: dict[Arm, float],
    seeds=(0, 1, 2),
    episodes: int = 200,
    evaluation: str = "val2",
    seed: int = 0,
    difficulty: np.ndarray | None = None,
    sim: str | None = None,
) -> list[dict]:
    """Records of every arm at ``rates[arm]`` success on ``episodes`` shared episodes, per seed.

    Episodes are paired through a shared uniform draw per (seed, episode): arm A succeeds where the
    draw is below A's rate, so an arm with a higher rate succeeds on a superset of the episodes
    (the paired difference is exactly the rate difference, up to rounding to whole episodes).
    """
    rng = np.random.default_rng(seed)
    draws = rng.random((len(seeds), episodes)) if difficulty is None else difficulty
    return [
        record(arm, s, evaluation, draws[k] < rate, sim=sim) for arm, rate in rates.items() for k, s in enumerate(seeds)
    ]


@dataclass(frozen=True)
class FakeRunner:
    """A trial runner without policies (module docstring).

    Attributes
    ----------
    calls : a file each call appends ``{"trial", "attempt", "train_was_done"}`` to (JSON lines).
    fail : trial ids whose run raises RuntimeError("planted failure").
    interrupt : trial ids whose first attempt raises KeyboardInterrupt after the train stage began.
    """

    calls: str
    fail: tuple[str, ...] = ()
    interrupt: tuple[str, ...] = ()

    def run(self, trial: Trial, folder: Path, status: StatusFile) -> list[dict]:
        done = status.stage_done("train")
        with open(self.calls, "a") as handle:
            handle.write(json.dumps({"trial": trial.id, "attempt": status.status.attempts, "train_was_done": done}))
            handle.write("\n")
        if not done:
            status.begin_stage("train")
            checkpoints = Path(folder) / "checkpoints.txt"
            checkpoints.write_text(checkpoints.read_text() + "x" if checkpoints.is_file() else "x")
            if trial.id in self.interrupt and status.status.attempts == 1:
                raise KeyboardInterrupt
            status.end_stage("train", env_steps=100)
        if trial.id in self.fail:
            raise RuntimeError("planted failure")
        return [record(trial.arm, trial.seed, e.name, [1, 0, 1, 1]) for e in trial.evaluations]


def read_calls(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines()] if path.is_file() else []
