"""policies.Agent: a trained run acting in SI units, as the evaluation acts on the same episode; depth
resizing, clipping and normalization inside; the LSTM state and previous action kept per episode."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

import policies
from policies.agent import Agent, AgentError
from policies.config import ModelConfig, RunConfig
from policies.envs.scenes import nav_env_config, prepare_scenes, resolve_scenes
from policies.errors import UsageError
from policies.evaluate.episodes import PolicySpec, build_policy
from scenekit.robot import LOCOBOT
from tests.policies.tiny_runs import DEPTH_SIZE, train_tiny_run, write_room

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A tiny trained run (crop augment: the center crop happens inside the network)."""
    return train_tiny_run(tmp_path_factory.mktemp("agent"))


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    from policies.envs import NavEnv

    root = tmp_path_factory.mktemp("agent-env")
    scenes = prepare_scenes(resolve_scenes(str(write_room(root / "scenes")), "val", root / "data"), progress=False)
    nav = NavEnv(nav_env_config(scenes, "pointnav", DEPTH_SIZE, seed=0))
    yield nav
    nav.close()


def audible(policy):
    """Scale a DeterministicPolicy's actor head so its actions leave the stop box (a 2-update network is
    nearly silent: its head starts at gain 0.01); the same change on both sides of a comparison."""
    with torch.no_grad():
        policy.actor_head.weight.mul_(300.0)
        policy.actor_head.bias.copy_(torch.tensor([0.3, -0.2]))
    return policy


def audible_agent(run):
    agent = Agent.load(run)
    audible(agent.policy)
    return agent


def goal_of(state):
    return float(state[0]), math.atan2(float(state[2]), float(state[1]))


def test_agent_is_exported_lazily_from_policies():
    assert policies.Agent is Agent and "Agent" in policies.__all__


def test_the_agent_acts_in_si_units_as_the_evaluation_acts_on_the_same_episode(run, env):
    agent = Agent.load(run)
    assert agent.checkpoint.name == "model_0002.pt"  # no selected.json: the newest
    run_config = RunConfig.from_yaml(run / "config.yaml")
    spec = PolicySpec(
        "checkpoint",
        checkpoint=str(agent.checkpoint),
        model=dataclasses.asdict(run_config.train.model),
        augment=run_config.augment,
        depth_size=DEPTH_SIZE,
    )
    evaluation = build_policy(spec)
    audible(evaluation.policy)
    audible(agent.policy)
    evaluation.begin(0)
    agent.reset()
    obs, _ = env.reset(seed=3)
    speeds = np.array([LOCOBOT.max_linear_speed, LOCOBOT.max_angular_speed])
    moving = 0
    for _ in range(12):
        action = evaluation.act(obs)  # the policy's units; the env clips to [-1, 1]
        velocity = agent.act(obs["depth"][0] * 10.0, goal_of(obs["state"]))  # meters in, m/s and rad/s out
        clipped = np.clip(action, -1, 1)
        stop = bool((np.abs(clipped) < 0.1).all())
        assert agent.last_action == pytest.approx(tuple(clipped), abs=1e-5)
        assert velocity == pytest.approx((0.0, 0.0) if stop else tuple(clipped * speeds), abs=1e-5)
        assert agent.stopped == stop
        moving += not agent.stopped
        obs, _, terminated, truncated, _ = env.step(action)  # the env's state then holds this action as previous
        if terminated or truncated:
            break
    assert moving > 0


def test_depth_of_another_size_is_area_resized_and_out_of_range_values_are_clipped(run):
    agent = Agent.load(run)
    audible(agent.policy)
    rng = np.random.default_rng(0)
    native = rng.uniform(0.3, 9.0, (DEPTH_SIZE, DEPTH_SIZE)).astype(np.float32)
    goal = (2.0, 0.4)

    def first_action(depth):
        agent.reset()
        agent.act(depth, goal)
        return agent.last_action

    reference = first_action(native)
    assert first_action(np.repeat(np.repeat(native, 3, axis=0), 3, axis=1)) == pytest.approx(reference, abs=1e-6)
    far = native.copy()
    far[:5] = 10.0
    beyond = native.copy()
    beyond[:5] = 25.0
    beyond[0, :3] = (np.nan, np.inf, -np.inf)  # no return reads as far (-inf too)
    beyond[1, 0] = np.inf
    assert first_action(beyond) == pytest.approx(first_action(far), abs=1e-6)
    near = native.copy()
    near[:5] = 0.0
    negative = native.copy()
    negative[:5] = -3.0  # clipped to the camera's 0 m
    assert first_action(negative) == pytest.approx(first_action(near), abs=1e-6)
    assert first_action(far) != pytest.approx(first_action(near), abs=1e-9)  # the depth reaches the network


def test_reset_restarts_the_lstm_and_the_previous_action(run):
    agent = audible_agent(run)
    depth, goal = np.full((DEPTH_SIZE, DEPTH_SIZE), 3.0, np.float32), (1.5, -0.3)
    first = agent.act(depth, goal)
    second = agent.act(depth, goal)  # same observation, another LSTM state and previous action
    assert second != pytest.approx(first, abs=1e-9)
    agent.reset()
    assert agent.act(depth, goal) == pytest.approx(first, abs=1e-7)


def test_a_learned_stop_returns_zero_velocities_and_sets_stopped():
    from tensordict import TensorDict

    from policies.models import DepthLSTMModel

    obs = TensorDict({"depth": torch.zeros(1, 1, 40, 40), "state": torch.zeros(1, 5)}, batch_size=[1])
    kwargs = ModelConfig(preset="cpu", encoder_width=8, visual_features=16, rnn_hidden_dim=16, stop_prob=0.3)
    groups = {"actor": ["depth", "state"], "critic": ["depth", "state"]}
    model = DepthLSTMModel(obs, groups, "actor", 2, **kwargs.model_kwargs())
    torch.nn.init.constant_(model.stop_head.bias, 30.0)  # p(stop) ~ 1 everywhere
    torch.nn.init.constant_(model.actor_head.bias, 0.7)  # the velocities alone would drive on
    agent = Agent(model.eval(), 40)
    assert agent.act(np.full((40, 40), 2.0, np.float32), (3.0, 0.0)) == (0.0, 0.0)
    assert agent.stopped
    torch.nn.init.constant_(model.stop_head.bias, -30.0)
    agent = Agent(model.eval(), 40)
    linear, angular = agent.act(np.full((40, 40), 2.0, np.float32), (3.0, 0.0))
    assert (
        not agent.stopped
        and linear == pytest.approx(0.35, abs=0.02)
        and angular == pytest.approx(0.7 * math.pi / 2, abs=0.05)
    )


@pytest.mark.parametrize(
    "depth, goal, message",
    [
        (np.zeros((2, 40, 40)), (1.0, 0.0), r"\(H, W\) array of meters, got shape \(2, 40, 40\)"),
        (np.zeros((40, 40)), (math.nan, 0.0), "finite distance >= 0"),
        (np.zeros((40, 40)), (-1.0, 0.0), "finite distance >= 0"),
        (np.zeros((40, 40)), 2.0, r"\(distance_m, heading_rad\)"),
    ],
)
def test_bad_observations_are_refused_naming_the_argument(run, depth, goal, message):
    with pytest.raises(AgentError, match=message):
        Agent.load(run).act(depth, goal)


def test_loading_needs_a_run_folder_or_one_of_its_checkpoints(run, tmp_path):
    assert Agent.load(run / "checkpoints" / "model_0001.pt").checkpoint.name == "model_0001.pt"
    assert Agent.load(run, checkpoint="model_0001").checkpoint.name == "model_0001.pt"
    with pytest.raises(UsageError, match="no such run folder or checkpoint file"):
        Agent.load(tmp_path / "missing")
    with pytest.raises(UsageError, match="not a training run folder"):
        Agent.load(tmp_path)
    with pytest.raises(UsageError, match="valid are auto, latest, selected"):
        Agent.load(run, checkpoint="model_0099")
