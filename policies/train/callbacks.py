"""Extensions the training loop calls after every PPO update (``on_iteration(stats)``, ``close()``).

- :class:`ProgressBar` - tqdm bar over environment steps: steps/s, success, return (rank 0);
- :class:`ProgressLog` - one ``progress.csv`` row per update (:data:`PROGRESS_COLUMNS`; the learning curve);
- :class:`PedestrianCurriculum` - the training environments' pedestrian count from the augmentation's
  dynamic part (``dyn:N`` or the ``dyn:A-B`` ramp) and the task's minimum;
- :class:`TimeLimit` - an optional wall-clock budget (raises :class:`TimeLimitReached` right after a
  checkpoint, with a bar of its own).
"""

from __future__ import annotations

import csv
import time
from pathlib import Path
from typing import TYPE_CHECKING, Callable

from tqdm import tqdm

from policies.config import TrainConfig

if TYPE_CHECKING:
    from policies.train.loop import IterationStats

__all__ = ["PROGRESS_COLUMNS", "PedestrianCurriculum", "ProgressBar", "ProgressLog", "TimeLimit", "TimeLimitReached"]

PROGRESS_COLUMNS = (
    "iteration",
    "env_steps",
    "wall_seconds",
    "steps_per_second",
    "collect_seconds",
    "update_seconds",
    "mean_return",
    "success",
    "spl",
    "collisions",
    "episode_steps",
    "pedestrians",
    "loss_value",
    "loss_surrogate",
    "loss_entropy",
)
"""Columns of ``progress.csv``: update count, environment steps (all processes), seconds since the
run (or its last resume) started, steps/s of the update, rollout and update seconds, mean return and
mean ``success`` / ``spl`` / ``collisions`` / ``steps`` of the episodes that ended in the rollout
(empty when none ended), training pedestrians per episode, rsl-rl's mean losses."""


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


class TimeLimitReached(Exception):
    """Raised by :class:`TimeLimit` after the update that used up the budget (caught by run_training)."""


class PedestrianCurriculum:
    """Sets the pedestrians of the training environments from the step count.

    count(step) = max(task minimum, ``dynamic.pedestrians(step, training=True)``), or the task
    minimum without a dynamic part. Changes go through ``env.set_pedestrian_count`` (effective from
    each environment's next episode) only when the count changes.

    Parameters
    ----------
    env : the training VecEnv (needs ``set_pedestrian_count`` once the count changes).
    dynamic : ``augment.DynamicObstacles`` or None.
    minimum : pedestrians the task always has in training (SocialNav 3, PointNav 0).
    start_step : environment steps already done (resume), all processes.
    """

    def __init__(self, env, dynamic, minimum: int, start_step: int = 0) -> None:
        self.env, self.dynamic, self.minimum = env, dynamic, int(minimum)
        self.count = self.count_at(start_step)

    def count_at(self, step: int) -> int:
        """Training pedestrians per episode at environment step ``step``."""
        if self.dynamic is None:
            return self.minimum
        return max(self.minimum, self.dynamic.pedestrians(int(step), training=True))

    def on_iteration(self, stats: IterationStats) -> None:
        count = self.count_at(stats.env_steps)
        if count != self.count:
            self.env.set_pedestrian_count(count)
            self.count = count

    def close(self) -> None:
        """Nothing to release."""


class StopBoxWarmup:
    """Keeps the training environments' stop box off for the first ``warmup_steps`` environment steps.

    ``TrainConfig.stop_box_warmup_steps``: until then an action inside the box drives slowly and ends
    nothing (``env.set_stop_enabled(False)``, called at construction when the run starts or resumes
    inside the warm-up); the first update that reaches ``warmup_steps`` turns it on for good.

    Parameters
    ----------
    env : the training VecEnv (needs ``set_stop_enabled`` when ``warmup_steps`` > 0).
    warmup_steps : environment steps, all processes, >= 0 (0: nothing is ever called).
    start_step : environment steps already done (resume), all processes.
    """

    def __init__(self, env, warmup_steps: int, start_step: int = 0) -> None:
        self.env, self.warmup_steps = env, int(warmup_steps)
        self.enabled = self.enabled_at(start_step)
        if not self.enabled:
            env.set_stop_enabled(False)

    def enabled_at(self, step: int) -> bool:
        """Whether the stop box ends episodes from environment step ``step`` on."""
        return int(step) >= self.warmup_steps

    def on_iteration(self, stats: IterationStats) -> None:
        if not self.enabled and self.enabled_at(stats.env_steps):
            self.env.set_stop_enabled(True)
            self.enabled = True

    def close(self) -> None:
        """Nothing to release."""


class ProgressLog:
    """Appends one :data:`PROGRESS_COLUMNS` row per update to ``OUT/progress.csv``.

    On resume, rows after the resumed update (written before a crash, never checkpointed) are
    dropped first, and ``wall_seconds`` continues from the last kept row.
    """

    def __init__(self, out_dir: str | Path, start_iteration: int, pedestrians: Callable[[], int]) -> None:
        self.path = Path(out_dir) / "progress.csv"
        self.pedestrians = pedestrians
        kept = []
        if self.path.is_file():
            with open(self.path, newline="") as handle:
                kept = [row for row in csv.DictReader(handle) if int(row["iteration"]) <= start_iteration]
        self.offset = float(kept[-1]["wall_seconds"]) if kept else 0.0
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.handle = open(self.path, "w", newline="")
        self.writer = csv.DictWriter(self.handle, fieldnames=PROGRESS_COLUMNS, extrasaction="ignore")
        self.writer.writeheader()
        self.writer.writerows(kept)
        self.handle.flush()
        self.start = time.perf_counter()

    def on_iteration(self, stats: IterationStats) -> None:
        episode = stats.episode
        self.writer.writerow(
            {
                "iteration": stats.iteration,
                "env_steps": stats.env_steps,
                "wall_seconds": f"{self.offset + time.perf_counter() - self.start:.2f}",
                "steps_per_second": f"{stats.steps_per_second:.1f}",
                "collect_seconds": f"{stats.collect_seconds:.3f}",
                "update_seconds": f"{stats.update_seconds:.3f}",
                "mean_return": "" if stats.mean_return is None else f"{stats.mean_return:.4f}",
                "success": _cell(episode.get("success")),
                "spl": _cell(episode.get("spl")),
                "collisions": _cell(episode.get("collisions")),
                "episode_steps": _cell(episode.get("steps")),
                "pedestrians": self.pedestrians(),
                "loss_value": _cell(stats.losses.get("value")),
                "loss_surrogate": _cell(stats.losses.get("surrogate")),
                "loss_entropy": _cell(stats.losses.get("entropy")),
            }
        )
        self.handle.flush()

    def close(self) -> None:
        self.handle.close()


def _cell(value: float | None) -> str:
    return "" if value is None else f"{value:.4f}"


class TimeLimit:
    """Stops training (:class:`TimeLimitReached`) at the first checkpoint at least ``minutes`` after start,
    with a tqdm bar over the budget's seconds (steps, steps/s, success, return) unless ``disable``.

    Stopping only right after a checkpoint (every ``checkpoint_every`` updates) loses no update.
    """

    def __init__(self, minutes: float, checkpoint_every: int = 1, disable: bool = True) -> None:
        from tqdm import tqdm

        self.start = time.monotonic()
        self.seconds = 60.0 * float(minutes)
        self.every = int(checkpoint_every)
        self.bar = tqdm(
            total=round(self.seconds),
            desc="training",
            dynamic_ncols=True,
            disable=disable,
            bar_format="{desc}: {percentage:3.0f}%|{bar}| {n}/{total} s{postfix}",
        )

    def on_iteration(self, stats: IterationStats) -> None:
        elapsed = time.monotonic() - self.start
        self.bar.update(min(round(elapsed), self.bar.total) - self.bar.n)
        postfix = {"steps": stats.env_steps, "steps/s": f"{stats.steps_per_second:.0f}"}
        if "success" in stats.episode:
            postfix["success"] = f"{stats.episode['success']:.2f}"
        if stats.mean_return is not None:
            postfix["return"] = f"{stats.mean_return:.2f}"
        self.bar.set_postfix(postfix, refresh=False)
        if elapsed >= self.seconds and stats.iteration % self.every == 0:
            raise TimeLimitReached(f"time budget reached after update {stats.iteration}")

    def close(self) -> None:
        """Close the bar."""
        self.bar.close()
