"""Deterministic evaluation of a policy on fixed episodes, the baselines, and checkpoint selection.

The paper's protocol ("Evaluation Details"): the agent acts with the mean of its Gaussian (no
sampling), on fixed episodes (the same for every checkpoint and baseline: Habitat json.gz from
:func:`policies.run_setup.evaluation_episodes`), without pedestrians for PointNav and with three
for SocialNav (``pedestrians`` overrides); checkpoints are chosen on val1 (:func:`select_checkpoint`)
and reported on val2.

Policies (:class:`PolicySpec`, picklable, built in each worker):

- ``checkpoint``: a :class:`policies.models.DeterministicPolicy` of a run's checkpoint (the image
  augment's evaluation transform, e.g. the center crop, included), LSTM state zeroed per episode;
- ``random``: uniform actions in [-1, 1]^2 from a generator seeded per episode;
- ``forward``: always full speed ahead (it never calls stop, so it never succeeds: a floor for SPL
  and collisions).

Episode ``k`` of the file is run with ``reset(seed=episode_seed(seed, k), options={"episode_index":
k})`` (the seed draws its pedestrians), so results do not depend on how episodes are spread over
the ``workers`` processes.

Output folder of :func:`evaluate`: ``metrics.json`` (:func:`summarize` plus the settings),
``episodes.jsonl`` (one record per episode: index, ids, termination, metrics), ``metrics.md``,
``trajectories/episode_XXXX.png`` (a few episodes, :func:`policies.episode_plot.plot_episode`).
"""
from __future__ import annotations

import hashlib
import json
import math
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from policies.report import write_metrics_markdown
from policies.run_setup import episode_seed, split_evenly
from policies.train_config import ConfigError

BASELINES = ("random", "forward")


@dataclass(frozen=True)
class PolicySpec:
    """What to evaluate (picklable).

    Attributes
    ----------
    kind : "checkpoint" or one of :data:`BASELINES`.
    checkpoint : the ``model_XXXX.pt`` file (kind "checkpoint").
    model : ``ModelConfig`` fields of the run (kind "checkpoint").
    augment : the run's augment spec (its image part sizes the encoder).
    depth_size : depth frame side the policy was trained on, pixels.
    """

    kind: str
    checkpoint: str | None = None
    model: Mapping | None = None
    augment: str = "none"
    depth_size: int = 64

    def __post_init__(self) -> None:
        if self.kind not in ("checkpoint", *BASELINES):
            raise ConfigError(f"unknown policy kind {self.kind!r}; valid: checkpoint, {', '.join(BASELINES)}")


class _CheckpointPolicy:
    def __init__(self, spec: PolicySpec) -> None:
        import torch
        from tensordict import TensorDict

        from augment import parse_stack
        from policies.models import DeterministicPolicy, DepthLSTMModel
        from policies.train_config import OBS_GROUPS, ModelConfig

        torch.set_num_threads(1)
        saved = torch.load(spec.checkpoint, map_location="cpu", weights_only=True)
        image = parse_stack(spec.augment, total_steps=1).image
        size = spec.depth_size
        obs = TensorDict({"depth": torch.zeros(1, 1, size, size), "state": torch.zeros(1, 5)}, batch_size=[1])
        groups = {"actor": list(OBS_GROUPS), "critic": list(OBS_GROUPS)}
        kwargs = ModelConfig(**spec.model).model_kwargs()
        model = DepthLSTMModel(obs, groups, "actor", 2, **kwargs, image_augment=image if image.operators else None)
        model.load_state_dict(saved["actor_state_dict"])
        self.policy = DeterministicPolicy(model.eval())
        self.torch = torch

    def begin(self, seed: int) -> None:
        self.hidden = self.policy.initial_hidden(1)

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        torch = self.torch
        with torch.inference_mode():
            depth = torch.from_numpy(obs["depth"]).unsqueeze(0)
            state = torch.from_numpy(obs["state"]).unsqueeze(0)
            action, self.hidden = self.policy(depth, state, self.hidden)
        return action[0].numpy().astype(np.float64)


class _RandomPolicy:
    def begin(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        return self.rng.uniform(-1.0, 1.0, 2)


class _ForwardPolicy:
    def begin(self, seed: int) -> None:
        pass

    def act(self, obs: Mapping[str, np.ndarray]) -> np.ndarray:
        return np.array([1.0, 0.0])


def build_policy(spec: PolicySpec):
    """The acting object of ``spec``: ``begin(seed)`` at each episode start, ``act(obs) -> (2,) action``."""
    if spec.kind == "checkpoint":
        return _CheckpointPolicy(spec)
    return _RandomPolicy() if spec.kind == "random" else _ForwardPolicy()


def run_episodes(spec: PolicySpec, env_config, indices: Sequence[int], seed: int, keep: Sequence[int] = ()) -> list[dict]:
    """Run episodes ``indices`` of ``env_config.episodes`` with one NavEnv; their records.

    Records: ``index``, ``episode_id``, ``scene_id``, ``termination``, ``seed`` and the task's metrics;
    those in ``keep`` also hold ``agent_xy`` (T+1, 2), ``goal_xy`` (2,) and, with pedestrians,
    ``pedestrian_xy`` (T+1, n, 2), meters, world frame, as lists.
    """
    from policies.envs import NavEnv

    policy = build_policy(spec)
    env = NavEnv(env_config)
    records = []
    try:
        for index in indices:
            reset_seed = episode_seed(seed, index)
            obs, info = env.reset(seed=reset_seed, options={"episode_index": int(index)})
            policy.begin(reset_seed)
            track, people = [info["position"][:2].tolist()], []
            if "pedestrian_positions" in info:
                people.append(info["pedestrian_positions"][:, :2].tolist())
            while True:
                obs, _, terminated, truncated, info = env.step(policy.act(obs))
                if index in keep:
                    track.append(info["position"][:2].tolist())
                    if "pedestrian_positions" in info:
                        people.append(info["pedestrian_positions"][:, :2].tolist())
                if terminated or truncated:
                    break
            record = {"index": int(index), "episode_id": str(info["episode_id"]), "scene_id": info["scene_id"],
                      "termination": info.get("termination"), "seed": reset_seed, **info.get("episode", {})}
            if index in keep:
                record["agent_xy"] = track
                record["goal_xy"] = env.episode.goal_position[:2].tolist()
                if people:
                    record["pedestrian_xy"] = people
            records.append(record)
    finally:
        env.close()
    return records


def evaluation_pool(workers: int) -> ProcessPoolExecutor | None:
    """A process pool for :func:`run_all` (None for ``workers`` 0); reuse it across evaluations.

    Its fork server imports the evaluation modules (torch, NavEnv) once; workers fork from it.
    """
    if workers <= 0:
        return None
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["policies.evaluate", "policies.envs"])
    return ProcessPoolExecutor(max_workers=workers, mp_context=context)


def run_all(spec: PolicySpec, env_config, count: int, seed: int, workers: int, keep: Sequence[int] = (),
            pool: ProcessPoolExecutor | None = None) -> list[dict]:  # fmt: skip
    """Episodes ``0 .. count-1`` over ``workers`` processes (0: this process), records in index order.

    ``pool``: an :func:`evaluation_pool` to run in (made and shut down here when None).
    """
    chunks = split_evenly(count, max(1, workers))
    if workers <= 0 or len(chunks) == 1:
        return run_episodes(spec, env_config, range(count), seed, keep)
    own = pool is None
    pool = evaluation_pool(len(chunks)) if own else pool
    try:
        futures = [pool.submit(run_episodes, spec, env_config, list(chunk), seed, list(keep)) for chunk in chunks]
        return [record for future in futures for record in future.result()]
    finally:
        if own:
            pool.shutdown()


TRAJECTORY_KEYS = ("agent_xy", "goal_xy", "pedestrian_xy")
NON_METRICS = ("index", "episode_id", "scene_id", "termination", "seed", *TRAJECTORY_KEYS)


def summarize(records: Sequence[Mapping]) -> dict:
    """``{"episodes": n, "metrics": {name: {"mean", "std"}}, "terminations": {why: count}}``.

    Every numeric per-episode metric is summarized over the episodes that report it (population
    std); pedestrian metrics (PSC, ...) exist only with pedestrians, InteractiveNav's when the task
    reports them.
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
    return {"episodes": len(records), "metrics": metrics, "terminations": dict(sorted(terminations.items()))}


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

    Returns
    -------
    The ``metrics.json`` content.
    """
    from scenekit.episodes import load_episodes

    if env_config.episodes is None:
        raise ConfigError("evaluate: the env config needs an episodes file (fixed episodes)")
    count = len(load_episodes(env_config.episodes))
    keep = sorted({int(round(k)) for k in np.linspace(0, count - 1, min(plots, count))}) if plots > 0 else []
    start = time.perf_counter()
    records = run_all(spec, env_config, count, seed, workers, keep, pool)
    seconds = time.perf_counter() - start
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = {"label": label, **summarize(records), **dict(details or {}), "policy": spec.kind,
               "checkpoint": spec.checkpoint, "task": env_config.task, "pedestrians": pedestrians_of(env_config),
               "seed": seed, "episodes_file": env_config.episodes, "episodes_sha256": file_sha256(env_config.episodes),
               "wall_seconds": round(seconds, 2)}  # fmt: skip
    (out / "metrics.json").write_text(json.dumps(summary, indent=2) + "\n")
    with open(out / "episodes.jsonl", "w") as handle:
        for record in records:
            handle.write(json.dumps({k: v for k, v in record.items() if k not in TRAJECTORY_KEYS}) + "\n")
    shown = {key: summary[key] for key in ("policy", "checkpoint", "task", "pedestrians", "seed", "episodes_file")}
    write_metrics_markdown(out / "metrics.md", f"Evaluation: {label}", summary, {**dict(details or {}), **shown})
    _plot(records, env_config, out / "trajectories", navmeshes or {})
    return summary


def pedestrians_of(env_config) -> int:
    """Pedestrians per episode of an env config (the task's default when unset)."""
    from policies.envs.tasks import TASKS

    return TASKS[env_config.task].default_pedestrians if env_config.pedestrians is None else env_config.pedestrians


def _plot(records: Sequence[Mapping], env_config, folder: Path, navmeshes: Mapping) -> list[Path]:
    from policies.episode_plot import plot_episode
    from scenekit.batch import ensure_navmesh, scene_name

    paths = {scene_name(p): p for p in env_config.scenes}
    written = []
    for record in records:
        if "agent_xy" not in record:
            continue
        scene = record["scene_id"]
        if scene not in navmeshes:
            navmeshes = {**navmeshes, scene: ensure_navmesh(paths[scene], env_config.navmesh, env_config.navmesh_dir)[1]}
        title = (f"{scene} episode {record['episode_id']}: {record['termination']}, "
                 f"SPL {record.get('spl', math.nan):.2f}")  # fmt: skip
        written.append(plot_episode(navmeshes[scene], np.array(record["agent_xy"]), record.get("pedestrian_xy"),
                                    np.array(record["goal_xy"]), folder / f"episode_{record['index']:04d}.png",
                                    title=title))  # fmt: skip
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
