"""Folders of meshes -> navmeshes on disk, with a cache that notices stale builds.

A scene's navmesh is stored as ``NAME.navmesh.npz`` + ``NAME.navmesh.json`` next to
the mesh, or under an output folder that mirrors the input folder's layout (so two
``apt.glb`` in different subfolders do not collide).

Writes are atomic (:func:`save_navmesh`): both files are written under temporary names,
the old sidecar is removed, then the ``.npz`` and last the ``.json`` are renamed into
place. The sidecar records the SHA-256 of its ``.npz`` (``npz_sha256``), so a pair left
by a killed process (a new ``.npz`` beside an old ``.json``) is never reused
(:func:`cached_navmesh`).
"""

from __future__ import annotations

import json
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

from tqdm import tqdm

from scenekit.navmesh.mesh import NavMesh, NavMeshError, NavMeshSettings, build_navmesh
from scenekit.scene import SUPPORTED_SUFFIXES, Scene, SceneError, file_hash, load_scene

__all__ = [
    "BuildResult",
    "build_navmeshes",
    "build_one",
    "cached_navmesh",
    "ensure_navmesh",
    "find_meshes",
    "navmesh_base",
    "navmesh_files",
    "save_navmesh",
    "scan_meshes",
    "scene_name",
    "shared_names",
]


def scene_name(path: str | Path) -> str:
    """Scene id of a mesh file: its name up to the first dot (``van-gogh-room.mesh.ply`` -> ``van-gogh-room``)."""
    return Path(path).name.split(".")[0]


def find_meshes(root: str | Path) -> list[Path]:
    """Every supported mesh file under ``root`` (recursive, sorted); ``root`` may be one file.

    Entries that cannot be read are left out; :func:`scan_meshes` also says which.

    Raises
    ------
    SceneError
        When ``root`` does not exist.
    """
    return scan_meshes(root)[0]


def scan_meshes(root: str | Path) -> tuple[list[Path], list[tuple[Path, str]]]:
    """The readable mesh files under ``root`` (sorted) and the unreadable entries with the reason.

    Unreadable: a mesh name (``.glb``, ``.obj``, ...) that is a broken link, not a regular
    file, or not readable, and a folder that cannot be listed (its meshes are not seen).

    Raises
    ------
    SceneError
        When ``root`` does not exist.
    """
    root = Path(root)
    if root.is_file():
        return [root], []
    if not root.is_dir():
        raise SceneError(f"{root}: no such file or folder")
    meshes, unreadable = [], []
    for folder in [root, *sorted(p for p in root.rglob("*") if p.is_dir())]:
        if not os.access(folder, os.R_OK | os.X_OK):
            unreadable.append((folder, "cannot list the folder (permission denied); its meshes are skipped"))
    for path in sorted(root.rglob("*")):
        if path.suffix.lower() not in SUPPORTED_SUFFIXES or path.is_dir():
            continue
        if not path.exists():
            unreadable.append((path, f"broken link to {os.readlink(path)}"))
        elif not path.is_file():
            unreadable.append((path, "not a regular file"))
        elif not os.access(path, os.R_OK):
            unreadable.append((path, "cannot read the file (permission denied)"))
        else:
            meshes.append(path)
    return meshes, sorted(unreadable)


def shared_names(paths: list[Path]) -> dict[Path, str]:
    """Meshes of one folder with the same scene name (``room.glb``, ``room.obj``) -> why they are refused.

    They would share one navmesh (``room.navmesh.*``) and one scene id; meshes of the same name in
    different folders are told apart by their relative paths and are not listed.
    """
    groups: dict[tuple[Path, str], list[Path]] = {}
    for path in paths:
        groups.setdefault((path.parent, scene_name(path)), []).append(path)
    refused = {}
    for (_, name), group in groups.items():
        for path in group if len(group) > 1 else ():
            others = ", ".join(p.name for p in group if p != path)
            refused[path] = (
                f"{path}: scene name {name!r} is also that of {others} in the same folder "
                f"(they would share one navmesh, {name}.navmesh.*, and one scene id); rename one"
            )
    return refused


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


def navmesh_files(base: str | Path) -> tuple[Path, Path]:
    """(``BASE.navmesh.npz``, ``BASE.navmesh.json``) for a base from :func:`navmesh_base`."""
    base = Path(base)
    return base.with_name(base.name + ".navmesh.npz"), base.with_name(base.name + ".navmesh.json")


def save_navmesh(navmesh: NavMesh, base: str | Path, scene: Scene | None = None) -> tuple[Path, Path]:
    """Write ``navmesh`` as ``BASE.navmesh.npz`` + ``.json`` atomically; returns the two paths.

    Both files are written as ``.BASE.PID.tmp.navmesh.*`` first and the sidecar gets the
    SHA-256 of its npz (``npz_sha256``) and, given the ``scene`` it was built from, the up
    axis and scale the scene was read with (``scene_up_axis``, ``scene_scale``); then the old
    sidecar is removed, the npz and last the sidecar are renamed into place. A process killed
    at any point leaves the old pair, an npz without sidecar, or the new pair: never a pair
    :func:`cached_navmesh` takes as valid. Temporary files of dead processes are removed.
    """
    base = Path(base)
    npz, meta = navmesh_files(base)
    base.parent.mkdir(parents=True, exist_ok=True)
    _remove_stale_temporaries(base)
    tmp_npz, tmp_meta = navmesh_files(_temporary_base(base, os.getpid()))
    try:
        navmesh.save(tmp_npz)
        info = json.loads(tmp_meta.read_text())
        info["npz_sha256"] = file_hash(tmp_npz)
        if scene is not None:
            info["scene_up_axis"], info["scene_scale"] = scene.up_axis, float(scene.scale)
        tmp_meta.write_text(json.dumps(info, indent=2))
        meta.unlink(missing_ok=True)  # no moment pairs the new npz with the old sidecar
        os.replace(tmp_npz, npz)
        os.replace(tmp_meta, meta)  # the sidecar last: it vouches for the npz
    finally:
        tmp_npz.unlink(missing_ok=True)
        tmp_meta.unlink(missing_ok=True)
    return npz, meta


def _temporary_base(base: Path, pid: int) -> Path:
    return base.with_name(f".{base.name}.{pid}.tmp")


def _remove_stale_temporaries(base: Path) -> None:
    """Remove ``.BASE.PID.tmp.navmesh.*`` left by processes that no longer run."""
    for path in base.parent.glob(f".{base.name}.*.tmp.navmesh.*"):
        pid = path.name[len(base.name) + 2 :].split(".")[0]
        if pid.isdigit() and not _running(int(pid)):
            path.unlink(missing_ok=True)


def _running(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def cached_navmesh(base: str | Path, scene: Scene, settings: NavMeshSettings) -> NavMesh | None:
    """The navmesh saved at ``base`` when it is a valid build of ``scene`` with ``settings``, else None.

    Valid: both files present and readable, the sidecar's ``npz_sha256`` is the npz's hash
    (a pair written by :func:`save_navmesh`, not left half-replaced by a killed process),
    its source hash is the scene's, the up axis and scale it recorded (if any) are the
    scene's, and its settings (agent radius, height, ...) are ``settings``.
    """
    npz, meta = navmesh_files(base)
    try:
        info = json.loads(meta.read_text())
        recorded = info.get("npz_sha256")
        if not isinstance(recorded, str) or recorded != file_hash(npz):
            return None
        if info.get("scene_up_axis", scene.up_axis) != scene.up_axis:
            return None
        if info.get("scene_scale", scene.scale) != scene.scale:
            return None
        navmesh = NavMesh.load(npz, scene=scene)
    except (OSError, ValueError, AttributeError):  # missing, unreadable, corrupt (NavMeshError) or stale
        return None
    return navmesh if navmesh.settings == settings else None


def ensure_navmesh(
    scene_path: str | Path,
    settings: NavMeshSettings = NavMeshSettings(),
    cache_dir: str | Path | None = None,
    up: str = "auto",
    scale: float | None = None,
    root: str | Path | None = None,
) -> tuple[Scene, NavMesh]:
    """Load a scene and its navmesh, reusing a cached build when it is fresh.

    Parameters
    ----------
    cache_dir : str or Path or None
        Folder of cached navmeshes (``cache_dir/NAME.navmesh.*``): a cached navmesh is
        reused only when :func:`cached_navmesh` accepts it (its npz hash, source hash and
        settings match), else rebuilt and saved there (:func:`save_navmesh`). None builds
        in memory and writes nothing (source folders stay untouched).
    root : str or Path or None
        The folder the scene was found under: the cache then mirrors its layout
        (``cache_dir/a/apt.navmesh.*`` for ``root/a/apt.glb``), as ``build-navmesh --out`` does.
    """
    scene = load_scene(scene_path, up=up, scale=scale)
    if cache_dir is None:
        return scene, build_navmesh(scene, settings)
    base = navmesh_base(scene_path, cache_dir, root)
    navmesh = cached_navmesh(base, scene, settings)
    if navmesh is None:
        navmesh = build_navmesh(scene, settings)
        save_navmesh(navmesh, base, scene)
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
        save_navmesh(navmesh, base, scene)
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
    """Build the navmesh of every mesh under ``root``; a bad file is reported, not raised.

    The results, sorted by path, also hold a failed result for every unreadable entry
    (:func:`scan_meshes`) and for meshes of one folder that share a scene name
    (:func:`shared_names`; neither is built).
    """
    root = Path(root)
    found, unreadable = scan_meshes(root)
    refused = shared_names(found)
    paths = [p for p in found if p not in refused]
    out = Path(out_dir) if out_dir is not None else None
    bar = tqdm(total=len(paths), desc="navmeshes", unit="scene", disable=not progress)
    results: list[BuildResult] = [BuildResult(path=p, error=f"{p}: {why}") for p, why in unreadable]
    results += [BuildResult(path=p, error=why) for p, why in refused.items()]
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
    return sorted(results, key=lambda r: r.path)
