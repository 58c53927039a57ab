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


_plot_spec = importlib.util.spec_from_file_location("plot_runs", Path(__file__).parents[2] / "tools" / "plot_runs.py")
plot_runs = importlib.util.module_from_spec(_plot_spec)
sys.modules["plot_runs"] = plot_runs
_plot_spec.loader.exec_module(plot_runs)


def test_plot_runs_draws_the_panels_the_logs_hold_and_names_a_bad_file(tmp_path, capsys):
    from policies.evaluate.report import binned, read_run_log

    log = tmp_path / "a.jsonl"
    rows = [{"env_steps": 100 * k, "success": k % 2, "Diagnostics/std_linear": 1.0 / k} for k in range(1, 9)]
    log.write_text("\n".join(json.dumps(row) for row in rows) + "\n")
    steps, means = binned(read_run_log(log), "success", 4)
    assert steps.tolist() == [400, 800] and means.tolist() == [0.5, 0.5]
    assert binned(rows, "Episode/timeout", 4)[0].size == 0  # a key no row holds: no points
    assert plot_runs.main([f"seed 0={log}", str(log), "--out", str(tmp_path / "p.png"), "--bin", "2"]) == 0
    assert (tmp_path / "p.png").stat().st_size > 1000 and "2 runs" in capsys.readouterr().out
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"env_steps": 1}\nnot json\n')
    assert plot_runs.main([str(bad), "--out", str(tmp_path / "q.png")]) == 2
    assert f"{bad}:2: not JSON" in capsys.readouterr().err
    bad.write_text('{"success": 1}\n')
    assert plot_runs.main([str(bad), "--out", str(tmp_path / "q.png")]) == 2
    assert "numeric env_steps" in capsys.readouterr().err
    assert plot_runs.main([str(tmp_path / "missing.jsonl"), "--out", str(tmp_path / "q.png")]) == 2
    assert "no such run log" in capsys.readouterr().err and not (tmp_path / "q.png").exists()
