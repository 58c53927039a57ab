"""Does training learn? The ``cpu`` preset on PointNav for a wall-clock budget, against two baselines.

Trains ``policies train``'s pipeline (run_training: VecNavEnv of NavEnvs, rsl-rl PPO, DD-PPO
settings) on the first 8 training scenes of a dataset card (default procgen-scan, Gibson-4+-like
homes) for ``--minutes`` (or ``--steps`` environment steps, resumable with ``--resume``), then
evaluates deterministically on fixed episodes of held-out scenes
(``policies eval``'s evaluation):

1. the final checkpoint on ``--val-scenes`` val1 scenes, with the random-action and always-forward
   baselines on the same episodes (``agent`` / ``random`` / ``forward``; ``--no-baselines`` leaves
   them out);
2. the paper's protocol (``policies select`` then ``policies eval``), when ``--select N`` > 0: N
   checkpoints spread evenly over the run (the final one included) on those val1 episodes (on the
   first K val1 scenes with ``--select-scenes K``), the best
   (success, then SPL, then the later) reported on ``--val-scenes`` val2 scenes, with the baselines
   and the final checkpoint on the same val2 episodes (``val2_<policy>``).

Prints ``name: value`` lines: ``curve_<k>_env_steps`` / ``curve_<k>_train_success`` /
``curve_<k>_train_return`` (about 10 points of the training curve: success and return of the
episodes that ended in that rollout, smoothed over the neighbouring updates), then
``<policy>_success`` / ``<policy>_spl`` / ``<policy>_distance_to_goal`` / ``<policy>_collisions``
and ``<policy>_success_geodesic_<bin>`` (success by the start's geodesic distance, bins ``0_3m``,
``3_6m``, ``6_9m``, ``9m_plus``: ``policies.evaluate.run.by_geodesic``) for agent, random, forward;
with ``--select``: ``val1_<checkpoint>_success`` / ``_spl`` per candidate, ``selected_checkpoint``,
``selected_env_steps`` and the ``val2_<policy>_<metric>`` lines
for selected, last, random, forward (and ``averaged``: with ``--average-last K`` the average of the K
newest checkpoints' weights, ``model_XXXX_avgK``, is a val1 candidate too and reported on val2 beside
them; with ``--val2-at-minutes M`` the newest checkpoint written within M minutes of training is
reported on val2 as ``at_<M>min``); then ``train_env_steps`` and ``train_minutes`` (not with
``--skip-training``). With ``--seeds K`` > 1 each seed trains in ``OUT/seed_<seed>`` one after the
other (never two at once: they would share the cores) and its lines carry a ``seed<seed>_`` prefix.
Then, over the seeds: ``val2_selected_success_mean`` / ``_std``, ``val2_selected_spl_mean``,
``val2_last_success_mean``, ``minutes_to_train_success_0.5_mean`` (wall minutes until the training
success, a 10-update trailing mean, first reaches 0.5; over the seeds that reach it, counted in
``seeds_reaching_train_success_0.5``), ``train_steps_per_s_mean``, ``learning_curves_png`` (every
seed's training curve in one PNG), ``wall_minutes``, ``loadavg_1min``. The run folder keeps
config.yaml, progress.csv, TensorBoard logs, checkpoints and the evaluations; ``--skip-training``
evaluates the runs already there with their own config.yaml (the training options are then
ignored). ``--set train.model.stop_prob=0.01`` (repeatable) trains a recipe variant;
``--max-geodesic M`` caps the routes of training and of every evaluation at M meters.

    .venv/bin/python bench/learning.py [--minutes 10 | --steps 1300000 [--resume]] [--scenes procgen-scan]
                                       [--seeds 3] [--set KEY=VALUE] [--episodes 30] [--select 6]
                                       [--precision bf16] [--skip-training] [--select-scenes 7]
                                       [--average-last 10] [--val2-at-minutes 30] [--no-baselines]
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sys
import time
from pathlib import Path

# bench/crowd.py would shadow the crowd package (a script's folder comes first on sys.path)
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from policies.cli import route_cap  # noqa: E402
from policies.config import RunConfig, merge, preset_defaults  # noqa: E402
from policies.envs.scenes import evaluation_episodes, nav_env_config, prepare_scenes, resolve_scenes  # noqa: E402
from policies.errors import ConfigError  # noqa: E402
from policies.evaluate.episodes import PolicySpec, evaluation_pool  # noqa: E402
from policies.evaluate.report import plot_learning_curves, read_progress, smooth  # noqa: E402
from policies.evaluate.run import bin_key, evaluate, select_checkpoint  # noqa: E402
from policies.train.checkpoints import (  # noqa: E402
    average_checkpoints,
    averaged_path,
    checkpoints,
    latest_checkpoint,
)
from policies.train.runner import run_training  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--minutes", type=float, default=10.0, help="training wall-clock budget (default 10)")
    parser.add_argument(
        "--steps", type=int, default=None, help="train for this many environment steps instead of --minutes"
    )
    parser.add_argument("--resume", action="store_true", help="continue the run in --out (with --steps)")
    parser.add_argument("--scenes", default="procgen-scan", help="dataset card (default procgen-scan)")
    parser.add_argument("--train-scenes", type=int, default=8, help="first K training scenes (default 8)")
    parser.add_argument("--val-scenes", type=int, default=2, help="first K val1 and val2 scenes (default 2)")
    parser.add_argument(
        "--select-scenes",
        type=int,
        default=None,
        help="first K val1 scenes for the checkpoint selection (default --val-scenes; the card's 7 average "
        "over more homes); val2 keeps --val-scenes",
    )
    parser.add_argument("--episodes", type=int, default=30, help="evaluation episodes per policy (default 30)")
    parser.add_argument("--augment", default="none", help="augmentation spec (default none)")
    parser.add_argument("--envs", type=int, default=16, help="training environments (default 16)")
    parser.add_argument("--workers", type=int, default=2, help="environment / evaluation processes (default 2)")
    parser.add_argument("--seed", type=int, default=0, help="run seed (default 0; the first of --seeds)")
    parser.add_argument(
        "--seeds", type=int, default=1, help="seeds --seed, --seed + 1, ... each in OUT/seed_<k> (default 1: OUT)"
    )
    parser.add_argument("--out", default="runs/bench/learning", help="run folder (replaced)")
    parser.add_argument("--data-dir", default="runs/bench/data", help="generated scenes and navmeshes")
    parser.add_argument(
        "--select",
        type=int,
        default=6,
        help="checkpoints to select among on val1 for the val2 report (default 6; 0: skip)",
    )
    parser.add_argument(
        "--average-last",
        type=int,
        default=0,
        help="also select among the average of the K newest checkpoints' weights (model_XXXX_avgK) and "
        "report it on val2 as 'averaged' (default 0: none)",
    )
    parser.add_argument(
        "--val2-at-minutes",
        type=float,
        action="append",
        default=[],
        metavar="M",
        help="also report on val2 the newest checkpoint written within M wall-clock minutes of training "
        "(repeatable, e.g. 30 for the issue's ablation column; with --select)",
    )
    parser.add_argument("--skip-training", action="store_true", help="evaluate the run already in --out")
    parser.add_argument(
        "--no-baselines",
        action="store_true",
        help="leave out the random and always-forward baselines (about a third of the evaluation time; "
        "they score 0 on these episodes in every run so far)",
    )
    parser.add_argument(
        "--precision", default="fp32", help="encoder arithmetic: fp32 (default, the paper's), bf16 or auto"
    )
    parser.add_argument(
        "--max-geodesic",
        type=route_cap,
        default=None,
        metavar="M",
        help="routes of at most M m (default Habitat's 30) in training and in every evaluation "
        "(RunConfig.max_geodesic; its own cached episodes)",
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a run-config field by its dotted path, the value read as YAML, e.g. "
        "train.model.stop_prob=0.01 or train.ppo.entropy_coef=0.001 (repeatable; a recipe variant)",
    )
    args = parser.parse_args()
    try:
        variant = dotted_overrides(args.set)
    except ValueError as error:
        parser.error(str(error))
    if args.max_geodesic is not None:
        variant = merge(variant, {"max_geodesic": args.max_geodesic})

    if args.resume and args.steps is None and not args.skip_training:
        parser.error("--resume needs --steps (a time budget cannot be resumed)")
    if args.seeds < 1:
        parser.error("--seeds must be >= 1")
    started = time.perf_counter()
    seeds = [args.seed + k for k in range(args.seeds)]
    root = Path(args.out)
    runs = {seed: root if len(seeds) == 1 else root / f"seed_{seed}" for seed in seeds}
    if len(seeds) > 1 and root.exists() and not (args.resume or args.skip_training):
        shutil.rmtree(root)
    figures = {}
    for seed, out in runs.items():
        if args.skip_training and latest_checkpoint(out) is None:
            parser.error(f"--skip-training: {out} holds no checkpoints")
        prefix = "" if len(seeds) == 1 else f"seed{seed}_"
        try:
            figures[seed] = run_seed(args, variant, seed, out, prefix)
        except ConfigError as error:
            parser.error(str(error))
    summarize(figures, runs, root)
    print(f"wall_minutes: {(time.perf_counter() - started) / 60:.1f}")
    print(f"loadavg_1min: {os.getloadavg()[0]:.2f}")
    return 0


def run_seed(args, variant: dict, seed: int, out: Path, prefix: str) -> dict[str, float]:
    """Train (unless ``--skip-training``) and evaluate one seed in ``out``; print its ``prefix``ed lines.

    Returns the figures :func:`summarize` averages: ``val2_selected_success`` / ``_spl`` and
    ``val2_last_success`` (with ``--select``; ``val2_averaged_success`` with ``--average-last``),
    ``minutes_to_train_success_0.5``, ``train_steps_per_s``.
    """
    run = {
        "scenes": args.scenes,
        "split": "train",
        "num_train_scenes": args.train_scenes,
        "augment": args.augment,
        "workers": args.workers,
        "data_dir": args.data_dir,
        "train": {
            "total_steps": args.steps or 10**9,
            "num_envs": args.envs,
            "seed": seed,
            "out_dir": str(out),
            "checkpoint_every": 5,
            "model": {"precision": args.precision},
        },
    }
    config = RunConfig.from_dict(merge(merge(preset_defaults("cpu"), run), variant))
    if args.skip_training:
        config = RunConfig.from_yaml(out / "config.yaml")
    else:
        if out.exists() and not args.resume:
            shutil.rmtree(out)
        train_start = time.perf_counter()
        minutes = None if args.steps else args.minutes
        run_training(config, resume=args.resume, max_minutes=minutes, progress=True, command="bench/learning.py")
        print(f"{prefix}train_minutes: {(time.perf_counter() - train_start) / 60:.1f}")

    series = read_progress(out)
    window = max(1, len(series["iteration"]) // 10)
    success, returns = smooth(series["success"], window), smooth(series["mean_return"], window)
    for k in np.unique(np.linspace(0, len(series["iteration"]) - 1, min(10, len(series["iteration"]))).astype(int)):
        print(f"{prefix}curve_{k + 1:03d}_env_steps: {int(series['env_steps'][k])}")
        print(f"{prefix}curve_{k + 1:03d}_train_success: {success[k]:.3f}")
        print(f"{prefix}curve_{k + 1:03d}_train_return: {returns[k]:.3f}")
    figures = training_figures(series)

    checkpoint = latest_checkpoint(out)

    def agent(path):
        return PolicySpec(
            "checkpoint",
            checkpoint=str(path),
            model=vars(config.train.model),
            augment=config.augment,
            depth_size=config.depth_size,
        )

    baselines = {
        "random": PolicySpec("random", depth_size=config.depth_size),
        "forward": PolicySpec("forward", depth_size=config.depth_size),
    }
    if args.no_baselines:
        baselines = {}
    val1 = split_config(args, config, "val1", out / "eval" / "episodes")
    pool = evaluation_pool(args.workers)
    try:
        report(val1, {"agent": agent(checkpoint), **baselines}, out / "eval", prefix, args.workers, pool)
        print(f"{prefix}agent_checkpoint: {checkpoint.name}")
        averaged = None
        if args.average_last:
            averaged = averaged_path(checkpoint, args.average_last)
            if not averaged.is_file():
                averaged = average_checkpoints(out, args.average_last)
            print(f"{prefix}averaged_checkpoint: {averaged.stem}")
        if args.select > 0:
            candidates = spread(checkpoints(out), args.select) + ([averaged] if averaged else [])
            selection, select_folder = val1, out / "eval" / "select"
            if args.select_scenes not in (None, args.val_scenes):
                select_folder = out / "eval" / f"select_{args.select_scenes}_scenes"
                selection = split_config(args, config, "val1", select_folder / "episodes", args.select_scenes)
            results = {
                path.stem: evaluate(
                    agent(path),
                    selection,
                    select_folder / path.stem,
                    seed=0,
                    workers=args.workers,
                    plots=0,
                    label=path.stem,
                    pool=pool,
                )
                for path in candidates
            }
            for name, result in results.items():
                print(f"{prefix}val1_{name}_success: {result['metrics']['success']['mean']:.3f}")
                print(f"{prefix}val1_{name}_spl: {result['metrics']['spl']['mean']:.3f}")
            best = select_checkpoint(results)
            print(f"{prefix}selected_checkpoint: {best}")
            print(f"{prefix}selected_env_steps: {steps_at(series, best)}")
            val2 = split_config(args, config, "val2", out / "eval-val2" / "episodes")
            early = {}
            for minutes in args.val2_at_minutes:
                path = checkpoint_at_minutes(series, checkpoints(out), minutes)
                print(f"{prefix}val2_at_{minutes:g}min_checkpoint: {path.stem if path else 'none'}")
                if path is not None:
                    early[minutes] = path
            summaries = report(
                val2,
                {
                    "selected": agent(out / "checkpoints" / f"{best}.pt"),
                    "last": agent(checkpoint),
                    **({"averaged": agent(averaged)} if averaged else {}),
                    **{f"at_{minutes:g}min": agent(path) for minutes, path in early.items()},
                    **baselines,
                },
                out / "eval-val2",
                f"{prefix}val2_",
                args.workers,
                pool,
            )
            for policy, metric in (
                ("selected", "success"),
                ("selected", "spl"),
                ("last", "success"),
                ("averaged", "success"),
            ):
                if policy in summaries:
                    figures[f"val2_{policy}_{metric}"] = summaries[policy]["metrics"][metric]["mean"]
            for minutes in early:
                figures[f"val2_at_{minutes:g}min_success"] = summaries[f"at_{minutes:g}min"]["metrics"]["success"][
                    "mean"
                ]
    finally:
        if pool is not None:
            pool.shutdown()
    print(f"{prefix}train_env_steps: {int(series['env_steps'][-1])}")
    return figures


SUMMARY = (
    "val2_selected_success",
    "val2_selected_spl",
    "val2_last_success",
    "val2_averaged_success",
    "minutes_to_train_success_0.5",
    "train_steps_per_s",
)
"""Per-seed figures :func:`summarize` prints as ``<name>_mean`` (and ``val2_selected_success_std``)."""


def training_figures(series: dict, threshold: float = 0.5, window: int = 10) -> dict[str, float]:
    """From a run's progress series: wall minutes until the training success (trailing mean over
    ``window`` updates) first reaches ``threshold`` (NaN if never), and env steps per wall second."""
    success = smooth(series["success"], window)
    reached = np.flatnonzero(success >= threshold)
    seconds = np.asarray(series["wall_seconds"], dtype=np.float64)
    return {
        f"minutes_to_train_success_{threshold}": float(seconds[reached[0]] / 60) if len(reached) else math.nan,
        "train_steps_per_s": float(series["env_steps"][-1] / seconds[-1]) if seconds[-1] > 0 else math.nan,
    }


def summarize(figures: dict[int, dict[str, float]], runs: dict[int, Path], root: Path) -> None:
    """Print the over-seed means (and the selected success's std) and plot every seed's curve."""
    early = sorted({k for f in figures.values() for k in f if k.startswith("val2_at_")})
    for name in (*SUMMARY, *early):
        if name == "val2_averaged_success" and not any(name in f for f in figures.values()):
            continue  # no --average-last
        values = np.array([f.get(name, math.nan) for f in figures.values()], dtype=np.float64)
        finite = values[np.isfinite(values)]
        mean = float(finite.mean()) if len(finite) else math.nan
        print(f"{name}_mean: {mean:.3f}")
        if name == "val2_selected_success":
            std = float(finite.std(ddof=1)) if len(finite) > 1 else math.nan
            print(f"{name}_std: {std:.3f}")
        if name.startswith("minutes_to"):
            print(f"seeds_reaching_train_success_0.5: {len(finite)} of {len(values)}")
    png = plot_learning_curves({f"seed {seed}": run for seed, run in runs.items()}, root / "learning_curves.png")
    print(f"learning_curves_png: {png}")


def dotted_overrides(assignments: list[str]) -> dict:
    """``["train.model.stop_prob=0.01", ...]`` -> the nested override dict (values parsed as YAML)."""
    import yaml

    out: dict = {}
    for assignment in assignments:
        key, sep, text = assignment.partition("=")
        if not sep or not key or any(not part for part in key.split(".")):
            raise ValueError(
                f"--set {assignment!r}: expected KEY=VALUE with a dotted KEY, e.g. train.model.stop_prob=0.01"
            )
        *parents, leaf = key.split(".")
        node = out
        for part in parents:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise ValueError(f"--set {assignment!r}: {part!r} was set to a value above")
        node[leaf] = yaml.safe_load(text)
    return out


def split_config(args, config: RunConfig, split: str, episodes_folder: Path, limit: int | None = None):
    """The evaluation env config of the first ``limit`` (default ``--val-scenes``) scenes of ``split``
    (fixed episodes, seed 0)."""
    limit = args.val_scenes if limit is None else limit
    scenes = prepare_scenes(resolve_scenes(args.scenes, split, args.data_dir, limit=limit), progress=False)
    episodes = evaluation_episodes(
        scenes, args.episodes, seed=0, folder=episodes_folder, progress=False, max_geodesic=args.max_geodesic
    )
    return nav_env_config(scenes, "pointnav", config.depth_size, seed=0, episodes=episodes)


def report(env_config, policies: dict, folder: Path, prefix: str, workers: int, pool) -> dict[str, dict]:
    """Evaluate each policy on ``env_config``'s episodes; print its success, SPL, distance and collisions.

    Returns the evaluation summaries by policy name."""
    summaries = {}
    for name, spec in policies.items():
        summary = evaluate(spec, env_config, folder / name, seed=0, workers=workers, plots=2, label=name, pool=pool)
        for metric in ("success", "spl", "distance_to_goal", "collisions"):
            print(f"{prefix}{name}_{metric}: {summary['metrics'][metric]['mean']:.3f}", flush=True)
        for bin_name, figures in summary.get("by_geodesic", {}).items():  # "0-3m" -> success_geodesic_0_3m
            print(f"{prefix}{name}_success_geodesic_{bin_key(bin_name)}: {figures['success']:.3f}", flush=True)
        summaries[name] = summary
    return summaries


def checkpoint_at_minutes(series: dict, found: list[Path], minutes: float) -> Path | None:
    """The newest of ``found`` (``model_XXXX.pt``, sorted) whose update ended within ``minutes`` of
    the run's wall clock (``progress.csv``'s ``wall_seconds``), or None if none did."""
    iterations = np.asarray(series["iteration"], dtype=np.float64)
    seconds = np.asarray(series["wall_seconds"], dtype=np.float64)
    within = None
    for path in found:
        rows = np.flatnonzero(iterations == int(path.stem.split("_")[1]))
        if len(rows) and seconds[rows[0]] <= minutes * 60:
            within = path
    return within


def spread(checkpoints: list[Path], count: int) -> list[Path]:
    """``count`` of ``checkpoints`` (sorted) evenly spread from the first to the last, the last included."""
    picks = np.unique(np.linspace(len(checkpoints) - 1, 0, count).round().astype(int))
    return [checkpoints[k] for k in picks]


def steps_at(series: dict, checkpoint: str) -> int:
    """Env steps at the end of the update a ``model_XXXX`` checkpoint was written after."""
    iteration = int(checkpoint.split("_")[1])
    rows = np.flatnonzero(np.asarray(series["iteration"]) == iteration)
    return int(series["env_steps"][rows[0]]) if len(rows) else -1


if __name__ == "__main__":
    sys.exit(main())
