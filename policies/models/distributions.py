"""Action distributions of :class:`policies.models.DepthLSTMModel` beyond rsl-rl's Gaussian.

:class:`GaussianStopDistribution` (the ``cpu`` preset's ``stop_prob > 0``; beyond the paper): a
mixture of a learned *stop* event and the paper's 2-D velocity Gaussian,

    with probability p(s) = sigmoid(stop logit(s)):  action = (0, 0)          (stop)
    otherwise:                                       action ~ N(mean(s), std)  (velocities)

The stop action reaches the environment as zero velocities, which is inside the paper's stop box
(both |a| below 10% of the maximum), so the task, its success criterion and the environment are the
paper's; only the policy gets a dedicated, directly learned probability of stopping instead of the
box's ~0.6%-per-step lottery under a unit Gaussian (``results/learning/diagnosis.md``). A Gaussian
draw inside the box still stops, as in the paper.

The stored action identifies the branch: exactly ``(0, 0)`` is a stop (a Gaussian draw is exactly
zero in every dimension with probability zero), so rsl-rl's storage and PPO keep their
``[num_envs, num_actions]`` actions. Probabilities are those of the mixture:

- ``log_prob(a) = log p`` for a stop, ``log(1 - p) + log N(a; mean, std)`` otherwise;
- ``entropy = H(Bernoulli(p)) + (1 - p) H(N)`` (disjoint supports);
- ``KL(old || new) = KL(Bern(p_old) || Bern(p_new)) + (1 - p_old) KL(N_old || N_new)``;
- deterministic output (evaluation, export): ``(0, 0)`` where ``p >= 0.5``, else the mean.

``params`` is ``(mean, std, p)`` with ``p`` shaped ``[..., 1]`` like the other two's leading
dimensions, so rsl-rl's storage and minibatch slicing handle it as they handle mean and std.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from rsl_rl.modules.distribution import GaussianDistribution
from torch.distributions import Normal

__all__ = ["GaussianStopDistribution", "ScaledLogStdGaussian", "deterministic_stop_action", "stop_logit_bias"]


class ScaledLogStdGaussian(GaussianDistribution):
    """rsl-rl's state-independent Gaussian with ``log std = scale x log_std_param`` (``ModelConfig.log_std_scale``).

    Adam moves every parameter by about its learning rate per step, so the scale makes the log std
    learn ``scale`` times faster than the network's weights, whatever the schedule. The parameter
    starts at ``log(init_std) / scale``; the std's clamp range is rsl-rl's, its floor raised to
    ``min_std`` when that is > 0 (``ModelConfig.min_std``; below it the std gets no gradient).
    ``scale = 1``, ``min_std = 0`` is rsl-rl's ``GaussianDistribution(std_type="log")`` exactly.
    """

    def __init__(self, output_dim: int, init_std: float = 1.0, scale: float = 1.0, min_std: float = 0.0) -> None:
        super().__init__(output_dim, init_std=init_std, std_type="log")
        if not scale > 0:
            raise ValueError(f"ScaledLogStdGaussian: scale must be > 0, got {scale}")
        if not 0 <= min_std < init_std:
            raise ValueError(f"ScaledLogStdGaussian: min_std must be in [0, init_std {init_std}), got {min_std}")
        if min_std > 0:
            self.log_std_range = [max(self.log_std_range[0], math.log(min_std)), self.log_std_range[1]]
        self.scale = float(scale)
        with torch.no_grad():
            self.log_std_param.div_(self.scale)

    def update(self, mlp_output: torch.Tensor) -> None:
        """The distribution N(mean = ``mlp_output``, std = exp(clamp(scale x log_std_param)))."""
        log_std = (self.scale * self.log_std_param).clamp(self.log_std_range[0], self.log_std_range[1])
        self._distribution = Normal(mlp_output, torch.exp(log_std))


def stop_logit_bias(stop_prob: float) -> float:
    """The stop head's initial bias for an initial stop probability ``stop_prob`` in (0, 1)."""
    return math.log(stop_prob / (1.0 - stop_prob))


def deterministic_stop_action(mean: torch.Tensor, stop_logit: torch.Tensor) -> torch.Tensor:
    """``[..., A]`` deterministic actions: zeros where ``stop_logit`` ``[..., 1]`` >= 0 (p >= 0.5), else ``mean``."""
    return torch.where(stop_logit >= 0, torch.zeros_like(mean), mean)


class GaussianStopDistribution(GaussianDistribution):
    """The stop / velocity mixture of the module docstring (state-independent log std, like the paper's head).

    Parameters
    ----------
    output_dim : velocity dimensions (2: linear, angular, in [-1, 1] after the env's clip).
    init_std : initial velocity standard deviation, > 0, learned in log space.
    """

    def __init__(self, output_dim: int, init_std: float = 1.0) -> None:
        super().__init__(output_dim, init_std=init_std, std_type="log")
        self._stop_logit: torch.Tensor | None = None

    def update(self, mlp_output: torch.Tensor, stop_logit: torch.Tensor | None = None) -> None:
        """Set the distribution from the mean ``[..., A]`` and the stop logit ``[..., 1]``."""
        if stop_logit is None:
            raise ValueError("GaussianStopDistribution.update needs the stop logit")
        super().update(mlp_output)
        self._stop_logit = stop_logit

    @property
    def stop_prob(self) -> torch.Tensor:
        """``[..., 1]`` probability of the stop action."""
        return torch.sigmoid(self._stop_logit)

    def sample_with(self, noise: torch.Tensor, uniform: torch.Tensor) -> torch.Tensor:
        """A draw from standard-normal ``noise`` ``[..., A]`` and ``uniform`` ``[..., 1]`` in [0, 1)."""
        velocities = self.mean + self.std * noise
        return torch.where(uniform < self.stop_prob, torch.zeros_like(velocities), velocities)

    def sample(self) -> torch.Tensor:
        """A draw from torch's global generator (the model draws from its own: :meth:`sample_with`)."""
        return self.sample_with(torch.randn_like(self.mean), torch.rand_like(self._stop_logit))

    @staticmethod
    def is_stop(outputs: torch.Tensor) -> torch.Tensor:
        """``[...]`` bool: the action is the stop branch's exact ``(0, 0)``."""
        return (outputs == 0).all(dim=-1)

    @property
    def entropy(self) -> torch.Tensor:
        """``H(Bernoulli(p)) + (1 - p) H(N)`` per sample ``[...]``."""
        logit = self._stop_logit.squeeze(-1)
        p = torch.sigmoid(logit)
        bernoulli = F.softplus(logit) - p * logit  # -p log p - (1 - p) log(1 - p)
        return bernoulli + (1.0 - p) * self._distribution.entropy().sum(dim=-1)

    @property
    def params(self) -> tuple[torch.Tensor, ...]:
        """``(mean, std, p)``; ``p`` is ``[..., 1]``."""
        return (self.mean, self.std, self.stop_prob)

    def log_prob(self, outputs: torch.Tensor) -> torch.Tensor:
        """Log-probability of ``outputs`` ``[..., A]`` under the mixture (``[...]``)."""
        logit = self._stop_logit.squeeze(-1)
        velocity = F.logsigmoid(-logit) + self._distribution.log_prob(outputs).sum(dim=-1)
        return torch.where(self.is_stop(outputs), F.logsigmoid(logit), velocity)

    def kl_divergence(self, old_params: tuple[torch.Tensor, ...], new_params: tuple[torch.Tensor, ...]) -> torch.Tensor:
        """KL(old || new) of two mixtures given as ``(mean, std, p)``."""
        old_mean, old_std, old_p = old_params
        new_mean, new_std, new_p = new_params
        eps = 1e-7
        old_p, new_p = old_p.squeeze(-1).clamp(eps, 1 - eps), new_p.squeeze(-1).clamp(eps, 1 - eps)
        bernoulli = old_p * torch.log(old_p / new_p) + (1 - old_p) * torch.log((1 - old_p) / (1 - new_p))
        gaussian = torch.distributions.kl_divergence(Normal(old_mean, old_std), Normal(new_mean, new_std)).sum(dim=-1)
        return bernoulli + (1 - old_p) * gaussian
