"""policies.sweep.stats on planted data with known answers: the value, the interval's width against the
analytic standard error, the pairing over episodes and seeds, the minimum of contrasts, the verdicts."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from policies.sweep.results import OutcomeIndex
from policies.sweep.spec import Arm
from policies.sweep.stats import Comparison, Contrast, StatsError, bootstrap, verdict
from tests.policies.sweep.planted import planted_records, record

BASE, DYN, CROP = Arm("pointnav", 2, 0, "none"), Arm("pointnav", 2, 6, "none"), Arm("pointnav", 2, 0, "crop")


def difference(a: Arm = DYN, b: Arm = BASE, evaluation: str = "val2") -> Comparison:
    return Comparison("a - b", (Contrast.difference("a - b", [(a, b)], evaluation),))


def test_the_value_is_the_difference_of_the_arm_means_exactly():
    records = planted_records({DYN: 0.62, BASE: 0.35}, episodes=400)
    outcomes = OutcomeIndex(records)
    expected = np.mean([r["metrics"]["success"] for r in records if r["axes"]["pedestrians"] == 6]) - np.mean(
        [r["metrics"]["success"] for r in records if r["axes"]["pedestrians"] == 0]
    )
    estimate = bootstrap(difference(), outcomes, replicates=2000)
    assert estimate.value == pytest.approx(expected, abs=1e-12)
    assert 0.22 < estimate.value < 0.32  # planted 0.27 on 1200 shared draws
    assert estimate.low < estimate.value < estimate.high and estimate.verdict == "holds"
    assert estimate.seeds == (0, 1, 2) and estimate.episodes == {"val2": 400}


def test_the_interval_matches_the_paired_standard_error_over_episodes():
    # Same outcomes for every seed (no seed variance); the arms differ on 8% of 500 episodes, always
    # in A's favour: the paired difference d_e is 0 or 1, and its standard error is sqrt(p (1 - p) / n).
    rng = np.random.default_rng(3)
    base = rng.random(500) < 0.4
    flips = np.flatnonzero(~base)[:40]
    better = base.copy()
    better[flips] = True
    records = [record(a, s, "val2", x) for s in (0, 1, 2) for a, x in ((DYN, better), (BASE, base))]
    estimate = bootstrap(difference(), OutcomeIndex(records), replicates=20000, seed=1)
    p = 40 / 500
    standard_error = np.sqrt(p * (1 - p) / 500)
    assert estimate.value == pytest.approx(p)
    assert (estimate.high - estimate.low) / 2 == pytest.approx(1.96 * standard_error, rel=0.1)


def test_pairing_cancels_what_the_arms_share_and_breaking_it_widens_the_interval():
    # A succeeds wherever B does, plus on 5% more episodes: paired, the gain is clear; with A's episodes
    # shuffled (the same success rates, no pairing left) the interval spans 0.
    rng = np.random.default_rng(0)
    draws = rng.random((3, 300))
    paired = planted_records({DYN: 0.55, BASE: 0.5}, difficulty=draws)
    shuffled = [dict(r) for r in paired]
    for r in shuffled:
        if r["axes"]["pedestrians"] == 6:
            order = rng.permutation(len(r["episodes"]))
            r["episodes"] = [r["episodes"][k] for k in order]
    tight = bootstrap(difference(), OutcomeIndex(paired), replicates=4000)
    loose = bootstrap(difference(), OutcomeIndex(shuffled), replicates=4000)
    assert tight.value == pytest.approx(loose.value)
    assert tight.verdict == "holds" and loose.verdict == "inconclusive"
    assert (loose.high - loose.low) > 3 * (tight.high - tight.low)


def test_the_seeds_are_resampled_too():
    # A's seeds differ by +-30 points around B's constant 50%: over seeds the mean difference is 0 with
    # a wide interval; without the seed spread the interval is much narrower.
    draws = np.tile(np.random.default_rng(5).random(200), (3, 1))
    spread = [record(DYN, s, "val2", draws[s] < rate) for s, rate in zip((0, 1, 2), (0.2, 0.5, 0.8))]
    flat = [record(DYN, s, "val2", draws[s] < 0.5) for s in (0, 1, 2)]
    base = [record(BASE, s, "val2", draws[s] < 0.5) for s in (0, 1, 2)]
    wide = bootstrap(difference(), OutcomeIndex(spread + base), replicates=4000)
    narrow = bootstrap(difference(), OutcomeIndex(flat + base), replicates=4000)
    assert abs(wide.value) < 0.02 and wide.verdict == "inconclusive"
    assert narrow.value == 0 and narrow.low == narrow.high == 0  # identical outcomes: no spread at all
    assert wide.high - wide.low > 0.3


def test_a_planted_loss_does_not_hold_and_no_difference_is_inconclusive():
    outcomes = OutcomeIndex(planted_records({DYN: 0.2, BASE: 0.5}))
    assert bootstrap(difference(), outcomes, replicates=2000).verdict == "does not hold"
    same = OutcomeIndex(planted_records({DYN: 0.4, BASE: 0.4}))
    assert bootstrap(difference(), same, replicates=2000).verdict == "inconclusive"
    assert [verdict(0.01, 0.2), verdict(-0.2, -0.01), verdict(-0.1, 0.1), verdict(0.0, 0.1)] == [
        "holds",
        "does not hold",
        "inconclusive",
        "inconclusive",
    ]


def test_the_minimum_of_contrasts_is_the_smaller_difference():
    records = planted_records({Arm("pointnav", 2, 6, "crop"): 0.7, DYN: 0.6, CROP: 0.3}, episodes=300)
    combined = Arm("pointnav", 2, 6, "crop")
    both = Comparison(
        "beats each",
        (
            Contrast.difference("vs dyn", [(combined, DYN)], "val2"),
            Contrast.difference("vs crop", [(combined, CROP)], "val2"),
        ),
    )
    outcomes = OutcomeIndex(records)
    smaller = bootstrap(both, outcomes, replicates=2000)
    vs_dyn = bootstrap(difference(combined, DYN), outcomes, replicates=2000)
    assert smaller.value == pytest.approx(vs_dyn.value) and 0.05 < smaller.value < 0.15


def test_a_difference_of_differences_weights_each_cell():
    small_base, small_dyn = Arm("pointnav", 1, 0, "none"), Arm("pointnav", 1, 6, "none")
    large_base, large_dyn = Arm("pointnav", 32, 0, "none"), Arm("pointnav", 32, 6, "none")
    draws = np.random.default_rng(2).random((3, 400))
    rates = {small_base: 0.3, small_dyn: 0.5, large_base: 0.7, large_dyn: 0.72}
    outcomes = OutcomeIndex(planted_records(rates, difficulty=draws))
    small = Contrast.difference("small", [(small_dyn, small_base)], "val2")
    large = Contrast.difference("large", [(large_dyn, large_base)], "val2")
    estimate = bootstrap(Comparison("gap", (small.minus(large, "gap"),)), outcomes, replicates=2000)
    assert estimate.value == pytest.approx(
        (np.mean(draws < 0.5) - np.mean(draws < 0.3)) - np.mean((draws < 0.72) & (draws >= 0.7))
    )
    assert estimate.verdict == "holds"


def test_unpaired_or_missing_data_is_refused():
    records = planted_records({DYN: 0.5, BASE: 0.5})
    with pytest.raises(StatsError, match="no data for pointnav, 2 scenes, 0 ppl, crop on val2"):
        bootstrap(difference(DYN, CROP), OutcomeIndex(records))
    other = [r for r in records if r["axes"]["pedestrians"] == 0]
    for r in other:
        r["eval"] = {**r["eval"], "episodes_sha256": hashlib.sha256(b"other").hexdigest()}
    with pytest.raises(StatsError, match="different val2 episodes"):
        bootstrap(difference(), OutcomeIndex([r for r in records if r["axes"]["pedestrians"] == 6] + other))
    seeds_apart = [r for r in records if r["axes"]["pedestrians"] == 6 and r["seed"] == 0]
    seeds_apart += [r for r in records if r["axes"]["pedestrians"] == 0 and r["seed"] == 1]
    with pytest.raises(StatsError, match="share no seed"):
        bootstrap(difference(), OutcomeIndex(seeds_apart))


def test_the_same_seed_gives_the_same_interval():
    outcomes = OutcomeIndex(planted_records({DYN: 0.55, BASE: 0.45}))
    first, again = bootstrap(difference(), outcomes, seed=4), bootstrap(difference(), outcomes, seed=4)
    other = bootstrap(difference(), outcomes, seed=5)
    assert (first.low, first.high) == (again.low, again.high) != (other.low, other.high)
