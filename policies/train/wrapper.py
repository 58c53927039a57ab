"""The base of the training loop's VecEnv wrappers: everything not overridden is the wrapped env's."""

from __future__ import annotations

__all__ = ["VecEnvWrapper"]


class VecEnvWrapper:
    """Forwards attribute reads and writes to ``env`` (e.g. ``num_envs``, ``episode_length_buf``).

    Subclasses keep their own state in ``self.__dict__`` (set it there, or through ``__init__``'s
    ``own`` mapping) and override ``step`` / ``get_observations`` as they need.
    """

    def __init__(self, env, **own) -> None:
        self.__dict__.update(env=env, **own)

    def step(self, actions):
        return self.env.step(actions)

    def get_observations(self):
        return self.env.get_observations()

    def __getattr__(self, name: str):
        return getattr(self.env, name)

    def __setattr__(self, name: str, value) -> None:
        if name in self.__dict__:
            self.__dict__[name] = value
        else:  # e.g. episode_length_buf: the wrapped env's
            setattr(self.env, name, value)
