"""policies.sweep.findings and policies report on planted sweeps whose answers are known: every finding's
verdict follows the planted effects (and flips with them), the tables and the heatmap show the planted
rates, a sweep without the data for a finding says "not run"."""

from __future__ import annotations

import re

import numpy as np
import pytest

from policies.cli import main
from policies.sweep.findings import FINDINGS, evaluate
from policies.sweep.results import OutcomeIndex, write_trial_records
from policies.sweep.spec import Arm
from policies.sweep.trials import StatusFile
from tests.policies.sweep.planted import planted_records


def arm(k: int, pedestrians: int, augment: str = "none") -> Arm:
    return Arm("pointnav", k, pedestrians, augment)


# planted success rates: each finding holds by at least 10 points on 3 seeds x 300 shared episodes
VAL2 = {
    arm(2, 0): 0.30,
    arm(2, 6): 0.50,
    arm(16, 0): 0.60,
    arm(16, 6): 0.60,
    arm(2, 0, "crop"): 0.40,
    arm(2, 0, "cutout"): 0.45,
    arm(2, 0, "crop+cutout"): 0.33,
    arm(2, 6, "crop"): 0.62,
}
# transfer-interactivenav (sim dynamic): drops from val2 of none 10, Dyn 2, Crop 14, Cutout 15 points
TRANSFER = {arm(2, 0): 0.20, arm(2, 6): 0.48, arm(2, 0, "crop"): 0.26, arm(2, 0, "cutout"): 0.30}
TRAIN = {arm(2, 0): 0.80, arm(2, 6): 0.75}


def planted_sweep(
    val2=VAL2, transfer=TRANSFER, train=TRAIN, seeds=(0, 1, 2), transfer_sim=None, kinematic=None
) -> list[dict]:
    records = planted_records(val2, seeds=seeds, episodes=300, evaluation="val2", seed=0)
    if transfer:
        records += planted_records(
            transfer, seeds=seeds, episodes=300, evaluation="transfer-interactivenav", seed=1, sim=transfer_sim
        )
    if kinematic:
        records += planted_records(
            kinematic, seeds=seeds, episodes=300, evaluation="transfer-interactivenav-kinematic", seed=3
        )
    if train:
        records += planted_records(train, seeds=seeds, episodes=100, evaluation="train", seed=2)
    return records


def verdicts(records) -> dict[int, str]:
    return {f.number: f.verdict for f in evaluate(OutcomeIndex(records), replicates=2000)}


def test_every_finding_holds_where_the_planted_effects_say_so():
    results = {f.number: f for f in evaluate(OutcomeIndex(planted_sweep()), replicates=2000)}
    assert {n: f.verdict for n, f in results.items()} == {1: "holds", 2: "holds", 3: "holds", 4: "holds", 5: "holds"}
    one = results[1].parts
    assert [p.verdict for p in one] == ["holds", "not run"]  # no SocialNav trials
    assert one[0].cells == 2  # (2 scenes, 6 ppl) and (16 scenes, 6 ppl) against their baselines
    assert one[0].estimate.value == pytest.approx(0.1, abs=0.03)  # mean of +0.20 and +0.00
    assert results[2].parts[0].estimate.value == pytest.approx(0.2, abs=0.03)  # +0.20 at 2 scenes - 0 at 16
    assert results[4].parts[0].estimate.value == pytest.approx(0.12, abs=0.03)  # 0.62 - 0.50, the smaller gain
    (five,) = results[5].parts  # Crop's drop (14 points) minus Dyn's (2), the closer of Crop and Cutout
    assert five.estimate.value == pytest.approx(0.12, abs=0.03) and "sim dynamic" in five.label


@pytest.mark.parametrize(
    "change, finding, expected",
    [
        ({arm(2, 6): 0.10, arm(16, 6): 0.40}, 1, "does not hold"),
        ({arm(16, 6): 0.85}, 2, "does not hold"),
        ({arm(2, 0, "crop+cutout"): 0.60}, 3, "does not hold"),
        ({arm(2, 6, "crop"): 0.51}, 4, "inconclusive"),
    ],
    ids=["dyn hurts", "dyn helps more with many scenes", "crop+cutout beats cutout", "dyn+crop ties dyn"],
)
def test_the_verdict_follows_the_data(change, finding, expected):
    assert verdicts(planted_sweep(val2={**VAL2, **change}))[finding] == expected


def test_transfer_where_an_image_augmentation_beats_dyn_does_not_hold():
    assert verdicts(planted_sweep(transfer={**TRANSFER, arm(2, 0, "cutout"): 0.7}))[5] == "does not hold"


def test_finding_5_compares_the_transfer_drops_not_the_transfer_success():
    # Dyn still has the best transfer success (0.40 against 0.36), but loses 10 points to Crop's 4 and Cutout's 9
    transfer = {arm(2, 0): 0.20, arm(2, 6): 0.40, arm(2, 0, "crop"): 0.36, arm(2, 0, "cutout"): 0.36}
    assert verdicts(planted_sweep(transfer=transfer))[5] == "does not hold"


def test_finding_5_reads_only_a_transfer_in_the_dynamic_simulator():
    (five,) = {f.number: f for f in evaluate(OutcomeIndex(planted_sweep(transfer_sim="kinematic")), 200)}[5].parts
    assert five.verdict == "not run"
    assert "needs a transfer evaluation with sim: dynamic" in five.reason and "kinematic simulator" in five.reason


def test_findings_without_their_arms_are_not_run():
    only_finding_1 = {arm(2, 0): 0.3, arm(2, 6): 0.5}
    assert verdicts(planted_sweep(val2=only_finding_1, transfer=None, train=None)) == {
        1: "holds",
        2: "not run",
        3: "not run",
        4: "not run",
        5: "not run",
    }


def write_sweep(folder, records) -> None:
    """A sweep folder as policies sweep leaves it: trial folders with status and records, results.jsonl."""
    from policies.sweep.results import assemble

    by_trial: dict[str, list] = {}
    for r in records:
        by_trial.setdefault(r["trial"], []).append(r)
    for trial, rows in by_trial.items():
        status = StatusFile(folder / "trials" / trial, trial)
        status.status.stages = {"train": {"done": True, "seconds": 600.0, "env_steps": 390000}}
        status.status.stages["select"] = {"done": True, "seconds": 120.0}
        status.status.stages["eval:val2"] = {"done": True, "seconds": 60.0}
        status.finish()
        write_trial_records(folder / "trials" / trial, rows)
    assemble(folder)


def test_the_report_writes_the_tables_the_heatmap_and_the_computed_verdicts(tmp_path, capsys):
    sweep, out = tmp_path / "sweep", tmp_path / "results"
    write_sweep(sweep, planted_sweep())
    assert main(["report", str(sweep), "--out", str(out), "--replicates", "2000"]) == 0
    assert f"wrote {out / 'report.md'}" in capsys.readouterr().out
    text = (out / "report.md").read_text()
    assert (out / "results.jsonl").read_bytes() == (sweep / "results.jsonl").read_bytes()
    assert (out / "figures" / "heatmap.png").stat().st_size > 10_000
    for number, title in FINDINGS.items():
        assert re.search(rf"\| {number}\. {re.escape(title)} \| \*\*holds\*\* \|", text), number

    table = section(text, "## Table I-style")
    assert "| train scenes | 0 ppl | 6 ppl |" in table
    rows = {line.split("|")[1].strip(): line for line in table.splitlines() if re.match(r"\| \d+ \|", line)}
    planted = np.random.default_rng(0).random((3, 300))  # planted_records' draws for val2
    per_seed = (planted < 0.5).mean(axis=1) * 100
    assert f"**{per_seed.mean():.1f} ± {per_seed.std(ddof=1):.1f}**" in rows["2"]  # 6 ppl, the row's best
    assert set(rows) == {"2", "16"}

    heatmap = section(text, "## Fig. 4-style heatmap")
    assert "PointNav, 2 training scenes" in heatmap and "![heatmap](figures/heatmap.png)" in heatmap
    crop_cutout = next(line for line in heatmap.splitlines() if line.startswith("| Crop+Cutout |"))
    assert crop_cutout.endswith("| - |")  # Crop+Cutout with Dyn: not in the sweep

    transfer = section(text, "## Table III-style: `transfer-interactivenav`")
    assert "procgen-cad test, 0 pedestrians (paper), 300 episodes, sim dynamic)" in transfer.splitlines()[0]
    header = "| | Success (dynamic) | SPL (dynamic) | Effort Efficiency (dynamic) | INS (dynamic) |"
    assert header in transfer.replace("|  |", "| |")
    tables = transfer.split("Transfer drop")
    names = [
        line.split("|")[1].strip() for line in tables[0].splitlines() if line.startswith("| ") and "---" not in line
    ]
    assert names[1:] == ["No augmentation", "Dynamic", "Crop", "Cutout"]
    drops = tables[1]
    assert (
        "| | val2 success (PointNav, procgen-scan val2, kinematic) | `transfer-interactivenav` success "
        "(InteractiveNav, procgen-cad test, dynamic) | drop (points) |" in drops.replace("|  |", "| |")
    )
    assert "scene-style and the simulator gap are not separated" in drops and "simulator gap |" not in drops

    regime = section(text, "## Training scenes against unseen scenes")
    assert "pointnav, 2 scenes, 0 ppl, none" in regime and "gap (points)" in regime

    cost = section(text, "## Cost")
    assert "| pointnav-k2-p0-none-seed0 | done | 390000 | 10.0 | 650 | 3.0 |" in cost
    assert "training 650 environment steps/s" in cost


def test_a_kinematic_counterpart_splits_the_transfer_drop_into_scenes_and_simulator(tmp_path):
    kinematic = {arm(2, 0): 0.25, arm(2, 6): 0.50, arm(2, 0, "crop"): 0.30, arm(2, 0, "cutout"): 0.40}
    sweep = tmp_path / "sweep"
    write_sweep(sweep, planted_sweep(kinematic=kinematic))
    assert main(["report", str(sweep), "--replicates", "200"]) == 0
    text = (sweep / "report.md").read_text()
    scenes_only = section(text, "## Transfer: `transfer-interactivenav-kinematic`")
    assert (
        "sim kinematic)" in scenes_only.splitlines()[0] and "| Success (kinematic) | SPL (kinematic) |" in scenes_only
    )
    drops = section(text, "## Table III-style: `transfer-interactivenav`").split("Transfer drop")[1]
    assert (
        "| val2 success (PointNav, procgen-scan val2, kinematic) | `transfer-interactivenav-kinematic` success "
        "(InteractiveNav, procgen-cad test, kinematic) | `transfer-interactivenav` success (InteractiveNav, "
        "procgen-cad test, dynamic) | drop (points) | scene-style + task gap | simulator gap |" in drops
    )
    crop = next(line for line in drops.splitlines() if line.startswith("| Crop |")).split("|")[2:-1]
    val2, middle, dynamic, drop, scenes, simulator = (float(c.split("±")[0].replace("+", "")) for c in crop)
    assert drop == pytest.approx(val2 - dynamic, abs=0.11) and drop == pytest.approx(scenes + simulator, abs=0.11)
    planted = {
        seed: (np.random.default_rng(seed).random((3, 300)) < rate).mean() * 100
        for seed, rate in ((0, 0.40), (3, 0.30), (1, 0.26))
    }  # planted_records' draws: val2, the kinematic, the dynamic
    assert (val2, middle, dynamic) == tuple(pytest.approx(planted[seed], abs=0.051) for seed in (0, 3, 1))
    assert "evaluated `transfer-interactivenav-kinematic`" not in text  # no Table I-style table of it


def test_a_report_of_a_folder_without_results_fails_in_one_line(tmp_path, capsys):
    assert main(["report", str(tmp_path)]) == 2
    assert "no results.jsonl" in capsys.readouterr().err


def section(text: str, heading: str) -> str:
    start = text.index(heading)
    end = text.find("\n## ", start + 1)
    return text[start : end if end > 0 else None]
