"""The rollout storage of PPO's update: rsl-rl's, with recurrent minibatches in rollout order.

:class:`SequenceStorage` is rsl-rl 5.5.1's ``RolloutStorage`` whose recurrent minibatch generator
does not split and pad trajectories: each minibatch is a slice of environments ``[T, N / M]`` of
the stored rollout, observations as collected (views, no copy), with
:class:`policies.models.sequences.EpisodeEnds` as ``masks`` and the LSTM state at the rollout's
first step as the hidden state. :class:`policies.models.DepthLSTMModel` runs its LSTM over it with
resets at episode ends (the same recurrence as the padded layout, at ``T x N`` instead of
``T x n_trajectories`` steps, and no padded copy of the frames). Minibatch order and contents are
rsl-rl's: epochs of ``num_mini_batches`` consecutive environment slices.
"""

from __future__ import annotations

from collections.abc import Generator

from rsl_rl.storage import RolloutStorage

from policies.models.sequences import EpisodeEnds

__all__ = ["SequenceStorage"]


class SequenceStorage(RolloutStorage):
    """rsl-rl's ``RolloutStorage`` (same arguments) with rollout-order recurrent minibatches (module docstring)."""

    def recurrent_mini_batch_generator(
        self, num_mini_batches: int, num_epochs: int = 8
    ) -> Generator[RolloutStorage.Batch, None, None]:
        """Yield ``num_epochs x num_mini_batches`` batches of ``num_envs // num_mini_batches`` environments.

        Each batch: observations, actions, values, advantages, returns, old log-probabilities and
        distribution parameters ``[T, n, ...]`` of environments ``[i * n, (i + 1) * n)``; ``masks`` an
        :class:`EpisodeEnds` of their dones; ``hidden_states`` the actor's LSTM state (h, c)
        ``[layers, n, H]`` before the rollout's first step (the critic's: None, it has no state).
        """
        if self.training_type != "rl":
            raise ValueError("recurrent minibatches are for reinforcement learning storage")
        if self.saved_hidden_state_a is None:
            raise ValueError("the rollout holds no LSTM state: was the policy recurrent during collection?")
        size = self.num_envs // num_mini_batches
        dones = self.dones.squeeze(-1).bool()
        for _ in range(num_epochs):
            for i in range(num_mini_batches):
                envs = slice(i * size, (i + 1) * size)
                first = tuple(
                    state[0, :, envs].clone() for state in self.saved_hidden_state_a
                )  # (saved in inference mode)
                yield RolloutStorage.Batch(
                    observations=self.observations[:, envs],
                    actions=self.actions[:, envs],
                    values=self.values[:, envs],
                    advantages=self.advantages[:, envs],
                    returns=self.returns[:, envs],
                    old_actions_log_prob=self.actions_log_prob[:, envs],
                    old_distribution_params=tuple(p[:, envs] for p in self.distribution_params),
                    hidden_states=(first[0] if len(first) == 1 else first, None),
                    masks=EpisodeEnds(dones[:, envs]),
                )
