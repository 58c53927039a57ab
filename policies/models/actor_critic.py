"""The depth + state recurrent actor-critic network, in the shape rsl-rl 5.5.1's PPO expects.

Network (the paper's "Network Architecture and Training")::

    depth [B, 1, H, W] -> image augment (training only) -> encoder -> Linear, ReLU ----\\
    state [B, 5] -> Linear, ReLU -------------------------------------------------------+-> LSTM
    LSTM -> actor head (Gaussian mean, learned state-independent std) and critic head (value)
         -> stop head (logit of a learned stop action; only with ``stop_prob > 0``, beyond the paper)

Encoders (:mod:`policies.models.encoders`): ``"resnet18"`` (paper: DD-PPO half-width ResNet-18 with GroupNorm)
and ``"nature_cnn"`` (3 convolutions 32-64-64, kernels 8/4/3, strides 4/2/1, for CPU training).

One network, two heads, and how rsl-rl sees it
----------------------------------------------
rsl-rl's PPO holds an ``actor`` and a ``critic`` model, builds its optimizer from the parameters of
both, clips gradients per model, and calls the actor then the critic on the same observations in
collection (``PPO.act``) and in the update. Its ``share_cnn_encoders`` option hands the actor's CNN
to the critic, so the optimizer holds those weights twice (Adam steps them twice), clipping is
applied per model, and the encoder still runs twice per step. Here instead:

- :class:`DepthLSTMModel` (the rsl-rl "actor") is the whole network: encoder, LSTM and both heads.
  Every forward pass computes the shared latent once and both heads on it, returns the action and
  keeps the value, with the observations (and masks) it came from, for the next critic call.
- :class:`SharedCritic` (the rsl-rl "critic") has no parameters and no state: it returns the value
  the actor just computed for the *same* observation object (and masks), and consumes it. Called on
  other observations (the bootstrap value in ``PPO.compute_returns``), it evaluates the value head
  from the actor's current hidden state without advancing it.

So the optimizer holds each parameter once (the critic contributes none), clipping (max grad norm)
covers the whole network, the encoder runs once per collection step and once per minibatch, the
value loss trains the shared encoder and LSTM, checkpoints hold the network once, and distributed
gradient averaging sees each gradient once. :class:`policies.train.ppo.SharedEncoderPPO` builds the
pair; the critic stores no hidden state, so rsl-rl's storage keeps the LSTM state once.

Update minibatches (rsl-rl's recurrent generator) arrive padded, observations ``[T, N, ...]`` with
masks ``[T, N]``; only the valid frames are augmented and encoded, then scattered back for the LSTM.

Randomness: the action noise comes from one ``torch.Generator`` seeded with ``seed`` (one per
device). Image augmentation is drawn once per collected frame, outside the network
(:mod:`policies.train.augmentation`), so PPO's ratio compares old and new policy on the same
image; the network applies the augment's evaluation transform (center crop) under ``model.eval()``,
where ``forward(..., stochastic_output=False)`` returns the Gaussian mean.

Export: :mod:`policies.models.export`.
"""

from __future__ import annotations

import contextlib
from typing import Iterator, Protocol, Sequence

import torch
from rsl_rl.modules import RNN, HiddenState
from rsl_rl.modules.distribution import GaussianDistribution
from rsl_rl.utils import unpad_trajectories
from tensordict import TensorDict
from torch import nn

from policies.config import ACTION_MEANS, PRECISIONS
from policies.models.auxiliary import AuxiliaryLosses, attach, parse_aux
from policies.models.distributions import (
    GaussianStopDistribution,
    ScaledLogStdGaussian,
    deterministic_stop_action,
    stop_logit_bias,
)
from policies.models.encoders import ModelError, build_encoder
from policies.models.sequences import EpisodeEnds, lstm_over_episodes, pad_episodes
from scenekit.seeding import derive_seed


class ImageAugment(Protocol):
    """An image augmentation as :mod:`augment` provides (``augment.parse_stack(spec).image``).

    ``op(x, generator=g)`` maps ``[B, C, H, W]`` float frames to ``[B, C, H', W']`` with
    ``(C, H', W') = op.output_shape((C, H, W))`` in both modes; ``train(mode)`` / ``eval()`` switch
    between random (training) and deterministic (evaluation, e.g. center crop) behaviour.
    """

    def __call__(self, x: torch.Tensor, *, generator: torch.Generator | None = None) -> torch.Tensor: ...

    def train(self, mode: bool = True) -> object: ...

    def eval(self) -> object: ...

    def output_shape(self, input_shape: Sequence[int]) -> tuple[int, ...]: ...


class DepthLSTMModel(nn.Module):
    """Recurrent actor-critic on depth + state observations (the rsl-rl "actor"; see module docstring).

    Parameters
    ----------
    obs : TensorDict of one batch of observations, used for shapes: exactly one image group
        ``[B, C, H, W]`` (depth, float in [0, 1]) and any number of flat groups ``[B, D]``.
    obs_groups : rsl-rl observation sets, e.g. ``{"actor": ["depth", "state"], "critic": [...]}``.
    obs_set : the set this model reads ("actor").
    output_dim : action dimension (2: linear, angular, in [-1, 1]).
    encoder : one of :data:`ENCODERS`.
    encoder_width : first-stage channels (ResNet base planes / first CNN layer), >= 2.
    visual_features : size of the visual embedding fed to the LSTM.
    state_features : size of the embedding of the flat observations.
    rnn_hidden_dim, rnn_num_layers : LSTM size.
    init_std : initial action standard deviation (> 0), learned in log space.
    log_std_scale : the log std is this times its parameter (> 0; 1: rsl-rl's Gaussian, the paper's):
        Adam then moves it that many times faster (:class:`policies.models.distributions.ScaledLogStdGaussian`).
    min_std : the std's floor in [0, 1) (0: rsl-rl's clamp at 1e-6, the paper's head), ``ScaledLogStdGaussian``'s.
    action_mean : "linear" (the head's output is the mean) or "tanh" (the mean stays in [-1, 1]).
    stop_prob : 0 (the paper's: the Gaussian's stop box is the only way to stop) or the initial
        probability, in (0, 1), of a learned stop action (:class:`policies.models.distributions.
        GaussianStopDistribution`: a stop logit head; the stop reaches the env as zero velocities).
    goal_proximity : 0 (the paper's inputs) or a length scale in m: the state embedding also reads
        ``exp(-d / goal_proximity)`` of the goal distance ``d`` (the first state entry), a bounded
        rescaling of the same input that is steep where the stop decision is (:class:`GoalProximity`).
    aux : auxiliary tasks, comma-separated names of :data:`policies.models.auxiliary.AUX_TASKS`
        ("" for none, the paper's); trained on PPO's update batches with weight ``aux_coef`` each;
        ``aux_stop_radius`` (m) is where the "stop" and "stop_box" tasks' target switches.
    seed : seed of the generator for the action noise.
    image_augment : sizes the encoder (its ``output_shape``) and, under ``model.eval()``, transforms the
        frames deterministically (e.g. the center crop). In training mode the frames must already be
        augmented (drawn at collection, :mod:`policies.train.augmentation`). None: identity.
    """

    is_recurrent: bool = True

    def __init__(
        self,
        obs: TensorDict,
        obs_groups: dict[str, list[str]],
        obs_set: str,
        output_dim: int,
        encoder: str = "resnet18",
        encoder_width: int = 32,
        visual_features: int = 512,
        state_features: int = 64,
        rnn_hidden_dim: int = 512,
        rnn_num_layers: int = 2,
        init_std: float = 1.0,
        action_mean: str = "linear",
        log_std_scale: float = 1.0,
        min_std: float = 0.0,
        stop_prob: float = 0.0,
        goal_proximity: float = 0.0,
        aux: str = "",
        aux_coef: float = 0.1,
        aux_stop_radius: float = 0.2,
        seed: int = 0,
        image_augment: ImageAugment | None = None,
        precision: str = "fp32",
    ) -> None:
        super().__init__()
        if action_mean not in ACTION_MEANS:
            raise ModelError(f"unknown action_mean {action_mean!r}; valid: {list(ACTION_MEANS)}")
        self.action_mean = action_mean
        if precision not in PRECISIONS:
            raise ModelError(f"unknown precision {precision!r}; valid: {list(PRECISIONS)}")
        self.precision = precision
        self._bf16_on: dict[str, bool] = {}  # device type -> encoder runs in bfloat16
        if obs_set not in obs_groups:
            raise ModelError(f"observation set {obs_set!r} not in obs_groups; sets: {sorted(obs_groups)}")
        groups = obs_groups[obs_set]
        image_groups = [g for g in groups if obs[g].dim() == 4]
        self.state_groups = [g for g in groups if obs[g].dim() == 2]
        if len(image_groups) != 1 or len(image_groups) + len(self.state_groups) != len(groups):
            shapes = {g: tuple(obs[g].shape) for g in groups}
            raise ModelError(
                f"expected exactly one image group [B, C, H, W] and flat groups [B, D] in set {obs_set!r}, got {shapes}"
            )
        self.image_group = image_groups[0]
        self.depth_shape = tuple(int(n) for n in obs[self.image_group].shape[1:])
        self.state_dim = sum(int(obs[g].shape[1]) for g in self.state_groups)
        self.image_augment = image_augment
        encoder_shape = self.depth_shape
        if image_augment is not None:
            encoder_shape = tuple(image_augment.output_shape(self.depth_shape))

        self.encoder_shape = tuple(int(n) for n in encoder_shape)
        self.encoder = build_encoder(encoder, encoder_shape, encoder_width)
        self.visual_fc = nn.Sequential(nn.Linear(self.encoder.output_dim, visual_features), nn.ReLU(inplace=True))
        if not goal_proximity >= 0:
            raise ModelError(f"goal_proximity must be >= 0 (m), got {goal_proximity}")
        state_layers: list[nn.Module] = [nn.Linear(self.state_dim, state_features), nn.ReLU(inplace=True)]
        if goal_proximity > 0:  # keys state_fc.1.* then; without it the paper's state_fc.0.*
            state_layers = [
                GoalProximity(goal_proximity),
                nn.Linear(self.state_dim + 1, state_features),
                state_layers[1],
            ]
        self.state_fc = nn.Sequential(*state_layers)
        self.rnn = RNN(visual_features + state_features, rnn_hidden_dim, rnn_num_layers, "lstm")
        self.actor_head = nn.Linear(rnn_hidden_dim, output_dim)
        self.critic_head = nn.Linear(rnn_hidden_dim, 1)
        if not init_std > 0:
            raise ModelError(f"init_std must be > 0, got {init_std}")
        if not 0 <= stop_prob < 1:
            raise ModelError(f"stop_prob must be in [0, 1), got {stop_prob}")
        self.stop_head: StopHead | None = None
        self.stop_enabled = True  # False: the stop head neither stops nor learns (stop warm-up)
        if stop_prob > 0 and log_std_scale != 1:
            raise ModelError("log_std_scale must be 1 with a stop head (stop_prob > 0)")
        if not 0 <= min_std < 1 or (stop_prob > 0 and min_std > 0):
            raise ModelError(f"min_std must be in [0, 1) and 0 with a stop head (stop_prob > 0), got {min_std}")
        if stop_prob > 0:
            self.stop_head = StopHead(rnn_hidden_dim)
            self.distribution = GaussianStopDistribution(output_dim, init_std=init_std)
        elif log_std_scale != 1 or min_std > 0:
            self.distribution = ScaledLogStdGaussian(
                output_dim, init_std=init_std, scale=log_std_scale, min_std=min_std
            )
        else:
            self.distribution = GaussianDistribution(output_dim, init_std=init_std, std_type="log")
        for name, param in self.rnn.rnn.named_parameters():  # DD-PPO: orthogonal LSTM weights, zero biases
            nn.init.orthogonal_(param) if "weight" in name else nn.init.zeros_(param)
        nn.init.orthogonal_(self.actor_head.weight, gain=0.01)
        nn.init.orthogonal_(self.critic_head.weight)
        nn.init.zeros_(self.actor_head.bias)
        nn.init.zeros_(self.critic_head.bias)
        if self.stop_head is not None:  # starts near stop_prob everywhere, like the actor head near its mean 0
            nn.init.orthogonal_(self.stop_head.weight, gain=0.01 / StopHead.SCALE)
            nn.init.constant_(self.stop_head.bias, stop_logit_bias(stop_prob) / StopHead.SCALE)

        self.seed = int(seed)
        self._generator: torch.Generator | None = None
        self._aux_generator: torch.Generator | None = None
        self._aux_loss: torch.Tensor | None = None
        try:
            tasks = parse_aux(aux)
        except ValueError as error:
            raise ModelError(str(error)) from None
        if "stop" in tasks and self.stop_head is None:
            raise ModelError("the 'stop' auxiliary task needs a stop head (stop_prob > 0)")
        self.aux = (
            AuxiliaryLosses(tasks, rnn_hidden_dim, visual_features, output_dim, aux_coef, aux_stop_radius)
            if tasks
            else None
        )
        self._pending_value: tuple[TensorDict, torch.Tensor | None, torch.Tensor] | None = None

    # ----- forward passes -----
    def forward(
        self,
        obs: TensorDict,
        masks: torch.Tensor | None = None,
        hidden_state: HiddenState = None,
        stochastic_output: bool = False,
    ) -> torch.Tensor:
        """Actions for one step ``obs`` [B] (advances the LSTM state) or a padded batch [T, N].

        Parameters
        ----------
        obs : collection: groups ``[B, ...]``; update: padded groups ``[T, N, ...]``.
        masks : None in collection; ``[T, N]`` bool valid-step mask of the padded batch.
        hidden_state : LSTM (h, c) at the start of each padded trajectory (update only).
        stochastic_output : sample from the Gaussian (training; the noise comes from the model's
            generator) instead of returning its mean.

        Returns
        -------
        ``[B, output_dim]`` (or ``[T, num_envs, output_dim]`` for a batch) actions.
        """
        self._aux_loss = None
        with self._arithmetic(obs[self.image_group].device):  # bf16 here with precision bf16; fp32 out
            latent = self._latent(obs, masks, hidden_state)
            mean = self.mean_of(self.actor_head(latent)).float()
            value = self.critic_head(latent).float()
            stop_logit = None
            if self.stop_head is not None and self.stop_enabled:
                stop_logit = self.stop_head(latent).float()
        if self._aux_loss is not None:  # joins PPO's loss through the mean's backward pass
            mean = attach(mean, self._aux_loss.float())
        self._pending_value = (obs, masks, value)
        if self.stop_head is None:
            if not stochastic_output:
                return mean
            self.distribution.update(mean)
            return mean + self.distribution.std * self._draw_noise(mean.shape)
        if stop_logit is None:  # p ~ 1e-13, no gradient: the paper's head with storage of the same shape
            stop_logit = mean.new_full((*mean.shape[:-1], 1), -30.0)
        if not stochastic_output:
            return deterministic_stop_action(mean, stop_logit)
        self.distribution.update(mean, stop_logit)
        return self.distribution.sample_with(
            self._draw_noise(mean.shape), self._draw_noise(stop_logit.shape, uniform=True)
        )

    def mean_of(self, head: torch.Tensor) -> torch.Tensor:
        """The Gaussian's mean from the actor head's output: itself, or its ``tanh`` (``action_mean``)."""
        return torch.tanh(head) if self.action_mean == "tanh" else head

    def _draw_noise(self, shape: Sequence[int], uniform: bool = False) -> torch.Tensor:
        """Standard-normal (or, with ``uniform``, [0, 1)) draws of ``shape`` from the model's generator."""
        weight = self.actor_head.weight
        draw = torch.rand if uniform else torch.randn
        return draw(tuple(shape), generator=self._generator_on(weight.device), device=weight.device, dtype=weight.dtype)

    def take_value(self, obs: TensorDict, masks: torch.Tensor | None) -> torch.Tensor | None:
        """The value of the last forward pass if it was on this ``obs`` object (and masks), else None.

        Consumes it, so a value is handed out at most once.
        """
        pending, self._pending_value = self._pending_value, None
        if pending is not None and pending[0] is obs and pending[1] is masks:
            return pending[2]
        return None

    def value(self, obs: TensorDict) -> torch.Tensor:
        """``[B, 1]`` values of one step ``obs`` from the current LSTM state, which stays unchanged."""
        with self._arithmetic(obs[self.image_group].device):
            features = self._step_input(obs)
            with _single_step_lstm(features.device):
                out, _ = self.rnn.rnn(features.unsqueeze(0), _cast_state(self.rnn.hidden_state, features.dtype))
            return self.critic_head(out.squeeze(0)).float()

    def _encode(self, depth: torch.Tensor) -> torch.Tensor:
        """[n, C, H, W] frames -> [n, visual_features] (bfloat16 under :meth:`_arithmetic` with precision bf16).

        With an image augment: in evaluation mode its deterministic transform (e.g. the center crop)
        is applied here; in training mode the frames must arrive augmented already (drawn once per
        collected frame: :class:`policies.train.augmentation.AugmentedObservations`), so the rollout
        and the PPO update see the same image.
        """
        if self.image_augment is not None and not self.training:
            depth = self.image_augment(depth)
        elif tuple(depth.shape[1:]) != self.encoder_shape:
            raise ModelError(
                f"training frames are {tuple(depth.shape[1:])} but the encoder takes {self.encoder_shape}: with an "
                "image augment, training frames arrive augmented (policies.train.augmentation.AugmentedObservations)"
            )
        return self.visual_fc(self.encoder(depth))

    def _arithmetic(self, device: torch.device) -> contextlib.AbstractContextManager:
        """The context of every forward pass: bfloat16 autocast where :meth:`_bf16` says so, else nothing.

        Under it the encoder, the fully connected layers, the LSTM and the heads compute in bfloat16
        (autocast casts the fp32 master weights per operation, so gradients and Adam stay fp32); the
        forward passes return fp32 actions, values and logits, so the distribution, log-probabilities
        and PPO's loss are fp32, and the LSTM state kept between collection steps is fp32.
        """
        if not self._bf16(device):
            return contextlib.nullcontext()
        return torch.autocast(device.type, dtype=torch.bfloat16)

    def _bf16(self, device: torch.device) -> bool:
        """Whether the network runs in bfloat16 on ``device`` (``precision`` resolved once per device type)."""
        known = self._bf16_on.get(device.type)
        if known is None:
            known = self._bf16_on[device.type] = self.precision == "bf16" or (
                self.precision == "auto" and native_bf16(device)
            )
        return known

    def _step_input(self, obs: TensorDict) -> torch.Tensor:
        state = torch.cat([obs[g] for g in self.state_groups], dim=-1)
        return torch.cat([self._encode(obs[self.image_group]), self.state_fc(state)], dim=-1)

    def _latent(self, obs: TensorDict, masks: torch.Tensor | None, hidden_state: HiddenState) -> torch.Tensor:
        if masks is None:
            features = self._step_input(obs)
            with _single_step_lstm(features.device):
                self.rnn.hidden_state = _cast_state(self.rnn.hidden_state, features.dtype)
                out = self.rnn(features).squeeze(0)
                self.rnn.hidden_state = _cast_state(self.rnn.hidden_state, torch.float32)  # kept in fp32
                return out
        if hidden_state is None:
            raise ModelError("an update batch (masks given) needs the hidden states of its trajectories")
        if isinstance(masks, EpisodeEnds):
            return self._latent_in_rollout_order(obs, masks, hidden_state)
        depth = obs[self.image_group]  # [T, N, C, H, W], zero-padded after each trajectory's end
        valid = self._encode(depth[masks])  # [n_valid, F], time-major like masks.nonzero()
        visual = valid.new_zeros(*masks.shape, valid.shape[-1])
        visual[masks] = valid
        state = torch.cat([obs[g] for g in self.state_groups], dim=-1)
        features = torch.cat([visual, self.state_fc(state)], dim=-1)
        padded, _ = self.rnn.rnn(features, _cast_state(hidden_state, features.dtype))  # [T, traj, H]
        self._auxiliary_losses(padded, visual, state, masks)
        return unpad_trajectories(padded, masks)

    def _latent_in_rollout_order(
        self, obs: TensorDict, ends: EpisodeEnds, hidden_state: tuple[torch.Tensor, torch.Tensor]
    ) -> torch.Tensor:
        """The update pass over a batch in rollout order (:mod:`policies.models.sequences`): every
        stored frame encoded as it lies, the LSTM reset where episodes end; ``[T, N, H]``."""
        depth = obs[self.image_group]  # [T, N, C, H, W]
        steps, envs = depth.shape[:2]
        visual = self._encode(depth.flatten(0, 1)).view(steps, envs, -1)
        state = torch.cat([obs[g] for g in self.state_groups], dim=-1)
        features = torch.cat([visual, self.state_fc(state)], dim=-1)
        belief = lstm_over_episodes(self.rnn.rnn, features, ends, _cast_state(hidden_state, features.dtype))
        if self.aux is not None and torch.is_grad_enabled():  # the tasks must not look across an episode end
            sizes = (belief.shape[-1], visual.shape[-1], state.shape[-1])
            padded, masks = pad_episodes(torch.cat([belief, visual, state], dim=-1), ends)
            self._auxiliary_losses(*padded.split(sizes, dim=-1), masks)
        return belief

    def _auxiliary_losses(
        self, padded: torch.Tensor, visual: torch.Tensor, state: torch.Tensor, masks: torch.Tensor
    ) -> None:
        """Set ``_aux_loss`` from the padded trajectories ``[T, traj, ...]`` of an update batch (training only)."""
        if self.aux is not None and torch.is_grad_enabled():
            # the stop supervision trains the head even while the stop warms up (it does not act then)
            stop_logits = self.stop_head(padded) if "stop" in self.aux.heads else None
            means = self.mean_of(self.actor_head(padded)) if "stop_box" in self.aux.heads else None
            self._aux_loss = self.aux(
                padded,
                visual,
                state,
                masks,
                self._aux_generator_on(padded.device),
                stop_logits=stop_logits,
                action_means=means,
            )

    def _aux_generator_on(self, device: torch.device) -> torch.Generator:
        if self._aux_generator is None or self._aux_generator.device != device:
            self._aux_generator = torch.Generator(device=device).manual_seed(derive_seed(self.seed, 1))
        return self._aux_generator

    def _generator_on(self, device: torch.device) -> torch.Generator:
        if self._generator is None or self._generator.device != device:
            self._generator = torch.Generator(device=device).manual_seed(self.seed)
        return self._generator

    def reseed(self, seed: int) -> None:
        """Restart the action-noise generator (and the auxiliary tasks' negatives) from ``seed``."""
        self.seed = int(seed)
        self._generator = self._aux_generator = None

    # ----- rsl-rl model interface -----
    def train(self, mode: bool = True) -> "DepthLSTMModel":
        """Training (``mode=True``) or evaluation mode, for the network and the image augment."""
        super().train(mode)
        if self.image_augment is not None:
            self.image_augment.train(mode)
        return self

    def reset(self, dones: torch.Tensor | None = None, hidden_state: HiddenState = None) -> None:
        """Zero the LSTM state of done environments (``dones`` [B]), or set / clear it entirely."""
        self.rnn.reset(dones, hidden_state)

    def get_hidden_state(self) -> HiddenState:
        """LSTM (h, c), each ``[num_layers, B, rnn_hidden_dim]``, or None before the first step."""
        return self.rnn.hidden_state

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        """Detach the LSTM state from the autograd graph."""
        self.rnn.detach_hidden_state(dones)

    @property
    def output_mean(self) -> torch.Tensor:
        """Mean of the action distribution of the last stochastic forward pass."""
        return self.distribution.mean

    @property
    def output_std(self) -> torch.Tensor:
        """Standard deviation of the action distribution of the last stochastic forward pass."""
        return self.distribution.std

    @property
    def output_entropy(self) -> torch.Tensor:
        """Entropy (summed over action dimensions) of the last stochastic forward pass."""
        return self.distribution.entropy

    @property
    def output_distribution_params(self) -> tuple[torch.Tensor, ...]:
        """(mean, std) of the last stochastic forward pass; (mean, std, stop probability) with a stop head."""
        return self.distribution.params

    def get_output_log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-probability of ``outputs`` under the last action distribution, summed over dimensions."""
        return self.distribution.log_prob(outputs)

    def get_kl_divergence(
        self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]
    ) -> torch.Tensor:
        """KL(old || new) of two action distributions (Gaussians, or stop / Gaussian mixtures)."""
        return self.distribution.kl_divergence(old_params, new_params)

    def update_normalization(self, obs: TensorDict) -> None:
        """No observation normalization (depth is in [0, 1]; the paper normalizes nothing)."""

    def as_jit(self) -> nn.Module:
        """The deterministic export module (:class:`policies.models.export.DeterministicPolicy`)."""
        from policies.models.export import DeterministicPolicy

        return DeterministicPolicy(self)

    def as_onnx(self, verbose: bool = False) -> nn.Module:
        """Not provided: export with :func:`export_policy` (TorchScript)."""
        raise NotImplementedError("ONNX export is not provided; use policies.models.export_policy (TorchScript)")


def native_bf16(device: torch.device) -> bool:
    """Whether ``device`` computes bfloat16 convolutions and matrix products natively."""
    if device.type == "cuda":
        return torch.cuda.is_bf16_supported()
    if device.type == "cpu":
        try:  # oneDNN's own check: AVX-512 BF16 or AMX
            return torch.backends.mkldnn.is_available() and bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
        except (AttributeError, RuntimeError):
            return False
    return False


def _cast_state(state: HiddenState, dtype: torch.dtype) -> HiddenState:
    """An LSTM state (h, c) (or None) in ``dtype``: the LSTM computes in its input's type under autocast."""
    if state is None or state[0].dtype == dtype:
        return state
    return tuple(part.to(dtype) for part in state)


@contextlib.contextmanager
def _single_step_lstm(device: torch.device) -> Iterator[None]:
    """Context for one-step LSTM calls: on CPU without oneDNN, whose per-call cost is ~2x the plain
    kernel's for one time step (it stays on for the update's long sequences, where it is faster)."""
    previous = torch.backends.mkldnn.enabled
    torch.backends.mkldnn.enabled = previous and device.type != "cpu"
    try:
        yield
    finally:
        torch.backends.mkldnn.enabled = previous


class StopHead(nn.Linear):
    """The stop logit from the LSTM output: ``SCALE x (W h + b)``, [..., H] -> [..., 1].

    The logit must swing by ~10 between states far from the goal (p ~ 1e-4, since a per-step stop
    probability compounds over a 500-step episode) and at it (p > 0.5 for the deterministic stop);
    Adam moves each weight by about the learning rate per step, so the scale gives the logit a
    ``SCALE``-times larger step than the velocity head's (``results/learning/stop_head.md``)."""

    SCALE = 10.0

    def __init__(self, in_features: int) -> None:
        super().__init__(in_features, 1)
        self.scale = self.SCALE  # an instance attribute, for TorchScript

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return self.scale * nn.functional.linear(latent, self.weight, self.bias)


class GoalProximity(nn.Module):
    """``[..., D]`` state -> ``[..., D + 1]``: the state and ``exp(-d / scale)`` of its first entry ``d``
    (the goal distance, m; ``scale`` in m). 1 at the goal, ``exp(-1)`` at ``d = scale``; no parameters."""

    def __init__(self, scale: float) -> None:
        super().__init__()
        self.scale = float(scale)

    def forward(self, state: torch.Tensor) -> torch.Tensor:
        return torch.cat([state, torch.exp(-state[..., :1] / self.scale)], dim=-1)


class SharedCritic(nn.Module):
    """The rsl-rl "critic": the value head of a :class:`DepthLSTMModel`, no parameters of its own.

    Parameters
    ----------
    actor : the network whose value head this exposes. It is kept outside this module's tree, so
        ``parameters()`` and ``state_dict()`` are empty and nothing is optimized or saved twice.
    """

    is_recurrent: bool = True

    def __init__(self, actor: DepthLSTMModel) -> None:
        super().__init__()
        self.__dict__["actor"] = actor  # not registered as a submodule on purpose

    def forward(
        self, obs: TensorDict, masks: torch.Tensor | None = None, hidden_state: HiddenState = None
    ) -> torch.Tensor:
        """Values ``[B, 1]`` (or ``[T, num_envs, 1]``): the actor's, when it just ran on ``obs``."""
        value = self.actor.take_value(obs, masks)
        if value is not None:
            return value
        if masks is not None:
            raise ModelError(
                "SharedCritic was called on an update batch the actor has not just processed; the value "
                "comes from the actor's forward pass on the same batch (call the actor first)"
            )
        return self.actor.value(obs)

    def reset(self, dones: torch.Tensor | None = None, hidden_state: HiddenState = None) -> None:
        """No state of its own: the actor's LSTM state is reset by the actor."""

    def get_hidden_state(self) -> HiddenState:
        """None: the shared LSTM state is stored once, with the actor's."""
        return None

    def detach_hidden_state(self, dones: torch.Tensor | None = None) -> None:
        """No state of its own."""

    def update_normalization(self, obs: TensorDict) -> None:
        """No observation normalization."""
