"""Navigation policies: environments (``policies.envs``), networks (``policies.models``), PPO training
(``policies.train``), evaluation (``policies.evaluate``) and the ``policies`` command line.

:class:`Agent` (``policies.agent``) is a trained run as ``reset()`` / ``act(depth_m, goal)`` in SI
units. Names are imported on first use, so ``import policies`` stays light.
"""

from scenekit.lazy import lazy_exports

_LAZY = {
    "Agent": "policies.agent",
    "AgentError": "policies.agent",
}
__all__ = sorted(_LAZY)

__getattr__ = lazy_exports(__name__, _LAZY)
