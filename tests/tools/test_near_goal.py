"""policies.evaluate.near_goal and tools/near_goal.py: a policy's actions by goal distance, and the command."""

from __future__ import annotations

import importlib.util
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from policies.evaluate.near_goal import near_goal_profile
from tests.policies.tiny_runs import train_tiny_run, write_room

_spec = importlib.util.spec_from_file_location("near_goal_tool", Path(__file__).parents[2] / "tools" / "near_goal.py")
near_goal_tool = importlib.util.module_from_spec(_spec)
sys.modules["near_goal_tool"] = near_goal_tool
_spec.loader.exec_module(near_goal_tool)


def test_an_orbit_and_a_stop_are_told_apart_by_distance_bin():
    # 4 steps orbiting at 0.3 m (full speed, full turn, goal to the side), 2 steps braking inside 0.2 m
    distance = np.array([0.3, 0.31, 0.32, 0.3, 0.15, 0.1])
    heading = np.radians([90.0, 80.0, 100.0, 90.0, 10.0, -10.0])
    actions = np.array([[1.0, 1.0], [1.7, 1.0], [0.9, 0.8], [1.0, 1.2], [0.05, 0.02], [0.2, -0.05]])
    profile = near_goal_profile(distance, heading, actions)
    assert list(profile) == ["0-0.2m", "0.2-0.5m"]  # empty bins are left out
    orbit, stop = profile["0.2-0.5m"], profile["0-0.2m"]
    assert orbit["steps"] == 4 and orbit["in_box"] == 0.0
    assert orbit["abs_linear"] == pytest.approx((1.0 + 1.0 + 0.9 + 1.0) / 4)  # 1.7 is clipped to 1
    assert orbit["abs_angular"] == pytest.approx((1.0 + 1.0 + 0.8 + 1.0) / 4)
    assert orbit["abs_heading_deg"] == pytest.approx(90.0)
    assert stop["linear_in_box"] == 0.5 and stop["angular_in_box"] == 1.0 and stop["in_box"] == 0.5
    assert stop["linear"] == pytest.approx(0.125) and stop["angular"] == pytest.approx(-0.015)
    assert math.isnan(stop["angular_heading_corr"])  # fewer than 3 steps


def test_the_angular_action_correlates_with_the_heading_it_follows():
    heading = np.linspace(-1.0, 1.0, 9)
    profile = near_goal_profile(np.full(9, 2.0), heading, np.stack([np.ones(9), 0.5 * heading], axis=1))
    assert profile["1m+"]["angular_heading_corr"] == pytest.approx(1.0)
    profile = near_goal_profile(np.full(9, 2.0), heading, np.stack([np.ones(9), -0.5 * heading], axis=1))
    assert profile["1m+"]["angular_heading_corr"] == pytest.approx(-1.0)


def test_arrays_of_different_lengths_are_refused():
    with pytest.raises(ValueError, match="differ in length"):
        near_goal_profile(np.zeros(3), np.zeros(2), np.zeros((3, 2)))


def test_the_command_runs_a_checkpoint_on_fixed_episodes_and_names_a_bad_run(tmp_path, capsys):
    run = train_tiny_run(tmp_path)
    scenes = write_room(tmp_path / "scenes")
    argv = [str(run), "--scenes", str(scenes), "--split", "val", "--episodes", "3", "--data-dir", str(tmp_path / "d")]
    assert near_goal_tool.main(argv) == 0
    lines = dict(line.split(": ", 1) for line in capsys.readouterr().out.splitlines() if ": " in line)
    assert lines["checkpoint"].endswith("model_0002.pt")
    assert sum(int(v) for k, v in lines.items() if k.startswith("terminations_")) == 3
    steps = sum(int(v) for k, v in lines.items() if k.startswith("near_goal_") and k.endswith("_steps"))
    assert steps >= 3  # every episode acts at least once
    assert near_goal_tool.main([str(tmp_path / "nothing")]) == 2
    assert "near_goal:" in capsys.readouterr().err
