"""policies.envs.world: the coarse collision proxy and the agent's sliding motion in hand-built rooms."""

from __future__ import annotations

import math

import numpy as np
import pytest
import trimesh

from policies.envs.proxy import (
    CollisionProxy,
    CollisionProxyError,
    box_clearance,
    build_collision_proxy,
    island_floor,
    merge_rectangles,
    obstacle_cells,
)
from policies.envs.world import CLEARANCE_MARGIN, World, WorldError, WorldSettings
from scenekit.navmesh import build_navmesh
from scenekit.scene import Scene
from tests.meshes import room_boxes as room

R = 0.18  # LoCoBot radius, the navmesh default


def boxes_scene(boxes, name="room") -> Scene:
    """A scene of axis-aligned boxes given as (x_min, y_min, z_min, x_max, y_max, z_max)."""
    meshes = []
    for x0, y0, z0, x1, y1, z1 in boxes:
        box = trimesh.creation.box(extents=[x1 - x0, y1 - y0, z1 - z0])
        box.apply_translation([(x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2])
        meshes.append(box)
    mesh = trimesh.util.concatenate(meshes)
    return Scene.from_arrays(mesh.vertices, mesh.faces, name)


TABLE = (1.6, 1.2, 0.0, 2.2, 1.8, 0.5)  # furniture in the agent's band
LAMP = (3.0, 2.2, 1.5, 3.3, 2.5, 1.7)  # above the agent: no obstacle
STEP = (0.5, 2.0, 0.0, 1.2, 3.0, 0.1)  # 0.1 m high: climbable


@pytest.fixture(scope="module")
def furnished():
    scene = boxes_scene(room(4.0, 3.0, inside=[TABLE, LAMP, STEP]))
    navmesh = build_navmesh(scene)
    proxy = build_collision_proxy(scene, navmesh, 0)
    world = World()
    world.use(proxy)
    yield scene, navmesh, proxy, world
    world.close()


def blocked_at(proxy: CollisionProxy, x: float, y: float) -> bool:
    r = proxy.rectangles
    return bool(((r[:, 0] <= x) & (x <= r[:, 2]) & (r[:, 1] <= y) & (y <= r[:, 3])).any())


def circle_box_distance(xy, box) -> float:
    """2-D distance from a point to a box footprint (0 inside)."""
    x0, y0, _, x1, y1, _ = box
    dx = max(x0 - xy[0], 0.0, xy[0] - x1)
    dy = max(y0 - xy[1], 0.0, xy[1] - y1)
    return math.hypot(dx, dy)


# ------------------------------------------------------------------------- proxy
def test_merged_rectangles_cover_exactly_the_blocked_cells():
    rng = np.random.default_rng(3)
    for density in (0.1, 0.5, 0.9):
        blocked = rng.random((37, 53)) < density
        rects = merge_rectangles(blocked)
        painted = np.zeros(blocked.shape, dtype=int)
        for i0, j0, i1, j1 in rects:
            painted[j0:j1, i0:i1] += 1
        assert np.array_equal(painted, blocked.astype(int))  # covered once, nothing else
    assert merge_rectangles(np.zeros((4, 5), bool)).shape == (0, 4)
    assert len(merge_rectangles(np.ones((6, 7), bool))) == 1


def test_proxy_blocks_walls_and_furniture_but_not_lamps_steps_or_floor(furnished):
    _, _, proxy, _ = furnished
    assert blocked_at(proxy, 1.9, 1.5)  # the table
    assert blocked_at(proxy, -0.05, 1.5) and blocked_at(proxy, 4.05, 1.0) and blocked_at(proxy, 2.0, 3.05)  # walls
    assert not blocked_at(proxy, 3.15, 2.35)  # under the lamp
    assert not blocked_at(proxy, 0.85, 2.5)  # on the low step
    assert not blocked_at(proxy, 1.0, 0.8)  # open floor
    assert proxy.on_island(1.0, 0.8) and not proxy.on_island(1.9, 1.5)
    assert proxy.floor_z(0.85, 2.5) == pytest.approx(0.1, abs=0.02)  # the step's top is the local floor
    assert proxy.floor_z(1.0, 0.8) == pytest.approx(0.0, abs=0.02)
    assert 0 < proxy.stats["rectangles"] < proxy.stats["blocked_fine_cells"]


def test_obstacle_stage_marks_geometry_in_the_agent_band_only(furnished):
    scene, navmesh, _, _ = furnished
    s = navmesh.settings
    origin, mask, floor, _ = island_floor(navmesh, 0, 6)
    solid = obstacle_cells(scene.triangles, origin, s.cell_size, s.cell_height, floor, s.max_climb, s.agent_height)

    def at(x, y):
        i, j = np.floor((np.array([x, y]) - origin) / s.cell_size).astype(int)
        return bool(solid[j, i])

    assert at(1.9, 1.5) and at(1.62, 1.22) and at(-0.05, 1.5) and at(2.0, 3.05)  # table, its corner, walls
    assert not at(3.15, 2.35) and not at(0.85, 2.5) and not at(1.0, 0.8)  # lamp, low step, floor
    assert not at(1.5, 1.5) and not at(2.3, 1.9)  # just beside the table
    assert not (solid & mask).any()  # never on the island


def test_a_bad_island_is_refused(furnished):
    scene, navmesh, _, _ = furnished
    with pytest.raises(CollisionProxyError, match="island must be an int in 0..0"):
        build_collision_proxy(scene, navmesh, 3)


def test_world_settings_are_checked():
    with pytest.raises(WorldError, match="max_iterations"):
        WorldSettings(max_iterations=0)
    with pytest.raises(WorldError, match="skin"):
        WorldSettings(skin=-1.0)


# ------------------------------------------------------------------------- motion
def island_edges(proxy: CollisionProxy, x: float, y: float) -> tuple[float, float, float, float]:
    """(x_min, x_max, y_min, y_max) where the island's row / column through (x, y) ends, meters."""
    i, j = proxy.cell(x, y)
    row, col = np.flatnonzero(proxy.island_mask[j]), np.flatnonzero(proxy.island_mask[:, i])
    cs, (x0, y0) = proxy.cell_size, proxy.origin
    return x0 + row.min() * cs, x0 + (row.max() + 1) * cs, y0 + col.min() * cs, y0 + (col.max() + 1) * cs


FINE = 0.025 + 2e-4  # the center stops within one fine proxy cell (+ skin) inside the island edge


def test_driving_into_a_wall_stops_at_the_island_edge_before_the_wall(furnished):
    _, _, proxy, world = furnished
    xy, free = world.place((3.0, 0.7))
    assert free
    flags = []
    for _ in range(40):
        xy, collided = world.move(xy, (0.05, 0.0))
        flags.append(collided)
        assert world.clearance(xy) >= -1e-6
    edge = island_edges(proxy, 3.0, 0.7)[1]
    assert edge == pytest.approx(3.8)  # the navmesh keeps cell centers >= 0.18 m from the wall at x = 4
    assert edge - FINE <= xy[0] < edge
    assert 4.0 - xy[0] >= R  # the body does not reach into the real wall
    assert xy[1] == pytest.approx(0.7, abs=1e-9)
    assert not flags[0] and all(flags[-10:])


def test_sliding_along_a_wall_keeps_the_tangential_motion(furnished):
    _, _, proxy, world = furnished
    xy = np.array([3.0, 2.6])  # below the top wall (y = 3)
    step = 0.05 * np.array([math.cos(math.radians(60)), math.sin(math.radians(60))])
    for _ in range(10):  # reach the wall
        xy, _ = world.move(xy, step)
    edge = island_edges(proxy, 3.0, 2.6)[3]
    assert edge - FINE <= xy[1] < edge and 3.0 - xy[1] >= R
    for _ in range(5):
        before = xy.copy()
        xy, collided = world.move(xy, step)
        assert collided
        assert xy[0] - before[0] == pytest.approx(step[0], abs=1e-6)  # tangential part kept
        assert xy[1] == pytest.approx(before[1], abs=1e-6)  # normal part removed
        assert world.clearance(xy) >= -1e-6


def test_a_free_move_is_exact_and_not_a_collision(furnished):
    _, _, _, world = furnished
    xy, collided = world.move(np.array([1.0, 0.8]), (0.03, -0.04))
    assert not collided and xy == pytest.approx([1.03, 0.76], abs=1e-12)


def test_a_corner_holds_the_agent_against_both_walls(furnished):
    _, _, proxy, world = furnished
    xy = np.array([3.3, 0.6])
    step = 0.05 * np.array([math.cos(math.radians(-30)), math.sin(math.radians(-30))])
    for _ in range(40):
        xy, _ = world.move(xy, step)
        assert world.clearance(xy) >= -1e-6 and proxy.on_island(xy[0], xy[1])
    before = xy.copy()
    xy, collided = world.move(xy, step)
    assert collided and np.hypot(*(xy - before)) < 1e-3  # held in place
    _, x_edge, y_edge, _ = island_edges(proxy, 3.3, 0.6)
    assert x_edge - FINE <= xy[0] < x_edge  # against the right edge
    assert y_edge <= xy[1] <= y_edge + 0.06  # and close to the bottom one (the corner is rounded)


def test_sliding_along_a_diagonal_wall_keeps_most_of_the_tangential_motion():
    wall = trimesh.creation.box(extents=[7.0, 0.2, 2.5])
    wall.apply_transform(trimesh.transformations.rotation_matrix(math.radians(30), [0, 0, 1]))
    wall.apply_translation([3.0, 3.0, 1.25])
    mesh = trimesh.util.concatenate([boxes_scene(room(6.0, 6.0)).to_trimesh(), wall])
    scene = Scene.from_arrays(mesh.vertices, mesh.faces, "diagonal")
    navmesh = build_navmesh(scene)
    along = np.array([math.cos(math.radians(30)), math.sin(math.radians(30))])
    normal = np.array([-along[1], along[0]])  # toward the wall from below it
    start = np.array([3.0, 3.0]) - 0.6 * normal
    island = navmesh.island_of([start[0], start[1], 0.0])
    world = World()
    try:
        world.use(build_collision_proxy(scene, navmesh, island))
        xy, _ = world.place(start)
        heading = math.radians(40)  # 10 deg into the wall
        step = 0.05 * np.array([math.cos(heading), math.sin(heading)])
        progress = []
        for _ in range(60):
            before = xy.copy()
            xy, collided = world.move(xy, step)
            assert world.clearance(xy) >= -1e-6 and world.proxy.on_island(xy[0], xy[1])
            if collided:
                progress.append((xy - before) @ along)
        assert len(progress) >= 5  # it reached the wall and slid
        assert np.mean(progress) >= 0.7 * (step @ along)
        assert (xy - np.array([3.0, 3.0])) @ normal <= -0.1 - R  # never into the wall (face at -0.1)
    finally:
        world.close()


def test_thousands_of_random_moves_never_penetrate_or_leave_the_island(furnished):
    scene, navmesh, proxy, world = furnished
    rng = np.random.default_rng(11)
    obstacles = [room(4.0, 3.0)[k] for k in range(1, 5)] + [TABLE]
    xy, _ = world.place(navmesh.sample_navigable(rng, island=0)[:2])
    heading, hits = 0.0, 0
    for _ in range(3000):
        heading += rng.normal(0.0, 0.6)
        length = rng.uniform(-0.05, 0.05)
        xy, collided = world.move(xy, (length * math.cos(heading), length * math.sin(heading)))
        hits += collided
        assert proxy.on_island(xy[0], xy[1])
        assert navmesh.island_of([xy[0], xy[1], proxy.floor_z(xy[0], xy[1])]) == 0
        assert world.clearance(xy) >= -1e-6
        assert min(circle_box_distance(xy, b) for b in obstacles) >= R - 1e-3  # the real geometry
    assert hits > 30  # the walk did press against things


def test_box_clearance_is_a_lower_bound_of_the_distance_to_every_box(furnished):
    """Where the world skips pybullet (its clear cells), pybullet finds the agent's body at least
    CLEARANCE_MARGIN away from every box; wherever the bound is positive, at least the bound minus R."""
    _, _, proxy, world = furnished
    bound = box_clearance(proxy)
    h, w = bound.shape
    assert bound.shape == proxy.island_mask.shape and bound.min() == 0.0 and bound.max() > R + CLEARANCE_MARGIN
    rng = np.random.default_rng(5)
    points = proxy.origin + rng.uniform(0.0, 1.0, (3000, 2)) * [w * proxy.cell_size, h * proxy.cell_size]
    skipped = 0
    for x, y in points:
        i, j = math.floor((x - proxy.origin[0]) / proxy.cell_size), math.floor((y - proxy.origin[1]) / proxy.cell_size)
        body = world.clearance((x, y), search=2.0)  # pybullet: signed distance of the body to the nearest box
        if bound[j, i] > 0:  # the center is outside every box: the body is its distance minus R away
            assert body >= min(bound[j, i] - R, 2.0) - 1e-6
        if world._clear(x, y):
            skipped += 1
            assert body > CLEARANCE_MARGIN and world._query(x, y, 0.0) == []
    assert 300 < skipped < 3000  # the room has both: open floor and the walls' surroundings


def test_a_proxy_without_boxes_is_clear_everywhere():
    proxy = CollisionProxy(
        "open",
        0,
        np.zeros(2),
        0.05,
        np.ones((4, 6), bool),
        np.zeros((4, 6)),
        np.zeros((2, 4, 6), np.int32),
        np.zeros((0, 4)),
    )
    assert np.all(box_clearance(proxy) >= 0.3)


def test_the_agent_cannot_drive_off_a_platform_edge():
    """A 0.5 m high platform: its top is its own island; its edge has no geometry in the agent's band."""
    scene = boxes_scene(room(6.0, 4.0, inside=[(2.0, 1.0, 0.0, 4.5, 3.5, 0.5)]))
    navmesh = build_navmesh(scene)
    island = navmesh.island_of([3.2, 2.2, 0.5])
    assert island >= 0 and island != navmesh.island_of([1.0, 0.5, 0.0])
    proxy = build_collision_proxy(scene, navmesh, island)
    world = World()
    try:
        world.use(proxy)
        xy, _ = world.place((3.2, 2.2))
        rng = np.random.default_rng(5)
        for k in range(600):
            angle = (k // 60) * 0.7
            xy, _ = world.move(xy, (0.05 * math.cos(angle), 0.05 * math.sin(angle)))
            assert navmesh.island_of([xy[0], xy[1], 0.5]) == island
            assert 2.0 + R - 0.06 <= xy[0] <= 4.5 - R + 0.06 and 1.0 + R - 0.06 <= xy[1] <= 3.5 - R + 0.06
            if rng.random() < 0.05:
                xy, _ = world.move(xy, rng.uniform(-0.05, 0.05, 2))
    finally:
        world.close()


def test_move_needs_a_proxy():
    world = World()
    try:
        with pytest.raises(WorldError, match="use"):
            world.move((0.0, 0.0), (0.01, 0.0))
    finally:
        world.close()


def test_the_agent_climbs_a_low_step_and_its_floor_follows(furnished):
    _, navmesh, proxy, world = furnished
    xy = np.array([0.85, 1.2])
    floors, flags = [], []
    for _ in range(20):  # +y across the step edge at y = 2.0
        xy, collided = world.move(xy, (0.0, 0.05))
        flags.append(collided)
        floors.append(proxy.floor_z(xy[0], xy[1]))
        assert navmesh.island_of([xy[0], xy[1], floors[-1]]) == 0
    assert not any(flags[:14])  # the step is no obstacle
    assert floors[0] == pytest.approx(0.0, abs=0.02) and floors[-1] == pytest.approx(0.1, abs=0.02)


def test_project_finds_the_closest_island_point_on_a_cell_staircase():
    """Just above a staircase step the nearest cell *center* is in the agent's own row, but the closest
    island *point* is in the row below; projecting to the former stalled a wall-following agent."""
    from scipy import ndimage

    mask = np.zeros((6, 8), dtype=bool)
    mask[:3, :] = True  # rows 0-2 run the full width
    mask[3, :4] = True  # row 3 stops at column 3: a step of the staircase
    _, (nj, ni) = ndimage.distance_transform_edt(~mask, return_indices=True)
    proxy = CollisionProxy(
        "stairs",
        0,
        np.zeros(2),
        0.05,
        mask,
        np.zeros(mask.shape),
        np.stack([nj, ni]).astype(np.int32),
        np.zeros((0, 4)),
        {},
    )
    # a point in row 3 just past the step (column 4), 3 mm above row 2's top edge
    x, y = 4 * 0.05 + 0.046, 3 * 0.05 + 0.003
    assert not proxy.on_island(x, y)
    px, py = proxy.project(x, y)
    assert proxy.on_island(px, py)
    assert px == pytest.approx(x, abs=1e-6) and py == pytest.approx(3 * 0.05, abs=1e-6)  # straight down, 3 mm
