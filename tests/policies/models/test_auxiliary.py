"""policies.models.auxiliary: inverse dynamics and CPC|A, opt-in, trained through PPO's loss."""

import pytest
import torch

from policies.config import ModelConfig
from policies.errors import ConfigError
from policies.models import DepthLSTMModel, ModelError
from policies.models.auxiliary import ActionConditionedCPC, AuxiliaryLosses, InverseDynamics, attach, parse_aux

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py

T, N, H, F, A = 6, 3, 8, 5, 2


def batch(seed=0):
    g = torch.Generator().manual_seed(seed)
    belief = torch.randn(T, N, H, generator=g, requires_grad=True)
    visual = torch.randn(T, N, F, generator=g, requires_grad=True)
    state = torch.randn(T, N, 4 + A, generator=g)
    masks = torch.ones(T, N, dtype=torch.bool)
    masks[4:, 1] = False  # trajectory 1 ends after 4 steps (padding after)
    return belief, visual, state, masks


def test_task_names_are_checked():
    assert parse_aux("") == () and parse_aux("none") == ()
    assert parse_aux("cpca, inverse_dynamics") == ("cpca", "inverse_dynamics")
    with pytest.raises(ValueError, match="unknown auxiliary task 'cpc'"):
        parse_aux("cpc")
    with pytest.raises(ConfigError, match=r"ModelConfig\.aux"):
        ModelConfig(aux="inverse_dynamics,inverse_dynamics")
    assert ModelConfig(preset="cpu", aux=" cpca ,inverse_dynamics").aux == "cpca,inverse_dynamics"


def test_the_losses_are_finite_scalars_and_reach_belief_and_vision():
    belief, visual, state, masks = batch()
    losses = AuxiliaryLosses(("inverse_dynamics", "cpca"), H, F, A, coef=0.5)
    total = losses(belief, visual, state, masks, torch.Generator().manual_seed(1))
    assert total.shape == () and torch.isfinite(total)
    assert set(losses.last) == {"inverse_dynamics", "cpca"}
    assert total.item() == pytest.approx(0.5 * sum(losses.last.values()), rel=1e-6)
    total.backward()
    assert belief.grad.abs().sum() > 0 and visual.grad.abs().sum() > 0
    assert all(p.grad is not None for p in losses.parameters())


def test_no_pair_crosses_an_episode_end():
    belief, visual, state, masks = batch()
    head = InverseDynamics(H, F, A)
    loss = head(belief, visual, state[1:, ..., -A:], masks[:-1] & masks[1:])
    loss.backward()
    # trajectory 1's padded steps (4, 5) never enter: no gradient reaches them
    assert belief.grad[4:, 1].abs().sum() == 0 and visual.grad[4:, 1].abs().sum() == 0
    assert belief.grad[:3, 1].abs().sum() > 0
    cpc = ActionConditionedCPC(H, F, A, horizon=3)
    belief.grad = None
    cpc(belief, visual, state[1:, ..., -A:], masks, torch.Generator().manual_seed(0)).backward()
    assert belief.grad[4:, 1].abs().sum() == 0


def test_inverse_dynamics_learns_the_action_from_belief_and_next_frame():
    g = torch.Generator().manual_seed(0)
    belief, visual = torch.randn(T, 64, H, generator=g), torch.randn(T, 64, F, generator=g)
    actions = torch.tanh(visual[1:, :, :A] - belief[:-1, :, :A])  # a function of (h_t, v_{t+1})
    valid = torch.ones(T - 1, 64, dtype=torch.bool)
    head = InverseDynamics(H, F, A)
    optimizer = torch.optim.Adam(head.parameters(), lr=1e-2)
    first = None
    for _ in range(200):
        loss = head(belief, visual, actions, valid)
        first = loss.item() if first is None else first
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    assert loss.item() < 0.2 * first


def test_attach_adds_the_loss_to_what_flows_back_through_the_output():
    x = torch.ones(3, requires_grad=True)
    w = torch.tensor(2.0, requires_grad=True)
    y = attach(x * 1.0, (w - 5.0) ** 2)
    torch.testing.assert_close(y, x)
    (3.0 * y.sum()).backward()
    assert x.grad.tolist() == [3.0, 3.0, 3.0]
    assert w.grad.item() == pytest.approx(2 * (2.0 - 5.0))  # d/dw (w - 5)^2, weight 1


def _model(aux):
    from policies.envs.fake import FakeNavVecEnv

    env = FakeNavVecEnv(2, 40, 40, seed=0)
    groups = {"actor": ["depth", "state"], "critic": ["depth", "state"]}
    sizes = {
        "encoder": "nature_cnn",
        "encoder_width": 8,
        "visual_features": 16,
        "rnn_hidden_dim": 16,
        "rnn_num_layers": 1,
    }
    torch.manual_seed(0)  # the weights: the optimization tests below must not depend on the tests run before
    return DepthLSTMModel(env.get_observations(), groups, "actor", 2, aux=aux, **sizes), env


def test_off_by_default_and_trained_through_the_update_when_on():
    plain, env = _model("")
    assert plain.aux is None and not any("aux" in key for key in plain.state_dict())
    with pytest.raises(ModelError, match="unknown auxiliary task"):
        _model("nope")
    model, _ = _model("inverse_dynamics,cpca")
    obs = env.get_observations()
    padded = obs.unsqueeze(0).expand(4, 2).clone()  # [T=4, N=2] padded update batch
    masks = torch.ones(4, 2, dtype=torch.bool)
    hidden = tuple(torch.zeros(1, 2, 16) for _ in range(2))
    model(padded, masks=masks, hidden_state=hidden, stochastic_output=True)
    model.get_output_log_prob(torch.zeros(4, 2, 2)).sum().backward()  # a PPO-like loss through the mean
    assert all(p.grad is not None and torch.isfinite(p.grad).all() for p in model.aux.parameters())
    assert model.encoder.layers[0].weight.grad.abs().sum() > 0
    with torch.no_grad():  # rollout steps (no masks) compute no auxiliary loss
        model.reset()
        model(obs)
    assert model._aux_loss is None


def test_stop_box_pulls_the_mean_into_the_box_within_the_radius_and_out_of_it_beyond():
    distances = torch.tensor([0.1, 0.19, 0.25, 3.0, 0.6, 0.05])
    state = torch.zeros(6, 1, 4 + A)
    state[:, 0, 0] = distances
    masks = torch.tensor([True, True, True, True, True, False]).reshape(6, 1)  # the last step is padding
    means = torch.tensor([[0.3, -0.4], [1.0, 0.0], [0.5, 0.5], [2.0, 1.0], [0.05, -0.1], [9.0, 9.0]])
    means = means.reshape(6, 1, A).requires_grad_(True)
    losses = AuxiliaryLosses(("stop_box",), H, F, A, coef=0.5)
    total = losses(torch.zeros(6, 1, H), torch.zeros(6, 1, F), state, masks, action_means=means)
    near = (0.09 + 0.16 + 1.0) / 2  # the 2 valid steps within 0.2 m: sum of squares
    far = (0.2 - 0.1) ** 2 / 3  # of the 3 valid steps beyond, only (0.05, -0.1) is within the 0.2 margin
    assert losses.last["stop_box"] == pytest.approx((near + far) / 2, rel=1e-6)
    assert total.item() == pytest.approx(0.5 * losses.last["stop_box"], rel=1e-6)
    total.backward()
    grad = means.grad.reshape(6, A)
    torch.testing.assert_close(grad[:2], 0.5 * 0.5 * 2 * means.detach().reshape(6, A)[:2] / 2)  # toward (0, 0)
    assert grad[2:4].abs().sum() == 0 and grad[5].abs().sum() == 0  # out of the margin already; padding
    assert grad[4, 1] > 0 and grad[4, 0] == 0  # descent grows the larger |velocity| (-0.1 -> more negative)
    far_only = state.clone()
    far_only[:, 0, 0] = 5.0
    means.grad = None
    losses(torch.zeros(6, 1, H), torch.zeros(6, 1, F), far_only, masks, action_means=means).backward()
    assert means.grad.reshape(6, A)[:4].abs().sum() == 0  # all outside the margin
    with pytest.raises(ValueError, match="action means"):
        losses(torch.zeros(6, 1, H), torch.zeros(6, 1, F), state, masks)


def test_stop_box_works_on_the_paper_head_and_moves_the_deterministic_action_into_the_box():
    assert ModelConfig(preset="paper", aux="stop_box").aux == "stop_box"  # no stop head needed
    model, env = _model("stop_box")
    assert model.stop_head is None and model.aux.heads["stop_box"].radius == 0.2
    obs = env.get_observations()
    obs["state"][:, 0] = 0.1  # the goal sensor reads 0.1 m: inside the radius
    padded = obs.unsqueeze(0).expand(4, 2).clone()
    masks = torch.ones(4, 2, dtype=torch.bool)
    hidden = tuple(torch.zeros(1, 2, 16) for _ in range(2))
    with torch.no_grad():
        model.actor_head.bias.fill_(0.8)  # the mean starts outside the +-0.1 box
    optimizer = torch.optim.Adam(model.parameters(), lr=1e-2)
    for _ in range(300):  # 60 (the old count) ended at 0.12-0.14 from some initial weights
        optimizer.zero_grad()
        model(padded, masks=masks, hidden_state=hidden, stochastic_output=True)
        model.get_output_log_prob(torch.zeros(4, 2, 2)).sum().mul(0.0).backward()  # only the aux loss is nonzero
        optimizer.step()
    model.eval()
    model.reset()
    with torch.no_grad():
        action = model(obs)
    assert action.abs().max() < 0.1  # the mean, which the deterministic policy takes: a stop
