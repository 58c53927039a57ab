"""tools/export_run.py: a run's per-update log as JSON lines, and a clear error for a non-run folder."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

from policies.train import IterationStats
from policies.train.callbacks import ProgressLog

_spec = importlib.util.spec_from_file_location("export_run", Path(__file__).parents[2] / "tools" / "export_run.py")
export_run = importlib.util.module_from_spec(_spec)
sys.modules["export_run"] = export_run
_spec.loader.exec_module(export_run)


def test_export_writes_one_json_line_per_update(tmp_path, capsys):
    log = ProgressLog(tmp_path / "run", 0, lambda: 0)
    for it in range(1, 4):
        log.on_iteration(
            IterationStats(
                iteration=it,
                total_iterations=3,
                env_steps=100 * it,
                steps_per_second=100.0,
                collect_seconds=1.0,
                update_seconds=0.5,
                losses={"value": 0.1, "surrogate": 0.0, "entropy": 2.8},
                mean_return=1.0,
                episode={"success": 0.5},
            )
        )
    log.close()
    assert export_run.main([str(tmp_path / "run"), str(tmp_path / "out" / "run.jsonl")]) == 0
    lines = (tmp_path / "out" / "run.jsonl").read_text().splitlines()
    assert [json.loads(line)["env_steps"] for line in lines] == [100, 200, 300]
    assert "3 updates" in capsys.readouterr().out


def test_export_of_a_folder_without_a_run_names_the_missing_file(tmp_path, capsys):
    assert export_run.main([str(tmp_path), str(tmp_path / "run.jsonl")]) == 2
    assert f"{tmp_path / 'progress.csv'}: missing" in capsys.readouterr().err
    assert not (tmp_path / "run.jsonl").exists()
