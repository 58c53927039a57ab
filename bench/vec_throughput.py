"""VecNavEnv throughput: environment steps per second over 0 (in-process), 1 and 2 worker processes.

Two environments, at 64x64 and 128x128 depth:

- ``dummy``: a numpy env that returns a precomputed frame (no simulation), so the figures are the
  VecNavEnv's own cost per step: actions into shared memory, one command and one reply per worker
  over a Pipe, the workers copying frames into shared memory, the TensorDict built from copies.
  ``overhead_us_per_env_step`` = wall time per env step minus the dummy env's own step time.
- ``navenv``: the real :class:`policies.envs.nav_env.NavEnv` (pointnav, no pedestrians, open3d depth
  on one thread per env) in ``scenekit.procgen.generate_apartment("scan", seed=0,
  target_triangles=200_000)`` written to a temporary .glb. ``navenv_..._single`` is one NavEnv
  stepped in a plain loop (no VecNavEnv), the reference for the workers' speed-up and overhead.

Prints ``name: value`` lines: ``<env>_<px>px_w<workers>_env_steps_per_s`` (env steps per second,
all envs together), ``..._ms_per_step`` (one ``VecNavEnv.step`` of all envs), ``..._startup_s``
(constructor, workers included), ``..._w1_overhead_share`` (NavEnv: 1 - one worker's rate / the plain
loop's), ``startup_2_workers_<method>_s`` (a VecNavEnv of 2 dummy workers, the first forkserver one
paying for the fork server's preload); ``loadavg_1min`` says how busy the machine was (figures from a
machine shared with other jobs scale with it).

    .venv/bin/python bench/vec_throughput.py [--seconds S] [--envs N] [--nav-envs M] [--skip-navenv]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
import time
from pathlib import Path

# Run as a script, this file's folder comes first on sys.path and bench/crowd.py, bench/augment.py
# would shadow the `crowd` and `augment` packages NavEnv imports; drop that entry.
sys.path = [entry for entry in sys.path if Path(entry or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402
import torch  # noqa: E402

from policies.envs.vec_env import VecNavEnv  # noqa: E402

SIZES = (64, 128, 256)
WORKERS = (0, 1, 2)


class FrameEnv:
    """numpy env with the NavEnv layout returning precomputed observations; episodes of 100 steps."""

    def __init__(self, index: int, size: int) -> None:
        rng = np.random.default_rng(index)
        self.obs = {"depth": rng.random((1, size, size), dtype=np.float32), "state": np.zeros(5, np.float32)}
        self.t = 0

    def reset(self, seed=None, options=None):
        self.t = 0
        return self.obs, {}

    def step(self, action):
        self.t += 1
        done = self.t >= 100
        return self.obs, 0.0, done, False, ({"episode": {"success": 0.0}} if done else {})


@dataclasses.dataclass(frozen=True)
class FrameFactory:
    size: int

    def __call__(self, index: int) -> FrameEnv:
        return FrameEnv(index, self.size)


@dataclasses.dataclass(frozen=True)
class NavFactory:
    """``make_env(index)``: a NavEnv of ``config`` with a seed of its own (``NavEnvConfig.shard``)."""

    config: object
    count: int

    def __call__(self, index: int):
        from policies.envs.nav_env import NavEnv

        return NavEnv(self.config.shard(index, self.count))


def time_steps(env: VecNavEnv, seconds: float) -> tuple[float, int]:
    """(wall seconds, steps) of stepping ``env`` with seeded random actions for about ``seconds``."""
    generator = torch.Generator().manual_seed(0)
    actions = [torch.rand(env.num_envs, 2, generator=generator) * 2 - 1 for _ in range(64)]
    for step in range(5):  # warm-up
        env.step(actions[step])
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        env.step(actions[steps % 64])
        steps += 1
    return time.perf_counter() - start, steps


def measure(
    name: str, make_env, num_envs: int, seconds: float, env_step_s: float = 0.0, single_rate: float | None = None
) -> None:
    for workers in WORKERS:
        start = time.perf_counter()
        with VecNavEnv(make_env, num_envs, num_workers=workers, seed=0) as env:
            startup = time.perf_counter() - start
            wall, steps = time_steps(env, seconds)
        key = f"{name}_w{workers}"
        print(f"{key}_env_steps_per_s: {steps * num_envs / wall:.1f}")
        print(f"{key}_ms_per_step: {1e3 * wall / steps:.3f}")
        if name.startswith("dummy"):
            overhead = wall / (steps * num_envs) - env_step_s
            print(f"{key}_overhead_us_per_env_step: {1e6 * overhead:.1f}")
        if single_rate and workers == 1:  # one worker steps its envs one after the other, like one env
            print(f"{key}_overhead_share: {1 - steps * num_envs / wall / single_rate:.3f}")
        print(f"{key}_startup_s: {startup:.2f}", flush=True)


def dummy_step_seconds(size: int) -> float:
    env = FrameEnv(0, size)
    env.reset()
    start = time.perf_counter()
    for _ in range(10_000):
        env.step(np.zeros(2, np.float32))
    return (time.perf_counter() - start) / 10_000


def nav_config(folder: Path, size: int):
    from policies.envs.nav_env import NavEnvConfig
    from scenekit.render.depth import DepthSensorSettings

    return NavEnvConfig(
        scenes=(str(folder / "apartment.glb"),),
        navmesh_dir=str(folder / "navmeshes"),
        scene_up="y",
        depth=DepthSensorSettings(width=size, height=size, num_threads=1),
        pedestrians=0,
    )


def single_nav_env(config, seconds: float) -> float:
    """Env steps per second of one NavEnv in a plain loop (random actions, resets on episode end)."""
    from policies.envs.nav_env import NavEnv

    env = NavEnv(config)
    env.reset(seed=0)
    rng = np.random.default_rng(0)
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        _, _, terminated, truncated, _ = env.step(rng.uniform(-1, 1, 2))
        if terminated or truncated:
            env.reset()
        steps += 1
    rate = steps / (time.perf_counter() - start)
    env.close()
    return rate


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=3.0, help="timed stepping per case, s")
    parser.add_argument("--envs", type=int, default=16, help="dummy environments")
    parser.add_argument("--nav-envs", type=int, default=4, help="NavEnv environments")
    parser.add_argument("--skip-navenv", action="store_true", help="dummy env only")
    args = parser.parse_args()
    torch.set_num_threads(1)
    print(f"cpu_count: {os.cpu_count()}")
    print(f"loadavg_1min: {os.getloadavg()[0]:.2f}")
    for method in ("forkserver", "spawn", "forkserver"):  # the first forkserver start runs its preload
        start = time.perf_counter()
        VecNavEnv(FrameFactory(64), 2, num_workers=2, start_method=method).close()
        print(f"startup_2_workers_{method}_s: {time.perf_counter() - start:.2f}", flush=True)
    for size in SIZES:
        step_s = dummy_step_seconds(size)
        print(f"dummy_{size}px_env_step_us: {1e6 * step_s:.2f}")
        measure(f"dummy_{size}px", FrameFactory(size), args.envs, args.seconds, step_s)
    if args.skip_navenv:
        return
    from scenekit.procgen import generate_apartment, write_scene

    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        start = time.perf_counter()
        scene = generate_apartment("scan", seed=0, target_triangles=200_000)
        write_scene(scene, folder / "apartment.glb")
        print(f"navenv_scene_triangles: {len(scene.faces)}")
        print(f"navenv_scene_generate_s: {time.perf_counter() - start:.2f}", flush=True)
        for size in SIZES:
            config = nav_config(folder, size)
            start = time.perf_counter()
            rate = single_nav_env(config, args.seconds)  # builds the navmesh cache on the first size
            print(f"navenv_{size}px_single_env_steps_per_s: {rate:.1f}", flush=True)
            measure(
                f"navenv_{size}px", NavFactory(config, args.nav_envs), args.nav_envs, args.seconds, single_rate=rate
            )
    print(f"loadavg_1min_end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    sys.exit(main())
