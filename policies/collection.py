"""Pipelined rollout collection: the policy acts on one worker's environments while the others step.

rsl-rl's rollout loop alternates two phases over the whole batch: the learner computes actions
for every environment, then every worker steps its environments while the learner waits. On a
few cores each phase leaves cores idle (2 cores, 2 workers, the cpu preset: the policy's forward
pass took ~20% of the rollout with both workers waiting). :class:`PipelinedRollout` splits the
batch into the env's independent step groups (one per :class:`~policies.envs.vec_env.VecNavEnv`
worker) and overlaps them::

    act(group 0, t) -> step_async(0)   act(group 1, t) -> step_async(1)
    step_wait(0) -> act(group 0, t + 1) -> step_async(0)      (group 1 is stepping meanwhile)
    step_wait(1) -> store step t for all groups -> act(group 1, t + 1) -> step_async(1)   ...

The transitions are rsl-rl's (``PPO.act`` / ``PPO.process_env_step`` field by field, time-out
bootstrapping included), assembled over the groups into full-batch steps, so the update is
unchanged. Each group's LSTM rows are reset as soon as its envs report ``dones``, before its next
action, as rsl-rl does after storing. The action noise of a step is drawn once for the whole batch
(:meth:`policies.models.DepthLSTMModel.draw_noise`), so for a given seed the actions equal the
sequential loop's up to the float rounding of a smaller batch (tested).

Measured (``bench/train_throughput.py --cases cpu --repeats 3``, 2 cores, 2 workers): no gain on 2
cores, 577 against 579 steps/s for the sequential loop. The overlap fills the idle phases, but acting
on half batches costs the learner ~0.1 core-ms more per step (1.53 against 1.41) and both cores were
already nearly full. With more cores than workers + 1, or a GPU learner, it may pay (not measured:
no GPU was lent).

Used by :class:`policies.training.NavRunner` when the env has ``step_groups`` (two or more),
``step_async`` and ``step_wait``, and the algorithm has no RND module; otherwise the runner keeps
rsl-rl's sequential loop.
"""
from __future__ import annotations

from typing import Callable

import torch
from tensordict import TensorDict


def can_pipeline(alg, env) -> bool:
    """Whether :class:`PipelinedRollout` applies: an env of >= 2 step groups and an RND-free PPO."""
    groups = getattr(env, "step_groups", None)
    return (groups is not None and len(groups) >= 2 and hasattr(env, "step_async")
            and hasattr(env, "step_wait") and getattr(alg, "rnd", None) is None
            and hasattr(alg.actor, "draw_noise"))  # fmt: skip


class PipelinedRollout:
    """One rollout of ``steps`` steps into ``alg.storage``, overlapping acting and stepping (module docstring).

    Parameters
    ----------
    alg : rsl-rl ``PPO`` whose actor is a :class:`~policies.models.DepthLSTMModel` (its critic a
        :class:`~policies.models.SharedCritic`).
    env : the VecEnv, with ``step_groups`` (contiguous env index ranges), ``step_async(group, actions)``
        and ``step_wait(group)``.
    device : the learner's device.
    """

    def __init__(self, alg, env, device: torch.device | str) -> None:
        self.alg, self.env, self.device = alg, env, torch.device(device)
        self.groups = [slice(g.start, g.stop) for g in env.step_groups]

    def collect(self, obs: TensorDict, steps: int, on_step: Callable, check: Callable) -> TensorDict:
        """Fill ``steps`` transitions from ``obs`` (the current observations); returns the last observations.

        ``on_step(obs, rewards, dones, extras)`` is called once per full-batch step (logging);
        ``check(name, value, where)`` validates actions / observations / rewards as they arrive.
        """
        actor = self.alg.actor
        self._ensure_hidden(obs.batch_size[0])
        pending = {}  # group -> its transition pieces for the step being simulated
        noise = actor.draw_noise((obs.batch_size[0], self.env.num_actions))
        for g, rows in enumerate(self.groups):
            pending[g] = self._act(g, obs[rows], noise[rows], check)
        results = {}
        for t in range(steps):
            last = t + 1 == steps
            following = {}
            noise = None if last else actor.draw_noise((obs.batch_size[0], self.env.num_actions))
            for g, rows in enumerate(self.groups):
                group_obs, rewards, dones, extras = self.env.step_wait(g)
                check("observations", group_obs, "from step_wait()")
                check("rewards", rewards, "from step_wait()")
                group_obs, rewards, dones = group_obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                results[g] = (group_obs, rewards, dones, extras)
                self._reset_rows(rows, dones)
                if not last:
                    following[g] = self._act(g, group_obs, noise[rows], check)
            obs = self._store(pending, results, on_step)
            pending = following
        return obs

    # ----------------------------------------------------------------- internals
    def _ensure_hidden(self, batch: int) -> None:
        rnn = self.alg.actor.rnn
        if rnn.hidden_state is None:  # before the first step: the LSTM's own zero state, made explicit
            lstm = rnn.rnn
            shape = (lstm.num_layers, batch, lstm.hidden_size)
            rnn.hidden_state = tuple(torch.zeros(shape, device=self.device) for _ in range(2))

    def _act(self, group: int, obs: TensorDict, noise: torch.Tensor, check: Callable) -> dict:
        """PPO.act on the rows of one group: actions (sent to the env), values, log-probs, params."""
        actor, critic, rnn = self.alg.actor, self.alg.critic, self.alg.actor.rnn
        rows = self.groups[group]
        full = rnn.hidden_state
        before = tuple(h[:, rows].clone() for h in full)
        rnn.hidden_state = tuple(h.clone() for h in before)
        try:
            actions = actor(obs, stochastic_output=True, noise=noise).detach()
            values = critic(obs).detach()
            log_prob = actor.get_output_log_prob(actions).detach()
            params = tuple(p.detach() for p in actor.output_distribution_params)
            after = rnn.hidden_state
        finally:
            rnn.hidden_state = full
        for h, new in zip(full, after):
            h[:, rows] = new
        check("actions", actions, "from the policy")
        self.env.step_async(group, actions.to(self.env.device))
        return {"hidden": before, "actions": actions, "values": values, "log_prob": log_prob, "params": params,
                "obs": obs}

    def _reset_rows(self, rows: slice, dones: torch.Tensor) -> None:
        """Zero the LSTM state of the group's envs that just ended (rsl-rl: actor.reset(dones))."""
        if bool(dones.any()):
            for h in self.alg.actor.rnn.hidden_state:
                h[:, rows][:, dones] = 0.0

    def _store(self, pending: dict, results: dict, on_step: Callable) -> TensorDict:
        """Assemble one full-batch transition (rsl-rl's fields) and add it to the storage."""
        alg = self.alg
        order = range(len(self.groups))
        cat = lambda key: torch.cat([pending[g][key] for g in order])  # noqa: E731
        transition = alg.transition
        transition.hidden_states = (tuple(torch.cat([pending[g]["hidden"][i] for g in order], dim=1)
                                          for i in range(2)), None)  # fmt: skip
        transition.actions = cat("actions")
        transition.values = cat("values")
        transition.actions_log_prob = cat("log_prob")
        transition.distribution_params = tuple(torch.cat([pending[g]["params"][i] for g in order])
                                               for i in range(len(pending[0]["params"])))  # fmt: skip
        transition.observations = torch.cat([pending[g]["obs"] for g in order])
        obs = torch.cat([results[g][0] for g in order])
        rewards = torch.cat([results[g][1] for g in order])
        dones = torch.cat([results[g][2] for g in order])
        time_outs = torch.cat([results[g][3]["time_outs"].to(self.device) for g in order])
        log = {}
        for g in order:
            for key, value in results[g][3].get("log", {}).items():
                log.setdefault(key, []).append(value)
        extras = {"time_outs": time_outs, "log": {key: torch.cat(values) for key, values in log.items()}}
        transition.rewards = rewards.clone()
        transition.dones = dones
        transition.rewards += alg.gamma * torch.squeeze(transition.values * time_outs.unsqueeze(1), 1)
        alg.storage.add_transition(transition)
        transition.clear()
        on_step(obs, rewards, dones, extras)
        return obs
