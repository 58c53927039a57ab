"""Update batches in rollout order: the LSTM over whole rollout columns, reset where episodes end.

rsl-rl's recurrent minibatches split every environment's rollout column at episode ends and pad
each piece to the rollout length, so the LSTM runs over ``T x n_trajectories`` steps instead of the
``T x N`` that were collected (1.3-4x as many on PointNav rollouts of 128 steps) and the frames are
copied into the padded layout first. Here the batch keeps the rollout's own layout, observations
``[T, N, ...]``, with :class:`EpisodeEnds` (``dones [T, N]``) in place of rsl-rl's validity masks:

- the encoder reads the ``T x N`` frames as they are stored (a reshape, no gather);
- :func:`lstm_over_episodes` runs the LSTM in segments between the distinct time steps at which
  some environment's episode ended, zeroing those environments' state at the segment boundary:
  the same recurrence as collection (where ``reset(dones)`` zeroes the state after an end), so the
  outputs equal the padded pass's up to the order of floating-point sums, at ``T x N`` steps;
- :func:`pad_episodes` builds the padded ``[T, n_trajectories]`` layout where a consumer needs one
  (the auxiliary tasks, which must not look across an episode end), for a few small feature tensors.

:class:`policies.train.storage.SequenceStorage` yields such batches.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from rsl_rl.utils import split_and_pad_trajectories
from torch import nn

__all__ = ["EpisodeEnds", "lstm_over_episodes", "pad_episodes"]


@dataclass(frozen=True, eq=False)
class EpisodeEnds:
    """The ``masks`` of an update batch in rollout order (rsl-rl passes them on to the model untouched).

    Attributes
    ----------
    dones : ``[T, N]`` bool, True where environment ``n``'s episode ended at step ``t`` (its LSTM
        state is zero before step ``t + 1``).
    """

    dones: torch.Tensor

    def __post_init__(self) -> None:
        if self.dones.dim() != 2 or self.dones.dtype != torch.bool:
            raise ValueError(
                f"EpisodeEnds.dones must be a [T, N] bool tensor, got {self.dones.dtype} {tuple(self.dones.shape)}"
            )


def lstm_over_episodes(
    lstm: nn.LSTM, features: torch.Tensor, ends: EpisodeEnds, hidden: tuple[torch.Tensor, torch.Tensor]
) -> torch.Tensor:
    """Run ``lstm`` (time-major) over ``features`` [T, N, F] from ``hidden`` (h, c) [layers, N, H].

    The state of environment ``n`` is zeroed after every step ``t`` with ``ends.dones[t, n]``, as
    collection does. One LSTM call per stretch between distinct end steps (at most ``T``).

    Returns
    -------
    ``[T, N, H]`` outputs.
    """
    steps = features.shape[0]
    dones = ends.dones
    if tuple(dones.shape) != tuple(features.shape[:2]):
        raise ValueError(
            f"episode ends {tuple(dones.shape)} do not match the features' [T, N] {tuple(features.shape[:2])}"
        )
    # the state entering step t + 1 is reset where an episode ended at t (ends at the last step need nothing)
    cuts = (dones[:-1].any(dim=1).nonzero().flatten() + 1).tolist()
    keep = (~dones).to(features.dtype).unsqueeze(0).unsqueeze(-1)  # [1, T, N, 1]
    h, c = hidden
    outputs = []
    start = 0
    for stop in [*cuts, steps]:
        out, (h, c) = lstm(features[start:stop], (h, c))
        outputs.append(out)
        if stop < steps:
            h, c = h * keep[:, stop - 1], c * keep[:, stop - 1]
        start = stop
    return outputs[0] if len(outputs) == 1 else torch.cat(outputs)


def pad_episodes(tensor: torch.Tensor, ends: EpisodeEnds) -> tuple[torch.Tensor, torch.Tensor]:
    """``tensor`` [T, N, ...] in rollout order -> (padded [T, n_trajectories, ...], masks [T, n_trajectories]).

    The layout of rsl-rl's recurrent minibatches (``split_and_pad_trajectories``): each environment's
    column split after its episode ends, each piece zero-padded to ``T``; ``masks`` marks valid steps.
    """
    return split_and_pad_trajectories(tensor, ends.dones.unsqueeze(-1))
