"""policies.models / policies.resnet: shapes, shared heads, padded updates, augmentation, export."""

import math

import pytest
import torch
from rsl_rl.utils import split_and_pad_trajectories
from torch import nn

from augment import Crop
from policies.config import ModelConfig
from policies.envs.fake import FakeNavVecEnv
from policies.errors import ConfigError
from policies.models import DepthLSTMModel, DeterministicPolicy, ModelError, SharedCritic, export_policy, native_bf16
from policies.models.encoders import BasicBlock, NatureCNN, ResNetEncoder
from policies.models.sequences import EpisodeEnds, lstm_over_episodes

GROUPS = {"actor": ["depth", "state"], "critic": ["depth", "state"]}
SMALL = {"encoder_width": 8, "visual_features": 16, "state_features": 8, "rnn_hidden_dim": 16}


pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/policies/conftest.py


def make_model(preset="cpu", size=48, num_envs=3, image_augment=None, seed=0, **overrides):
    env = FakeNavVecEnv(num_envs, size, size, max_episode_length=5, seed=seed)
    kwargs = {**ModelConfig(preset=preset).model_kwargs(), **overrides}
    torch.manual_seed(seed)
    model = DepthLSTMModel(env.get_observations(), GROUPS, "actor", 2, image_augment=image_augment, **kwargs)
    return model, env


def count_encoder_frames(model):
    frames = []
    model.encoder.register_forward_hook(lambda module, args, out: frames.append(args[0].shape))
    return frames


@pytest.mark.parametrize("preset, hidden, layers", [("cpu", 256, 1), ("paper", 512, 2)], ids=["cpu", "paper"])
def test_presets_give_actions_values_and_lstm_state_of_the_documented_shapes(preset, hidden, layers):
    model, env = make_model(preset, size=40)
    critic = SharedCritic(model)
    obs = env.get_observations()
    with torch.no_grad():
        actions = model(obs, stochastic_output=True)
        values = critic(obs)
    assert actions.shape == (3, 2) and values.shape == (3, 1)
    h, c = model.get_hidden_state()
    assert h.shape == c.shape == (layers, 3, hidden)
    assert model.output_std.shape == (3, 2) and model.output_entropy.shape == (3,)


def test_paper_encoder_is_a_half_width_group_norm_resnet18():
    encoder = ResNetEncoder((1, 128, 128))
    blocks = [m for m in encoder.modules() if isinstance(m, BasicBlock)]
    assert len(blocks) == 8  # ResNet-18: 4 stages x 2 blocks
    assert [b.conv2.out_channels for b in blocks[1::2]] == [32, 64, 128, 256]
    assert not any(isinstance(m, nn.modules.batchnorm._BatchNorm) for m in encoder.modules())
    assert sum(isinstance(m, nn.GroupNorm) for m in encoder.modules()) > 16
    assert encoder(torch.rand(2, 1, 128, 128)).shape == (2, encoder.output_dim)
    assert encoder.output_dim == 2048  # DD-PPO compression: 512 channels x 2 x 2


def test_deterministic_output_is_the_gaussian_mean_and_samples_are_not():
    model, env = make_model(**SMALL)
    obs = env.get_observations()
    with torch.no_grad():
        sample = model(obs, stochastic_output=True)
        mean = model.output_mean.clone()
        model.reset()
        deterministic = model(obs)
    torch.testing.assert_close(deterministic, mean)
    assert not torch.allclose(sample, mean)
    assert torch.backends.mkldnn.enabled  # the CPU one-step LSTM switch is restored


def test_bf16_precision_runs_the_whole_network_in_bfloat16_with_fp32_outputs_state_and_gradients():
    exact, env = make_model(**SMALL)
    mixed, _ = make_model(**SMALL, precision="bf16")
    mixed.load_state_dict(exact.state_dict())
    seen = []
    for module in (mixed.encoder, mixed.visual_fc, mixed.state_fc, mixed.rnn.rnn, mixed.actor_head, mixed.critic_head):
        module.register_forward_hook(
            lambda module, args, out: seen.append((out[0] if isinstance(out, tuple) else out).dtype)
        )
    obs = env.get_observations()
    with torch.no_grad():
        a, b = exact(obs), mixed(obs)
        value = mixed.take_value(obs, None)
        critic_value = mixed.value(obs)
    assert seen == [torch.bfloat16] * 11  # the six modules in forward(), all but the actor head again in value()
    assert a.dtype == b.dtype == value.dtype == critic_value.dtype == torch.float32
    assert all(part.dtype == torch.float32 for part in mixed.get_hidden_state())
    torch.testing.assert_close(b, a, atol=2e-2, rtol=0.0)
    assert not torch.equal(a, b)  # it did compute in bfloat16
    # an update pass: fp32 master weights and gradients, close to the fp32 network's
    exact.reset(), mixed.reset()
    record = collect(exact, env, steps=6)
    batch = (torch.stack(record["obs"]), EpisodeEnds(torch.stack(record["dones"])), (record["h"][0], record["c"][0]))
    grads = [update_pass(model, *batch)[2] for model in (exact, mixed)]
    assert all(p.dtype == torch.float32 for p in mixed.parameters())
    errors = []  # each parameter's gradient error relative to the fp32 gradient's norm
    for g32, g16 in zip(*grads):
        assert g16.dtype == torch.float32
        errors.append(float((g16 - g32).norm()) / max(float(g32.norm()), 1e-6))
    # measured: 8-9% at the first convolution (its gradient comes through every bf16 layer), under 3% elsewhere
    assert max(errors) < 0.15 and sum(errors) / len(errors) < 0.03


def test_precision_auto_follows_the_hardware_and_bad_values_raise():
    model, env = make_model(**SMALL, precision="auto")
    seen = []
    model.encoder.register_forward_hook(lambda module, args, out: seen.append(out.dtype))
    with torch.no_grad():
        model(env.get_observations())
    assert seen == [torch.bfloat16 if native_bf16(torch.device("cpu")) else torch.float32]
    assert ModelConfig(preset="cpu").precision == "fp32"
    with pytest.raises(ConfigError, match="precision"):
        ModelConfig(preset="cpu", precision="fp16")
    with pytest.raises(ModelError, match="precision"):
        make_model(**SMALL, precision="half")


def test_action_noise_comes_from_the_seed():
    first, env = make_model(seed=3, **SMALL)
    second, _ = make_model(seed=3, **SMALL)
    third, _ = make_model(seed=3, **SMALL)
    third.reseed(4)
    obs = env.get_observations()
    with torch.no_grad():
        a, b, c = (m(obs, stochastic_output=True) for m in (first, second, third))
    assert torch.equal(a, b)
    assert not torch.equal(a, c)


def test_critic_has_no_parameters_and_reuses_the_actors_value_once():
    model, env = make_model(**SMALL)
    critic = SharedCritic(model)
    assert list(critic.parameters()) == [] and critic.state_dict() == {}
    obs = env.get_observations()
    with torch.no_grad():
        model(obs)
        cached = critic(obs)
        model.reset()
        fresh = critic(obs)  # no actor pass on this step: computed from the (zero) LSTM state
    torch.testing.assert_close(cached, fresh)
    assert model.get_hidden_state() is None  # the critic's own pass does not advance the LSTM


def test_critic_value_pass_leaves_the_lstm_state_alone():
    model, env = make_model(**SMALL)
    obs = env.get_observations()
    with torch.no_grad():
        model(obs)
        before = [t.clone() for t in model.get_hidden_state()]
        SharedCritic(model)(env.step(torch.zeros(3, 2))[0])
    for old, new in zip(before, model.get_hidden_state()):
        assert torch.equal(old, new)


def collect(model, env, steps):
    """Collection-mode pass over ``steps`` env steps, stored like rsl-rl's RolloutStorage."""
    obs, record = env.get_observations(), {"obs": [], "dones": [], "mean": [], "value": [], "h": [], "c": []}
    critic = SharedCritic(model)
    with torch.no_grad():
        for _ in range(steps):
            state = model.get_hidden_state() or (torch.zeros(1, 3, 16), torch.zeros(1, 3, 16))
            record["h"].append(state[0].clone()), record["c"].append(state[1].clone())
            model(obs, stochastic_output=True)
            record["mean"].append(model.output_mean), record["value"].append(critic(obs))
            record["obs"].append(obs)
            obs, _, dones, _ = env.step(torch.rand(3, 2) * 2 - 1)
            record["dones"].append(dones)
            model.reset(dones)
    return record


def test_padded_update_pass_reproduces_the_collection_outputs_encoding_only_valid_frames():
    model, env = make_model(**SMALL)  # episodes of 5 steps: trajectories split inside the rollout
    record = collect(model, env, steps=12)
    obs = torch.stack(record["obs"])
    dones = torch.stack(record["dones"]).unsqueeze(-1)
    padded, masks = split_and_pad_trajectories(obs, dones)
    # the LSTM state at each trajectory start, in the order of the padded trajectories
    starts = torch.zeros(12, 3, dtype=torch.bool)
    starts[0], starts[1:] = True, dones[:-1, :, 0]
    h = torch.stack(record["h"]).permute(2, 0, 1, 3)[starts.T].transpose(1, 0).contiguous()
    c = torch.stack(record["c"]).permute(2, 0, 1, 3)[starts.T].transpose(1, 0).contiguous()
    frames = count_encoder_frames(model)
    model(padded, masks=masks, hidden_state=(h, c), stochastic_output=True)
    means = model.output_mean
    values = SharedCritic(model)(padded, masks=masks, hidden_state=None)
    assert frames == [torch.Size([int(masks.sum()), 1, 48, 48])] and masks.sum() == 36 < masks.numel()
    torch.testing.assert_close(means, torch.stack(record["mean"]), atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(values, torch.stack(record["value"]), atol=1e-5, rtol=1e-4)
    (means.square().sum() + values.square().sum()).backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in model.encoder.parameters())


def padded_batch(record, dones):
    """rsl-rl's layout of a collected record: padded trajectories, masks and their start states."""
    padded, masks = split_and_pad_trajectories(torch.stack(record["obs"]), dones.unsqueeze(-1))
    starts = torch.zeros_like(dones)
    starts[0], starts[1:] = True, dones[:-1]
    h = torch.stack(record["h"]).permute(2, 0, 1, 3)[starts.T].transpose(1, 0).contiguous()
    c = torch.stack(record["c"]).permute(2, 0, 1, 3)[starts.T].transpose(1, 0).contiguous()
    return padded, masks, (h, c)


def update_pass(model, obs, masks, hidden):
    """(means, values, parameter gradients) of one update pass over a batch."""
    model.zero_grad()
    model(obs, masks=masks, hidden_state=hidden, stochastic_output=True)
    means = model.output_mean
    values = SharedCritic(model)(obs, masks=masks, hidden_state=None)
    (means.square().sum() + values.square().sum()).backward()
    return (
        means.detach(),
        values.detach(),
        [torch.zeros_like(p) if p.grad is None else p.grad.clone() for p in model.parameters()],
    )


@pytest.mark.parametrize("aux", ["", "inverse_dynamics,cpca,stop_box"])
def test_rollout_order_update_pass_equals_the_padded_one_and_reproduces_collection(aux):
    model, env = make_model(**SMALL, aux=aux)  # episodes of 5 steps: several ends inside the rollout
    record = collect(model, env, steps=12)
    dones = torch.stack(record["dones"])
    assert dones[:-1].any(dim=1).sum() >= 2  # at least three LSTM segments
    frames = count_encoder_frames(model)
    hidden = (record["h"][0], record["c"][0])
    means, values, grads = update_pass(model, torch.stack(record["obs"]), EpisodeEnds(dones), hidden)
    assert frames == [torch.Size([12 * 3, 1, 48, 48])]  # the stored frames, none padded
    torch.testing.assert_close(means, torch.stack(record["mean"]), atol=1e-5, rtol=1e-4)
    torch.testing.assert_close(values, torch.stack(record["value"]), atol=1e-5, rtol=1e-4)
    model.reseed(model.seed)  # the auxiliary tasks' negatives drawn again from the same state
    padded_means, padded_values, padded_grads = update_pass(model, *padded_batch(record, dones))
    torch.testing.assert_close(means, padded_means, atol=1e-6, rtol=1e-5)
    torch.testing.assert_close(values, padded_values, atol=1e-6, rtol=1e-5)
    for grad, padded_grad in zip(grads, padded_grads):
        torch.testing.assert_close(grad, padded_grad, atol=1e-6, rtol=1e-4)
    assert all(g.abs().sum() > 0 for g in grads[:2])  # the encoder learns


def test_lstm_over_episodes_resets_exactly_where_episodes_end():
    torch.manual_seed(0)
    lstm = nn.LSTM(3, 4)
    x = torch.randn(6, 2, 3)
    dones = torch.zeros(6, 2, dtype=torch.bool)
    dones[1, 0] = dones[3, 1] = dones[5, 0] = True  # the end at the last step changes nothing
    h0 = (torch.randn(1, 2, 4), torch.randn(1, 2, 4))
    out = lstm_over_episodes(lstm, x, EpisodeEnds(dones), h0)
    for env, pieces in ((0, [(0, 2), (2, 6)]), (1, [(0, 4), (4, 6)])):
        for index, (start, stop) in enumerate(pieces):
            state = (h0[0][:, env : env + 1], h0[1][:, env : env + 1]) if index == 0 else None
            expected, _ = lstm(x[start:stop, env : env + 1], state)
            torch.testing.assert_close(out[start:stop, env : env + 1], expected)
    with pytest.raises(ValueError, match="do not match"):
        lstm_over_episodes(lstm, x, EpisodeEnds(dones[:, :1]), h0)
    with pytest.raises(ValueError, match="bool"):
        EpisodeEnds(dones.float())


def test_critic_refuses_an_update_batch_the_actor_did_not_process():
    model, env = make_model(**SMALL)
    obs = torch.stack([env.get_observations()] * 2)
    with pytest.raises(ModelError, match="call the actor first"):
        SharedCritic(model)(obs, masks=torch.ones(2, 3, dtype=torch.bool))


def test_crop_augment_sizes_the_encoder_and_center_crops_only_in_evaluation():
    model, env = make_model(image_augment=Crop(), size=50, **SMALL)
    frames = count_encoder_frames(model)
    obs = env.get_observations()
    with torch.no_grad():
        with pytest.raises(ModelError, match=r"training frames are \(1, 50, 50\) but the encoder takes \(1, 46, 46\)"):
            model(obs)  # training frames come augmented from the rollout (policies.train.augmentation)
        cropped = obs.clone()
        cropped["depth"] = obs["depth"][..., 2:48, 2:48]
        model.reset()
        train = model(cropped)
        model.eval()
        model.reset()
        eval_a = model(obs)
        model.reset()
        eval_b = model(obs)
    assert frames[0] == (3, 1, 46, 46)  # 50 px - 8% = 46 px
    assert torch.equal(eval_a, eval_b)  # the center crop: deterministic
    torch.testing.assert_close(eval_a, train)  # = the centered 46 px window the training call got
    assert model.image_augment.training is False
    model.train()
    assert model.image_augment.training is True


@pytest.mark.filterwarnings("ignore::torch.jit.TracerWarning", "ignore:`torch.jit:DeprecationWarning")
@pytest.mark.parametrize("augmented", [False, True], ids=["plain", "crop"])
def test_exported_policy_matches_the_model_over_several_steps(tmp_path, augmented):
    model, env = make_model(image_augment=Crop() if augmented else None, rnn_num_layers=2, **SMALL)
    model.eval()
    traced = export_policy(model, tmp_path / "policy.pt")
    loaded = torch.jit.load(str(tmp_path / "policy.pt"))
    policy = DeterministicPolicy(model)
    hidden = policy.initial_hidden(3)
    assert hidden.shape == (2, 2, 3, 16)
    obs, traced_hidden = env.get_observations(), hidden
    with torch.no_grad():
        for _ in range(3):
            expected = model(obs)
            action, hidden = policy(obs["depth"], obs["state"], hidden)
            traced_action, traced_hidden = loaded(obs["depth"], obs["state"], traced_hidden)
            torch.testing.assert_close(action, expected)
            torch.testing.assert_close(traced_action, expected)
            obs = env.step(expected)[0]
    assert isinstance(traced, torch.jit.ScriptModule)
    if not augmented:
        torch.jit.script(policy)  # without an augment the wrapper is scriptable as well


def test_observation_layouts_the_model_cannot_read_raise_model_error():
    env = FakeNavVecEnv(2, 40, 40)
    obs = env.get_observations()
    with pytest.raises(ModelError, match="exactly one image group"):
        DepthLSTMModel(obs, {"actor": ["state"]}, "actor", 2, **SMALL)
    with pytest.raises(ModelError, match="valid encoders"):
        DepthLSTMModel(obs, GROUPS, "actor", 2, encoder="vgg", **SMALL)
    with pytest.raises(ModelError, match="at least 36x36"):
        DepthLSTMModel(FakeNavVecEnv(2, 24, 24).get_observations(), GROUPS, "actor", 2, encoder="nature_cnn")


def test_goal_proximity_feeds_exp_of_minus_distance_over_scale_and_is_off_by_default():
    from policies.models.actor_critic import GoalProximity

    state = torch.tensor([[0.0, 1.0, 0.0, 0.5, -0.5], [0.5, 0.0, 1.0, 0.0, 0.0]])
    out = GoalProximity(0.25)(state)
    assert torch.equal(out[:, :5], state)
    assert out[:, 5].tolist() == pytest.approx([1.0, math.exp(-2.0)])
    assert ModelConfig(preset="paper").goal_proximity == 0.0  # the paper's inputs
    plain, _ = make_model(goal_proximity=0.0, **SMALL)
    assert [k for k in plain.state_dict() if k.startswith("state_fc")] == ["state_fc.0.weight", "state_fc.0.bias"]
    model, env = make_model(goal_proximity=0.25, **SMALL)
    assert model.state_fc[1].in_features == model.state_dim + 1
    obs = env.get_observations()
    model.eval()
    policy = DeterministicPolicy(model)
    with torch.no_grad():
        expected = model(obs)
        got, _ = policy(obs["depth"], obs["state"], policy.initial_hidden(3))
        model.state_fc[1].weight[:, -1] = 0.0  # cut the feature's column
        model.reset()
        without = model(obs)
    assert not torch.allclose(without, expected)  # the feature reaches the actor
    with pytest.raises(ConfigError, match="goal_proximity"):
        ModelConfig(preset="cpu", goal_proximity=-1.0)


def test_nature_cnn_runs_channels_last_with_the_outputs_and_gradients_of_the_usual_layout():
    torch.manual_seed(0)
    fast = NatureCNN((1, 64, 64), 8)
    plain = NatureCNN((1, 64, 64), 8)
    plain.load_state_dict(fast.state_dict())
    plain.layers.to(memory_format=torch.contiguous_format)
    plain.forward = lambda x: plain.layers(x)  # the NCHW reference
    assert all(p.is_contiguous(memory_format=torch.channels_last) for p in fast.parameters() if p.dim() == 4)
    assert not all(p.is_contiguous() for p in fast.parameters() if p.dim() == 4)
    x = torch.rand(5, 1, 64, 64)
    out_fast, out_plain = fast(x), plain(x)
    torch.testing.assert_close(out_fast, out_plain, atol=1e-5, rtol=1e-5)
    out_fast.square().sum().backward(), out_plain.square().sum().backward()
    for a, b in zip(fast.parameters(), plain.parameters()):
        torch.testing.assert_close(a.grad, b.grad, atol=1e-4, rtol=1e-4)
    reloaded = NatureCNN((1, 64, 64), 8)
    reloaded.load_state_dict(plain.state_dict())  # an NCHW checkpoint keeps the channels-last weights
    assert reloaded.layers[0].weight.is_contiguous(memory_format=torch.channels_last)
    torch.testing.assert_close(reloaded(x), out_plain, atol=1e-5, rtol=1e-5)
