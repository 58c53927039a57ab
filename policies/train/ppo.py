"""rsl-rl's PPO over dynnav's one-network actor-critic, with finite checks on what it learns from.

:class:`SharedEncoderPPO` is rsl-rl 5.5.1's ``PPO`` built over one
:class:`policies.models.DepthLSTMModel` whose critic is a parameterless
:class:`policies.models.SharedCritic` view (design in :mod:`policies.models.actor_critic`); its
optimizer refuses steps on non-finite gradients. :func:`check_finite` / :func:`check_observations`
check observations, rewards and actions at every rollout step (:class:`TrainingError` naming the
group, the environments and the likely cause).
"""

from __future__ import annotations

import warnings

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.env import VecEnv
from rsl_rl.utils import resolve_callable, resolve_class, resolve_obs_groups
from tensordict import TensorDict

from policies.errors import ConfigError
from policies.train.diagnostics import rollout_diagnostics
from policies.train.storage import SequenceStorage

DDPPO_FIELDS = ("normalize_advantage", "half_squared_value_loss", "adam_eps")
"""``PPOConfig`` fields rsl-rl's PPO does not take: applied here (DD-PPO's internals)."""

__all__ = ["CAUSES", "DDPPO_FIELDS", "SharedEncoderPPO", "TrainingError", "check_finite", "check_observations"]

CAUSES = {
    "depth": "the depth sensor (a ray hitting nothing, a degenerate mesh, normalization by zero range)",
    "state": "the goal distance / heading (an infinite geodesic to a goal on another navmesh island, "
    "an unset goal) or the previous action",
    "rewards": "the reward (a geodesic distance change with an infinite geodesic, a bad success bonus)",
    "actions": "the policy network itself (weights diverged: learning rate too high or a non-finite "
    "input that reached the update)",
}


class TrainingError(RuntimeError):
    """Training cannot go on (a non-finite observation, reward, action or gradient)."""


def check_finite(name: str, tensor: torch.Tensor, where: str) -> None:
    """Raise :class:`TrainingError` if floating ``tensor`` [num_envs, ...] holds NaN or inf."""
    if not tensor.is_floating_point():
        return
    # fast path, one read and no mask (10x cheaper on a 16 x 64 x 64 frame): a NaN or inf entry makes the
    # sum NaN or inf; a finite sum that overflows only sends us to the exact check below, which then passes
    if torch.isfinite(tensor.sum()):
        return
    bad = ~torch.isfinite(tensor)
    if bad.any():
        envs = bad.reshape(bad.shape[0], -1).any(dim=1).nonzero().flatten().tolist()
        raise TrainingError(
            f"{name} {where} contains NaN or inf in environment(s) {envs[:16]}"
            f"{' ...' if len(envs) > 16 else ''}; likely cause: {CAUSES.get(name, 'the environment')}"
        )


def check_observations(obs: TensorDict, where: str) -> None:
    """Finite check of every observation group."""
    for group, tensor in obs.items():
        check_finite(group, tensor, where)


def _check_gradients(optimizer: torch.optim.Optimizer, args: tuple, kwargs: dict) -> None:
    """Optimizer pre-step hook: refuse a step on non-finite gradients (weights stay as they were)."""
    grads = [p.grad for group in optimizer.param_groups for p in group["params"] if p.grad is not None]
    if not grads or torch.isfinite(torch.stack([g.sum() for g in grads]).sum()):  # one read per gradient, no masks
        return
    if not torch.stack([torch.isfinite(g).all() for g in grads]).all():  # (a finite sum may overflow)
        raise TrainingError(
            "the PPO loss or its gradient is NaN or inf, so the update was refused; likely causes: "
            "learning rate too high, returns far beyond the value scale (reward too large), or a "
            "non-finite observation / reward in the rollout"
        )


class SharedEncoderPPO(PPO):
    """rsl-rl PPO over one actor-critic network: a ``DepthLSTMModel`` and its ``SharedCritic`` view.

        What differs from rsl-rl: the critic is built from the actor (so the optimizer holds each
        parameter once and clipping covers the whole network), the observation sets of actor and critic
        must agree, the update's recurrent minibatches keep the rollout's order instead of padded
    trajectories (:class:`policies.train.storage.SequenceStorage`), the optimizer refuses steps on
    non-finite gradients, and DD-PPO's internals are
        available (:data:`DDPPO_FIELDS`: unstandardized advantages, the value loss's 0.5, Adam's
        epsilon; the "linear" learning-rate schedule through :meth:`decay_learning_rate`).
    """

    @staticmethod
    def construct_algorithm(obs: TensorDict, env: VecEnv, cfg: dict, device: str) -> SharedEncoderPPO:
        """Build from the runner dict (see ``TrainConfig.to_rsl_rl_dict``); ``cfg["actor"]`` may hold
        an ``image_augment`` object, passed on as is (not copied)."""
        alg_class, alg_cfg = resolve_class(cfg["algorithm"])
        own = {key: alg_cfg.pop(key) for key in DDPPO_FIELDS if key in alg_cfg}
        schedule = alg_cfg.get("schedule", "fixed")
        if schedule == "linear":  # rsl-rl knows fixed and adaptive; NavRunner decays the rate itself
            alg_cfg["schedule"] = "fixed"
        if own.get("half_squared_value_loss", False):  # habitat: coef x 0.5 x squared error
            alg_cfg["value_loss_coef"] = 0.5 * alg_cfg.get("value_loss_coef", 1.0)
        actor_cfg = dict(cfg["actor"])
        actor_class = resolve_callable(actor_cfg.pop("class_name"))
        critic_class = resolve_callable(cfg["critic"]["class_name"])
        cfg["obs_groups"] = resolve_obs_groups(obs, cfg["obs_groups"], ["actor", "critic"])
        if cfg["obs_groups"]["actor"] != cfg["obs_groups"]["critic"]:
            raise ConfigError(
                f"obs_groups: actor and critic share one network, so they must read the same "
                f"groups, got {cfg['obs_groups']}"
            )
        # the network is sized from raw frames; with augmentation at collection the storage holds augmented ones
        model_obs = env.raw_observations() if hasattr(env, "raw_observations") else obs
        actor = actor_class(model_obs, cfg["obs_groups"], "actor", env.num_actions, **actor_cfg).to(device)
        critic = critic_class(actor)
        storage = SequenceStorage("rl", env.num_envs, cfg["num_steps_per_env"], obs, [env.num_actions], device)
        alg = alg_class(actor, critic, storage, device=device, **alg_cfg, multi_gpu_cfg=cfg["multi_gpu"])
        if "adam_eps" in own:  # the critic holds no parameters: the actor's are the whole network
            alg.optimizer = torch.optim.Adam(actor.parameters(), lr=alg.learning_rate, eps=own["adam_eps"])
        alg.optimizer.register_step_pre_hook(_check_gradients)
        alg.normalize_advantage = own.get("normalize_advantage", True)
        alg.lr_schedule, alg.base_learning_rate = schedule, alg.learning_rate
        return alg

    def compute_returns(self, obs: TensorDict) -> None:
        """rsl-rl's GAE returns; the advantages standardized only with ``normalize_advantage``."""
        super().compute_returns(obs)
        if not self.normalize_advantage and not self.normalize_advantage_per_mini_batch:
            self.storage.advantages = self.storage.returns - self.storage.values

    def decay_learning_rate(self, done: int, total: int) -> None:
        """The "linear" schedule: the rate for the update after ``done`` of ``total``, ``base * (1 - done / total)``."""
        if self.lr_schedule != "linear":
            return
        self.learning_rate = self.base_learning_rate * max(0.0, 1.0 - done / max(total, 1))
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate

    def reduce_parameters(self) -> None:
        """Average the gradients over the torchrun processes: one all-reduce of all of them, packed.

        rsl-rl's bucketed reduce takes flat views of the gradients, which the channels-last
        convolution weights of :class:`policies.models.encoders.NatureCNN` do not allow (their
        gradients are dense but not in the default layout); the critic holds no parameters."""
        grads = [param.grad for param in self.actor.parameters() if param.grad is not None]
        if not grads:
            return
        packed = torch.cat([grad.reshape(-1) for grad in grads])
        torch.distributed.all_reduce(packed, op=torch.distributed.ReduceOp.SUM)
        packed /= self.gpu_world_size
        offset = 0
        for grad in grads:
            grad.copy_(packed[offset : offset + grad.numel()].view(grad.shape))
            offset += grad.numel()

    def update(self) -> dict[str, float]:
        """rsl-rl's update, without its warning that the (parameterless) critic has nothing to clip; the
        losses include ``aux_<task>`` when the network trains auxiliary tasks."""
        self.diagnostics = rollout_diagnostics(self.storage)  # before the update (it reuses the storage)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=".*empty generator, no gradient clipping", category=UserWarning)
            losses = super().update()
        aux = getattr(self.actor, "aux", None)
        if aux is not None:  # the auxiliary tasks' losses on the update's last minibatch
            losses.update({f"aux_{name}": value for name, value in aux.last.items()})
        return losses
