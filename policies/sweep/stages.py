"""The stages of one trial, each a ``policies`` command in a subprocess: :class:`CliTrialRunner`.

In order (each skipped when ``status.json`` records it done):

1. ``train`` - ``policies train`` into ``TRIAL/run`` (``--resume`` when the folder holds a run:
   training continues from its newest checkpoint, so a kill loses at most one checkpoint interval);
2. ``candidates`` - ``TRIAL/candidates``, a run folder of the protocol's candidate checkpoints
   (hard links into ``run/checkpoints``, spread evenly over the run, the last included) beside a
   copy of ``config.yaml``;
3. ``select`` - ``policies select TRIAL/candidates --on val1`` (best success, then SPL, then the
   later; candidates already evaluated are not run again) -> ``candidates/selected.json``;
4. ``eval:NAME`` for ``val2`` and each extra evaluation - ``policies eval TRIAL/candidates
   --checkpoint selected --sim SIM --pedestrian-model MODEL [--max-geodesic M]`` into ``TRIAL/eval/NAME``
   (:meth:`CliTrialRunner.eval_argv`).

Each command's output goes to ``TRIAL/logs/<stage>.log``, headed by the command line. The
commands are the same functions as the ``policies`` command line (``policies.cli.main``), run as
:mod:`policies.sweep.child` so that they die with the sweep.
"""

from __future__ import annotations

import fcntl
import os
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import yaml

from policies.sweep.spec import TRIAL_SCENES, EvaluationSpec, FixedSettings, Protocol, Trial
from policies.sweep.trials import StatusFile

__all__ = ["CliTrialRunner", "StageError", "spread", "trial_scenes"]


class StageError(RuntimeError):
    """A stage's command failed: the message ends with its last output line; ``log`` names the log file."""

    def __init__(self, message: str, log: str | None = None):
        super().__init__(message)
        self.log = log


def spread(checkpoints: list[Path], count: int | None) -> list[Path]:
    """``count`` of ``checkpoints`` (sorted by update) spread evenly from the first to the last, the last
    included; all of them when ``count`` is None or not smaller."""
    import numpy as np

    if count is None or count >= len(checkpoints):
        return list(checkpoints)
    picks = np.unique(np.linspace(len(checkpoints) - 1, 0, count).round().astype(int))
    return [checkpoints[k] for k in picks]


def trial_scenes(fixed: FixedSettings, num_train_scenes: int) -> Path:
    """A folder of links to the first ``num_train_scenes`` training scenes (already prepared by training),
    with copies of their navmesh caches: ``DATA/sweep-scenes/<label>-train-k<K>/`` (for ``scenes: trial``)."""
    from policies.envs.scenes import resolve_scenes

    scenes = resolve_scenes(fixed.scenes, "train", fixed.data_dir, num_train_scenes)
    folder = Path(fixed.data_dir) / "sweep-scenes" / f"{scenes.label}-train-k{num_train_scenes}"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder.parent / f".{folder.name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        for mesh in scenes.paths:
            link = folder / Path(mesh).name
            if not link.is_symlink():
                link.symlink_to(Path(mesh).resolve())
        linked = resolve_scenes(str(folder), "train", fixed.data_dir)
        Path(linked.navmesh_dir).mkdir(parents=True, exist_ok=True)
        for scene_id in scenes.scene_ids:
            for cached in Path(scenes.navmesh_dir).glob(f"{scene_id}.navmesh.*"):
                target = Path(linked.navmesh_dir) / cached.name
                if not target.exists():
                    shutil.copyfile(cached, target.with_name(f".{target.name}.tmp"))
                    os.replace(target.with_name(f".{target.name}.tmp"), target)
    return folder


@dataclass(frozen=True)
class CliTrialRunner:
    """Runs a trial as ``policies train`` / ``select`` / ``eval`` subprocesses (module docstring).

    Attributes
    ----------
    sweep : the sweep's name (in the records).
    fixed, protocol : the spec's; paths absolute (:meth:`policies.sweep.spec.SweepSpec.resolved_paths`).
    python : the interpreter the commands run with; None: the one running the trial (a Ray worker's own).
    """

    sweep: str
    fixed: FixedSettings
    protocol: Protocol
    python: str | None = None

    def run(self, trial: Trial, folder: Path, status: StatusFile) -> list[dict]:
        from policies.sweep.results import build_records

        folder = Path(folder)
        self._train(trial, folder, status)
        self._candidates(folder, status)
        self._select(folder, status)
        for evaluation in trial.evaluations:
            self._evaluate(trial, evaluation, folder, status)
        return build_records(trial, folder, self.sweep, status.status.stages)

    # ----- stages -----
    def _train(self, trial: Trial, folder: Path, status: StatusFile) -> None:
        from policies.train.checkpoints import latest_checkpoint

        if status.stage_done("train"):
            return
        run = folder / "run"
        argv = trial.train_argv(self.fixed, run)
        if (run / "config.yaml").is_file():
            argv.append("--resume")
        elif self.fixed.config:
            base = folder / "train-config.yaml"
            base.write_text(yaml.safe_dump(dict(self.fixed.config), sort_keys=False))
            argv += ["--config", str(base)]
        self._command("train", argv, folder, status)
        steps_per_update = yaml.safe_load((run / "config.yaml").read_text())["resolved"]["steps_per_update"]
        newest = latest_checkpoint(run)
        iteration = int(newest.stem.split("_")[1])
        status.end_stage("train", env_steps=iteration * steps_per_update, checkpoint=newest.stem)

    def _candidates(self, folder: Path, status: StatusFile) -> None:
        from policies.train.checkpoints import CHECKPOINT_NAME

        if status.stage_done("candidates"):
            return
        status.begin_stage("candidates")
        run, view = folder / "run", folder / "candidates"
        found = sorted(
            (int(m.group(1)), p)
            for p in (run / "checkpoints").glob("model_*.pt")
            if (m := CHECKPOINT_NAME.fullmatch(p.stem))
        )
        picks = spread([p for _, p in found], self.protocol.candidates)
        (view / "checkpoints").mkdir(parents=True, exist_ok=True)
        shutil.copyfile(run / "config.yaml", view / ".config.yaml.tmp")
        os.replace(view / ".config.yaml.tmp", view / "config.yaml")
        names = {p.name for p in picks}
        for old in (view / "checkpoints").glob("*.pt"):
            if old.name not in names:
                old.unlink()
        for pick in picks:
            target = view / "checkpoints" / pick.name
            if not target.exists():
                try:
                    os.link(pick, target)
                except OSError:  # another file system, or no hard links: copy
                    shutil.copyfile(pick, target)
        status.end_stage("candidates", checkpoints=[p.stem for p in picks])

    def _select(self, folder: Path, status: StatusFile) -> None:
        if status.stage_done("select"):
            return
        argv = ["select", str(folder / "candidates"), "--on", "val1", "--episodes", str(self.protocol.val1_episodes)]
        argv += ["--workers", str(self.protocol.eval_workers), "--seed", "0", "--data-dir", self.fixed.data_dir]
        if self.fixed.max_geodesic is not None:
            argv += ["--max-geodesic", str(self.fixed.max_geodesic)]
        self._command("select", [*argv, "--quiet"], folder, status)
        status.end_stage("select")

    def _evaluate(self, trial: Trial, evaluation: EvaluationSpec, folder: Path, status: StatusFile) -> None:
        stage = f"eval:{evaluation.name}"
        if status.stage_done(stage):
            return
        self._command(stage, self.eval_argv(trial, evaluation, folder), folder, status)
        status.end_stage(stage)

    def eval_argv(self, trial: Trial, evaluation: EvaluationSpec, folder: Path) -> list[str]:
        """``policies eval`` arguments of ``evaluation`` of ``trial`` (in ``folder``): the selected checkpoint,
        its task, scenes, split, episodes, simulator and pedestrian model (both always named)."""
        task = trial.task if evaluation.task == TRIAL_SCENES else evaluation.task
        if evaluation.scenes == TRIAL_SCENES:
            scenes = str(trial_scenes(self.fixed, trial.num_train_scenes))
        else:
            scenes = evaluation.scenes or self.fixed.scenes
        episodes = evaluation.episodes or self.protocol.val2_episodes
        argv = ["eval", str(folder / "candidates"), "--checkpoint", "selected", "--split", evaluation.split]
        argv += ["--task", task, "--scenes", scenes, "--episodes", str(episodes), "--seed", "0"]
        argv += ["--sim", evaluation.sim, "--pedestrian-model", evaluation.pedestrian_model]
        argv += ["--workers", str(self.protocol.eval_workers), "--plots", str(self.protocol.plots)]
        argv += ["--data-dir", self.fixed.data_dir, "--out", str(folder / "eval" / evaluation.name), "--quiet"]
        if evaluation.pedestrians is not None:
            argv += ["--pedestrians", str(evaluation.pedestrians)]
        if evaluation.max_geodesic is not None:
            argv += ["--max-geodesic", str(evaluation.max_geodesic)]
        return argv

    # ----- one command -----
    def _command(self, stage: str, argv: list[str], folder: Path, status: StatusFile) -> None:
        """Run ``policies ARGV`` as a child process, its output appended to ``logs/<stage>.log``."""
        status.begin_stage(stage)
        log = folder / "logs" / f"{stage.replace(':', '-')}.log"
        log.parent.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "PYTHONUNBUFFERED": "1", "DYNNAV_SWEEP_PARENT": str(os.getpid())}
        print(f"  {status.status.trial}: {stage} (log {log})", flush=True)
        start = time.perf_counter()
        with open(log, "a") as handle:
            stamp = time.strftime("%Y-%m-%d %H:%M:%S")
            handle.write(f"# {stamp} attempt {status.status.attempts}: policies {shlex.join(argv)}\n")
            handle.flush()
            process = subprocess.Popen(
                [self.python or sys.executable, "-m", "policies.sweep.child", *argv],
                stdout=handle,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=env,
            )
            status.set_child(process.pid)
            try:
                code = process.wait()
            finally:
                status.add_seconds(stage, time.perf_counter() - start)
        if code != 0:
            relative = str(log.relative_to(folder))
            raise StageError(f"policies {argv[0]} exited with status {code}: {_last_line(log)}", relative)


def _last_line(log: Path) -> str:
    lines = [line.strip() for line in log.read_text(errors="replace").splitlines() if line.strip()]
    return lines[-1][:300] if lines else "(no output)"
