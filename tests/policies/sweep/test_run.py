"""policies.sweep.run over a fake trial runner: done trials are skipped, interrupted ones resumed, a failed
one recorded with its error while the others finish; results.jsonl holds each done trial once."""

from __future__ import annotations

import json

import pytest
import yaml

from policies.sweep.executors import LocalExecutor
from policies.sweep.results import load_results
from policies.sweep.run import SweepError, parse_only, run_sweep, select_trials
from policies.sweep.spec import SpecError, spec_from_dict
from policies.sweep.trials import read_status, trial_lock
from tests.policies.sweep.planted import FakeRunner, read_calls

SPEC = {
    "name": "fake",
    "fixed": {"scenes": "procgen-mini", "steps": 64},
    "protocol": {"evaluations": {"train": {"scenes": "trial", "split": "train"}}},
    "grids": [
        {"name": "a", "num_train_scenes": [1, 2], "pedestrians": [0, 3], "seed": [0], "evaluations": []},
        {"name": "b", "num_train_scenes": [1], "pedestrians": [0], "seed": [0]},
    ],
}
IDS = [f"pointnav-k{k}-p{p}-none-seed0" for k in (1, 2) for p in (0, 3)]


def sweep(tmp_path, runner, spec=SPEC, only=None, retry_failed=True, max_parallel=1):
    lines = []
    summary = run_sweep(
        spec_from_dict(spec), tmp_path / "out", LocalExecutor(max_parallel), runner, only, retry_failed, lines.append
    )
    return summary, lines


def test_trials_of_overlapping_grids_run_once_with_every_evaluation():
    trials = spec_from_dict(SPEC).trials()
    assert [t.id for t in trials] == IDS
    shared = trials[0]
    assert shared.grids == ("a", "b") and [e.name for e in shared.evaluations] == ["val2", "train"]
    assert [e.name for e in trials[1].evaluations] == ["val2"]


def test_a_sweep_runs_every_trial_and_writes_each_result_once(tmp_path):
    runner = FakeRunner(str(tmp_path / "calls.jsonl"))
    summary, _ = sweep(tmp_path, runner)
    assert sorted(summary.done) == IDS and not summary.failed and not summary.skipped
    records = load_results(tmp_path / "out" / "results.jsonl")
    assert [(r["trial"], r["evaluation"]) for r in records] == [
        (IDS[0], "val2"),
        (IDS[0], "train"),
        (IDS[1], "val2"),
        (IDS[2], "val2"),
        (IDS[3], "val2"),
    ]
    for trial in IDS:
        status = read_status(tmp_path / "out" / "trials" / trial)
        assert status.state == "done" and status.attempts == 1 and status.stages["train"]["done"]


def test_a_rerun_skips_finished_trials(tmp_path):
    runner = FakeRunner(str(tmp_path / "calls.jsonl"))
    sweep(tmp_path, runner)
    before = (tmp_path / "out" / "results.jsonl").read_text()
    summary, lines = sweep(tmp_path, runner)
    assert sorted(summary.skipped) == IDS and not summary.done
    assert len(read_calls(tmp_path / "calls.jsonl")) == len(IDS)  # no second call
    assert (tmp_path / "out" / "results.jsonl").read_text() == before
    assert "4 done before, 0 to run" in lines[0]


def test_a_failed_trial_records_its_error_and_the_others_finish(tmp_path):
    runner = FakeRunner(str(tmp_path / "calls.jsonl"), fail=(IDS[1],))
    summary, lines = sweep(tmp_path, runner)
    assert summary.failed == {IDS[1]: "RuntimeError: planted failure"}
    assert sorted(summary.done) == [IDS[0], IDS[2], IDS[3]]
    status = read_status(tmp_path / "out" / "trials" / IDS[1])
    assert status.state == "failed" and status.error == "RuntimeError: planted failure"
    assert "planted failure" in (tmp_path / "out" / "trials" / IDS[1] / status.log).read_text()  # the traceback
    assert IDS[1] not in {r["trial"] for r in load_results(tmp_path / "out" / "results.jsonl")}
    assert any(IDS[1] in line and "failed" in line for line in lines)

    # --skip-failed leaves it; a plain rerun retries it (and it now succeeds) without rerunning its train stage
    summary, _ = sweep(tmp_path, runner, retry_failed=False)
    assert summary.failed == {IDS[1]: "RuntimeError: planted failure"}
    assert len(read_calls(tmp_path / "calls.jsonl")) == 4
    summary, _ = sweep(tmp_path, FakeRunner(str(tmp_path / "calls.jsonl")))
    assert summary.done == [IDS[1]] and summary.resumed == [IDS[1]]
    assert read_calls(tmp_path / "calls.jsonl")[-1] == {"trial": IDS[1], "attempt": 2, "train_was_done": True}
    assert read_status(tmp_path / "out" / "trials" / IDS[1]).state == "done"


def test_an_interrupted_sweep_resumes_the_running_trial_and_runs_the_rest(tmp_path):
    runner = FakeRunner(str(tmp_path / "calls.jsonl"), interrupt=(IDS[1],))
    with pytest.raises(KeyboardInterrupt):
        sweep(tmp_path, runner)
    out = tmp_path / "out"
    assert read_status(out / "trials" / IDS[0]).state == "done"
    interrupted = read_status(out / "trials" / IDS[1])
    assert interrupted.state == "running" and interrupted.stage == "train"
    assert read_status(out / "trials" / IDS[2]).state == "pending"  # listed, never started
    assert [r["trial"] for r in load_results(out / "results.jsonl")] == [IDS[0], IDS[0]]

    summary, _ = sweep(tmp_path, runner)
    assert summary.skipped == [IDS[0]] and sorted(summary.done) == IDS[1:] and summary.resumed == [IDS[1]]
    calls = [c for c in read_calls(tmp_path / "calls.jsonl") if c["trial"] == IDS[1]]
    assert [c["attempt"] for c in calls] == [1, 2]
    assert (out / "trials" / IDS[1] / "checkpoints.txt").read_text() == "xx"  # its train stage continued
    assert read_status(out / "trials" / IDS[1]).attempts == 2
    assert len(load_results(out / "results.jsonl")) == 5


def test_only_keeps_the_matching_trials_and_a_pilot_adds_to_the_same_folder(tmp_path):
    only = parse_only(["num_train_scenes=1", "pedestrians=0,3"])
    assert only == {"num_train_scenes": {"1"}, "pedestrians": {"0", "3"}}
    assert [t.id for t in select_trials(spec_from_dict(SPEC).trials(), only)] == IDS[:2]
    runner = FakeRunner(str(tmp_path / "calls.jsonl"))
    summary, _ = sweep(tmp_path, runner, only=only)
    assert sorted(summary.done) == IDS[:2]
    summary, _ = sweep(tmp_path, runner)
    assert sorted(summary.skipped) == IDS[:2] and sorted(summary.done) == IDS[2:]
    with pytest.raises(SpecError, match="expected AXIS=VALUE"):
        parse_only(["scenes=1"])
    with pytest.raises(SweepError, match="no trial"):
        sweep(tmp_path, runner, only={"seed": {"7"}})


def test_a_folder_refuses_a_spec_with_other_fixed_settings_but_takes_new_grids(tmp_path):
    runner = FakeRunner(str(tmp_path / "calls.jsonl"))
    sweep(tmp_path, runner)
    stored = yaml.safe_load((tmp_path / "out" / "spec.yaml").read_text())
    assert stored["fixed"]["steps"] == 64 and stored["name"] == "fake"
    changed = json.loads(json.dumps(SPEC))
    changed["fixed"]["steps"] = 128
    with pytest.raises(SweepError, match=r"fixed\.steps differ"):
        sweep(tmp_path, runner, spec=changed)
    more = json.loads(json.dumps(SPEC))
    more["grids"][0]["seed"] = [0, 1]
    summary, _ = sweep(tmp_path, runner, spec=more)
    assert len(summary.done) == 4 and len(summary.skipped) == 4
    capped = json.loads(json.dumps(more))
    capped["fixed"]["max_geodesic"] = 15
    with pytest.raises(SweepError, match=r"fixed\.max_geodesic, protocol\.evaluations differ"):  # theirs follow it
        sweep(tmp_path, runner, spec=capped)


def test_a_folder_made_before_the_route_cap_existed_takes_the_same_spec(tmp_path):
    runner = FakeRunner(str(tmp_path / "calls.jsonl"))
    sweep(tmp_path, runner)
    path = tmp_path / "out" / "spec.yaml"
    stored = yaml.safe_load(path.read_text())
    assert stored["fixed"].pop("max_geodesic") is None
    assert all("max_geodesic" not in e for e in stored["protocol"]["evaluations"])  # unset: not recorded
    path.write_text(yaml.safe_dump(stored, sort_keys=False))  # as a folder of an older dynnav holds it
    summary, _ = sweep(tmp_path, runner)
    assert len(summary.skipped) == 4


def test_a_trial_held_by_another_process_is_reported_busy(tmp_path):
    runner = FakeRunner(str(tmp_path / "calls.jsonl"))
    folder = tmp_path / "out" / "trials" / IDS[0]
    with trial_lock(folder) as locked:
        assert locked
        summary, _ = sweep(tmp_path, runner, only={"num_train_scenes": {"1"}, "pedestrians": {"0"}})
    assert summary.busy == [IDS[0]] and not summary.done
    assert read_calls(tmp_path / "calls.jsonl") == []


def test_a_folder_another_sweep_holds_is_refused_before_any_trial_runs(tmp_path):
    runner = FakeRunner(str(tmp_path / "calls.jsonl"))
    with trial_lock(tmp_path / "out", ".sweep.lock") as locked:
        assert locked
        with pytest.raises(SweepError, match="out: another sweep is running in this folder"):
            sweep(tmp_path, runner)
    assert read_calls(tmp_path / "calls.jsonl") == []
    summary, _ = sweep(tmp_path, runner)  # released: the folder is free again
    assert sorted(summary.done) == IDS


def test_parallel_local_trials_all_finish(tmp_path):
    summary, _ = sweep(tmp_path, FakeRunner(str(tmp_path / "calls.jsonl"), fail=(IDS[3],)), max_parallel=3)
    assert sorted(summary.done) == IDS[:3] and list(summary.failed) == [IDS[3]]
    assert len(load_results(tmp_path / "out" / "results.jsonl")) == 4


def test_a_record_names_the_simulator_and_pedestrian_model_its_evaluation_ran_in(tmp_path):
    from policies.sweep.results import build_records, eval_sim
    from policies.sweep.spec import EvaluationSpec, Trial

    trial = Trial(
        "pointnav",
        1,
        0,
        "none",
        0,
        evaluations=(EvaluationSpec("val2"), EvaluationSpec("cad", scenes="procgen-cad", sim="dynamic")),
    )
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.yaml").write_text(yaml.safe_dump({"sim": "kinematic"}))
    (tmp_path / "candidates").mkdir()
    selected = {"checkpoint": "model_0001.pt", "split": "val1", "episodes": 2, "success": 0.5, "spl": 0.4}
    selected["candidates"] = [{"checkpoint": "model_0001", "iteration": 1, "env_steps": 64}]
    (tmp_path / "candidates" / "selected.json").write_text(json.dumps(selected))
    for name, sim in (("val2", "kinematic"), ("cad", "dynamic")):
        out = tmp_path / "eval" / name
        out.mkdir(parents=True)
        metrics = {"task": "pointnav", "pedestrians": 0, "episodes": 1, "episodes_sha256": name}
        metrics["metrics"] = {"success": {"mean": 1.0, "std": 0.0}}
        if name == "cad":
            metrics.update(sim=sim, pedestrian_model="paper")  # metrics.json names them; val2's here does not
        (out / "metrics.json").write_text(json.dumps(metrics))
        (out / "episodes.jsonl").write_text(json.dumps({"index": 0, "episode_id": "0", "success": 1.0}) + "\n")
    records = build_records(trial, tmp_path, "fake", {})
    assert [(r["evaluation"], r["eval"]["sim"], r["eval"]["pedestrian_model"]) for r in records] == [
        ("val2", "kinematic", "paper"),  # from the evaluation spec where metrics.json lacks it
        ("cad", "dynamic", "paper"),
    ]
    assert eval_sim({"eval": {}}) == "kinematic"  # records written before sweeps named the simulator
