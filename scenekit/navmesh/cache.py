"""Folders of meshes -> navmeshes on disk, with a cache that notices stale builds.

A scene's navmesh is stored as ``NAME.navmesh.npz`` + ``NAME.navmesh.json`` next to
the mesh, or under an output folder that mirrors the input folder's layout (so two
``apt.glb`` in different subfolders do not collide).
"""

from __future__ import annotations

import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from scenekit.navmesh.mesh import NavMesh, NavMeshError, NavMeshSettings, build_navmesh
from scenekit.scene import SUPPORTED_SUFFIXES, Scene, SceneError, load_scene

__all__ = ["BuildResult", "build_navmeshes", "build_one", "ensure_navmesh", "find_meshes", "navmesh_base", "scene_name"]


def scene_name(path: str | Path) -> str:
    """Scene id of a mesh file: its name up to the first dot (``van-gogh-room.mesh.ply`` -> ``van-gogh-room``)."""
    return Path(path).name.split(".")[0]


def find_meshes(root: str | Path) -> list[Path]:
    """Every supported mesh file under ``root`` (recursive, sorted); ``root`` may be one file.

    Raises
    ------
    SceneError
        When ``root`` does not exist.
    """
    root = Path(root)
    if root.is_file():
        return [root]
    if not root.is_dir():
        raise SceneError(f"{root}: no such file or folder")
    return sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in SUPPORTED_SUFFIXES)


def navmesh_base(scene_path: str | Path, out_dir: str | Path | None = None, root: str | Path | None = None) -> Path:
    """Where a scene's navmesh lives, without suffix (``out/sub/apt_000``; NavMesh adds ``.navmesh.*``)."""
    scene_path = Path(scene_path)
    if out_dir is None:
        return scene_path.parent / scene_name(scene_path)
    relative = Path()
    if root is not None and Path(root).is_dir():
        try:
            relative = scene_path.parent.resolve().relative_to(Path(root).resolve())
        except ValueError:
            relative = Path()
    return Path(out_dir) / relative / scene_name(scene_path)


def ensure_navmesh(
    scene_path: str | Path,
    settings: NavMeshSettings = NavMeshSettings(),
    cache_dir: str | Path | None = None,
    up: str = "auto",
    scale: float | None = None,
) -> tuple[Scene, NavMesh]:
    """Load a scene and its navmesh, reusing a cached build when it is fresh.

    Parameters
    ----------
    cache_dir : str or Path or None
        Folder of cached navmeshes (``cache_dir/NAME.navmesh.*``): a cached navmesh is
        reused only when its source hash and settings match, else rebuilt and saved
        there. None builds in memory and writes nothing (source folders stay untouched).
    """
    scene = load_scene(scene_path, up=up, scale=scale)
    if cache_dir is None:
        return scene, build_navmesh(scene, settings)
    base = navmesh_base(scene_path, cache_dir)
    try:
        navmesh = NavMesh.load(base, scene=scene)
        if navmesh.settings == settings:
            return scene, navmesh
    except NavMeshError:
        pass  # missing, corrupt or stale: rebuild
    navmesh = build_navmesh(scene, settings)
    navmesh.save(base)
    return scene, navmesh


@dataclass(frozen=True)
class BuildResult:
    """Outcome of building one scene's navmesh; ``error`` is None on success."""

    path: Path
    triangles: int = 0
    navigable_m2: float = 0.0
    islands: int = 0
    seconds: float = 0.0
    navmesh_path: Path | None = None
    error: str | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def build_one(
    path: Path,
    settings: NavMeshSettings,
    out_dir: Path | None,
    root: Path | None,
    up: str = "auto",
    scale: float | None = None,
) -> BuildResult:
    """Load ``path``, build its navmesh and save it; problems come back as ``error``, never raised."""
    start = time.perf_counter()
    try:
        scene = load_scene(path, up=up, scale=scale)
        navmesh = build_navmesh(scene, settings)
        base = navmesh_base(path, out_dir, root)
        base.parent.mkdir(parents=True, exist_ok=True)
        navmesh.save(base)
    except (SceneError, NavMeshError, OSError) as exc:
        return BuildResult(path=path, seconds=time.perf_counter() - start, error=str(exc))
    return BuildResult(
        path=path,
        triangles=scene.triangle_count,
        navigable_m2=float(navmesh.navigable_area),
        islands=len(navmesh.islands),
        seconds=time.perf_counter() - start,
        navmesh_path=base,
    )


def build_navmeshes(
    root: str | Path,
    settings: NavMeshSettings = NavMeshSettings(),
    out_dir: str | Path | None = None,
    up: str = "auto",
    scale: float | None = None,
    workers: int = 1,
    progress: bool = True,
) -> list[BuildResult]:
    """Build the navmesh of every mesh under ``root``; a bad file is reported, not raised."""
    root = Path(root)
    paths = find_meshes(root)
    out = Path(out_dir) if out_dir is not None else None
    bar = tqdm(total=len(paths), desc="navmeshes", unit="scene", disable=not progress)
    results: list[BuildResult] = []
    if workers <= 1 or len(paths) <= 1:
        for p in paths:
            results.append(build_one(p, settings, out, root, up, scale))
            bar.update()
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(build_one, p, settings, out, root, up, scale) for p in paths]
            for future in futures:
                results.append(future.result())
                bar.update()
    bar.close()
    return results
