"""The ``policies`` command line: argument checks before any heavy work, and a tiny real run end to end
(train on procgen-mini, kill -9, resume, select on val1, eval on val2, baselines)."""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
import yaml

from policies.cli import main
from policies.config import ConfigError, ModelConfig
from policies.train import latest_checkpoint
from tests.policies.heavy_work import forbid_heavy_work

TINY = {
    "train": {
        "ppo": {"num_steps_per_env": 8},
        "model": {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16},
    }
}
STEPS_PER_UPDATE = 2 * 8  # --envs 2, num_steps_per_env 8


def fails_with(capsys, argv, message):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("policies: error: ") and "\n" not in err, err
    assert message in err, err


TRAIN_ERRORS = [
    (["--task", "flynav"], "unknown task 'flynav'; valid tasks: pointnav, socialnav"),
    (["--scenes", "no-such-card"], "no such folder or dataset card (cards: procgen-cad, procgen-mini"),
    (["--scenes", "missing.yaml"], "no such card file"),
    (["--augment", "dyn:6+blur"], "'blur' is not an operator"),
    (["--augment", "dyn:six"], "needs a pedestrian count"),
    (["--preset", "gpu"], "unknown preset 'gpu'; valid presets: cpu, paper"),
    (["--aux", "cpc"], "ModelConfig.aux: expected comma-separated names of ['inverse_dynamics', 'cpca', 'stop'"),
    (["--stop-prob", "1"], "argument --stop-prob: expected a number in [0, 1), got '1'"),
    (["--stop-warmup=-1"], "argument --stop-warmup: expected a whole number of steps in [0, 1e12]"),
    (["--stop-box-warmup", "soon"], "argument --stop-box-warmup: expected a whole number of steps in [0, 1e12]"),
    (["--steps", "0"], "argument --steps: expected a whole number of steps in [1, 1e12] (e.g. 5e6), got '0'"),
    (["--steps=-5e6"], "argument --steps: expected a whole number of steps in [1, 1e12]"),
    (["--steps", "many"], "argument --steps: expected a whole number of steps in [1, 1e12]"),
    (["--split", "val7"], "no split 'val7'; this card has train, val, val1, val2"),
    (["--envs", "3"], "a multiple of ppo.num_mini_batches"),
    (["--depth-size", "20"], "argument --depth-size: expected an integer in [36, 1024], got '20'"),
    (["--num-train-scenes", "9"], "split 'train' of procgen-mini holds only 4 scenes"),
    (["--workers=-1"], "argument --workers: expected an integer in [0, 1024], got '-1'"),
    (["--precision", "fp16"], "ModelConfig.precision: expected one of ['auto', 'fp32', 'bf16'], got 'fp16'"),
    (["--bogus"], "unrecognized arguments: --bogus"),
]
if not torch.cuda.is_available():
    TRAIN_ERRORS.append((["--device", "cuda"], "CUDA is not available"))


@pytest.mark.parametrize("args, message", TRAIN_ERRORS, ids=[" ".join(a) for a, _ in TRAIN_ERRORS])
def test_bad_train_arguments_fail_in_one_line_before_anything_heavy(args, message, tmp_path, capsys, monkeypatch):
    forbid_heavy_work(monkeypatch)
    out, data = tmp_path / "run", tmp_path / "data"
    fails_with(capsys, ["train", "--out", str(out), "--data-dir", str(data), *args], message)
    assert not out.exists() and not data.exists()


def test_stop_flags_reach_the_run_config(tmp_path):
    from policies.cli import build_parser, run_config_of

    argv = ["train", "--out", str(tmp_path / "r"), "--stop-prob", "0.02", "--stop-warmup", "3e5"]
    config = run_config_of(build_parser().parse_args([*argv, "--stop-box-warmup", "2e5", "--goal-proximity", "0.2"]))
    assert (config.train.model.stop_prob, config.train.stop_warmup_steps) == (0.02, 300_000)
    assert config.train.model.goal_proximity == 0.2
    assert config.train.stop_box_warmup_steps == 200_000
    capped = run_config_of(build_parser().parse_args([*argv, "--max-geodesic", "15"]))
    assert capped.max_geodesic == 15.0 and capped.episode_settings().max_geodesic == 15.0
    plain = run_config_of(build_parser().parse_args(["train", "--out", str(tmp_path / "r")]))
    assert plain.max_geodesic is None and plain.episode_settings().max_geodesic == 30.0  # Habitat's
    assert (plain.train.model.stop_prob, plain.train.stop_warmup_steps) != (0.02, 300_000)
    assert plain.train.model.goal_proximity == 0.0  # the paper's inputs unless asked
    assert plain.train.stop_box_warmup_steps == 200_000  # the cpu preset's guard (issue 13's run R)
    paper = run_config_of(build_parser().parse_args(["train", "--out", str(tmp_path / "r"), "--preset", "paper"]))
    assert paper.train.stop_box_warmup_steps == 0  # the paper: the box stops from the start


def test_the_cpu_preset_is_run_r_and_the_paper_preset_keeps_dd_ppo_under_flags_and_a_stop_head(tmp_path):
    from policies.cli import build_parser, run_config_of

    def config_of(*args):
        return run_config_of(build_parser().parse_args(["train", "--out", str(tmp_path / "r"), *args]))

    cpu = config_of()
    ppo, model = cpu.train.ppo, cpu.train.model
    assert (ppo.learning_rate, ppo.schedule, ppo.entropy_coef) == (1e-3, "linear", 1e-3)
    assert (model.preset, model.log_std_scale, model.min_std) == ("cpu", 10, 0.2)
    assert (cpu.train.total_steps, cpu.train.stop_box_warmup_steps) == (2_400_000, 200_000)
    assert ppo.normalize_advantage and model.encoder == "nature_cnn"
    paper = config_of("--preset", "paper")
    ppo, model = paper.train.ppo, paper.train.model
    assert (ppo.learning_rate, ppo.schedule, ppo.entropy_coef) == (2.5e-4, "fixed", 0.01)  # DD-PPO's
    assert (model.log_std_scale, model.min_std, paper.train.stop_box_warmup_steps) == (1, 0, 0)
    flagged = config_of("--steps", "1e6", "--stop-box-warmup", "0")
    assert (flagged.train.total_steps, flagged.train.stop_box_warmup_steps) == (1_000_000, 0)
    # a stop head keeps rsl-rl's Gaussian (the std settings need stop_prob 0) unless they are set
    head = config_of("--stop-prob", "0.01").train.model
    assert (head.stop_prob, head.log_std_scale, head.min_std) == (0.01, 1, 0)
    with pytest.raises(ConfigError, match="min_std: expected 0 with a stop head"):
        ModelConfig(preset="cpu", stop_prob=0.01, min_std=0.2)


def test_train_needs_an_out_folder_and_a_readable_config(tmp_path, capsys, monkeypatch):
    forbid_heavy_work(monkeypatch)
    fails_with(capsys, ["train"], "--out is required")
    fails_with(
        capsys,
        ["train", "--out", str(tmp_path / "r"), "--config", str(tmp_path / "none.yaml")],
        "cannot read the config",
    )
    (tmp_path / "bad.yaml").write_text("train: {num_env: 4}\n")
    fails_with(
        capsys,
        ["train", "--out", str(tmp_path / "r"), "--config", str(tmp_path / "bad.yaml")],
        "unknown key(s) ['num_env']",
    )


EVAL_ERRORS = [
    (["eval"], "give a run folder / checkpoint, or --baseline random|forward"),
    (["eval", "--baseline", "greedy"], "unknown baseline 'greedy'; valid baselines: random, forward"),
    (["eval", "no/such/run"], "no/such/run: no such run folder or checkpoint file"),
    (["eval", "--baseline", "random", "--split", "val9"], "no split 'val9'"),
    (["eval", "--baseline", "random", "--task", "flynav"], "unknown task 'flynav'"),
    (["eval", "--baseline", "random", "--episodes", "0"], "argument --episodes: expected an integer in [1, 1e6]"),
    (["eval", "--baseline", "random", "--pedestrians=-2"], "argument --pedestrians: expected an integer in [0, 100]"),
    (["eval", "--baseline", "random", "--episodes-file", "nothere.json.gz"], "no such file"),
    (["select", "no/such/run"], "no such run folder"),
]


@pytest.mark.parametrize("args, message", EVAL_ERRORS, ids=[" ".join(a) for a, _ in EVAL_ERRORS])
def test_bad_eval_and_select_arguments_fail_in_one_line_before_anything_heavy(
    args, message, tmp_path, capsys, monkeypatch
):
    forbid_heavy_work(monkeypatch)
    monkeypatch.chdir(tmp_path)
    fails_with(capsys, [*args, "--data-dir", str(tmp_path / "data")], message)
    assert not (tmp_path / "data").exists() and not (tmp_path / "runs").exists()


# ----- a tiny real run -----
@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A 1-scene PointNav run with 40x40 depth, 2 in-process envs, dyn:1+crop: killed with SIGKILL after its
    first checkpoint, then resumed for 2 more updates. Returns (run folder, data folder, newest before kill)."""
    root = tmp_path_factory.mktemp("cli")
    out, data = root / "run", root / "data"
    (root / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    argv = [
        "train",
        "--scenes",
        "procgen-mini",
        "--num-train-scenes",
        "1",
        "--depth-size",
        "40",
        "--envs",
        "2",
        "--workers",
        "0",
        "--checkpoint-every",
        "1",
        "--augment",
        "dyn:1+crop",
        "--config",
        str(root / "tiny.yaml"),
        "--data-dir",
        str(data),
        "--out",
        str(out),
        "--quiet",
    ]
    process = subprocess.Popen(
        [sys.executable, "-m", "policies", *argv, "--steps", "1e6"],
        cwd=root,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 300
        while latest_checkpoint(out) is None and process.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert process.poll() is None, process.stderr.read().decode()[-3000:]
        assert latest_checkpoint(out) is not None, "no checkpoint within 300 s"
    finally:
        os.killpg(process.pid, signal.SIGKILL)
        process.wait()
        process.stderr.close()
    killed_at = int(latest_checkpoint(out).stem.split("_")[1])
    total = (killed_at + 2) * STEPS_PER_UPDATE
    assert main(["train", "--out", str(out), "--resume", "--steps", str(total), "--quiet"]) == 0
    return out, data, killed_at


def test_a_killed_run_resumes_at_its_newest_checkpoint_and_keeps_its_files(run):
    out, data, killed_at = run
    names = sorted(p.name for p in (out / "checkpoints").iterdir())
    assert names[-3:] == [f"model_{killed_at + k:04d}.pt" for k in range(3)]
    assert not [p for p in (out / "checkpoints").iterdir() if p.name.startswith(".")]  # no temporary files left
    saved = torch.load(out / "checkpoints" / names[-1], map_location="cpu", weights_only=True)
    assert saved["iter"] == killed_at + 2
    config = yaml.safe_load((out / "config.yaml").read_text())
    assert (config["task"], config["scenes"], config["split"], config["augment"]) == (
        "pointnav",
        "procgen-mini",
        "train",
        "dyn:1+crop",
    )
    assert config["train"]["seed"] == 0 and config["depth_size"] == 40 and config["num_train_scenes"] == 1
    assert config["train"]["total_steps"] == (killed_at + 2) * STEPS_PER_UPDATE
    assert config["resolved"]["pedestrians"]["at_start"] == 1
    assert list((out / "tensorboard").glob("events.out.tfevents.*"))
    rows = (out / "progress.csv").read_text().splitlines()[1:]
    iterations = [int(row.split(",")[0]) for row in rows]
    assert iterations == sorted(set(iterations)) and iterations[-1] == killed_at + 2
    assert all(row.split(",")[11] == "1" for row in rows)  # one training pedestrian (dyn:1)


def test_resume_refuses_a_changed_run_and_a_fresh_start_refuses_an_existing_run(run, capsys):
    out, data, _ = run
    fails_with(capsys, ["train", "--out", str(out), "--resume", "--task", "socialnav"], "task differ from")
    fails_with(
        capsys,
        ["train", "--out", str(out), "--data-dir", str(data), "--num-train-scenes", "1"],
        "already holds checkpoints",
    )


def test_select_on_val1_then_eval_on_val2_uses_the_selected_checkpoint(run, capsys):
    out, data, killed_at = run
    assert main(["select", str(out), "--on", "val1", "--episodes", "1", "--workers", "0", "--quiet"]) == 0
    selected = json.loads((out / "selected.json").read_text())
    candidates = {c["checkpoint"] for c in selected["candidates"]}
    assert candidates == {p.stem for p in (out / "checkpoints").glob("model_*.pt")}
    assert Path(selected["checkpoint"]).stem in candidates and selected["split"] == "val1"
    assert 0.0 <= selected["success"] <= 1.0 and 0.0 <= selected["spl"] <= 1.0

    assert main(["eval", str(out), "--split", "val2", "--episodes", "2", "--workers", "0", "--plots", "1"]) == 0
    folder = out / "eval" / f"val2-{Path(selected['checkpoint']).stem}"
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["checkpoint"] == str(out / selected["checkpoint"]) and metrics["episodes"] == 2
    assert metrics["policy"] == "checkpoint" and metrics["pedestrians"] == 0 and metrics["split"] == "val2"
    for name in ("success", "spl"):
        assert set(metrics["metrics"][name]) == {"mean", "std"} and 0.0 <= metrics["metrics"][name]["mean"] <= 1.0
    records = [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]
    assert [r["index"] for r in records] == [0, 1]
    assert {"episode_id", "scene_id", "termination", "success", "spl", "collisions"} <= set(records[0])
    assert "| Success | SPL |" in (folder / "metrics.md").read_text()
    assert len(list((folder / "trajectories").glob("*.png"))) == 1
    printed = capsys.readouterr().out
    assert f"using {Path(selected['checkpoint']).name}, selected on val1" in printed and "wrote" in printed


def test_eval_with_a_route_cap_runs_its_own_episodes_within_it(run, tmp_path):
    out = tmp_path / "run"
    shutil.copytree(run[0], out)
    argv = ["eval", str(out), "--checkpoint", "latest", "--split", "val2", "--episodes", "3", "--workers", "0"]
    assert main([*argv, "--plots", "0", "--max-geodesic", "4", "--quiet"]) == 0
    (folder,) = (out / "eval").glob("val2-model_*-max4m")
    metrics = json.loads((folder / "metrics.json").read_text())
    assert metrics["episodes_file"].endswith("-n3-max4m.json.gz") and metrics["episodes"] == 3
    records = [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]
    assert all(1 <= r["geodesic_distance"] <= 4 for r in records)


def test_select_with_average_last_also_weighs_the_averaged_checkpoint(run, tmp_path, capsys):
    out = tmp_path / "run"
    shutil.copytree(run[0], out)
    newest = latest_checkpoint(out).stem
    for bad in ("1", "99"):
        fails_with(
            capsys,
            ["select", str(out), "--average-last", bad, "--episodes", "1", "--workers", "0"],
            f"--average-last {bad}: expected 0 (none) or 2 to the run's",
        )
    assert main(["select", str(out), "--average-last", "2", "--episodes", "1", "--workers", "0", "--quiet"]) == 0
    averaged = out / "checkpoints" / f"{newest}_avg2.pt"
    assert averaged.is_file() and latest_checkpoint(out).stem == newest  # never a resume point
    selected = json.loads((out / "selected.json").read_text())
    assert {c["checkpoint"] for c in selected["candidates"]} == {
        p.stem for p in (out / "checkpoints").glob("model_*.pt")
    }
    metrics = json.loads((out / "eval" / "select-val1" / averaged.stem / "metrics.json").read_text())
    assert metrics["averaged_checkpoints"] == 2 and metrics["iteration"] == int(newest.split("_")[1])
    assert (
        main(
            [
                "eval",
                str(out),
                "--checkpoint",
                averaged.stem,
                "--split",
                "val2",
                "--episodes",
                "1",
                "--workers",
                "0",
                "--quiet",
            ]
        )
        == 0
    )
    assert json.loads((out / "eval" / f"val2-{averaged.stem}" / "metrics.json").read_text())["checkpoint"] == str(
        averaged
    )


def test_baselines_run_on_the_same_episodes_as_the_agent(run, tmp_path):
    out, data, _ = run
    shas = []
    for baseline in ("random", "forward"):
        folder = tmp_path / baseline
        assert (
            main(
                [
                    "eval",
                    "--baseline",
                    baseline,
                    "--scenes",
                    "procgen-mini",
                    "--split",
                    "val2",
                    "--episodes",
                    "2",
                    "--workers",
                    "0",
                    "--plots",
                    "0",
                    "--data-dir",
                    str(data),
                    "--out",
                    str(folder),
                    "--quiet",
                ]
            )
            == 0
        )
        metrics = json.loads((folder / "metrics.json").read_text())
        assert metrics["policy"] == baseline and metrics["episodes"] == 2
        shas.append(metrics["episodes_sha256"])
    agent = next((out / "eval").glob("val2-model_*")) / "metrics.json"
    assert shas[0] == shas[1] == json.loads(agent.read_text())["episodes_sha256"]
    assert json.loads((tmp_path / "forward" / "metrics.json").read_text())["metrics"]["success"]["mean"] == 0.0
