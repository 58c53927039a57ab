"""Navmesh build time and geodesic query rates; prints ``name: value`` lines.

Scenes: a ~200k-triangle generated apartment (``scenekit.procgen.generate_apartment``
when importable, else a box apartment made here) and every mesh in ../shared/scenes.
The last lines are the headline figures for the apartment: ``distance_field_ms`` (goal: under
20 ms), ``shortest_path_ms_random_pair`` (under 10 ms), ``graph_build_s`` (the coarse query graph,
under 0.3 s) and ``build_seconds_200k`` (the navmesh, under 2 s).

    python bench/navmesh.py [--quick]    # --quick: skip the shared meshes
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import trimesh

from scenekit import Scene, load_scene
from scenekit.navmesh import NavMeshSettings, build_navmesh
from scenekit.navmesh import pathfinder as pathfinding

SHARED_SCENES = Path(__file__).resolve().parents[1].parent / "shared" / "scenes"
TARGET_TRIANGLES = 200_000


def box(lo, hi):
    """(8, 3) vertices and (12, 3) outward-wound faces of an axis-aligned box."""
    mesh = trimesh.creation.box(bounds=np.array([lo, hi], dtype=np.float64))
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)


def grid_quad(x0, y0, x1, y1, z, n, up=True):
    """An n x n subdivided horizontal quad facing up (or down)."""
    xs, ys = np.linspace(x0, x1, n + 1), np.linspace(y0, y1, n + 1)
    gx, gy = np.meshgrid(xs, ys)
    v = np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, z)], axis=1)
    k = (np.arange(n)[None, :] + (n + 1) * np.arange(n)[:, None]).ravel()
    a, b, c, d = k, k + 1, k + n + 2, k + n + 1
    f = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    return v, (f if up else f[:, ::-1])


def box_apartment(seed: int, target_triangles: int) -> Scene:
    """A 12 x 9 m apartment: 3 x 2 rooms, 0.1 m walls with doors, furniture boxes, ceiling,
    floor and ceiling subdivided to reach about ``target_triangles``."""
    rng = np.random.default_rng(seed)
    parts = []
    w, d, h, t = 12.0, 9.0, 2.5, 0.1
    for x in (0.0, 4.0, 8.0, 12.0):  # walls along y, a door in every interior one
        for y0, y1 in ((0.0, 4.5), (4.5, 9.0)):
            if 0 < x < w:
                parts += [
                    box((x - t / 2, y0, 0), (x + t / 2, y0 + 1.5, h)),
                    box((x - t / 2, y0 + 2.4, 0), (x + t / 2, y1, h)),
                ]
            else:
                parts.append(box((x - t / 2, y0, 0), (x + t / 2, y1, h)))
    for y in (0.0, 4.5, 9.0):
        for x0, x1 in ((0.0, 4.0), (4.0, 8.0), (8.0, 12.0)):
            if 0 < y < d:
                parts += [
                    box((x0, y - t / 2, 0), (x0 + 1.2, y + t / 2, h)),
                    box((x0 + 2.1, y - t / 2, 0), (x1, y + t / 2, h)),
                ]
            else:
                parts.append(box((x0, y - t / 2, 0), (x1, y + t / 2, h)))
    for cx, cy in [(2, 2.25), (6, 2.25), (10, 2.25), (2, 6.75), (6, 6.75), (10, 6.75)]:
        for _ in range(3):
            sx, sy, sz = rng.uniform(0.4, 1.2), rng.uniform(0.4, 1.2), rng.uniform(0.4, 1.8)
            px, py = cx + rng.uniform(-1.2, 1.2), cy + rng.uniform(-1.2, 1.2)
            parts.append(box((px - sx / 2, py - sy / 2, 0), (px + sx / 2, py + sy / 2, sz)))
    used = 12 * len(parts)
    n = int(np.sqrt(max(target_triangles - used, 8) / 4))
    parts += [grid_quad(0, 0, w, d, 0.0, n), grid_quad(0, 0, w, d, h, n, up=False)]
    verts, faces, offset = [], [], 0
    for v, f in parts:
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    return Scene.from_arrays(np.concatenate(verts), np.concatenate(faces), name="box_apartment")


def apartment(seed: int) -> tuple[str, Scene]:
    """The generated apartment and where it came from (procgen "scan" style if importable)."""
    try:
        from scenekit.procgen import generate_apartment
    except ImportError:
        return "bench_box_apartment", box_apartment(seed, TARGET_TRIANGLES)
    return "procgen_scan", generate_apartment("scan", seed, target_triangles=TARGET_TRIANGLES)


def measure(name: str, scene: Scene, settings: NavMeshSettings, queries: int, repeats: int = 1) -> dict:
    """Print build and query figures for one scene; returns the headline figures.

    Wall times on a busy machine run long; ``*_cpu_seconds`` is this process's CPU time.
    Query times are means over random pairs (new ends each, so no cached Dijkstra tree).
    """
    walls, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        mesh = build_navmesh(scene, settings)
        walls.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    print(f"{name}_triangles: {scene.triangle_count}")
    print(f"{name}_build_seconds: {min(walls):.3f}")
    print(f"{name}_build_cpu_seconds: {min(cpus):.3f}")
    print(f"{name}_cells: {mesh.stats['cells']}")
    print(f"{name}_navigable_area_m2: {mesh.navigable_area:.1f}")
    print(f"{name}_islands: {len(mesh.islands)}")
    t0 = time.perf_counter()
    coarse = mesh._finder.coarse  # what the queries run on, built on first use
    graph_seconds = time.perf_counter() - t0
    print(f"{name}_graph_seconds: {graph_seconds:.3f}")
    print(f"{name}_coarse_nodes: {coarse.m}")
    print(f"{name}_coarse_edges: {coarse.graph.nnz - pathfinding.SEED_SLOTS}")
    print(f"{name}_coarse_islands_covered: {int(coarse.island_ok.sum())}/{len(coarse.island_ok)}")
    rng = np.random.default_rng(0)
    pairs = [(mesh.sample_navigable(rng, 0), mesh.sample_navigable(rng, 0)) for _ in range(queries)]
    seconds = []
    for a, b in pairs:
        t0 = time.perf_counter()
        mesh.shortest_path(a, b)
        seconds.append(time.perf_counter() - t0)
    path_ms = 1e3 * float(np.mean(seconds))
    print(f"{name}_shortest_path_ms: {path_ms:.2f}")
    print(f"{name}_shortest_path_ms_p90: {1e3 * np.percentile(seconds, 90):.2f}")
    pairs = [(mesh.sample_navigable(rng, 0), mesh.sample_navigable(rng, 0)) for _ in range(queries)]
    t0 = time.perf_counter()
    for a, b in pairs:
        mesh.geodesic_distance(a, b)
    print(f"{name}_geodesic_queries_per_s: {queries / (time.perf_counter() - t0):.1f}")
    goal = pairs[0][1]
    starts = [mesh.sample_navigable(rng, 0) for _ in range(queries)]
    t0 = time.perf_counter()
    for a in starts:
        mesh.geodesic_distance(a, goal)
    print(f"{name}_geodesic_same_goal_queries_per_s: {queries / (time.perf_counter() - t0):.1f}")
    seconds = []
    for _, b in pairs[: max(5, queries // 4)]:
        t0 = time.perf_counter()
        field = mesh.distance_field(b)
        seconds.append(time.perf_counter() - t0)
    field_ms = 1e3 * float(np.mean(seconds))
    print(f"{name}_distance_field_ms: {field_ms:.2f}")
    field = mesh.distance_field(goal)
    points = np.array(starts * max(1, 2000 // queries))
    t0 = time.perf_counter()
    for p in points:
        field.distance(p)
    print(f"{name}_field_lookups_per_s: {len(points) / (time.perf_counter() - t0):.0f}")
    return {
        "build_seconds": min(walls),
        "graph_seconds": graph_seconds,
        "shortest_path_ms": path_ms,
        "distance_field_ms": field_ms,
        "mesh": mesh,
    }


def accuracy(name: str, mesh, goals: int = 4) -> None:
    """Field and geodesic against the 48-neighbour cell stencil graph (0.76 % above Euclid in open space).

    The geodesic is compared with the stencil Dijkstra path (not pulled), so it should come out shorter."""
    finder = mesh._finder
    rng = np.random.default_rng(1)
    field_err, path_err = [], []
    for _ in range(goals):
        goal = mesh.sample_navigable(rng, 0)
        cell = int(mesh.locate(goal))
        uv = (goal[:2] - mesh.origin) / mesh.cell_size
        want = finder._stencil_field(uv, cell)
        got = mesh.distance_field(goal).values
        far = np.isfinite(want) & (want > 1.0)
        field_err.append(got[far] / want[far] - 1)
        for _ in range(10):
            a = mesh.sample_navigable(rng, 0)
            ca = int(mesh.locate(a))
            legs = np.hypot(*((a[:2] - mesh.origin) / mesh.cell_size - finder.cell_uv[ca])) + np.hypot(
                *(uv - finder.cell_uv[cell])
            )
            stencil = finder._tree(cell, coarse=False)[0][ca] + legs * mesh.cell_size  # the stencil path, end to end
            if stencil > 1.0:
                path_err.append(mesh.geodesic_distance(a, goal) / stencil - 1)
    field_err = np.concatenate(field_err)
    print(f"{name}_field_vs_stencil_rel_error_p50: {np.median(field_err):+.4f}")
    print(f"{name}_field_vs_stencil_rel_error_p99: {np.percentile(field_err, 99):+.4f}")
    print(f"{name}_geodesic_vs_stencil_rel_error_max: {np.max(path_err):+.4f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="only the generated apartment")
    args = parser.parse_args()
    settings = NavMeshSettings()
    source, scene = apartment(seed=0)
    print(f"apartment_source: {source}")
    build_navmesh(scene, settings)  # warm up imports and caches
    figures = measure("apartment", scene, settings, queries=100, repeats=5)
    accuracy("apartment", figures["mesh"])
    if not args.quick:
        for path in sorted(SHARED_SCENES.iterdir()):
            if path.suffix in (".md",):
                continue
            name = path.name.split(".")[0].replace("-", "_")
            measure(name, load_scene(path), settings, queries=40)
    print(f"distance_field_ms: {figures['distance_field_ms']:.2f}")
    print(f"shortest_path_ms_random_pair: {figures['shortest_path_ms']:.2f}")
    print(f"graph_build_s: {figures['graph_seconds']:.3f}")
    print(f"build_seconds_200k: {figures['build_seconds']:.3f}")


if __name__ == "__main__":
    main()
