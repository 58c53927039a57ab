"""The policy network: depth encoders, the recurrent actor-critic and its export.

- :mod:`policies.models.encoders` - :class:`ResNetEncoder` (the paper's), :class:`NatureCNN`, :func:`build_encoder`;
- :mod:`policies.models.actor_critic` - :class:`DepthLSTMModel` (encoder + LSTM + Gaussian actor and
  critic heads) and :class:`SharedCritic` (its value head as rsl-rl's critic);
- :mod:`policies.models.export` - :class:`DeterministicPolicy`, :func:`export_policy` (TorchScript).
"""

from policies.config import ENCODERS, PRECISIONS
from policies.models.actor_critic import DepthLSTMModel, ImageAugment, SharedCritic, native_bf16
from policies.models.encoders import ModelError, NatureCNN, ResNetEncoder, build_encoder
from policies.models.export import DeterministicPolicy, export_policy

__all__ = [
    "ENCODERS",
    "PRECISIONS",
    "DepthLSTMModel",
    "DeterministicPolicy",
    "ImageAugment",
    "ModelError",
    "NatureCNN",
    "ResNetEncoder",
    "SharedCritic",
    "build_encoder",
    "export_policy",
    "native_bf16",
]
