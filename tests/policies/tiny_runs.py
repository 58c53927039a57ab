"""Tiny training runs and scenes shared by the agent and export tests: a run folder with config.yaml and
checkpoints from two PPO updates on the fake VecEnv (seconds), and a small box room on disk."""

from __future__ import annotations

from pathlib import Path

from policies.config import RunConfig, merge, preset_defaults
from policies.envs.fake import FakeNavVecEnv
from policies.train import run_training
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes

TINY_MODEL = {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16}
DEPTH_SIZE = 40


def write_room(folder: Path) -> Path:
    """``folder/room.ply``: a 5 x 4 m room with a 0.8 m box in it; returns the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    write_boxes(folder / "room.ply", room(5.0, 4.0, inside=[(2.0, 1.5, 0.0, 2.8, 2.3, 0.7)]))
    return folder


def train_tiny_run(folder: Path, augment: str = "crop", model: dict | None = None) -> Path:
    """A run folder (``folder/run``) of 2 PPO updates with 2 fake envs of 40 x 40 depth; returns it."""
    data = merge(
        preset_defaults("cpu"),
        {
            "depth_size": DEPTH_SIZE,
            "workers": 0,
            "data_dir": str(folder / "data"),
            "augment": augment,
            "train": {
                "total_steps": 2 * 2 * 8,
                "num_envs": 2,
                "checkpoint_every": 1,
                "out_dir": str(folder / "run"),
                "ppo": {"num_steps_per_env": 8},
                "model": {**TINY_MODEL, **(model or {})},
            },
        },
    )

    def fake_env(config, scenes, pedestrians):
        return FakeNavVecEnv(config.train.num_envs, config.depth_size, config.depth_size, max_episode_length=6)

    run_training(RunConfig.from_dict(data), make_env=fake_env, progress=False)
    return folder / "run"
