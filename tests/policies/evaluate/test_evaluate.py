"""policies.evaluate / eval_run / report / train_run extensions: metrics, selection, reports, curricula, logs."""

import csv
import json
import math
import re
import shutil

import numpy as np
import pytest
import yaml

from augment import parse_stack
from policies.config import RunConfig, merge, preset_defaults
from policies.envs.fake import FakeNavVecEnv
from policies.envs.scenes import evaluation_episodes, nav_env_config, prepare_scenes, resolve_scenes
from policies.errors import ConfigError
from policies.evaluate import PolicySpec, evaluate, select_checkpoint, summarize
from policies.evaluate.report import (
    ReportError,
    metrics_table,
    plot_learning_curve,
    plot_learning_curves,
    read_progress,
    run_log,
    write_comparison_report,
    write_metrics_markdown,
)
from policies.train import (
    IterationStats,
    PedestrianCurriculum,
    PhaseThreads,
    ProgressLog,
    TimeLimit,
    TimeLimitReached,
    latest_checkpoint,
    run_training,
)
from policies.train.callbacks import PROGRESS_COLUMNS

TINY_MODEL = {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16}


def stats(iteration, env_steps=0, success=None):
    return IterationStats(
        iteration=iteration,
        total_iterations=10,
        env_steps=env_steps,
        steps_per_second=100.0,
        collect_seconds=1.0,
        update_seconds=0.5,
        losses={"value": 0.1, "surrogate": 0.0, "entropy": 2.8},
        mean_return=None if success is None else 1.0,
        episode={} if success is None else {"success": success, "spl": success / 2},
    )


# ----- metrics and selection -----
def test_summary_is_mean_and_std_over_the_episodes_reporting_each_metric():
    records = [
        {"index": 0, "termination": "success", "success": 1.0, "spl": 0.5, "psc": 0.9},
        {"index": 1, "termination": "timeout", "success": 0.0, "spl": 0.0},
        {"index": 2, "termination": "timeout", "success": 0.0, "spl": 0.25, "agent_xy": [[0, 0]]},
    ]
    summary = summarize(records)
    assert summary["episodes"] == 3
    assert summary["metrics"]["success"] == {"mean": pytest.approx(1 / 3), "std": pytest.approx(np.std([1, 0, 0]))}
    assert summary["metrics"]["spl"]["mean"] == pytest.approx(0.25)
    assert summary["metrics"]["psc"] == {"mean": 0.9, "std": 0.0}  # only the episode that has it
    assert "agent_xy" not in summary["metrics"] and "index" not in summary["metrics"]
    assert summary["terminations"] == {"success": 1, "timeout": 2}


def test_summary_splits_success_and_spl_by_the_starts_geodesic_distance():
    records = [
        {"success": 1.0, "spl": 0.8, "geodesic_distance": 0.0},  # a bin's lower edge is inside it
        {"success": 0.0, "spl": 0.0, "geodesic_distance": 2.9},
        {"success": 1.0, "spl": 0.6, "geodesic_distance": 3.0},  # the upper edge is the next bin's
        {"success": 1.0, "spl": 0.9, "geodesic_distance": 9.0},
        {"success": 0.0, "spl": 0.0, "geodesic_distance": 14.2},
        {"success": 1.0, "spl": 1.0},  # no distance: in no bin
    ]
    bins = summarize(records)["by_geodesic"]
    assert list(bins) == ["0-3m", "3-6m", "9m+"]  # the empty 6-9 m bin is left out
    assert bins["0-3m"] == {"episodes": 2, "success": 0.5, "spl": pytest.approx(0.4)}
    assert bins["3-6m"] == {"episodes": 1, "success": 1.0, "spl": pytest.approx(0.6)}
    assert bins["9m+"] == {"episodes": 2, "success": 0.5, "spl": pytest.approx(0.45)}
    assert summarize([{"success": 1.0}])["by_geodesic"] == {}


def test_metrics_markdown_has_the_geodesic_table_when_the_summary_has_bins(tmp_path):
    summary = summarize([{"success": 1.0, "spl": 0.5, "geodesic_distance": 10.0}])
    text = write_metrics_markdown(tmp_path / "metrics.md", "t", summary, {}).read_text()
    assert "| 9m+ | 1 | 1.000 | 0.500 |" in text
    text = write_metrics_markdown(tmp_path / "plain.md", "t", summarize([{"success": 1.0}]), {}).read_text()
    assert "By start geodesic distance" not in text


def result(success, spl):
    return {"metrics": {"success": {"mean": success, "std": 0.0}, "spl": {"mean": spl, "std": 0.0}}}


def test_selection_takes_the_best_success_then_spl_then_the_later_checkpoint():
    assert select_checkpoint({"model_0010": result(0.5, 0.1), "model_0020": result(0.4, 0.9)}) == "model_0010"
    assert select_checkpoint({"model_0010": result(0.5, 0.3), "model_0020": result(0.5, 0.2)}) == "model_0010"
    assert select_checkpoint({"model_0010": result(0.5, 0.3), "model_0020": result(0.5, 0.3)}) == "model_0020"
    with pytest.raises(ConfigError):
        select_checkpoint({})


def test_an_unknown_policy_kind_is_refused_listing_the_valid_ones():
    with pytest.raises(ConfigError, match="random, forward"):
        PolicySpec("greedy")


# ----- training extensions -----
class CountingEnv:
    def __init__(self):
        self.calls = []

    def set_pedestrian_count(self, count):
        self.calls.append(count)


def test_curriculum_ramps_the_training_pedestrians_and_only_calls_the_env_on_a_change():
    env = CountingEnv()
    curriculum = PedestrianCurriculum(env, parse_stack("dyn:0-4", total_steps=200).dynamic, minimum=0)
    assert curriculum.count == 0
    for step in (10, 20, 25, 50, 75, 100, 150, 200):
        curriculum.on_iteration(stats(1, env_steps=step))
    assert env.calls == [1, 2, 3, 4]  # ramp over the first half (100 steps), then 4


def test_socialnav_keeps_its_three_pedestrians_unless_the_augmentation_adds_more():
    assert PedestrianCurriculum(None, None, minimum=3).count == 3
    assert PedestrianCurriculum(None, parse_stack("dyn:6").dynamic, minimum=3).count == 6
    ramp = PedestrianCurriculum(None, parse_stack("dyn:0-12", total_steps=100).dynamic, minimum=3)
    assert [ramp.count_at(s) for s in (0, 25, 50)] == [3, 6, 12]
    assert PedestrianCurriculum(None, parse_stack("dyn:6").dynamic, minimum=0, start_step=10**9).count == 6


def test_progress_log_drops_rows_after_the_resumed_update_and_continues_the_clock(tmp_path):
    log = ProgressLog(tmp_path, 0, lambda: 2)
    for it in (1, 2, 3):
        log.on_iteration(stats(it, env_steps=100 * it, success=0.5))
    log.close()
    log = ProgressLog(tmp_path, 2, lambda: 3)  # resumed from model_0002: row 3 was never checkpointed
    log.on_iteration(stats(3, env_steps=300))
    log.close()
    with open(tmp_path / "progress.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert list(rows[0]) == list(PROGRESS_COLUMNS)
    assert [int(r["iteration"]) for r in rows] == [1, 2, 3]
    assert [r["pedestrians"] for r in rows] == ["2", "2", "3"]
    assert rows[0]["success"] == "0.5000" and rows[2]["success"] == ""
    assert float(rows[2]["wall_seconds"]) >= float(rows[1]["wall_seconds"])


def test_time_limit_stops_at_the_first_checkpoint_after_the_budget():
    TimeLimit(1.0).on_iteration(stats(1))
    late = TimeLimit(1e-9, checkpoint_every=5)
    late.on_iteration(stats(4))  # no checkpoint after update 4: go on
    with pytest.raises(TimeLimitReached):
        late.on_iteration(stats(5))


def test_phase_threads_collect_with_few_threads_and_update_with_all(monkeypatch):
    import torch

    seen = []
    monkeypatch.setattr(torch, "set_num_threads", seen.append)
    env = PhaseThreads(FakeNavVecEnv(2, 40, 40), steps_per_rollout=3, collect=1, update=2)
    actions = torch.zeros(2, 2)
    for _ in range(6):
        env.step(actions)
    assert seen == [1, 2, 1, 2]  # before each rollout's first step, after its last
    assert env.num_envs == 2 and env.get_observations()["depth"].shape == (2, 1, 40, 40)
    env.episode_length_buf = torch.ones(2, dtype=torch.long)  # attributes go to the wrapped env
    assert env.env.episode_length_buf.tolist() == [1, 1]


# ----- run config -----
def tiny_run(tmp_path, **train):
    data = merge(
        preset_defaults("cpu"),
        {
            "depth_size": 40,
            "workers": 0,
            "data_dir": str(tmp_path / "data"),
            "augment": "cutout",
            "train": {
                "total_steps": 2 * 2 * 8,
                "num_envs": 2,
                "checkpoint_every": 1,
                "out_dir": str(tmp_path / "run"),
                "ppo": {"num_steps_per_env": 8},
                "model": TINY_MODEL,
                **train,
            },
        },
    )
    return RunConfig.from_dict(data)


def fake_env(config, scenes, pedestrians):
    return FakeNavVecEnv(config.train.num_envs, config.depth_size, config.depth_size, max_episode_length=6)


def test_config_yaml_holds_the_whole_run_and_reads_back(tmp_path):
    config = tiny_run(tmp_path)
    run_training(config, make_env=fake_env, progress=False, command="policies train ...")
    saved = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert (saved["task"], saved["scenes"], saved["split"], saved["augment"]) == (
        "pointnav",
        "procgen-mini",
        "train",
        "cutout",
    )
    assert saved["train"]["seed"] == 0 and saved["train"]["model"]["encoder"] == "nature_cnn"
    assert saved["resolved"]["scenes"]["scene_ids"] == ["apt_000", "apt_001", "apt_002", "apt_003"]
    assert saved["resolved"]["command"] == "policies train ..."
    assert saved["resolved"]["seeds"]["run"] == 0 and len(saved["resolved"]["seeds"]["environments"]) == 1
    assert RunConfig.from_yaml(tmp_path / "run" / "config.yaml").to_dict() == config.to_dict()
    assert latest_checkpoint(tmp_path / "run").name == "model_0002.pt"
    assert len(read_progress(tmp_path / "run")["iteration"]) == 2


@pytest.mark.parametrize("minutes", [0.0, -1.0, math.inf, math.nan, 1e7])
def test_a_time_budget_outside_its_range_is_refused_before_the_run_starts(tmp_path, minutes):
    with pytest.raises(ConfigError, match=r"run_training\.max_minutes: expected a number in \(0, 1e\+06\]"):
        run_training(tiny_run(tmp_path), make_env=fake_env, max_minutes=minutes, progress=False)
    assert not (tmp_path / "run").exists()


def test_a_time_budget_stops_training_right_after_a_checkpoint(tmp_path):
    config = tiny_run(tmp_path, total_steps=10**6, checkpoint_every=2)
    assert run_training(config, make_env=fake_env, max_minutes=1e-9, progress=False) is None
    assert latest_checkpoint(tmp_path / "run").name == "model_0002.pt"
    assert read_progress(tmp_path / "run")["iteration"].tolist() == [1, 2]


@pytest.mark.parametrize(
    "change, message",
    [
        ({"task": "flynav"}, "valid tasks"),
        ({"preset": "gpu"}, "valid presets"),
        ({"depth_size": 8}, "depth_size"),
        ({"augment": "blur"}, "not an operator"),
        ({"bogus": 1}, r"RunConfig: unknown key\(s\) \['bogus'\]; valid keys: \['train', 'task', .*'resolved'\]"),
        ({"depth_size": 38, "augment": "crop"}, "the encoder would see 35x35 frames"),
    ],
)
def test_bad_run_config_values_fail_naming_the_field(tmp_path, change, message):
    data = tiny_run(tmp_path).to_dict()
    data.update(change)
    with pytest.raises(ConfigError, match=message):
        RunConfig.from_dict(data)


@pytest.mark.parametrize(
    "change, message",
    [
        ({"episodes": 0}, "EvalRequest.episodes: expected an int in [1, 1000000], got 0"),
        ({"pedestrians": 101}, "EvalRequest.pedestrians: expected an int in [0, 100], got 101"),
        ({"seed": 2**32}, "EvalRequest.seed: expected an int in [0, 4294967295], got 4294967296"),
        ({"workers": -1}, "EvalRequest.workers: expected an int in [0, 1024], got -1"),
        ({"video": -1}, "EvalRequest.video: expected an int in [0, 1000000], got -1"),
        ({"depth_size": 20}, "EvalRequest.depth_size: expected an int in [36, 1024], got 20"),
        ({"plots": 1.5}, "EvalRequest.plots: expected an int in [0, 1000000], got 1.5"),
    ],
)
def test_an_evaluation_request_refuses_integers_out_of_range_naming_them(change, message):
    from policies.evaluate.request import EvalRequest

    fields = {"kind": "random", "split": "val", "scenes": "procgen-mini", "data_dir": "d", "task": "pointnav"}
    with pytest.raises(ConfigError, match=re.escape(message)):
        EvalRequest(**fields, **{"depth_size": 64, "out_dir": "o", **change})


@pytest.mark.parametrize("augment, peak", [("dyn:101", 101), ("dyn:0-500+crop", 500)])
def test_an_augmentation_with_more_pedestrians_than_an_episode_takes_is_refused(tmp_path, augment, peak):
    data = tiny_run(tmp_path).to_dict()
    data["augment"] = augment
    with pytest.raises(ConfigError, match=f"at most 100 pedestrians an episode .*got up to {peak}"):
        RunConfig.from_dict(data)


# ----- reports -----
def test_metric_table_has_one_row_per_policy_and_known_metrics_first():
    table = metrics_table(
        {"agent": result(0.5, 0.25)["metrics"], "random": result(0.0, 0.0)["metrics"]}, {"agent": 10, "random": 10}
    )
    lines = table.strip().splitlines()
    assert lines[0] == "|  | Episodes | Success | SPL |"
    assert lines[2] == "| agent | 10 | 0.500 ± 0.000 | 0.250 ± 0.000 |"
    assert len(lines) == 4


def test_learning_curve_from_progress_csv_and_from_tensorboard(tmp_path):
    log = ProgressLog(tmp_path / "a", 0, lambda: 0)
    for it in range(1, 6):
        log.on_iteration(stats(it, env_steps=64 * it, success=it / 10))
    log.close()
    png = plot_learning_curve(tmp_path / "a", tmp_path / "a.png", eval_points=[(320, 0.4)])
    assert png.stat().st_size > 1000

    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(tmp_path / "b" / "tensorboard"))
    for it in range(4):
        writer.add_scalar("Episode/success", it / 4, it)
        writer.add_scalar("Train/mean_reward", float(it), it)
    writer.close()
    series = read_progress(tmp_path / "b")
    assert series["success"].tolist() == [0, 0.25, 0.5, 0.75] and series["iteration"].tolist() == [1, 2, 3, 4]
    assert plot_learning_curve(tmp_path / "b", tmp_path / "b.png").is_file()
    both = plot_learning_curves({"seed 0": tmp_path / "a", "seed 1": tmp_path / "b"}, tmp_path / "both.png")
    assert both.stat().st_size > 1000
    with pytest.raises(ReportError, match="no runs"):
        plot_learning_curves({}, tmp_path / "none.png")


def test_run_log_joins_progress_rows_with_tensorboard_scalars_by_update(tmp_path):
    log = ProgressLog(tmp_path / "run", 0, lambda: 0)
    for it in range(1, 4):
        log.on_iteration(stats(it, env_steps=64 * it, success=it / 10 if it > 1 else None))
    log.close()
    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(tmp_path / "run" / "tensorboard"))
    for step in range(3):  # TensorBoard step s is update s + 1
        writer.add_scalar("Episode/success", step / 4, step)
        writer.add_scalar("Loss/value", 9.0, step)
    writer.add_scalar("Diagnostics/std_linear", 0.123456789, 2)
    writer.add_scalar("Episode/spl", 0.5, 7)  # an update progress.csv does not have
    writer.close()
    rows = run_log(tmp_path / "run")
    assert [row["iteration"] for row in rows] == [1, 2, 3]
    assert [row["env_steps"] for row in rows] == [64, 128, 192]
    assert "success" not in rows[0] and rows[1]["success"] == 0.2  # empty cells are left out
    assert [row["Episode/success"] for row in rows] == [0.0, 0.25, 0.5]
    assert rows[2]["Diagnostics/std_linear"] == 0.12346 and "Diagnostics/std_linear" not in rows[1]
    assert not any("Loss/value" in row or "Episode/spl" in row for row in rows)
    assert "Loss/value" in run_log(tmp_path / "run", prefixes=("Loss/",))[0]
    with pytest.raises(ReportError, match="progress.csv: missing"):
        run_log(tmp_path / "nothing")


def test_comparison_report_holds_the_table_and_relative_images(tmp_path):
    (tmp_path / "curve.png").write_bytes(b"png")
    summary = {**result(0.3, 0.2), "episodes": 5}
    path = write_comparison_report(
        tmp_path / "report.md",
        "Demo",
        ["intro line"],
        {"trained": summary, "random": summary},
        {"Learning curve": tmp_path / "curve.png"},
    )
    text = path.read_text()
    assert "# Demo" in text and "intro line" in text and "| trained | 5 | 0.300 ± 0.000 |" in text
    assert "![Learning curve](curve.png)" in text


# ----- evaluation on a real scene -----
@pytest.fixture(scope="module")
def room(tmp_path_factory, shared_scenes):
    folder = tmp_path_factory.mktemp("room")
    (folder / "scenes").mkdir()
    shutil.copy(shared_scenes / "simple_room.glb", folder / "scenes" / "simple_room.glb")
    scenes = prepare_scenes(resolve_scenes(str(folder / "scenes"), "val", folder / "data"), progress=False)
    episodes = evaluation_episodes(scenes, 3, seed=0, folder=folder / "episodes", progress=False)
    return folder, scenes, episodes


def test_scene_folder_without_split_folders_is_one_set_and_episodes_are_cached_bit_for_bit(room, tmp_path):
    folder, scenes, episodes = room
    assert scenes.scene_ids == ("simple_room",) and scenes.card_path is None
    again = evaluation_episodes(scenes, 3, seed=0, folder=tmp_path, progress=False)
    assert again.read_bytes() == episodes.read_bytes() and again != episodes
    (folder / "scenes" / "train").mkdir(exist_ok=True)
    try:
        with pytest.raises(ConfigError, match="no split 'val'.*train"):
            resolve_scenes(str(folder / "scenes"), "val", folder / "data")
    finally:
        (folder / "scenes" / "train").rmdir()


def test_a_route_cap_gives_its_own_cached_episodes_within_it(room, tmp_path):
    from scenekit.episodes import load_episodes

    folder, scenes, episodes = room
    capped = evaluation_episodes(scenes, 6, seed=0, folder=tmp_path, progress=False, max_geodesic=2.5)
    plain = evaluation_episodes(scenes, 6, seed=0, folder=tmp_path, progress=False)
    assert capped.name.endswith("-n6-max2.5m.json.gz") and plain.name.endswith("-n6.json.gz")
    lengths = [e.geodesic_distance for e in load_episodes(capped)]
    assert len(lengths) == 6 and max(lengths) <= 2.5
    assert max(e.geodesic_distance for e in load_episodes(plain)) > 2.5  # the room's routes run longer uncapped
    again = evaluation_episodes(scenes, 6, seed=0, folder=tmp_path / "again", progress=False, max_geodesic=2.5)
    assert again.read_bytes() == capped.read_bytes()
    with pytest.raises(ConfigError, match=r"max_geodesic: expected a number in \(1, inf\), got 1"):
        evaluation_episodes(scenes, 6, seed=0, folder=tmp_path, progress=False, max_geodesic=1)


def test_the_training_env_samples_episodes_under_the_run_cap(room, tmp_path):
    from policies.train.runner import build_training_env

    folder, scenes, _ = room
    train = {"total_steps": 64, "num_envs": 2, "out_dir": str(tmp_path / "run"), "model": TINY_MODEL}
    config = RunConfig.from_dict({"scenes": str(folder / "scenes"), "depth_size": 40, "workers": 0, "train": train})
    capped = RunConfig.from_dict({**config.to_dict(), "max_geodesic": 5.0})  # the room's routes: 3.4-12 m
    lengths = {}
    for name, run in (("plain", config), ("capped", capped)):
        env = build_training_env(run, scenes, pedestrians=0, progress=False)
        try:
            assert env.get_attr("config")[0].episode_settings == run.episode_settings()
            lengths[name] = []
            for _ in range(8):
                env.reset()
                lengths[name].append(env.get_attr("episode")[0].geodesic_distance)
        finally:
            env.close()
    assert max(lengths["capped"]) <= 5.0 < max(lengths["plain"])


def test_baseline_evaluation_is_the_same_for_any_number_of_workers(room, tmp_path):
    folder, scenes, episodes = room
    config = nav_env_config(scenes, "pointnav", 40, seed=0, episodes=episodes)
    one = evaluate(PolicySpec("random", depth_size=40), config, tmp_path / "one", workers=0, plots=1, label="random")
    two = evaluate(PolicySpec("random", depth_size=40), config, tmp_path / "two", workers=2, plots=0, label="random")
    assert (tmp_path / "one" / "episodes.jsonl").read_text() == (tmp_path / "two" / "episodes.jsonl").read_text()
    assert one["metrics"] == two["metrics"] and one["episodes"] == 3
    assert one["episodes_sha256"] == two["episodes_sha256"]
    assert sorted(p.name for p in (tmp_path / "one" / "trajectories").iterdir()) == ["episode_0000.png"]
    saved = json.loads((tmp_path / "one" / "metrics.json").read_text())
    assert saved["pedestrians"] == 0 and saved["policy"] == "random"
    assert all(0.0 <= saved["metrics"][k]["mean"] <= 1.0 for k in ("success", "spl"))


def test_forward_baseline_never_stops_and_socialnav_adds_three_pedestrians(room, tmp_path):
    folder, scenes, episodes = room
    config = nav_env_config(scenes, "socialnav", 40, seed=0, episodes=episodes)
    summary = evaluate(PolicySpec("forward", depth_size=40), config, tmp_path, workers=0, plots=1, label="forward")
    assert summary["pedestrians"] == 3 and summary["metrics"]["success"]["mean"] == 0.0
    assert set(summary["terminations"]) <= {"timeout", "pedestrian_collision"}
    assert 0.0 <= summary["metrics"]["psc"]["mean"] <= 1.0
    first = json.loads((tmp_path / "episodes.jsonl").read_text().splitlines()[0])
    assert "psc" in first and "agent_xy" not in first and math.isfinite(first["min_pedestrian_distance"])
