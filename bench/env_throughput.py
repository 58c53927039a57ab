"""NavEnv throughput: one environment vs its bare depth render and vs a pybullet-camera env; ``name: value`` lines.

Scene: ``scenekit.procgen.generate_apartment("scan", seed=0, target_triangles=200_000)`` written to a
temporary .glb (the env loads it like any scene file); episodes: a pre-generated Habitat json.gz of
that scene (Habitat's rules), drawn at random as in training from a dataset. Policy: uniform random
actions in [-1, 1]^2 from a fixed generator (about 1% are stops); an ended episode is reset at once
and the reset counts in the env's time, as in a worker loop. Depth: 1 thread (``num_threads=1``, an
env worker's setting), the same settings for every row.

Rates are per CPU second of this process (``time.process_time``; everything here is single
threaded), and what is compared is timed in lockstep -- the bare render of each visited pose right
after the env's step, the pybullet-camera env stepped alongside an identical ray-casting env -- so
the ratios hold on a shared, loaded machine.

Figures
-------
- ``env_steps_per_s_{64,128,256}px``: NavEnv.step (+ resets) per CPU second;
  ``env_core_ms_per_step_{64,128,256}px``: the same as CPU milliseconds per step, resets included
  (the figure ``bench/train_throughput.py``'s ``env_core_ms_per_step`` measures in the workers).
- ``raycast_fps_{res}px``: ``DepthSensor.render`` alone at the poses the env visited (row a).
- ``env_overhead_ms_{res}px``: env CPU time per step minus the bare render's, resets included;
  ``step_overhead_ms_{res}px``: the same without the resets (the non-render cost of a step);
  ``reset_ms_{res}px``: CPU time of one reset (mostly ``NavMesh.distance_field``).
- ``step_{crowd,motion,render,task}_us_{res}px_wall``: per-step phase timings (wall clock, inflated
  on a loaded machine), measured by :class:`PhaseTimer` around the env's parts: ``crowd``
  (pedestrian motion, collision check, actor set), ``motion`` (agent kinematics and collisions;
  InteractiveNav: the physics), ``render`` (depth image and state), ``task`` (the rest of the step).
- ``pybullet_env_steps_per_s_{res}px``: the same env with ``depth_source="pybullet"`` (row b);
  ``env_vs_pybullet_env_{res}px``: the ray-casting env's rate over it.
- ``ratio_vs_raycast_128`` (goal >= 0.8), ``ratio_vs_pybullet_camera_128`` (goal >= 10).
- ``env_steps_per_s_6ped_128px``, ``crowd_share_of_step_6ped_128`` (goal < 0.10): (crowd motion +
  collision check + actor set + pedestrian compositing) / env step time, with 6 pedestrians; the
  compositing time is the bare render with the step's pedestrians minus without them; ``..._cylinders``:
  the same with ``CrowdSettings.actor_shape="cylinder"`` (one cylinder a person instead of three).
- ``step_non_render_ms_{0,6}ped``: CPU per step of the env with its depth source swapped for a
  constant frame (128 px observation), i.e. everything but rendering (goal < 0.3 ms without
  pedestrians).
- ``interactivenav_steps_per_s_128``: ``task="interactivenav"`` on episodes of 9.5-10.5 m geodesic
  (about 20 objects each), driven along the shortest path (:class:`PathFollower`, pushing every
  object on it), stepped in lockstep with a PointNav env driven the same way on the same episodes
  (``pointnav_path_steps_per_s_128``); ``ratio_interactivenav_vs_pointnav_128`` (goal >= 0.5);
  ``interactivenav_object_candidates_per_episode`` (int(geodesic / 0.5)) and
  ``interactivenav_objects_per_episode`` (kept on the navmesh), ``interactivenav_physics_share_128``
  (steps that stepped the physics), ``ratio_interactivenav_vs_pointnav_random_128`` (random actions instead, which
  rarely reach an object).
- ``dynamic_env_steps_per_s_64px``: ``sim="dynamic"`` (the wheeled robot at 40 Hz physics, the
  same 64 px camera), stepped in lockstep with the kinematic env on the same episodes and actions
  (``kinematic_env_steps_per_s_64px``); ``ratio_dynamic_vs_kinematic_64`` (goal >= 0.5);
  ``dynamic_step_motion_us_64px_wall`` (the physics); ``dynamic_challenge_camera_env_steps_per_s_64px``:
  with the challenge's 160 x 90 camera resized to 64 px (``camera="challenge"``).

    python bench/env_throughput.py [--quick] [--only dynamic|64px] [--steps N]

``--only 64px``: only the 64 px rows of the first table (env, bare render, overhead, phases).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

# Run as ``python bench/env_throughput.py`` this folder leads sys.path, and bench/crowd.py would
# shadow the crowd package that the env imports: drop the folder first.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from policies.envs import NavEnv, NavEnvConfig  # noqa: E402
from policies.envs.placement import points_along  # noqa: E402
from scenekit.episodes import generate_episodes, save_episodes  # noqa: E402
from scenekit.navmesh import NavMeshSettings  # noqa: E402
from scenekit.navmesh.cache import ensure_navmesh  # noqa: E402
from scenekit.procgen import generate_apartment, write_scene  # noqa: E402
from scenekit.render.actors import ActorSet  # noqa: E402
from scenekit.render.depth import DepthSensor, DepthSensorSettings  # noqa: E402

TARGET_TRIANGLES = 200_000
RESOLUTIONS = (64, 128, 256)


class PhaseTimer:
    """Wall-clock seconds NavEnv steps spend in each phase, by wrapping the methods that do the work.

    Installed once per process (the wrappers are on the classes, so they time every env); ``reset()``
    zeroes the sums, ``figures()`` returns seconds per phase plus ``step`` (all of ``NavEnv.step``),
    ``task`` (the step minus the other phases) and ``steps``. Nested calls count once, in the outer phase.
    """

    PHASES = {
        "crowd": [
            ("crowd.pedestrians", "Crowd", "step"),
            ("crowd.collision", "PedestrianCollisions", "update"),
            ("crowd.collision", "PedestrianCollisions", "check"),
            ("policies.envs.nav_env", "NavEnv", "_actors"),
        ],
        "motion": [
            ("policies.envs.world", "World", "move"),
            ("policies.envs.push_world", "PushWorld", "move"),
            ("policies.envs.dynamic_world", "DynamicWorld", "drive"),
        ],
        "render": [("policies.envs.nav_env", "NavEnv", "_observe")],
        "step": [("policies.envs.nav_env", "NavEnv", "step")],
    }

    def __init__(self) -> None:
        import importlib

        self.seconds = dict.fromkeys(self.PHASES, 0.0)
        self.steps = 0
        self._depth = 0
        for phase, targets in self.PHASES.items():
            for module, cls, name in targets:
                owner = getattr(importlib.import_module(module), cls)
                setattr(owner, name, self._wrap(phase, getattr(owner, name)))

    def _wrap(self, phase: str, method):
        def timed(*args, **kwargs):
            outer = phase == "step" or self._depth == 0
            self._depth += phase != "step"
            start = time.perf_counter()
            try:
                return method(*args, **kwargs)
            finally:
                self._depth -= phase != "step"
                if outer or phase == "step":
                    self.seconds[phase] += time.perf_counter() - start
                if phase == "step":
                    self.steps += 1

        return timed

    def reset(self) -> None:
        self.seconds = dict.fromkeys(self.PHASES, 0.0)
        self.steps = 0

    def figures(self) -> dict:
        out = dict(self.seconds)
        out["task"] = out["step"] - out["crowd"] - out["motion"] - out["render"]
        out["steps"] = self.steps
        return out


PHASES = None  # the PhaseTimer, installed by main()


def prepare(folder: Path, episodes: int) -> NavEnvConfig:
    scene = generate_apartment("scan", seed=0, target_triangles=TARGET_TRIANGLES, name="scan")
    path = write_scene(scene, folder / "scan.glb")
    _, navmesh = ensure_navmesh(path, NavMeshSettings(), folder)
    found = generate_episodes(navmesh, path.name, episodes, np.random.default_rng(0))
    save_episodes(found, folder / "scan.json.gz")
    print(f"scene_triangles: {scene.triangle_count}")
    print(f"navmesh_cells: {navmesh.stats['cells']}")
    return NavEnvConfig(scenes=(str(path),), episodes=str(folder / "scan.json.gz"), navmesh_dir=str(folder))


class Runner:
    """One env driven by random actions (auto-reset), timed per call in CPU seconds."""

    def __init__(self, config: NavEnvConfig, seed: int = 0):
        self.env = NavEnv(config)
        _, self.reset_info = self.env.reset(seed=seed)  # loads the scene, navmesh and proxy outside the timing
        PHASES.reset()
        self.step_cpu = self.reset_cpu = 0.0
        self.steps = self.resets = 0
        self.info = None

    def step(self, action) -> dict:
        start = time.process_time()
        _, _, terminated, truncated, self.info = self.env.step(action)
        self.step_cpu += time.process_time() - start
        self.steps += 1
        info = self.info
        if terminated or truncated:
            start = time.process_time()
            _, self.reset_info = self.env.reset()
            self.reset_cpu += time.process_time() - start
            self.resets += 1
        return info

    @property
    def rate(self) -> float:
        """Steps per CPU second, resets included."""
        return self.steps / (self.step_cpu + self.reset_cpu)


class ConstantDepth:
    """A DepthSource that returns one preallocated frame: an env with it costs only its non-render work."""

    def __init__(self, settings: DepthSensorSettings):
        self.settings = settings
        self._frame = np.ones((settings.height, settings.width), np.float32)

    def render(self, position, yaw, actors=None):
        return self._frame

    def render_batch(self, positions, yaws, actors=None):
        return np.stack([self._frame] * len(positions))


class PathFollower:
    """Drives along the episode's shortest path (0.4 m lookahead) and stops within 0.15 m of the goal; after
    a collision it drives on turning in place-ish, alternating sides every 8 steps, to get off the wall."""

    def __init__(self, env: NavEnv):
        self.env = env

    def reset(self) -> None:
        episode = self.env.episode
        self.path = self.env.assets.navmesh.shortest_path(episode.start_position, episode.goal_position)
        length = float(np.linalg.norm(np.diff(self.path, axis=0), axis=1).sum())
        self.samples = np.linspace(0.0, length, max(2, int(length / 0.05)))
        self.points = points_along(self.path, self.samples)[:, :2]

    def act(self, info: dict) -> list:
        xy, goal = info["position"][:2], self.env.episode.goal_position[:2]
        if np.hypot(*(goal - xy)) < 0.15:
            return [0.0, 0.0]
        if info.get("collided"):
            return [0.3, 1.0 if (int(info["step"]) // 8) % 2 else -1.0]
        nearest = int(np.argmin(np.hypot(*(self.points - xy).T)))
        look = points_along(self.path, [self.samples[nearest] + 0.4])[0, :2] - xy
        turn = (np.arctan2(look[1], look[0]) - info["yaw"] + np.pi) % (2 * np.pi) - np.pi
        return [float(np.clip(1.0 - abs(turn), 0.15, 1.0)), float(np.clip(2.5 * turn, -1.0, 1.0))]


def interactive_rows(folder: Path, base: NavEnvConfig, steps: int, actions) -> None:
    """The InteractiveNav figures (module docstring): each env timed on its own steps and resets."""
    _, navmesh = ensure_navmesh(base.scenes[0], NavMeshSettings(), folder)
    rng = np.random.default_rng(1)
    found = []
    while len(found) < 8:
        found += [
            ep
            for ep in generate_episodes(navmesh, Path(base.scenes[0]).name, 40, rng)
            if 9.5 <= ep.geodesic_distance <= 10.5
        ]
    save_episodes(found[:8], folder / "ten_meters.json.gz")
    depth = DepthSensorSettings(width=128, height=128, num_threads=1)
    config = dataclasses.replace(
        base, episodes=str(folder / "ten_meters.json.gz"), episode_order="sequential", depth=depth
    )
    for policy in ("path", "random"):
        runs = {task: Runner(dataclasses.replace(config, task=task)) for task in ("pointnav", "interactivenav")}
        followers = {task: PathFollower(run.env) for task, run in runs.items()}
        simulated = 0
        placements = [runs["interactivenav"].env.objects.placement]
        for follower in followers.values():
            follower.reset()
        infos = {task: run.reset_info for task, run in runs.items()}
        for k in range(steps):
            for task, run in runs.items():
                action = followers[task].act(infos[task]) if policy == "path" else actions[k % len(actions)]
                episodes = run.resets
                infos[task] = run.step(action)
                if task == "interactivenav":
                    push = run.env._push
                    simulated += bool(push is not None and push.simulated)
                if run.resets != episodes:  # the runner reset the env: a new episode, a new path
                    followers[task].reset()
                    infos[task] = run.reset_info
                    if task == "interactivenav":
                        placements.append(run.env.objects.placement)
        ours, theirs = runs["interactivenav"], runs["pointnav"]
        if policy == "path":
            print(f"interactivenav_steps_per_s_128: {ours.rate:.0f}")
            print(f"pointnav_path_steps_per_s_128: {theirs.rate:.0f}")
            print(f"ratio_interactivenav_vs_pointnav_128: {ours.rate / theirs.rate:.2f}")
            print(f"interactivenav_object_candidates_per_episode: {np.mean([p.candidates for p in placements]):.1f}")
            print(f"interactivenav_objects_per_episode: {np.mean([len(p.kinds) for p in placements]):.1f}")
            print(f"interactivenav_physics_share_128: {simulated / steps:.2f}")
            print(f"interactivenav_episodes_128: {ours.resets}")
        else:
            print(f"ratio_interactivenav_vs_pointnav_random_128: {ours.rate / theirs.rate:.2f}")
        for run in runs.values():
            run.env.close()


def timed_render(sensor: DepthSensor, info: dict, actors=None) -> float:
    start = time.process_time()
    sensor.render(info["position"], info["yaw"], actors)
    return time.process_time() - start


def dynamic_rows(base: NavEnvConfig, actions) -> None:
    """The dynamic robot against the kinematic agent, in lockstep on the same episodes and actions."""
    depth = DepthSensorSettings(width=64, height=64, num_threads=1)
    kinematic = Runner(dataclasses.replace(base, depth=depth))
    dynamic = Runner(dataclasses.replace(base, depth=depth, sim="dynamic"))
    challenge = Runner(dataclasses.replace(base, depth=depth, sim="dynamic", camera="challenge"))
    PHASES.reset()
    motion = 0.0
    for a in actions:
        kinematic.step(a)
        before = PHASES.seconds["motion"]
        dynamic.step(a)
        motion += PHASES.seconds["motion"] - before
        challenge.step(a)
    print(f"kinematic_env_steps_per_s_64px: {kinematic.rate:.0f}")
    print(f"dynamic_env_steps_per_s_64px: {dynamic.rate:.0f}")
    print(f"dynamic_step_motion_us_64px_wall: {motion / len(actions) * 1e6:.1f}")
    print(f"dynamic_challenge_camera_env_steps_per_s_64px: {challenge.rate:.0f}")
    print(f"ratio_dynamic_vs_kinematic_64: {dynamic.rate / kinematic.rate:.2f}")
    for run in (kinematic, dynamic, challenge):
        run.env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps")
    parser.add_argument(
        "--only", choices=("all", "dynamic", "64px"), default="all", help="all rows, the dynamic row or the 64 px rows"
    )
    parser.add_argument("--steps", type=int, help="steps per row (default 2000, --quick 500)")
    args = parser.parse_args()
    global PHASES
    PHASES = PhaseTimer()
    steps = args.steps or (500 if args.quick else 2000)
    pybullet_steps = 10 if args.quick else 60
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1.0, 1.0, (steps, 2))
    print(f"load_average_1min: {os.getloadavg()[0]:.2f}")
    print(f"cpu_count: {os.cpu_count()}")
    with tempfile.TemporaryDirectory(prefix="dynnav-bench-") as tmp:
        base = prepare(Path(tmp), 40)
        if args.only == "dynamic":
            dynamic_rows(base, actions)
            return
        for res in (64,) if args.only == "64px" else RESOLUTIONS:
            depth = DepthSensorSettings(width=res, height=res, num_threads=1)
            run = Runner(dataclasses.replace(base, depth=depth))
            sensor = DepthSensor(run.env.assets.scene, depth)
            bare = 0.0
            for a in actions:  # lockstep: the bare render of each visited pose right after the step
                bare += timed_render(sensor, run.step(a))
            t = PHASES.figures()
            print(f"env_steps_per_s_{res}px: {run.rate:.0f}")
            print(f"env_core_ms_per_step_{res}px: {1e3 / run.rate:.3f}")
            print(f"raycast_fps_{res}px: {steps / bare:.0f}")
            print(f"env_overhead_ms_{res}px: {((run.step_cpu + run.reset_cpu) - bare) / steps * 1e3:.3f}")
            print(f"step_overhead_ms_{res}px: {(run.step_cpu - bare) / steps * 1e3:.3f}")
            print(f"resets_{res}px: {run.resets}")
            print(f"reset_ms_{res}px: {run.reset_cpu / max(run.resets, 1) * 1e3:.1f}")
            for phase in ("crowd", "motion", "render", "task"):
                print(f"step_{phase}_us_{res}px_wall: {t[phase] / t['steps'] * 1e6:.1f}")
            if res == 128:
                print(f"ratio_vs_raycast_128: {run.rate / (steps / bare):.2f}")
            run.env.close()
        if args.only == "64px":
            return

        for pedestrians in (0, 6):  # the non-render cost of a step, measured with a constant depth frame
            depth = DepthSensorSettings(width=128, height=128, num_threads=1)
            run = Runner(dataclasses.replace(base, depth=depth, pedestrians=pedestrians))
            run.env.assets.depth = ConstantDepth(depth)
            for a in actions:
                run.step(a)
            print(f"step_non_render_ms_{pedestrians}ped: {run.step_cpu / run.steps * 1e3:.3f}")
            run.env.close()

        ratio = {}
        for res in RESOLUTIONS:  # the same episode and actions in both envs, stepped in lockstep
            depth = DepthSensorSettings(width=res, height=res, num_threads=1)
            ours = Runner(dataclasses.replace(base, depth=depth))
            theirs = Runner(dataclasses.replace(base, depth=depth, depth_source="pybullet"))
            for a in actions[:pybullet_steps]:
                ours.step(a)
                theirs.step(a)
            ratio[res] = ours.rate / theirs.rate
            print(f"pybullet_env_steps_per_s_{res}px: {theirs.rate:.1f}")
            print(f"env_vs_pybullet_env_{res}px: {ratio[res]:.1f}")
            ours.env.close()
            theirs.env.close()
        print(f"ratio_vs_pybullet_camera_128: {ratio[128]:.1f}")

        for shape in ("human", "cylinder"):
            depth = DepthSensorSettings(width=128, height=128, num_threads=1)
            crowd = dataclasses.replace(base.crowd, actor_shape=shape)
            run = Runner(dataclasses.replace(base, depth=depth, pedestrians=6, crowd=crowd))
            make = ActorSet.from_humans if shape == "human" else ActorSet.from_cylinders
            sensor = DepthSensor(run.env.assets.scene, depth)
            compositing = 0.0
            for a in actions:
                info = run.step(a)
                people = info["pedestrian_positions"]
                actors = make(people[:, :2], people[:, 2], crowd.human_height, crowd.human_radius)
                compositing += timed_render(sensor, info, actors) - timed_render(sensor, info)
            t = PHASES.figures()
            # crowd phase: its wall-clock share of the env's step; compositing: CPU over the steps' CPU
            share = t["crowd"] / t["step"] + max(compositing, 0.0) / run.step_cpu
            tag = "" if shape == "human" else "_cylinders"
            print(f"env_steps_per_s_6ped_128px{tag}: {run.rate:.0f}")
            print(f"step_crowd_us_6ped_128px{tag}_wall: {t['crowd'] / t['steps'] * 1e6:.1f}")
            print(f"pedestrian_compositing_us_6ped_128px{tag}: {compositing / steps * 1e6:.1f}")
            print(f"crowd_share_of_step_6ped_128{tag}: {share:.3f}")
            run.env.close()

        interactive_rows(Path(tmp), base, steps // 2 if args.quick else 1500, actions)
        dynamic_rows(base, actions)


if __name__ == "__main__":
    main()
