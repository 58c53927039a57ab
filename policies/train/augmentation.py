"""Image augmentation at collection: one draw per stored frame, seen by the rollout and the update alike.

PPO's ratio compares the new policy's log-probability of an action with the old one's *on the same
observation*. Drawing a new Crop / Cutout in the update would compare them on different images
(and train the value head on frames the rollout never saw), so the draw is made once, when the
frame is collected, as habitat-lab's observation transforms do: :class:`AugmentedObservations`
wraps the training VecEnv and hands rsl-rl augmented depth frames, which its storage keeps and its
update replays. The network (:class:`policies.models.DepthLSTMModel`) applies the augment's
deterministic evaluation transform (Crop: the center crop) only in evaluation mode.

Randomness: one ``torch.Generator`` per process seeded with
``scenekit.seeding.augment_seed(run seed, rank, update)``, so the draws repeat bit for bit for a
seed and restart from a known state on resume.
"""

from __future__ import annotations

import copy

import torch
from tensordict import TensorDict

from policies.train.wrapper import VecEnvWrapper

__all__ = ["AugmentedObservations"]


class AugmentedObservations(VecEnvWrapper):
    """A VecEnv wrapper that augments the image group of every observation it hands out.

    Parameters
    ----------
    env : the rsl-rl VecEnv (e.g. :class:`policies.envs.vec_env.VecNavEnv`).
    image_augment : an ``augment`` image operator (``augment.parse_stack(spec).image``); a copy in
        training mode is used (the caller's object is not touched).
    seed : seed of the draws' generator, >= 0.
    group : the observation group holding ``[B, C, H, W]`` frames, default "depth".

    ``raw_observations()`` gives the unaugmented current observations (the network is sized from
    them); everything else is the wrapped env's.
    """

    def __init__(self, env, image_augment, seed: int, group: str = "depth") -> None:
        augment = copy.deepcopy(image_augment)
        augment.train(True)
        super().__init__(env, augment=augment, group=group, generator=None)
        self.reseed(seed)
        raw = env.get_observations()
        self.__dict__.update(_raw=raw, _obs=self._augmented(raw))

    def reseed(self, seed: int) -> None:
        """Restart the draws from ``seed`` (the next frames are drawn from it)."""
        self.__dict__["seed"] = int(seed)
        self.__dict__["generator"] = None

    def _augmented(self, obs: TensorDict) -> TensorDict:
        frames = obs[self.group]
        if self.generator is None or self.generator.device != frames.device:
            self.__dict__["generator"] = torch.Generator(device=frames.device).manual_seed(self.seed)
        out = obs.clone(recurse=False)
        out[self.group] = self.augment(frames, generator=self.generator)
        return out

    def raw_observations(self) -> TensorDict:
        """The current observations before augmentation."""
        return self._raw

    def get_observations(self) -> TensorDict:
        """The current observations, augmented (the same object until the next step)."""
        return self._obs

    def step(self, actions: torch.Tensor):
        """The wrapped env's step with its observations augmented (rewards, dones, extras unchanged)."""
        obs, rewards, dones, extras = self.env.step(actions)
        self.__dict__["_raw"] = obs
        self.__dict__["_obs"] = self._augmented(obs)
        return self._obs, rewards, dones, extras
