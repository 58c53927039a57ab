"""Checkpoint + resume versus training straight through: weights and Adam state, bit for bit.

A run killed right after the checkpoint of update N/2 and resumed (``train(..., resume=True)``,
the same fake env object going on, so the environment is not a difference) is compared with a run
of N updates straight through. What a checkpoint holds (``NavRunner.save``: rsl-rl's ``PPO.save``
= weights + optimizer state, and the update count) must come back exactly; the learning-rate
schedules that depend on it (linear: the update count; adaptive: the adapted rate) are run too.

Two things a resumed run does NOT continue, by the library's design, so the straight run is not
reproduced bit for bit (:func:`test_resume_equals_training_straight_through`, a strict xfail):

- ``policies/train/runner.py:68``: on resume the action-noise generator is restarted from
  ``derive_seed(seed, rank, update)``, where a straight run goes on drawing from the generator it
  started with (``DepthLSTMModel._generator``, seeded once from ``derive_seed(seed, rank)``); the
  generator's state is not in the checkpoint (``policies/train/loop.py:163-167``).
- the recurrent state: a straight run's next rollout starts from each environment's LSTM (h, c)
  of its running episode; a resumed one from zeros (a fresh model, hidden state None), also not in
  the checkpoint (``policies/train/loop.py:163-167``, ``NavRunner.start`` at loop.py:79-88).

(With ``run_training`` the environments are rebuilt as well, so a real resume also restarts every
running episode.) :func:`test_resume_equals_a_straight_run_that_restarts_the_same_streams` gives
the straight run those same two restarts at update N/2; then the runs must agree bit for bit,
which checks everything the checkpoint is responsible for.
"""

from __future__ import annotations

import pytest
import torch

from policies.config import TrainConfig
from policies.envs.fake import FakeNavVecEnv
from policies.train import NavRunner, build_runner, checkpoint_path, train
from scenekit.seeding import derive_seed

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py

TINY_MODEL = {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16}
SIZE = 40
UPDATES = 4  # N; the kill comes right after the checkpoint of update N / 2
HALF = UPDATES // 2


def tiny_config(tmp_path, name, schedule="fixed") -> TrainConfig:
    """The small pattern of tests/policies/train/test_training.py, checkpointing at N / 2 and N."""
    return TrainConfig.from_dict(
        {
            "total_steps": UPDATES * 4 * 8,
            "num_envs": 4,
            "seed": 3,
            "out_dir": str(tmp_path / name),
            "log_interval": 0,
            "checkpoint_every": HALF,
            "ppo": {"num_steps_per_env": 8, "schedule": schedule},
            "model": TINY_MODEL,
        }
    )


def tiny_env(cfg):
    return FakeNavVecEnv(cfg.num_envs, SIZE, SIZE, max_episode_length=6, seed=0)


class Killed(Exception):
    """Stands for a kill -9 right after a checkpoint."""


class KillAfter:
    """Callback: raise :class:`Killed` after update ``iteration`` (its checkpoint is already written)."""

    def __init__(self, iteration):
        self.iteration = iteration

    def on_iteration(self, stats):
        if stats.iteration == self.iteration:
            raise Killed

    def close(self):
        pass


class RestartStreamsAfter:
    """Callback: after update ``iteration`` give the runner the two restarts a resume makes (the
    action-noise generator from ``derive_seed(seed, rank, iteration)``, LSTM state to zeros)."""

    def __init__(self, runners, seed, iteration):
        self.runners, self.seed, self.iteration = runners, seed, iteration

    def on_iteration(self, stats):
        if stats.iteration == self.iteration:
            actor = self.runners[-1].alg.get_policy()
            actor.reseed(derive_seed(self.seed, 0, self.iteration))
            # zeros, not None: rsl-rl's storage skips a None state, so step 0 would keep the last rollout's
            actor.reset(hidden_state=tuple(torch.zeros_like(h) for h in actor.get_hidden_state()))

    def close(self):
        pass


def killed_and_resumed(cfg) -> NavRunner:
    env = tiny_env(cfg)
    with pytest.raises(Killed):
        train(env, cfg, callbacks=[KillAfter(HALF)])
    assert sorted(p.name for p in checkpoint_path(cfg.out_dir, 0).parent.iterdir()) == [f"model_{HALF:04d}.pt"]
    return train(env, cfg, resume=True)  # the same env object goes on where the killed run left it


def straight(cfg, callbacks=()) -> NavRunner:
    return train(tiny_env(cfg), cfg, callbacks=list(callbacks))


def assert_same_training_state(a: NavRunner, b: NavRunner) -> None:
    """Bit for bit: every weight, Adam's exp_avg / exp_avg_sq / step of every parameter, the param
    groups (lr, eps, betas, ...), the update count and the rate the schedule will use next."""
    assert a.current_learning_iteration == b.current_learning_iteration == UPDATES
    wa, wb = a.alg.actor.state_dict(), b.alg.actor.state_dict()
    assert list(wa) == list(wb)
    different = [k for k in wa if not torch.equal(wa[k], wb[k])]
    assert not different, f"weights differ: {different}"
    oa, ob = a.alg.optimizer.state_dict(), b.alg.optimizer.state_dict()
    assert oa["param_groups"] == ob["param_groups"]
    assert sorted(oa["state"]) == sorted(ob["state"]) and len(oa["state"]) == len(wa)
    for index in oa["state"]:
        sa, sb = oa["state"][index], ob["state"][index]
        assert set(sa) == set(sb) == {"step", "exp_avg", "exp_avg_sq"}
        for key in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(sa[key], sb[key]), f"Adam {key} of parameter {index} differs"
        assert float(sa["step"]) == UPDATES * 2 * 2  # updates x epochs x minibatches: nothing lost or redone
    assert a.alg.learning_rate == b.alg.learning_rate


@pytest.mark.parametrize("schedule", ["fixed", "linear", "adaptive"])
def test_resume_equals_a_straight_run_that_restarts_the_same_streams(tmp_path, schedule):
    """Catches: the optimizer state not saved or not loaded (Adam moments / step restart at zero, a fresh
    optimizer), the weights or the update count not restored (the linear schedule's rate, the reseed of
    ``derive_seed(seed, rank, update)``), the adaptive schedule's rate falling back to the configured one,
    a resume that redoes or skips an update, or a checkpoint written before its update finished."""
    resumed = killed_and_resumed(tiny_config(tmp_path, "resumed", schedule))
    runners = []
    cfg = tiny_config(tmp_path, "straight", schedule)
    with pytest.MonkeyPatch.context() as patch:
        original = NavRunner.start
        patch.setattr(NavRunner, "start", lambda runner, total: (runners.append(runner), original(runner, total))[1])
        reference = straight(cfg, [RestartStreamsAfter(runners, cfg.seed, HALF)])
    assert runners == [reference]
    assert_same_training_state(reference, resumed)
    # the checkpoints of update N agree as well (what a second resume would start from)
    saved = [
        torch.load(checkpoint_path(tmp_path / name, UPDATES), weights_only=False) for name in ("straight", "resumed")
    ]
    assert saved[0]["iter"] == saved[1]["iter"] == UPDATES
    for key in ("actor_state_dict", "critic_state_dict"):
        assert saved[0][key].keys() == saved[1][key].keys()
        assert all(torch.equal(v, saved[1][key][k]) for k, v in saved[0][key].items())
    if schedule == "adaptive":  # the rate moved, so falling back to the configured one would show
        assert resumed.alg.learning_rate != cfg.ppo.learning_rate
    if schedule == "linear":
        assert resumed.alg.learning_rate == pytest.approx(cfg.ppo.learning_rate * (1 - (UPDATES - 1) / UPDATES))


def test_the_restarts_matter_so_the_comparison_above_is_sharp(tmp_path):
    """Guards the test above: without the two restarts the straight run differs (if it did not, the
    comparison could not see them), and a straight run of the same config repeats bit for bit."""
    plain = straight(tiny_config(tmp_path, "plain"))
    again = straight(tiny_config(tmp_path, "again"))
    assert_same_training_state(plain, again)
    runners = []
    cfg = tiny_config(tmp_path, "restarted")
    with pytest.MonkeyPatch.context() as patch:
        original = NavRunner.start
        patch.setattr(NavRunner, "start", lambda runner, total: (runners.append(runner), original(runner, total))[1])
        restarted = straight(cfg, [RestartStreamsAfter(runners, cfg.seed, HALF)])
    with pytest.raises(AssertionError, match="weights differ"):
        assert_same_training_state(plain, restarted)


def test_a_loaded_checkpoint_holds_the_saved_weights_and_adam_state_bit_for_bit(tmp_path):
    """Catches: NavRunner.save / load dropping the optimizer state (or loading it into an optimizer the
    runner does not step), the weights, the update count or the adapted learning rate."""
    cfg = tiny_config(tmp_path, "run", "adaptive")
    env = tiny_env(cfg)
    with pytest.raises(Killed):
        train(env, cfg, callbacks=[KillAfter(HALF)])
    path = checkpoint_path(cfg.out_dir, HALF)
    saved = torch.load(path, weights_only=False)
    fresh = build_runner(tiny_env(cfg), cfg)
    assert fresh.alg.optimizer.state_dict()["state"] == {}  # nothing to compare against before the load
    fresh.load(str(path))
    assert fresh.current_learning_iteration == HALF
    loaded = fresh.alg.actor.state_dict()
    assert (
        all(torch.equal(loaded[k], v) for k, v in saved["actor_state_dict"].items())
        and loaded.keys() == saved["actor_state_dict"].keys()
    )
    state, want = fresh.alg.optimizer.state_dict(), saved["optimizer_state_dict"]
    assert state["param_groups"] == want["param_groups"] and len(state["state"]) == len(loaded)
    for index, moments in want["state"].items():
        for key in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(state["state"][index][key], moments[key]), (index, key)
        assert float(moments["step"]) == HALF * 2 * 2
    # the optimizer the update steps holds exactly the network's parameters, with the loaded moments
    held = [p for group in fresh.alg.optimizer.param_groups for p in group["params"]]
    assert [id(p) for p in held] == [id(p) for p in fresh.alg.actor.parameters()]
    assert torch.equal(fresh.alg.optimizer.state[held[0]]["exp_avg"], want["state"][0]["exp_avg"])
    assert fresh.alg.learning_rate == want["param_groups"][0]["lr"]


@pytest.mark.xfail(
    strict=True,
    raises=AssertionError,  # an unequal state, not a crash
    reason=(
        "resume does not continue the action-noise generator (policies/train/runner.py:68 restarts it "
        "from derive_seed(seed, rank, update); its state is not checkpointed, policies/train/loop.py:163-167) "
        "nor the LSTM hidden state of the running episodes (not checkpointed; a fresh model starts from "
        "zeros): a resumed run is deterministic but not the straight run"
    ),
)
def test_resume_equals_training_straight_through(tmp_path):
    """N straight updates == N/2 updates + checkpoint + kill + resume + N/2 updates, bit for bit in the
    weights and the Adam state (the env object goes on, so the environment is not a difference).
    Fails today for the two reasons in the xfail; passes once the checkpoint carries both."""
    resumed = killed_and_resumed(tiny_config(tmp_path, "resumed"))
    reference = straight(tiny_config(tmp_path, "straight"))
    assert_same_training_state(reference, resumed)
