"""Procedural apartments in two styles, so datasets need no download.

Styles
------
``"scan"`` imitates Gibson-4+ real scans (Habitat's PointNav training set): larger
homes (70-220 m^2 footprint), few furniture pieces, dense tessellation
(0.25 m cells), ~1 cm vertex noise (along the surface normals) on walls, ceiling
and furniture, floors uneven by up
to ~1.5 cm (smooth undulation, far below the 0.2 m max climb), and small holes in
walls (above 1 m) and the ceiling, never in the floor.

``"cad"`` imitates iGibson artist scenes: clean planar geometry (two triangles a
face), smaller homes (45-100 m^2) with smaller rooms, and about five times the
furniture (0.18 vs 0.035 pieces per m^2) and seven times the clutter per m^2.

Geometry
--------
World frame, meters, z up. The floor is one upward (+z) sheet at z = 0 under the
whole footprint; the ceiling a downward (-z) sheet at the wall height. Walls are
closed boxes 0.1-0.2 m thick, 2.4-2.8 m high, with door gaps 0.8-1.0 m wide
(lintel above 2.0-2.1 m) or wide openings; the doors connect every room
(:mod:`scenekit.procgen.floorplan`). Furniture keeps a path of ``passage_clearance_m`` to
every door (:mod:`scenekit.procgen.furnish`). All box faces point outward.

Randomness
----------
``numpy.random.default_rng(seed)`` only: layout first, then holes and noise. The
same seed gives bit-identical arrays; scene ``index`` of a dataset uses
:func:`scenekit.seeding.procgen_scene_seed` ``(seed, index)``.
"""

from __future__ import annotations

import dataclasses
import json
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from scenekit.procgen.apartment_mesh import KINDS, ApartmentLayout, layout_rectangles, surface_mesh
from scenekit.procgen.floorplan import plan_floor
from scenekit.procgen.furnish import furnish
from scenekit.procgen.tessellate import edge_length_for
from scenekit.scene import Scene
from scenekit.seeding import procgen_scene_seed
from scenekit.settings import check_real

STYLES = ("scan", "cad")
#: Bumped whenever the same (style, seed, recipe) would give different geometry.
GENERATOR_VERSION = 1
MANIFEST_NAME = "procgen.json"


class ProcgenError(ValueError):
    """Bad generator input; the message names the value and lists valid choices."""


def _range(value, name: str, lo: float, hi: float) -> tuple[float, float]:
    try:
        a, b = (float(x) for x in value)
    except (TypeError, ValueError):
        raise ProcgenError(f"ApartmentSettings.{name} must be a pair [min, max], got {value!r}")
    if not (lo <= a <= b <= hi):
        raise ProcgenError(f"ApartmentSettings.{name} must satisfy {lo} <= min <= max <= {hi}, got {value!r}")
    return a, b


def _number(value, name: str, lo: float, hi: float) -> float:
    return check_real("ApartmentSettings", name, value, lo, hi, ProcgenError)


@dataclass(frozen=True)
class ApartmentSettings:
    """How apartments are drawn; the defaults are the "scan" style (Gibson-4+).

    A pair ``(min, max)`` is drawn uniformly once per apartment.

    Attributes
    ----------
    footprint_area_m2 : (2,) float
        Area inside the exterior walls, m^2, in [10, 2000].
    max_aspect : float
        Largest footprint side ratio, in [1, 4].
    max_room_area_m2 : float
        Rooms above a threshold drawn in [0.5, 1] x this are split, m^2, in [4, 500].
    min_room_side_m : float
        Smallest room side between wall center lines, meters, in [2, 20].
    wall_thickness_m, wall_height_m : (2,) float
        Meters, in [0.05, 0.4] and [2.3, 5].
    door_width_m, door_height_m : (2,) float
        Door gap size, meters, in [0.6, 2] and [1.8, 3] (below the wall height).
    opening_probability : float
        Chance that a connection is a wide (1.2-2.4 m) opening to the ceiling, [0, 1].
    extra_door_probability : float
        Chance of a loop door on a further shared wall stretch, [0, 1].
    furniture_per_m2, clutter_per_m2 : float
        Mean pieces per m^2 of room floor, in [0, 1] and [0, 2].
    passage_clearance_m : float
        Radius that keeps reaching every door past the furniture, meters, in [0, 0.6]
        (LoCoBot radius 0.18 m plus margin).
    edge_length_m : float or None
        Largest triangle grid cell, meters, in [0.02, 10]; None = two triangles a face.
        ``target_triangles`` overrides it.
    wall_noise_m : float
        Standard deviation of the vertex noise (along the faces' normals) of walls,
        ceiling and furniture, meters, in [0, 0.05].
    floor_unevenness_m : float
        Largest smooth floor height deviation, meters, in [0, 0.1].
    holes_per_m2 : float
        Mean holes in walls and ceiling per m^2 of footprint, in [0, 1].
    hole_radius_m : (2,) float
        Hole radius, meters, in [0.01, 1].
    """

    footprint_area_m2: tuple[float, float] = (70.0, 220.0)
    max_aspect: float = 1.8
    max_room_area_m2: float = 32.0
    min_room_side_m: float = 2.6
    wall_thickness_m: tuple[float, float] = (0.1, 0.2)
    wall_height_m: tuple[float, float] = (2.4, 2.8)
    door_width_m: tuple[float, float] = (0.8, 1.0)
    door_height_m: tuple[float, float] = (2.0, 2.1)
    opening_probability: float = 0.25
    extra_door_probability: float = 0.2
    furniture_per_m2: float = 0.035
    clutter_per_m2: float = 0.02
    passage_clearance_m: float = 0.25
    edge_length_m: float | None = 0.25
    wall_noise_m: float = 0.01
    floor_unevenness_m: float = 0.015
    holes_per_m2: float = 0.03
    hole_radius_m: tuple[float, float] = (0.1, 0.35)

    def __post_init__(self):
        ranges = {
            "footprint_area_m2": (10, 2000),
            "wall_thickness_m": (0.05, 0.4),
            "wall_height_m": (2.3, 5),
            "door_width_m": (0.6, 2),
            "door_height_m": (1.8, 3),
            "hole_radius_m": (0.01, 1),
        }
        for name, (lo, hi) in ranges.items():
            object.__setattr__(self, name, _range(getattr(self, name), name, lo, hi))
        numbers = {
            "max_aspect": (1, 4),
            "max_room_area_m2": (4, 500),
            "min_room_side_m": (2, 20),
            "opening_probability": (0, 1),
            "extra_door_probability": (0, 1),
            "furniture_per_m2": (0, 1),
            "clutter_per_m2": (0, 2),
            "passage_clearance_m": (0, 0.6),
            "wall_noise_m": (0, 0.05),
            "floor_unevenness_m": (0, 0.1),
            "holes_per_m2": (0, 1),
        }
        for name, (lo, hi) in numbers.items():
            object.__setattr__(self, name, _number(getattr(self, name), name, lo, hi))
        if self.edge_length_m is not None:
            object.__setattr__(self, "edge_length_m", _number(self.edge_length_m, "edge_length_m", 0.02, 10))
        if self.door_height_m[1] > self.wall_height_m[0] - 0.1:
            raise ProcgenError(
                f"ApartmentSettings.door_height_m {self.door_height_m} must stay "
                f"0.1 m below wall_height_m {self.wall_height_m}"
            )


STYLE_PRESETS: Mapping[str, ApartmentSettings] = {
    "scan": ApartmentSettings(),
    "cad": ApartmentSettings(
        footprint_area_m2=(45.0, 100.0),
        max_room_area_m2=18.0,
        opening_probability=0.1,
        extra_door_probability=0.1,
        furniture_per_m2=0.18,
        clutter_per_m2=0.15,
        edge_length_m=None,
        wall_noise_m=0.0,
        floor_unevenness_m=0.0,
        holes_per_m2=0.0,
    ),
}


def check_style(style) -> str:
    """``style`` if valid, else a :class:`ProcgenError` listing the styles."""
    if style not in STYLES:
        raise ProcgenError(f"unknown apartment style {style!r}; valid styles: {', '.join(STYLES)}")
    return style


def apartment_settings(style: str, overrides: Mapping[str, object] | None = None) -> ApartmentSettings:
    """The preset of ``style`` with some fields replaced (e.g. from a dataset card).

    Raises
    ------
    ProcgenError
        Unknown style, unknown field (the valid fields are listed) or a bad value.
    """
    preset = STYLE_PRESETS[check_style(style)]
    overrides = dict(overrides or {})
    names = [f.name for f in dataclasses.fields(ApartmentSettings)]
    unknown = sorted(set(overrides) - set(names))
    if unknown:
        raise ProcgenError(f"unknown apartment setting(s) {', '.join(unknown)}; valid: {', '.join(names)}")
    return dataclasses.replace(preset, **overrides)


def scene_id(index: int) -> str:
    """File stem of dataset scene ``index``: ``apt_000``, ``apt_001``, ..."""
    return f"apt_{index:03d}"


def layout_apartment(style: str, seed: int, settings: ApartmentSettings | None = None) -> ApartmentLayout:
    """The layout inside ``generate_apartment(style, seed, settings=settings)``."""
    settings = _resolve(style, settings)
    return _layout(settings, np.random.default_rng(_check_seed(seed)))


def generate_apartment(
    style: str,
    seed: int,
    target_triangles: int | None = None,
    settings: ApartmentSettings | None = None,
    name: str = "apartment",
) -> Scene:
    """Generate one furnished apartment (module docstring).

    Parameters
    ----------
    style : {"scan", "cad"}
    seed : int
        >= 0; the same seed gives bit-identical arrays.
    target_triangles : int or None
        Subdivide every surface uniformly until the mesh has about this many
        triangles (within a few percent); None uses ``settings.edge_length_m``.
    settings : ApartmentSettings or None
        None uses ``STYLE_PRESETS[style]``.
    name : str
        The scene's name.

    Returns
    -------
    Scene
        Meters, z up, floor at z = 0. ``stats`` holds style, seed, rooms, doors,
        furniture and clutter counts, footprint and free floor area (m^2), wall
        height and thickness (m), holes, cell size and triangles per kind.

    Raises
    ------
    ProcgenError
        Bad style, seed, target or settings.
    """
    settings = _resolve(style, settings)
    rng = np.random.default_rng(_check_seed(seed))
    integer = isinstance(target_triangles, (int, np.integer)) and not isinstance(target_triangles, bool)
    if target_triangles is not None and (not integer or target_triangles < 1):
        raise ProcgenError(f"target_triangles must be a positive int or None, got {target_triangles!r}")
    layout = _layout(settings, rng)
    plan = layout.plan
    origins, u, v, kind = layout_rectangles(layout)
    edge = settings.edge_length_m
    if target_triangles is not None:
        edge = edge_length_for(u, v, int(target_triangles))
        if edge is None:
            raise ProcgenError(
                f"target_triangles={target_triangles} is below the {2 * len(u)} "
                f"triangles of this apartment without subdivision"
            )
    holes = int(rng.poisson(settings.holes_per_m2 * plan.footprint_area))
    mesh = surface_mesh(
        origins,
        u,
        v,
        kind,
        edge,
        rng,
        holes,
        settings.hole_radius_m,
        settings.wall_noise_m,
        settings.floor_unevenness_m,
    )
    scene = Scene.from_arrays(mesh.vertices, mesh.faces, name=name)
    stats = {
        "generator": "scenekit.procgen",
        "generator_version": GENERATOR_VERSION,
        "style": style,
        "seed": int(seed),
        "rooms": len(plan.rooms),
        "room_kinds": [room.kind for room in plan.rooms],
        "doors": len(plan.doors),
        "openings": sum(not d.lintel for d in plan.doors),
        "furniture": sum(p.kind != "clutter" for p in layout.pieces),
        "clutter": sum(p.kind == "clutter" for p in layout.pieces),
        "footprint_m2": plan.footprint_area,
        "free_floor_m2": layout.free_area,
        "wall_height_m": plan.wall_height,
        "wall_thickness_m": plan.wall_thickness,
        "holes": holes,
        "edge_length_m": edge,
        "kind_counts": {k: int((mesh.face_kind == i).sum()) for i, k in enumerate(KINDS)},
    }
    return dataclasses.replace(scene, stats=stats)


def write_scene(scene: Scene, path: str | Path) -> Path:
    """Write ``scene`` as binary glTF (.glb), converting z-up to glTF's y-up.

    The rotation (x, y, z) -> (x, z, -y) maps +z to +y; ``load_scene(path)`` (up
    "auto") turns it back into the same z-up geometry. The file appears atomically
    (written aside, then renamed), so a crash never leaves a partial file.
    """
    path = Path(path)
    if path.suffix.lower() != ".glb":
        raise ProcgenError(f"{path}: write_scene writes .glb files only")
    import trimesh

    v = scene.vertices
    y_up = np.stack([v[:, 0], v[:, 2], -v[:, 1]], axis=1)
    data = trimesh.Trimesh(y_up, scene.faces, process=False).export(file_type="glb")
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f"{path.name}.{os.getpid()}.partial")  # one per writer process
    partial.write_bytes(data)
    os.replace(partial, path)
    return path


def generate_dataset(
    style: str,
    count: int,
    seed: int,
    out_dir: str | Path,
    progress: bool = True,
    target_triangles: int | None = None,
    settings: ApartmentSettings | None = None,
    scene_ids: Sequence[str] | None = None,
    reuse_existing: bool = False,
) -> list[Path]:
    """Write ``count`` apartments ``out_dir/apt_000.glb`` ... (scene i seeded by (seed, i)).

    ``out_dir/procgen.json`` records style, seed and recipe; a folder holding scenes
    of another recipe (or scenes without that record) is refused, never mixed.

    Parameters
    ----------
    style, seed, target_triangles, settings
        As :func:`generate_apartment`.
    count : int
        Scenes in the dataset, >= 1.
    out_dir : str or Path
        Created if missing.
    progress : bool
        Show a tqdm progress bar.
    scene_ids : sequence of str or None
        Write only these (ids from :func:`scene_id`); None writes all.
    reuse_existing : bool
        Keep files already there instead of writing them again.

    Returns
    -------
    list of Path
        The requested scenes' files, in index order.
    """
    from tqdm import tqdm

    settings = _resolve(style, settings)
    seed = _check_seed(seed)
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise ProcgenError(f"count must be a positive int, got {count!r}")
    all_ids = [scene_id(i) for i in range(count)]
    wanted = all_ids if scene_ids is None else list(scene_ids)
    unknown = sorted(set(wanted) - set(all_ids))
    if unknown:
        raise ProcgenError(
            f"scene ids {', '.join(unknown)} are not in a dataset of {count} scenes (apt_000..{all_ids[-1]})"
        )
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    _check_manifest(out_dir, style, seed, target_triangles, settings)
    paths = []
    for sid in tqdm(sorted(wanted), desc=f"procgen {style}", unit="scene", disable=not progress):
        path = out_dir / f"{sid}.glb"
        if not (reuse_existing and path.is_file()):
            index = all_ids.index(sid)
            scene = generate_apartment(style, procgen_scene_seed(seed, index), target_triangles, settings, name=sid)
            write_scene(scene, path)
        paths.append(path)
    return paths


def _check_manifest(out_dir: Path, style, seed, target_triangles, settings) -> None:
    record = {
        "generator_version": GENERATOR_VERSION,
        "style": style,
        "seed": seed,
        "target_triangles": None if target_triangles is None else int(target_triangles),
        "settings": dataclasses.asdict(settings),
    }
    record = json.loads(json.dumps(record))  # tuples -> lists, as read back
    manifest = out_dir / MANIFEST_NAME
    if manifest.is_file():
        try:
            existing = json.loads(manifest.read_text())
        except (OSError, ValueError) as exc:
            raise ProcgenError(f"{manifest}: unreadable ({exc}); delete the folder") from None
        if existing != record:
            changed = sorted(k for k in record if existing.get(k) != record[k])
            raise ProcgenError(
                f"{out_dir} holds scenes generated with another recipe "
                f"(differs in {', '.join(changed)}); use another folder or "
                f"delete it"
            )
        return
    if any(out_dir.glob("apt_*.glb")):
        raise ProcgenError(
            f"{out_dir} holds apt_*.glb scenes but no {MANIFEST_NAME}; use another folder or delete them"
        )
    manifest.write_text(json.dumps(record, indent=1, sort_keys=True) + "\n")


def _check_seed(seed, what: str = "seed") -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ProcgenError(f"{what} must be an int >= 0, got {seed!r}")
    return int(seed)


def _resolve(style, settings: ApartmentSettings | None) -> ApartmentSettings:
    check_style(style)
    if settings is None:
        return STYLE_PRESETS[style]
    if not isinstance(settings, ApartmentSettings):
        raise ProcgenError(f"settings must be an ApartmentSettings or None, got {type(settings).__name__}")
    return settings


def _layout(settings: ApartmentSettings, rng: np.random.Generator) -> ApartmentLayout:
    s = settings
    plan = plan_floor(
        rng,
        footprint_area=rng.uniform(*s.footprint_area_m2),
        max_aspect=s.max_aspect,
        max_room_area=s.max_room_area_m2,
        min_room_side=s.min_room_side_m,
        wall_thickness=rng.uniform(*s.wall_thickness_m),
        wall_height=rng.uniform(*s.wall_height_m),
        door_height=rng.uniform(*s.door_height_m),
        door_width=s.door_width_m,
        opening_probability=s.opening_probability,
        extra_door_probability=s.extra_door_probability,
    )
    pieces, free_area = furnish(plan, rng, s.furniture_per_m2, s.clutter_per_m2, s.passage_clearance_m)
    return ApartmentLayout(plan, tuple(pieces), free_area)
