"""Dynamic obstacle augmentation: how many pedestrians the training environments add.

The paper adds N moving pedestrians (6 in its comparisons, 3 to 12 in its sweep)
to training scenes only; evaluation scenes get none from the augmentation.
:class:`DynamicObstacles` answers ``pedestrians(step, training)`` for the
environments; a schedule makes the count a function of the training step, which
builds the paper's future work: a curriculum that raises the count as training
goes on.

Steps are in the trainer's unit, the one it uses for ``total_steps`` (e.g.
environment frames summed over all environments); the augmentation only
compares them.

Schedules
---------
- ``Constant(count)``: the same count at every step.
- ``Linear(start, end, start_step, end_step)``: ``start`` up to ``start_step``,
  ``end`` from ``end_step`` on, linear in between, rounded down to a whole
  pedestrian.

The spec ``dyn:A-B`` (see :mod:`augment.stack`) means
``Linear(A, B, start_step=0, end_step=max(1, total_steps // 2))``: a ramp over
the first half of training, then B pedestrians for the second half, with
``total_steps`` given by the trainer.
"""

from __future__ import annotations

from dataclasses import dataclass

from augment.image import AugmentError


def _check_count(value: object, label: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise AugmentError(f"{label}: expected an integer >= 0 (pedestrians), got {value!r}")
    return value


def _check_step(value: object, label: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise AugmentError(f"{label}: expected an integer >= 0 (training steps), got {value!r}")
    return value


@dataclass(frozen=True)
class Constant:
    """The same pedestrian count at every step.

    Parameters
    ----------
    count : int >= 0, pedestrians; default 6 (the paper's comparisons).
    """

    count: int = 6

    def __post_init__(self) -> None:
        _check_count(self.count, "Constant count")

    def at(self, step: int) -> int:
        """Pedestrians at training step ``step`` (int >= 0)."""
        _check_step(step, "Constant.at step")
        return self.count

    @property
    def peak(self) -> int:
        """Largest count this schedule ever gives (for sizing pedestrian pools)."""
        return self.count


@dataclass(frozen=True)
class Linear:
    """A count ramped linearly between two training steps.

    ``at(step)`` is ``start`` for ``step <= start_step``, ``end`` for
    ``step >= end_step`` and ``floor(start + (end - start) * (step - start_step)
    / (end_step - start_step))`` in between (exact integer arithmetic).

    Parameters
    ----------
    start : int >= 0, pedestrians at and before ``start_step``.
    end : int >= 0, pedestrians at and after ``end_step`` (may be below ``start``).
    start_step : int >= 0, training step where the ramp begins.
    end_step : int > start_step, training step where the ramp ends.
    """

    start: int
    end: int
    start_step: int
    end_step: int

    def __post_init__(self) -> None:
        _check_count(self.start, "Linear start")
        _check_count(self.end, "Linear end")
        _check_step(self.start_step, "Linear start_step")
        _check_step(self.end_step, "Linear end_step")
        if self.end_step <= self.start_step:
            raise AugmentError(
                f"Linear steps: expected start_step < end_step, got start_step={self.start_step}, "
                f"end_step={self.end_step}"
            )

    def at(self, step: int) -> int:
        """Pedestrians at training step ``step`` (int >= 0)."""
        _check_step(step, "Linear.at step")
        if step <= self.start_step:
            return self.start
        if step >= self.end_step:
            return self.end
        done = step - self.start_step
        return self.start + ((self.end - self.start) * done) // (self.end_step - self.start_step)

    @property
    def peak(self) -> int:
        """Largest count this schedule ever gives (for sizing pedestrian pools)."""
        return max(self.start, self.end)


Schedule = Constant | Linear


def ramp(start: int, end: int, total_steps: int) -> Linear:
    """The curriculum ``dyn:A-B`` means: ``start`` -> ``end`` over the first half of ``total_steps``."""
    if isinstance(total_steps, bool) or not isinstance(total_steps, int) or total_steps < 1:
        raise AugmentError(f"ramp total_steps: expected an integer >= 1 (training steps), got {total_steps!r}")
    return Linear(start, end, 0, max(1, total_steps // 2))


class DynamicObstacles:
    """The dynamic obstacle augmentation: pedestrians for training environments only.

    ``DynamicObstacles(count=6)`` adds six pedestrians to every training episode;
    ``DynamicObstacles(schedule=Linear(0, 12, 0, 5_000_000))`` raises the count
    from 0 to 12 over the first 5M steps. Give ``count`` or ``schedule``, not
    both; neither means the paper's 6.

    Parameters
    ----------
    count : int >= 0, pedestrians at every step (a :class:`Constant` schedule).
    schedule : Constant or Linear, pedestrians as a function of the training step.
    """

    def __init__(self, count: int | None = None, schedule: Schedule | None = None) -> None:
        if count is not None and schedule is not None:
            raise AugmentError(
                f"DynamicObstacles: expected count or schedule, got both (count={count!r}, schedule={schedule!r})"
            )
        if schedule is None:
            schedule = Constant(6 if count is None else _check_count(count, "DynamicObstacles count"))
        if not isinstance(schedule, (Constant, Linear)):
            raise AugmentError(f"DynamicObstacles schedule: expected Constant or Linear, got {type(schedule).__name__}")
        self._schedule = schedule

    @property
    def schedule(self) -> Schedule:
        """The pedestrian-count schedule."""
        return self._schedule

    @property
    def peak(self) -> int:
        """Most pedestrians any training episode gets (size pedestrian pools with it)."""
        return self._schedule.peak

    def pedestrians(self, step: int, training: bool) -> int:
        """Pedestrians to add to an episode starting at training step ``step``.

        Parameters
        ----------
        step : int >= 0, the trainer's step counter (same unit as ``total_steps``).
        training : True for a training environment; evaluation environments get 0.
        """
        count = self._schedule.at(step)
        return count if training else 0

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, DynamicObstacles):
            return NotImplemented
        return self._schedule == other._schedule

    def __hash__(self) -> int:
        return hash(self._schedule)

    def __repr__(self) -> str:
        if isinstance(self._schedule, Constant):
            return f"DynamicObstacles(count={self._schedule.count})"
        return f"DynamicObstacles(schedule={self._schedule!r})"
