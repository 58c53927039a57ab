"""A deployable agent: a trained run as ``reset()`` / ``act(depth, goal)`` in SI units, and its export.

The iGibson challenge's agent (``reset()``, ``act(observations)``) is the model: a robot or another
simulator gives what its sensors measure and gets velocities back; everything the network needs in
between (resizing, clipping and normalizing the depth, the goal as cos / sin, the previous action,
the LSTM state, the action scaling and the stop) happens inside :class:`Agent`::

    from policies import Agent

    agent = Agent.load("runs/dyn6")             # the run's selected (else newest) checkpoint
    agent.reset()                                # at every episode start
    linear, angular = agent.act(depth_m, (distance_m, heading_rad))   # m/s, rad/s

:func:`export_run` writes the same network as a file that runs without dynnav or rsl-rl
(``policies export RUN --format torchscript|onnx --out FILE``): TorchScript (torch alone) or ONNX
(onnxruntime alone), inputs as :class:`policies.models.export.DeterministicPolicy` (normalized depth,
state, explicit LSTM state), with the conversions of this module written into the file's
``dynnav.json`` metadata (:func:`deployment_metadata`).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from policies.errors import UsageError
from policies.evaluate.request import resolve_run

__all__ = ["EXPORT_FORMATS", "Agent", "AgentError", "deployment_metadata", "export_run"]

EXPORT_FORMATS = ("torchscript", "onnx")


class AgentError(ValueError):
    """A bad ``act`` input: the message names the argument, the expected and the received value."""


def _env_facts(depth_size: int):
    """The NavEnvConfig a run's environments had (``policies.envs.scenes.nav_env_config``): camera, robot, stop."""
    from policies.envs.config import NavEnvConfig
    from scenekit.render.depth import DepthSensorSettings

    return NavEnvConfig(depth=DepthSensorSettings(width=depth_size, height=depth_size, num_threads=1))


def deployment_metadata(run, checkpoint: str | Path, policy) -> dict:
    """What a robot-side program needs to feed an exported file: shapes, units and conversions.

    ``run`` : the RunConfig; ``policy`` : its :class:`~policies.models.export.DeterministicPolicy`.
    """
    env = _env_facts(run.depth_size)
    depth, robot = env.depth, env.robot
    lstm = policy.lstm
    return {
        "format": "dynnav-policy/1",
        "checkpoint": Path(checkpoint).name,
        "task": run.task,
        "preset": run.preset,
        "augment": run.augment,
        "depth_shape": [1, *policy.depth_shape],
        "state_shape": [1, policy.state_dim],
        "hidden_shape": [2, lstm.num_layers, 1, lstm.hidden_size],
        "min_depth_m": depth.min_depth,
        "max_depth_m": depth.max_depth,
        "camera_hfov_deg": depth.hfov_deg,
        "max_linear_speed_m_s": robot.max_linear_speed,
        "max_angular_speed_rad_s": robot.max_angular_speed,
        "stop_threshold": env.stop_threshold,
        "control_period_s": env.step_seconds,
        "inputs": {
            "depth": "z-depth (clip(d_m, min_depth_m, max_depth_m) - min_depth_m) / (max_depth_m - min_depth_m); "
            "1 = far or no return; square camera of camera_hfov_deg",
            "state": "[goal distance m, cos(goal heading), sin(goal heading), previous linear action, previous "
            "angular action]; heading rad, agent frame, counter-clockwise from forward; previous actions "
            "clipped to [-1, 1], 0 at an episode start",
            "hidden": "LSTM (h, c) stacked; zeros at an episode start, then the previous call's hidden output",
        },
        "outputs": {
            "action": "[linear, angular]: clip to [-1, 1]; x max_linear_speed_m_s, x max_angular_speed_rad_s; "
            "both |a| < stop_threshold is the stop (send zero velocities, the episode ends)",
        },
    }


class Agent:
    """A trained policy acting in SI units (module docstring); one episode at a time.

    Parameters
    ----------
    model : policies.models.DepthLSTMModel
        The network (evaluation mode; :func:`policies.models.export.load_checkpoint_model`).
    depth_size : int
        The depth frame side it was trained on, pixels.
    device : str
        "cpu" (default) or "cuda" / "cuda:N".

    Attributes
    ----------
    stopped : bool
        The last :meth:`act` was the stop (it returned zero velocities; the task counts the episode
        as ended there).
    last_action : (float, float)
        The last action in the policy's units, clipped to [-1, 1] (linear, angular; what the
        training environment received and what the next step's state holds as the previous action).
    metadata : dict
        The run's conversions (:func:`deployment_metadata`), after :meth:`load` ({} otherwise).
    checkpoint : Path or None
        The checkpoint file, after :meth:`load`.
    """

    def __init__(self, model, depth_size: int, device: str = "cpu") -> None:
        import torch

        from policies.models.export import DeterministicPolicy

        self._torch = torch
        self.device = torch.device(device)
        self.policy = DeterministicPolicy(model).to(self.device)
        env = _env_facts(depth_size)
        self._depth_range = (float(env.depth.min_depth), float(env.depth.max_depth))
        self._speeds = (float(env.robot.max_linear_speed), float(env.robot.max_angular_speed))
        self._stop = float(env.stop_threshold)
        self.depth_shape = tuple(self.policy.depth_shape)
        self.metadata: dict = {}
        self.checkpoint: Path | None = None
        self.reset()

    @classmethod
    def load(cls, run_or_checkpoint: str | Path, checkpoint: str = "auto", device: str = "cpu") -> Agent:
        """The agent of a run folder (its ``checkpoint``: auto = selected.json, else the newest) or of a
        checkpoint file ``RUN/checkpoints/model_XXXX.pt``.

        Raises
        ------
        UsageError
            No such run or checkpoint (:func:`resolve_run`).
        """
        import dataclasses

        from policies.models.export import load_checkpoint_model

        _, run, chosen = resolve_run(run_or_checkpoint, checkpoint)
        model = load_checkpoint_model(chosen, dataclasses.asdict(run.train.model), run.augment, run.depth_size)
        agent = cls(model, run.depth_size, device)
        agent.metadata = deployment_metadata(run, chosen, agent.policy)
        agent.checkpoint = Path(chosen)
        return agent

    def reset(self) -> None:
        """Start an episode: zero LSTM state, zero previous action."""
        self._hidden = self.policy.initial_hidden(1)
        self.last_action = (0.0, 0.0)
        self.stopped = False

    def act(self, depth_m: np.ndarray, goal: tuple[float, float]) -> tuple[float, float]:
        """One control step (0.1 s in training): velocities for the current observation.

        Parameters
        ----------
        depth_m : (H, W) float
            Egocentric z-depth, meters (any size: resized to the training frame by area averaging;
            the field of view must be the training camera's, 90 deg square). NaN and inf read as
            "no return" (far); values are clipped to the camera's 0-10 m range.
        goal : (distance_m, heading_rad)
            The goal relative to the agent: horizontal distance, meters (>= 0), and heading, radians,
            counter-clockwise from straight ahead (z up, right-handed).

        Returns
        -------
        (linear_m_s, angular_rad_s)
            Forward speed (m/s, negative backwards, |.| <= 0.5) and turn rate (rad/s,
            counter-clockwise, |.| <= pi/2); (0.0, 0.0) with :attr:`stopped` set when the policy stops.
        """
        torch = self._torch
        depth = np.asarray(depth_m, dtype=np.float32)
        if depth.ndim != 2 or min(depth.shape) < 1:
            raise AgentError(f"depth_m must be an (H, W) array of meters, got shape {depth.shape}")
        try:
            distance, heading = (float(v) for v in goal)
        except (TypeError, ValueError):
            raise AgentError(f"goal must be (distance_m, heading_rad), got {goal!r}") from None
        if not (math.isfinite(distance) and math.isfinite(heading)) or distance < 0:
            raise AgentError(f"goal must be a finite distance >= 0 m and heading in rad, got {goal!r}")
        low, high = self._depth_range
        depth = np.where(np.isfinite(depth), depth, high)
        normalized = (np.clip(depth, low, high) - low) / (high - low)
        frame = torch.from_numpy(np.ascontiguousarray(normalized, dtype=np.float32))[None, None]
        height, width = self.depth_shape[1:]
        if frame.shape[2:] != (height, width):
            frame = torch.nn.functional.interpolate(frame, size=(height, width), mode="area")
        previous = self.last_action
        state = torch.tensor([[distance, math.cos(heading), math.sin(heading), *previous]], dtype=torch.float32)
        with torch.inference_mode():
            action, self._hidden = self.policy(frame.to(self.device), state.to(self.device), self._hidden)
        linear, angular = (min(max(float(v), -1.0), 1.0) for v in action[0].cpu())
        self.last_action = (linear, angular)
        self.stopped = abs(linear) < self._stop and abs(angular) < self._stop
        if self.stopped:
            return 0.0, 0.0
        return linear * self._speeds[0], angular * self._speeds[1]


def export_run(target: str | Path, format: str, out: str | Path, checkpoint: str = "auto") -> Path:
    """Export a run's (or a checkpoint's) policy to ``out`` as ``format`` (one of :data:`EXPORT_FORMATS`).

    TorchScript: ``torch.jit.load(out)``; ONNX: ``onnxruntime.InferenceSession(out)``; both take
    ``(depth, state, hidden)`` and return ``(action, hidden)`` (:mod:`policies.models.export`), with
    :func:`deployment_metadata` inside. Returns the written path.
    """
    import dataclasses
    import warnings

    import torch

    from policies.models.export import DeterministicPolicy, export_onnx, export_policy, load_checkpoint_model

    if format not in EXPORT_FORMATS:
        raise UsageError(f"unknown export format {format!r}; valid: {', '.join(EXPORT_FORMATS)}")
    _, run, chosen = resolve_run(target, checkpoint)
    model = load_checkpoint_model(chosen, dataclasses.asdict(run.train.model), run.augment, run.depth_size)
    metadata = deployment_metadata(run, chosen, DeterministicPolicy(model))
    with warnings.catch_warnings():  # the tracer's notes on shape checks it records as constants
        warnings.simplefilter("ignore", torch.jit.TracerWarning)
        warnings.simplefilter("ignore", DeprecationWarning)
        if format == "torchscript":
            export_policy(model, out, metadata)
        else:
            export_onnx(model, out, metadata)
    return Path(out)
