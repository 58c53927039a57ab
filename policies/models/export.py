"""Export of a trained policy: :class:`DeterministicPolicy`, :func:`export_policy` (TorchScript),
:func:`export_onnx` (ONNX) and :func:`load_checkpoint_model` (a run's checkpoint as a network).

rsl-rl's own RNN export would drop the encoder; this module keeps the whole network (image augment's
evaluation transform, encoder, LSTM, actor head) and returns the Gaussian mean (zero velocities, the
stop, where a learned stop head gives p >= 0.5).
"""

from __future__ import annotations

import contextlib
import copy
import json
import os
from pathlib import Path
from typing import Mapping

import torch
from torch import nn

from policies.models.actor_critic import DepthLSTMModel
from policies.models.distributions import deterministic_stop_action

__all__ = ["DeterministicPolicy", "export_onnx", "export_policy", "load_checkpoint_model"]

#: The name of the JSON metadata inside exported files (TorchScript extra file / ONNX metadata key).
METADATA_NAME = "dynnav.json"


class DeterministicPolicy(nn.Module):
    """Export module: ``(depth, state, hidden) -> (mean action, new hidden)``, independent copies.

    ``depth`` : [B, C, H, W] float in [0, 1], the environment's frame (the image augment's evaluation
    transform, e.g. the center crop, is applied inside); ``state`` : [B, D] flat observations in the
    model's group order; ``hidden`` : [2, num_layers, B, rnn_hidden_dim] stacked LSTM (h, c), zeros
    at an episode start (:meth:`initial_hidden`). Returns actions [B, output_dim] in the policy's
    units (the environment clips to [-1, 1]) and the next hidden state.
    """

    def __init__(self, model: DepthLSTMModel) -> None:
        super().__init__()
        self.image_augment = copy.deepcopy(model.image_augment)
        if self.image_augment is not None:
            self.image_augment.eval()
        self.encoder = copy.deepcopy(model.encoder)
        self.visual_fc = copy.deepcopy(model.visual_fc)
        self.state_fc = copy.deepcopy(model.state_fc)
        self.lstm = copy.deepcopy(model.rnn.rnn)
        self.actor_head = copy.deepcopy(model.actor_head)
        self.tanh_mean = model.action_mean == "tanh"
        self.stop_head = copy.deepcopy(model.stop_head)  # None without a learned stop
        self.depth_shape = model.depth_shape
        self.state_dim = model.state_dim
        self.eval()

    def forward(
        self, depth: torch.Tensor, state: torch.Tensor, hidden: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """One deterministic step; see the class docstring for shapes."""
        if self.image_augment is not None:
            depth = self.image_augment(depth)
        features = torch.cat([self.visual_fc(self.encoder(depth)), self.state_fc(state)], dim=-1)
        out, (h, c) = self.lstm(features.unsqueeze(0), (hidden[0], hidden[1]))
        latent = out.squeeze(0)
        mean = self.actor_head(latent)
        if self.tanh_mean:
            mean = torch.tanh(mean)
        if self.stop_head is not None:
            mean = deterministic_stop_action(mean, self.stop_head(latent))
        return mean, torch.stack([h, c])

    def initial_hidden(self, batch_size: int) -> torch.Tensor:
        """Zero LSTM state [2, num_layers, batch_size, rnn_hidden_dim] on the module's device."""
        weight = self.actor_head.weight
        return weight.new_zeros(2, self.lstm.num_layers, batch_size, self.lstm.hidden_size)


def export_policy(model: DepthLSTMModel, path: str | Path, metadata: Mapping | None = None) -> torch.jit.ScriptModule:
    """Trace :class:`DeterministicPolicy` of ``model`` on CPU and save it to ``path`` (TorchScript).

    Load with ``torch.jit.load(path)`` (torch alone: no dynnav, no rsl-rl); call
    ``policy(depth, state, hidden)`` as :class:`DeterministicPolicy`. Tracing records the augment's
    evaluation transform. ``metadata`` (JSON-able) is stored as the extra file ``dynnav.json``
    (``torch.jit.load(path, _extra_files={"dynnav.json": ""})``). The file is written whole or not at
    all (a temporary beside it, renamed), as by :func:`export_onnx`.
    """
    policy = DeterministicPolicy(model).cpu()
    example = (torch.rand(1, *policy.depth_shape), torch.zeros(1, policy.state_dim), policy.initial_hidden(1))
    with torch.no_grad():
        traced = torch.jit.trace(policy, example)
    extra = {} if metadata is None else {METADATA_NAME: json.dumps(dict(metadata), sort_keys=True)}
    with _replaced_whole(path) as temporary:
        traced.save(str(temporary), _extra_files=extra)
    return traced


def export_onnx(model: DepthLSTMModel, path: str | Path, metadata: Mapping | None = None) -> Path:
    """Export :class:`DeterministicPolicy` of ``model`` to ``path`` as ONNX (opset 18, batch 1, one file).

    The file runs with onnxruntime alone: inputs ``depth`` [1, C, H, W], ``state`` [1, D] and ``hidden``
    [2, num_layers, 1, rnn_hidden_dim] float32; outputs ``action`` [1, output_dim] and ``hidden_out``
    (feed it back as the next ``hidden``; zeros at an episode start). ``metadata`` (JSON-able) is
    stored under the model's metadata key ``dynnav.json``. Exporting needs the ``onnx`` extra (torch's
    exporter uses onnxscript and onnx).
    """
    try:
        import onnx
    except ImportError:
        raise ImportError("ONNX export needs onnx and onnxscript: pip install 'dynnav[onnx]'") from None
    import logging
    import warnings

    policy = DeterministicPolicy(model).cpu()
    example = (torch.rand(1, *policy.depth_shape), torch.zeros(1, policy.state_dim), policy.initial_hidden(1))
    path = Path(path)
    registry = logging.getLogger("torch.onnx._internal.exporter._registration")  # "torchvision is not installed"
    level = registry.level
    registry.setLevel(logging.ERROR)
    try:
        with warnings.catch_warnings(), torch.no_grad():
            warnings.simplefilter("ignore")  # the exporter's notes on the LSTM's flat weights and pytree internals
            program = torch.onnx.export(
                policy,
                example,
                input_names=["depth", "state", "hidden"],
                output_names=["action", "hidden_out"],
                opset_version=18,
                dynamo=True,
                external_data=False,
                verbose=False,
            )
    finally:
        registry.setLevel(level)
    proto = program.model_proto
    if metadata is not None:
        entry = proto.metadata_props.add()
        entry.key, entry.value = METADATA_NAME, json.dumps(dict(metadata), sort_keys=True)
    with _replaced_whole(path) as temporary:
        onnx.save_model(proto, str(temporary))
    return path


@contextlib.contextmanager
def _replaced_whole(path: str | Path):
    """Yields a temporary ``.STEM.PID.tmp.SUFFIX`` beside ``path`` to write (the suffix kept: onnx picks the
    format by it); renamed onto ``path`` when the block ends, removed when it raises (an interrupted
    export leaves no partial file, and an older file at ``path`` stays whole)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        yield temporary
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def load_checkpoint_model(
    checkpoint: str | Path, model: Mapping, augment: str = "none", depth_size: int = 64
) -> DepthLSTMModel:
    """The network of a run's checkpoint (``model_XXXX.pt``), in evaluation mode, on CPU.

    Parameters
    ----------
    checkpoint : the checkpoint file (rsl-rl's, ``actor_state_dict`` inside).
    model : the run's ``ModelConfig`` fields (``config.yaml`` ``train.model``).
    augment : the run's augment spec (its image part sizes the encoder; its evaluation transform,
        e.g. the center crop, is applied inside the network).
    depth_size : the depth frame side the run trained on, pixels.
    """
    from tensordict import TensorDict

    from augment import parse_stack
    from policies.config import OBS_GROUPS, ModelConfig
    from policies.errors import CheckpointError
    from policies.train.checkpoints import read_checkpoint

    saved = read_checkpoint(checkpoint)  # CheckpointError naming a corrupt file
    image = parse_stack(augment, total_steps=1).image
    obs = TensorDict({"depth": torch.zeros(1, 1, depth_size, depth_size), "state": torch.zeros(1, 5)}, batch_size=[1])
    groups = {"actor": list(OBS_GROUPS), "critic": list(OBS_GROUPS)}
    kwargs = ModelConfig(**model).model_kwargs()
    network = DepthLSTMModel(obs, groups, "actor", 2, **kwargs, image_augment=image if image.operators else None)
    try:
        network.load_state_dict(saved["actor_state_dict"])
    except (RuntimeError, KeyError, ValueError) as error:
        first = str(error).splitlines()[0]
        raise CheckpointError(f"{checkpoint}: checkpoint does not fit the run's model ({first})") from None
    return network.eval()
