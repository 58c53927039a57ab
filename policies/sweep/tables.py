"""The report's tables as data and markdown: the paper's Tables I-III and Fig. 4, the regime and the cost.

Cells are success (or another metric) x 100, the mean over seeds of each seed's mean over episodes,
and the standard deviation over seeds (n - 1; "-" with one seed), as the paper prints them.

- :func:`scenes_by_pedestrians` - Tables I / II: rows training scenes, columns training pedestrians
  (no image augmentation), for one trained task and one evaluation; the best of each row in bold.
- :func:`heatmap` - Fig. 4: rows the image augmentation (none, Crop, Cutout, Crop+Cutout), columns
  without and with Dyn (6 pedestrians), at one training-scene count.
- :func:`arms_by_metrics` - Table III: rows the augmentations, columns metrics (InteractiveNav:
  success, SPL, effort efficiency, INS), for one evaluation.
- :func:`transfer_drops` - the transfer drop of each arm: val2 against a transfer evaluation, split by
  its kinematic counterpart into the scene-style gap and the simulator gap.
- :func:`regime` - success on the training scenes against val2 (the overfitting the paper studies).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from policies.sweep.findings import DYN_PEDESTRIANS, own_pedestrians
from policies.sweep.results import OutcomeIndex
from policies.sweep.spec import PRIMARY, Arm

__all__ = [
    "DROP_COLUMNS",
    "IMAGE_ROWS",
    "arm_name",
    "arms_by_metrics",
    "cell",
    "heatmap",
    "markdown_table",
    "regime",
    "transfer_drops",
]

IMAGE_ROWS = ("none", "crop", "cutout", "crop+cutout")
"""The heatmap's rows: every combination of Crop and Cutout."""

IMAGE_NAMES = {"none": "none", "crop": "Crop", "cutout": "Cutout", "crop+cutout": "Crop+Cutout"}


def arm_name(arm: Arm) -> str:
    """Table III's row names: "No augmentation", "Dynamic", "Dynamic+crop", "Crop+Cutout", ..."""
    image = IMAGE_NAMES.get(arm.augment, arm.augment)
    if arm.pedestrians == own_pedestrians(arm.task):
        return "No augmentation" if arm.augment == "none" else image
    dynamic = "Dynamic" if arm.pedestrians == DYN_PEDESTRIANS else f"Dynamic ({arm.pedestrians} ppl)"
    return dynamic if arm.augment == "none" else f"{dynamic}+{image.lower()}"


def cell(values: np.ndarray) -> tuple[float, float, int]:
    """``(mean, std over seeds (n - 1; NaN for one), n)`` of per-seed values, x 100."""
    values = np.asarray(values, dtype=np.float64)
    values = values[np.isfinite(values)] * 100
    if not len(values):
        return math.nan, math.nan, 0
    std = float(values.std(ddof=1)) if len(values) > 1 else math.nan
    return float(values.mean()), std, len(values)


def cell_text(entry: tuple[float, float, int] | None, seeds: int | None = None, bold: bool = False) -> str:
    """``41.3 ± 2.1`` (``(2 seeds)`` added when fewer than ``seeds``), ``**...**`` when bold; "-" when empty."""
    if entry is None or entry[2] == 0:
        return "-"
    mean, std, n = entry
    text = f"{mean:.1f}" + ("" if math.isnan(std) else f" ± {std:.1f}")
    if seeds is not None and n < seeds:
        text += f" ({n} seed{'s' if n > 1 else ''})"
    return f"**{text}**" if bold else text


def markdown_table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines)


def scenes_by_pedestrians(outcomes: OutcomeIndex, task: str, evaluation: str, metric: str = "success"):
    """``(scenes, pedestrians, cells)`` of Table I / II: cells[(K, P)] = :func:`cell` (augment none)."""
    arms = [a for a in outcomes.arms(evaluation) if a.task == task and a.augment == "none"]
    cells = {(a.num_train_scenes, a.pedestrians): cell(outcomes.means(a, evaluation, metric)) for a in arms}
    scenes = sorted({k for k, _ in cells})
    pedestrians = sorted({p for _, p in cells})
    return scenes, pedestrians, cells


def scenes_table_markdown(scenes, pedestrians, cells, seeds: int | None = None) -> str:
    """Rows training scenes, columns pedestrians; the best mean of each row in bold."""
    rows = []
    for k in scenes:
        means = {p: cells[(k, p)][0] for p in pedestrians if (k, p) in cells and cells[(k, p)][2]}
        best = max(means.values()) if len(means) > 1 else None
        rows.append(
            [str(k)]
            + [cell_text(cells.get((k, p)), seeds, bold=best is not None and means.get(p) == best) for p in pedestrians]
        )
    return markdown_table(["train scenes", *(f"{p} ppl" for p in pedestrians)], rows)


def heatmap(outcomes: OutcomeIndex, task: str, evaluation: str = PRIMARY):
    """``(K, cells)`` of Fig. 4 for ``task``: cells[(image, dyn)] = :func:`cell`, dyn False/True, at the
    training-scene count with the most cells (ties: the one nearest 8, the paper's); None without data."""
    own = own_pedestrians(task)
    by_scenes: dict[int, dict] = {}
    for arm in outcomes.arms(evaluation):
        if arm.task != task or arm.augment not in IMAGE_ROWS or arm.pedestrians not in (own, DYN_PEDESTRIANS):
            continue
        dyn = arm.pedestrians == DYN_PEDESTRIANS and DYN_PEDESTRIANS != own
        by_scenes.setdefault(arm.num_train_scenes, {})[(arm.augment, dyn)] = cell(outcomes.means(arm, evaluation))
    if not by_scenes:
        return None
    k = max(by_scenes, key=lambda k: (len(by_scenes[k]), -abs(k - 8), -k))
    return k, by_scenes[k]


def heatmap_markdown(cells: dict, seeds: int | None = None) -> str:
    rows = [
        [IMAGE_NAMES[image]] + [cell_text(cells.get((image, dyn)), seeds) for dyn in (False, True)]
        for image in IMAGE_ROWS
    ]
    return markdown_table(["image augmentation", "no Dyn", f"Dyn ({DYN_PEDESTRIANS} ppl)"], rows)


def arms_by_metrics(outcomes: OutcomeIndex, evaluation: str, metrics: Sequence[str]):
    """``{(task, K): {arm: {metric: cell}}}`` for Table III-style tables (rows in :func:`arm_order`)."""
    groups: dict[tuple[str, int], dict] = {}
    for arm in outcomes.arms(evaluation):
        values = {m: cell(outcomes.means(arm, evaluation, m)) for m in metrics}
        groups.setdefault((arm.task, arm.num_train_scenes), {})[arm] = values
    ordered = {}
    for key, rows in sorted(groups.items()):
        ordered[key] = dict(sorted(rows.items(), key=lambda item: arm_order(item[0])))
    return ordered


def arm_order(arm: Arm) -> tuple:
    """Table III's order: no augmentation, Dynamic (and its combinations), then image augmentations."""
    dynamic = arm.pedestrians != own_pedestrians(arm.task)
    image = IMAGE_ROWS.index(arm.augment) if arm.augment in IMAGE_ROWS else len(IMAGE_ROWS)
    return (dynamic or arm.augment != "none", not dynamic, arm.pedestrians, image, arm.augment)


def arms_markdown(rows: dict, metrics: Sequence[str], names: Sequence[str], seeds: int | None = None) -> str:
    best = {m: max((v[m][0] for v in rows.values() if v[m][2]), default=None) for m in metrics}
    body = [
        [arm_name(arm)] + [cell_text(v[m], seeds, bold=len(rows) > 1 and v[m][0] == best[m]) for m in metrics]
        for arm, v in rows.items()
    ]
    return markdown_table(["", *names], body)


def regime(outcomes: OutcomeIndex, train: str = "train") -> list[tuple[Arm, tuple, tuple]]:
    """``[(arm, train-scene cell, val2 cell)]`` for arms with both evaluations."""
    return [
        (arm, cell(outcomes.means(arm, train)), cell(outcomes.means(arm, PRIMARY)))
        for arm in outcomes.arms(train)
        if outcomes.has(arm, PRIMARY)
    ]


DROP_COLUMNS = ("val2", "kinematic", "transfer", "drop", "scenes", "simulator")
"""The keys of a :func:`transfer_drops` row: success on val2, on the kinematic counterpart and on the
transfer; the drop val2 - transfer and its parts val2 - kinematic (scenes) and kinematic - transfer
(simulator)."""


def transfer_drops(outcomes: OutcomeIndex, evaluation: str, kinematic: str | None = None, metric: str = "success"):
    """``{(task, K): {arm: {key: cell or None}}}`` (keys :data:`DROP_COLUMNS`; rows in :func:`arm_order`) for
    the arms with val2 and ``evaluation``; the differences are per seed (the seeds both have), then
    :func:`cell`. Without ``kinematic`` (or its data), its three cells are None."""
    groups: dict[tuple[str, int], dict] = {}
    for arm in outcomes.arms(evaluation):
        if not outcomes.has(arm, PRIMARY):
            continue
        val2, transfer = _by_seed(outcomes, arm, PRIMARY, metric), _by_seed(outcomes, arm, evaluation, metric)
        middle = _by_seed(outcomes, arm, kinematic, metric) if kinematic and outcomes.has(arm, kinematic) else None
        row = {
            "val2": cell(list(val2.values())),
            "transfer": cell(list(transfer.values())),
            "drop": _difference(val2, transfer),
            "kinematic": None if middle is None else cell(list(middle.values())),
            "scenes": None if middle is None else _difference(val2, middle),
            "simulator": None if middle is None else _difference(middle, transfer),
        }
        groups.setdefault((arm.task, arm.num_train_scenes), {})[arm] = row
    return {
        key: dict(sorted(rows.items(), key=lambda item: arm_order(item[0]))) for key, rows in sorted(groups.items())
    }


def _by_seed(outcomes: OutcomeIndex, arm: Arm, evaluation: str, metric: str) -> dict[int, float]:
    return {
        s: outcomes.record(arm, evaluation, s)["metrics"].get(metric, math.nan) for s in outcomes.seeds(arm, evaluation)
    }


def _difference(first: dict[int, float], second: dict[int, float]) -> tuple[float, float, int]:
    """:func:`cell` of first - second per seed, over the seeds both have."""
    return cell([first[s] - second[s] for s in sorted(set(first) & set(second))])


def drops_markdown(rows: dict, header: Sequence[str], seeds: int | None = None) -> str:
    """A :func:`transfer_drops` group as a table: ``header`` names the arm column and each of
    :data:`DROP_COLUMNS` that has data (the kinematic ones are left out when no row has them)."""
    keys = [k for k in DROP_COLUMNS if any(v[k] is not None for v in rows.values())]
    names = dict(zip(DROP_COLUMNS, header[1:]))
    body = [
        [arm_name(arm)]
        + [_signed(v[k], seeds) if k in ("drop", "scenes", "simulator") else cell_text(v[k], seeds) for k in keys]
        for arm, v in rows.items()
    ]
    return markdown_table([header[0], *(names[k] for k in keys)], body)


def _signed(entry, seeds: int | None) -> str:
    text = cell_text(entry, seeds)
    return text if text == "-" or text.startswith("-") else f"+{text}"
