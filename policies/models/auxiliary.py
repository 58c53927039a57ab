"""Self-supervised auxiliary losses for the recurrent navigation network (opt-in, beyond the paper).

Ye et al. 2020, "Auxiliary Tasks Speed Up Learning PointGoal Navigation", train the belief (the
LSTM state) with auxiliary tasks next to PPO and report several times faster learning. Two of
theirs, adapted to continuous velocity actions:

- ``"inverse_dynamics"`` (:class:`InverseDynamics`): from the belief ``h_t`` and the next frame's
  visual embedding ``v_{t+1}``, regress the action ``a_t`` that led there (mean squared error on
  the clipped velocities);
- ``"cpca"`` (:class:`ActionConditionedCPC`, CPC|A): a GRU started from ``h_t`` reads the actions
  ``a_t .. a_{t+k-1}`` and must tell the true future embedding ``v_{t+k}`` (k = 1..``horizon``)
  from embeddings drawn elsewhere in the batch (binary cross-entropy, one negative per positive).

And one for the learned stop (:mod:`policies.models.distributions`; needs the model's stop head):

- ``"stop"`` (:class:`StopSupervision`): the stop head's logit is also trained to tell whether the
  goal sensor reads less than ``stop_radius`` (default 0.2 m, the paper's success radius), a class-balanced binary
  cross-entropy (near-goal steps are a few percent of all). The target comes from the agent's own
  observation (the goal distance of the state), so it is self-supervised like the other two; it
  gives the stop a dense signal instead of the rare +10 of a sampled stop at the goal.

And one for the paper's stop (velocities inside the +-10% box; no stop head):

- ``"stop_box"`` (:class:`StopBoxSupervision`): where the goal sensor reads less than
  ``stop_radius``, the Gaussian's mean is regressed to zero velocities (the centre of the stop box),
  so the deterministic policy (the mean, as the paper evaluates) stops at the goal, and beyond
  ``stop_radius`` it is pushed out of the box by a margin (else the agent stops short). Under the
  training std of ~1 the box's per-step probability is nearly flat in the mean (a 0.5% lottery,
  ``results/learning/diagnosis.md``), so PPO alone gives the mean almost no pull into it.

All run on PPO's update minibatches (padded trajectories ``[T, N]`` with valid-step masks) and
never across an episode boundary. The action ``a_t`` is read from the next observation's state,
whose last two entries are the previous action (the environment's observation layout), so no
extra storage is needed. :class:`AuxiliaryLosses` holds the chosen heads and returns their
weighted sum; :func:`attach` adds it to PPO's loss by injecting its gradient into the backward
pass of the action mean (rsl-rl's update computes its own loss).

Randomness: the negatives are drawn from a ``torch.Generator`` of the model's.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from policies.config import AUX_TASKS, parse_aux

__all__ = [
    "AUX_TASKS",
    "STOP_RADIUS",
    "ActionConditionedCPC",
    "AuxiliaryLosses",
    "InverseDynamics",
    "StopBoxSupervision",
    "StopSupervision",
    "attach",
    "parse_aux",
]


class InverseDynamics(nn.Module):
    """Regress ``a_t`` [.., A] from ``(h_t, v_{t+1})``: an MLP of one hidden layer."""

    def __init__(self, belief_dim: int, visual_dim: int, action_dim: int, hidden: int = 128) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(belief_dim + visual_dim, hidden), nn.ReLU(), nn.Linear(hidden, action_dim))

    def forward(self, belief: torch.Tensor, visual: torch.Tensor, actions: torch.Tensor, valid: torch.Tensor):
        """Mean squared error over the valid steps (``valid`` [T-1, N]: step t and t+1 in one episode)."""
        if not bool(valid.any()):
            return belief.new_zeros(())
        predicted = self.net(torch.cat([belief[:-1][valid], visual[1:][valid]], dim=-1))
        return F.mse_loss(predicted, actions[valid])


class ActionConditionedCPC(nn.Module):
    """CPC|A: a GRU over future actions from ``h_t`` scores true vs. drawn future visual embeddings."""

    def __init__(self, belief_dim: int, visual_dim: int, action_dim: int, horizon: int = 4, hidden: int = 128):
        super().__init__()
        self.horizon = int(horizon)
        self.action_embed = nn.Linear(action_dim, 32)
        self.gru = nn.GRU(32, belief_dim)
        self.score = nn.Sequential(nn.Linear(belief_dim + visual_dim, hidden), nn.ReLU(), nn.Linear(hidden, 1))

    def forward(self, belief, visual, actions, masks, generator: torch.Generator | None = None):
        """Mean binary cross-entropy over every valid (t, k) pair: one positive, one drawn negative each.

        ``belief`` [T, N, H], ``visual`` [T, N, F], ``actions`` [T-1, N, A] (``a_t``), ``masks`` [T, N].
        """
        steps = belief.shape[0]
        k_max = min(self.horizon, steps - 1)
        if k_max < 1:
            return belief.new_zeros(())
        # actions a_t .. a_{t+k_max-1} for every start t (zero-padded past the end), [k_max, T-1, N, A]
        padded = torch.cat([actions, actions.new_zeros(k_max, *actions.shape[1:])])
        sequence = torch.stack([padded[j : j + steps - 1] for j in range(k_max)])
        start = belief[:-1].reshape(1, -1, belief.shape[-1]).contiguous()
        out, _ = self.gru(self.action_embed(sequence).reshape(k_max, -1, self.action_embed.out_features), start)
        out = out.reshape(k_max, steps - 1, *belief.shape[1:-1], -1)  # prediction for v_{t+k}, k = 1..k_max
        pool = visual[masks]  # negatives: embeddings of valid steps anywhere in the batch
        losses = []
        for k in range(1, k_max + 1):
            valid = masks[: steps - k] & masks[k:]  # t and t+k in one episode (trajectories are split at ends)
            if not bool(valid.any()):
                continue
            prediction, positive = out[k - 1, : steps - k][valid], visual[k:][valid]
            draw = torch.randint(0, pool.shape[0], (positive.shape[0],), generator=generator, device=pool.device)
            logits = torch.cat(
                [
                    self.score(torch.cat([prediction, positive], dim=-1)),
                    self.score(torch.cat([prediction, pool[draw]], dim=-1)),
                ]
            ).squeeze(-1)
            targets = torch.cat([logits.new_ones(positive.shape[0]), logits.new_zeros(positive.shape[0])])
            losses.append(F.binary_cross_entropy_with_logits(logits, targets))
        return torch.stack(losses).mean() if losses else belief.new_zeros(())


STOP_RADIUS = 0.2
"""Goal distance (m) under which ``"stop"`` supervision says stop: the paper's success radius."""


class StopSupervision(nn.Module):
    """Class-balanced BCE of the stop logits against ``goal distance < radius`` (no parameters)."""

    def __init__(self, radius: float = STOP_RADIUS) -> None:
        super().__init__()
        self.radius = float(radius)

    def forward(self, stop_logits: torch.Tensor, state: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
        """``stop_logits`` [T, N, 1], ``state`` [T, N, D] (goal distance first), ``masks`` [T, N] bool:
        the mean of the positive and the negative steps' mean cross-entropy (either alone if the
        batch has one kind)."""
        logits = stop_logits.squeeze(-1)[masks]
        near = state[..., 0][masks] < self.radius
        parts = [
            F.binary_cross_entropy_with_logits(logits[group], logits.new_full((int(group.sum()),), float(target)))
            for group, target in ((near, 1.0), (~near, 0.0))
            if bool(group.any())
        ]
        return torch.stack(parts).mean() if parts else logits.new_zeros(())


class StopBoxSupervision(nn.Module):
    """Where the goal sensor reads < ``radius``: the mean into the stop box; beyond it: out of it.

    Two parts, averaged like :class:`StopSupervision`'s classes (either alone if the batch has one
    kind): over the valid steps within ``radius``, ``sum(mean ** 2)`` (zero velocities, the box's
    centre); over the valid steps beyond it, ``relu(margin - max_i |mean_i|) ** 2``, zero once either
    velocity is ``margin`` (default 0.2, twice the box's 0.1) or more from zero. The second part is
    what keeps the boundary sharp: without it the network's smooth response to the goal distance
    pulls the mean into the box already at 0.3-1 m, and the agent stops short
    (``results/learning/stop_head.md``, run G). No parameters.
    """

    def __init__(self, radius: float = STOP_RADIUS, margin: float = 0.2) -> None:
        super().__init__()
        self.radius, self.margin = float(radius), float(margin)

    def forward(self, action_means: torch.Tensor, state: torch.Tensor, masks: torch.Tensor) -> torch.Tensor:
        """``action_means`` [T, N, A] (the Gaussian's means, normalized velocities), ``state`` [T, N, D]
        (goal distance first), ``masks`` [T, N] bool: the loss above (0 with no valid step)."""
        near = masks & (state[..., 0] < self.radius)
        far = masks & ~near
        parts = []
        if bool(near.any()):
            parts.append(action_means[near].square().sum(-1).mean())
        if bool(far.any()):
            parts.append(F.relu(self.margin - action_means[far].abs().amax(-1)).square().mean())
        return torch.stack(parts).mean() if parts else action_means.sum() * 0.0


class AuxiliaryLosses(nn.Module):
    """The chosen auxiliary heads and their weighted sum on one padded update batch.

    Parameters
    ----------
    tasks : names from :data:`AUX_TASKS`.
    belief_dim, visual_dim : LSTM output and visual embedding sizes.
    action_dim : action size; the actions are the last ``action_dim`` entries of the flat state.
    coef : weight of each task's loss in the PPO loss, > 0.
    stop_radius : the ``"stop"`` task's goal distance under which it says stop, m (> 0).
    """

    def __init__(
        self,
        tasks,
        belief_dim: int,
        visual_dim: int,
        action_dim: int = 2,
        coef: float = 0.1,
        stop_radius: float = STOP_RADIUS,
    ) -> None:
        super().__init__()
        self.tasks, self.action_dim, self.coef = tuple(tasks), int(action_dim), float(coef)
        self.heads = nn.ModuleDict()
        if "inverse_dynamics" in self.tasks:
            self.heads["inverse_dynamics"] = InverseDynamics(belief_dim, visual_dim, action_dim)
        if "cpca" in self.tasks:
            self.heads["cpca"] = ActionConditionedCPC(belief_dim, visual_dim, action_dim)
        if "stop" in self.tasks:
            self.heads["stop"] = StopSupervision(stop_radius)
        if "stop_box" in self.tasks:
            self.heads["stop_box"] = StopBoxSupervision(stop_radius)
        self.last: dict[str, float] = {}
        """Each task's loss on the latest batch (for logging)."""

    def forward(
        self,
        belief,
        visual,
        state,
        masks,
        generator: torch.Generator | None = None,
        stop_logits=None,
        action_means=None,
    ) -> torch.Tensor:
        """``coef`` x the sum of the task losses; ``belief`` [T, N, H], ``visual`` [T, N, F], ``state``
        [T, N, D] (its last ``action_dim`` entries at t+1 are ``a_t``), ``masks`` [T, N] bool;
        ``stop_logits`` [T, N, 1] the stop head on ``belief`` (needed by ``"stop"``), ``action_means``
        [T, N, A] the Gaussian's means on ``belief`` (needed by ``"stop_box"``)."""
        actions = state[1:, ..., -self.action_dim :]
        losses = {}
        if "stop" in self.heads:
            if stop_logits is None:
                raise ValueError("the 'stop' auxiliary task needs the stop head's logits (a model with stop_prob > 0)")
            losses["stop"] = self.heads["stop"](stop_logits, state, masks)
        if "stop_box" in self.heads:
            if action_means is None:
                raise ValueError("the 'stop_box' auxiliary task needs the action means")
            losses["stop_box"] = self.heads["stop_box"](action_means, state, masks)
        if "inverse_dynamics" in self.heads:
            losses["inverse_dynamics"] = self.heads["inverse_dynamics"](belief, visual, actions, masks[:-1] & masks[1:])
        if "cpca" in self.heads:
            losses["cpca"] = self.heads["cpca"](belief, visual, actions, masks, generator)
        self.last = {name: float(value.detach()) for name, value in losses.items()}
        return self.coef * torch.stack(list(losses.values())).sum()


class _InjectGradient(torch.autograd.Function):
    """Identity on ``output``; in backward, also sends gradient 1 into ``loss`` (so it is minimized too)."""

    @staticmethod
    def forward(ctx, output: torch.Tensor, loss: torch.Tensor) -> torch.Tensor:
        return output.view_as(output)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):
        return grad, torch.ones((), dtype=grad.dtype, device=grad.device)


def attach(output: torch.Tensor, loss: torch.Tensor) -> torch.Tensor:
    """``output`` unchanged, with ``loss`` added to whatever loss is backpropagated through it.

    rsl-rl's PPO builds its loss itself; the action mean of every update minibatch feeds it, so
    attaching the auxiliary loss there adds it to the PPO loss once per optimizer step.
    """
    return _InjectGradient.apply(output, loss)
