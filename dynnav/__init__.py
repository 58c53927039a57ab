"""dynnav for users of other libraries: ``import dynnav`` registers the Gymnasium environments.

::

    import gymnasium
    import dynnav  # registers dynnav/PointNav-v0, dynnav/SocialNav-v0, dynnav/InteractiveNav-v0

    env = gymnasium.make("dynnav/PointNav-v0", scenes="procgen-mini", split="train", augment="dyn:6")

The environments are :class:`policies.envs.gym.GymNavEnv` (needs the ``gym`` extra: gymnasium). The
project itself lives in ``scenekit``, ``crowd``, ``augment`` and ``policies``; this package only
points Gymnasium at them (it is imported by nothing else).
"""

from policies.envs.gym import ENV_IDS, GymNavEnv, register_envs

__all__ = ["ENV_IDS", "GymNavEnv", "register_envs"]
