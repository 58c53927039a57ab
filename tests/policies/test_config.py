"""policies.config: one preset table, torch-free reading, resume rules."""

import subprocess
import sys

import pytest

from policies.config import PRESETS, ModelConfig, RunConfig, TrainConfig, changed_on_resume, merge, preset_defaults
from policies.errors import ConfigError


def test_reading_a_config_imports_neither_torch_nor_the_simulators():
    code = (
        "import sys, policies.config as c, policies.cli\n"
        "c.TrainConfig(); c.ModelConfig(preset='cpu')\n"
        "heavy = [m for m in ('torch', 'rsl_rl', 'pybullet', 'open3d', 'tensordict') if m in sys.modules]\n"
        "print(','.join(heavy))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == "", f"policies.config imported {out}"


def test_one_preset_table_feeds_the_model_and_the_run_defaults():
    for name, preset in PRESETS.items():
        model = ModelConfig(preset=name)
        assert all(getattr(model, key) == value for key, value in preset["model"].items())
        defaults = preset_defaults(name)
        assert defaults["depth_size"] == preset["run"]["depth_size"]
        assert defaults["train"]["num_envs"] == preset["train"]["num_envs"] and defaults["train"]["model"] == {
            "preset": name
        }
    with pytest.raises(ConfigError, match="valid presets"):
        preset_defaults("gpu")


def test_resume_allows_only_the_resumable_fields_to_change(tmp_path):
    base = merge(preset_defaults("cpu"), {"train": {"out_dir": str(tmp_path)}})
    stored = RunConfig.from_dict(base)
    more_steps = RunConfig.from_dict(merge(base, {"train": {"total_steps": 10**7}, "workers": 1}))
    changed_on_resume(stored, more_steps)  # allowed
    other_seed = RunConfig.from_dict(merge(base, {"train": {"seed": 3}, "augment": "crop"}))
    with pytest.raises(ConfigError, match=r"augment, train\.seed differ from"):
        changed_on_resume(stored, other_seed)


def test_the_run_config_round_trips_through_its_yaml(tmp_path):
    config = RunConfig.from_dict(merge(preset_defaults("cpu"), {"augment": "dyn:6+crop", "train": {"seed": 4}}))
    config.write_yaml(tmp_path / "config.yaml", {"note": "kept for the record"})
    again = RunConfig.from_yaml(tmp_path / "config.yaml")
    assert again.to_dict() == config.to_dict() and isinstance(again.train, TrainConfig)
