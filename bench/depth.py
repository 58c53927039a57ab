"""Depth sensor speed: frames/s and actor compositing cost; prints ``name: value`` lines.

Scene: a ~200k-triangle generated apartment (``scenekit.procgen.generate_apartment``
"scan", seed 0, when importable; else a subdivided box apartment made here). Agent
poses are random floor points with head room (checked by vertical rays), random yaw.

Figures
-------
- ``fps_single_{64,128,256}px_{1,all}thread``: ``render`` one frame at a time;
  ``1thread`` figures are frames per CPU-second (per core), ``allthread`` wall-clock.
- ``fps_batch{B}_{res}px_{threads}``: frames/s of ``render_batch`` with B frames a call.
- ``actor_ms_{level,tilted}_{3,6,12,18}cyl_128px``: the actor kernel alone, CPU ms per frame,
  pedestrians (1.7 m x 0.22 m cylinders) at random floor points 0.5-6 m in front of
  the camera (so most are in view); ``level`` = per-column fast path (pitch 0),
  ``tilted`` = general per-ray path (pitch -20 deg). ``..._humans`` counts people as
  3 stacked cylinders each.
- ``frame_ms_{level,tilted}_{0,12}cyl_128px_1thread``: a whole ``render`` call (CPU ms)
  without and with 12 pedestrians in front.
- ``ns_per_ray_64px_1thread_{scene,floor_quad}``: CPU ns per pixel of a whole 64x64 ``render``
  on the bench scene and on a 2-triangle floor quad (open3d's per-ray floor: the cast's overhead).

    python bench/depth.py [--quick]    # --quick: fewer repetitions
"""

from __future__ import annotations

import argparse
import math
import os
import time

import numpy as np

from scenekit import Scene
from scenekit.render.actors import ActorSet, composite_general, composite_level
from scenekit.render.depth import DepthSensor, DepthSensorSettings

TARGET_TRIANGLES = 200_000
RESOLUTIONS = (64, 128, 256)
ACTOR_COUNTS = (3, 6, 12, 18)


def box_apartment(target_triangles: int) -> Scene:
    """Fallback scene: a 12 x 9 m flat with walls and furniture boxes, subdivided to the target."""
    import trimesh

    rng = np.random.default_rng(0)
    parts = [((12.0, 9.0, 2.6), (6.0, 4.5, 1.3))]  # shell
    parts += [((0.15, 9.0, 2.6), (x, 4.5, 1.3)) for x in (4.0, 8.0)]  # two inner walls
    parts += [
        (tuple(rng.uniform([0.4, 0.4, 0.4], [1.8, 1.2, 1.2])), tuple(rng.uniform([0.5, 0.5, 0.3], [11.5, 8.5, 0.6])))
        for _ in range(25)
    ]
    meshes = [trimesh.creation.box(extents=e).apply_translation(c) for e, c in parts]
    mesh = trimesh.util.concatenate(meshes)
    while len(mesh.faces) * 4 <= target_triangles * 1.3:
        mesh = mesh.subdivide()
    return Scene.from_arrays(mesh.vertices, mesh.faces, "box_apartment")


def bench_scene() -> tuple[Scene, str]:
    try:
        from scenekit.procgen import generate_apartment
    except ImportError:
        return box_apartment(TARGET_TRIANGLES), "box_apartment"
    return generate_apartment("scan", seed=0, target_triangles=TARGET_TRIANGLES), "procgen_scan_seed0"


def floor_points(scene: Scene, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) floor points (z = floor height) with >= 1.8 m free above them."""
    import open3d as o3d

    caster = o3d.t.geometry.RaycastingScene()
    caster.add_triangles(
        o3d.core.Tensor(scene.vertices.astype(np.float32)), o3d.core.Tensor(scene.faces.astype(np.uint32))
    )
    lo, hi = scene.bounds
    found = []
    while sum(len(f) for f in found) < count:
        xy = rng.uniform(lo[:2], hi[:2], size=(4 * count, 2))
        start = lo[2] + 0.3  # just above the floor, under furniture tops
        rays = np.c_[xy, np.full(len(xy), start), np.zeros((len(xy), 2)), -np.ones(len(xy))]
        down = caster.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
        rays[:, 5] = 1.0
        up = caster.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
        ok = (down < 0.35) & (up > 1.8)
        found.append(np.c_[xy[ok], start - down[ok]])
    return np.concatenate(found)[:count]


def rate(fn, seconds: float, cpu: bool = True) -> float:
    """Calls per second of fn over about ``seconds`` of wall time.

    ``cpu=True`` divides by this process's CPU time instead of wall time: for
    single-threaded work that is the rate per core, and it stays meaningful when
    other jobs share the machine (the load average is printed first).
    """
    fn()
    calls, start, cpu_start = 0, time.perf_counter(), time.process_time()
    while time.perf_counter() - start < seconds:
        fn()
        calls += 1
    elapsed = time.process_time() - cpu_start if cpu else time.perf_counter() - start
    return calls / max(elapsed, 1e-9)


def pedestrians_in_front(points, pose, count, rng) -> ActorSet:
    """``count`` cylinders at floor points 0.5-6 m ahead of the camera within the view cone."""
    rel = points[:, :2] - pose.eye[:2]
    ahead = rel @ pose.forward[:2] / max(np.linalg.norm(pose.forward[:2]), 1e-9)
    side = np.abs(rel @ pose.right[:2])
    ok = (ahead > 0.5) & (ahead < 6.0) & (side < ahead)
    pool = points[ok] if ok.sum() >= count else points
    pick = pool[rng.choice(len(pool), count, replace=len(pool) < count)]
    return ActorSet.from_cylinders(pick[:, :2], pick[:, 2], 1.7, 0.22)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="shorter timing windows")
    args = parser.parse_args()
    window = 0.5 if args.quick else 2.0
    rng = np.random.default_rng(0)

    t0 = time.perf_counter()
    scene, label = bench_scene()
    print(f"load_average_1min: {os.getloadavg()[0]:.2f}")
    print(f"cpu_count: {os.cpu_count()}")
    print(f"scene: {label}")
    print(f"scene_triangles: {scene.triangle_count}")
    print(f"scene_build_seconds: {time.perf_counter() - t0:.2f}")
    points = floor_points(scene, 400, rng)
    yaws = rng.uniform(-math.pi, math.pi, len(points))
    t0 = time.perf_counter()
    DepthSensor(scene)
    print(f"sensor_build_seconds: {time.perf_counter() - t0:.3f}")

    for threads, tag in ((1, "1thread"), (0, "allthread")):
        per_core = threads == 1  # all threads: wall-clock frames/s
        for res in RESOLUTIONS:
            sensor = DepthSensor(scene, DepthSensorSettings(width=res, height=res, num_threads=threads))
            i = iter(range(10**9))
            single = rate(lambda: sensor.render(points[(k := next(i)) % 400], yaws[k % 400]), window, per_core)
            print(f"fps_single_{res}px_{tag}: {single:.0f}")
            for batch in (8, 32):
                j = iter(range(10**9))

                def call():
                    s = (next(j) * batch) % (400 - batch)
                    sensor.render_batch(points[s : s + batch], yaws[s : s + batch])

                print(f"fps_batch{batch}_{res}px_{tag}: {rate(call, window, per_core) * batch:.0f}")

    # Cost per ray of the open3d cast on this scene, and its floor: the same 64x64 frame over a scene of
    # one 20 x 20 m floor quad (2 triangles), where nothing but the per-ray overhead remains.
    floor = Scene.from_arrays(
        np.array([[-10, -10, 0], [10, -10, 0], [10, 10, 0], [-10, 10, 0.0]]),
        np.array([[0, 1, 2], [0, 2, 3]]),
        "floor_quad",
    )
    for what, target in (("scene", scene), ("floor_quad", floor)):
        sensor = DepthSensor(target, DepthSensorSettings(width=64, height=64, num_threads=1))
        spots = points if target is scene else np.zeros_like(points)  # the quad: always its center
        i = iter(range(10**9))

        def one():
            k = next(i) % 400
            sensor.render(spots[k], yaws[k])

        print(f"ns_per_ray_64px_1thread_{what}: {1e9 / (rate(one, window) * 64 * 64):.0f}")

    for name, pitch in (("level", 0.0), ("tilted", -20.0)):
        sensor = DepthSensor(scene, DepthSensorSettings(pitch_deg=pitch, num_threads=1))
        s = sensor.settings
        x = (np.arange(s.width) + 0.5 - s.width / 2) / s.focal_px
        y = (s.height / 2 - np.arange(s.height) - 0.5) / s.focal_px
        cases = [(sensor.camera_pose(points[k], yaws[k]), sensor.render_meters(points[k], yaws[k])) for k in range(20)]
        for humans in (False, True):
            for count in ACTOR_COUNTS:
                sets = []
                for pose, _ in cases:
                    cyl = pedestrians_in_front(points, pose, count, rng)
                    sets.append(ActorSet.from_humans(cyl.cylinder_xy, cyl.cylinder_base_z) if humans else cyl)
                k = iter(range(10**9))

                def kernel():
                    n = next(k) % len(cases)
                    (pose, depth), actors = cases[n], sets[n]
                    image = depth.copy()
                    if name == "level":
                        composite_level(image, actors, pose.eye, pose.forward, pose.right, x, y)
                    else:
                        composite_general(
                            image, actors, pose.eye, pose.forward, pose.right, pose.up, x, y, s.focal_px, s.max_depth
                        )

                copy_ms = 1e3 / rate(lambda: cases[0][1].copy(), window / 4)
                ms = 1e3 / rate(kernel, window / 2) - copy_ms
                suffix = "humans" if humans else "cyl"
                print(f"actor_ms_{name}_{count}{suffix}_128px: {ms:.3f}")

    for name, pitch in (("level", 0.0), ("tilted", -20.0)):
        sensor = DepthSensor(scene, DepthSensorSettings(pitch_deg=pitch, num_threads=1))
        crowds = [pedestrians_in_front(points, sensor.camera_pose(points[n], yaws[n]), 12, rng) for n in range(20)]
        for count in (0, 12):
            k = iter(range(10**9))

            def frame():
                n = next(k) % 20
                sensor.render(points[n], yaws[n], crowds[n] if count else None)

            print(f"frame_ms_{name}_{count}cyl_128px_1thread: {1e3 / rate(frame, window):.3f}")


if __name__ == "__main__":
    main()
