"""sweeps/smoke.yaml for real (2 PointNav trials of 256 steps on procgen-mini): through the local executor,
killed with SIGKILL mid-training and run again with the same command; through a local Ray with 2 CPUs."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from policies.sweep.results import load_results
from policies.sweep.trials import read_status
from policies.train.checkpoints import latest_checkpoint

REPO = Path(__file__).resolve().parents[3]
SMOKE = REPO / "sweeps" / "smoke.yaml"
TRIALS = ["pointnav-k1-p0-none-seed0", "pointnav-k1-p1-none-seed0"]

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("sweep-data")


def sweep_command(out: Path, data: Path, *extra: str) -> list[str]:
    return [sys.executable, "-m", "policies", "sweep", str(SMOKE), "--out", str(out), "--data-dir", str(data), *extra]


def dead(pid: int) -> bool:
    """The process is gone (or a zombie nobody reaped yet)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return True
    return state in ("Z", "X")


def check_results(out: Path) -> list[dict]:
    records = load_results(out / "results.jsonl")
    assert [(r["trial"], r["evaluation"]) for r in records] == [
        (TRIALS[0], "val2"),
        (TRIALS[0], "train"),
        (TRIALS[0], "transfer-interactivenav"),
        (TRIALS[1], "val2"),
    ]
    for r in records:
        assert len(r["episodes"]) == 2 and {"success", "spl", "episode_id"} <= set(r["episodes"][0])
        assert r["selected"]["checkpoint"] in {c["checkpoint"] for c in r["selected"]["candidates"]}
        assert len(r["selected"]["candidates"]) == 2 and r["selected"]["split"] == "val1"
        assert r["config"]["train"]["total_steps"] == 256 and r["config"]["num_train_scenes"] == 1
        assert r["cost"]["train_seconds"] > 0 and r["cost"]["env_steps"] == 256
    by_name = {(r["trial"], r["evaluation"]): r for r in records}
    assert by_name[(TRIALS[1], "val2")]["augment_stack"] == "dyn:1"
    assert by_name[(TRIALS[0], "train")]["eval"]["split"] == "train"
    assert by_name[(TRIALS[0], "train")]["eval"]["scenes"] == "procgen-mini-train-k1"  # the trial's own scene
    transfer = by_name[(TRIALS[0], "transfer-interactivenav")]
    assert (transfer["eval"]["task"], transfer["eval"]["scenes"], transfer["eval"]["split"]) == (
        "interactivenav",
        "procgen-cad",
        "test",
    )
    assert (transfer["eval"]["sim"], transfer["eval"]["pedestrian_model"]) == ("dynamic", "paper")
    assert by_name[(TRIALS[0], "val2")]["eval"]["sim"] == "kinematic"
    assert {"effort_efficiency", "ins"} <= set(transfer["metrics"]) and "ins" in transfer["episodes"][0]
    assert (
        by_name[(TRIALS[0], "val2")]["eval"]["episodes_sha256"]
        == by_name[(TRIALS[1], "val2")]["eval"]["episodes_sha256"]
    )
    return records


def test_a_sweep_killed_mid_training_resumes_from_the_last_checkpoint(tmp_path, data_dir):
    out = tmp_path / "smoke"
    first = out / "trials" / TRIALS[0]
    process = subprocess.Popen(
        sweep_command(out, data_dir),
        cwd=tmp_path,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 300
        while time.monotonic() < deadline and process.poll() is None:
            status = read_status(first)
            if status and status.stage == "train" and latest_checkpoint(first / "run") is not None:
                break
            time.sleep(0.05)
        assert process.poll() is None, process.stderr.read().decode()[-3000:]
        os.kill(process.pid, signal.SIGKILL)  # the sweep only: its running `policies train` must die with it
        process.wait()
        killed = read_status(first)
        assert killed.state == "running" and killed.stage == "train" and killed.child is not None
        deadline = time.monotonic() + 10
        while not dead(killed.child) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert dead(killed.child), "the trial's training outlived the killed sweep"
    finally:
        try:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        process.stderr.close()
    kept = {p.name: p.stat().st_mtime_ns for p in (first / "run" / "checkpoints").glob("model_*.pt")}
    assert kept and "model_0016.pt" not in kept  # killed before the end of training
    assert read_status(out / "trials" / TRIALS[1]).state == "pending"

    rerun = subprocess.run(sweep_command(out, data_dir), cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert rerun.returncode == 0, rerun.stdout[-2000:] + rerun.stderr[-3000:]
    assert "2 done now, 0 done before, 0 failed" in rerun.stdout
    resumed = read_status(first)
    assert resumed.state == "done" and resumed.attempts == 2
    for name, mtime in kept.items():  # the checkpoints of the killed attempt were kept, not retrained
        assert (first / "run" / "checkpoints" / name).stat().st_mtime_ns == mtime
    log = (first / "logs" / "train.log").read_text()
    headers = [line for line in log.splitlines() if line.startswith("# ")]
    assert len(headers) == 2 and "--resume" not in headers[0] and headers[1].endswith("--resume")
    rows = (first / "run" / "progress.csv").read_text().splitlines()[1:]
    iterations = [int(row.split(",")[0]) for row in rows]
    assert iterations == sorted(set(iterations)) and iterations[-1] == 16  # continued, none trained twice
    check_results(out)

    again = subprocess.run(sweep_command(out, data_dir), cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "2 done before, 0 to run" in again.stdout

    report = subprocess.run(
        [sys.executable, "-m", "policies", "report", str(out), "--replicates", "200"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert report.returncode == 0, report.stderr[-2000:]
    text = (out / "report.md").read_text()
    assert "| pointnav-k1-p0-none-seed0 | done | 256 |" in text and (out / "figures" / "heatmap.png").is_file()
    assert "## Table III-style: `transfer-interactivenav`" in text
    assert text.count("**not run**") == 4  # findings 2-5; finding 1 has its pointnav cell (1 ppl vs 0)


def test_a_sweep_runs_its_trials_as_tasks_of_a_local_ray_with_2_cpus(tmp_path, data_dir):
    pytest.importorskip("ray", reason="the ray extra is not installed (pip install 'dynnav[ray]')")
    out = tmp_path / "smoke-ray"
    result = subprocess.run(
        sweep_command(out, data_dir, "--executor", "ray", "--ray-cpus", "2"),
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    statuses = [read_status(out / "trials" / t) for t in TRIALS]
    assert [s.state for s in statuses] == ["done", "done"] and all(s.attempts == 1 for s in statuses)
    pids = {s.pid for s in statuses}
    assert len(pids) == 2  # two Ray workers ran them (2 CPUs, 1 per trial), not the driver one after the other
    check_results(out)
    spec = yaml.safe_load((out / "spec.yaml").read_text())
    assert spec["resources"] == {"cpus": 1, "gpus": 0}
    assert json.loads((out / "trials" / TRIALS[1] / "candidates" / "selected.json").read_text())["split"] == "val1"
