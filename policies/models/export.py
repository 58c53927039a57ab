"""Export of a trained policy: :class:`DeterministicPolicy` and :func:`export_policy` (TorchScript).

rsl-rl's own RNN export would drop the encoder; this module keeps the whole network (image augment's
evaluation transform, encoder, LSTM, actor head) and returns the Gaussian mean (zero velocities, the
stop, where a learned stop head gives p >= 0.5).
"""

from __future__ import annotations

import copy
from pathlib import Path

import torch
from torch import nn

from policies.models.actor_critic import DepthLSTMModel
from policies.models.distributions import deterministic_stop_action

__all__ = ["DeterministicPolicy", "export_policy"]


class DeterministicPolicy(nn.Module):
    """Export module: ``(depth, state, hidden) -> (mean action, new hidden)``, independent copies.

    ``depth`` : [B, C, H, W] float in [0, 1], the environment's frame (the image augment's evaluation
    transform, e.g. the center crop, is applied inside); ``state`` : [B, D] flat observations in the
    model's group order; ``hidden`` : [2, num_layers, B, rnn_hidden_dim] stacked LSTM (h, c), zeros
    at an episode start (:meth:`initial_hidden`). Returns actions [B, output_dim] in the policy's
    units (the environment clips to [-1, 1]) and the next hidden state.
    """

    def __init__(self, model: DepthLSTMModel) -> None:
        super().__init__()
        self.image_augment = copy.deepcopy(model.image_augment)
        if self.image_augment is not None:
            self.image_augment.eval()
        self.encoder = copy.deepcopy(model.encoder)
        self.visual_fc = copy.deepcopy(model.visual_fc)
        self.state_fc = copy.deepcopy(model.state_fc)
        self.lstm = copy.deepcopy(model.rnn.rnn)
        self.actor_head = copy.deepcopy(model.actor_head)
        self.tanh_mean = model.action_mean == "tanh"
        self.stop_head = copy.deepcopy(model.stop_head)  # None without a learned stop
        self.depth_shape = model.depth_shape
        self.state_dim = model.state_dim
        self.eval()

    def forward(
        self, depth: torch.Tensor, state: torch.Tensor, hidden: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One deterministic step; see the class docstring for shapes."""
        if self.image_augment is not None:
            depth = self.image_augment(depth)
        features = torch.cat([self.visual_fc(self.encoder(depth)), self.state_fc(state)], dim=-1)
        out, (h, c) = self.lstm(features.unsqueeze(0), (hidden[0], hidden[1]))
        latent = out.squeeze(0)
        mean = self.actor_head(latent)
        if self.tanh_mean:
            mean = torch.tanh(mean)
        if self.stop_head is not None:
            mean = deterministic_stop_action(mean, self.stop_head(latent))
        return mean, torch.stack([h, c])

    def initial_hidden(self, batch_size: int) -> torch.Tensor:
        """Zero LSTM state [2, num_layers, batch_size, rnn_hidden_dim] on the module's device."""
        weight = self.actor_head.weight
        return weight.new_zeros(2, self.lstm.num_layers, batch_size, self.lstm.hidden_size)


def export_policy(model: DepthLSTMModel, path: str | Path) -> torch.jit.ScriptModule:
    """Trace :class:`DeterministicPolicy` of ``model`` on CPU and save it to ``path`` (TorchScript).

    Load with ``torch.jit.load(path)``; call ``policy(depth, state, hidden)`` as
    :class:`DeterministicPolicy`. Tracing records the augment's evaluation transform.
    """
    policy = DeterministicPolicy(model).cpu()
    example = (torch.rand(1, *policy.depth_shape), torch.zeros(1, policy.state_dim), policy.initial_hidden(1))
    with torch.no_grad():
        traced = torch.jit.trace(policy, example)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    traced.save(str(path))
    return traced
