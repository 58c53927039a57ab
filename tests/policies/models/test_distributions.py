"""policies.models.distributions: the learned stop action (stop / velocity mixture) and its use in the model."""

import math

import pytest
import torch
from torch.distributions import Normal

from policies.config import ModelConfig
from policies.envs.fake import FakeNavVecEnv
from policies.errors import ConfigError
from policies.models import DepthLSTMModel, DeterministicPolicy, ModelError
from policies.models.distributions import GaussianStopDistribution, deterministic_stop_action, stop_logit_bias
from policies.train.diagnostics import rollout_diagnostics

GROUPS = {"actor": ["depth", "state"], "critic": ["depth", "state"]}
SMALL = {"encoder_width": 8, "visual_features": 16, "state_features": 8, "rnn_hidden_dim": 16}

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py


def mixture(mean, std, p):
    dist = GaussianStopDistribution(mean.shape[-1], init_std=1.0)
    with torch.no_grad():
        dist.log_std_param.copy_(torch.log(torch.as_tensor(std, dtype=torch.float32)))
    logit = torch.logit(torch.as_tensor(p, dtype=torch.float32)).reshape(*mean.shape[:-1], 1)
    dist.update(mean, logit)
    return dist


def test_log_prob_is_log_p_for_the_stop_and_log_1_minus_p_plus_the_gaussian_for_velocities():
    mean = torch.tensor([[0.3, -0.2], [1.5, 0.4]])
    dist = mixture(mean, [0.5, 0.8], [0.2, 0.7])
    actions = torch.tensor([[0.0, 0.0], [0.05, 0.0]])  # a stop; a velocity draw inside the box (not a stop)
    log_prob = dist.log_prob(actions)
    gaussian = Normal(mean[1], torch.tensor([0.5, 0.8])).log_prob(actions[1]).sum()
    assert log_prob[0].item() == pytest.approx(math.log(0.2), rel=1e-5)
    assert log_prob[1].item() == pytest.approx(math.log(0.3) + gaussian.item(), rel=1e-5)
    assert dist.is_stop(actions).tolist() == [True, False]


def test_entropy_kl_and_params_are_the_mixtures():
    mean = torch.tensor([[0.3, -0.2]])
    old, new = mixture(mean, [0.5, 0.8], [0.2]), mixture(mean + 0.1, [0.6, 0.8], [0.4])
    gaussian_entropy = Normal(mean, torch.tensor([0.5, 0.8])).entropy().sum()
    bernoulli_entropy = -(0.2 * math.log(0.2) + 0.8 * math.log(0.8))
    assert old.entropy.item() == pytest.approx(bernoulli_entropy + 0.8 * gaussian_entropy.item(), rel=1e-5)
    mean_p, std_p, stop_p = old.params
    assert stop_p.shape == (1, 1) and stop_p.item() == pytest.approx(0.2, rel=1e-5)
    assert old.kl_divergence(old.params, old.params).item() == pytest.approx(0.0, abs=1e-6)
    gaussian_kl = torch.distributions.kl_divergence(Normal(mean, std_p), Normal(mean + 0.1, new.params[1])).sum()
    bernoulli_kl = 0.2 * math.log(0.2 / 0.4) + 0.8 * math.log(0.8 / 0.6)
    expected = bernoulli_kl + 0.8 * gaussian_kl.item()
    assert old.kl_divergence(old.params, new.params).item() == pytest.approx(expected, rel=1e-4)


def test_sampling_stops_with_probability_p_and_otherwise_draws_the_gaussian():
    n = 20000
    mean = torch.full((n, 2), 0.5)
    dist = mixture(mean, [0.3, 0.3], [0.25] * n)
    g = torch.Generator().manual_seed(0)
    samples = dist.sample_with(torch.randn(n, 2, generator=g), torch.rand(n, 1, generator=g))
    stops = dist.is_stop(samples)
    assert stops.float().mean().item() == pytest.approx(0.25, abs=0.015)
    moving = samples[~stops]
    assert moving.mean(0).tolist() == pytest.approx([0.5, 0.5], abs=0.02)
    assert moving.std(0).tolist() == pytest.approx([0.3, 0.3], abs=0.02)


def test_deterministic_action_is_zero_where_the_stop_is_likelier_than_not():
    mean = torch.tensor([[0.7, 0.2], [0.7, 0.2]])
    out = deterministic_stop_action(mean, torch.tensor([[0.3], [-0.3]]))
    assert out.tolist() == [[0.0, 0.0], [pytest.approx(0.7), pytest.approx(0.2)]]
    assert stop_logit_bias(0.01) == pytest.approx(math.log(0.01 / 0.99))


def make_model(stop_prob, seed=0):
    env = FakeNavVecEnv(4, 40, 40, max_episode_length=5, seed=seed)
    config = ModelConfig(preset="cpu", stop_prob=stop_prob, aux="stop" if stop_prob > 0 else "")
    kwargs = {**config.model_kwargs(), **SMALL}
    torch.manual_seed(seed)
    return DepthLSTMModel(env.get_observations(), GROUPS, "actor", 2, **kwargs), env


def test_stop_head_is_off_by_default_in_both_presets_and_validated():
    for preset in ("paper", "cpu"):  # the paper's head and inputs (the learned stop is opt-in)
        config = ModelConfig(preset=preset)
        assert (config.stop_prob, config.aux, config.goal_proximity) == (0.0, "", 0.0)
    model, _ = make_model(0.0)
    assert model.stop_head is None and not isinstance(model.distribution, GaussianStopDistribution)
    with pytest.raises(ConfigError, match="stop_prob"):
        ModelConfig(preset="cpu", stop_prob=1.0)
    env = FakeNavVecEnv(2, 40, 40, max_episode_length=5)
    with pytest.raises(ModelError, match="stop_prob"):
        DepthLSTMModel(env.get_observations(), GROUPS, "actor", 2, encoder="nature_cnn", stop_prob=-0.1)


def test_model_stops_at_its_initial_probability_and_the_stop_logit_learns_from_the_log_prob():
    model, env = make_model(0.2)
    obs = env.get_observations()
    stops = []
    with torch.no_grad():
        for _ in range(250):
            stops.append(GaussianStopDistribution.is_stop(model(obs, stochastic_output=True)))
    assert torch.stack(stops).float().mean().item() == pytest.approx(0.2, abs=0.04)
    assert model.output_distribution_params[2].shape == (4, 1)

    model.reset()
    actions = model(obs, stochastic_output=True).detach()
    actions[0] = 0.0  # make env 0's action a stop
    model.reset()
    model(obs, stochastic_output=True)
    model.get_output_log_prob(actions)[0].backward()  # raising a stop's log-prob raises the stop logit
    p = model.output_distribution_params[2][0].item()
    scale = model.stop_head.scale  # logit = scale x (W h + b)
    assert model.stop_head.bias.grad.item() == pytest.approx(scale * (1 - p), rel=1e-4)  # d log sigmoid / d bias


def test_deterministic_model_and_export_stop_where_the_stop_head_says_so():
    model, env = make_model(0.01)
    obs = env.get_observations()
    model.eval()
    policy = DeterministicPolicy(model)
    hidden = policy.initial_hidden(4)
    with torch.no_grad():
        moving = model(obs)
        assert not GaussianStopDistribution.is_stop(moving).any()
        model.stop_head.bias.fill_(5.0)  # p ~ 0.99 everywhere
        model.reset()
        assert GaussianStopDistribution.is_stop(model(obs)).all()
        assert not GaussianStopDistribution.is_stop(policy(obs["depth"], obs["state"], hidden)[0]).any()
        exported = DeterministicPolicy(model)(obs["depth"], obs["state"], hidden)[0]
    assert GaussianStopDistribution.is_stop(exported).all()


def test_diagnostics_count_the_learned_stop():
    class Storage:
        distribution_params = (
            torch.full((2, 1, 2), 3.0),  # far outside the box: the Gaussian alone never stops
            torch.full((2, 1, 2), 0.1),
            torch.tensor([[[0.3]], [[0.6]]]),
        )
        observations = {"state": torch.tensor([[[0.1, 1, 0, 0, 0]], [[0.1, 1, 0, 0, 0]]])}
        returns = values = torch.zeros(2, 1, 1)

    out = rollout_diagnostics(Storage())
    assert out["p_stop"] == pytest.approx(0.45, abs=1e-5)
    assert out["mean_stops_near_goal"] == pytest.approx(0.5)


def test_stop_supervision_is_a_class_balanced_cross_entropy_on_the_goal_sensor():
    from policies.models.auxiliary import STOP_RADIUS, AuxiliaryLosses

    aux = AuxiliaryLosses(("stop",), belief_dim=4, visual_dim=3, coef=1.0)
    distances = torch.tensor([0.1, 1.0, 2.0, 3.0, 0.5])  # one step within the 0.2 m radius
    state = torch.zeros(5, 1, 5)
    state[:, 0, 0] = distances
    masks = torch.tensor([True, True, True, True, False]).reshape(5, 1)
    logits = torch.zeros(5, 1, 1, requires_grad=True)
    loss = aux(torch.zeros(5, 1, 4), torch.zeros(5, 1, 3), state, masks, stop_logits=logits)
    assert STOP_RADIUS == 0.2 and loss.item() == pytest.approx(math.log(2.0), rel=1e-6)
    loss.backward()
    grad = logits.grad.flatten()
    assert grad[0] < 0 < grad[1]  # raise the stop logit near the goal, lower it away from it
    assert grad[0].item() == pytest.approx(-0.25) and grad[1].item() == pytest.approx(0.25 / 3)  # balanced
    assert grad[4] == 0  # padding
    with pytest.raises(ValueError, match="stop head"):
        aux(torch.zeros(5, 1, 4), torch.zeros(5, 1, 3), state, masks)


def test_the_stop_task_needs_a_stop_head():
    with pytest.raises(ConfigError, match="stop head"):
        ModelConfig(preset="paper", aux="stop")
    assert ModelConfig(preset="cpu", aux="stop", stop_prob=0.05).aux == "stop"


def test_the_stop_supervision_radius_is_a_setting():
    from policies.models.auxiliary import AuxiliaryLosses

    state = torch.zeros(2, 1, 5)
    state[:, 0, 0] = torch.tensor([0.05, 0.15])
    masks = torch.ones(2, 1, dtype=torch.bool)
    for radius, near in ((0.2, [True, True]), (0.1, [True, False])):
        logits = torch.zeros(2, 1, 1, requires_grad=True)
        AuxiliaryLosses(("stop",), 4, 3, coef=1.0, stop_radius=radius)(
            torch.zeros(2, 1, 4), torch.zeros(2, 1, 3), state, masks, stop_logits=logits
        ).backward()
        assert (logits.grad.flatten() < 0).tolist() == near  # raise the logit only within the radius
    model, _ = make_model(0.05)
    assert model.aux.heads["stop"].radius == 0.2  # the paper's success radius by default
    assert (
        ModelConfig(preset="cpu", stop_prob=0.05, aux="stop", aux_stop_radius=0.1).model_kwargs()["aux_stop_radius"]
        == 0.1
    )
    with pytest.raises(ConfigError, match="aux_stop_radius"):
        ModelConfig(preset="cpu", aux_stop_radius=0.0)


def test_scaled_log_std_starts_at_init_std_and_adam_moves_it_scale_times_faster():
    from rsl_rl.modules.distribution import GaussianDistribution

    from policies.models.distributions import ScaledLogStdGaussian

    mean = torch.zeros(4, 2)
    moved = []
    plain = GaussianDistribution(2, init_std=0.5, std_type="log")
    for dist in (plain, ScaledLogStdGaussian(2, init_std=0.5, scale=10)):
        dist.update(mean)
        torch.testing.assert_close(dist.std, torch.full((4, 2), 0.5))
        optimizer = torch.optim.Adam(dist.parameters(), lr=1e-3)
        dist.entropy.sum().neg().backward()  # a consistent push: raise the entropy, i.e. the std
        optimizer.step()
        dist.update(mean)
        moved.append(float(dist.std.log().mean() - math.log(0.5)))
    assert moved[0] == pytest.approx(1e-3, rel=1e-3) and moved[1] == pytest.approx(1e-2, rel=1e-3)
    with pytest.raises(ValueError, match="scale must be > 0"):
        ScaledLogStdGaussian(2, scale=0.0)


def tiny_cpu_model(**settings) -> DepthLSTMModel:
    """A small cpu-preset actor built from ``ModelConfig(preset="cpu", **settings)`` on fake observations."""
    cfg = ModelConfig(preset="cpu", encoder_width=8, visual_features=16, rnn_hidden_dim=16, **settings)
    env = FakeNavVecEnv(2, 40, 40, seed=0)
    groups = {"actor": ["depth", "state"], "critic": ["depth", "state"]}
    return DepthLSTMModel(env.get_observations(), groups, "actor", 2, **cfg.model_kwargs())


def test_log_std_scale_is_validated_and_reaches_the_model():
    from policies.models.distributions import ScaledLogStdGaussian

    with pytest.raises(ConfigError, match="log_std_scale"):
        ModelConfig(preset="cpu", log_std_scale=0.0)
    with pytest.raises(ConfigError, match="log_std_scale"):
        ModelConfig(preset="cpu", log_std_scale=10.0, stop_prob=0.01)
    model = tiny_cpu_model(log_std_scale=10.0)
    assert isinstance(model.distribution, ScaledLogStdGaussian) and model.distribution.scale == 10.0
    assert (ModelConfig(preset="cpu").log_std_scale, ModelConfig(preset="paper").log_std_scale) == (10.0, 1.0)
    assert ModelConfig(preset="cpu", stop_prob=0.01).log_std_scale == 1.0  # a stop head keeps rsl-rl's


def test_min_std_is_the_std_floor_and_below_it_the_std_gets_no_gradient():
    from policies.models.distributions import ScaledLogStdGaussian

    mean = torch.zeros(3, 2)
    dist = ScaledLogStdGaussian(2, init_std=1.0, scale=10, min_std=0.2)
    with torch.no_grad():
        dist.log_std_param.copy_(torch.tensor([math.log(0.1), math.log(0.5)]) / 10)  # one below the floor
    dist.update(mean)
    torch.testing.assert_close(dist.std[0], torch.tensor([0.2, 0.5]))
    dist.entropy.sum().backward()
    grad = dist.log_std_param.grad
    assert grad[0] == 0 and grad[1] != 0
    floorless = ScaledLogStdGaussian(2, init_std=1.0, scale=10)
    with torch.no_grad():
        floorless.log_std_param.fill_(math.log(0.1) / 10)
    floorless.update(mean)
    torch.testing.assert_close(floorless.std, torch.full((3, 2), 0.1))  # 0: rsl-rl's range only
    with pytest.raises(ValueError, match=r"min_std must be in \[0, init_std 0.5\), got 0.5"):
        ScaledLogStdGaussian(2, init_std=0.5, min_std=0.5)


def test_min_std_is_validated_and_reaches_the_model():
    from policies.models.distributions import ScaledLogStdGaussian

    for bad, why in ((1.0, r"in \[0, 1\)"), (-0.1, r"in \[0, 1\)")):
        with pytest.raises(ConfigError, match=f"min_std: expected a number {why}"):
            ModelConfig(preset="cpu", min_std=bad)
    with pytest.raises(ConfigError, match="min_std: expected 0 with a stop head"):
        ModelConfig(preset="cpu", min_std=0.2, stop_prob=0.01)
    model = tiny_cpu_model(min_std=0.2, log_std_scale=1.0)
    assert isinstance(model.distribution, ScaledLogStdGaussian) and model.distribution.scale == 1.0
    assert model.distribution.log_std_range[0] == pytest.approx(math.log(0.2))
    assert (ModelConfig(preset="cpu").min_std, ModelConfig(preset="paper").min_std) == (0.2, 0.0)
    assert ModelConfig(preset="cpu", stop_prob=0.01).min_std == 0.0  # a stop head keeps rsl-rl's
