"""The ``policies sweep`` and ``policies report`` subcommands (registered by :mod:`policies.cli`).

::

    policies sweep sweeps/smoke.yaml --out sweeps/smoke [--executor local|ray] [--address ADDR]
                   [--max-parallel N] [--ray-cpus N] [--only AXIS=V[,V...]] [--data-dir DIR]
                   [--skip-failed] [--dry-run]
    policies report sweeps/smoke [--out DIR] [--replicates 10000] [--seed 0]

``sweep`` checks the spec and every trial's training arguments first (one line ``policies: error:``
and status 2 for a bad one), then runs the trials (:func:`policies.sweep.run.run_sweep`); it ends
with status 1 when a trial failed. ``--dry-run`` lists the trials, their state and the estimated
cost per arm, and runs nothing. ``report`` writes ``report.md`` and ``figures/`` from the sweep's
``results.jsonl`` (into ``--out`` with a copy of ``results.jsonl`` when given).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path


def _at_least(low: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {text!r}") from None
        if value < low:
            raise argparse.ArgumentTypeError(f"expected an integer >= {low}, got {value}")
        return value

    return parse


def add_parsers(sub) -> None:
    """Add ``sweep`` and ``report`` to the ``policies`` subcommands ``sub``."""
    p = sub.add_parser("sweep", help="run a sweep spec's trials: train, select on val1, evaluate on val2 and more")
    p.add_argument("spec", help="sweep spec YAML, e.g. sweeps/smoke.yaml")
    p.add_argument("--out", help="sweep folder (default sweeps/NAME, NAME the spec's name)")
    p.add_argument("--executor", default="local", help="local (default: this machine) or ray (a Ray cluster)")
    p.add_argument("--address", help="with --executor ray: the cluster to join (HOST:6379, ray://HOST:10001, auto)")
    p.add_argument(
        "--max-parallel",
        type=_at_least(1),
        help="trials at once (local default 1; ray default: as many as the cluster fits)",
    )
    p.add_argument("--ray-cpus", type=_at_least(1), help="CPUs of the local Ray started without --address")
    p.add_argument(
        "--only",
        action="append",
        default=[],
        metavar="AXIS=V[,V]",
        help="keep trials whose AXIS (task, num_train_scenes, pedestrians, augment, seed) takes one of "
        "the values (repeatable: all must match)",
    )
    p.add_argument("--data-dir", help="generated scenes and navmesh caches (default: the spec's fixed.data_dir)")
    p.add_argument("--skip-failed", action="store_true", help="leave failed trials failed (default: retry them)")
    p.add_argument("--dry-run", action="store_true", help="list the trials and the estimated cost; run nothing")

    p = sub.add_parser("report", help="write a sweep's report.md: tables, heatmap, findings with computed verdicts")
    p.add_argument("sweep", help="sweep folder (holding results.jsonl)")
    p.add_argument("--out", help="folder for report.md, figures/ and a copy of results.jsonl (default: the sweep's)")
    p.add_argument("--replicates", type=_at_least(100), default=10000, help="bootstrap replicates (default 10000)")
    p.add_argument("--seed", type=_at_least(0), default=0, help="bootstrap seed (default 0)")


def cmd_sweep(args: argparse.Namespace) -> int:
    from policies.sweep.executors import make_executor
    from policies.sweep.run import SweepError, check_trials, parse_only, run_sweep, select_trials
    from policies.sweep.spec import load_spec
    from policies.sweep.stages import CliTrialRunner

    spec = load_spec(args.spec)
    if args.data_dir is not None:
        spec = spec.with_data_dir(args.data_dir)
    spec = spec.resolved_paths(os.getcwd())
    out = Path(args.out or Path("sweeps") / spec.name)
    only = parse_only(args.only)
    trials = select_trials(spec.trials(), only)
    if not trials:
        raise SweepError(f"--only {' '.join(args.only)}: no trial of {args.spec} matches")
    executor = make_executor(args.executor, spec.resources, args.address, args.max_parallel, args.ray_cpus)
    configs = check_trials(spec, trials)
    if args.dry_run:
        print(dry_run_table(spec, trials, configs, out))
        return 0
    runner = CliTrialRunner(spec.name, spec.fixed, spec.protocol)
    summary = run_sweep(spec, out, executor, runner, only, retry_failed=not args.skip_failed)
    print(
        f"sweep {spec.name}: {len(summary.done)} done now, {len(summary.skipped)} done before, "
        f"{len(summary.failed)} failed, {len(summary.busy)} busy -> {out / 'results.jsonl'}"
    )
    for trial, error in sorted(summary.failed.items()):
        print(f"  failed {trial}: {error} (see {out / 'trials' / trial / 'status.json'})")
    return 1 if summary.failed or summary.busy else 0


def dry_run_table(spec, trials, configs, out: Path) -> str:
    """The trials with their state, and the estimated cost per arm and in total (hours)."""
    from policies.sweep.cost import estimate_arms
    from policies.sweep.trials import read_status

    lines = [f"sweep {spec.name}: {len(trials)} trials -> {out}", ""]
    for trial in trials:
        status = read_status(out / "trials" / trial.id)
        state = "new" if status is None else status.state
        names = [e.name + ("" if e.sim == "kinematic" else f" (sim {e.sim})") for e in trial.evaluations]
        lines.append(f"  {trial.id:<48} {state:<8} {', '.join(names)}")
    arms = estimate_arms(spec, trials, configs)
    lines += ["", "estimated cost per arm (from the spec's estimate):"]
    total = 0.0
    for arm, entry in arms.items():
        seconds = entry["seconds"]
        text = "unknown (no estimate in the spec)" if seconds is None else f"{seconds / 3600:.2f} h"
        lines.append(f"  {arm.label:<48} {entry['trials']} trials  {text}")
        total = None if seconds is None or total is None else total + seconds
    lines.append(f"total: {'unknown' if total is None else f'{total / 3600:.2f} h'}")
    return "\n".join(lines)


def cmd_report(args: argparse.Namespace) -> int:
    from policies.sweep.report import write_report

    path = write_report(args.sweep, args.out, replicates=args.replicates, seed=args.seed)
    print(f"wrote {path}")
    return 0
