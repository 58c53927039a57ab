"""The paper's five findings (Sec. V) as paired comparisons over a sweep's data, with computed verdicts.

Arms are matched on everything but what a finding varies (task, training scenes, pedestrians,
image augmentation); a finding's parts pool the matched cells the sweep has (the mean of their
differences). Success is the metric. "Dyn" in Findings 3-5 is 6 training pedestrians, the paper's
augmentation study (:data:`DYN_PEDESTRIANS`); "none" is the task's own pedestrians (PointNav 0,
SocialNav 3) and no image augmentation.

1. Dynamic obstacle augmentation improves navigation even in static environments:
   per task, (K scenes, P > own pedestrians) - (K scenes, own pedestrians) on val2, over every K and P.
2. It is more effective with few training scenes: per task, the gain of 1. over K <= 8 scenes minus
   the gain over K > 8 (:data:`SMALL_SCENES`).
3. Image augmentation improves success, but combining Crop and Cutout can decrease the gain:
   (a) mean of (Crop - none) and (Cutout - none); (b) Cutout - Crop+Cutout; on val2.
4. Combining Dyn and image augmentation can increase success further: Dyn+Crop beats each of
   Dyn and Crop alone (the smaller of the two differences), on val2.
5. Dyn is more robust to the sim-to-sim transfer (Habitat-like training, iGibson-like evaluation:
   the ``transfer-interactivenav`` and ``transfer-pointnav`` evaluations run with ``sim: dynamic``
   on the CAD-like scenes): the transfer drop (val2 success - transfer success) of each image
   augmentation the sweep has (Crop, Cutout, Crop+Cutout) minus Dyn's, the smallest of them (Dyn
   loses less than every image augmentation). A transfer evaluation run in the kinematic simulator
   is not the paper's transfer and is left out (the report still tables it).

A finding's verdict (:func:`combine`): "not run" when no part has data; "does not hold" when a part
does not hold; "holds" when every part that ran holds; else "inconclusive".
"""

from __future__ import annotations

from dataclasses import dataclass, field

from policies.sweep.results import OutcomeIndex, eval_sim
from policies.sweep.spec import PRIMARY, Arm
from policies.sweep.stats import Comparison, Contrast, Estimate, StatsError, bootstrap

__all__ = [
    "DYN_PEDESTRIANS",
    "FINDINGS",
    "KINEMATIC",
    "SMALL_SCENES",
    "TRANSFER",
    "FindingResult",
    "PartResult",
    "combine",
    "evaluate",
    "sims_of",
]

DYN_PEDESTRIANS = 6
"""Training pedestrians of "Dyn" in the augmentation study (the paper, Sec. V-B)."""

SMALL_SCENES = 8
"""Finding 2's "small number (8 or less) of training scenes"."""

TRANSFER = ("transfer-interactivenav", "transfer-pointnav")
"""The evaluations of Finding 5 (CAD-like scenes in the dynamic simulator, after kinematic training on
scan-like ones)."""

KINEMATIC = "-kinematic"
"""Suffix of a transfer evaluation's kinematic counterpart (``transfer-pointnav-kinematic``: the same CAD-like
episodes in the training's simulator), which splits the drop into scene-style and simulator parts."""

TRANSFER_SIM = "dynamic"
"""The simulator of the paper's transfer (iGibson's role)."""

FINDINGS = {
    1: "Dynamic obstacle augmentation improves visual navigation performance, even when the environment is static.",
    2: "Dynamic obstacle augmentation is more effective with a small number of training scenes.",
    3: "Image augmentation can improve test-time success rate as well, yet combining them can decrease "
    "performance gains.",
    4: "Combining dynamic obstacle and image augmentation techniques can further increase success rates.",
    5: "Dynamic obstacle augmentation is more robust to sim-to-sim transfer (Habitat-like training, "
    "iGibson-like robot and CAD-like scenes at evaluation).",
}
"""The paper's headings of Findings 1-5."""


@dataclass(frozen=True)
class PartResult:
    """One part of a finding: what it compares, and its estimate or why it did not run."""

    label: str
    estimate: Estimate | None = None
    reason: str = ""
    cells: int = 0

    @property
    def verdict(self) -> str:
        return "not run" if self.estimate is None else self.estimate.verdict


@dataclass(frozen=True)
class FindingResult:
    number: int
    title: str
    parts: tuple[PartResult, ...] = field(default_factory=tuple)

    @property
    def verdict(self) -> str:
        return combine([p.verdict for p in self.parts])


def combine(verdicts: list[str]) -> str:
    """A finding's verdict from its parts' (module docstring)."""
    ran = [v for v in verdicts if v != "not run"]
    if not ran:
        return "not run"
    if "does not hold" in ran:
        return "does not hold"
    return "holds" if all(v == "holds" for v in ran) else "inconclusive"


def own_pedestrians(task: str) -> int:
    from policies.envs.tasks import TASKS

    return TASKS[task].default_pedestrians


def evaluate(outcomes: OutcomeIndex, replicates: int = 10000, seed: int = 0) -> list[FindingResult]:
    """The five findings on ``outcomes`` (a sweep's records)."""
    builders = {1: _finding_1, 2: _finding_2, 3: _finding_3, 4: _finding_4, 5: _finding_5}
    results = []
    for number, build in builders.items():
        parts = []
        for label, comparison, cells, reason in build(outcomes):
            if comparison is None:
                parts.append(PartResult(label, None, reason, 0))
                continue
            try:
                estimate = bootstrap(comparison, outcomes, "success", replicates, seed)
            except StatsError as error:
                parts.append(PartResult(label, None, str(error), cells))
                continue
            parts.append(PartResult(label, estimate, "", cells))
        results.append(FindingResult(number, FINDINGS[number], tuple(parts)))
    return results


# ----- the comparisons; each builder yields (label, comparison or None, cells, reason) -----
def _tasks(outcomes: OutcomeIndex, evaluation: str) -> list[str]:
    return sorted({arm.task for arm in outcomes.arms(evaluation)})


def _dynamic_pairs(outcomes: OutcomeIndex, task: str) -> list[tuple[Arm, Arm]]:
    """(K, P > own, none) against (K, own, none) on val2, for every such pair with data."""
    base = own_pedestrians(task)
    pairs = []
    for arm in outcomes.arms(PRIMARY):
        if arm.task == task and arm.augment == "none" and arm.pedestrians > base:
            baseline = Arm(task, arm.num_train_scenes, base, "none")
            if outcomes.has(baseline, PRIMARY):
                pairs.append((arm, baseline))
    return pairs


def _finding_1(outcomes):
    for task in ("pointnav", "socialnav"):
        label = f"{task}: training pedestrians minus none (same training scenes), val2"
        pairs = _dynamic_pairs(outcomes, task)
        if not pairs:
            yield label, None, 0, f"needs {task} trials with and without training pedestrians at one scene count"
            continue
        yield label, Comparison(label, (Contrast.difference(label, pairs, PRIMARY),)), len(pairs), ""


def _finding_2(outcomes):
    for task in ("pointnav", "socialnav"):
        label = f"{task}: gain of training pedestrians at <= {SMALL_SCENES} scenes minus at > {SMALL_SCENES}, val2"
        pairs = _dynamic_pairs(outcomes, task)
        small = [p for p in pairs if p[0].num_train_scenes <= SMALL_SCENES]
        large = [p for p in pairs if p[0].num_train_scenes > SMALL_SCENES]
        if not small or not large:
            yield label, None, 0, f"needs {task} pedestrian gains at <= {SMALL_SCENES} and > {SMALL_SCENES} scenes"
            continue
        contrast = Contrast.difference(label, small, PRIMARY).minus(Contrast.difference(label, large, PRIMARY), label)
        yield label, Comparison(label, (contrast,)), len(pairs), ""


def _cells(outcomes: OutcomeIndex, evaluation: str, wanted: list[tuple[int | None, str]]) -> list[dict]:
    """Per (task, training scenes) with data on ``evaluation`` for every ``(pedestrians, augment)`` wanted
    (pedestrians None: the task's own), the arms keyed by those pairs."""
    found = []
    for task in _tasks(outcomes, evaluation):
        for k in sorted({a.num_train_scenes for a in outcomes.arms(evaluation) if a.task == task}):
            arms = {(p, aug): Arm(task, k, own_pedestrians(task) if p is None else p, aug) for p, aug in wanted}
            if all(outcomes.has(arm, evaluation) for arm in arms.values()):
                found.append(arms)
    return found


def _pooled(label, cells, first, second, evaluation) -> Contrast:
    return Contrast.difference(label, [(cell[first], cell[second]) for cell in cells], evaluation)


def _finding_3(outcomes):
    none, crop, cutout, both = (None, "none"), (None, "crop"), (None, "cutout"), (None, "crop+cutout")
    label = "(Crop - none) and (Cutout - none), mean, val2"
    cells = _cells(outcomes, PRIMARY, [none, crop, cutout])
    if cells:
        contrast = Contrast.mean(
            label, [_pooled(label, cells, crop, none, PRIMARY), _pooled(label, cells, cutout, none, PRIMARY)]
        )
        yield label, Comparison(label, (contrast,)), len(cells), ""
    else:
        yield label, None, 0, "needs none, crop and cutout trials at one scene count"
    label = "Cutout - Crop+Cutout, val2"
    cells = _cells(outcomes, PRIMARY, [cutout, both])
    if cells:
        yield label, Comparison(label, (_pooled(label, cells, cutout, both, PRIMARY),)), len(cells), ""
    else:
        yield label, None, 0, "needs cutout and crop+cutout trials at one scene count"


def _finding_4(outcomes):
    label = f"Dyn+Crop beats each of Dyn and Crop (the smaller difference), val2; Dyn = {DYN_PEDESTRIANS} ppl"
    combined, dyn, crop = (DYN_PEDESTRIANS, "crop"), (DYN_PEDESTRIANS, "none"), (None, "crop")
    cells = _cells(outcomes, PRIMARY, [combined, dyn, crop])
    if not cells:
        yield label, None, 0, f"needs dyn:{DYN_PEDESTRIANS}+crop, dyn:{DYN_PEDESTRIANS} and crop trials"
        return
    contrasts = (
        _pooled("Dyn+Crop - Dyn", cells, combined, dyn, PRIMARY),
        _pooled("Dyn+Crop - Crop", cells, combined, crop, PRIMARY),
    )
    yield label, Comparison(label, contrasts), len(cells), ""


def sims_of(outcomes: OutcomeIndex, evaluation: str) -> set[str]:
    """The simulators ``evaluation``'s records ran in."""
    return {
        eval_sim(r) for (_, name), by_seed in outcomes.records.items() if name == evaluation for r in by_seed.values()
    }


def _finding_5(outcomes):
    present = [e for e in TRANSFER if e in outcomes.evaluations()]
    evaluations = [e for e in present if sims_of(outcomes, e) == {TRANSFER_SIM}]
    names = " and ".join(evaluations or TRANSFER)
    dyn = (DYN_PEDESTRIANS, "none")
    label = f"transfer drop (val2 - {names}, sim {TRANSFER_SIM}): each image augmentation's minus Dyn's, the smallest"
    if not evaluations:
        ran = [f"{e} ran in the {'/'.join(sorted(sims_of(outcomes, e)))} simulator" for e in present]
        found = f" ({'; '.join(ran)})" if ran else ""
        yield label, None, 0, f"needs a transfer evaluation with sim: {TRANSFER_SIM}{found}"
        return
    contrasts, cells_used = [], 0
    for image in ("crop", "cutout", "crop+cutout"):
        other = (None, image)
        found = [(e, _drop_cells(outcomes, e, [dyn, other])) for e in evaluations]
        found = [(e, cells) for e, cells in found if cells]
        if found:
            drops = [
                _pooled(label, cells, other, dyn, PRIMARY).minus(_pooled(label, cells, other, dyn, e), label)
                for e, cells in found
            ]
            contrasts.append(Contrast.mean(f"drop({image}) - drop(Dyn)", drops))
            cells_used += _count(found)
    if contrasts:
        yield label, Comparison(label, tuple(contrasts)), cells_used, ""
    else:
        yield label, None, 0, f"needs dyn:{DYN_PEDESTRIANS} and image-augmented trials on val2 and {names}"


def _drop_cells(outcomes: OutcomeIndex, evaluation: str, wanted) -> list[dict]:
    """:func:`_cells` on ``evaluation`` whose arms have val2 too."""
    cells = _cells(outcomes, evaluation, wanted)
    return [c for c in cells if all(outcomes.has(arm, PRIMARY) for arm in c.values())]


def _count(per_evaluation) -> int:
    return sum(len(cells) for _, cells in per_evaluation)
