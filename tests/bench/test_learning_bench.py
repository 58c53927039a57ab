"""bench/learning.py's pure helpers: which checkpoints are candidates, which one was written within a
wall-clock budget, and the --set overrides."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location("learning_bench", Path(__file__).parents[2] / "bench" / "learning.py")
learning = importlib.util.module_from_spec(_spec)
sys.modules["learning_bench"] = learning
_spec.loader.exec_module(learning)


def names(*iterations):
    return [Path(f"run/checkpoints/model_{i:04d}.pt") for i in iterations]


def test_the_checkpoint_at_a_budget_is_the_newest_written_within_it():
    series = {"iteration": np.array([5, 10, 15, 20]), "wall_seconds": np.array([600.0, 1200.0, 1800.0, 2400.0])}
    found = names(5, 10, 15, 20)
    assert learning.checkpoint_at_minutes(series, found, 30).stem == "model_0015"  # 1800 s: within
    assert learning.checkpoint_at_minutes(series, found, 29.9).stem == "model_0010"
    assert learning.checkpoint_at_minutes(series, found, 9) is None
    assert learning.checkpoint_at_minutes(series, names(5, 10, 99), 60).stem == "model_0010"  # no row: skipped


def test_candidates_spread_from_the_first_to_the_last():
    found = names(*range(1, 11))
    assert [p.stem for p in learning.spread(found, 3)] == ["model_0001", "model_0005", "model_0010"]
    assert learning.spread(found, 1) == found[-1:]


def test_set_overrides_nest_by_their_dotted_path():
    assert learning.dotted_overrides(["train.ppo.learning_rate=0.001", "train.model.min_std=0.2"]) == {
        "train": {"ppo": {"learning_rate": 0.001}, "model": {"min_std": 0.2}}
    }
    with pytest.raises(ValueError, match="expected KEY=VALUE with a dotted KEY"):
        learning.dotted_overrides(["learning_rate"])
