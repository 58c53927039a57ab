"""Pipelined rollout collection (policies.collection) and the VecNavEnv group stepping it uses."""
from __future__ import annotations

import contextlib
import io

import pytest
import torch

from policies.collection import can_pipeline
from policies.envs.vec_env import VecNavEnv, VecNavEnvError
from policies.train_run import PhaseThreads
from policies.training import ModelConfig, PPOConfig, TrainConfig, build_runner
from tests.policies.test_vec_env import DummyFactory, actions_for

SMALL_MODEL = ModelConfig(preset="cpu", encoder_width=8, visual_features=16, state_features=8, rnn_hidden_dim=16)


def grouped_step(env: VecNavEnv, actions: torch.Tensor, order) -> tuple:
    """One step of every group, started in group order and collected in ``order``."""
    for g, rows in enumerate(env.step_groups):
        env.step_async(g, actions[rows.start:rows.stop])
    results = {g: env.step_wait(g) for g in order}
    parts = [results[g] for g in range(len(env.step_groups))]
    return (torch.cat([p[0] for p in parts]), torch.cat([p[1] for p in parts]), torch.cat([p[2] for p in parts]),
            torch.cat([p[3]["time_outs"] for p in parts]), [p[3]["log"] for p in parts])  # fmt: skip


def test_group_steps_equal_whole_steps_in_any_collection_order():
    kwargs = dict(num_envs=5, num_workers=2, seed=7, max_episode_length=5)
    with VecNavEnv(DummyFactory(), **kwargs) as whole, VecNavEnv(DummyFactory(), **kwargs) as grouped:
        assert [len(g) for g in grouped.step_groups] == [2, 3]
        ended = 0
        for step in range(9):
            actions = actions_for(step, 5)
            obs, rewards, dones, extras = whole.step(actions)
            gobs, grewards, gdones, gtime_outs, logs = grouped_step(grouped, actions, [1, 0] if step % 2 else [0, 1])
            assert torch.equal(gobs["depth"], obs["depth"]) and torch.equal(gobs["state"], obs["state"])
            assert torch.equal(grewards, rewards) and torch.equal(gdones, dones)
            assert torch.equal(gtime_outs, extras["time_outs"])
            assert torch.equal(grouped.episode_length_buf, whole.episode_length_buf)
            assert torch.equal(grouped.get_observations()["state"], obs["state"])
            merged = torch.cat([log["length"] for log in logs if "length" in log]) if dones.any() else None
            if merged is not None:
                assert torch.equal(merged, extras["log"]["length"])
                ended += len(merged)
        assert ended > 3


def test_group_stepping_misuse_raises():
    with VecNavEnv(DummyFactory(), num_envs=4, num_workers=2, seed=0) as env:
        env.step_async(0, torch.zeros(2, 2))
        with pytest.raises(VecNavEnvError, match="group 0 is already stepping"):
            env.step_async(0, torch.zeros(2, 2))
        with pytest.raises(VecNavEnvError, match=r"groups \[0\] are still stepping"):
            env.step(torch.zeros(4, 2))
        with pytest.raises(VecNavEnvError, match=r"groups \[0\] are still stepping"):
            env.call("pedestrian_count")
        with pytest.raises(VecNavEnvError, match="group 1 is not stepping"):
            env.step_wait(1)
        with pytest.raises(VecNavEnvError, match=r"expected actions of shape \(2, 2\) for group 1"):
            env.step_async(1, torch.zeros(3, 2))
        with pytest.raises(VecNavEnvError, match=r"group must be an int in \[0, 2\)"):
            env.step_async(2, torch.zeros(2, 2))
        with pytest.raises(VecNavEnvError, match=r"non-finite actions for envs \[3\]"):
            env.step_async(1, torch.tensor([[0.0, 0.0], [float("nan"), 0.0]]))
        env.step_wait(0)
        env.step(torch.zeros(4, 2))  # usable again
    with VecNavEnv(DummyFactory(), num_envs=4, num_workers=0, seed=0) as local:
        assert local.step_groups == [range(4)]  # one group in-process: nothing to overlap


def rollout_storage(pipelined: bool, num_workers: int = 2, steps: int = 12):
    """The storage of one rollout (snapshotted just before the update) and the runner."""
    cfg = TrainConfig(num_envs=4, seed=3, log_interval=0, model=SMALL_MODEL, pipelined_collection=pipelined,
                      ppo=PPOConfig(num_steps_per_env=steps))
    env = VecNavEnv(DummyFactory(size=40), num_envs=4, num_workers=num_workers, seed=5, max_episode_length=7)
    snapshot = {}
    with contextlib.redirect_stdout(io.StringIO()):
        runner = build_runner(PhaseThreads(env, steps, 1, 1), cfg, None)
    original = runner.alg.update

    def update():
        s = runner.alg.storage
        snapshot.update(observations=s.observations.clone(), actions=s.actions.clone(), rewards=s.rewards.clone(),
                        dones=s.dones.clone(), values=s.values.clone(), log_prob=s.actions_log_prob.clone(),
                        mean=s.distribution_params[0].clone(), hidden=[h.clone() for h in s.saved_hidden_state_a],
                        returns=s.returns.clone())  # fmt: skip
        return original()

    runner.alg.update = update
    try:
        runner.start(2)
        runner.run_iteration()
        first = dict(snapshot)
        runner.run_iteration()  # the second rollout starts from the first one's LSTM state
        return first, dict(snapshot), runner
    finally:
        env.close()


def test_pipelined_rollout_stores_what_the_sequential_loop_stores():
    (seq1, seq2, seq_runner), (pip1, pip2, pip_runner) = rollout_storage(False), rollout_storage(True)
    assert not seq_runner.pipelined and pip_runner.pipelined
    for seq, pip in ((seq1, pip1), (seq2, pip2)):
        assert torch.equal(seq["dones"], pip["dones"])
        assert seq["dones"].any()  # episodes ended (and LSTM rows were reset) inside the rollout
        for key in ("actions", "rewards", "values", "log_prob", "mean", "returns"):
            torch.testing.assert_close(pip[key], seq[key], atol=1e-5, rtol=1e-5, msg=key)
        torch.testing.assert_close(pip["observations"]["state"], seq["observations"]["state"], atol=1e-5, rtol=0)
        for a, b in zip(pip["hidden"], seq["hidden"]):
            torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    for a, b in zip(pip_runner.alg.actor.parameters(), seq_runner.alg.actor.parameters()):
        torch.testing.assert_close(a, b, atol=1e-4, rtol=1e-4)  # and so are the updated weights


def test_pipelined_rollout_is_deterministic():
    first, _, _ = rollout_storage(True)
    again, _, _ = rollout_storage(True)
    for key in ("actions", "rewards", "values", "mean"):
        assert torch.equal(first[key], again[key])


def test_pipelining_needs_two_groups():
    cfg = TrainConfig(num_envs=4, log_interval=0, model=SMALL_MODEL)
    for workers, expected in ((0, False), (1, False), (2, True)):
        with VecNavEnv(DummyFactory(size=40), num_envs=4, num_workers=workers, seed=0) as env:
            with contextlib.redirect_stdout(io.StringIO()):
                runner = build_runner(env, cfg, None)
            assert can_pipeline(runner.alg, env) is expected


def test_phase_threads_switch_around_a_pipelined_rollout(monkeypatch):
    seen = []
    monkeypatch.setattr(torch, "set_num_threads", seen.append)
    with VecNavEnv(DummyFactory(), num_envs=4, num_workers=2, seed=0) as vec:
        env = PhaseThreads(vec, steps_per_rollout=2, collect=1, update=2)
        for step in range(4):
            for g, rows in enumerate(env.step_groups):
                env.step_async(g, torch.zeros(len(rows), 2))
            assert seen[-1] == 1  # collecting
            for g in range(len(env.step_groups)):
                env.step_wait(g)
        assert seen == [1, 2, 1, 2]  # before each rollout's first half step, after its last
