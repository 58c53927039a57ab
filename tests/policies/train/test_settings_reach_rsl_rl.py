"""Every PPOConfig field reaches the rsl-rl objects that :func:`policies.train.loop.build_runner` builds.

Each field is set to a value that is neither dynnav's default nor rsl-rl's own default (so neither
an ignored setting nor one that falls back to rsl-rl's constructor default passes), and distinct
from the other fields of its type (so two settings swapped in the wiring fail). A second set of
values, different from the first in every field, catches a value hard-coded to the first set.
:data:`CHECKS` holds one check per field; a field added to PPOConfig without one fails
:func:`test_every_ppo_field_has_a_check`.
"""

from __future__ import annotations

import dataclasses
import inspect

import pytest
import torch
from rsl_rl.algorithms import PPO

from policies.config import PPOConfig, TrainConfig
from policies.envs.fake import FakeNavVecEnv
from policies.train import build_runner

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py

TINY_MODEL = {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16}
SIZE = 40
NUM_ENVS = 6  # a multiple of both sets' num_mini_batches

#: Off dynnav's and rsl-rl's defaults, fields of one type pairwise distinct.
FIRST = {
    "clip_param": 0.13,
    "num_learning_epochs": 4,
    "num_mini_batches": 3,
    "value_loss_coef": 0.41,
    "entropy_coef": 0.023,
    "learning_rate": 3.7e-4,
    "max_grad_norm": 0.61,
    "num_steps_per_env": 7,
    "gamma": 0.97,
    "lam": 0.91,
    "use_clipped_value_loss": False,
    "schedule": "linear",
    "desired_kl": 0.017,
    "normalize_advantage": True,
    "half_squared_value_loss": False,
    "adam_eps": 3e-7,
}
#: Different from FIRST in every field (the booleans back at dynnav's defaults), off rsl-rl's defaults.
SECOND = {
    "clip_param": 0.17,
    "num_learning_epochs": 3,
    "num_mini_batches": 6,
    "value_loss_coef": 0.29,
    "entropy_coef": 0.007,
    "learning_rate": 1.3e-4,
    "max_grad_norm": 0.33,
    "num_steps_per_env": 5,
    "gamma": 0.93,
    "lam": 0.87,
    "use_clipped_value_loss": True,
    "schedule": "adaptive",
    "desired_kl": 0.023,
    "normalize_advantage": False,
    "half_squared_value_loss": True,
    "adam_eps": 2e-6,
}
SETS = {"first": FIRST, "second": SECOND}


def tiny_config(tmp_path, ppo: dict) -> TrainConfig:
    """The small pattern of tests/policies/train/test_training.py (one update's worth of steps)."""
    return TrainConfig.from_dict(
        {
            "total_steps": 2 * NUM_ENVS * ppo["num_steps_per_env"],
            "num_envs": NUM_ENVS,
            "out_dir": str(tmp_path / "run"),
            "log_interval": 0,
            "ppo": ppo,
            "model": TINY_MODEL,
        }
    )


class CountingEnv(FakeNavVecEnv):
    """The fake env, counting its steps."""

    steps = 0

    def step(self, actions):
        self.steps += 1
        return super().step(actions)


# One check per PPOConfig field: (the built runner, the settings) -> assertions on rsl-rl's objects.
def _value_loss_coef(runner, ppo):
    half = 0.5 if ppo["half_squared_value_loss"] else 1.0  # habitat's 0.5 x squared error, folded into the coef
    assert runner.alg.value_loss_coef == pytest.approx(half * ppo["value_loss_coef"], rel=1e-12)


def _learning_rate(runner, ppo):
    alg = runner.alg
    assert alg.learning_rate == ppo["learning_rate"] and alg.base_learning_rate == ppo["learning_rate"]
    assert [group["lr"] for group in alg.optimizer.param_groups] == [ppo["learning_rate"]]


def _num_steps_per_env(runner, ppo):
    assert runner.cfg["num_steps_per_env"] == ppo["num_steps_per_env"]
    assert runner.alg.storage.num_transitions_per_env == ppo["num_steps_per_env"]


def _schedule(runner, ppo):
    # rsl-rl knows "fixed" and "adaptive"; "linear" runs as rsl-rl's "fixed" and NavRunner decays the rate
    assert runner.alg.lr_schedule == ppo["schedule"]
    assert runner.alg.schedule == ("fixed" if ppo["schedule"] == "linear" else ppo["schedule"])


def _adam_eps(runner, ppo):
    assert isinstance(runner.alg.optimizer, torch.optim.Adam)
    assert [group["eps"] for group in runner.alg.optimizer.param_groups] == [ppo["adam_eps"]]


def _half_squared_value_loss(runner, ppo):
    _value_loss_coef(runner, ppo)  # its only effect: halving the coefficient rsl-rl multiplies with
    other = ppo["value_loss_coef"] * (1.0 if ppo["half_squared_value_loss"] else 0.5)
    assert runner.alg.value_loss_coef != pytest.approx(other, rel=1e-6)


def _attribute(name):
    def check(runner, ppo):
        assert getattr(runner.alg, name) == ppo[name]
        assert type(getattr(runner.alg, name)) is type(ppo[name])

    return check


CHECKS = {
    "clip_param": _attribute("clip_param"),
    "num_learning_epochs": _attribute("num_learning_epochs"),
    "num_mini_batches": _attribute("num_mini_batches"),
    "value_loss_coef": _value_loss_coef,
    "entropy_coef": _attribute("entropy_coef"),
    "learning_rate": _learning_rate,
    "max_grad_norm": _attribute("max_grad_norm"),
    "num_steps_per_env": _num_steps_per_env,
    "gamma": _attribute("gamma"),
    "lam": _attribute("lam"),
    "use_clipped_value_loss": _attribute("use_clipped_value_loss"),
    "schedule": _schedule,
    "desired_kl": _attribute("desired_kl"),
    "normalize_advantage": _attribute("normalize_advantage"),
    "half_squared_value_loss": _half_squared_value_loss,
    "adam_eps": _adam_eps,
}


def test_every_ppo_field_has_a_check():
    """Catches: a PPOConfig field added without a test that it reaches rsl-rl."""
    assert set(CHECKS) == {f.name for f in dataclasses.fields(PPOConfig)}
    assert set(FIRST) == set(SECOND) == set(CHECKS)


def test_the_values_tell_every_field_and_every_default_apart():
    """Guards the fixtures: equal values would hide a swap; default values would hide an ignored field."""
    ours = PPOConfig()
    theirs = {
        name: p.default for name, p in inspect.signature(PPO.__init__).parameters.items() if p.default is not p.empty
    }
    assert not [name for name in FIRST if FIRST[name] == getattr(ours, name)]  # every field off dynnav's default
    assert not [name for name in FIRST if FIRST[name] == SECOND[name]]
    assert not [name for name in FIRST if name in theirs and FIRST[name] == theirs[name]]  # nor rsl-rl's
    # SECOND differs from FIRST: its booleans and schedule are then one default or the other; its numbers are neither
    assert not [
        name for name, v in SECOND.items() if type(v) in (int, float) and v in (getattr(ours, name), theirs.get(name))
    ]
    for values in SETS.values():
        for kind in (float, int):
            of_kind = [v for v in values.values() if type(v) is kind]
            assert len(set(of_kind)) == len(of_kind), kind
        PPOConfig(**values)  # valid settings


@pytest.fixture(scope="module")
def one_thread_for_the_module():
    """One torch thread for the module-scoped fixtures too (tests/policies/conftest.py's is per test)."""
    previous = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(previous)


@pytest.fixture(params=list(SETS), scope="module")
def built(request, tmp_path_factory, one_thread_for_the_module):
    ppo = SETS[request.param]
    cfg = tiny_config(tmp_path_factory.mktemp(request.param), ppo)
    assert dataclasses.asdict(cfg.ppo) == ppo  # TrainConfig.from_dict kept every value
    env = CountingEnv(NUM_ENVS, SIZE, SIZE, max_episode_length=4, seed=0)
    return build_runner(env, cfg), ppo


@pytest.mark.parametrize("field", list(CHECKS))
def test_the_field_reaches_the_built_rsl_rl_objects(built, field):
    """Catches, per field: the value dropped on the way (to_rsl_rl_dict, construct_algorithm), replaced by
    rsl-rl's or dynnav's default, swapped with another field, or hard-coded to one of the two sets."""
    runner, ppo = built
    CHECKS[field](runner, ppo)


@pytest.fixture(params=list(SETS), scope="module")
def one_update(request, tmp_path_factory, one_thread_for_the_module):
    """One rollout + update, recording every gradient clip (its max norm and minibatch size)."""
    ppo = SETS[request.param]
    cfg = tiny_config(tmp_path_factory.mktemp(request.param), ppo)
    env = CountingEnv(NUM_ENVS, SIZE, SIZE, max_episode_length=4, seed=0)
    with torch.random.fork_rng(devices=[]):
        runner = build_runner(env, cfg)
    clips, batches = [], []
    original = torch.nn.utils.clip_grad_norm_

    def recording_clip(parameters, max_norm, *args, **kwargs):
        parameters = list(parameters)
        if parameters:  # the parameterless critic view is clipped too, over nothing
            clips.append(max_norm)
        return original(parameters, max_norm, *args, **kwargs)

    encoder = runner.alg.actor.encoder
    hook = encoder.register_forward_hook(
        lambda module, args, out: None if torch.is_inference_mode_enabled() else batches.append(args[0].shape[0])
    )
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(torch.nn.utils, "clip_grad_norm_", recording_clip)
        runner.start(2)
        runner.run_iteration()
    hook.remove()
    return runner, ppo, env, clips, batches


def test_the_update_runs_its_epochs_and_minibatches_and_clips_at_the_configured_norm(one_update):
    """Catches: epochs / minibatches swapped or ignored inside the update, max_grad_norm not the clip used."""
    runner, ppo, env, clips, batches = one_update
    updates = ppo["num_learning_epochs"] * ppo["num_mini_batches"]
    assert clips == [ppo["max_grad_norm"]] * updates
    frames = ppo["num_steps_per_env"] * NUM_ENVS
    assert len(batches) == updates and sum(batches) == ppo["num_learning_epochs"] * frames
    assert set(batches) == {frames // ppo["num_mini_batches"]}  # each minibatch: num_envs / mb whole trajectories


def test_the_rollout_has_the_configured_length(one_update):
    """Catches: num_steps_per_env not the number of steps collected per update."""
    runner, ppo, env, clips, batches = one_update
    assert env.steps == ppo["num_steps_per_env"]


def test_the_returns_use_the_configured_gamma_and_lambda(one_update):
    """Catches: gamma or lam not the ones rsl-rl's GAE uses (dropped, swapped, rsl-rl's 0.99 / 0.95).

    GAE: A_t = delta_t + gamma * lam * (1 - done_t) * A_{t+1}, delta_t = r_t + gamma * (1 - done_t) *
    V_{t+1} - V_t, return_t = A_t + V_t; checked on every step but the last (whose bootstrap value is
    not stored). Rewards in the storage already hold rsl-rl's time-out bootstrap.
    """
    runner, ppo, env, clips, batches = one_update
    st = runner.alg.storage
    gamma, lam = ppo["gamma"], ppo["lam"]
    rewards, values, returns = st.rewards[..., 0], st.values[..., 0], st.returns[..., 0]
    go_on = 1.0 - st.dones[..., 0].float()
    advantage = returns - values
    assert st.dones.any()  # the fixture has episode ends inside the rollout (max_episode_length 4)
    delta = rewards[:-1] + go_on[:-1] * gamma * values[1:] - values[:-1]
    expected = delta + go_on[:-1] * gamma * lam * advantage[1:]
    torch.testing.assert_close(advantage[:-1], expected, rtol=1e-5, atol=1e-5)
    wrong = delta + go_on[:-1] * lam * gamma**2 * advantage[1:]  # the check is sharp enough to see a change
    assert not torch.allclose(advantage[:-1], wrong, rtol=1e-5, atol=1e-5)


def test_the_advantages_are_standardized_exactly_when_configured(one_update):
    """Catches: normalize_advantage ignored (rsl-rl always standardizes; DD-PPO never does)."""
    runner, ppo, env, clips, batches = one_update
    st = runner.alg.storage
    if ppo["normalize_advantage"]:
        assert float(st.advantages.mean()) == pytest.approx(0.0, abs=1e-5)
        assert float(st.advantages.std()) == pytest.approx(1.0, abs=1e-4)
    else:
        torch.testing.assert_close(st.advantages, st.returns - st.values)
        assert abs(float(st.advantages.std()) - 1.0) > 1e-3


def test_the_optimizer_steps_with_the_configured_rate_and_epsilon(one_update):
    """Catches: a rebuilt optimizer (or a schedule) losing the configured eps, or the linear schedule not
    starting at the configured rate; the adaptive schedule keeps the rate inside rsl-rl's bounds."""
    runner, ppo, env, clips, batches = one_update
    groups = runner.alg.optimizer.param_groups
    assert [g["eps"] for g in groups] == [ppo["adam_eps"]]
    if ppo["schedule"] == "linear":  # the first of 2 planned updates ran at the full rate
        assert [g["lr"] for g in groups] == [ppo["learning_rate"]]
    else:
        assert 1e-5 <= groups[0]["lr"] <= 1e-2 and groups[0]["lr"] == runner.alg.learning_rate
    assert all(runner.alg.optimizer.state[p]["step"] == len(clips) for p in groups[0]["params"])
