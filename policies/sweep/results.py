"""A sweep's results: one JSON record per (trial, evaluation), per trial and for the whole sweep.

A record (one line of ``results.jsonl``)::

    {"sweep": "cpu", "trial": "pointnav-k2-p6-none-seed0", "grids": ["finding1"],
     "axes": {"task": "pointnav", "num_train_scenes": 2, "pedestrians": 6, "augment": "none", "seed": 0},
     "augment_stack": "dyn:6", "seed": 0,
     "evaluation": "val2",                  # val2 (every trial) or an extra evaluation's name
     "eval": {"task", "scenes", "split", "pedestrians", "episodes", "episodes_sha256",
              "sim", "pedestrian_model"},  # as the evaluation ran (metrics.json); records without: kinematic, paper
     "selected": {"checkpoint": "model_0400", "iteration", "env_steps", "split": "val1", "success",
                  "spl", "candidates": [...]},
     "metrics": {"success": 0.41, "spl": ...},  "metrics_std": {...}, "terminations": {...},
     "episodes": [{"index", "episode_id", "scene_id", "termination", "success", "spl", ...}, ...],
     "config": {...},                        # the run's config.yaml (resolved section included)
     "cost": {"train_seconds", "select_seconds", "eval_seconds", "env_steps", "train_steps_per_second"}}

``episodes`` are in episode-file order, the same for every trial evaluated on the same file
(``eval.episodes_sha256``): the pairing of :mod:`policies.sweep.stats`. Each trial writes its own
``results.jsonl`` when done; :func:`assemble` rewrites the sweep's ``OUT/results.jsonl`` from all
of them (atomically), so a rerun never duplicates a line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Iterable, Mapping, Sequence

import numpy as np
import yaml

from policies.sweep.spec import Arm, Trial

__all__ = [
    "OutcomeIndex",
    "assemble",
    "build_records",
    "eval_sim",
    "load_results",
    "read_trial_records",
    "write_trial_records",
]

RESULTS = "results.jsonl"
EPISODE_KEYS = ("index", "episode_id", "scene_id", "termination")


def write_trial_records(folder: str | Path, records: Sequence[Mapping]) -> Path:
    """Write a trial's records to ``folder/results.jsonl`` atomically; returns the file."""
    return _write_lines(Path(folder) / RESULTS, records)


def read_trial_records(folder: str | Path) -> list[dict]:
    """The records of a done trial (empty when it wrote none)."""
    return load_results(Path(folder) / RESULTS) if (Path(folder) / RESULTS).is_file() else []


def load_results(path: str | Path) -> list[dict]:
    """The records of a ``results.jsonl`` file (a sweep's or a trial's)."""
    lines = Path(path).read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]


def assemble(out: str | Path) -> Path:
    """Rewrite ``OUT/results.jsonl`` from every done trial under ``OUT/trials`` (sorted by trial id)."""
    out = Path(out)
    records = []
    for folder in sorted(p for p in (out / "trials").glob("*") if p.is_dir()):
        status = folder / "status.json"
        if status.is_file() and json.loads(status.read_text()).get("state") == "done":
            records += read_trial_records(folder)
    return _write_lines(out / RESULTS, records)


def _write_lines(path: Path, records: Iterable[Mapping]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    with open(temporary, "w") as handle:
        for record in records:
            handle.write(json.dumps(record, sort_keys=False) + "\n")
    os.replace(temporary, path)
    return path


def build_records(trial: Trial, folder: str | Path, sweep: str, stages: Mapping) -> list[dict]:
    """The records of a trial whose stages (:mod:`policies.sweep.stages`) are done, from its files.

    ``stages``: the status file's stage entries (their ``seconds`` are the measured cost).
    """
    folder = Path(folder)
    config = yaml.safe_load((folder / "run" / "config.yaml").read_text())
    selected = json.loads((folder / "candidates" / "selected.json").read_text())
    name = Path(selected["checkpoint"]).stem
    chosen = next((c for c in selected["candidates"] if c["checkpoint"] == name), {})
    train = stages.get("train", {})
    env_steps = train.get("env_steps")
    seconds = train.get("seconds")
    cost = {
        "train_seconds": seconds,
        "select_seconds": stages.get("select", {}).get("seconds"),
        "env_steps": env_steps,
        "train_steps_per_second": round(env_steps / seconds, 1) if env_steps and seconds else None,
    }
    records = []
    for evaluation in trial.evaluations:
        out = folder / "eval" / evaluation.name
        metrics = json.loads((out / "metrics.json").read_text())
        episodes = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines() if line.strip()]
        records.append(
            {
                "sweep": sweep,
                "trial": trial.id,
                "grids": list(trial.grids),
                "axes": trial.axes(),
                "augment_stack": trial.augment_stack,
                "seed": trial.seed,
                "evaluation": evaluation.name,
                "eval": {
                    "task": metrics["task"],
                    "scenes": metrics.get("scenes"),
                    "split": metrics.get("split"),
                    "pedestrians": metrics["pedestrians"],
                    "episodes": metrics["episodes"],
                    "episodes_sha256": metrics["episodes_sha256"],
                    "sim": metrics.get("sim", evaluation.sim),
                    "pedestrian_model": metrics.get("pedestrian_model", evaluation.pedestrian_model),
                },
                "selected": {
                    "checkpoint": name,
                    "iteration": chosen.get("iteration"),
                    "env_steps": chosen.get("env_steps"),
                    "split": selected["split"],
                    "episodes": selected["episodes"],
                    "success": selected["success"],
                    "spl": selected["spl"],
                    "candidates": selected["candidates"],
                },
                "metrics": {k: v["mean"] for k, v in metrics["metrics"].items()},
                "metrics_std": {k: v["std"] for k, v in metrics["metrics"].items()},
                "terminations": metrics.get("terminations", {}),
                "episodes": [_episode(e) for e in episodes],
                "config": config,
                "cost": {**cost, "eval_seconds": stages.get(f"eval:{evaluation.name}", {}).get("seconds")},
            }
        )
    return records


def _episode(record: Mapping) -> dict:
    """An episode's outcome: its ids, termination and numeric metrics (no seed, no trajectory)."""
    out = {k: record[k] for k in EPISODE_KEYS if k in record}
    out.update({k: v for k, v in record.items() if k not in out and k != "seed" and isinstance(v, (int, float))})
    return out


def eval_sim(record: Mapping) -> str:
    """The simulator a record's evaluation ran in; records written before sweeps named it: kinematic
    (the only one ``policies eval`` then ran for a kinematic run)."""
    return record["eval"].get("sim") or "kinematic"


def arm_of(record: Mapping) -> Arm:
    """The :class:`Arm` a record's trial belongs to."""
    axes = record["axes"]
    return Arm(axes["task"], int(axes["num_train_scenes"]), int(axes["pedestrians"]), axes["augment"])


class OutcomeIndex:
    """Per-episode outcomes of records by (arm, evaluation) and seed, for tables and paired statistics."""

    def __init__(self, records: Iterable[Mapping]):
        self.records: dict[tuple[Arm, str], dict[int, Mapping]] = {}
        for record in records:
            self.records.setdefault((arm_of(record), record["evaluation"]), {})[int(record["seed"])] = record

    def arms(self, evaluation: str | None = None) -> list[Arm]:
        """Arms with data (on ``evaluation`` when given), sorted."""
        return sorted({arm for arm, name in self.records if evaluation is None or name == evaluation})

    def evaluations(self) -> list[str]:
        return sorted({name for _, name in self.records})

    def seeds(self, arm: Arm, evaluation: str) -> list[int]:
        return sorted(self.records.get((arm, evaluation), {}))

    def has(self, arm: Arm, evaluation: str) -> bool:
        return (arm, evaluation) in self.records

    def record(self, arm: Arm, evaluation: str, seed: int) -> Mapping:
        return self.records[(arm, evaluation)][seed]

    def means(self, arm: Arm, evaluation: str, metric: str = "success") -> np.ndarray:
        """Per-seed means of ``metric`` (seeds sorted), NaN where a seed's evaluation lacks it."""
        by_seed = self.records.get((arm, evaluation), {})
        return np.array([by_seed[s]["metrics"].get(metric, np.nan) for s in sorted(by_seed)], dtype=np.float64)

    def matrix(self, arm: Arm, evaluation: str, seeds: Sequence[int], metric: str = "success"):
        """``(outcomes, sha)``: outcomes ``(len(seeds), episodes) float64`` of ``metric`` per seed and
        episode (file order), and the episodes file's SHA-256 (one for all seeds, else ValueError)."""
        by_seed = self.records[(arm, evaluation)]
        shas = {by_seed[s]["eval"]["episodes_sha256"] for s in seeds}
        if len(shas) != 1:
            raise ValueError(f"{arm.label} on {evaluation}: its seeds were evaluated on different episodes")
        rows = [[float(e.get(metric, np.nan)) for e in by_seed[s]["episodes"]] for s in seeds]
        return np.array(rows, dtype=np.float64), shas.pop()
