"""``policies`` command line: train, eval, select, export, sweep, report.

::

    policies train --task pointnav --scenes procgen-mini --split train --augment dyn:6+crop \\
        --preset cpu --steps 5e6 --envs 16 --seed 0 --out runs/dyn6 [--resume]
    policies select runs/dyn6 --on val1 --episodes 100       # best checkpoint on val1 -> selected.json
    policies eval runs/dyn6 --split val2 --episodes 100      # the selected checkpoint, on val2
    policies eval --baseline random --scenes procgen-mini --split val2 --out runs/random-val2
    policies eval runs/dyn6 --split val2 --episodes 20 --video 2   # + 2 episode videos (MP4)
    policies export runs/dyn6 --format onnx --out dyn6.onnx        # or --format torchscript
    policies sweep sweeps/smoke.yaml --out sweeps/smoke [--executor ray]   # a spec's trials (policies.sweep)
    policies report sweeps/smoke                                   # report.md: tables, heatmap, findings

Every argument is checked before anything heavy starts (no scene generated, no environment or
network built); a bad one ends with one line ``policies: error: ...`` and exit status 2. Multi-GPU
and multi-node: ``torchrun --nproc_per_node=K -m policies train ...`` (``--device cuda``: one GPU
per process; CPU processes use gloo).
"""

from __future__ import annotations

import argparse
import math
import shlex
import sys
import warnings
from pathlib import Path

from policies.config import INT_RANGES, MAX_MINUTES, PRESETS
from policies.errors import ConfigError, UsageError

PROJECT_PACKAGES = ("policies", "scenekit", "crowd", "augment")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> None:  # argparse's own errors, one line as ours
        raise UsageError(f"{message} (see '{self.prog} --help')")


def _bound(value: int) -> str:
    """``1e12`` for a large power of ten, else the digits (range messages)."""
    digits = str(value)
    if value >= 10**6 and digits.strip("0") == "1":
        return f"1e{len(digits) - 1}"
    return digits


def _number(text: str) -> float:
    """``float(text)``, or NaN when ``text`` is no number (so every range check refuses it)."""
    try:
        return float(text)
    except ValueError:
        return math.nan


def _integer(name: str):
    """argparse type: an integer in :data:`policies.config.INT_RANGES` ``[name]``."""
    low, high = INT_RANGES[name]

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = None
        if value is None or not low <= value <= high:
            raise argparse.ArgumentTypeError(f"expected an integer in [{_bound(low)}, {_bound(high)}], got {text!r}")
        return value

    return parse


def integer_list(name: str):
    """argparse type: comma-separated integers, each in :data:`policies.config.INT_RANGES` ``[name]``
    (e.g. frame sides ``64,48`` for ``depth_size``); a blank entry is skipped."""
    one = _integer(name)

    def parse(text: str) -> list[int]:
        try:
            return [one(item) for item in text.split(",") if item.strip()]
        except argparse.ArgumentTypeError as error:
            raise argparse.ArgumentTypeError(f"{error} (in {text!r})") from None

    return parse


def _steps(name: str):
    """argparse type: whole environment steps, e.g. 5e6, in :data:`policies.config.INT_RANGES` ``[name]``."""
    low, high = INT_RANGES[name]

    def parse(text: str) -> int:
        value = _number(text)
        if not low <= value <= high or value != int(value):
            raise argparse.ArgumentTypeError(
                f"expected a whole number of steps in [{_bound(low)}, {_bound(high)}] (e.g. 5e6), got {text!r}"
            )
        return int(value)

    return parse


def _stop_probability(text: str) -> float:
    """argparse type: ``ModelConfig.stop_prob``, a number in [0, 1)."""
    value = _number(text)
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1), got {text!r}")
    return value


def _length(text: str) -> float:
    """argparse type: a length in m, a finite number >= 0 (0: off)."""
    value = _number(text)
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a length in [0, inf) m, got {text!r}")
    return value


def route_cap(text: str) -> float:
    """argparse type: the longest start-goal geodesic of episodes, a finite number of m above 1 (Habitat's
    shortest route, ``scenekit.EpisodeSettings.min_geodesic``)."""
    value = _number(text)
    if not (math.isfinite(value) and value > 1):
        raise argparse.ArgumentTypeError(f"expected a length in (1, inf) m, got {text!r}")
    return value


def _minutes(text: str) -> float:
    """argparse type: a time budget in (0, :data:`policies.config.MAX_MINUTES`] minutes."""
    value = _number(text)
    if not 0 < value <= MAX_MINUTES:
        raise argparse.ArgumentTypeError(f"expected a number of minutes in (0, {_bound(MAX_MINUTES)}], got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="policies", description="Train and evaluate dynnav navigation policies.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("train", help="train a policy with PPO (rsl-rl, DD-PPO hyperparameters)")
    p.add_argument("--task", help="pointnav, socialnav, ... (policies.envs.tasks.TASKS; default pointnav)")
    p.add_argument("--scenes", help="dataset card name or .yaml, or a folder of meshes (default procgen-mini)")
    p.add_argument("--split", help="split of the card / sub-folder (default train)")
    p.add_argument("--augment", help="augmentation spec, e.g. dyn:6+crop, dyn:0-12, cutout, none (default none)")
    p.add_argument("--preset", help=f"model and run preset: {', '.join(PRESETS)} (default cpu)")
    p.add_argument(
        "--steps", type=_steps("total_steps"), help="environment steps in total, e.g. 5e6 (default: the preset's)"
    )
    p.add_argument("--envs", type=_integer("num_envs"), help="environments per process (cpu 16, paper 8)")
    p.add_argument("--seed", type=_integer("seed"), help="run seed (default 0)")
    p.add_argument("--out", help="run folder, e.g. runs/dyn6")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its newest checkpoint")
    p.add_argument(
        "--num-train-scenes", type=_integer("num_train_scenes"), help="train on the first K scenes of the split"
    )
    p.add_argument("--workers", type=_integer("workers"), help="environment processes (0: in this process)")
    p.add_argument("--depth-size", type=_integer("depth_size"), help="depth frame side in pixels (cpu 64, paper 128)")
    p.add_argument(
        "--threads",
        type=_integer("learner_threads"),
        help="torch threads of the learner (default: cores - workers in rollouts, all in updates)",
    )
    p.add_argument("--device", help="cpu, cuda or cuda:N (default cpu)")
    p.add_argument(
        "--precision", help="network arithmetic: fp32 (default), bf16, or auto (bf16 where the device has it natively)"
    )
    p.add_argument(
        "--aux",
        help="auxiliary tasks beyond the paper, comma-separated: inverse_dynamics, cpca (default none)",
    )
    p.add_argument(
        "--stop-prob",
        type=_stop_probability,
        help="beyond the paper: initial probability of a learned stop action, in (0, 1); 0 = the paper's "
        "stop box only (default: the preset's)",
    )
    p.add_argument(
        "--stop-warmup",
        type=_steps("stop_warmup_steps"),
        help="environment steps before the learned stop is on (default: the preset's)",
    )
    p.add_argument(
        "--goal-proximity",
        type=_length,
        help="beyond the paper: the state embedding also reads exp(-d / L) of the goal distance d, "
        "L in m (e.g. 0.2); 0 = the paper's inputs (default: the preset's)",
    )
    p.add_argument(
        "--stop-box-warmup",
        type=_steps("stop_box_warmup_steps"),
        help="beyond the paper: environment steps before the velocities' stop box ends episodes "
        "(until then it drives slowly; default: the preset's, 0)",
    )
    p.add_argument(
        "--max-geodesic",
        type=route_cap,
        help="beyond the paper: training episodes' longest start-goal geodesic in m (default: Habitat's 30; "
        "500 steps at 0.5 m/s drive 25 m)",
    )
    p.add_argument(
        "--checkpoint-every", type=_integer("checkpoint_every"), help="updates between checkpoints (cpu 10, paper 50)"
    )
    p.add_argument("--config", help="a run config YAML (e.g. another run's config.yaml); flags override it")
    p.add_argument("--data-dir", help="generated scenes and navmesh caches (default runs/data)")
    p.add_argument("--sim", help="motion model: kinematic (Habitat-like sliding, default) or dynamic (iGibson-like)")
    p.add_argument("--pedestrian-model", help="pedestrians: paper (back-and-forth, default) or orca (pyrvo)")
    p.add_argument(
        "--max-minutes",
        type=_minutes,
        help="stop at the first checkpoint after this many minutes (one process only)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")

    for name, text in (
        ("eval", "evaluate a checkpoint or a baseline deterministically on fixed episodes"),
        ("select", "evaluate every checkpoint of a run and pick the best (writes RUN/selected.json)"),
    ):
        p = sub.add_parser(name, help=text)
        if name == "eval":
            p.add_argument("target", nargs="?", help="run folder or checkpoint file (omit with --baseline)")
            p.add_argument("--baseline", help="random or forward instead of a trained policy")
            p.add_argument("--split", help="split to evaluate on (default val)")
            p.add_argument(
                "--checkpoint",
                default="auto",
                help="in a run folder: auto (selected.json, else newest), latest, selected, model_XXXX "
                "or model_XXXX_avgK",
            )
            p.add_argument("--out", help="output folder (default RUN/eval/SPLIT-CHECKPOINT)")
            p.add_argument("--plots", type=_integer("plots"), default=4, help="episodes drawn (default 4)")
            p.add_argument(
                "--depth-size", type=_integer("depth_size"), help="depth frame side of a baseline (default 64)"
            )
            p.add_argument(
                "--video",
                type=_integer("video"),
                default=0,
                help="episodes recorded as MP4 (depth beside the top-down map; GIF without imageio-ffmpeg; default 0)",
            )
        else:
            p.add_argument("target", help="run folder")
            p.add_argument("--on", default="val1", help="split to select on (default val1)")
            p.add_argument(
                "--average-last",
                type=_integer("average_last"),
                default=0,
                help="also a candidate: the average of the K newest checkpoints' weights "
                "(RUN/checkpoints/model_XXXX_avgK.pt; default 0: none)",
            )
        p.add_argument(
            "--episodes", type=_integer("episodes"), help="episodes generated (default 100; not with --episodes-file)"
        )
        p.add_argument(
            "--pedestrians", type=_integer("pedestrians"), help="pedestrians per episode (default: the task's)"
        )
        p.add_argument("--task", help="task (default: the run's, pointnav for baselines)")
        p.add_argument("--scenes", help="dataset card or folder (default: the run's; procgen-mini for baselines)")
        p.add_argument("--seed", type=_integer("seed"), default=0, help="episode seed (default 0: same for all)")
        p.add_argument(
            "--episodes-file", help="Habitat PointNav json.gz to use instead of generated episodes (all of them)"
        )
        p.add_argument(
            "--max-geodesic",
            type=route_cap,
            help="generated episodes' longest start-goal geodesic in m (default: Habitat's 30, whatever the "
            "run trained on; not with --episodes-file)",
        )
        p.add_argument("--workers", type=_integer("workers"), default=2, help="evaluation processes (default 2)")
        p.add_argument("--data-dir", help="generated scenes and navmesh caches (default: the run's or runs/data)")
        p.add_argument("--sim", help="motion model: kinematic or dynamic (the iGibson side); default: the run's")
        p.add_argument("--pedestrian-model", help="pedestrians: paper or orca (pyrvo); default: the run's")
        p.add_argument("--quiet", action="store_true", help="less output")

    p = sub.add_parser("export", help="write a run's policy as a TorchScript or ONNX file (no dynnav needed to run it)")
    p.add_argument("target", help="run folder or checkpoint file")
    p.add_argument("--format", required=True, help="torchscript (runs with torch alone) or onnx (onnxruntime alone)")
    p.add_argument("--out", required=True, help="output file, e.g. policy.pt or policy.onnx")
    p.add_argument(
        "--checkpoint",
        default="auto",
        help="in a run folder: auto (selected.json, else newest), latest, selected, model_XXXX, model_XXXX_avgK",
    )

    from policies.sweep.cli import add_parsers as add_sweep_parsers

    add_sweep_parsers(sub)  # sweep, report
    return parser


# ----- train -----
def run_config_of(args: argparse.Namespace):
    """The RunConfig of ``policies train`` arguments (preset defaults <- --config / stored run <- flags)."""
    from policies.config import RunConfig, changed_on_resume, merge, preset_defaults, read_yaml

    check_task(args.task)
    if args.preset is not None and args.preset not in PRESETS:
        raise UsageError(f"unknown preset {args.preset!r}; valid presets: {', '.join(PRESETS)}")
    if args.out is None:
        raise UsageError("--out is required (the run folder, e.g. runs/my-run)")
    check_folder(args.out, "--out")
    if args.data_dir is not None:
        check_folder(args.data_dir, "--data-dir")
    stored = Path(args.out) / "config.yaml"
    base = {}
    if args.resume and stored.is_file():
        if args.config is not None:
            raise UsageError(f"--resume reads {stored}; leave out --config")
        base = read_yaml(stored)
    elif args.config is not None:
        base = read_yaml(args.config)
    _check_sections(base, stored if args.resume and stored.is_file() else args.config)
    base.pop("resolved", None)
    flags = {
        "task": args.task,
        "scenes": args.scenes,
        "split": args.split,
        "augment": args.augment,
        "preset": args.preset,
        "num_train_scenes": args.num_train_scenes,
        "workers": args.workers,
        "depth_size": args.depth_size,
        "data_dir": args.data_dir,
        "learner_threads": args.threads,
        "sim": args.sim,
        "pedestrian_model": args.pedestrian_model,
        "max_geodesic": getattr(args, "max_geodesic", None),
    }
    train = {
        "total_steps": args.steps,
        "num_envs": args.envs,
        "seed": args.seed,
        "out_dir": args.out,
        "device": args.device,
        "checkpoint_every": args.checkpoint_every,
        "stop_warmup_steps": getattr(args, "stop_warmup", None),
        "stop_box_warmup_steps": getattr(args, "stop_box_warmup", None),
    }
    overrides = {k: v for k, v in flags.items() if v is not None}
    overrides["train"] = {k: v for k, v in train.items() if v is not None}
    preset = args.preset or base.get("preset") or "cpu"
    if args.preset is not None and base.get("preset") not in (None, args.preset):
        base.setdefault("train", {})["model"] = {}  # the other preset's resolved sizes do not apply
    if args.preset is not None:
        overrides["train"]["model"] = {"preset": args.preset}
    if getattr(args, "precision", None) is not None:
        overrides["train"].setdefault("model", {})["precision"] = args.precision
    if getattr(args, "aux", None) is not None:
        overrides["train"].setdefault("model", {})["aux"] = args.aux
    if getattr(args, "stop_prob", None) is not None:
        overrides["train"].setdefault("model", {})["stop_prob"] = args.stop_prob
    if getattr(args, "goal_proximity", None) is not None:
        overrides["train"].setdefault("model", {})["goal_proximity"] = args.goal_proximity
    merged = merge(merge(preset_defaults(preset), base), overrides)
    try:
        config = RunConfig.from_dict(merged)
    except ConfigError as error:
        raise UsageError(str(error)) from None
    if args.resume and stored.is_file():
        try:
            changed_on_resume(RunConfig.from_dict(base), config, stored)
        except ConfigError as error:
            raise UsageError(str(error)) from None
    return config


SECTIONS = {("train",): "TrainConfig", ("train", "model"): "ModelConfig", ("train", "ppo"): "PPOConfig"}
"""The nested sections of a run config file, and the settings each holds."""


def _check_sections(values: dict, where) -> None:
    """Each of :data:`SECTIONS` in a config file is a mapping (an empty one, ``train:``, is dropped): merged
    with the preset's, another value would be lost without a word."""
    for keys, settings in SECTIONS.items():  # "train" first: its sub-sections are then in a mapping
        parent = values if len(keys) == 1 else values.get(keys[0], {})
        if parent.get(keys[-1], {}) is None:
            del parent[keys[-1]]
        elif not isinstance(parent.get(keys[-1], {}), dict):
            raise UsageError(
                f"{where}: {'.'.join(keys)}: expected a mapping of {settings} settings, got {parent[keys[-1]]!r}"
            )


def check_task(task: str | None) -> None:
    """A task of ``policies.envs.tasks.TASKS`` (or None: the default)."""
    from policies.envs.tasks import TASKS

    if task is not None and task not in TASKS:
        raise UsageError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")


def check_folder(path: str, option: str) -> None:
    """``path`` is a folder or can be made one: no file in its place or in a parent's (it is written later)."""
    if not path:
        raise UsageError(f"{option}: expected a folder, got an empty name")
    blocking = _file_in_the_way(Path(path))
    if blocking == Path(path):
        raise UsageError(f"{option} {path}: is a file, not a folder")
    if blocking is not None:
        raise UsageError(f"{option} {path}: lies inside {blocking}, which is a file, not a folder")


def check_output_file(path: str, option: str) -> None:
    """``path`` can be written as a file: it is no folder, and no parent of it is a file."""
    if not path:
        raise UsageError(f"{option}: expected a file name, got an empty name")
    if Path(path).is_dir():
        raise UsageError(f"{option} {path}: is a folder; give a file name (e.g. {Path(path) / 'policy.pt'})")
    blocking = _file_in_the_way(Path(path).parent)
    if blocking is not None:
        raise UsageError(f"{option} {path}: lies inside {blocking}, which is a file, not a folder")


def _file_in_the_way(path: Path) -> Path | None:
    """The nearest existing one of ``path`` and its parents when it is not a folder, else None."""
    for place in (path, *path.parents):
        if place.exists():
            return None if place.is_dir() else place
    return None


def check_device(device: str) -> None:
    """``device`` is on this machine: cpu, or cuda[:N] with CUDA and N below its GPU count."""
    import torch

    if device.startswith("cuda") and not torch.cuda.is_available():
        raise UsageError(f"--device {device}: CUDA is not available on this machine (use --device cpu)")
    index = int(device.partition(":")[2] or 0)
    if device.startswith("cuda") and index >= torch.cuda.device_count():
        count = torch.cuda.device_count()
        raise UsageError(f"--device {device}: this machine has {count} CUDA device(s), cuda:0 to cuda:{count - 1}")


def cmd_train(args: argparse.Namespace) -> int:
    from policies.envs.scenes import resolve_scenes
    from policies.train.checkpoints import latest_checkpoint, resume_checkpoint

    config = run_config_of(args)
    try:  # the light checks first: nothing generated, built or loaded yet
        resolve_scenes(config.scenes, config.split, config.data_dir, config.num_train_scenes)
        resume_checkpoint(config.train.out_dir, args.resume)
    except ConfigError as error:
        raise UsageError(str(error)) from None
    check_device(config.train.device)
    from policies.train.distributed import Distributed
    from policies.train.runner import run_training

    command = shlex.join(["policies", *args.argv])
    run_training(config, resume=args.resume, max_minutes=args.max_minutes, progress=not args.quiet, command=command)
    if Distributed.from_env().rank == 0:
        newest = latest_checkpoint(config.train.out_dir)
        print(f"run folder {config.train.out_dir}: newest checkpoint {newest.name if newest else 'none'}")
    return 0


# ----- eval / select -----
def cmd_eval(args: argparse.Namespace) -> int:
    from policies.evaluate.request import EvalRequest
    from policies.evaluate.run import run_evaluation

    if (args.target is None) == (args.baseline is None):
        raise UsageError("give a run folder / checkpoint, or --baseline random|forward (one of them)")
    _check_eval_folders(args)
    request = EvalRequest.from_args(args, select=False)
    check_folder(request.out_dir, "--out" if args.out else "the output folder")
    summary = run_evaluation(request)
    _print_summary(summary, request.out_dir, args.quiet)
    return 0


def cmd_select(args: argparse.Namespace) -> int:
    from policies.evaluate.request import EvalRequest
    from policies.evaluate.run import run_selection

    _check_eval_folders(args)
    request = EvalRequest.from_args(args, select=True)
    check_folder(request.out_dir, "the output folder")
    selected = run_selection(request)
    print(
        f"selected {selected['checkpoint']} on {selected['split']}: success {selected['success']:.3f}, "
        f"SPL {selected['spl']:.3f} -> {Path(request.run_dir) / 'selected.json'}"
    )
    return 0


def _check_eval_folders(args: argparse.Namespace) -> None:
    for option, path in (("--out", getattr(args, "out", None)), ("--data-dir", args.data_dir)):
        if path is not None:
            check_folder(path, option)


def cmd_export(args: argparse.Namespace) -> int:
    import importlib.util

    from policies.agent import EXPORT_FORMATS, export_run
    from policies.evaluate.request import resolve_run

    if args.format not in EXPORT_FORMATS:
        raise UsageError(f"unknown --format {args.format!r}; valid formats: {', '.join(EXPORT_FORMATS)}")
    check_output_file(args.out, "--out")
    _, _, checkpoint = resolve_run(args.target, args.checkpoint)  # light checks before the export
    if args.format == "onnx":
        missing = [name for name in ("onnx", "onnxscript") if importlib.util.find_spec(name) is None]
        if missing:
            raise UsageError(f"--format onnx needs {' and '.join(missing)}: pip install 'dynnav[onnx]'")
    out = export_run(checkpoint, args.format, args.out)
    print(f"wrote {out} ({args.format}, {checkpoint.name}; inputs depth, state, hidden -> action, hidden)")
    return 0


def _print_summary(summary: dict, out_dir: str, quiet: bool) -> None:
    from policies.evaluate.report import metrics_table

    if not quiet:
        print(metrics_table({summary["label"]: summary["metrics"]}, {summary["label"]: summary["episodes"]}))
    print(f"wrote {Path(out_dir) / 'metrics.json'}")


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    """dynnav's warnings as one line ``policies: warning: ...`` (others as Python shows them)."""
    root = Path(__file__).resolve().parents[1]
    if any(Path(filename).resolve().is_relative_to(root / name) for name in PROJECT_PACKAGES):
        return f"policies: warning: {message}\n"
    return _PYTHON_FORMAT_WARNING(message, category, filename, lineno, line)


_PYTHON_FORMAT_WARNING = warnings.formatwarning


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``policies`` console script and ``python -m policies``."""
    warnings.formatwarning = _one_line_warning
    try:
        return _run(sys.argv[1:] if argv is None else list(argv))
    finally:
        warnings.formatwarning = _PYTHON_FORMAT_WARNING


def _run(argv: list[str]) -> int:
    from policies.sweep.cli import cmd_report, cmd_sweep

    commands = {"train": cmd_train, "eval": cmd_eval, "select": cmd_select, "export": cmd_export}
    commands.update(sweep=cmd_sweep, report=cmd_report)
    try:
        args = build_parser().parse_args(argv)
        args.argv = argv
        return commands[args.command](args)
    except UsageError as error:
        print(f"policies: error: {error}", file=sys.stderr)
        return 2
    except Exception as error:  # noqa: BLE001 - dynnav's own errors end in one line, others propagate
        if type(error).__module__.split(".")[0] not in PROJECT_PACKAGES:
            raise
        print(f"policies: error: {error}", file=sys.stderr)
        return 2 if isinstance(error, ConfigError) else 1
    except KeyboardInterrupt:
        print("policies: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
