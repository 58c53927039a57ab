"""Navmesh build stages on tiny hand-built scenes, queries, files, and the real meshes."""

from __future__ import annotations

import json
import re
import warnings

import numpy as np
import pytest

from scenekit import load_scene
from scenekit.navmesh import Island, NavMesh, NavMeshError, NavMeshSettings, build_navmesh
from scenekit.navmesh.heightfield import (
    drop_small_islands,
    erode_walkable,
    filter_walkable_spans,
    label_islands,
    link_neighbors,
    rasterize_triangles,
)
from scenekit.scene import SceneWarning
from tests.meshes import box, closed_room, quad, scene_of, two_storey

SETTINGS = NavMeshSettings()
CS = SETTINGS.cell_size


# ---------------------------------------------------------------- geometry


def ramp(length, width, rise, x0=0.0):
    """A plane rising ``rise`` m over ``length`` m along x, facing up."""
    v = np.array([[x0, 0, 0], [x0 + length, 0, rise], [x0 + length, width, rise], [x0, width, 0]], dtype=np.float64)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def heightfield(sc, settings=SETTINGS):
    """Stage 1 on a grid with its corner at (0, 0) covering 0..10 m."""
    tri = sc.vertices[sc.faces]
    return rasterize_triangles(
        tri, 0.0, 0.0, 200, 200, settings.cell_size, settings.cell_height, settings.max_slope_deg, settings.max_climb
    )


def spans_and_links(sc, settings=SETTINGS):
    spans = filter_walkable_spans(heightfield(sc, settings), settings.agent_height, settings.cell_height)
    links = link_neighbors(spans, 200, 200, settings.max_climb, settings.agent_height, settings.cell_height)
    return spans, links


# ------------------------------------------------------------------ settings
def test_settings_defaults_are_the_papers_locobot_and_habitats_grid():
    s = NavMeshSettings()
    assert (s.cell_size, s.cell_height, s.agent_radius, s.agent_height) == (0.05, 0.05, 0.18, 0.8)
    assert (s.max_climb, s.max_slope_deg, s.min_island_area) == (0.2, 45.0, 1.0)


@pytest.mark.parametrize(
    "field,value",
    [
        ("cell_size", 0.0),
        ("agent_radius", -0.1),
        ("max_slope_deg", 95.0),
        ("agent_height", float("nan")),
        ("max_climb", "0.2"),
    ],
)
def test_bad_settings_raise_naming_the_field(field, value):
    with pytest.raises(NavMeshError, match=field):
        NavMeshSettings(**{field: value})


def test_settings_from_dict_roundtrip_and_unknown_keys_fail_listing_valid_ones():
    s = NavMeshSettings(agent_radius=0.1, cell_size=0.1)
    assert NavMeshSettings.from_dict(s.to_dict()) == s
    with pytest.raises(
        NavMeshError,
        match=r"NavMeshSettings: unknown key\(s\) \['agent_radus'\]; "
        r"valid keys: \['cell_size'",
    ):
        NavMeshSettings.from_dict({"agent_radus": 0.1})


# -------------------------------------------------------------------- stages
def test_rasterize_floor_quad_gives_one_walkable_span_per_covered_column():
    hf = heightfield(scene_of(quad(1.0, 1.0, 3.0, 2.0, z=0.5)))
    assert len(hf.column) == 40 * 20  # exactly the columns inside, none on the border
    i, j = hf.column % 200, hf.column // 200
    assert (i.min(), i.max(), j.min(), j.max()) == (20, 59, 20, 39)
    assert hf.walkable.all() and np.allclose(hf.top_z, 0.5)


def test_rasterize_wall_on_a_grid_line_blocks_only_the_column_behind_it():
    # wall face at x = 2 facing -x (toward the free floor); the wall box is x in [2, 2.1]
    hf = heightfield(scene_of(quad(0, 0, 4, 4), box((2.0, 0, 0), (2.1, 4, 2.0))))
    tall = hf.column[(hf.top_z > 1.0)] % 200
    assert set(np.unique(tall)) == {40, 41}  # columns [2.0, 2.05) and [2.05, 2.1)
    assert np.allclose(hf.top_z[hf.top_z > 1.0], 2.0)  # one solid span up to the wall's top
    assert len(hf.column) == 80 * 80  # so no floor-level span is left under the wall
    free = hf.column[hf.walkable & (hf.top_z < 0.1)] % 200
    assert 39 in free and 40 not in free and 42 in free


@pytest.mark.parametrize("degrees,walkable", [(30.0, True), (44.0, True), (50.0, False)])
def test_ramps_are_walkable_up_to_max_slope(degrees, walkable):
    hf = heightfield(scene_of(ramp(2.0, 2.0, 2.0 * np.tan(np.radians(degrees)))))
    assert len(hf.column) > 0
    assert hf.walkable.all() == walkable and hf.walkable.any() == walkable


def test_downward_facing_floor_is_not_walkable_and_build_names_the_scene():
    sc = scene_of(quad(0, 0, 4, 4, up=False), name="upside_down")
    assert not heightfield(sc).walkable.any()
    with pytest.raises(NavMeshError, match="upside_down.*no walkable floor"):
        build_navmesh(sc)


def test_floor_inside_a_closed_box_resting_on_it_is_covered():
    hf = heightfield(scene_of(quad(0, 0, 4, 4), box((1, 1, 0), (3, 3, 2.0))))
    inside = (hf.column % 200 == 40) & (hf.column // 200 == 40)
    assert hf.walkable[inside].tolist() == [False, True]  # floor covered by the box, box top walkable


@pytest.mark.parametrize("ceiling,walkable", [(0.6, False), (0.75, False), (0.8, True), (1.0, True)])
def test_walkable_spans_need_agent_height_of_headroom(ceiling, walkable):
    sc = scene_of(quad(0, 0, 4, 4), quad(0, 0, 4, 4, z=ceiling, up=False))
    spans = filter_walkable_spans(heightfield(sc), SETTINGS.agent_height, SETTINGS.cell_height)
    assert (len(spans.column) == 80 * 80) == walkable and (len(spans.column) == 0) != walkable


@pytest.mark.parametrize("step,linked", [(0.1, True), (0.2, True), (0.25, False), (0.4, False)])
def test_neighbor_links_allow_steps_up_to_max_climb(step, linked):
    spans, links = spans_and_links(scene_of(quad(0, 0, 4, 4), box((2.0, 0, 0), (4, 4, step))))
    i = spans.column % 200
    low = np.flatnonzero((i == 39) & (spans.z < 0.01))  # last floor column before the step
    assert len(low) == 80
    across = links[low, 0]
    assert (across >= 0).all() if linked else (across < 0).all()
    if linked:
        assert np.allclose(spans.z[across], step)


def test_neighbor_links_need_shared_headroom():
    # a 0.5 m high slab over half the floor: the floor under it has no headroom, so no links into it
    spans, links = spans_and_links(scene_of(quad(0, 0, 4, 4), box((2.0, 0, 0.5), (4, 4, 0.6))))
    floor = spans.z < 0.01
    assert (spans.column[floor] % 200).max() == 39
    assert (links[floor & (spans.column % 200 == 39), 0] < 0).all()


def test_erosion_shrinks_the_floor_by_the_agent_radius():
    spans, links = spans_and_links(scene_of(quad(0, 0, 4, 4)))
    keep = erode_walkable(spans.column, links, 200, CS, SETTINGS.agent_radius)
    i, j = spans.column[keep] % 200, spans.column[keep] // 200
    # Recast's rule: every point of a kept cell is >= radius from the edge -> ceil(0.18/0.05) = 4 cells go
    assert (i.min(), i.max(), j.min(), j.max()) == (4, 75, 4, 75)
    assert keep.sum() == 72 * 72
    assert erode_walkable(spans.column, links, 200, CS, 0.0).all()


def test_erosion_rounds_outer_corners_like_a_disc():
    spans, links = spans_and_links(scene_of(quad(0, 0, 4, 4)))
    r = 0.5
    keep = erode_walkable(spans.column, links, 200, CS, r)
    kept = set(zip(spans.column[keep] % 200, spans.column[keep] // 200))
    assert (10, 40) in kept and (9, 40) not in kept  # straight edge: 10 cells
    assert (10, 10) in kept  # corner cell's nearest boundary cell is at distance 10*sqrt2 > r


def test_islands_are_components_and_small_ones_are_dropped_largest_first():
    sc = scene_of(quad(0, 0, 2, 2), quad(3, 0, 8, 5), quad(9, 9, 9.9, 9.9))
    spans, links = spans_and_links(sc)
    keep = erode_walkable(spans.column, links, 200, CS, 0.1)
    labels = label_islands(links, keep)
    assert len(np.unique(labels[labels >= 0])) == 3
    kept = drop_small_islands(labels, CS**2, 1.0)
    sizes = np.bincount(kept[kept >= 0])
    assert len(sizes) == 2 and sizes[0] > sizes[1]  # 0.9 m floor (0.49 m^2 eroded) dropped, ids by area
    assert (kept[labels < 0] == -1).all()


def test_two_floors_stacked_are_both_kept_as_separate_islands_and_layers():
    mesh = build_navmesh(scene_of(quad(0, 0, 4, 4), box((0, 0, 2.9), (4, 4, 3.0)), name="stacked"))
    assert len(mesh.islands) == 2
    assert sorted(round(isl.z_mean, 3) for isl in mesh.islands) == [0.0, 3.0]
    grids = mesh.layer_grids()
    assert grids.height.shape == (2,) + mesh.shape and grids.height.dtype == np.float32
    assert grids.island.dtype == np.int32
    both = np.isfinite(grids.height).all(axis=0)
    assert both.sum() == 72 * 72
    assert np.allclose(grids.height[0][both], 0.0) and np.allclose(grids.height[1][both], 3.0)
    assert mesh.island_of([2, 2, 0]) != mesh.island_of([2, 2, 3.0])


@pytest.mark.parametrize("slab", [0.10, 0.05, 0.02])
def test_upper_floor_on_a_thin_slab_keeps_its_area(slab):
    """A floor a few cm above the ceiling below is found from its surface and headroom, whatever lies below."""
    mesh = build_navmesh(scene_of(*two_storey(6.0, 4.0, slab, height=2.43), name="house"))
    eroded = (6.0 - 2 * 0.2) * (4.0 - 2 * 0.2)  # ceil(0.18 / 0.05) = 4 cells go at each wall
    by_level = sorted((round(isl.z_mean, 3), isl.area_m2) for isl in mesh.islands)
    assert [z for z, _ in by_level] == [0.0, round(2.43 + slab, 3)]
    for _, area in by_level:
        assert area == pytest.approx(eroded, rel=0.03)
    assert mesh.is_navigable([3.0, 2.0, 2.43 + slab]) and mesh.is_navigable([3.0, 2.0, 0.0])


def test_stairs_join_two_levels_into_one_island_with_the_floor_under_the_landing():
    steps = [box((1.0 + 0.3 * k, 0, 0), (1.3 + 0.3 * k, 1.5, 0.15 * (k + 1))) for k in range(10)]
    landing = box((4.0, 0, 1.4), (7.0, 4.0, 1.5))
    mesh = build_navmesh(scene_of(quad(0, 0, 8, 6), landing, *steps, name="stairs"))
    top, below = [6.0, 2.0, 1.5], [6.0, 2.0, 0.0]
    assert mesh.is_navigable(top) and mesh.is_navigable(below)
    assert mesh.island_of(top) == mesh.island_of(below) == 0
    assert mesh.stats["layers"] == 2
    assert np.isfinite(mesh.geodesic_distance(below, top))


# ------------------------------------------------------------------- queries
@pytest.fixture(scope="module")
def room():
    """A 6 x 4 m room with a 1 x 1 m box and a separate 2 x 2 m platform floor."""
    return build_navmesh(scene_of(quad(0, 0, 6, 4), box((2, 1, 0), (3, 2, 1.0)), quad(7, 0, 9, 2, z=0.5), name="room"))


def test_is_navigable_expects_points_on_the_floor(room):
    assert room.is_navigable([1.0, 1.0, 0.0]) and room.is_navigable([1.0, 1.0, 0.2])
    assert not room.is_navigable([1.0, 1.0, 0.4])  # agent-center height is not on the floor
    assert not room.is_navigable([0.1, 1.0, 0.0])  # within the agent radius of the edge
    assert not room.is_navigable([2.5, 1.5, 0.0])  # inside the box
    got = room.is_navigable(np.array([[1, 1, 0], [2.5, 1.5, 0], [8, 1, 0.5], [50, 50, 0]]))
    assert got.dtype == bool and got.tolist() == [True, False, True, False]


def test_island_of_and_islands_table(room):
    assert room.island_of([1, 1, 0]) == 0 and room.island_of([8, 1, 0.5]) == 1
    assert room.island_of([2.5, 1.5, 0]) == -1
    assert room.island_of(np.array([[1, 1, 0], [8, 1, 0.5]])).tolist() == [0, 1]
    big, small = room.islands
    assert isinstance(big, Island) and big.id == 0 and small.id == 1
    assert small.area_m2 == pytest.approx(1.6**2) and small.cell_count == 32 * 32
    assert small.radius_m == pytest.approx(np.hypot(0.775, 0.775), abs=1e-6)
    assert small.z_mean == pytest.approx(0.5)
    assert room.navigable_area == pytest.approx(sum(i.area_m2 for i in room.islands))
    for key in ("cells", "islands", "area", "build_seconds", "triangles"):
        assert key in room.stats


def test_snap_keeps_navigable_points_and_moves_others_to_the_nearest_cell(room):
    assert np.allclose(room.snap([1.0, 1.0, 0.1]), [1.0, 1.0, 0.0])
    snapped = room.snap([0.0, 2.0, 0.0])
    assert snapped[0] == pytest.approx(0.2, abs=1e-6) and snapped[1] == pytest.approx(2.0)
    assert room.is_navigable(snapped)
    many = room.snap(np.array([[2.5, 1.5, 0.0], [1.0, 3.95, 0.0]]))
    assert many.shape == (2, 3) and room.is_navigable(many).all()
    with pytest.raises(NavMeshError, match="no navigable point within 2 m"):
        room.snap([30.0, 30.0, 0.0])


def test_sample_navigable_is_deterministic_uniform_and_respects_the_island(room):
    a = [room.sample_navigable(np.random.default_rng(7)) for _ in range(3)]
    b = [room.sample_navigable(np.random.default_rng(7)) for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    rng = np.random.default_rng(1)
    pts = np.array([room.sample_navigable(rng, island=1) for _ in range(400)])
    assert pts.dtype == np.float64 and room.is_navigable(pts).all()
    assert (room.island_of(pts) == 1).all()
    assert np.allclose(pts[:, :2].mean(axis=0), [8.0, 1.0], atol=0.1)
    with pytest.raises(NavMeshError, match="island must be an int in 0..1"):
        room.sample_navigable(rng, island=5)


def test_world_to_cell_and_cell_to_world_roundtrip(room):
    p = np.array([[1.23, 2.34, 0.0], [4.0, 1.0, 0.0]])
    ij = room.world_to_cell(p)
    assert ij.dtype == np.int64 and ij.shape == (2, 2)
    centers = room.cell_to_world(ij)
    assert np.all(np.abs(centers - p[:, :2]) <= CS / 2 + 1e-9)
    layered = room.cell_to_world(ij, layer=np.zeros(2, dtype=int))
    assert layered.shape == (2, 3) and np.allclose(layered[:, 2], 0.0)
    missing = room.cell_to_world(np.array([[0, 0], [-5, 3]]), layer=np.array([0, 0]))
    assert np.isnan(missing[:, 2]).all()  # outside the navmesh / outside the grid
    grids = room.layer_grids()
    assert np.allclose(grids.origin, room.origin) and grids.cell_size == CS


def test_bad_query_points_raise(room):
    with pytest.raises(NavMeshError, match=r"shape \(3,\) or \(n, 3\)"):
        room.is_navigable([1.0, 2.0])
    with pytest.raises(NavMeshError, match="finite"):
        room.is_navigable([np.nan, 1.0, 0.0])


@pytest.mark.parametrize(
    "call, message",
    [
        (lambda r: build_navmesh(None), r"build_navmesh: scene must be a scenekit.Scene .*got NoneType"),
        (lambda r: build_navmesh("apt.glb"), r"scene must be a scenekit.Scene \(from load_scene\(path\).*got str"),
        (lambda r: build_navmesh(scene_of(quad(0, 0, 4, 4)), {"cell_size": 0.1}), r"got dict; .*from_dict"),
        (lambda r: r.is_navigable(None), r"locate: points must be numbers \(meters\), got NoneType"),
        (lambda r: r.is_navigable(["a", "b", "c"]), r"locate: points must be numbers"),
        (lambda r: r.geodesic_distance(None, [1, 1, 0]), r"geodesic_distance: points must be numbers"),
        (lambda r: r.distance_field("x"), r"distance_field: points must be numbers"),
        (lambda r: r.snap([1, 1, 0], radius=-1.0), r"snap: radius must be a positive number of meters, got -1.0"),
        (lambda r: r.snap([9, 9, 0], radius=None), r"snap: radius must be a positive number of meters, got None"),
        (lambda r: r.cell_to_world([[1.5, 2.5]]), r"cell_to_world: cells must be integers, got \[\[1.5, 2.5\]\]"),
        (lambda r: r.cell_to_world(None), r"cell_to_world: cells must be numbers \(integer indices\)"),
        (lambda r: r.world_to_cell(None), r"world_to_cell: points must be numbers"),
        (lambda r: r.world_to_cell([1.0]), r"world_to_cell: points must be finite with shape \(2,\)"),
        (lambda r: r.save(None), r"NavMesh.save: path must be a non-empty str or pathlib.Path, got None"),
        (lambda r: NavMesh.load(None), r"NavMesh.load: path must be a non-empty str or pathlib.Path, got None"),
        (
            lambda r: NavMesh((0, 0), (4, 4), [], [], [], np.zeros((0, 4)), [], SETTINGS, "void", "", {}),
            r"navmesh of 'void' has no navigable cells",
        ),
    ],
    ids=[
        *("scene-none", "scene-path", "settings-dict", "points-none", "points-str", "geodesic-none", "field-str"),
        *("radius-negative", "radius-none", "cells-float", "cells-none", "world-none", "world-shape", "save-none"),
        *("load-none", "empty-navmesh"),
    ],
)
def test_bad_python_arguments_raise_navmesh_errors_naming_the_call(room, call, message):
    with pytest.raises(NavMeshError, match=message):
        call(room)


def test_a_small_scan_room_is_refused_in_user_terms():
    """A 1.3 x 1.1 m closet without ceiling: the message says what is too small, by how much, and what to change."""
    closet = scene_of(*closed_room(1.3, 1.1, height=1.8, ceiling=False), name="closet")
    with pytest.raises(NavMeshError) as caught:
        build_navmesh(closet)
    message = str(caught.value)
    assert message.startswith("scene 'closet': no walkable floor: the largest connected walkable area is 0.")
    assert re.search(r"is (0\.\d\d) m\^2 \(with the agent kept 0.18 m from walls\), smaller than the 1 m\^2", message)
    largest = float(re.search(r"is (0\.\d\d) m\^2", message).group(1))
    assert largest == pytest.approx((1.3 - 0.4) * (1.1 - 0.4), abs=0.02)
    assert message.index("largest") < message.index("min_island_area")  # user terms first, the setting last
    kept = build_navmesh(closet, NavMeshSettings(min_island_area=0.5 * largest))
    assert kept.navigable_area == pytest.approx(largest)


def test_a_floor_too_narrow_for_the_agent_says_so():
    with pytest.raises(
        NavMeshError, match=r"'ledge': no walkable floor: the floor is too narrow for the agent: .*0.18 m"
    ):
        build_navmesh(scene_of(quad(0, 0, 0.3, 5), name="ledge"))


# --------------------------------------------------------------------- files
def test_save_load_roundtrip(room, tmp_path):
    npz, meta = room.save(tmp_path / "sub" / "room.navmesh")
    assert npz.name == "room.navmesh.npz" and meta.name == "room.navmesh.json"
    assert json.loads(meta.read_text())["source_hash"] == room.source_hash
    for given in (tmp_path / "sub" / "room", tmp_path / "sub" / "room.navmesh"):
        back = NavMesh.load(given)
        assert back.settings == room.settings and back.scene_name == "room"
        assert np.array_equal(back.layer_grids().island, room.layer_grids().island)
        assert np.array_equal(back.links, room.links)
        assert back.islands == room.islands
    p, q = np.array([1.0, 1.0, 0.0]), np.array([5.0, 3.0, 0.0])
    assert back.geodesic_distance(p, q) == pytest.approx(room.geodesic_distance(p, q))


def test_queries_after_load_are_bit_for_bit_the_same(room, tmp_path):
    room.save(tmp_path / "room")
    back = NavMesh.load(tmp_path / "room")
    rng = np.random.default_rng(9)
    for _ in range(3):
        p, q = room.sample_navigable(rng, 0), room.sample_navigable(rng, 0)
        assert np.array_equal(back.shortest_path(p, q), room.shortest_path(p, q))
        assert back.geodesic_distance(p, q) == room.geodesic_distance(p, q)
        assert np.array_equal(back.distance_field(q).values, room.distance_field(q).values)


def test_load_detects_a_stale_navmesh(room, tmp_path):
    room.save(tmp_path / "room")
    other = scene_of(quad(0, 0, 3, 3), name="room")
    with pytest.raises(
        NavMeshError, match=f"is stale: built from {room.source_hash} but source is {other.source_hash}"
    ):
        NavMesh.load(tmp_path / "room", scene=other)
    with pytest.raises(NavMeshError, match="is stale"):
        NavMesh.load(tmp_path / "room", scene="0" * 64)
    assert NavMesh.load(tmp_path / "room", scene=room.source_hash).scene_name == "room"


def test_load_of_missing_or_corrupt_files_names_the_file(room, tmp_path):
    with pytest.raises(NavMeshError, match="nothing.navmesh.json: no such navmesh file"):
        NavMesh.load(tmp_path / "nothing")
    npz, meta = room.save(tmp_path / "room")
    npz.write_bytes(b"not a zip")
    with pytest.raises(NavMeshError, match="room.navmesh.npz: corrupt"):
        NavMesh.load(tmp_path / "room")
    meta.write_text("{broken")
    with pytest.raises(NavMeshError, match="room.navmesh.json: corrupt"):
        NavMesh.load(tmp_path / "room")


# ---------------------------------------------------------------- real meshes
#: Coarser cells for the big game levels keep this file fast; rooms use the defaults.
REAL = {
    "simple_room.glb": NavMeshSettings(),
    "stage_floor1.glb": NavMeshSettings(),
    "van-gogh-room.mesh.ply": NavMeshSettings(),
    "dungeon.obj": NavMeshSettings(cell_size=0.1),
    "nav_test.obj": NavMeshSettings(cell_size=0.15),
    "undulating.obj": NavMeshSettings(cell_size=0.2),
}

FLAT = ("simple_room.glb",)


@pytest.fixture(scope="module")
def real_meshes(shared_scenes):
    found = sorted(p.name for p in shared_scenes.iterdir() if p.suffix != ".md")
    assert found == sorted(REAL)
    with warnings.catch_warnings():  # van-gogh-room's up axis is a close call (tests/scenekit/test_scene.py)
        warnings.simplefilter("ignore", SceneWarning)
        return {name: build_navmesh(load_scene(shared_scenes / name), settings) for name, settings in REAL.items()}


@pytest.mark.parametrize("name", sorted(REAL))
def test_real_meshes_build_and_answer_path_queries(real_meshes, name):
    mesh = real_meshes[name]
    assert mesh.navigable_area > 1.0 and mesh.islands[0].id == 0
    rng = np.random.default_rng(3)
    for _ in range(3):
        a, b = mesh.sample_navigable(rng, 0), mesh.sample_navigable(rng, 0)
        d = mesh.geodesic_distance(a, b)
        assert np.isfinite(d) and d >= np.linalg.norm(a - b) - 1e-6
        path = mesh.shortest_path(a, b)
        assert np.allclose(path[0], a) and np.allclose(path[-1], b)
        chord = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
        assert chord <= d + 1e-6  # the geodesic follows the floor's ups and downs
        if name in FLAT:
            assert d == pytest.approx(chord, rel=1e-3)


def test_simple_room_has_tens_of_square_meters(real_meshes):
    mesh = real_meshes["simple_room.glb"]
    assert 60.0 < mesh.islands[0].area_m2 < 10.5 * 10.9 - 5.0
    assert abs(mesh.islands[0].z_mean) < 0.3


def test_van_gogh_room_keeps_a_few_square_meters_around_the_furniture(real_meshes):
    mesh = real_meshes["van-gogh-room.mesh.ply"]
    assert 2.0 < mesh.islands[0].area_m2 < 0.6 * 6.8 * 3.5


def test_stage_floor_is_the_eroded_square(real_meshes):
    mesh = real_meshes["stage_floor1.glb"]
    assert len(mesh.islands) == 1 and mesh.navigable_area == pytest.approx((20 - 0.4) ** 2, rel=0.01)


def test_dungeon_has_several_levels_and_bridges_over_floors(real_meshes):
    mesh = real_meshes["dungeon.obj"]
    assert len(mesh.islands) >= 3
    levels = {round(isl.z_mean) for isl in mesh.islands if isl.area_m2 > 10}
    assert len(levels) >= 3
    grids = mesh.layer_grids()
    stacked = np.isfinite(grids.height).sum(axis=0) >= 2
    assert stacked.sum() * mesh.cell_size**2 > 10.0  # walkable floor under walkable bridges
    main = mesh.cell_z[mesh.cell_island == 0]
    assert main.max() - main.min() > 3.0  # stairs and ramps join levels into one island


def test_undulating_terrain_far_from_the_origin_works(real_meshes):
    mesh = real_meshes["undulating.obj"]
    assert mesh.origin[0] > 4900 and mesh.islands[0].area_m2 > 5000
    p = mesh.sample_navigable(np.random.default_rng(0), 0)
    assert p[0] > 4990 and mesh.is_navigable(p) and mesh.island_of(p) == 0
    field = mesh.distance_field(p)
    q = mesh.sample_navigable(np.random.default_rng(1), 0)
    assert field.distance(q) == pytest.approx(mesh.geodesic_distance(p, q), rel=0.02)


def test_settings_default_to_the_locobot_and_for_robot_takes_another():
    from scenekit.robot import LOCOBOT, RobotSpec

    s = NavMeshSettings()
    assert (s.agent_radius, s.agent_height) == (LOCOBOT.radius, LOCOBOT.height) == (0.18, 0.8)
    tall = NavMeshSettings.for_robot(RobotSpec(radius=0.25, height=1.2), cell_size=0.1)
    assert (tall.agent_radius, tall.agent_height, tall.cell_size) == (0.25, 1.2, 0.1)
    assert NavMeshSettings.for_robot(LOCOBOT) == s
    with pytest.raises(NavMeshError, match="for_robot: expected a RobotSpec, got float"):
        NavMeshSettings.for_robot(0.18)


@pytest.mark.parametrize(
    "field, value, message",
    [
        ("cell_size", 2.0, r"NavMeshSettings.cell_size: expected a number in \[0.005, 1\], got 2.0"),
        ("agent_radius", -0.1, r"NavMeshSettings.agent_radius: expected a number in \[0, 5\], got -0.1"),
        ("max_slope_deg", float("nan"), r"NavMeshSettings.max_slope_deg: expected a number in \[0, 89\], got nan"),
        ("agent_height", True, r"NavMeshSettings.agent_height: expected a number in \[0.05, 5\], got True"),
    ],
)
def test_settings_out_of_range_name_the_field_range_and_value(field, value, message):
    with pytest.raises(NavMeshError, match=message):
        NavMeshSettings(**{field: value})


def test_a_distance_fields_goal_is_float64_meters_whatever_it_was_given_as():
    mesh = build_navmesh(scene_of(quad(0, 0, 3, 2), name="int_goal"))
    field = mesh.distance_field([1, 1, 0])
    assert field.goal.dtype == np.float64 and field.goal.tolist() == [1.0, 1.0, 0.0]


def test_a_post_thinner_than_a_cell_still_blocks_its_cell():
    """Triangles whose footprint lies inside one column are rasterized too: 2 cm posts, placed at
    several offsets within their cells, each take the floor around them out of the navmesh."""
    posts = [(1.0 + 0.5 * k + 0.011 * k, 1.0) for k in range(4)]
    parts = [quad(0, 0, 4, 2)] + [box((x, y, 0.0), (x + 0.02, y + 0.02, 1.5)) for x, y in posts]
    mesh = build_navmesh(scene_of(*parts, name="posts"))
    for x, y in posts:
        assert not mesh.is_navigable([x + 0.01, y + 0.01, 0.0]), (x, y)
    assert mesh.is_navigable([1.25, 0.3, 0.0])


def test_triangles_that_cover_no_column_give_an_empty_heightfield():
    """Stage 1 on triangles outside its grid: no spans, every array empty (not one stray span)."""
    s = SETTINGS
    outside = scene_of(quad(20, 20, 21, 21), name="outside")
    for tri in (outside.vertices[outside.faces], np.zeros((0, 3, 3))):
        hf = rasterize_triangles(tri, 0.0, 0.0, 200, 200, s.cell_size, s.cell_height, s.max_slope_deg, s.max_climb)
        assert [len(a) for a in (hf.column, hf.bottom, hf.top, hf.top_z, hf.floor_z, hf.walkable)] == [0] * 6


def test_the_build_stats_count_the_grids_columns_and_locate_says_minus_one_off_the_navmesh():
    mesh = build_navmesh(scene_of(quad(0, 0, 3, 2), name="stats"))
    ny, nx = mesh.shape
    assert mesh.stats["columns"] == nx * ny and nx != ny
    cells = mesh.locate(np.array([[10.0, 1.0, 0.0], [1.5, 1.0, 0.0], [-5.0, -5.0, 0.0], [1.5, 1.0, 3.0]]))
    assert cells[1] >= 0 and cells[[0, 2, 3]].tolist() == [-1, -1, -1]  # outside, outside, above the floor


def test_settings_given_as_a_dict_are_refused_with_the_way_to_build_them():
    scene = scene_of(quad(0, 0, 3, 2), name="dict_settings")
    with pytest.raises(NavMeshError, match=r"; build one with NavMeshSettings\.from_dict\(\.\.\.\)"):
        build_navmesh(scene, {"cell_size": 0.05})


def test_island_labels_are_int64_and_a_bad_query_point_names_the_query():
    mesh = build_navmesh(scene_of(quad(0, 0, 3, 2), name="labels"))
    assert mesh.cell_island.dtype == np.int64
    good = mesh.snap([1.5, 1.0, 0.0])
    for a, b in ((good, np.zeros((2, 3))), (np.zeros((2, 3)), good)):
        with pytest.raises(NavMeshError, match=r"^geodesic_distance: expects one point of shape \(3,\)"):
            mesh.geodesic_distance(a, b)
