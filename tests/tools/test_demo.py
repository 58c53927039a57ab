"""tools/demo.py (``make demo``) end to end at a tiny size: every command runs and the report holds the
table, the verdict, the images and the commands; and the verdict's three outcomes."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest
import yaml

_spec = importlib.util.spec_from_file_location("demo", Path(__file__).parents[2] / "tools" / "demo.py")
demo = importlib.util.module_from_spec(_spec)
sys.modules["demo"] = demo
_spec.loader.exec_module(demo)


def summary(success: float) -> dict:
    return {"metrics": {"success": {"mean": success, "std": 0.0}}, "episodes": 10}


@pytest.mark.parametrize(
    "agent, forward, outcome",
    [
        (0.6, 0.0, "reaches the demo's goal"),
        (0.3, 0.0, "above the baselines, below"),
        (0.6, 0.3, "but a baseline scores above 0.1"),
        (0.0, 0.0, "not above"),
        (0.2, 0.3, "not above"),
    ],
)
def test_the_verdict_is_computed_from_the_results(agent, forward, outcome):
    text = demo.verdict({"trained agent": summary(agent), "random": summary(0.0), "forward": summary(forward)})
    assert outcome in text and f"{agent:.2f}" in text and f"forward {forward:.2f}" in text


def test_the_demo_runs_its_commands_and_writes_the_report(tmp_path):
    tiny = tmp_path / "tiny.yaml"
    model = {"preset": "cpu", "encoder_width": 8, "visual_features": 16, "rnn_hidden_dim": 16}
    tiny.write_text(yaml.safe_dump({"train": {"ppo": {"num_steps_per_env": 8}, "model": model}}))
    out = tmp_path / "demo"
    argv = ["--out", str(out), "--steps", "32", "--envs", "2", "--episodes", "1", "--depth-size", "40"]
    assert demo.main([*argv, "--workers", "1", "--checkpoint-every", "1", "--config", str(tiny)]) == 0
    report = (out / "report.md").read_text()
    assert "**Held-out success: " in report and "| trained agent (dyn:3) | 1 |" in report
    assert "| random actions | 1 |" in report and "| always forward | 1 |" in report
    assert "--goal-proximity 0.2" in report and "exp(-d / 0.2 m) of the goal distance" in report
    assert "--stop-box-warmup 100000" in report  # the cpu preset's 200k-step warm-up is sized for 2.4M steps
    for name in ("learning_curve.png", "trajectory.png"):
        assert f"]({name})" in report and (out / name).stat().st_size > 1000
    config = yaml.safe_load((out / "train" / "config.yaml").read_text())
    assert config["train"]["stop_box_warmup_steps"] == 100_000 and config["augment"] == "dyn:3"
    assert config["train"]["model"]["goal_proximity"] == 0.2  # the demo's agent stops with it (demo.md)
