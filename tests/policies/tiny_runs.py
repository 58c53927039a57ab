"""Tiny training runs and scenes shared by the agent and export tests: a run folder with config.yaml and
checkpoints from two PPO updates on the fake VecEnv (seconds), and a small box room on disk."""

from __future__ import annotations

from pathlib import Path

from policies.config import RunConfig, TrainConfig, merge, preset_defaults
from policies.envs.fake import FakeNavVecEnv
from policies.train import run_training
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes

TINY_MODEL = {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16}
DEPTH_SIZE = 40


def tiny_train_config(out_dir, total_steps: int = 64, num_envs: int = 4, steps: int = 8, **overrides) -> TrainConfig:
    """The TrainConfig of a tiny run on the fake env: TINY_MODEL, ``steps`` per env and update, no console log."""
    return TrainConfig.from_dict(
        {
            "total_steps": total_steps,
            "num_envs": num_envs,
            "out_dir": str(out_dir),
            "log_interval": 0,
            "ppo": {"num_steps_per_env": steps},
            "model": TINY_MODEL,
            **overrides,
        }
    )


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
