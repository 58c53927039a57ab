"""``policies report SWEEP``: ``report.md`` and ``figures/`` from a sweep's ``results.jsonl`` and status files.

Sections: the five findings with their computed verdicts (:mod:`policies.sweep.findings`), the
Table I / II-style tables (training scenes x training pedestrians) of every trained task and
evaluation, the Fig. 4-style heatmap (markdown and ``figures/heatmap.png``), the transfer tables
(Table III: InteractiveNav success, SPL, effort efficiency, INS on the CAD-like card; every column
names the simulator it ran in) with each arm's transfer drop from val2 (split into the scene-style and
the simulator gap where the sweep has the kinematic counterpart), success on the training scenes
against val2, and the measured cost of every trial against the spec's estimate.
Nothing in the report is written by hand: a rerun on the same data gives the same file.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import yaml

from policies.errors import ConfigError
from policies.sweep import tables
from policies.sweep.cost import measured_trial
from policies.sweep.findings import DYN_PEDESTRIANS, KINEMATIC, TRANSFER, FindingResult, evaluate, sims_of
from policies.sweep.results import OutcomeIndex, arm_of, eval_sim, load_results
from policies.sweep.spec import PRIMARY, scenes_text
from policies.sweep.trials import read_status

__all__ = ["ReportError", "plot_heatmaps", "write_report"]

TASK_NAMES = {"pointnav": "PointNav", "socialnav": "SocialNav", "interactivenav": "InteractiveNav"}
TRANSFER_METRICS = {
    "interactivenav": (("success", "spl", "effort_efficiency", "ins"), ("Success", "SPL", "Effort Efficiency", "INS")),
    "pointnav": (("success", "spl"), ("Success", "SPL")),
}


class ReportError(ConfigError):
    """A sweep folder without results to report."""


def write_report(sweep: str | Path, out: str | Path | None = None, replicates: int = 10000, seed: int = 0) -> Path:
    """Write ``report.md`` and ``figures/`` for the sweep folder ``sweep`` into ``out`` (default: ``sweep``;
    another folder also gets a copy of ``results.jsonl``); returns the report's path."""
    sweep = Path(sweep)
    results = sweep / "results.jsonl"
    if not results.is_file():
        raise ReportError(f"{sweep}: no results.jsonl (run 'policies sweep SPEC --out {sweep}' first)")
    out = sweep if out is None else Path(out)
    out.mkdir(parents=True, exist_ok=True)
    records = load_results(results)
    if out.resolve() != sweep.resolve():
        shutil.copyfile(results, out / "results.jsonl")
    outcomes = OutcomeIndex(records)
    stored = sweep / "spec.yaml"
    spec = yaml.safe_load(stored.read_text()) if stored.is_file() else {}
    statuses = {p.parent.name: read_status(p.parent) for p in sorted((sweep / "trials").glob("*/status.json"))}
    seeds = max((len(outcomes.seeds(a, e)) for a, e in outcomes.records), default=None)
    findings = evaluate(outcomes, replicates, seed)

    name = spec.get("name") or (records[0]["sweep"] if records else sweep.name)
    states = {}
    for status in statuses.values():
        states[status.state] = states.get(status.state, 0) + 1
    lines = [
        f"# Sweep `{name}`: report",
        "",
        f"Spec `{spec.get('source') or '?'}`; trials {', '.join(f'{v} {k}' for k, v in sorted(states.items()))}; "
        f"{len(records)} results (trial x evaluation) in `results.jsonl`. Written by `policies report` "
        f"(bootstrap: {replicates} replicates, seed {seed}); nothing here is written by hand.",
        "",
        "Cells: success x 100, mean ± std over seeds (n - 1) of each seed's mean over the episodes; each seed's "
        "checkpoint selected on val1, reported on the evaluation named.",
        "",
    ]
    lines += findings_section(findings)
    lines += scene_tables_section(outcomes, seeds)
    lines += heatmap_section(outcomes, seeds, out)
    lines += transfer_section(outcomes, seeds)
    lines += regime_section(outcomes, seeds)
    lines += cost_section(statuses, records, spec)
    path = out / "report.md"
    path.write_text("\n".join(lines).rstrip() + "\n")
    return path


def findings_section(findings: list[FindingResult]) -> list[str]:
    lines = [
        "## Findings (computed)",
        "",
        "Each part is a paired comparison (same seeds, same episodes) with a bootstrap 95% interval over seeds "
        "and episodes; a part holds when the interval is above 0, does not hold below 0, and is inconclusive "
        "when it spans 0. A finding holds when every part that ran holds (`policies.sweep.findings`).",
        "",
        tables.markdown_table(
            ["finding", "verdict", "part", "difference (points)", "95% interval", "cells", "seeds", "verdict of part"],
            [row for finding in findings for row in _finding_rows(finding)],
        ),
        "",
    ]
    for finding in findings:
        reasons = [f"{p.label}: {p.reason}" for p in finding.parts if p.estimate is None]
        if reasons:
            lines.append(f"- Finding {finding.number} not run parts: " + "; ".join(reasons) + ".")
    return lines + [""]


def _finding_rows(finding: FindingResult) -> list[list[str]]:
    rows = []
    for k, part in enumerate(finding.parts):
        head = [f"{finding.number}. {finding.title}", f"**{finding.verdict}**"] if k == 0 else ["", ""]
        if part.estimate is None:
            rows.append([*head, part.label, "-", "-", "-", "-", "not run"])
            continue
        estimate = part.estimate
        episodes = ", ".join(f"{n} {name}" for name, n in sorted(estimate.episodes.items()))
        rows.append(
            [
                *head,
                part.label,
                f"{100 * estimate.value:+.1f}",
                f"[{100 * estimate.low:+.1f}, {100 * estimate.high:+.1f}]",
                str(part.cells),
                f"{len(estimate.seeds)} x {episodes} episodes",
                part.verdict,
            ]
        )
    return rows


def scene_tables_section(outcomes: OutcomeIndex, seeds: int | None) -> list[str]:
    lines = []
    skip = {*TRANSFER, *(f"{e}{KINEMATIC}" for e in TRANSFER), "train"}
    for evaluation in [PRIMARY] + [e for e in outcomes.evaluations() if e not in skip and e != PRIMARY]:
        for task in sorted({a.task for a in outcomes.arms(evaluation)}):
            scenes, pedestrians, cells = tables.scenes_by_pedestrians(outcomes, task, evaluation)
            if not cells:
                continue
            record = _any_record(outcomes, task, evaluation)
            kind = {"pointnav": "Table I", "socialnav": "Table II"}.get(record["eval"]["task"], "Table")
            lines += [
                f"## {kind}-style: trained on {TASK_NAMES.get(task, task)}, evaluated `{evaluation}` "
                f"({_eval_text(record)})",
                "",
                "Rows: training scenes; columns: pedestrians during training (no image augmentation); "
                "the best of each row in bold.",
                "",
                tables.scenes_table_markdown(scenes, pedestrians, cells, seeds),
                "",
            ]
    return lines


def heatmap_section(outcomes: OutcomeIndex, seeds: int | None, out: Path) -> list[str]:
    maps = {}
    for task in sorted({a.task for a in outcomes.arms(PRIMARY)}):
        found = tables.heatmap(outcomes, task)
        if found is not None:
            maps[task] = found
    lines = ["## Fig. 4-style heatmap: augmentation combinations, val2 success", ""]
    if not maps:
        return lines + ["No trials with the augmentation study's arms.", ""]
    png = plot_heatmaps(maps, out / "figures" / "heatmap.png")
    lines += [f"![heatmap]({png.relative_to(out)})", ""]
    for task, (k, cells) in maps.items():
        lines += [
            f"{TASK_NAMES.get(task, task)}, {scenes_text(k, 'training scenes')} "
            f"(Dyn = {DYN_PEDESTRIANS} pedestrians in training):",
            "",
            tables.heatmap_markdown(cells, seeds),
            "",
        ]
    return lines


def plot_heatmaps(maps: dict, out_png: Path) -> Path:
    """Fig. 4-style heatmaps, one panel per task: ``maps[task] = (K, cells)`` of :func:`tables.heatmap`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(maps), figsize=(4.2 * len(maps), 4.2), squeeze=False)
    for ax, (task, (k, cells)) in zip(axes[0], maps.items()):
        grid = np.full((len(tables.IMAGE_ROWS), 2), np.nan)
        for (image, dyn), (mean, std, n) in cells.items():
            grid[tables.IMAGE_ROWS.index(image), int(dyn)] = mean
        image = ax.imshow(np.ma.masked_invalid(grid), cmap="viridis", vmin=0, vmax=100)
        for (row, column), value in np.ndenumerate(grid):
            entry = cells.get((tables.IMAGE_ROWS[row], bool(column)))
            text = "not run" if entry is None else tables.cell_text(entry).replace(" ± ", "\n± ")
            color = "grey" if entry is None else ("black" if entry[0] > 60 else "white")
            ax.text(column, row, text, ha="center", va="center", color=color, fontsize=9)
        ax.set_xticks([0, 1], ["no Dyn", f"Dyn ({DYN_PEDESTRIANS})"])
        ax.set_yticks(range(len(tables.IMAGE_ROWS)), [tables.IMAGE_NAMES[i] for i in tables.IMAGE_ROWS])
        ax.set_title(f"{TASK_NAMES.get(task, task)}, {scenes_text(k)}: val2 success")
        fig.colorbar(image, ax=ax, fraction=0.05)
    fig.tight_layout()
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, dpi=120)
    plt.close(fig)
    return out_png


def transfer_section(outcomes: OutcomeIndex, seeds: int | None) -> list[str]:
    lines = []
    present = outcomes.evaluations()
    for evaluation in [n for e in TRANSFER for n in (e, f"{e}{KINEMATIC}") if n in present]:
        record = _first_record(outcomes, evaluation)
        sim = _sim_text(outcomes, evaluation)
        metrics, names = TRANSFER_METRICS.get(record["eval"]["task"], (("success", "spl"), ("Success", "SPL")))
        names = [f"{name} ({sim})" for name in names]
        paper = record["eval"]["task"] == "interactivenav" and sim == "dynamic"
        title = "Table III-style" if paper else "Transfer"
        lines += [f"## {title}: `{evaluation}` ({_eval_text(record)})", ""]
        for (task, k), rows in tables.arms_by_metrics(outcomes, evaluation, metrics).items():
            lines += [
                f"Trained on {TASK_NAMES.get(task, task)}, {scenes_text(k)}; metrics x 100 in the {sim} simulator, "
                "the best of each column in bold:",
                "",
                tables.arms_markdown(rows, metrics, names, seeds),
                "",
            ]
        if evaluation in TRANSFER:
            lines += _drops(outcomes, evaluation, seeds)
    return lines


def _drops(outcomes: OutcomeIndex, evaluation: str, seeds: int | None) -> list[str]:
    """The transfer drop tables of ``evaluation`` (val2 success minus its success, per arm)."""
    kinematic = f"{evaluation}{KINEMATIC}"
    kinematic = kinematic if kinematic in outcomes.evaluations() else None
    groups = tables.transfer_drops(outcomes, evaluation, kinematic)
    if not groups:
        return []
    val2 = _column(outcomes, PRIMARY)
    tasks = {_first_record(outcomes, e)["eval"]["task"] for e in (PRIMARY, evaluation)}
    scenes_gap = "scene-style gap" if len(tasks) == 1 else "scene-style + task gap"
    header = [
        "",
        f"val2 success ({val2})",
        f"`{kinematic}` success ({_column(outcomes, kinematic)})" if kinematic else "",
        f"`{evaluation}` success ({_column(outcomes, evaluation)})",
        "drop (points)",
        scenes_gap,
        "simulator gap",
    ]
    split = (
        f"; `{kinematic}` (the same task and scenes in the {_sim_text(outcomes, kinematic)} simulator) splits it "
        f"into the {scenes_gap} (val2 - `{kinematic}`) and the simulator gap (`{kinematic}` - `{evaluation}`)"
        if kinematic
        else f"; no `{evaluation}{KINEMATIC}` evaluation, so the scene-style and the simulator gap are not separated"
    )
    lines = []
    for (task, k), rows in groups.items():
        lines += [
            f"Transfer drop, trained on {TASK_NAMES.get(task, task)}, {scenes_text(k)}: success x 100, the drop is "
            f"val2 - `{evaluation}` per seed (positive: success lost in the transfer; Finding 5 compares it){split}:",
            "",
            tables.drops_markdown(rows, header, seeds),
            "",
        ]
    return lines


def _first_record(outcomes: OutcomeIndex, evaluation: str) -> dict:
    return next(r for (a, e), by in outcomes.records.items() if e == evaluation for r in by.values())


def _sim_text(outcomes: OutcomeIndex, evaluation: str) -> str:
    """The simulator of ``evaluation``'s records ("kinematic", "dynamic", or both joined when mixed)."""
    return "/".join(sorted(sims_of(outcomes, evaluation)))


def _column(outcomes: OutcomeIndex, evaluation: str) -> str:
    """``procgen-cad test, dynamic``: where a column's numbers come from."""
    e = _first_record(outcomes, evaluation)["eval"]
    return f"{TASK_NAMES.get(e['task'], e['task'])}, {e['scenes']} {e['split']}, {_sim_text(outcomes, evaluation)}"


def regime_section(outcomes: OutcomeIndex, seeds: int | None) -> list[str]:
    rows = tables.regime(outcomes)
    lines = ["## Training scenes against unseen scenes", ""]
    if not rows:
        return lines + ["No `train` evaluation (success on the trial's own training scenes) in this sweep.", ""]
    lines += [
        "Success on the trial's own training scenes (evaluation `train`) against val2: the paper studies the "
        "regime where the first is far above the second (the agent overfits its few training scenes).",
        "",
    ]
    body = [
        [arm.label, tables.cell_text(train, seeds), tables.cell_text(val, seeds), _gap(train, val)]
        for arm, train, val in rows
    ]
    return lines + [tables.markdown_table(["arm", "train scenes", "val2", "gap (points)"], body), ""]


def _gap(train: tuple, val: tuple) -> str:
    return "-" if not train[2] or not val[2] else f"{train[0] - val[0]:+.1f}"


def cost_section(statuses: dict, records: list[dict], spec: dict) -> list[str]:
    lines = [
        "## Cost (measured)",
        "",
        "Wall time of each stage, summed over attempts (an attempt killed with SIGKILL counts nothing for the "
        "stage it was in); evaluation speed counts the val1 candidates' episodes and every evaluation's.",
        "",
    ]
    if not statuses:
        return lines + ["No trial folders.", ""]
    episodes = _episodes_evaluated(records)
    body, arms = [], {}
    for trial, status in statuses.items():
        cost = measured_trial(status.stages)
        rate = cost["train_steps_per_second"]
        count = episodes.get(trial)
        body.append(
            [
                trial,
                status.state,
                str(cost["env_steps"] or "-"),
                _minutes(cost["train_seconds"]),
                "-" if rate is None else f"{rate:.0f}",
                _minutes(cost["select_seconds"] + cost["eval_seconds"]),
                "-" if count is None else str(count),
                _minutes(cost["seconds"]),
            ]
        )
        if status.state == "done":
            arm = next((arm_of(r) for r in records if r["trial"] == trial), None)
            if arm is not None:
                arms.setdefault(arm, []).append((cost, count))
    lines += [
        tables.markdown_table(
            [
                "trial",
                "state",
                "env steps",
                "train min",
                "train steps/s",
                "select + eval min",
                "episodes evaluated",
                "total min",
            ],
            body,
        ),
        "",
    ]
    done = [entry for entries in arms.values() for entry in entries]
    if done:
        per_arm = [
            [
                arm.label,
                str(len(entries)),
                _minutes(sum(c["seconds"] for c, _ in entries) / len(entries)),
                _hours(sum(c["seconds"] for c, _ in entries)),
            ]
            for arm, entries in sorted(arms.items())
        ]
        lines += [tables.markdown_table(["arm", "trials done", "mean per trial (min)", "arm total (h)"], per_arm), ""]
        steps = sum(c["env_steps"] or 0 for c, _ in done)
        train = sum(c["train_seconds"] for c, _ in done)
        evaluated = sum(n or 0 for _, n in done)
        evaluation = sum(c["select_seconds"] + c["eval_seconds"] for c, _ in done)
        measured = (steps / train if train else math.nan, evaluated / evaluation if evaluation else math.nan)
        estimate = spec.get("estimate") or {}
        lines += [
            f"Measured over the done trials: training {measured[0]:.0f} environment steps/s, evaluation "
            f"{measured[1]:.2f} episodes/s (selection included); the spec's estimate: "
            f"{estimate.get('train_steps_per_second', '-')} steps/s, "
            f"{estimate.get('evaluation_episodes_per_second', '-')} episodes/s kinematic, "
            f"{estimate.get('dynamic_evaluation_episodes_per_second') or 'default'} dynamic "
            "(the measured evaluation speed pools both simulators).",
            "",
        ]
    return lines


def _episodes_evaluated(records: list[dict]) -> dict[str, int]:
    """Per trial: candidates x val1 episodes + the episodes of each evaluation."""
    out: dict[str, int] = {}
    for record in records:
        selected = record["selected"]
        if record["trial"] not in out:
            out[record["trial"]] = len(selected.get("candidates", [])) * int(selected.get("episodes") or 0)
        out[record["trial"]] += int(record["eval"]["episodes"])
    return out


def _minutes(seconds: float | None) -> str:
    return "-" if seconds is None else f"{seconds / 60:.1f}"


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.2f}"


def _any_record(outcomes: OutcomeIndex, task: str, evaluation: str) -> dict:
    return next(r for (a, e), by in outcomes.records.items() if a.task == task and e == evaluation for r in by.values())


def _eval_text(record: dict) -> str:
    e = record["eval"]
    return (
        f"{TASK_NAMES.get(e['task'], e['task'])}, {e['scenes']} {e['split']}, {e['pedestrians']} pedestrians "
        f"({e.get('pedestrian_model') or 'paper'}), {e['episodes']} episodes, sim {eval_sim(record)}"
    )
