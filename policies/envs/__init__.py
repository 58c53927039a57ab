"""Navigation environments: :class:`NavEnv` (one env: scenes, pybullet world, depth camera, pedestrians,
task) built from a picklable :class:`NavEnvConfig`, and the vectorized wrapper in ``vec_env``.

Modules: ``config`` (NavEnvConfig), ``scenes`` (the scenes of a split, navmesh caches, evaluation
episodes, env configs), ``factory`` (the picklable ``make_env`` of the training envs), ``proxy`` (the
static collision proxy), ``world`` (sliding motion), ``tasks`` (reward, success, metrics),
``episode_source`` (scenes and episodes), ``interactive`` (InteractiveNav's objects: catalog,
settings, drawing), ``placement`` (their placement along the shortest path), ``push_world`` (their
pybullet dynamics), ``dynamic_robot`` / ``dynamic_world`` (``sim="dynamic"``: the wheeled LoCoBot in
pybullet), ``challenge`` (the iGibson 2021 camera, STL, PSC), ``pybullet_camera`` (a pybullet
``DepthSource``), ``nav_env`` (the environment), ``vec_env`` / ``workers`` (worker processes), ``fake``
(a cheap synthetic VecEnv for tests and benches).

Names are imported on first use, so ``policies.envs.tasks`` or ``policies.envs.scenes`` load
without pybullet or open3d.
"""

from scenekit.lazy import lazy_exports

_LAZY = {
    "NavEnv": "policies.envs.nav_env",
    "NavEnvConfig": "policies.envs.config",
    "NavEnvError": "policies.envs.config",
    "InteractiveSettings": "policies.envs.interactive",
    "TASKS": "policies.envs.tasks",
    "TaskSettings": "policies.envs.tasks",
    "WorldSettings": "policies.envs.world",
    "VecNavEnv": "policies.envs.vec_env",
}
__all__ = sorted(_LAZY)

__getattr__ = lazy_exports(__name__, _LAZY)
