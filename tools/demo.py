"""``make demo``: the main job of dynnav, small enough for a laptop (2 CPU cores: ~12 minutes, ~14 with the setup).

1. generate the procgen-mini dataset (6 small scan-style apartments) and build their navmeshes;
2. train a ``cpu``-preset PointNav agent with dynamic obstacle augmentation (``--augment dyn:3``,
   the paper's smallest count) on the 4 training scenes for ``--steps`` environment steps (default
   400k; or ``--minutes`` of wall clock). 3 pedestrians, not the paper's 6 of its 8-scene studies:
   procgen-mini's apartments are small, and with 6 pedestrians 76-83% of the training episodes ended
   in a pedestrian collision and the agent learned nothing in 500k steps (held-out success 0.06,
   against 0.48 with 3; ``results/learning/demo.md``). Beyond the paper, the agent's state also
   reads exp(-d / 0.2 m) of the goal distance d (``--goal-proximity``): without it the demo's agent
   spun in place on the goal and scored 0.00, with it 0.72 (same command, seed 0);
3. evaluate it deterministically on the 2 held-out val scenes, against the random and the
   always-forward baselines on the same episodes;
4. write ``OUT/report.md``: the metric table, the learning curve, a trajectory image and a video of
   one evaluation episode (MP4; a GIF where no ffmpeg encoder is installed).

Every step is a ``policies`` command, printed before it runs, so each can be repeated by hand.
"""

from __future__ import annotations

import argparse
import json
import os
import shlex
import shutil
import subprocess
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]


def run(command: list[str], log: list[str]) -> float:
    """Run one ``policies`` command (this interpreter), echoing it; returns its wall seconds."""
    text = shlex.join(["policies", *command])
    print(f"\n$ {text}", flush=True)
    log.append(text)
    start = time.perf_counter()
    subprocess.run([sys.executable, "-m", "policies", *command], check=True, cwd=REPO)
    return time.perf_counter() - start


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="runs/demo", help="demo folder (default runs/demo)")
    parser.add_argument("--steps", type=int, default=400_000, help="training steps (default 400000)")
    parser.add_argument(
        "--minutes", type=float, default=None, help="train for this wall-clock budget instead of --steps"
    )
    parser.add_argument("--augment", default="dyn:3", help="training augmentation (default dyn:3)")
    parser.add_argument("--episodes", type=int, default=50, help="evaluation episodes per policy (default 50)")
    parser.add_argument("--envs", type=int, default=16, help="training environments (default 16, the cpu preset)")
    parser.add_argument("--depth-size", type=int, default=64, help="depth frame side (default 64, the cpu preset)")
    parser.add_argument("--workers", type=int, default=2, help="environment / evaluation processes (default 2)")
    parser.add_argument("--checkpoint-every", type=int, default=5, help="updates between checkpoints (default 5)")
    parser.add_argument(
        "--stop-box-warmup",
        type=int,
        default=100_000,
        help="steps before the stop box ends episodes (default 100000; the cpu preset's 200k are sized for 2.4M)",
    )
    parser.add_argument(
        "--goal-proximity",
        type=float,
        default=0.2,
        help="the state also reads exp(-d / L) of the goal distance d (default 0.2 m; 0: the paper's inputs)",
    )
    parser.add_argument("--config", default=None, help="extra run config YAML for policies train (tests)")
    args = parser.parse_args(argv)

    out = (REPO / args.out).resolve() if not Path(args.out).is_absolute() else Path(args.out)
    if out.exists():
        shutil.rmtree(out)  # a demo always starts fresh
    data, run_dir = out / "data", out / "train"
    commands: list[str] = []
    started = time.perf_counter()
    print(f"dynnav demo -> {out}  ({os.cpu_count()} CPU cores)", flush=True)

    budget = ["--max-minutes", str(args.minutes), "--steps", "1e9"] if args.minutes else ["--steps", str(args.steps)]
    train = [
        "train",
        "--task",
        "pointnav",
        "--scenes",
        "procgen-mini",
        "--split",
        "train",
        "--augment",
        args.augment,
        "--preset",
        "cpu",
        "--envs",
        str(args.envs),
        "--depth-size",
        str(args.depth_size),
        "--workers",
        str(args.workers),
        "--seed",
        "0",
        "--checkpoint-every",
        str(args.checkpoint_every),
        "--stop-box-warmup",
        str(args.stop_box_warmup),
        "--goal-proximity",
        str(args.goal_proximity),
        "--data-dir",
        str(data),
        "--out",
        str(run_dir),
        *budget,
        *(["--config", args.config] if args.config else []),
    ]
    train_seconds = run(train, commands)

    common = [
        "--split",
        "val",
        "--episodes",
        str(args.episodes),
        "--workers",
        str(args.workers),
        "--seed",
        "0",
        "--data-dir",
        str(data),
        "--quiet",
    ]
    eval_seconds = run(
        ["eval", str(run_dir), "--checkpoint", "latest", "--out", str(out / "eval-agent"), "--video", "1", *common],
        commands,
    )
    for baseline in ("random", "forward"):
        eval_seconds += run(
            [
                "eval",
                "--baseline",
                baseline,
                "--scenes",
                "procgen-mini",
                "--depth-size",
                str(args.depth_size),
                "--plots",
                "1",
                "--out",
                str(out / f"eval-{baseline}"),
                *common,
            ],
            commands,
        )

    total = time.perf_counter() - started
    write_report(out, run_dir, commands, train_seconds, eval_seconds, total, args.augment, args.goal_proximity)
    print(f"\nwrote {out / 'report.md'} ({(time.perf_counter() - started) / 60:.1f} min)")
    return 0


def verdict(results: dict[str, dict]) -> str:
    """One sentence on the agent's held-out success against the baselines', computed from ``results``
    (label -> ``metrics.json``; the agent first): the demo's goal is >= 0.5 with both baselines near 0."""
    (agent, summary), *baselines = results.items()
    success = summary["metrics"]["success"]["mean"]
    others = ", ".join(f"{label} {s['metrics']['success']['mean']:.2f}" for label, s in baselines)
    best = max(s["metrics"]["success"]["mean"] for _, s in baselines)
    if success >= 0.5 and best <= 0.1:
        outcome = "it reaches the demo's goal (>= 0.5 with both baselines near 0)"
    elif success > best and success < 0.5:
        outcome = "above the baselines, below the demo's goal of 0.5 (train longer: --steps)"
    elif success > best:
        outcome = "above the baselines, but a baseline scores above 0.1 (the episodes are too easy to tell)"
    else:
        outcome = "not above the baselines: nothing measurable was learned in this budget"
    return f"**Held-out success: {success:.2f}** for the {agent} against {others}: {outcome}."


def write_report(
    out: Path,
    run_dir: Path,
    commands: list[str],
    train_seconds: float,
    eval_seconds: float,
    total_seconds: float,
    augment: str = "dyn:3",
    goal_proximity: float = 0.2,
) -> Path:
    sys.path.insert(0, str(REPO))
    from policies.evaluate.report import plot_learning_curve, read_progress, write_comparison_report

    results = {
        label: json.loads((out / folder / "metrics.json").read_text())
        for label, folder in (
            (f"trained agent ({augment})", "eval-agent"),
            ("random actions", "eval-random"),
            ("always forward", "eval-forward"),
        )
    }
    series = read_progress(run_dir)
    steps, updates = int(series["env_steps"][-1]), int(series["iteration"][-1])
    curve = plot_learning_curve(
        run_dir, out / "learning_curve.png", title=f"PointNav, cpu preset, {augment} (procgen-mini)"
    )
    trajectories = sorted((out / "eval-agent" / "trajectories").glob("*.png"))
    images = {"Learning curve (training episodes)": curve}
    if trajectories:
        shutil.copy(trajectories[0], out / "trajectory.png")
        images["A trajectory of the trained agent (val scene)"] = out / "trajectory.png"
    videos = sorted((out / "eval-agent" / "videos").glob("episode_*"))  # .mp4, or .gif without imageio-ffmpeg
    film = []
    if videos:
        name = f"episode{videos[0].suffix}"
        shutil.copy(videos[0], out / name)
        if videos[0].suffix == ".gif":  # a GIF shows inline like the other images
            images["An evaluation episode: the depth the agent saw beside the top-down map"] = out / name
        else:
            film = [
                "## An evaluation episode",
                "",
                f"[{name}]({name}): the depth frame the agent saw beside the top-down map, with its "
                "trajectory, the goal and any pedestrians (10 frames/s).",
                "",
            ]
    agent = results[f"trained agent ({augment})"]
    inputs = (
        f" and, beyond the paper, exp(-d / {goal_proximity:g} m) of the goal distance d as an input"
        " (`--goal-proximity`)"
        if goal_proximity > 0
        else ""
    )
    intro = [
        verdict(results),
        "",
        f"Trained for {steps:,} environment steps ({updates} PPO updates, {train_seconds / 60:.1f} min, "
        f"{steps / max(train_seconds, 1e-9):.0f} steps/s including setup) on the 4 training scenes of procgen-mini, "
        f"with augmentation `{augment}` (`dyn:N`: N pedestrians in every training episode){inputs}; evaluated "
        f"deterministically (Gaussian mean) on {agent['episodes']} fixed episodes of the 2 held-out val scenes "
        f"without pedestrians, like the baselines (same episodes, sha256 {agent['episodes_sha256'][:12]}).",
        "",
        f"Checkpoint: `{Path(agent['checkpoint']).relative_to(out)}`. Evaluation took {eval_seconds / 60:.1f} min; "
        f"the whole demo {total_seconds / 60:.1f} min on {os.cpu_count()} CPU cores.",
        "",
        f"{steps:,} steps are {100 * steps / 500e6:.2g}% of the paper's 500M; one seed, no checkpoint selection. "
        "The paper's protocol (3 seeds, checkpoint chosen on val1, reported on val2) is "
        "`policies select RUN --on val1` then `policies eval RUN --split val2`.",
    ]
    appendix = [*film, "## Commands", "", *[f"    {command}" for command in commands], ""]
    return write_comparison_report(
        out / "report.md", "dynnav demo: PointNav with dynamic obstacle augmentation", intro, results, images, appendix
    )


if __name__ == "__main__":
    sys.exit(main())
