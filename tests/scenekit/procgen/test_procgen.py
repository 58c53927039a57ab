"""Procedural apartments: determinism, styles, sizes, floors, doors, triangle targets, files."""

import json

import numpy as np
import pytest
from scipy import ndimage
from scipy.spatial import cKDTree

from scenekit.navmesh import build_navmesh
from scenekit.procgen import (
    STYLE_PRESETS,
    STYLES,
    ApartmentSettings,
    ProcgenError,
    apartment_settings,
    generate_apartment,
    generate_dataset,
    layout_apartment,
    write_scene,
)
from scenekit.procgen.apartment_mesh import layout_boxes
from scenekit.scene import load_scene
from scenekit.seeding import procgen_scene_seed

LOCOBOT_RADIUS = 0.18
LOCOBOT_HEIGHT = 0.8


@pytest.fixture(scope="module")
def apartments():
    """Three apartments of each style, generated once: {(style, seed): Scene}."""
    return {(style, seed): generate_apartment(style, seed) for style in STYLES for seed in range(3)}


def segments_hit(triangles, starts, ends):
    """(k,) bool: whether segment k crosses any triangle (Moller-Trumbore, both sides)."""
    e1 = triangles[:, 1] - triangles[:, 0]
    e2 = triangles[:, 2] - triangles[:, 0]
    hits = np.zeros(len(starts), dtype=bool)
    for k, (p0, p1) in enumerate(zip(starts, ends)):
        d = p1 - p0
        h = np.cross(d, e2)
        a = np.einsum("ij,ij->i", e1, h)
        ok = np.abs(a) > 1e-12
        f = 1.0 / np.where(ok, a, 1.0)
        s = p0 - triangles[:, 0]
        u = f * np.einsum("ij,ij->i", s, h)
        q = np.cross(s, e1)
        v = f * (q @ d)
        t = f * np.einsum("ij,ij->i", e2, q)
        hits[k] = np.any(ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t >= 0) & (t <= 1))
    return hits


def door_segments(door, half_length=0.6, lateral=0.2):
    """Segments through a door, perpendicular to its wall, at LoCoBot heights."""
    center = door.center
    along = np.array([1.0, 0.0]) if door.axis == 0 else np.array([0.0, 1.0])
    across = along[::-1]
    starts, ends = [], []
    for offset in np.linspace(-lateral, lateral, 5):
        for z in (0.05, 0.3, 0.55, LOCOBOT_HEIGHT):
            xy = center + offset * along
            starts.append([*(xy - half_length * across), z])
            ends.append([*(xy + half_length * across), z])
    return np.array(starts), np.array(ends)


@pytest.mark.parametrize("style", STYLES)
def test_same_seed_gives_bit_identical_arrays(style):
    a, b = generate_apartment(style, 11), generate_apartment(style, 11)
    assert a.vertices.tobytes() == b.vertices.tobytes()
    assert a.faces.tobytes() == b.faces.tobytes()
    assert a.stats == b.stats


@pytest.mark.parametrize("style", STYLES)
def test_different_seeds_give_different_apartments(apartments, style):
    a, b = apartments[(style, 0)], apartments[(style, 1)]
    assert a.triangle_count != b.triangle_count or not np.array_equal(a.vertices, b.vertices)
    assert not np.allclose(a.extent, b.extent)


def test_unknown_style_is_rejected_with_the_valid_styles():
    with pytest.raises(ProcgenError, match="valid styles: scan, cad") as info:
        generate_apartment("photoreal", 0)
    assert isinstance(info.value, ValueError)


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True])
def test_bad_seed_is_rejected(seed):
    with pytest.raises(ProcgenError, match="seed must be an int >= 0"):
        generate_apartment("cad", seed)


@pytest.mark.parametrize("target", [0, -5, 2.5])
def test_bad_target_triangles_is_rejected(target):
    with pytest.raises(ProcgenError, match="target_triangles"):
        generate_apartment("cad", 0, target_triangles=target)


def test_a_target_below_the_unsubdivided_mesh_is_rejected():
    with pytest.raises(ProcgenError, match="below the .* triangles"):
        generate_apartment("cad", 0, target_triangles=50)


def test_unknown_setting_lists_the_valid_fields():
    with pytest.raises(ProcgenError, match="furniture_per_m3.*valid: footprint_area_m2"):
        apartment_settings("scan", {"furniture_per_m3": 0.1})


@pytest.mark.parametrize(
    "field, value",
    [
        ("footprint_area_m2", (100.0, 50.0)),
        ("wall_height_m", 2.5),
        ("door_width_m", (0.3, 0.5)),
        ("furniture_per_m2", -0.1),
        ("edge_length_m", 0.0),
        ("floor_unevenness_m", 0.5),
    ],
)
def test_bad_setting_values_are_rejected(field, value):
    with pytest.raises(ProcgenError, match=f"ApartmentSettings.{field}"):
        ApartmentSettings(**{field: value})


def test_door_taller_than_the_walls_is_rejected():
    with pytest.raises(ProcgenError, match="door_height_m"):
        ApartmentSettings(wall_height_m=(2.3, 2.4), door_height_m=(2.2, 2.3))


def test_cad_has_more_furniture_per_square_meter_than_scan():
    def density(style):
        layouts = [layout_apartment(style, seed) for seed in range(6)]
        pieces = sum(sum(p.kind != "clutter" for p in lay.pieces) for lay in layouts)
        return pieces / sum(lay.free_area for lay in layouts)

    assert density("cad") > 2.5 * density("scan") > 0


def wall_deviation_deg(scene):
    """Per wall-like face: angle (degrees) between its normal and the nearest of +-x, +-y."""
    n = scene.face_normals()
    wall = np.abs(n[:, 2]) < 0.5
    horizontal = np.abs(n[wall, :2]).max(axis=1) / np.linalg.norm(n[wall], axis=1)
    return np.degrees(np.arccos(np.clip(horizontal, -1, 1)))


def test_scan_walls_are_noisy_and_cad_walls_planar(apartments):
    for seed in range(3):
        cad, scan = apartments[("cad", seed)], apartments[("scan", seed)]
        assert wall_deviation_deg(cad).max() < 1e-6
        assert np.median(wall_deviation_deg(scan)) > 1.0
        # walls still stand straight on average: noise is centimeters, not a tilt
        assert np.median(wall_deviation_deg(scan)) < 15.0


def away_from_furniture(xy, layout, margin=0.1):
    """(n,) bool: points farther than ``margin`` outside every piece's footprint."""
    keep = np.ones(len(xy), dtype=bool)
    for piece in layout.pieces:
        x0, y0, x1, y1 = piece.footprint
        keep &= ~(
            (xy[:, 0] > x0 - margin) & (xy[:, 0] < x1 + margin) & (xy[:, 1] > y0 - margin) & (xy[:, 1] < y1 + margin)
        )
    return keep


def test_scan_floors_are_gently_uneven_and_cad_floors_flat(apartments):
    for seed in range(3):
        for style, lo, hi in (("cad", 0.0, 0.0), ("scan", 0.001, 0.03)):
            v = apartments[(style, seed)].vertices
            low = (np.abs(v[:, 2]) < 0.05) & away_from_furniture(v[:, :2], layout_apartment(style, seed))
            assert low.sum() >= 4
            assert lo <= np.abs(v[low, 2]).max() <= hi + 1e-12


def projected_area(scene, up: bool, z_range):
    """Area (m^2) seen from above of near-horizontal faces facing up (or down), centroid
    in z_range."""
    tri = scene.triangles
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    z = tri[:, :, 2].mean(axis=1)
    nz = n[:, 2] / np.maximum(np.linalg.norm(n, axis=1), 1e-300)
    keep = ((nz > 0.9) if up else (nz < -0.9)) & (z > z_range[0]) & (z < z_range[1])
    return float(0.5 * np.abs(n[keep, 2]).sum())


def outer_area(plan):
    return (plan.width + plan.wall_thickness) * (plan.depth + plan.wall_thickness)


def test_scan_has_holes_in_the_ceiling_but_cad_does_not(apartments):
    deficits = []
    for seed in range(3):
        for style in STYLES:
            scene, plan = apartments[(style, seed)], layout_apartment(style, seed).plan
            top = plan.wall_height
            ceiling = projected_area(scene, up=False, z_range=(top - 0.1, top + 0.1))
            assert ceiling <= outer_area(plan) * (1 + 1e-9)
            if style == "cad":
                assert ceiling == pytest.approx(outer_area(plan), rel=1e-9)
            else:
                deficits.append(outer_area(plan) - ceiling)
    assert max(deficits) > 0.02  # at least one hole of radius >= 0.1 m


@pytest.mark.parametrize("style", STYLES)
def test_the_floor_has_no_holes(apartments, style):
    """Vertical segments through the room floors, away from furniture, all hit the floor."""
    rng = np.random.default_rng(0)
    for seed in range(2):
        scene, layout = apartments[(style, seed)], layout_apartment(style, seed)
        tri = scene.triangles
        floor = tri[(np.abs(tri[:, :, 2]) < 0.05).all(axis=1)]
        points = []
        for room in layout.plan.rooms:
            x0, y0, x1, y1 = room.interior
            points.append(rng.uniform([x0, y0], [x1, y1], size=(40, 2)))
        points = np.concatenate(points)
        points = points[away_from_furniture(points, layout)]
        starts = np.column_stack([points, np.full(len(points), 0.04)])
        ends = np.column_stack([points, np.full(len(points), -0.04)])
        assert len(points) > 50
        assert segments_hit(floor, starts, ends).all()


@pytest.mark.parametrize("style", STYLES)
def test_free_floor_area_lies_in_the_style_range(style):
    low, high = STYLE_PRESETS[style].footprint_area_m2
    for seed in range(8):
        lay = layout_apartment(style, seed)
        assert low <= lay.plan.footprint_area <= high
        assert 30.0 <= lay.free_area <= 200.0
        assert lay.free_area < lay.plan.interior_area < lay.plan.footprint_area


def test_scan_homes_are_larger_than_cad_homes():
    def mean_area(style):
        return np.mean([layout_apartment(style, seed).free_area for seed in range(8)])

    assert mean_area("scan") > 1.5 * mean_area("cad")


@pytest.mark.parametrize("style", STYLES)
def test_floor_is_at_zero_and_faces_up(apartments, style):
    for seed in range(3):
        scene = apartments[(style, seed)]
        assert abs(scene.bounds[0, 2]) < 0.03
        n = scene.face_normals()
        tri = scene.triangles
        z = tri[:, :, 2].mean(axis=1)
        low = (np.abs(tri[:, :, 2]) < 0.03).all(axis=1)
        low &= away_from_furniture(tri.mean(axis=1)[:, :2], layout_apartment(style, seed))
        assert low.sum() > 0
        assert (n[low, 2] > 0.99).all()  # the floor faces up
        # nothing low faces down (a floor seen from below would break the navmesh)
        structure = away_from_furniture(tri.mean(axis=1)[:, :2], layout_apartment(style, seed))
        assert not ((n[:, 2] < -0.5) & (z < 0.3) & structure).any()


@pytest.mark.parametrize("style", STYLES)
def test_walls_are_thick_and_of_room_height(apartments, style):
    for seed in range(3):
        stats = apartments[(style, seed)].stats
        assert 0.1 <= stats["wall_thickness_m"] <= 0.2
        assert 2.4 <= stats["wall_height_m"] <= 2.8
        tolerance = 0.1 if style == "scan" else 1e-9  # scan: centimeter vertex noise
        assert apartments[(style, seed)].bounds[1, 2] == pytest.approx(stats["wall_height_m"], abs=tolerance)


@pytest.mark.parametrize("style", STYLES)
def test_doors_connect_all_rooms(style):
    for seed in range(5):
        plan = layout_apartment(style, seed).plan
        reached, frontier = {0}, [0]
        while frontier:
            room = frontier.pop()
            for door in plan.doors:
                if room in door.rooms:
                    other = door.rooms[1] if door.rooms[0] == room else door.rooms[0]
                    if other not in reached:
                        reached.add(other)
                        frontier.append(other)
        assert reached == set(range(len(plan.rooms)))
        assert all(door.width >= 0.8 - 1e-9 for door in plan.doors)


@pytest.mark.parametrize("style", STYLES)
def test_every_door_gap_is_free_at_agent_height(apartments, style):
    for seed in range(3):
        scene = apartments[(style, seed)]
        plan = layout_apartment(style, seed).plan
        tri = scene.triangles
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        for door in plan.doors:
            starts, ends = door_segments(door)
            box_lo, box_hi = np.minimum(starts, ends).min(0), np.maximum(starts, ends).max(0)
            near = ((hi >= box_lo - 0.05) & (lo <= box_hi + 0.05)).all(axis=1)
            assert not segments_hit(tri[near], starts, ends).any(), (seed, door)
            # the check can fail: the same segments just beside the gap hit the door jambs
            along = np.array([1.0, 0.0, 0.0]) if door.axis == 0 else np.array([0.0, 1.0, 0.0])
            middle = starts[len(starts) // 2], ends[len(ends) // 2]
            for shift in (door.width / 2 + 0.05, -door.width / 2 - 0.05):
                assert segments_hit(tri, [middle[0] + shift * along], [middle[1] + shift * along])


@pytest.mark.parametrize("style", STYLES)
def test_the_free_floor_is_one_region_for_the_locobot(style):
    """Occupancy check: floor minus walls and furniture, eroded by the LoCoBot radius."""
    cell = 0.05
    for seed in range(3):
        layout = layout_apartment(style, seed)
        plan = layout.plan
        boxes, _, _ = layout_boxes(layout)
        low = boxes[:, 0, 2] < LOCOBOT_HEIGHT  # lintels and wall cabinets do not block
        nx, ny = int(np.ceil(plan.width / cell)) + 1, int(np.ceil(plan.depth / cell)) + 1
        blocked = np.ones((ny, nx), dtype=bool)
        for room in plan.rooms:
            blocked[_cells(room.interior, cell)] = False
        for door in plan.doors:  # the gap through the wall
            half = plan.wall_thickness / 2
            rect = (
                (door.a0, door.c - half, door.a1, door.c + half)
                if door.axis == 0
                else (door.c - half, door.a0, door.c + half, door.a1)
            )
            blocked[_cells(rect, cell, grow=True)] = False
        for box in boxes[low]:
            blocked[_cells((box[0, 0], box[0, 1], box[1, 0], box[1, 1]), cell, grow=True)] = True
        passable = ndimage.distance_transform_edt(~blocked) * cell > LOCOBOT_RADIUS
        labels, count = ndimage.label(passable)
        sizes = np.bincount(labels.ravel())[1:]
        main = 1 + int(np.argmax(sizes))
        assert sizes.max() > 0.95 * passable.sum()
        for room in plan.rooms:  # every room holds part of the one region
            assert (labels[_cells(room.interior, cell)] == main).any(), (seed, room)


def _cells(rect, cell, grow=False):
    x0, y0, x1, y1 = rect
    if grow:
        return (
            slice(int(np.floor(y0 / cell)), int(np.ceil(y1 / cell))),
            slice(int(np.floor(x0 / cell)), int(np.ceil(x1 / cell))),
        )
    return (
        slice(int(np.ceil(y0 / cell)), int(np.floor(y1 / cell))),
        slice(int(np.ceil(x0 / cell)), int(np.floor(x1 / cell))),
    )


@pytest.mark.parametrize("style, seed", [("scan", 2), ("cad", 0)])
def test_the_navmesh_has_one_dominant_island_reaching_every_room(style, seed):
    scene, layout = generate_apartment(style, seed), layout_apartment(style, seed)
    navmesh = build_navmesh(scene)  # LoCoBot: radius 0.18 m, height 0.8 m
    main = navmesh.islands[0]
    assert main.area_m2 > 0.85 * navmesh.navigable_area  # the rest: tops of beds, sofas
    assert main.area_m2 > 0.5 * layout.free_area
    for room in layout.plan.rooms:  # all rooms joined through their doors
        x0, y0, x1, y1 = room.interior
        xs, ys = np.meshgrid(np.arange(x0, x1, 0.1), np.arange(y0, y1, 0.1))
        points = np.column_stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)])
        assert (navmesh.island_of(points) == 0).any(), room


@pytest.mark.parametrize("style, target", [("scan", 40_000), ("cad", 120_000), ("scan", 200_000)])
def test_target_triangles_is_reached_within_ten_percent(style, target):
    scene = generate_apartment(style, 5, target_triangles=target)
    assert abs(scene.triangle_count - target) <= 0.1 * target


def test_write_scene_roundtrips_through_load_scene(tmp_path):
    scene = generate_apartment("scan", 2, name="apt_007")
    path = write_scene(scene, tmp_path / "apt_007.glb")
    loaded = load_scene(path)
    assert loaded.up_axis == "y"  # a glTF file, y up as the format says
    assert loaded.name == "apt_007"
    assert loaded.triangle_count == scene.triangle_count
    np.testing.assert_allclose(loaded.bounds, scene.bounds, atol=1e-5)
    centroids = scene.triangles.mean(axis=1)
    distance, index = cKDTree(centroids).query(loaded.triangles.mean(axis=1))
    assert distance.max() < 1e-5
    np.testing.assert_allclose(loaded.face_normals(), scene.face_normals()[index], atol=1e-3)


def test_write_scene_rejects_other_formats(tmp_path):
    with pytest.raises(ProcgenError, match=".glb files only"):
        write_scene(generate_apartment("cad", 0), tmp_path / "apt.obj")


def test_scene_seed_is_deterministic_and_distinct():
    seeds = [procgen_scene_seed(3, i) for i in range(50)]
    assert seeds == [procgen_scene_seed(3, i) for i in range(50)]
    assert len(set(seeds)) == 50
    assert procgen_scene_seed(4, 0) != procgen_scene_seed(3, 0)
    # the recipe datasets were generated with: the first 64-bit word of SeedSequence([seed, index])
    assert procgen_scene_seed(9, 1) == int(np.random.SeedSequence([9, 1]).generate_state(1, dtype=np.uint64)[0])


def test_generate_dataset_writes_seeded_scenes_and_refuses_other_recipes(tmp_path):
    paths = generate_dataset("cad", 2, 9, tmp_path, progress=False)
    assert [p.name for p in paths] == ["apt_000.glb", "apt_001.glb"]
    expected = generate_apartment("cad", procgen_scene_seed(9, 1))
    loaded = load_scene(paths[1])
    assert loaded.triangle_count == expected.triangle_count
    np.testing.assert_allclose(loaded.bounds, expected.bounds, atol=1e-5)
    manifest = json.loads((tmp_path / "procgen.json").read_text())
    assert manifest["style"] == "cad" and manifest["seed"] == 9
    with pytest.raises(ProcgenError, match="another recipe .*seed"):
        generate_dataset("cad", 2, 10, tmp_path, progress=False)
    with pytest.raises(ProcgenError, match="apt_005 are not in a dataset of 2"):
        generate_dataset("cad", 2, 9, tmp_path, progress=False, scene_ids=["apt_005"])


def test_generate_dataset_refuses_a_folder_of_unknown_scenes(tmp_path):
    (tmp_path / "apt_000.glb").write_bytes(b"not mine")
    with pytest.raises(ProcgenError, match="no procgen.json"):
        generate_dataset("cad", 1, 0, tmp_path, progress=False)
