"""Crowd cost per environment step: pedestrians, collision checks, actors and depth compositing.

Prints ``name: value`` lines. Scene: ``scenekit.procgen.generate_apartment("scan", seed=0)``
and its navmesh; 8 agent poses at random points of island 0 with random yaw, each with
its own crowd walked 50 steps of ``dt = 0.1`` s (10 Hz); costs are averaged over them. Times are CPU time of this
process per call (single-threaded work, so per core; stable when other jobs share the
machine, the load average is printed first), in microseconds unless the name says ms.

Figures, for 3, 6, 12 and 18 pedestrians (``_<n>ped``)
---------------------------------------------------------
- ``reset_ms``: ``Crowd.reset`` (endpoint draws + navmesh shortest paths).
- ``crowd_step_us``: ``Crowd.step(0.1)``.
- ``collision_analytic_us`` / ``collision_fcl_us``: ``update`` + ``check`` of
  ``PedestrianCollisions`` with the default (analytic) and the python-fcl backend.
- ``actors_us``: ``Crowd.actors()`` (building the ``ActorSet``, 3 cylinders a person).
- ``composite_us_128_{level,tilted}``: the depth sensor's actor kernel on a 128 x 128
  frame for the crowd as seen from the agent (level camera = per-column fast path, the
  default; tilted = the paper's -20 deg camera, general per-ray path); ``..._cylinder``:
  one cylinder a person (``actor_shape="cylinder"``).
- ``crowd_total_us_128``: step + analytic collision + actors + level compositing.
- ``crowd_share_of_render_128``: that total over a 128 x 128 env step of 1/340 s (the
  open3d render reference), as a fraction; ``crowd_share_of_measured_render_128``: over
  this run's own ``render_us_128_level_1thread`` (same machine load);
  ``crowd_own_share_of_render_128``: step + collision only (the rest is scenekit's).

    python bench/crowd.py [--quick]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from pathlib import Path

# Run as ``python bench/crowd.py`` the script's own folder leads sys.path, and this file's
# name would shadow the crowd package: drop that folder before importing it.
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import numpy as np  # noqa: E402

from crowd import Crowd, CrowdSettings, PedestrianCollisions  # noqa: E402
from scenekit.navmesh import build_navmesh  # noqa: E402
from scenekit.procgen import generate_apartment  # noqa: E402
from scenekit.render.actors import composite_general, composite_level  # noqa: E402
from scenekit.render.depth import DepthSensor, DepthSensorSettings  # noqa: E402

COUNTS = (3, 6, 12, 18)
ENV_STEP_128_S = 1.0 / 340.0  # open3d render of a 128 x 128 frame: the env-step reference
DT = 0.1
CASES = 8  # agent poses (with their own crowd) the compositing cost is averaged over


def cpu_seconds_per_call(fn, seconds: float) -> float:
    """CPU seconds per call of ``fn`` over about ``seconds`` of wall time (after one warm-up call)."""
    fn()
    calls, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds or calls < 20:
        fn()
        calls += 1
    return (time.process_time() - cpu_start) / calls


class Kernel:
    """The depth sensor's actor compositing for one camera, called on a copy of a scene frame."""

    def __init__(self, scene, pitch_deg: float, agent, yaw: float):
        self.sensor = DepthSensor(scene, DepthSensorSettings(pitch_deg=pitch_deg, num_threads=1))
        s = self.sensor.settings
        self.x = (np.arange(s.width) + 0.5 - s.width / 2) / s.focal_px
        self.y = (s.height / 2 - np.arange(s.height) - 0.5) / s.focal_px
        self.pose = self.sensor.camera_pose(agent, yaw)
        self.depth = self.sensor.render_meters(agent, yaw)
        self.level = pitch_deg == 0.0

    def __call__(self, actors) -> None:
        image = self.depth.copy()
        p, s = self.pose, self.sensor.settings
        if self.level:
            composite_level(image, actors, p.eye, p.forward, p.right, self.x, self.y)
        else:
            composite_general(image, actors, p.eye, p.forward, p.right, p.up, self.x, self.y, s.focal_px, s.max_depth)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter timing windows")
    args = parser.parse_args()
    window = 0.3 if args.quick else 1.0
    print(f"load_average_1min: {os.getloadavg()[0]:.2f}")
    print(f"cpu_count: {os.cpu_count()}")

    t0 = time.perf_counter()
    scene = generate_apartment("scan", seed=0)
    navmesh = build_navmesh(scene)
    print(f"scene: procgen_scan_seed0 ({scene.triangle_count} triangles, {navmesh.stats['cells']} navmesh cells)")
    print(f"scene_and_navmesh_seconds: {time.perf_counter() - t0:.2f}")
    rng = np.random.default_rng(0)
    agents = [navmesh.sample_navigable(rng, 0) for _ in range(CASES)]
    yaws = [float(y) for y in rng.uniform(-math.pi, math.pi, CASES)]
    level = [Kernel(scene, 0.0, a, y) for a, y in zip(agents, yaws)]
    tilted = [Kernel(scene, -20.0, a, y) for a, y in zip(agents, yaws)]
    copy_s = cpu_seconds_per_call(lambda: level[0].depth.copy(), window / 4)
    sensor, turn = level[0].sensor, iter(range(10**9))
    render_s = cpu_seconds_per_call(lambda: sensor.render(agents[(k := next(turn) % CASES)], yaws[k]), window)
    print(f"render_us_128_level_1thread: {render_s * 1e6:.0f}")
    print(f"env_step_reference_us_128: {ENV_STEP_128_S * 1e6:.0f}")

    for count in COUNTS:
        tag = f"{count}ped"
        seeds = iter(range(10**9))
        crowd = Crowd(navmesh, count)
        reset_s = cpu_seconds_per_call(
            lambda: crowd.reset(np.random.default_rng(next(seeds)), agents[count % CASES]), window
        )
        print(f"reset_ms_{tag}: {reset_s * 1e3:.1f}")
        crowd.reset(np.random.default_rng(count), agents[0])
        step_s = cpu_seconds_per_call(lambda: crowd.step(DT), window)
        print(f"crowd_step_us_{tag}: {step_s * 1e6:.1f}")
        timings = {}
        for backend in ("analytic", "fcl"):
            checker = PedestrianCollisions(backend=backend)
            checker.reset(count)

            def collide():
                checker.update(agents[0][:2], crowd.positions[:, :2])
                checker.check()

            timings[backend] = cpu_seconds_per_call(collide, window)
            print(f"collision_{backend}_us_{tag}: {timings[backend] * 1e6:.1f}")
        actors_s = cpu_seconds_per_call(crowd.actors, window)
        print(f"actors_us_{tag}: {actors_s * 1e6:.1f}")
        # one crowd per camera, 50 steps into its episode
        sets = {"human": [], "cylinder": []}
        for shape in sets:
            for case, agent in enumerate(agents):
                c = Crowd(navmesh, count, settings=CrowdSettings(actor_shape=shape))
                c.reset(np.random.default_rng(1000 * count + case), agent)
                for _ in range(50):
                    c.step(DT)
                sets[shape].append(c.actors())
        composite = {}
        for name, kernels, shape in (
            ("level", level, "human"),
            ("tilted", tilted, "human"),
            ("level_cylinder", level, "cylinder"),
        ):
            turn = iter(range(10**9))

            def kernel():
                k = next(turn) % CASES
                kernels[k](sets[shape][k])

            composite[name] = max(cpu_seconds_per_call(kernel, window) - copy_s, 0.0)
            print(f"composite_us_{tag}_128_{name}: {composite[name] * 1e6:.1f}")
        total = step_s + timings["analytic"] + actors_s + composite["level"]
        print(f"crowd_total_us_{tag}_128: {total * 1e6:.1f}")
        print(f"crowd_share_of_render_{tag}_128: {total / ENV_STEP_128_S:.3f}")
        print(f"crowd_share_of_measured_render_{tag}_128: {total / render_s:.3f}")
        own = step_s + timings["analytic"]
        print(f"crowd_own_share_of_render_{tag}_128: {own / ENV_STEP_128_S:.3f}")


if __name__ == "__main__":
    main()
