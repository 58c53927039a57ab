"""An evaluation as asked for: :class:`EvalRequest`, checked before anything heavy starts.

:meth:`EvalRequest.from_args` turns ``policies eval`` / ``policies select`` arguments into a request
(run folder, checkpoint, task, scenes, split, episodes file; no scene, episode or environment is
made, the checkpoints are loaded once to check them); a bad one raises
:class:`policies.errors.UsageError`. ``--episodes N`` (how many are generated, default
:data:`DEFAULT_EPISODES`) and ``--episodes-file`` (all its episodes are run) exclude each other.
:func:`pick_checkpoint` resolves ``--checkpoint``; a corrupt checkpoint or ``selected.json`` is refused
here, naming the file (:func:`check_checkpoint`, :func:`read_selected`).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

from policies.config import INT_RANGES, RunConfig, check_max_geodesic
from policies.envs.scenes import resolve_scenes
from policies.envs.tasks import TASKS
from policies.errors import ConfigError, UsageError
from policies.evaluate.episodes import BASELINES
from policies.train.checkpoints import EVALUABLE_NAME, checkpoints, latest_checkpoint
from scenekit.settings import check_int

__all__ = ["DEFAULT_EPISODES", "EvalRequest", "check_checkpoint", "pick_checkpoint", "read_selected", "resolve_run"]

DEFAULT_EPISODES = 100
"""Episodes generated for an evaluation without ``--episodes`` or ``--episodes-file``."""


def resolve_run(target: str | Path, checkpoint: str | None = "auto"):
    """``(run folder, RunConfig, checkpoint file)`` of a run folder or a checkpoint file inside one.

    ``checkpoint`` (run folders only): "auto" (``selected.json``, else the newest), "latest",
    "selected" or ``model_XXXX`` (:func:`pick_checkpoint`); None: none is picked (the file is None
    for a run folder).

    Raises
    ------
    UsageError
        No such folder or file, no (readable) ``config.yaml`` next to the checkpoints, no such checkpoint.
    """
    target = Path(target)
    if target.is_file():
        named = EVALUABLE_NAME.fullmatch(target.stem) and target.suffix == ".pt"
        if not named or target.parent.name != "checkpoints":
            raise UsageError(
                f"{target}: expected a run folder or a checkpoint file RUN/checkpoints/model_XXXX.pt "
                "(or an averaged model_XXXX_avgK.pt)"
            )
        run_dir, chosen = target.parent.parent, target
    elif target.is_dir():
        run_dir, chosen = target, None
    else:
        raise UsageError(f"{target}: no such run folder or checkpoint file")
    if not (run_dir / "config.yaml").is_file():
        raise UsageError(f"{run_dir}: not a training run folder (no config.yaml)")
    try:
        run = RunConfig.from_yaml(run_dir / "config.yaml")
    except ConfigError as error:
        raise UsageError(str(error)) from None
    if chosen is None and checkpoint is not None:
        chosen = pick_checkpoint(run_dir, checkpoint)
    return run_dir, run, chosen


@dataclass
class EvalRequest:
    """One evaluation (or selection) as asked for; every field checked by :meth:`from_args`, the integers
    against :data:`policies.config.INT_RANGES` (ConfigError)."""

    kind: str
    split: str
    scenes: str
    data_dir: str
    task: str
    depth_size: int
    out_dir: str
    episodes: int = DEFAULT_EPISODES
    pedestrians: int | None = None
    seed: int = 0
    workers: int = 2
    plots: int = 4
    video: int = 0
    episodes_file: str | None = None
    run_dir: str | None = None
    checkpoint: str | None = None
    run: RunConfig | None = None
    quiet: bool = False
    note: str = ""
    sim: str = "kinematic"
    pedestrian_model: str = "paper"
    average_last: int = 0
    max_geodesic: float | None = None

    def __post_init__(self) -> None:
        for name in ("episodes", "pedestrians", "seed", "workers", "plots", "video", "depth_size", "average_last"):
            if getattr(self, name) is not None or name != "pedestrians":
                low, high = INT_RANGES[name]
                check_int("EvalRequest", name, getattr(self, name), low, high, ConfigError)
        if self.max_geodesic is not None:
            self.max_geodesic = check_max_geodesic("EvalRequest", self.max_geodesic)

    @classmethod
    def from_args(cls, args, select: bool) -> EvalRequest:
        try:
            return cls._from_args(args, select)
        except ConfigError as error:
            raise UsageError(str(error)) from None

    @classmethod
    def _from_args(cls, args, select: bool) -> EvalRequest:
        run_dir = checkpoint = run = None
        baseline = getattr(args, "baseline", None)
        if baseline is not None and baseline not in BASELINES:
            raise UsageError(f"unknown baseline {baseline!r}; valid baselines: {', '.join(BASELINES)}")
        if args.target is not None:
            run_dir, run, checkpoint = resolve_run(args.target, None if select else args.checkpoint)
            if select and latest_checkpoint(run_dir) is None:
                raise UsageError(f"{run_dir}: no checkpoints to select from (checkpoints/model_XXXX.pt)")
        task = args.task or (run.task if run else "pointnav")
        if task not in TASKS:
            raise UsageError(f"unknown task {task!r}; valid tasks: {', '.join(TASKS)}")
        sim, pedestrian_model = _simulation(args, run)
        split = args.on if select else (args.split or "val")
        scenes = args.scenes or (run.scenes if run else "procgen-mini")
        data_dir = args.data_dir or (run.data_dir if run else "runs/data")
        resolve_scenes(scenes, split, data_dir)
        depth = getattr(args, "depth_size", None)
        if run is not None and depth is not None and depth != run.depth_size:
            raise UsageError(f"--depth-size {depth}: the run was trained on {run.depth_size} px frames")
        if args.episodes_file is not None:
            if args.episodes is not None:
                raise UsageError(
                    f"--episodes {args.episodes} and --episodes-file {args.episodes_file}: give one (the file's "
                    "episodes are all run; --episodes sets how many are generated without it)"
                )
            if getattr(args, "max_geodesic", None) is not None:
                raise UsageError(
                    f"--max-geodesic {args.max_geodesic:g} and --episodes-file {args.episodes_file}: give one "
                    "(the cap shapes generated episodes; the file's are run as they are)"
                )
            check_episodes_file(args.episodes_file)
        average_last = (getattr(args, "average_last", None) or 0) if select else 0
        if average_last and not 2 <= average_last <= len(checkpoints(run_dir)):
            raise UsageError(
                f"--average-last {average_last}: expected 0 (none) or 2 to the run's {len(checkpoints(run_dir))} "
                "checkpoints"
            )
        if run is not None:  # the last check (torch), before any scene or episode: a corrupt one is named
            for path in checkpoints(run_dir) if select else [checkpoint]:
                check_checkpoint(path, run)
        note = ""
        selected = None if run_dir is None else run_dir / "selected.json"
        picked = args.target is not None and Path(args.target).is_dir() and not select
        if picked and selected.is_file() and args.checkpoint in ("auto", "selected"):
            chosen_on = read_selected(run_dir)["split"]
            note = f"using {checkpoint.name}, selected on {chosen_on} (selected.json)"
            if chosen_on == split:
                note += f"; evaluating on the selection split {split} overstates it (the paper reports val2)"
        suffix = ("" if run is not None and task == run.task else f"-{task}") + (
            "" if args.pedestrians is None else f"-ped{args.pedestrians}"
        )
        suffix += "" if sim == (run.sim if run else "kinematic") else f"-{sim}"
        suffix += "" if pedestrian_model == (run.pedestrian_model if run else "paper") else f"-{pedestrian_model}"
        max_geodesic = getattr(args, "max_geodesic", None)
        suffix += "" if max_geodesic is None else f"-max{max_geodesic:g}m"
        if select:
            out = run_dir / "eval" / f"select-{split}{suffix}"
        elif getattr(args, "out", None):
            out = Path(args.out)
        elif run is not None:
            out = run_dir / "eval" / f"{split}-{checkpoint.stem}{suffix}"
        else:
            out = Path("runs") / "eval" / f"{baseline}-{Path(scenes).stem}-{split}{suffix}"
        return cls(
            kind="checkpoint" if run is not None else baseline,
            split=split,
            scenes=scenes,
            data_dir=data_dir,
            task=task,
            depth_size=run.depth_size if run else (depth or 64),
            out_dir=str(out),
            episodes=DEFAULT_EPISODES if args.episodes is None else args.episodes,
            pedestrians=args.pedestrians,
            seed=args.seed,
            workers=args.workers,
            plots=0 if select else args.plots,
            video=0 if select else getattr(args, "video", 0),
            episodes_file=args.episodes_file,
            run_dir=None if run_dir is None else str(run_dir),
            average_last=average_last,
            checkpoint=None if checkpoint is None else str(checkpoint),
            run=run,
            quiet=args.quiet,
            note=note,
            sim=sim,
            pedestrian_model=pedestrian_model,
            max_geodesic=max_geodesic,
        )


def _simulation(args, run: RunConfig | None) -> tuple[str, str]:
    """``--sim`` and ``--pedestrian-model`` (default: the run's; kinematic / paper for baselines), checked."""
    from crowd.orca import PEDESTRIAN_MODELS
    from policies.envs.dynamic_robot import SIMS

    sim = getattr(args, "sim", None) or (run.sim if run else "kinematic")
    model = getattr(args, "pedestrian_model", None) or (run.pedestrian_model if run else "paper")
    if sim not in SIMS:
        raise UsageError(f"unknown --sim {sim!r}; valid: {', '.join(SIMS)}")
    if model not in PEDESTRIAN_MODELS:
        raise UsageError(f"unknown --pedestrian-model {model!r}; valid: {', '.join(PEDESTRIAN_MODELS)}")
    return sim, model


def check_episodes_file(path: str | Path) -> None:
    """Raise :class:`UsageError` unless ``path`` is a readable Habitat PointNav episodes file with episodes."""
    from scenekit.episodes import EpisodeError, load_episodes

    if not Path(path).is_file():
        raise UsageError(f"--episodes-file {path}: no such file")
    try:
        episodes = load_episodes(path)
    except EpisodeError as error:
        raise UsageError(f"--episodes-file {error}") from None
    if not episodes:
        raise UsageError(f"--episodes-file {path}: holds no episodes")


def check_checkpoint(path: str | Path, run: RunConfig) -> None:
    """Raise :class:`~policies.errors.CheckpointError` naming ``path`` when it is corrupt or does not fit
    ``run``'s model (it is loaded: torch, a network; no scene, no environment)."""
    import dataclasses

    from policies.models.export import load_checkpoint_model

    load_checkpoint_model(path, dataclasses.asdict(run.train.model), run.augment, run.depth_size)


def read_selected(run_dir: str | Path) -> dict:
    """``RUN/selected.json`` (written by ``policies select``): at least ``checkpoint`` and ``split``.

    Raises
    ------
    UsageError
        The file is no JSON object with those strings, or its checkpoint is not in the run.
    """
    path = Path(run_dir) / "selected.json"
    try:
        selected = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise UsageError(f"{path}: cannot read it ({error}); run 'policies select' again") from None
    if not isinstance(selected, dict) or not all(isinstance(selected.get(k), str) for k in ("checkpoint", "split")):
        raise UsageError(f"{path}: expected a JSON object with 'checkpoint' and 'split' (policies select writes it)")
    chosen = Path(run_dir) / selected["checkpoint"]
    if not EVALUABLE_NAME.fullmatch(chosen.stem) or chosen.parent != Path(run_dir) / "checkpoints":
        raise UsageError(f"{path}: 'checkpoint' {selected['checkpoint']!r} is not checkpoints/model_XXXX.pt")
    if not chosen.is_file():
        raise UsageError(f"{path} names {selected['checkpoint']}, which is missing; run 'policies select' again")
    return selected


def pick_checkpoint(run_dir: str | Path, choice: str = "auto") -> Path:
    """The checkpoint ``choice`` names in a run: "auto" (``selected.json``, else the newest),
    "latest", "selected" or a name ``model_XXXX`` (or an averaged ``model_XXXX_avgK``)."""
    run_dir = Path(run_dir)
    selected = run_dir / "selected.json"
    if choice in ("auto", "selected") and selected.is_file():
        return run_dir / read_selected(run_dir)["checkpoint"]
    if choice == "selected":
        raise UsageError(f"{run_dir}: no selected.json; run 'policies select {run_dir} --on val1' first")
    if choice in ("auto", "latest"):
        latest = latest_checkpoint(run_dir)
        if latest is None:
            raise UsageError(f"{run_dir}: no checkpoints (checkpoints/model_XXXX.pt)")
        return latest
    path = run_dir / "checkpoints" / f"{Path(choice).stem}.pt"
    if not EVALUABLE_NAME.fullmatch(Path(choice).stem) or not path.is_file():
        found = sorted(p.stem for p in (run_dir / "checkpoints").glob("model_*.pt"))
        raise UsageError(f"--checkpoint {choice!r}: valid are auto, latest, selected or one of {found}")
    return path
