"""``scenekit`` command line: build-navmesh, info, topdown, generate, episodes.

Every command reports bad input as one line ``scenekit: error: ...`` and exit
status 2 (usage) or 1 (a file failed), never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from scenekit.navmesh.mesh import NavMeshError, NavMeshSettings
from scenekit.scene import SUPPORTED_SUFFIXES, UP_CHOICES


def _settings(args) -> NavMeshSettings:
    overrides = {}
    if getattr(args, "agent_radius", None) is not None:
        overrides["agent_radius"] = args.agent_radius
    if getattr(args, "agent_height", None) is not None:
        overrides["agent_height"] = args.agent_height
    return NavMeshSettings(**overrides)


def _add_scene_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--up",
        choices=UP_CHOICES,
        default="auto",
        help="the files' up axis (default: auto, from the floors of both readings, y up and z up; "
        "a near tie is refused, a close call warns and takes the format's convention)",
    )
    p.add_argument(
        "--scale",
        type=float,
        default=None,
        help="file units to meters, e.g. 0.01 for centimeters (default: meters unless centimeters or "
        "millimeters is unambiguous; a rescale warns)",
    )


def _add_agent_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--agent-radius", type=float, default=None, help="meters (default 0.18, LoCoBot)")
    p.add_argument("--agent-height", type=float, default=None, help="meters (default 0.8, LoCoBot)")


def _check_out_folder(option: str, path: str | None) -> None:
    """An output folder option must not name an existing file (checked before any work)."""
    if path is not None and Path(path).exists() and not Path(path).is_dir():
        raise ValueError(f"{option} {path}: is a file, expected a folder")


def _check_out_file(option: str, path: str) -> None:
    """An output file option must not name a folder, nor lie under an existing file."""
    out = Path(path)
    if out.is_dir():
        raise ValueError(f"{option} {path}: is a folder, expected a file name")
    parent = next((p for p in out.parents if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise ValueError(f"{option} {path}: {parent} is a file, not a folder")


def cmd_build_navmesh(args) -> int:
    from scenekit.navmesh.cache import build_navmeshes

    _check_out_folder("--out", args.out)
    results = build_navmeshes(
        args.scans,
        settings=_settings(args),
        out_dir=args.out,
        up=args.up,
        scale=args.scale,
        workers=args.workers,
        progress=not args.quiet,
    )
    if not results:
        print(
            f"scenekit: error: {args.scans}: no mesh files ({', '.join(SUPPORTED_SUFFIXES)}) under it",
            file=sys.stderr,
        )
        return 1
    rows = [("scene", "triangles", "navigable m^2", "islands", "seconds")]
    for r in results:
        if r.ok:
            rows.append((str(r.path), f"{r.triangles:,}", f"{r.navigable_m2:.1f}", str(r.islands), f"{r.seconds:.2f}"))
        else:
            rows.append((str(r.path), "-", "-", "-", "FAILED"))
    widths = [max(len(row[i]) for row in rows) for i in range(5)]
    for k, row in enumerate(rows):
        print("  ".join(c.ljust(w) if i == 0 else c.rjust(w) for i, (c, w) in enumerate(zip(row, widths))))
        if k == 0:
            print("  ".join("-" * w for w in widths))
    failed = [r for r in results if not r.ok]
    for r in failed:
        print(f"scenekit: failed: {r.error}", file=sys.stderr)
    print(f"{len(results) - len(failed)} built, {len(failed)} failed")
    return 1 if failed else 0


def _load_navmesh_or_scene(target: str, args):
    """A path to a mesh (navmesh built or loaded from cache) or to a saved navmesh."""
    from scenekit.navmesh.cache import ensure_navmesh
    from scenekit.navmesh.mesh import NavMesh

    path = Path(target)
    if ".navmesh" in path.name:
        return None, NavMesh.load(path)
    return ensure_navmesh(path, settings=_settings(args), up=args.up, scale=args.scale)


def cmd_info(args) -> int:
    from scenekit.scene import load_scene

    scene = load_scene(args.scene, up=args.up, scale=args.scale)
    lo, hi = scene.bounds
    print(f"scene:      {scene.source}")
    print(f"triangles:  {scene.triangle_count:,}")
    for line in _orientation_lines(scene.info):
        print(line)
    print(f"bounds (m): [{lo[0]:.2f}, {lo[1]:.2f}, {lo[2]:.2f}] .. [{hi[0]:.2f}, {hi[1]:.2f}, {hi[2]:.2f}]")
    if args.no_navmesh:
        return 0
    _, navmesh = _load_navmesh_or_scene(args.scene, args)
    print(f"navigable:  {navmesh.navigable_area:.1f} m^2 in {len(navmesh.islands)} islands")
    for isl in navmesh.islands:
        print(f"  island {isl.id}: {isl.area_m2:.1f} m^2, radius {isl.radius_m:.2f} m, z {isl.z_mean:.2f} m")
    return 0


def _orientation_lines(info: dict) -> list[str]:
    """``Scene.info`` as ``info`` prints it: the up axis and the scale, what decided each, and their evidence."""
    up, scale = info["up"], info["scale"]
    if up["requested"] != "auto":
        lines = [f"up axis:    {up['axis']} (requested)"]
    else:
        how = up.get("note") or f"decided by {up['decided_by']}, confidence {up['confidence']:.2f}"
        readings = "; ".join(
            f"{axis} up: floor {e['floor_m2']:g} m^2, open sky {e['open_sky_m2']:g} m^2 ({e['walled']:.0%} walled), "
            f"missing floor {e['enclosed_empty_m2']:g} m^2"
            for axis, e in sorted(up["evidence"].items())
        )
        lines = [f"up axis:    {up['axis']} (auto; {how})", f"  evidence: {readings}"]
    if scale["requested"] is not None:
        return [*lines, f"scale:      {scale['value']:g} (requested)"]
    units = "; ".join(
        f"{unit}: floor {e['floor_m2']:g} m^2, {e['storey_m2']:g} m^2 under storey-height ceilings"
        if e["plausible"]
        else f"{unit}: implausible size"
        for unit, e in scale["evidence"].items()
    )
    how = f"read as {scale['unit']}, rescaled" if scale["rescaled"] else "meters"
    return [*lines, f"scale:      {scale['value']:g} (auto; {how})", f"  evidence: {units}"]


def _floor_option(text: str) -> str:
    """``--floor``: "all", "each" or a floor index K >= 0 (kept as text)."""
    if text in ("all", "each") or (text.isdigit() and int(text) >= 0):
        return text
    raise argparse.ArgumentTypeError(f"expected all, each or a floor index 0, 1, ..., got {text!r}")


def cmd_topdown(args) -> int:
    from scenekit.episodes import EpisodeError, load_episodes, validate_episode
    from scenekit.topdown import TopdownError, floor_levels, map_size, render_topdown

    _, navmesh = _load_navmesh_or_scene(args.target, args)
    start = goal = path = None
    if args.episode is not None:
        if args.episodes is None:
            raise ValueError("--episode needs --episodes FILE")
        matches = [e for e in load_episodes(args.episodes) if e.episode_id == args.episode]
        if not matches:
            raise EpisodeError(f"{args.episodes}: no episode with id {args.episode!r}")
        ep = matches[0]
        validate_episode(ep, navmesh, label=f"{args.episodes}: ")  # another scene's: "scene id mismatch"
        start, goal = ep.start_position, ep.goal_position
        path = navmesh.shortest_path(start, goal)
    map_size(navmesh, args.pixels_per_meter, option="--pixels-per-meter")  # before drawing anything
    levels = floor_levels(navmesh)
    if args.floor == "each":
        floors = list(range(len(levels)))
    elif args.floor == "all":
        floors = [None]
    elif int(args.floor) < len(levels):
        floors = [int(args.floor)]
    else:
        found = ", ".join(f"{k} (z {z:.2f} m)" for k, z in enumerate(levels))
        raise TopdownError(f"--floor {args.floor}: {navmesh.scene_name!r} has {len(levels)} floor(s): {found}")
    out = Path(args.out)
    images = {}  # every image drawn before any is written
    for k in floors:
        target = out.with_name(f"{out.stem}_floor{k}{out.suffix}") if args.floor == "each" else out
        images[target] = render_topdown(
            navmesh, start=start, goal=goal, path=path, pixels_per_meter=args.pixels_per_meter, floor=k
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    for target, image in images.items():
        image.save(target)
        print(f"wrote {target} ({image.width}x{image.height})")
    return 0


def cmd_generate(args) -> int:
    from scenekit.procgen.generator import generate_dataset

    if args.count < 1:
        raise ValueError(f"--count must be an int >= 1, got {args.count}")
    _check_out_folder("--out", args.out)
    paths = generate_dataset(args.style, args.count, args.seed, args.out, progress=not args.quiet)
    print(f"wrote {len(paths)} scenes to {args.out}")
    return 0


def cmd_episodes(args) -> int:
    """Episodes for every usable scene; an unusable one is reported at the end (exit 1), not fatal."""
    from tqdm import tqdm

    from scenekit.episodes import EpisodeError, EpisodeSettings, generate_episodes, save_episodes
    from scenekit.navmesh.cache import scan_meshes, shared_names
    from scenekit.scene import SceneError
    from scenekit.seeding import episode_generation_rng

    if args.per_scene < 1:
        raise ValueError(f"--per-scene must be an int >= 1, got {args.per_scene}")
    _check_out_file("--out", args.out)
    _check_out_folder("--navmesh-dir", args.navmesh_dir)
    root = Path(args.scenes)
    found, unreadable = scan_meshes(root)
    if not found and not unreadable:
        raise NavMeshError(f"{root}: no mesh files found")
    settings = EpisodeSettings(min_geodesic=args.min_geodesic, max_geodesic=args.max_geodesic)
    navmesh_settings = _settings(args)
    refused = shared_names(found)
    failures = [f"{path}: {why}" for path, why in unreadable] + list(refused.values())
    paths = [p for p in found if p not in refused]
    episodes, used = [], 0
    for path in tqdm(paths, desc="episodes", unit="scene", disable=args.quiet):
        scene_id = str(path.relative_to(root)) if root.is_dir() else path.name
        try:
            navmesh = _episodes_navmesh(path, root, navmesh_settings, args)
            rng = episode_generation_rng(args.seed, scene_id)
            episodes += generate_episodes(navmesh, scene_id, args.per_scene, rng, settings, first_id=len(episodes))
            used += 1
        except (SceneError, NavMeshError, EpisodeError, OSError) as exc:
            failures.append(str(exc) if str(path) in str(exc) else f"{path}: {exc}")
    for failure in sorted(failures):
        print(f"scenekit: failed: {failure}", file=sys.stderr)
    scenes = used + len(failures)
    if episodes:
        save_episodes(episodes, args.out)
        left_out = f" ({len(failures)} failed, not in the file)" if failures else ""
        print(f"wrote {len(episodes)} episodes from {used} of {scenes} scenes to {args.out}{left_out}")
    else:
        print(f"no episodes: all {scenes} scenes failed; {args.out} not written")
    return 1 if failures else 0


def _episodes_navmesh(path: Path, root: Path, settings: NavMeshSettings, args):
    """The scene's navmesh for ``episodes``: from ``--navmesh-dir`` (reused or built and saved there), else
    the one ``build-navmesh`` wrote next to the mesh when it is fresh, else built in memory (nothing written)."""
    from scenekit.navmesh.cache import cached_navmesh, ensure_navmesh, navmesh_base
    from scenekit.navmesh.mesh import build_navmesh
    from scenekit.scene import load_scene

    if args.navmesh_dir is not None:
        return ensure_navmesh(path, settings, args.navmesh_dir, args.up, args.scale, root=root)[1]
    scene = load_scene(path, up=args.up, scale=args.scale)
    return cached_navmesh(navmesh_base(path), scene, settings) or build_navmesh(scene, settings)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="scenekit", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("build-navmesh", help="build the navmesh of every mesh under a folder")
    p.add_argument("scans", help="folder (searched recursively) or one mesh file")
    p.add_argument("--out", default=None, help="output folder (default: next to each mesh)")
    p.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    _add_agent_options(p)
    _add_scene_options(p)
    p.set_defaults(func=cmd_build_navmesh)

    p = sub.add_parser("info", help="triangles, bounds, up axis and navmesh stats of a scene")
    p.add_argument("scene")
    p.add_argument("--no-navmesh", action="store_true", help="skip the navmesh statistics")
    _add_agent_options(p)
    _add_scene_options(p)
    p.set_defaults(func=cmd_info)

    p = sub.add_parser("topdown", help="top-down map of a scene's navmesh as PNG")
    p.add_argument("target", help="a mesh file or a saved NAME.navmesh.npz")
    p.add_argument("--out", required=True, help="output .png")
    p.add_argument("--episodes", default=None, help="episodes .json.gz, with --episode")
    p.add_argument("--episode", default=None, help="episode id to draw (start, goal, shortest path)")
    p.add_argument(
        "--pixels-per-meter",
        type=float,
        default=40.0,
        help="map resolution (default 40); the map may have at most 64 Mpixel",
    )
    p.add_argument(
        "--floor",
        type=_floor_option,
        default="all",
        help="K: draw floor K only (0 = lowest); each: one image per floor (OUT_floorK.png); "
        "all: every floor in one image, the highest on top (default)",
    )
    _add_agent_options(p)
    _add_scene_options(p)
    p.set_defaults(func=cmd_topdown)

    p = sub.add_parser("generate", help="seeded procedural apartments as .glb")
    p.add_argument("--style", required=True, choices=["scan", "cad"])
    p.add_argument("--count", type=int, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("episodes", help="PointNav episodes (Habitat json.gz) for every scene in a folder")
    p.add_argument("scenes")
    p.add_argument("--per-scene", type=int, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="episodes .json.gz")
    p.add_argument(
        "--navmesh-dir",
        default=None,
        help="navmesh folder, e.g. build-navmesh's --out: fresh navmeshes reused, others built and saved there "
        "(default: reuse those build-navmesh wrote next to the meshes, else build in memory and write nothing)",
    )
    p.add_argument("--min-geodesic", type=float, default=1.0)
    p.add_argument("--max-geodesic", type=float, default=30.0)
    p.add_argument("--quiet", action="store_true")
    _add_agent_options(p)
    _add_scene_options(p)
    p.set_defaults(func=cmd_episodes)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    from scenekit.episodes import EpisodeError
    from scenekit.scene import SceneError

    try:
        return int(args.func(args) or 0)
    except (SceneError, NavMeshError, EpisodeError, ValueError, OSError) as exc:
        print(f"scenekit: error: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
