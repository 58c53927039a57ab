"""Paired comparisons of sweep arms: differences with a seeded bootstrap over seeds and episodes.

A :class:`Contrast` is a weighted sum of arm means on named evaluations, e.g. ``(dyn6) - (none)``
or a mean of such differences over several cells. Its value is ``sum_t w_t * mean_{s, e} Y_t[s, e]``
where ``Y_t`` holds term ``t``'s per-episode outcomes ``(seeds, episodes)``. A :class:`Comparison`
is the smallest of one or more contrasts ("A beats each of B and C": ``min(A - B, A - C)``).

Pairing: every arm of a comparison is read at the same seeds (those all of them have) and, within an
evaluation, on the same episode file (checked by its SHA-256), so a bootstrap replicate draws the
seeds once and each evaluation's episodes once, with replacement, and applies the same draw to every
arm: what the arms share (a seed's luck, an episode's difficulty) cancels in the differences. The
95% interval is the 2.5 and 97.5 percentiles of the replicates (``replicates`` draws of the
``numpy.random.Generator`` seeded by ``seed``).

Verdicts (:func:`verdict`): "holds" (the interval is above 0), "does not hold" (below 0),
"inconclusive" (it spans 0); "not run" where the data are missing.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from policies.sweep.results import OutcomeIndex
from policies.sweep.spec import Arm

__all__ = ["Comparison", "Contrast", "Estimate", "StatsError", "Term", "bootstrap", "verdict"]

VERDICTS = ("holds", "does not hold", "inconclusive", "not run")


class StatsError(ValueError):
    """A comparison that cannot be paired: arms without common seeds, or evaluated on different episodes."""


@dataclass(frozen=True)
class Term:
    """``weight`` x the mean of ``arm`` on ``evaluation``."""

    weight: float
    arm: Arm
    evaluation: str


@dataclass(frozen=True)
class Contrast:
    """A weighted sum of arm means (weights summing to 0 for a difference); ``label`` says what it is."""

    label: str
    terms: tuple[Term, ...]

    @classmethod
    def difference(cls, label: str, pairs: Sequence[tuple[Arm, Arm]], evaluation: str) -> Contrast:
        """The mean over ``pairs`` of (first - second) on ``evaluation``."""
        weight = 1.0 / len(pairs)
        terms = [Term(weight, a, evaluation) for a, _ in pairs] + [Term(-weight, b, evaluation) for _, b in pairs]
        return cls(label, tuple(terms))

    def minus(self, other: Contrast, label: str) -> Contrast:
        """This contrast minus ``other`` (a difference of differences)."""
        return Contrast(label, self.terms + other.scaled(-1.0).terms)

    def scaled(self, factor: float) -> Contrast:
        """Every weight times ``factor``."""
        return Contrast(self.label, tuple(Term(t.weight * factor, t.arm, t.evaluation) for t in self.terms))

    @classmethod
    def mean(cls, label: str, contrasts: Sequence[Contrast]) -> Contrast:
        """The mean of ``contrasts`` (one contrast)."""
        terms = tuple(t for c in contrasts for t in c.scaled(1.0 / len(contrasts)).terms)
        return cls(label, terms)

    def arms(self) -> set[tuple[Arm, str]]:
        return {(t.arm, t.evaluation) for t in self.terms}


@dataclass(frozen=True)
class Comparison:
    """The minimum of ``contrasts`` (one contrast: its value), as one statistic to bootstrap."""

    label: str
    contrasts: tuple[Contrast, ...]


@dataclass(frozen=True)
class Estimate:
    """A comparison's value on the data and its bootstrap interval.

    Attributes
    ----------
    value : the statistic on all the data (a difference of success rates, in [-1, 1] for success).
    low, high : the ``level`` percentile interval of the bootstrap replicates.
    seeds : the common seeds used.
    episodes : evaluation -> episodes per seed.
    replicates, level : the bootstrap's size and coverage.
    """

    value: float
    low: float
    high: float
    seeds: tuple[int, ...]
    episodes: dict
    replicates: int
    level: float = 0.95

    @property
    def verdict(self) -> str:
        return verdict(self.low, self.high)


def verdict(low: float, high: float) -> str:
    """ "holds" when the interval is above 0, "does not hold" below 0, else "inconclusive"."""
    if low > 0:
        return "holds"
    if high < 0:
        return "does not hold"
    return "inconclusive"


def bootstrap(
    comparison: Comparison,
    outcomes: OutcomeIndex,
    metric: str = "success",
    replicates: int = 10000,
    seed: int = 0,
    level: float = 0.95,
) -> Estimate:
    """Bootstrap ``comparison`` over seeds and episodes, paired (module docstring).

    Raises
    ------
    StatsError
        An arm has no data, the arms share no seed, or two arms of one evaluation were evaluated on
        different episodes.
    """
    pairs = set().union(*(c.arms() for c in comparison.contrasts))
    missing = sorted(f"{arm.label} on {name}" for arm, name in pairs if not outcomes.has(arm, name))
    if missing:
        raise StatsError(f"no data for {'; '.join(missing)}")
    seeds = sorted(set.intersection(*(set(outcomes.seeds(arm, name)) for arm, name in pairs)))
    if not seeds:
        raise StatsError(f"{comparison.label}: the arms share no seed")
    matrices, shas = {}, {}
    for arm, name in sorted(pairs):
        matrices[(arm, name)], sha = outcomes.matrix(arm, name, seeds, metric)
        if np.isnan(matrices[(arm, name)]).any():
            raise StatsError(f"{arm.label} on {name}: episodes without {metric!r}")
        if shas.setdefault(name, sha) != sha:
            raise StatsError(f"{comparison.label}: the arms were evaluated on different {name} episodes")
    episodes = {name: matrices[next(p for p in sorted(pairs) if p[1] == name)].shape[1] for name in shas}
    rng = np.random.default_rng(seed)
    count = len(seeds)
    seed_draws = rng.multinomial(count, np.full(count, 1.0 / count), size=replicates).astype(np.float64)
    episode_draws = {
        name: rng.multinomial(n, np.full(n, 1.0 / n), size=replicates).astype(np.float64)
        for name, n in sorted(episodes.items())
    }

    def statistic(seed_weights: np.ndarray, episode_weights: dict) -> np.ndarray:
        values = []
        for contrast in comparison.contrasts:
            total = np.zeros(seed_weights.shape[0])
            for term in contrast.terms:
                matrix = matrices[(term.arm, term.evaluation)]
                weights = episode_weights[term.evaluation]
                means = ((seed_weights @ matrix) * weights).sum(axis=1)
                total += term.weight * means / (count * matrix.shape[1])
            values.append(total)
        return np.min(values, axis=0)

    value = float(statistic(np.ones((1, count)), {n: np.ones((1, e)) for n, e in episodes.items()})[0])
    replicated = statistic(seed_draws, episode_draws)
    tail = 100 * (1 - level) / 2
    low, high = np.percentile(replicated, [tail, 100 - tail])
    return Estimate(value, float(low), float(high), tuple(seeds), episodes, replicates, level)
