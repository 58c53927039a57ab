"""policies.train: settings, rsl-rl wiring, the update loop, checkpoints, finite checks, gloo."""

import math
import os
import re
import socket
import subprocess
import sys
import time

import numpy as np
import pytest
import torch
import yaml
from rsl_rl.utils import resolve_callable

from augment import Crop, Cutout
from policies.config import INT_RANGES, ModelConfig, PPOConfig, TrainConfig
from policies.envs.fake import FakeNavVecEnv
from policies.errors import CheckpointError, ConfigError
from policies.train import (
    IterationStats,
    NavRunner,
    ProgressBar,
    TrainingError,
    build_runner,
    checkpoint_path,
    latest_checkpoint,
    train,
)
from policies.train.augmentation import AugmentedObservations
from policies.train.checkpoints import read_checkpoint

TINY_MODEL = {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16}
SIZE = 40


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py


def tiny_config(tmp_path, updates=2, num_envs=4, steps=8, **overrides):
    return TrainConfig.from_dict(
        {
            "total_steps": updates * num_envs * steps,
            "num_envs": num_envs,
            "out_dir": str(tmp_path / "run"),
            "log_interval": 0,
            "ppo": {"num_steps_per_env": steps},
            "model": TINY_MODEL,
            **overrides,
        }
    )


def tiny_env(cfg, seed=0, **kwargs):
    return FakeNavVecEnv(cfg.num_envs, SIZE, SIZE, max_episode_length=6, seed=seed, **kwargs)


class Recorder:
    """Callback keeping every IterationStats."""

    def __init__(self):
        self.stats, self.closed = [], False

    def on_iteration(self, stats):
        self.stats.append(stats)

    def close(self):
        self.closed = True


# ----- settings -----
def test_defaults_are_the_dd_ppo_and_paper_settings():
    ppo, model = PPOConfig(), ModelConfig()
    assert (ppo.clip_param, ppo.num_learning_epochs, ppo.num_mini_batches) == (0.2, 2, 2)
    assert (ppo.value_loss_coef, ppo.entropy_coef, ppo.learning_rate, ppo.max_grad_norm) == (0.5, 0.01, 2.5e-4, 0.2)
    assert (ppo.num_steps_per_env, ppo.gamma, ppo.lam) == (128, 0.99, 0.95)
    assert (model.encoder, model.encoder_width, model.rnn_hidden_dim, model.rnn_num_layers) == ("resnet18", 32, 512, 2)
    cpu = ModelConfig(preset="cpu")
    assert (cpu.encoder, cpu.rnn_hidden_dim, cpu.rnn_num_layers) == ("nature_cnn", 256, 1)
    assert ModelConfig(preset="cpu", rnn_hidden_dim=128).rnn_hidden_dim == 128


@pytest.mark.parametrize(
    "data, where, valid",
    [
        ({"totl_steps": 5}, "TrainConfig: unknown key(s) ['totl_steps']", "'total_steps'"),
        ({"ppo": {"clip": 0.1}}, "TrainConfig.ppo: unknown key(s) ['clip']", "'clip_param'"),
        ({"model": {"layers": 3}}, "TrainConfig.model: unknown key(s) ['layers']", "'rnn_num_layers'"),
    ],
    ids=["top", "ppo", "model"],
)
def test_unknown_keys_fail_listing_the_valid_ones(data, where, valid):
    with pytest.raises(ConfigError) as error:
        TrainConfig.from_dict(data)
    assert where in str(error.value)
    assert "valid keys: [" in str(error.value) and valid in str(error.value).split("valid keys")[1]


@pytest.mark.parametrize(
    "data, message",
    [
        ({"model": {"preset": "gpu"}}, "expected one of ['cpu', 'paper']"),
        ({"model": {"encoder": "vgg"}}, "expected one of ['resnet18', 'nature_cnn']"),
        ({"ppo": {"learning_rate": "2.5e-4"}}, "PPOConfig.learning_rate: expected float, got '2.5e-4'"),
        ({"ppo": {"clip_param": 1.5}}, "PPOConfig.clip_param: expected a number in (0, 1)"),
        ({"num_envs": 6, "ppo": {"num_mini_batches": 4}}, "a multiple of ppo.num_mini_batches (4)"),
        ({"num_envs": True}, "TrainConfig.num_envs: expected int, got True"),
        ({"device": "gpu"}, "'cpu', 'cuda' or 'cuda:N'"),
        ({"ppo": [1, 2]}, "TrainConfig.ppo: expected a mapping"),
    ],
    ids=["preset", "encoder", "string-number", "range", "minibatches", "bool-for-int", "device", "not-mapping"],
)
def test_bad_values_fail_naming_field_value_and_expectation(data, message):
    with pytest.raises(ConfigError) as error:
        TrainConfig.from_dict(data)
    assert message in str(error.value)


TRAIN_INTEGERS = [
    "total_steps",
    "num_envs",
    "seed",
    "checkpoint_every",
    "log_interval",
    "stop_warmup_steps",
    "stop_box_warmup_steps",
]
PPO_INTEGERS = ["num_learning_epochs", "num_mini_batches", "num_steps_per_env"]


@pytest.mark.parametrize("side", ["below", "above"])
@pytest.mark.parametrize("name", TRAIN_INTEGERS + [f"ppo.{name}" for name in PPO_INTEGERS])
def test_every_integer_setting_outside_its_range_is_refused_naming_it_and_the_range(name, side):
    field = name.removeprefix("ppo.")
    low, high = INT_RANGES[field]
    value = low - 1 if side == "below" else high + 1
    data = {"ppo": {field: value}} if name.startswith("ppo.") else {field: value}
    owner = "PPOConfig" if name.startswith("ppo.") else "TrainConfig"
    with pytest.raises(
        ConfigError, match=re.escape(f"{owner}.{field}: expected an int in [{low}, {high}], got {value}")
    ):
        TrainConfig.from_dict(data)
    assert INT_RANGES["total_steps"] == (1, 10**12)  # the bound rsl-rl's logger needs (issue 16: 1e30 crashed it)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, 10**400])
@pytest.mark.parametrize(
    "section, field",
    [("ppo", "learning_rate"), ("ppo", "gamma"), ("ppo", "entropy_coef"), ("model", "init_std"), ("model", "aux_coef")],
)
def test_no_number_setting_takes_nan_or_inf(section, field, value):
    owner = {"ppo": "PPOConfig", "model": "ModelConfig"}[section]
    with pytest.raises(ConfigError, match=rf"{owner}\.{field}: expected a finite number"):
        TrainConfig.from_dict({section: {field: value}})


def test_yaml_round_trip_keeps_every_field(tmp_path):
    cfg = TrainConfig.from_dict({"seed": 7, "ppo": {"learning_rate": 1e-3}, "model": {"preset": "cpu"}})
    cfg.to_yaml(tmp_path / "train.yaml")
    assert TrainConfig.from_yaml(tmp_path / "train.yaml") == cfg
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump({"ppo": {"epochs": 3}}))
    with pytest.raises(ConfigError, match=r"bad\.yaml: TrainConfig\.ppo: unknown key"):
        TrainConfig.from_yaml(tmp_path / "bad.yaml")


def test_rsl_rl_dict_is_derived_from_the_settings():
    cfg = TrainConfig.from_dict({"log_interval": 7, "ppo": {"num_steps_per_env": 64}, "model": {"preset": "cpu"}})
    rsl = cfg.to_rsl_rl_dict()
    assert rsl["num_steps_per_env"] == 64 and rsl["log_interval"] == 7
    assert rsl["obs_groups"] == {"actor": ["depth", "state"], "critic": ["depth", "state"]}
    assert rsl["algorithm"]["max_grad_norm"] == 0.2 and rsl["algorithm"]["learning_rate"] == 2.5e-4
    assert rsl["actor"]["rnn_hidden_dim"] == 256 and rsl["actor"]["encoder"] == "nature_cnn"
    for part in ("algorithm", "actor", "critic"):
        assert callable(resolve_callable(rsl[part]["class_name"]))
    assert rsl["actor"]["seed"] != cfg.to_rsl_rl_dict(rank=1)["actor"]["seed"]


# ----- wiring into rsl-rl -----
def test_optimizer_holds_each_parameter_once_and_clipping_covers_the_whole_network(tmp_path, monkeypatch):
    cfg = tiny_config(tmp_path)
    runner = build_runner(tiny_env(cfg), cfg)
    network = list(runner.alg.actor.parameters())
    held = [p for group in runner.alg.optimizer.param_groups for p in group["params"]]
    assert len(held) == len(network) == len({id(p) for p in held})
    assert {id(p) for p in held} == {id(p) for p in network}
    clipped = []
    original = torch.nn.utils.clip_grad_norm_

    def recording_clip(parameters, max_norm, *args, **kwargs):
        parameters = list(parameters)
        clipped.append(({id(p) for p in parameters}, max_norm))
        return original(parameters, max_norm, *args, **kwargs)

    monkeypatch.setattr(torch.nn.utils, "clip_grad_norm_", recording_clip)
    runner.start(1)
    runner.run_iteration()
    nonempty = [(ids, norm) for ids, norm in clipped if ids]
    assert len(nonempty) == 2 * 2  # epochs x minibatches, one clip over everything each time
    assert all(ids == {id(p) for p in network} and norm == 0.2 for ids, norm in nonempty)


def test_encoder_runs_once_per_collection_step_and_once_per_minibatch(tmp_path):
    cfg = tiny_config(tmp_path, steps=8)
    runner = build_runner(tiny_env(cfg), cfg)
    calls = []
    runner.alg.actor.encoder.register_forward_hook(
        lambda module, args, out: calls.append((torch.is_inference_mode_enabled(), args[0].shape[0]))
    )
    runner.start(1)
    runner.run_iteration()
    collection = [n for inference, n in calls if inference]
    update = [n for inference, n in calls if not inference]
    assert collection == [4] * (8 + 1)  # 8 steps + the bootstrap value of the last observation
    assert len(update) == 2 * 2 and sum(update) == 2 * 8 * 4  # every valid frame once per epoch


@pytest.mark.parametrize("augment", [Crop(), Cutout()], ids=["crop", "cutout"])
def test_the_update_sees_the_augmented_frames_the_rollout_acted_on(tmp_path, augment):
    """One draw per collected frame: PPO's old and new log-probabilities are of the same image."""
    cfg = tiny_config(tmp_path, steps=8)
    runner = build_runner(tiny_env(cfg), cfg, image_augment=augment)
    seen = {True: [], False: []}  # inference mode (rollout) / not (update) -> frames the encoder got
    runner.alg.actor.encoder.register_forward_hook(
        lambda module, args, out: seen[torch.is_inference_mode_enabled()].append(args[0].detach().clone())
    )
    runner.start(1)
    runner.run_iteration()
    rollout = torch.cat(seen[True][:8])  # 8 steps x 4 envs (the 9th call is the bootstrap value)
    update = torch.cat(seen[False][:2])  # first epoch: both minibatches, every valid frame once
    assert rollout.shape[1:] == augment.output_shape((1, SIZE, SIZE))
    key = lambda frames: sorted(hash(f.numpy().tobytes()) for f in frames)  # noqa: E731
    assert key(rollout) == key(update)  # the same frames, not a new draw
    raw = runner.env.raw_observations()["depth"]
    assert not torch.equal(
        runner.env.get_observations()["depth"][..., : rollout.shape[-1]], raw[..., : rollout.shape[-1]]
    )


def test_augmentation_draws_repeat_for_a_seed_and_differ_between_seeds(tmp_path):
    cfg = tiny_config(tmp_path)
    frames = []
    for seed in (3, 3, 4):
        wrapped = AugmentedObservations(tiny_env(cfg), Cutout(), seed)
        wrapped.step(torch.zeros(cfg.num_envs, 2))
        frames.append(wrapped.get_observations()["depth"])
    assert torch.equal(frames[0], frames[1]) and not torch.equal(frames[0], frames[2])


@pytest.mark.filterwarnings("ignore::torch.jit.TracerWarning", "ignore:`torch.jit:DeprecationWarning")
def test_a_few_updates_on_the_fake_env_run_with_finite_losses_and_change_the_weights(tmp_path):
    cfg = tiny_config(tmp_path, updates=3)
    recorder = Recorder()
    env = tiny_env(cfg)
    runner = build_runner(env, cfg)
    before = [p.detach().clone() for p in runner.alg.actor.parameters()]
    runner = train(env, cfg, image_augment=Crop(), callbacks=[recorder])
    assert [s.iteration for s in recorder.stats] == [1, 2, 3] and recorder.closed
    assert all(math.isfinite(v) for s in recorder.stats for v in s.losses.values())
    assert recorder.stats[-1].env_steps == 3 * 8 * 4
    assert "success" in recorder.stats[-1].episode and recorder.stats[-1].mean_return is not None
    after = list(runner.alg.actor.parameters())
    assert len(before) == len(after) and any(not torch.equal(a, b) for a, b in zip(before, after))
    assert TrainConfig.from_yaml(tmp_path / "run" / "config.yaml") == cfg
    assert list((tmp_path / "run" / "tensorboard").glob("events.out.tfevents.*"))
    runner.export_policy_to_jit(str(tmp_path / "export"))
    assert (tmp_path / "export" / "policy.pt").is_file()


class ReturnRecordingEnv(FakeNavVecEnv):
    """Keeps the true return of every finished episode, by the step it ended at."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.running, self.finished = torch.zeros(self.num_envs), []

    def step(self, actions):
        obs, rewards, dones, extras = super().step(actions)
        self.running += rewards
        self.finished.append(self.running[dones].tolist())
        self.running[dones] = 0.0
        return obs, rewards, dones, extras


def test_mean_return_covers_episodes_that_span_rollouts(tmp_path):
    cfg = tiny_config(tmp_path, updates=3, steps=8)
    env = ReturnRecordingEnv(cfg.num_envs, SIZE, SIZE, max_episode_length=6)
    recorder = Recorder()
    train(env, cfg, callbacks=[recorder])
    for index, stats in enumerate(recorder.stats):
        ended = [r for step in env.finished[index * 8 : (index + 1) * 8] for r in step]
        assert stats.mean_return == pytest.approx(sum(ended) / len(ended), rel=1e-5)


def test_same_seed_gives_the_same_training_bit_for_bit(tmp_path):
    results = []
    for name in ("a", "b"):
        cfg = tiny_config(tmp_path, out_dir=str(tmp_path / name))
        runner = train(tiny_env(cfg), cfg, image_augment=Crop())
        results.append([p.detach().clone() for p in runner.alg.actor.parameters()])
    assert all(torch.equal(a, b) for a, b in zip(*results))


# ----- checkpoints -----
def test_checkpoints_every_n_updates_and_resume_continues_at_the_next_update(tmp_path):
    cfg = tiny_config(tmp_path, updates=4, checkpoint_every=2)
    train(tiny_env(cfg), cfg)
    checkpoints = sorted(p.name for p in (tmp_path / "run" / "checkpoints").iterdir())
    assert checkpoints == ["model_0002.pt", "model_0004.pt"]
    saved = torch.load(checkpoint_path(cfg.out_dir, 4), weights_only=False)
    assert saved["iter"] == 4 and saved["critic_state_dict"] == {}

    longer = tiny_config(tmp_path, updates=6, checkpoint_every=2)
    with pytest.raises(ConfigError, match="already holds checkpoints"):
        train(tiny_env(longer), longer)
    recorder = Recorder()
    loaded = {}
    original_start = NavRunner.start

    def start_and_record(runner, total):
        loaded.update({k: v.clone() for k, v in runner.alg.actor.state_dict().items()})
        return original_start(runner, total)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(NavRunner, "start", start_and_record)
        train(tiny_env(longer, seed=1), longer, callbacks=[recorder], resume=True)
    assert [s.iteration for s in recorder.stats] == [5, 6]
    assert all(torch.equal(loaded[k], v) for k, v in saved["actor_state_dict"].items())
    assert latest_checkpoint(cfg.out_dir).name == "model_0006.pt"


def test_a_save_killed_midway_leaves_the_previous_checkpoint_intact(tmp_path, monkeypatch):
    cfg = tiny_config(tmp_path)
    runner = build_runner(tiny_env(cfg), cfg)
    path = checkpoint_path(cfg.out_dir, 2)
    runner.save(str(path))
    good = path.read_bytes()

    def dying_save(obj, handle):
        handle.write(b"partial")
        raise KeyboardInterrupt("killed")

    monkeypatch.setattr(torch, "save", dying_save)
    with pytest.raises(KeyboardInterrupt):
        runner.save(str(path))
    assert path.read_bytes() == good
    assert latest_checkpoint(cfg.out_dir) == path


def test_resume_removes_the_half_written_checkpoint_of_a_dead_run_and_keeps_a_live_writers(tmp_path):
    cfg = tiny_config(tmp_path, updates=2, checkpoint_every=2)
    train(tiny_env(cfg), cfg)
    folder = tmp_path / "run" / "checkpoints"
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # its pid no longer runs
    stale = folder / f".model_0004.pt.{dead.pid}.tmp"
    live = folder / f".model_0004.pt.{os.getppid()}.tmp"
    stale.write_bytes(b"partial")
    live.write_bytes(b"partial")
    longer = tiny_config(tmp_path, updates=3, checkpoint_every=2)
    train(tiny_env(longer), longer, resume=True)
    assert not stale.exists() and live.exists()
    assert sorted(p.name for p in folder.iterdir() if not p.name.startswith(".")) == ["model_0002.pt", "model_0003.pt"]


def test_a_checkpoint_of_another_model_size_fails_with_config_error(tmp_path):
    cfg = tiny_config(tmp_path, updates=1)
    train(tiny_env(cfg), cfg)
    bigger = tiny_config(tmp_path, updates=2, model={**TINY_MODEL, "rnn_hidden_dim": 32})
    with pytest.raises(ConfigError, match="model_0001.pt: checkpoint does not fit"):
        train(tiny_env(bigger), bigger, resume=True)


def corrupt(path, kind):
    """Spoil checkpoint ``path`` the ways a disk, a copy or a user does; returns the bytes left there."""
    if kind == "truncated":
        path.write_bytes(path.read_bytes()[:3000])
    elif kind == "random bytes":
        path.write_bytes(np.random.default_rng(0).bytes(5000))
    elif kind == "empty":
        path.write_bytes(b"")
    else:  # a torch file, but of a tensor, not of a training run
        torch.save({"weights": torch.zeros(3)}, path)
    return path.read_bytes()


CORRUPTIONS = ["truncated", "random bytes", "empty", "another torch file"]


@pytest.mark.parametrize("kind", CORRUPTIONS)
def test_reading_a_corrupt_checkpoint_says_corrupt_and_names_the_file(tmp_path, kind):
    cfg = tiny_config(tmp_path, updates=1)
    train(tiny_env(cfg), cfg)
    path = checkpoint_path(cfg.out_dir, 1)
    corrupt(path, kind)
    with pytest.raises(CheckpointError, match=f"{path}: corrupt or unreadable checkpoint") as raised:
        read_checkpoint(path)
    assert "does not fit" not in str(raised.value) and "\n" not in str(raised.value)
    runner = build_runner(tiny_env(cfg), cfg)
    with pytest.raises(CheckpointError, match=f"{path}: corrupt or unreadable checkpoint"):
        runner.load(str(path))


@pytest.mark.parametrize("kind", CORRUPTIONS)
def test_resume_skips_a_corrupt_newest_checkpoint_with_a_warning_and_keeps_the_file(tmp_path, kind):
    cfg = tiny_config(tmp_path, updates=2, checkpoint_every=1)
    train(tiny_env(cfg), cfg)
    newest = checkpoint_path(cfg.out_dir, 2)
    spoiled = corrupt(newest, kind)
    longer = tiny_config(tmp_path, updates=3, checkpoint_every=1)
    recorder = Recorder()
    with pytest.warns(UserWarning, match=r"skipping .*model_0002\.pt: corrupt.*resuming from model_0001\.pt"):
        train(tiny_env(longer), longer, callbacks=[recorder], resume=True)
    assert [s.iteration for s in recorder.stats] == [2, 3]  # from model_0001
    kept = newest.with_name("model_0002.pt.corrupt")
    assert kept.read_bytes() == spoiled  # never deleted nor overwritten
    names = sorted(p.name for p in newest.parent.iterdir())
    assert names == ["model_0001.pt", "model_0002.pt", "model_0002.pt.corrupt", "model_0003.pt"]
    assert read_checkpoint(newest)["iter"] == 2


def test_resume_with_only_corrupt_checkpoints_fails_naming_them_and_changes_nothing(tmp_path):
    cfg = tiny_config(tmp_path, updates=1)
    train(tiny_env(cfg), cfg)
    path = checkpoint_path(cfg.out_dir, 1)
    spoiled = corrupt(path, "truncated")
    longer = tiny_config(tmp_path, updates=2)
    with pytest.raises(CheckpointError, match=f"no readable checkpoint in .*checkpoints: {path}: corrupt"):
        train(tiny_env(longer), longer, resume=True)
    assert path.read_bytes() == spoiled and sorted(p.name for p in path.parent.iterdir()) == ["model_0001.pt"]


# ----- finite checks -----
class NaNStateEnv(FakeNavVecEnv):
    def step(self, actions):
        obs, rewards, dones, extras = super().step(actions)
        if self.episode_length_buf.sum() > 6:
            obs["state"][2, 0] = float("inf")
        return obs, rewards, dones, extras


def test_a_non_finite_observation_stops_training_naming_group_env_and_cause(tmp_path):
    cfg = tiny_config(tmp_path)
    with pytest.raises(TrainingError, match=r"state from step\(\) contains NaN or inf in environment\(s\) \[2\]"):
        train(NaNStateEnv(cfg.num_envs, SIZE, SIZE), cfg)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_check_finite_names_every_bad_environment_and_passes_finite_sums_that_overflow(bad):
    from policies.train.ppo import check_finite

    frames = torch.rand(5, 1, 8, 8)
    check_finite("depth", frames, "from step()")
    huge = torch.full((4, 3), 3e38)  # finite entries whose float32 sum is inf: no error
    check_finite("state", huge, "from step()")
    frames[1, 0, 2, 3] = frames[4, 0, 0, 0] = bad
    with pytest.raises(TrainingError, match=r"depth from step\(\) contains NaN or inf in environment\(s\) \[1, 4\]"):
        check_finite("depth", frames, "from step()")


def test_the_gradient_check_refuses_a_non_finite_gradient_and_passes_finite_ones_whose_sum_overflows():
    from policies.train.ppo import _check_gradients

    weights = [torch.nn.Parameter(torch.zeros(4, 3)), torch.nn.Parameter(torch.zeros(2))]
    optimizer = torch.optim.SGD(weights, lr=0.1)
    optimizer.register_step_pre_hook(_check_gradients)
    weights[0].grad, weights[1].grad = torch.full((4, 3), 3e38), torch.zeros(2)  # finite, their sum is inf
    optimizer.step()
    weights[1].grad = torch.tensor([0.0, float("nan")])
    with pytest.raises(TrainingError, match="the PPO loss or its gradient is NaN or inf, so the update was refused"):
        optimizer.step()


def test_a_nan_loss_is_refused_before_the_optimizer_step(tmp_path):
    cfg = tiny_config(tmp_path)
    runner = build_runner(tiny_env(cfg), cfg)
    runner.start(1)
    obs = runner._obs
    with torch.inference_mode():
        for _ in range(cfg.ppo.num_steps_per_env):
            actions = runner.alg.act(obs)
            obs, rewards, dones, extras = runner.env.step(actions)
            runner.alg.process_env_step(obs, rewards, dones, extras)
        runner.alg.compute_returns(obs)
    runner.alg.storage.returns[3, 1] = float("nan")
    before = [p.detach().clone() for p in runner.alg.actor.parameters()]
    with pytest.raises(TrainingError, match="update was refused"):
        runner.alg.update()
    assert all(torch.equal(a, b) for a, b in zip(before, runner.alg.actor.parameters()))


def test_env_size_must_match_the_config(tmp_path):
    cfg = tiny_config(tmp_path)
    with pytest.raises(ConfigError, match="num_envs is 4 but the environment has 2"):
        build_runner(FakeNavVecEnv(2, SIZE, SIZE), cfg)


def test_progress_bar_follows_env_steps(tmp_path):
    bar = ProgressBar(tiny_config(tmp_path))
    bar.on_iteration(IterationStats(1, 2, 32, 100.0, 0.1, 0.2, {}, 1.5, {"success": 0.25}))
    assert bar.bar.n == 32 and bar.bar.postfix == "steps/s=100, success=0.25, return=1.50"
    bar.close()


# ----- distributed (gloo) -----
def _gloo_worker(rank, world_size, port, out_dir, result_dir):
    os.environ.update(
        WORLD_SIZE=str(world_size), RANK=str(rank), LOCAL_RANK=str(rank), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port)
    )
    torch.set_num_threads(1)
    cfg = TrainConfig.from_dict(
        {
            "total_steps": 2 * 4 * 8,
            "num_envs": 4,
            "out_dir": out_dir,
            "log_interval": 0,
            "ppo": {"num_steps_per_env": 8},
            "model": TINY_MODEL,
        }
    )
    runner = train(FakeNavVecEnv(4, SIZE, SIZE, max_episode_length=6, seed=10 + rank), cfg)
    torch.save(
        {"params": runner.alg.actor.state_dict(), "iterations": runner.current_learning_iteration},
        os.path.join(result_dir, f"rank{rank}.pt"),
    )
    torch.distributed.destroy_process_group()


@pytest.mark.slow
def test_two_gloo_processes_keep_identical_parameters(tmp_path):
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    context = torch.multiprocessing.start_processes(
        _gloo_worker, args=(2, port, str(tmp_path / "run"), str(tmp_path)), nprocs=2, join=False, start_method="spawn"
    )
    deadline = time.monotonic() + 240
    while not context.join(timeout=5):
        if time.monotonic() > deadline:
            for process in context.processes:
                process.kill()
            pytest.fail("gloo training did not finish within 240 s")
    ranks = [torch.load(tmp_path / f"rank{r}.pt", weights_only=False) for r in (0, 1)]
    assert ranks[0]["iterations"] == ranks[1]["iterations"] == 1  # 2 processes share total_steps
    for key, value in ranks[0]["params"].items():
        assert torch.equal(value, ranks[1]["params"][key]), key
    initial = build_runner(
        FakeNavVecEnv(4, SIZE, SIZE), TrainConfig.from_dict({"num_envs": 4, "model": TINY_MODEL})
    ).alg.actor.state_dict()
    assert any(not torch.equal(initial[k], v) for k, v in ranks[0]["params"].items())
    assert latest_checkpoint(tmp_path / "run").name == "model_0001.pt"


# ----- DD-PPO's internals (the paper preset) and the cpu preset's departures -----
def test_the_default_ppo_is_ddppos_not_rsl_rls(tmp_path):
    cfg = tiny_config(tmp_path)
    assert (cfg.ppo.normalize_advantage, cfg.ppo.half_squared_value_loss, cfg.ppo.adam_eps) == (False, True, 1e-5)
    runner = build_runner(tiny_env(cfg), cfg)
    alg = runner.alg
    assert alg.optimizer.defaults["eps"] == 1e-5 and alg.optimizer.defaults["lr"] == cfg.ppo.learning_rate
    assert alg.value_loss_coef == pytest.approx(0.5 * 0.5)  # habitat: coef 0.5 x 0.5 x squared error
    assert sum(len(g["params"]) for g in alg.optimizer.param_groups) == len(list(alg.actor.parameters()))
    runner.start(1)
    runner.run_iteration()
    storage = alg.storage
    torch.testing.assert_close(storage.advantages, storage.returns - storage.values)  # not standardized
    assert abs(float(storage.advantages.std()) - 1.0) > 1e-3


def test_rsl_rl_internals_on_request_standardize_the_advantages(tmp_path):
    ppo = {"num_steps_per_env": 8, "normalize_advantage": True, "half_squared_value_loss": False, "adam_eps": 1e-8}
    cfg = tiny_config(tmp_path, ppo=ppo)
    runner = build_runner(tiny_env(cfg), cfg)
    runner.start(1)
    runner.run_iteration()
    advantages = runner.alg.storage.advantages
    assert float(advantages.mean()) == pytest.approx(0.0, abs=1e-5) and float(advantages.std()) == pytest.approx(1.0)
    assert runner.alg.value_loss_coef == 0.5 and runner.alg.optimizer.defaults["eps"] == 1e-8


def test_the_linear_schedule_decays_the_learning_rate_to_zero_over_the_run(tmp_path):
    cfg = tiny_config(tmp_path, updates=4, ppo={"num_steps_per_env": 8, "schedule": "linear"})
    runner = build_runner(tiny_env(cfg), cfg)
    runner.start(4)
    seen = []
    for _ in range(4):
        runner.run_iteration()
        seen.append(runner.alg.optimizer.param_groups[0]["lr"])  # the rate the update just used
    base = cfg.ppo.learning_rate
    assert seen == pytest.approx([base, base * 0.75, base * 0.5, base * 0.25])
    assert runner.alg.learning_rate == pytest.approx(base * 0.25)


def test_auxiliary_tasks_train_with_ppo_and_report_their_losses(tmp_path):
    model = {**TINY_MODEL, "aux": "inverse_dynamics,cpca"}
    cfg = tiny_config(tmp_path, model=model)
    recorder = Recorder()
    runner = train(tiny_env(cfg), cfg, callbacks=[recorder])
    losses = recorder.stats[-1].losses
    assert {"aux_inverse_dynamics", "aux_cpca"} <= set(losses) and all(math.isfinite(v) for v in losses.values())
    head = runner.alg.actor.aux.heads["inverse_dynamics"].net[0].weight
    fresh = build_runner(tiny_env(cfg), cfg).alg.actor.aux.heads["inverse_dynamics"].net[0].weight
    assert not torch.equal(head, fresh)  # the optimizer stepped the auxiliary heads
    plain = Recorder()
    paper_sized = {**TINY_MODEL, "preset": "paper", "encoder": "nature_cnn"}
    train(tiny_env(cfg), tiny_config(tmp_path, out_dir=str(tmp_path / "plain"), model=paper_sized), callbacks=[plain])
    assert not any(key.startswith("aux_") for key in plain.stats[-1].losses)  # off in the paper preset


def test_a_learned_stop_trains_with_ppo_deterministically_and_the_fake_env_sees_zero_velocities(tmp_path):
    class ActionRecordingEnv(FakeNavVecEnv):
        def step(self, actions):
            self.seen = getattr(self, "seen", []) + [actions.clone()]
            return super().step(actions)

    model = {**TINY_MODEL, "stop_prob": 0.3, "aux": ""}  # the learned stop alone, without its supervision
    weights = []
    for name in ("a", "b"):
        cfg = tiny_config(tmp_path, model=model, out_dir=str(tmp_path / name))
        env = ActionRecordingEnv(cfg.num_envs, SIZE, SIZE, max_episode_length=6)
        recorder = Recorder()
        runner = train(env, cfg, callbacks=[recorder])
        weights.append([p.detach().clone() for p in runner.alg.actor.parameters()])
    assert all(math.isfinite(v) for s in recorder.stats for v in s.losses.values())
    seen = torch.cat(env.seen)
    assert 0.15 < (seen == 0).all(dim=-1).float().mean().item() < 0.45  # stops reach the env as (0, 0)
    fresh = build_runner(tiny_env(cfg), cfg).alg.actor.stop_head.weight
    assert not torch.equal(runner.alg.actor.stop_head.weight, fresh)  # the optimizer stepped the stop head
    assert all(torch.equal(a, b) for a, b in zip(*weights))  # same seed, same training

    cfg = tiny_config(tmp_path, model=model, out_dir=str(tmp_path / "warm"), stop_warmup_steps=10**6)
    env = ActionRecordingEnv(cfg.num_envs, SIZE, SIZE, max_episode_length=6)
    runner = train(env, cfg)
    assert not (torch.cat(env.seen) == 0).all(dim=-1).any()  # warming up: the stop head never stops
    assert torch.equal(runner.alg.actor.stop_head.weight, fresh)  # ... and does not learn

    supervised = {**model, "aux": "stop"}
    cfg = tiny_config(tmp_path, model=supervised, out_dir=str(tmp_path / "sup"), stop_warmup_steps=10**6)
    env = ActionRecordingEnv(cfg.num_envs, SIZE, SIZE, max_episode_length=6)
    recorder = Recorder()
    runner = train(env, cfg, callbacks=[recorder])
    assert not (torch.cat(env.seen) == 0).all(dim=-1).any()  # still warming up: no stop
    assert not torch.equal(runner.alg.actor.stop_head.weight, fresh)  # but the supervision trains the head
    assert "aux_stop" in recorder.stats[-1].losses


def test_the_cpu_preset_names_its_departures_from_the_paper():
    from policies.config import RunConfig, preset_defaults

    cpu = RunConfig.from_dict(preset_defaults("cpu")).train
    paper = RunConfig.from_dict(preset_defaults("paper")).train
    assert (cpu.model.action_mean, cpu.model.init_std) == (paper.model.action_mean, paper.model.init_std)
    assert (paper.model.action_mean, paper.model.init_std) == ("linear", 1.0)
    assert cpu.ppo.normalize_advantage and not paper.ppo.normalize_advantage
    assert paper.ppo == PPOConfig()  # the paper preset is DD-PPO's PPO unchanged


def test_rollout_diagnostics_report_std_saturation_and_the_stop_probability(tmp_path):
    from policies.train.diagnostics import rollout_diagnostics

    cfg = tiny_config(tmp_path)
    recorder = Recorder()
    train(tiny_env(cfg), cfg, callbacks=[recorder])
    figures = recorder.stats[-1].diagnostics
    assert {"std_linear", "mean_saturated", "p_stop", "explained_variance"} <= set(figures)
    sigma = min(figures["std_linear"], figures["std_angular"])  # the cpu preset starts at 0.5
    assert 0 < figures["p_stop"] <= 1.05 * math.erf(0.1 / (sigma * 2**0.5)) ** 2  # at most P(|N(0, s)| < 0.1)^2

    class Storage:  # two steps, one env: mean in the stop box at the goal, saturated far away
        distribution_params = (torch.tensor([[[0.0, 0.0]], [[2.0, 0.0]]]), torch.full((2, 1, 2), 0.1))
        observations = {"state": torch.tensor([[[0.1, 1, 0, 0, 0]], [[5.0, 1, 0, 0, 0]]])}
        returns, values = torch.tensor([[[1.0]], [[0.0]]]), torch.tensor([[[1.0]], [[0.0]]])

    figures = rollout_diagnostics(Storage())
    assert figures["mean_saturated"] == 0.5 and figures["near_goal_share"] == 0.5
    assert figures["mean_stops_near_goal"] == 1.0 and figures["explained_variance"] == 1.0
    assert figures["p_stop_near_goal"] == pytest.approx((torch.erf(torch.tensor(1 / 2**0.5)).item()) ** 2)
