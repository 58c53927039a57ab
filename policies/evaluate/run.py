"""``policies eval`` and ``policies select`` as functions, and what they write.

:func:`run_evaluation` prepares the scenes of an :class:`~policies.evaluate.request.EvalRequest`,
fetches the fixed episodes (:func:`policies.envs.scenes.evaluation_episodes`) and calls
:func:`evaluate`; :func:`run_selection` does so for every checkpoint of a run and writes
``RUN/selected.json`` (:func:`select_checkpoint`: best success, ties: SPL, then the later), which a
later ``policies eval RUN`` uses. Checkpoints are chosen on val1 and reported on val2 (the paper).

Output folder of :func:`evaluate`: ``metrics.json`` (:func:`summarize` plus the settings),
``episodes.jsonl`` (one record per episode: index, ids, termination, metrics), ``metrics.md``,
``trajectories/episode_XXXX.png`` (a few episodes, :func:`policies.evaluate.plots.plot_episode`) and,
with ``video`` > 0, ``videos/episode_XXXX.mp4`` (depth beside the top-down map, :mod:`policies.evaluate.video`),
linked from ``metrics.md`` and listed in ``metrics.json`` ``videos``.

Layout inside a run folder::

    RUN/eval/episodes/<scenes>-<split>-seed<S>-n<N>.json.gz      fixed episodes, shared
    RUN/eval/select-val1/model_0040/{metrics.json, ...}         one folder per checkpoint
    RUN/selected.json                                           the pick and every candidate
    RUN/eval/val2-model_0040/{metrics.json, metrics.md, episodes.jsonl, trajectories/}
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from policies.envs.scenes import evaluation_episodes, nav_env_config, prepare_scenes, resolve_scenes
from policies.errors import ConfigError
from policies.evaluate.episodes import PolicySpec, evaluation_pool, run_all
from policies.evaluate.report import write_metrics_markdown
from policies.evaluate.request import EvalRequest
from policies.train.checkpoints import AVERAGED_NAME, average_checkpoints, averaged_path, checkpoint_iteration
from policies.train.checkpoints import checkpoints as training_checkpoints

TRAJECTORY_KEYS = ("agent_xy", "goal_xy", "pedestrian_xy")
NON_METRICS = ("index", "episode_id", "scene_id", "termination", "seed", "video", *TRAJECTORY_KEYS)


GEODESIC_BINS = (0.0, 3.0, 6.0, 9.0)
"""Lower edges of :func:`summarize`'s ``by_geodesic`` bins, meters of start geodesic distance (the
last bin is open): where success falls off with the route's length."""


def distance_bins(values: Sequence[float], edges: Sequence[float]):
    """Yield ``(name, mask)`` for each non-empty bin ``[edges[k], edges[k + 1])`` of ``values`` (meters),
    the last bin ``[edges[-1], inf)``; names ``"0-3m"``, ..., ``"9m+"``. NaN values fall in no bin."""
    values = np.asarray(values, dtype=np.float64)
    for k, low in enumerate(edges):
        high = edges[k + 1] if k + 1 < len(edges) else math.inf
        inside = (values >= low) & (values < high)
        if inside.any():
            yield (f"{low:g}m+" if math.isinf(high) else f"{low:g}-{high:g}m"), inside


def bin_key(name: str) -> str:
    """A :func:`distance_bins` name as a ``name: value`` line key part: ``"0-3m"`` -> ``"0_3m"``,
    ``"9m+"`` -> ``"9m_plus"``."""
    return name.replace("-", "_").replace("+", "_plus")


def by_geodesic(records: Sequence[Mapping], edges: Sequence[float] = GEODESIC_BINS) -> dict:
    """Success and SPL by the start's geodesic distance: ``{bin name: {"episodes", "success", "spl"}}``.

    Bins of :func:`distance_bins`; records without a finite ``geodesic_distance`` are left out, empty
    bins too (``{}`` when no record has the distance).
    """
    distance = [float(r.get("geodesic_distance", np.nan)) for r in records]
    success = np.array([float(r.get("success", 0.0)) for r in records])
    spl = np.array([float(r.get("spl", 0.0)) for r in records])
    return {
        name: {
            "episodes": int(inside.sum()),
            "success": float(success[inside].mean()),
            "spl": float(spl[inside].mean()),
        }
        for name, inside in distance_bins(distance, edges)
    }


def summarize(records: Sequence[Mapping]) -> dict:
    """``{"episodes": n, "metrics": {name: {"mean", "std"}}, "terminations": {why: count},
    "by_geodesic": {bin: {"episodes", "success", "spl"}}}``.

    Every numeric per-episode metric is summarized over the episodes that report it (population
    std); pedestrian metrics (PSC, ...) exist only with pedestrians, InteractiveNav's when the task
    reports them. ``by_geodesic`` (:func:`by_geodesic`) splits success and SPL by the start's
    geodesic distance.
    """
    names = sorted({key for record in records for key in record if key not in NON_METRICS})
    metrics = {}
    for name in names:
        values = np.array([float(r[name]) for r in records if name in r and r[name] is not None], dtype=np.float64)
        finite = values[np.isfinite(values)]
        if finite.size:
            metrics[name] = {"mean": float(finite.mean()), "std": float(finite.std())}
    terminations: dict[str, int] = {}
    for record in records:
        terminations[str(record.get("termination"))] = terminations.get(str(record.get("termination")), 0) + 1
    return {
        "episodes": len(records),
        "metrics": metrics,
        "terminations": dict(sorted(terminations.items())),
        "by_geodesic": by_geodesic(records),
    }


def evaluate(
    spec: PolicySpec,
    env_config,
    out_dir: str | Path,
    seed: int = 0,
    workers: int = 1,
    plots: int = 4,
    label: str = "policy",
    details: Mapping | None = None,
    navmeshes: Mapping | None = None,
    pool: ProcessPoolExecutor | None = None,
    video: int = 0,
) -> dict:
    """Evaluate ``spec`` on every episode of ``env_config.episodes``; write the output folder.

    Parameters
    ----------
    spec : what acts.
    env_config : NavEnvConfig with an episodes file, ``episode_order="sequential"``.
    out_dir : output folder (module docstring).
    seed : base of the per-episode reset seeds (pedestrians, random baseline).
    workers : evaluation processes (0: this process).
    plots : episodes drawn (spread over the file), >= 0.
    label : the policy's name in tables.
    details : extra settings written into metrics.json / metrics.md.
    navmeshes : scene id -> NavMesh for the plots (loaded from the env config's cache when missing).
    pool : an :func:`evaluation_pool` of ``workers`` processes to reuse (e.g. over checkpoints).
    video : episodes recorded as videos (spread over the file like the plots), >= 0; 0 draws no frame.

    Returns
    -------
    The ``metrics.json`` content.
    """
    from scenekit.episodes import load_episodes

    if env_config.episodes is None:
        raise ConfigError("evaluate: the env config needs an episodes file (fixed episodes)")
    count = len(load_episodes(env_config.episodes))
    keep = sorted({int(round(k)) for k in np.linspace(0, count - 1, min(plots, count))}) if plots > 0 else []
    filmed = sorted({int(round(k)) for k in np.linspace(0, count - 1, min(video, count))}) if video > 0 else []
    out = Path(out_dir)
    start = time.perf_counter()
    records = run_all(spec, env_config, count, seed, workers, keep, pool, filmed, str(out / "videos"))
    seconds = time.perf_counter() - start
    out.mkdir(parents=True, exist_ok=True)
    videos = {
        f"episode {r['index']} ({r['scene_id']}, {r['termination']})": f"videos/{r['video']}"
        for r in records
        if "video" in r
    }
    summary = {
        "label": label,
        **summarize(records),
        **dict(details or {}),
        "policy": spec.kind,
        "checkpoint": spec.checkpoint,
        "task": env_config.task,
        "sim": env_config.sim,
        "pedestrian_model": env_config.pedestrian_model,
        "pedestrians": pedestrians_of(env_config),
        "seed": seed,
        "episodes_file": env_config.episodes,
        "episodes_sha256": file_sha256(env_config.episodes),
        "wall_seconds": round(seconds, 2),
    }
    if videos:
        summary["videos"] = list(videos.values())
    (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
    with open(out / "episodes.jsonl", "w") as handle:
        for record in records:
            handle.write(json.dumps({k: v for k, v in record.items() if k not in TRAJECTORY_KEYS}) + "\n")
    shown = {key: summary[key] for key in ("policy", "checkpoint", "task", "pedestrians", "seed", "episodes_file")}
    write_metrics_markdown(
        out / "metrics.md", f"Evaluation: {label}", summary, {**dict(details or {}), **shown}, videos=videos
    )
    _plot(records, env_config, out / "trajectories", navmeshes or {})
    return summary


def pedestrians_of(env_config) -> int:
    """Pedestrians per episode of an env config (the task's default when unset)."""
    from policies.envs.tasks import TASKS

    return TASKS[env_config.task].default_pedestrians if env_config.pedestrians is None else env_config.pedestrians


def _plot(records: Sequence[Mapping], env_config, folder: Path, navmeshes: Mapping) -> list[Path]:
    from policies.evaluate.plots import plot_episode
    from scenekit.navmesh.cache import ensure_navmesh, scene_name

    paths = {scene_name(p): p for p in env_config.scenes}
    written = []
    for record in records:
        if "agent_xy" not in record:
            continue
        scene = record["scene_id"]
        if scene not in navmeshes:
            navmeshes = {
                **navmeshes,
                scene: ensure_navmesh(paths[scene], env_config.navmesh, env_config.navmesh_dir)[1],
            }
        title = (
            f"{scene} episode {record['episode_id']}: {record['termination']}, SPL {record.get('spl', math.nan):.2f}"
        )
        written.append(
            plot_episode(
                navmeshes[scene],
                np.array(record["agent_xy"]),
                record.get("pedestrian_xy"),
                np.array(record["goal_xy"]),
                folder / f"episode_{record['index']:04d}.png",
                title=title,
            )
        )
    return written


def file_sha256(path: str | Path) -> str:
    """Hex SHA-256 of a file's bytes (identifies the episodes an evaluation used)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def select_checkpoint(results: Mapping[str, Mapping]) -> str:
    """The checkpoint with the best success, ties broken by SPL, then by the later checkpoint.

    ``results``: checkpoint name (``model_XXXX``) -> metrics.json content.
    """
    if not results:
        raise ConfigError("select: no evaluated checkpoints")

    def key(name: str) -> tuple:
        metrics = results[name]["metrics"]
        return (metrics.get("success", {}).get("mean", 0.0), metrics.get("spl", {}).get("mean", 0.0), name)

    return max(results, key=key)


def _episodes_folder(request: EvalRequest) -> Path:
    return Path(request.run_dir) / "eval" / "episodes" if request.run_dir else Path(request.out_dir) / "episodes"


def _spec(request: EvalRequest, checkpoint: str | None) -> PolicySpec:
    if request.kind != "checkpoint":
        return PolicySpec(request.kind, depth_size=request.depth_size)
    return PolicySpec(
        "checkpoint",
        checkpoint=str(checkpoint),
        model=dataclasses.asdict(request.run.train.model),
        augment=request.run.augment,
        depth_size=request.run.depth_size,
    )


def _details(request: EvalRequest, checkpoint: str | None, scenes) -> dict:
    details = {"split": request.split, "scenes": scenes.label, "scene_ids": ", ".join(scenes.scene_ids)}
    if checkpoint is not None:
        iteration = checkpoint_iteration(checkpoint)
        train = request.run.train
        details.update(
            run=request.run_dir,
            iteration=iteration,
            augment=request.run.augment,
            env_steps=iteration * train.ppo.num_steps_per_env * train.num_envs * _world_size(request),
        )
        averaged = AVERAGED_NAME.fullmatch(Path(checkpoint).stem)
        if averaged:
            details["averaged_checkpoints"] = int(averaged.group(2))
    return details


def _world_size(request: EvalRequest) -> int:
    import yaml

    resolved = yaml.safe_load((Path(request.run_dir) / "config.yaml").read_text()).get("resolved") or {}
    return int(resolved.get("world_size", 1))


def _prepare(request: EvalRequest):
    scenes = prepare_scenes(resolve_scenes(request.scenes, request.split, request.data_dir), progress=not request.quiet)
    episodes = request.episodes_file or evaluation_episodes(
        scenes, request.episodes, request.seed, _episodes_folder(request), max_geodesic=request.max_geodesic
    )
    env_config = nav_env_config(
        scenes,
        request.task,
        request.depth_size,
        request.seed,
        request.pedestrians,
        episodes,
        sim=request.sim,
        pedestrian_model=request.pedestrian_model,
    )
    return scenes, env_config


def request_setup(request: EvalRequest) -> tuple[PolicySpec, object]:
    """The :class:`PolicySpec` and the NavEnvConfig (with its fixed episodes) ``policies eval`` would
    run for ``request``: its scenes prepared and its episode file generated on first use."""
    _, env_config = _prepare(request)
    return _spec(request, request.checkpoint), env_config


def run_evaluation(request: EvalRequest) -> dict:
    """Evaluate the request's policy; writes ``request.out_dir``; returns the metrics.json content."""
    scenes, env_config = _prepare(request)
    label = Path(request.checkpoint).stem if request.checkpoint else f"{request.kind} baseline"
    if request.note:
        print(request.note)
    if request.checkpoint and not request.quiet:
        print(f"evaluating {request.checkpoint} on {scenes.label}/{request.split} ({request.task})")
    return evaluate(
        _spec(request, request.checkpoint),
        env_config,
        request.out_dir,
        seed=request.seed,
        workers=request.workers,
        plots=request.plots,
        label=label,
        details=_details(request, request.checkpoint, scenes),
        video=request.video,
    )


def run_selection(request: EvalRequest) -> dict:
    """Evaluate every checkpoint of the run on ``request.split``; write and return ``selected.json``.

    With ``request.average_last`` K > 0 the candidates include the average of the K newest
    checkpoints' weights (``model_XXXX_avgK.pt``, :func:`~policies.train.checkpoints.average_checkpoints`,
    written unless it is there); on a tie with ``model_XXXX`` it is the one selected. A checkpoint
    already evaluated on the same episodes, task, pedestrians and seed is not run again.
    """
    scenes, env_config = _prepare(request)
    sha = file_sha256(env_config.episodes)
    run_dir = Path(request.run_dir)
    checkpoints = training_checkpoints(run_dir)
    if request.average_last:
        averaged = averaged_path(checkpoints[-1], request.average_last)
        checkpoints.append(averaged if averaged.is_file() else average_checkpoints(run_dir, request.average_last))
    pool = evaluation_pool(request.workers)
    try:
        results = {
            checkpoint.stem: _evaluate_checkpoint(request, env_config, scenes, checkpoint, sha, pool)
            for checkpoint in _bar(checkpoints, request)
        }
    finally:
        if pool is not None:
            pool.shutdown()
    best = select_checkpoint(results)
    metric = lambda name, key: results[name]["metrics"].get(key, {}).get("mean", 0.0)  # noqa: E731
    selected = {
        "checkpoint": f"checkpoints/{best}.pt",
        "split": request.split,
        "scenes": scenes.label,
        "task": request.task,
        "episodes": results[best]["episodes"],
        "episodes_sha256": sha,
        "success": metric(best, "success"),
        "spl": metric(best, "spl"),
        "candidates": [
            {
                "checkpoint": name,
                "iteration": results[name].get("iteration"),
                "env_steps": results[name].get("env_steps"),
                "success": metric(name, "success"),
                "spl": metric(name, "spl"),
            }
            for name in sorted(results)
        ],
    }
    (run_dir / "selected.json").write_text(json.dumps(selected, indent=2) + "\n")
    return selected


def _bar(checkpoints: list, request: EvalRequest):
    from tqdm import tqdm

    return tqdm(checkpoints, desc=f"select on {request.split}", unit="checkpoint", disable=request.quiet)


def _evaluate_checkpoint(request: EvalRequest, env_config, scenes, checkpoint: Path, sha: str, pool) -> dict:
    out = Path(request.out_dir) / checkpoint.stem
    cached = out / "metrics.json"
    if cached.is_file():
        old = json.loads(cached.read_text())
        same = tuple(old.get(k) for k in ("episodes_sha256", "task", "pedestrians", "seed", "checkpoint"))
        if same == (sha, request.task, pedestrians_of(env_config), request.seed, str(checkpoint)):
            return old
    return evaluate(
        _spec(request, checkpoint),
        env_config,
        out,
        seed=request.seed,
        workers=request.workers,
        plots=0,
        label=checkpoint.stem,
        details=_details(request, str(checkpoint), scenes),
        pool=pool,
    )
