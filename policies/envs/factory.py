"""The picklable ``make_env(index)`` a :class:`policies.envs.vec_env.VecNavEnv` calls in its workers.

Kept in a module of its own that imports nothing heavy: VecNavEnv's fork server preloads the
factory's module, and worker processes need NavEnv (numpy, pybullet, open3d), not torch.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ShardedEnvFactory:
    """``make_env(index)``: a NavEnv of env ``offset + index`` of ``count`` (``NavEnvConfig.shard``).

    Each env gets every ``count``-th scene (all scenes when there are fewer scenes than envs) and a
    scene schedule of its own. Under torchrun, process ``rank`` uses ``offset = rank * num_envs``
    and ``count = world_size * num_envs``, so scenes spread over every env of every process.

    Attributes
    ----------
    config : policies.envs.nav_env.NavEnvConfig, the shared config.
    offset : int >= 0, global index of this process's first env.
    count : int >= 1, envs of all processes.
    """

    config: object
    offset: int
    count: int

    def __call__(self, index: int):
        from policies.envs import NavEnv

        return NavEnv(self.config.shard(self.offset + int(index), self.count))
