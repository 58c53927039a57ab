"""Learning diagnostics of a rollout, from rsl-rl's storage before the update (issue 13's signals).

:func:`rollout_diagnostics` reads what the rollout stored (the Gaussian's mean and std per step,
the observations, values and returns) and returns the figures that showed why the cpu preset
learned weakly and never stopped (``results/learning/diagnosis.md``):

- ``std_linear`` / ``std_angular``: the action std (mean over steps);
- ``mean_saturated``: share of steps whose action mean leaves the [-1, 1] box the env clips to;
- ``p_stop``: mean probability per step that the sampled action is a stop (both |a| below
  ``stop_threshold``, or the learned stop of a stop head), and ``p_stop_near_goal`` on steps within
  ``near_goal`` of the goal;
- ``mean_stops_near_goal``: share of those near-goal steps whose deterministic action (the
  evaluation's: the mean, or zeros where a stop head gives p >= 0.5) is a stop;
- ``near_goal_share``: share of steps within ``near_goal`` of the goal;
- ``explained_variance``: 1 - Var(returns - values) / Var(returns).

:class:`policies.train.ppo.SharedEncoderPPO` computes them every update; the runner writes them to
TensorBoard under ``Diagnostics/`` and hands them to callbacks in ``IterationStats.diagnostics``.
"""

from __future__ import annotations

import math

import torch

__all__ = ["rollout_diagnostics"]


def _phi(x: torch.Tensor) -> torch.Tensor:
    return 0.5 * (1.0 + torch.erf(x / math.sqrt(2.0)))


def rollout_diagnostics(storage, stop_threshold: float = 0.1, near_goal: float = 0.2) -> dict[str, float]:
    """The figures of the module docstring for a filled rsl-rl ``RolloutStorage`` (empty dict if it has
    no Gaussian parameters). The goal distance is the first entry of the ``state`` observation (m)."""
    params = getattr(storage, "distribution_params", None)
    if params is None or len(params) not in (2, 3):
        return {}
    mean, std = (p.detach().float() for p in params[:2])  # [T, N, A]
    box = _phi((stop_threshold - mean) / std) - _phi((-stop_threshold - mean) / std)
    p_stop = box.prod(dim=-1)  # [T, N]
    mean_stops = (mean.abs() < stop_threshold).all(dim=-1)  # [T, N]: the deterministic action stops
    if len(params) == 3:  # a learned stop (GaussianStopDistribution): p + (1 - p) x the box
        learned = params[2].detach().float().squeeze(-1)
        p_stop = learned + (1.0 - learned) * p_stop
        mean_stops = mean_stops | (learned >= 0.5)
    out = {
        "std_linear": float(std[..., 0].mean()),
        "std_angular": float(std[..., -1].mean()),
        "mean_saturated": float((mean.abs() > 1.0).any(dim=-1).float().mean()),
        "p_stop": float(p_stop.mean()),
    }
    state = storage.observations["state"] if "state" in storage.observations.keys() else None
    if state is not None:
        near = state[..., 0] < near_goal
        out["near_goal_share"] = float(near.float().mean())
        if bool(near.any()):
            out["p_stop_near_goal"] = float(p_stop[near].mean())
            out["mean_stops_near_goal"] = float(mean_stops[near].float().mean())
    returns, values = storage.returns.float(), storage.values.float()
    variance = float(returns.var())
    out["explained_variance"] = 1.0 - float((returns - values).var()) / variance if variance > 0 else float("nan")
    return out
