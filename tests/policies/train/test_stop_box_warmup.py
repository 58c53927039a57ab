"""TrainConfig.stop_box_warmup_steps: the training environments' stop box stays off for the warm-up
(StopBoxWarmup), from the first rollout, through a resume, and on again from the update that reaches it."""

from __future__ import annotations

import pytest

from policies.config import RunConfig, merge, preset_defaults
from policies.envs.fake import FakeNavVecEnv
from policies.train import StopBoxWarmup, run_training
from policies.train.loop import IterationStats
from tests.policies.tiny_runs import TINY_MODEL


class Recorder:
    def __init__(self):
        self.calls = []

    def set_stop_enabled(self, enabled):
        self.calls.append(enabled)


def stats_at(env_steps: int) -> IterationStats:
    return IterationStats(1, 2, env_steps, 1.0, 0.0, 0.0, {}, None, {})


def test_the_box_is_off_from_the_start_and_on_from_the_update_that_reaches_the_warmup():
    env = Recorder()
    warmup = StopBoxWarmup(env, 100, start_step=0)
    assert env.calls == [False] and not warmup.enabled
    warmup.on_iteration(stats_at(64))
    assert env.calls == [False]
    warmup.on_iteration(stats_at(100))
    assert env.calls == [False, True] and warmup.enabled
    warmup.on_iteration(stats_at(164))
    assert env.calls == [False, True]  # once


@pytest.mark.parametrize("start_step, calls", [(99, [False]), (100, []), (10**6, [])])
def test_a_resume_keeps_the_box_off_only_inside_the_warmup(start_step, calls):
    env = Recorder()
    StopBoxWarmup(env, 100, start_step=start_step)
    assert env.calls == calls


def test_no_warmup_never_touches_the_env():
    warmup = StopBoxWarmup(object(), 0)  # an env without set_stop_enabled: the paper's default needs none
    warmup.on_iteration(stats_at(64))
    assert warmup.enabled


class StepCountingEnv(FakeNavVecEnv):
    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.steps, self.changes = 0, []

    def step(self, actions):
        self.steps += self.num_envs
        return super().step(actions)

    def set_stop_enabled(self, enabled):
        super().set_stop_enabled(enabled)
        self.changes.append((self.steps, enabled))


def test_run_training_turns_the_box_on_after_the_warmup_steps(tmp_path):
    envs = []

    def make_env(config, scenes, pedestrians):
        envs.append(StepCountingEnv(config.train.num_envs, 40, 40, max_episode_length=6))
        return envs[-1]

    data = merge(
        preset_defaults("cpu"),
        {
            "depth_size": 40,
            "workers": 0,
            "data_dir": str(tmp_path / "data"),
            "train": {
                "total_steps": 3 * 32,
                "num_envs": 4,
                "out_dir": str(tmp_path / "run"),
                "stop_box_warmup_steps": 40,
                "ppo": {"num_steps_per_env": 8},
                "model": TINY_MODEL,
            },
        },
    )
    run_training(RunConfig.from_dict(data), make_env=make_env, progress=False)
    # off before the first step; on after the second update's 64 steps (the first that is >= 40)
    assert envs[0].changes == [(0, False), (64, True)]
    assert envs[0].stop_enabled
