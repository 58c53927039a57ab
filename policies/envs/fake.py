"""A cheap synthetic rsl-rl VecEnv with the real navigation observation layout, for tests and benches.

No rendering, no scene: the goal is a point in the agent's polar frame that moves as the agent drives
(unicycle kinematics at the real action scales), and the depth frame is seeded noise. It exercises the
training stack (shapes, episode ends, time-outs, logging) at a known cost, not navigation skill.

Observations (``TensorDict``, batch ``[num_envs]``)

=========  ==========================  ===========================================================
group      shape / dtype               meaning
=========  ==========================  ===========================================================
``depth``  [B, 1, H, W] float32        uniform noise in [0, 1] (normalized depth, 0-10 m)
``state``  [B, 5] float32              goal distance (m), cos / sin of goal heading (rad, agent
                                       frame, counter-clockwise from forward), previous linear and
                                       angular action in [-1, 1]
=========  ==========================  ===========================================================

Actions ``[B, 2]`` in [-1, 1] (clipped): linear (x 0.5 m/s) and angular (x 90 deg/s), for 0.1 s.
Reward: decrease in goal distance (m) - 0.002 - 0.02 when driving backwards + 10 on success.
Episode end: success (goal within 0.2 m) or ``max_episode_length`` steps (a time-out, reported in
``extras["time_outs"]``). Done environments restart at once (new goal 0.5-2 m away, random heading);
the returned observations are those of the new episode. ``extras["log"]`` holds ``success`` and
``episode_length`` of the episodes that ended at this step (absent when none did).
"""

from __future__ import annotations

import math

import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from scenekit.robot import LOCOBOT

STEP_SECONDS = 0.1
MAX_LINEAR_SPEED = LOCOBOT.max_linear_speed  # m/s
MAX_ANGULAR_SPEED = LOCOBOT.max_angular_speed  # rad/s
SUCCESS_RADIUS = 0.2  # m


class FakeNavVecEnv(VecEnv):
    """Synthetic navigation VecEnv (see module docstring).

    Parameters
    ----------
    num_envs : number of environments, >= 1.
    height, width : depth frame size in pixels, >= 1.
    max_episode_length : steps before a time-out, >= 1.
    seed : seed of the environment's ``torch.Generator`` (goals and depth noise).
    device : torch device of all tensors.
    """

    def __init__(
        self,
        num_envs: int = 8,
        height: int = 64,
        width: int = 64,
        max_episode_length: int = 48,
        seed: int = 0,
        device: str = "cpu",
    ) -> None:
        for name, value in (
            ("num_envs", num_envs),
            ("height", height),
            ("width", width),
            ("max_episode_length", max_episode_length),
        ):
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"FakeNavVecEnv {name}: expected an int >= 1, got {value!r}")
        self.num_envs = num_envs
        self.num_actions = 2
        self.max_episode_length = max_episode_length
        self.device = torch.device(device)
        self.height, self.width = height, width
        self.cfg = {
            "num_envs": num_envs,
            "height": height,
            "width": width,
            "max_episode_length": max_episode_length,
            "seed": seed,
        }
        self.generator = torch.Generator(device=self.device).manual_seed(seed)
        self.stop_enabled = True
        self.episode_length_buf = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.goal_distance = torch.empty(num_envs, device=self.device)
        self.goal_heading = torch.empty(num_envs, device=self.device)
        self.prev_action = torch.zeros(num_envs, 2, device=self.device)
        everyone = torch.ones(num_envs, dtype=torch.bool, device=self.device)
        self._restart(everyone)
        self._obs = self._observe()

    def set_stop_enabled(self, enabled: bool) -> None:
        """Record ``enabled`` in :attr:`stop_enabled` (this env has no stop action; NavEnv's knob, for
        the training stop warm-up's calls)."""
        self.stop_enabled = bool(enabled)

    def get_observations(self) -> TensorDict:
        """The current observations (see module docstring)."""
        return self._obs

    def step(self, actions: torch.Tensor) -> tuple[TensorDict, torch.Tensor, torch.Tensor, dict]:
        """Advance every environment by 0.1 s.

        Parameters
        ----------
        actions : [num_envs, 2] float, clipped to [-1, 1].

        Returns
        -------
        observations, rewards [num_envs] float32, dones [num_envs] bool, extras (``time_outs``
        [num_envs] bool, ``log``).
        """
        if actions.shape != (self.num_envs, 2):
            raise ValueError(
                f"FakeNavVecEnv.step: expected actions of shape ({self.num_envs}, 2), got {tuple(actions.shape)}"
            )
        action = actions.to(self.device, torch.float32).clamp(-1.0, 1.0)
        forward = action[:, 0] * MAX_LINEAR_SPEED * STEP_SECONDS
        turn = action[:, 1] * MAX_ANGULAR_SPEED * STEP_SECONDS
        goal_x = self.goal_distance * torch.cos(self.goal_heading) - forward
        goal_y = self.goal_distance * torch.sin(self.goal_heading)
        distance = torch.hypot(goal_x, goal_y)
        success = distance < SUCCESS_RADIUS
        rewards = self.goal_distance - distance - 0.002 - 0.02 * (forward < 0) + 10.0 * success
        self.goal_distance = distance
        self.goal_heading = torch.remainder(torch.atan2(goal_y, goal_x) - turn + math.pi, 2 * math.pi) - math.pi
        self.prev_action = action
        self.episode_length_buf += 1
        time_outs = (self.episode_length_buf >= self.max_episode_length) & ~success
        dones = success | time_outs
        extras: dict = {"time_outs": time_outs, "log": {}}
        if dones.any():
            extras["log"] = {
                "success": success[dones].float(),
                "episode_length": self.episode_length_buf[dones].float(),
            }
        self._restart(dones)
        self._obs = self._observe()
        return self._obs, rewards.float(), dones, extras

    def _restart(self, which: torch.Tensor) -> None:
        """New episodes where ``which`` [num_envs] bool is set (draws for every env, deterministically)."""
        draw = torch.rand(2, self.num_envs, generator=self.generator, device=self.device)
        self.goal_distance = torch.where(which, 0.5 + 1.5 * draw[0], self.goal_distance)
        self.goal_heading = torch.where(which, (2 * draw[1] - 1) * math.pi, self.goal_heading)
        self.prev_action = torch.where(which[:, None], 0.0, self.prev_action)
        self.episode_length_buf = torch.where(which, 0, self.episode_length_buf)

    def _observe(self) -> TensorDict:
        depth = torch.rand(self.num_envs, 1, self.height, self.width, generator=self.generator, device=self.device)
        state = torch.cat(
            [
                self.goal_distance[:, None],
                torch.cos(self.goal_heading)[:, None],
                torch.sin(self.goal_heading)[:, None],
                self.prev_action,
            ],
            dim=1,
        )
        return TensorDict({"depth": depth, "state": state}, batch_size=[self.num_envs], device=self.device)
