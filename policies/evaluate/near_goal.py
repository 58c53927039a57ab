"""What a deterministic policy does near the goal: its actions against the goal sensor, step by step.

The paper's stop is both velocities inside +-10% of their maximum (the "stop box"). An agent that
reaches the goal and does not stop either keeps its linear velocity up (it drives through or around
the goal) or keeps turning (its angular velocity follows the goal heading, which swings near the
goal). :func:`near_goal_profile` tells the two apart from the steps of evaluation episodes:

- per bin of goal distance (the state's first entry, meters): the mean linear and angular action
  (clipped to [-1, 1], as the env applies them), the share of steps inside the box on each axis and
  on both, the mean |goal heading| (degrees) and the correlation of the angular action with the
  heading (positive: it turns towards the goal);
- an agent that orbits the goal shows |linear| and |angular| near 1 and |heading| near 90 degrees at
  0.2-0.5 m (full speed and full turn make a circle of radius 0.05 m / 0.157 rad = 0.32 m a step).

:func:`record_steps` runs episodes of a fixed episode file with a :class:`PolicySpec` (as
``policies eval`` does, deterministic) and returns the arrays; ``tools/near_goal.py`` is the command.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from policies.evaluate.episodes import PolicySpec, run_episodes
from policies.evaluate.run import distance_bins

DISTANCE_BINS = (0.0, 0.2, 0.5, 1.0)
"""Lower edges of :func:`near_goal_profile`'s goal-distance bins, meters (the last is open): inside
the paper's 0.2 m success radius, just outside it, and the approach."""

STOP_BOX = 0.1
"""Half-width of the paper's stop box in normalized action units (10% of each maximum speed)."""


def record_steps(spec: PolicySpec, env_config, indices: Sequence[int], seed: int = 0) -> dict[str, np.ndarray]:
    """Run episodes ``indices`` of ``env_config.episodes`` as ``policies eval`` does
    (:func:`~policies.evaluate.episodes.run_episodes`, one NavEnv in this process), recording each step.

    Returns ``distance`` (T,) goal distance the policy saw, meters; ``heading`` (T,) goal heading it
    saw, radians (0: straight ahead, positive to the left); ``actions`` (T, 2) its actions (linear,
    angular) as output, normalized units; and ``terminations`` (one string per episode).
    """
    states, actions = [], []

    def observe(obs, action):
        states.append(np.asarray(obs["state"][:3], dtype=np.float64))
        actions.append(np.asarray(action, dtype=np.float64)[:2])

    records = run_episodes(spec, env_config, indices, seed, observe=observe)
    states = np.asarray(states).reshape(-1, 3)
    return {
        "distance": states[:, 0],
        "heading": np.arctan2(states[:, 2], states[:, 1]),
        "actions": np.asarray(actions).reshape(-1, 2),
        "terminations": np.asarray([str(r.get("termination")) for r in records]),
    }


def near_goal_profile(
    distance: np.ndarray, heading: np.ndarray, actions: np.ndarray, edges: Sequence[float] = DISTANCE_BINS
) -> dict[str, dict[str, float]]:
    """The per-bin figures of the module docstring: ``{bin name: {figure: value}}``.

    Parameters
    ----------
    distance : (T,) goal distance, meters; heading : (T,) goal heading, radians;
    actions : (T, 2) linear and angular actions, normalized units (clipped to [-1, 1] here).
    edges : lower bin edges, meters; bins ``[edges[k], edges[k + 1])``, the last open. Empty bins are
        left out.

    Figures: ``steps``, ``linear`` / ``angular`` (mean clipped action), ``abs_linear`` /
    ``abs_angular``, ``linear_in_box`` / ``angular_in_box`` / ``in_box`` (shares of steps),
    ``abs_heading_deg``, ``angular_heading_corr`` (NaN with fewer than 3 steps or no spread).
    """
    distance, heading = np.asarray(distance, np.float64), np.asarray(heading, np.float64)
    actions = np.clip(np.asarray(actions, np.float64).reshape(-1, 2), -1.0, 1.0)
    if not (len(distance) == len(heading) == len(actions)):
        lengths = f"{len(distance)}, {len(heading)}, {len(actions)}"
        raise ValueError(f"distance, heading and actions differ in length: {lengths}")
    profile = {}
    for name, inside in distance_bins(distance, edges):
        linear, angular, towards = actions[inside, 0], actions[inside, 1], heading[inside]
        linear_in, angular_in = np.abs(linear) < STOP_BOX, np.abs(angular) < STOP_BOX
        spread = inside.sum() >= 3 and angular.std() > 0 and towards.std() > 0
        profile[name] = {
            "steps": int(inside.sum()),
            "linear": float(linear.mean()),
            "angular": float(angular.mean()),
            "abs_linear": float(np.abs(linear).mean()),
            "abs_angular": float(np.abs(angular).mean()),
            "linear_in_box": float(linear_in.mean()),
            "angular_in_box": float(angular_in.mean()),
            "in_box": float((linear_in & angular_in).mean()),
            "abs_heading_deg": float(np.degrees(np.abs(towards)).mean()),
            "angular_heading_corr": float(np.corrcoef(angular, towards)[0, 1]) if spread else math.nan,
        }
    return profile
