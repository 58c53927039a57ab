"""policies.train.loop on the fake env: what each update hands rsl-rl's logger and TensorBoard, the
finite check of rewards, PhaseThreads' per-phase torch threads; and the run config's own messages."""

from __future__ import annotations

import pytest
import torch

from policies.config import TrainConfig, read_yaml
from policies.envs.fake import FakeNavVecEnv
from policies.errors import ConfigError
from policies.train import TrainingError, build_runner
from policies.train.loop import PhaseThreads
from tests.policies.tiny_runs import tiny_train_config

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py

SIZE = 40


def tiny_config(tmp_path, **overrides):
    return tiny_train_config(tmp_path / "run", **overrides)


def test_each_update_logs_its_own_times_and_the_diagnostics_under_their_tags(tmp_path):
    cfg = tiny_config(tmp_path)
    runner = build_runner(FakeNavVecEnv(4, SIZE, SIZE, max_episode_length=6), cfg, tmp_path / "tb")
    logged, scalars = [], []
    log, add_scalar = runner.logger.log, None

    def logging(**kwargs):
        logged.append(kwargs)
        return log(**kwargs)

    runner.logger.log = logging
    runner.start(2)
    add_scalar = runner.logger.writer.add_scalar

    def recording(tag, value, step, *args, **kwargs):
        scalars.append((tag, step))
        return add_scalar(tag, value, step, *args, **kwargs)

    runner.logger.writer.add_scalar = recording
    stats = runner.run_iteration()
    runner.close()
    (entry,) = logged
    assert entry["collect_time"] == pytest.approx(stats.collect_seconds, abs=1e-9)
    assert entry["learn_time"] == pytest.approx(stats.update_seconds, abs=1e-9)
    tags = {tag for tag, step in scalars if step == 1}
    assert {f"Diagnostics/{key}" for key in stats.diagnostics} <= tags and stats.diagnostics


class NaNRewardEnv(FakeNavVecEnv):
    def step(self, actions):
        obs, rewards, dones, extras = super().step(actions)
        rewards[1] = float("nan")
        return obs, rewards, dones, extras


def test_a_non_finite_reward_stops_training_naming_the_rewards(tmp_path):
    runner = build_runner(NaNRewardEnv(4, SIZE, SIZE, max_episode_length=6), tiny_config(tmp_path))
    runner.start(1)
    with pytest.raises(TrainingError, match=r"^rewards from step\(\) contains NaN or inf in environment\(s\) \[1\]"):
        runner.run_iteration()


def test_phase_threads_give_the_rollout_and_the_update_their_thread_counts():
    env = PhaseThreads(FakeNavVecEnv(2, SIZE, SIZE, max_episode_length=6), 2, collect=1, update=2)
    before = torch.get_num_threads()
    try:
        seen = []
        for _ in range(4):
            env.step(torch.zeros(2, 2))
            seen.append(torch.get_num_threads())
        assert seen == [1, 2, 1, 2]  # inside a rollout 1; after its last (2nd) step 2, until the next
        assert env.num_envs == 2
    finally:
        torch.set_num_threads(before)


def test_a_bad_yaml_config_says_where_yaml_stopped(tmp_path):
    path = tmp_path / "run.yaml"
    path.write_text("train:\n  ppo: [1, 2\n  seed: 3\n")
    with pytest.raises(ConfigError) as caught:
        read_yaml(path)
    message = str(caught.value)
    assert message.startswith(f"{path}: cannot read the config: bad YAML: ") and " at line " in message


def test_a_bad_device_lists_the_valid_ones():
    with pytest.raises(ConfigError, match=r"device.*expected 'cpu', 'cuda' or 'cuda:N'"):
        TrainConfig(device="gpu")
