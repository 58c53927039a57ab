"""``policies sweep`` as a function: :func:`run_sweep` runs a spec's trials into a sweep folder.

Sweep folder ``OUT/``::

    OUT/spec.yaml                 the spec as first run (a rerun must keep its fixed and protocol parts)
    OUT/trials/<trial id>/        one folder per trial (:mod:`policies.sweep.trials`, :mod:`policies.sweep.stages`)
    OUT/results.jsonl             every done trial's records (:mod:`policies.sweep.results`), rewritten
                                  after each trial
    OUT/.sweep.lock               held while a sweep runs here (a second one is refused)

Running the same command again skips done trials, resumes interrupted ones and retries failed ones
(``retry_failed=False`` leaves them failed). ``only`` keeps the trials whose axes take the given
values (``{"num_train_scenes": {2}, "augment": {"none"}}``): a pilot of a bigger spec.
"""

from __future__ import annotations

import contextlib
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Mapping

import yaml

from policies.sweep.executors import Executor, TrialJob
from policies.sweep.results import assemble
from policies.sweep.spec import AXES, SpecError, SweepSpec, Trial, plain_data
from policies.sweep.trials import StatusFile, TrialOutcome, TrialRunner, read_status, trial_lock

__all__ = ["SweepError", "SweepSummary", "check_trials", "parse_only", "run_sweep", "select_trials"]


class SweepError(SpecError):
    """A sweep that cannot start here: another sweep holds the folder, or the folder's spec differs."""


@dataclass
class SweepSummary:
    """What a sweep did: trial ids by outcome (``skipped``: done before this run)."""

    skipped: list[str] = field(default_factory=list)
    done: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    busy: list[str] = field(default_factory=list)
    resumed: list[str] = field(default_factory=list)


def parse_only(assignments: list[str]) -> dict[str, set[str]]:
    """``["num_train_scenes=2", "pedestrians=0,6"]`` -> ``{axis: {values as text}}`` (SpecError for a bad one)."""
    only: dict[str, set[str]] = {}
    for assignment in assignments:
        axis, sep, values = assignment.partition("=")
        if not sep or axis not in AXES or not values:
            raise SpecError(f"--only {assignment!r}: expected AXIS=VALUE[,VALUE...] with AXIS one of {list(AXES)}")
        only.setdefault(axis, set()).update(v.strip() for v in values.split(","))
    return only


def select_trials(trials: list[Trial], only: Mapping[str, set[str]]) -> list[Trial]:
    """The trials whose every named axis takes one of the given values (text comparison)."""
    return [t for t in trials if all(str(getattr(t, axis)) in values for axis, values in only.items())]


def check_trials(spec: SweepSpec, trials: list[Trial]) -> dict:
    """Every trial's :class:`policies.config.RunConfig` as ``policies train`` would build it, and every
    scene set its stages use, checked before anything heavy starts (nothing generated or built).

    Returns trial id -> RunConfig. Raises UsageError / ConfigError naming the bad setting.
    """
    import tempfile

    from policies.cli import build_parser, run_config_of
    from policies.envs.scenes import resolve_scenes
    from policies.sweep.spec import TRIAL_SCENES

    configs = {}
    with tempfile.TemporaryDirectory() as scratch:
        base = Path(scratch) / "config.yaml"
        base.write_text(yaml.safe_dump(dict(spec.fixed.config), sort_keys=False))
        parser = build_parser()
        for trial in trials:
            argv = [*trial.train_argv(spec.fixed, Path(scratch) / "run"), "--config", str(base)]
            configs[trial.id] = run_config_of(parser.parse_args(argv))
        fixed = spec.fixed
        for k in sorted({t.num_train_scenes for t in trials}):
            resolve_scenes(fixed.scenes, "train", fixed.data_dir, k)
        for split in ("val1", "val2"):
            resolve_scenes(fixed.scenes, split, fixed.data_dir)
        for evaluation in {e for t in trials for e in t.evaluations}:
            if evaluation.scenes != TRIAL_SCENES:
                resolve_scenes(evaluation.scenes or fixed.scenes, evaluation.split, fixed.data_dir)
    return configs


@contextlib.contextmanager
def _sweep_lock(out: Path):
    with trial_lock(out, ".sweep.lock") as locked:
        if not locked:
            raise SweepError(f"{out}: another sweep is running in this folder") from None
        yield


def check_folder_spec(spec: SweepSpec, out: Path) -> None:
    """Refuse a spec whose fixed or protocol parts differ from ``OUT/spec.yaml``'s, then (re)write that file
    (its ``resources`` and ``estimate`` may change between runs)."""
    stored = out / "spec.yaml"
    now = {"name": spec.name, "source": spec.path, **spec.comparable()}
    now.update(resources=plain_data(spec.resources), estimate=plain_data(spec.estimate))  # free to change
    old = (yaml.safe_load(stored.read_text()) or {}) if stored.is_file() else now
    changed = [
        f"{part}.{key}"
        for part in ("fixed", "protocol")
        for key in sorted(set(old.get(part, {})) | set(now[part]))
        if old.get(part, {}).get(key) != now[part].get(key)
    ]
    if changed:
        raise SweepError(
            f"{out} holds a sweep with other settings ({', '.join(changed)} differ from {stored}); "
            "use another --out, or the spec it was run with"
        )
    stored.write_text(yaml.safe_dump(now, sort_keys=False))


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    executor: Executor,
    runner: TrialRunner,
    only: Mapping[str, set[str]] | None = None,
    retry_failed: bool = True,
    log: Callable[[str], None] = print,
) -> SweepSummary:
    """Run the trials of ``spec`` (module docstring); returns what happened to each.

    Parameters
    ----------
    spec : the sweep (paths as the trials will see them).
    out : the sweep folder.
    executor : where trials run (:mod:`policies.sweep.executors`).
    runner : what a trial does (:class:`policies.sweep.stages.CliTrialRunner`; tests: fakes).
    only : axis -> values to keep (:func:`parse_only`); None: every trial.
    retry_failed : run failed trials again.
    log : progress lines.
    """
    out = Path(out).resolve()
    trials = select_trials(spec.trials(), only or {})
    if not trials:
        raise SweepError(f"--only {dict(only or {})}: no trial of {spec.path or spec.name} matches")
    summary = SweepSummary()
    with _sweep_lock(out):
        check_folder_spec(spec, out)
        jobs = []
        for trial in trials:
            folder = out / "trials" / trial.id
            status = read_status(folder)
            if status is None:
                StatusFile(folder, trial.id).write()  # pending: the folder says so from now on
            elif status.state == "done":
                summary.skipped.append(trial.id)
                continue
            elif status.state == "failed" and not retry_failed:
                summary.failed[trial.id] = status.error or "failed"
                continue
            jobs.append(TrialJob(runner, trial, str(folder)))
        log(
            f"sweep {spec.name}: {len(trials)} trials in {out} ({len(summary.skipped)} done before, {len(jobs)} to run)"
        )
        count = [0]

        def on_done(outcome: TrialOutcome) -> None:
            count[0] += 1
            if outcome.state == "done":
                summary.done.append(outcome.trial)
                assemble(out)
            elif outcome.state == "busy":
                summary.busy.append(outcome.trial)
            else:
                summary.failed[outcome.trial] = outcome.error or outcome.state
            if outcome.resumed:
                summary.resumed.append(outcome.trial)
            what = outcome.state + (f": {outcome.error}" if outcome.error else "")
            log(f"[{count[0]}/{len(jobs)}] {outcome.trial} {what} ({outcome.seconds / 60:.1f} min)")
            sys.stdout.flush()

        executor.run(jobs, on_done)
        assemble(out)
    return summary
