"""Geodesic distances, paths and distance fields against layouts with known answers.

Known answers are exact shortest paths in the agent's configuration space: the
agent center keeps ``agent_radius`` from every wall and floor edge, so a shortest
path is straight except where it wraps a disc of that radius around an obstacle
corner (the navmesh's cells are eroded by the same radius, rounded to cells).
"""

from __future__ import annotations

import numpy as np
import pytest

from scenekit.navmesh import NavMeshError, NavMeshSettings, build_navmesh, geodesic
from tests.meshes import box, quad, scene_of

R = NavMeshSettings().agent_radius
TOLERANCE = 0.02  # the accuracy target: within 2 % of the true shortest path


def build(*parts, name="layout"):
    return build_navmesh(scene_of(*parts, name=name))


def wrap(a, b, center, r, outside):
    """Shortest length from a to b bending round the disc (center, r) on the side of ``outside``.

    ``outside`` is a direction from the center that the path passes (away from the obstacle).
    b may lie on the circle.
    """
    a, b, c = (np.asarray(p, dtype=np.float64)[:2] for p in (a, b, center))
    da, db = np.linalg.norm(a - c), np.linalg.norm(b - c)
    angle_a, angle_b = np.arctan2(*(a - c)[::-1]), np.arctan2(*(b - c)[::-1])
    toward = np.arctan2(outside[1], outside[0])
    ccw = (angle_b - angle_a) % (2 * np.pi)
    passes = (toward - angle_a) % (2 * np.pi) <= ccw
    sweep = ccw if passes else 2 * np.pi - ccw
    arc = sweep - np.arccos(min(r / da, 1.0)) - np.arccos(min(r / db, 1.0))
    assert arc >= 0, "the straight segment misses the disc; not a wrapping layout"
    return np.sqrt(max(da**2 - r**2, 0)) + np.sqrt(max(db**2 - r**2, 0)) + r * arc


def relative_error(got, want):
    return abs(got - want) / want


def assert_path_on_navmesh(mesh, path, spacing=0.01):
    for p, q in zip(path[:-1], path[1:]):
        t = np.linspace(0, 1, max(2, int(np.linalg.norm(q - p) / spacing)))[:, None]
        assert mesh.is_navigable(p * (1 - t) + q * t).all()


# ------------------------------------------------------------------- layouts
@pytest.fixture(scope="module")
def corridor():
    """A 10 x 1.5 m corridor between two walls."""
    return build(
        quad(0, 0, 10, 1.5), box((0, -0.1, 0), (10, 0, 2.0)), box((0, 1.5, 0), (10, 1.6, 2.0)), name="corridor"
    )


@pytest.fixture(scope="module")
def l_corridor():
    """Two 1.5 m wide legs meeting at a right angle; inner corner at (4.5, 1.5)."""
    return build(quad(0, 0, 6, 1.5), quad(4.5, 1.5, 6, 6), name="l_corridor")


@pytest.fixture(scope="module")
def pillar_room():
    """A 10 x 10 m room with a 2 x 2 m pillar in the middle."""
    return build(quad(0, 0, 10, 10), box((4, 4, 0), (6, 6, 2.0)), name="pillar_room")


@pytest.fixture(scope="module")
def wall_room():
    """A 10 x 10 m room split by a 0.1 m wall from y = 0 to y = 7."""
    return build(quad(0, 0, 10, 10), box((5, 0, 0), (5.1, 7, 2.0)), name="wall_room")


@pytest.fixture(scope="module")
def open_room():
    return build(quad(0, 0, 12, 12), name="open_room")


# ------------------------------------------------------------ known answers
def test_straight_corridor_geodesic_is_the_straight_line(corridor):
    for a, b in (([0.5, 0.75, 0], [9.5, 0.75, 0]), ([0.6, 0.4, 0], [9.4, 1.1, 0])):
        a, b = np.array(a, float), np.array(b, float)
        want = np.linalg.norm(b - a)
        assert relative_error(corridor.geodesic_distance(a, b), want) < 1e-3
        assert relative_error(corridor.distance_field(b).distance(a), want) < TOLERANCE
        assert len(corridor.shortest_path(a, b)) == 2


def test_l_corridor_geodesic_wraps_the_inner_corner(l_corridor):
    a, b = np.array([1.0, 0.75, 0.0]), np.array([5.25, 5.0, 0.0])
    want = wrap(a, b, (4.5, 1.5), R, outside=(1, -1))
    assert relative_error(l_corridor.geodesic_distance(a, b), want) < TOLERANCE
    assert relative_error(l_corridor.distance_field(b).distance(a), want) < TOLERANCE
    path = l_corridor.shortest_path(a, b)
    # string-pulled: straight but for a few bends along the rounded (eroded) corner
    assert 3 <= len(path) <= 6
    assert np.all(np.linalg.norm(path[1:-1, :2] - [4.5, 1.5], axis=1) < R + 3 * l_corridor.cell_size)


def test_pillar_room_geodesic_goes_round_the_pillar(pillar_room):
    a, b = np.array([2.0, 5.0, 0.0]), np.array([8.0, 5.0, 0.0])
    top_left, top_right = np.array([4.0, 6.0]), np.array([6.0, 6.0])
    want = (
        wrap(a, top_left + [0, R], top_left, R, outside=(-1, 1))
        + 2.0
        + wrap(top_right + [0, R], b, top_right, R, outside=(1, 1))
    )
    for got in (pillar_room.geodesic_distance(a, b), pillar_room.distance_field(b).distance(a)):
        assert relative_error(got, want) < TOLERANCE


def test_wall_room_geodesic_goes_round_the_end_of_the_wall(wall_room):
    a, b = np.array([3.0, 3.0, 0.0]), np.array([7.0, 3.0, 0.0])
    left, right = np.array([5.0, 7.0]), np.array([5.1, 7.0])
    want = wrap(a, left + [0, R], left, R, outside=(-1, 1)) + 0.1 + wrap(right + [0, R], b, right, R, outside=(1, 1))
    for got in (wall_room.geodesic_distance(a, b), wall_room.distance_field(b).distance(a)):
        assert relative_error(got, want) < TOLERANCE
    assert_path_on_navmesh(wall_room, wall_room.shortest_path(a, b))


@pytest.mark.parametrize("radius", [1.0, 3.0, 5.0])
def test_open_room_geodesic_and_field_match_euclid_in_every_direction(open_room, radius):
    goal = np.array([6.013, 6.021, 0.0])
    angles = np.linspace(0, 2 * np.pi, 145)
    points = goal + radius * np.stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)], axis=1)
    field = open_room.distance_field(goal).distance(points)
    assert np.all(np.abs(field - radius) / radius < TOLERANCE)
    assert np.all(field >= radius * (1 - 1e-3))  # the stencil only overestimates
    for p in points[::12]:
        assert relative_error(open_room.geodesic_distance(p, goal), radius) < 1e-3


# --------------------------------------------------------- fields and paths
def test_distance_field_agrees_with_geodesic_distance(pillar_room, l_corridor):
    rng = np.random.default_rng(5)
    for mesh in (pillar_room, l_corridor):
        goal = mesh.sample_navigable(rng, 0)
        field = mesh.distance_field(goal)
        points = np.array([mesh.sample_navigable(rng, 0) for _ in range(12)])
        points = points[np.linalg.norm(points - goal, axis=1) > 1.0]
        want = np.array([mesh.geodesic_distance(p, goal) for p in points])
        assert np.all(np.abs(field.distance(points) - want) / want < TOLERANCE)


def test_distance_field_lookup_scalar_equals_vectorized_and_is_inf_off_island(pillar_room):
    goal = np.array([1.0, 1.0, 0.0])
    field = pillar_room.distance_field(goal)
    assert field.values.shape == (len(pillar_room.cell_z),) and field.values.dtype == np.float64
    points = np.array([[9.0, 9.0, 0.0], [1.2, 1.1, 0.0], [5.0, 5.0, 2.0], [5.0, 5.0, 0.0], [20.0, 1.0, 0.0]])
    many = field.distance(points)
    one = np.array([field.distance(p) for p in points])
    assert np.allclose(many, one, rtol=1e-12)
    assert np.isfinite(many[:2]).all()
    assert np.isinf(many[2])  # on the pillar top: another island
    assert np.isinf(many[3]) and np.isinf(many[4])  # inside the pillar, outside the grid
    assert field.distance(goal) == pytest.approx(0.0, abs=pillar_room.cell_size)
    for bad in ([np.nan, 1.0, 0.0], [[1.0, np.inf, 0.0]]):
        with pytest.raises(NavMeshError, match="finite"):
            field.distance(bad)
    with pytest.raises(NavMeshError, match="not navigable"):
        pillar_room.distance_field([5.0, 5.0, 0.0])


def test_geodesic_is_inf_across_islands_and_shortest_path_says_why(pillar_room):
    floor, top = np.array([1.0, 1.0, 0.0]), np.array([5.0, 5.0, 2.0])
    assert pillar_room.island_of(floor) != pillar_room.island_of(top)
    assert pillar_room.geodesic_distance(floor, top) == np.inf
    assert pillar_room.geodesic_distance(floor, [5.0, 5.0, 0.0]) == np.inf  # not navigable
    with pytest.raises(NavMeshError, match="different islands"):
        pillar_room.shortest_path(floor, top)
    with pytest.raises(NavMeshError, match="not navigable"):
        pillar_room.shortest_path(floor, [5.0, 5.0, 0.0])


def test_shortest_path_runs_from_a_to_b_on_the_navmesh(pillar_room):
    rng = np.random.default_rng(11)
    for _ in range(6):
        a, b = pillar_room.sample_navigable(rng, 0), pillar_room.sample_navigable(rng, 0)
        path = pillar_room.shortest_path(a, b)
        assert path.dtype == np.float64 and path.shape[1] == 3
        assert np.array_equal(path[0], a) and np.array_equal(path[-1], b)
        assert_path_on_navmesh(pillar_room, path)
        t = np.linspace(0, 1, 200)[:, None, None]
        points = (path[:-1] * (1 - t) + path[1:] * t).reshape(-1, 3)
        outside = np.maximum(np.abs(points[:, :2] - 5.0) - 1.0, 0.0)  # the pillar is [4, 6]^2
        assert np.hypot(outside[:, 0], outside[:, 1]).min() >= R - 1e-9
        assert pillar_room.geodesic_distance(a, b) == pytest.approx(pillar_room.geodesic_distance(b, a), rel=1e-9)


def test_geodesic_on_a_ramp_includes_the_climb():
    rise = 1.0
    ramp = (np.array([[0, 0, 0], [3, 0, rise], [3, 2, rise], [0, 2, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]))
    mesh = build(ramp, quad(3, 0, 6, 2, z=rise), name="ramp")
    a, b = np.array([0.5, 1.0, rise / 6]), np.array([5.0, 1.0, rise])
    want = np.hypot(2.5, rise * 2.5 / 3) + 2.0
    assert relative_error(mesh.geodesic_distance(a, b), want) < TOLERANCE
    assert relative_error(mesh.distance_field(b).distance(a), want) < TOLERANCE


# ---------------------------------------------------------------- internals
def test_stencil_has_48_neighbours_and_move_chains_follow_the_supercover():
    assert len(geodesic.stencil_moves(4)) * 2 == 48 and len(geodesic.stencil_moves(2)) * 2 == 16
    assert geodesic.move_chain(1, 0) == [(0,)]
    assert geodesic.move_chain(1, 1) == [(0, 1)]  # through the corner: both ways round
    assert geodesic.move_chain(2, 1) == [(0,), (1,), (0,)]
    assert geodesic.move_chain(3, 1) == [(0,), (0, 1), (0,)]
    assert geodesic.move_chain(-1, -2) == [(3,), (2,), (3,)]


def test_big_navmeshes_get_a_smaller_stencil_within_the_edge_budget():
    assert geodesic.stencil_radius_for(50_000) == geodesic.STENCIL_RADIUS == 4
    for cells in (1_000_000, 1_300_000, 2_000_000, 5_000_000):
        radius = geodesic.stencil_radius_for(cells)
        assert 2 * len(geodesic.stencil_moves(radius)) * cells <= geodesic.MAX_GRAPH_EDGES or radius == 1
    assert geodesic.stencil_radius_for(1_300_000) == 3 and geodesic.stencil_radius_for(2_000_000) == 2


def test_stencil_graph_is_symmetric_with_move_lengths(open_room):
    graph = open_room.graph
    assert (abs(graph - graph.T) > 1e-12).nnz == 0
    cell = int(open_room.locate([6.0, 6.0, 0.0]))
    row = graph.getrow(cell)
    assert row.nnz == 48
    assert np.allclose(sorted(row.data)[:4], open_room.cell_size)
    assert np.isclose(row.data.max(), np.hypot(4, 3) * open_room.cell_size)


def test_line_of_sight_is_blocked_by_walls_and_between_stacked_floors(wall_room):
    finder = wall_room._finder
    cs = wall_room.cell_size

    def clear(p, q):
        p, q = np.asarray(p, float), np.asarray(q, float)
        uv = (np.stack([p[:2], q[:2]]) - wall_room.origin) / cs
        cells = np.array([wall_room.locate(p), wall_room.locate(q)])
        return geodesic.line_of_sight(
            finder.cell_index, finder.padded_links, finder.padded_z, uv[:1], cells[:1], uv[1:], cells[1:]
        )[0]

    assert clear([3, 3, 0], [3, 9, 0]) and clear([3, 9, 0], [7, 9, 0])
    assert not clear([3, 3, 0], [7, 3, 0])
    assert not clear([3, 3, 0], [7, 8.0, 0])  # grazes the wall's end closer than the radius
    stacked = build(quad(0, 0, 4, 4), box((0, 0, 2.9), (4, 4, 3.0)), name="stacked")
    p, q = np.array([1.0, 1.0, 0.0]), np.array([3.0, 3.0, 3.0])
    uv = (np.stack([p[:2], q[:2]]) - stacked.origin) / stacked.cell_size
    f = stacked._finder
    assert not geodesic.line_of_sight(
        f.cell_index,
        f.padded_links,
        f.padded_z,
        uv[:1],
        np.array([stacked.locate(p)]),
        uv[1:],
        np.array([stacked.locate(q)]),
    )[0]


# ------------------------------------------------------------ coarse graph
@pytest.fixture(scope="module")
def door_room():
    """A 10 x 6 m room split at x = 5 by a 0.1 m wall with a 0.5 m door: 2 cells wide once eroded."""
    return build(quad(0, 0, 10, 6), box((5, 0, 0), (5.1, 4.0, 2.0)), box((5, 4.5, 0), (5.1, 6, 2.0)), name="door_room")


def test_coarse_path_takes_the_shorter_side_of_an_off_center_pillar(pillar_room):
    a, b = np.array([2.0, 4.6, 0.0]), np.array([8.0, 4.6, 0.0])  # below the middle: under the pillar is shorter
    bottom_left, bottom_right = np.array([4.0, 4.0]), np.array([6.0, 4.0])
    want = (
        wrap(a, bottom_left - [0, R], bottom_left, R, outside=(-1, -1))
        + 2.0
        + wrap(bottom_right - [0, R], b, bottom_right, R, outside=(1, -1))
    )
    path = pillar_room.shortest_path(a, b)
    t = np.linspace(0, 1, 50)[:, None, None]
    points = (path[:-1] * (1 - t) + path[1:] * t).reshape(-1, 3)
    assert np.all(points[(points[:, 0] > 4.0) & (points[:, 0] < 6.0), 1] < 4.0)  # under the pillar
    assert_path_on_navmesh(pillar_room, path)
    for got in (pillar_room.geodesic_distance(a, b), pillar_room.distance_field(b).distance(a)):
        assert relative_error(got, want) < TOLERANCE


def test_coarse_graph_goes_through_a_door_two_cells_wide(door_room):
    finder = door_room._finder
    assert finder.coarse.island_ok.all()  # no fallback to the cell stencil graph
    a, b = np.array([2.0, 1.0, 0.0]), np.array([8.0, 1.0, 0.0])
    left, right = np.array([5.0, 4.0]), np.array([5.1, 4.0])
    want = wrap(a, left + [0, R], left, R, outside=(-1, 1)) + 0.1 + wrap(right + [0, R], b, right, R, outside=(1, 1))
    path = door_room.shortest_path(a, b)
    assert_path_on_navmesh(door_room, path)
    assert np.all(np.abs(path[1:-1, 1] - 4.2) < 0.15)  # bends in the door
    for got in (door_room.geodesic_distance(a, b), door_room.distance_field(b).distance(a)):
        assert relative_error(got, want) < TOLERANCE


def test_coarse_field_is_within_2_percent_of_the_cell_stencil_field(pillar_room, wall_room):
    rng = np.random.default_rng(2)
    for mesh in (pillar_room, wall_room):
        finder = mesh._finder
        for _ in range(2):
            goal = mesh.sample_navigable(rng, 0)
            cell = int(mesh.locate(goal))
            uv = (goal[:2] - mesh.origin) / mesh.cell_size
            coarse, stencil = finder.field(uv, cell), finder._stencil_field(uv, cell)
            assert np.array_equal(np.isinf(coarse), np.isinf(stencil))
            far = np.isfinite(stencil) & (stencil > 1.0)
            assert np.all(np.abs(coarse[far] / stencil[far] - 1) < TOLERANCE)


def test_coarse_graph_has_few_nodes_and_straight_symmetric_edges(wall_room):
    coarse = wall_room._finder.coarse
    finder = wall_room._finder
    assert coarse.m < len(wall_room.cell_z) / 10
    corner = geodesic.corner_cells(finder.padded_links)
    assert corner.any() and (coarse.node_at[:-1][corner] >= 0).all()  # every corner cell is a node
    m = coarse.m
    graph = coarse.graph[:m, :m]
    assert (abs(graph - graph.T) > 1e-12).nnz == 0
    rows, cols = graph.nonzero()
    a, b = coarse.nodes[rows], coarse.nodes[cols]
    flat = np.hypot(*(finder.cell_uv[a] - finder.cell_uv[b]).T) * wall_room.cell_size
    assert np.allclose(np.asarray(graph[rows, cols]).ravel(), np.hypot(flat, finder.cell_z[a] - finder.cell_z[b]))
    pick = np.random.default_rng(0).choice(len(a), 2000, replace=False)
    assert geodesic.line_of_sight(
        finder.cell_index,
        finder.padded_links,
        finder.padded_z,
        finder.cell_uv[a[pick]],
        a[pick],
        finder.cell_uv[b[pick]],
        b[pick],
    ).all()


def test_corner_cells_lie_at_the_convex_corners_of_obstacles(pillar_room):
    finder = pillar_room._finder
    corner = np.flatnonzero(geodesic.corner_cells(finder.padded_links))
    centers = pillar_room.origin + finder.cell_uv[corner] * pillar_room.cell_size
    pillar_corners = np.array([[4, 4], [6, 4], [4, 6], [6, 6]], dtype=float)
    nearest = np.linalg.norm(centers[:, None] - pillar_corners[None], axis=2).min(axis=1)
    assert len(corner) >= 4 and np.all(nearest < R + 3 * pillar_room.cell_size)
    assert {tuple(np.sign(c - 5.0)) for c in centers} == {(-1, -1), (-1, 1), (1, -1), (1, 1)}


def test_reach_follows_the_move_chain_of_every_move(wall_room):
    finder = wall_room._finder
    rng = np.random.default_rng(4)
    cells = rng.integers(len(wall_room.cell_z), size=3000)
    di, dj = rng.integers(-30, 31, size=3000), rng.integers(-30, 31, size=3000)
    got = geodesic.reach(finder.padded_links, cells, di, dj)
    want = np.array(
        [
            geodesic.follow_chain(finder.padded_links, cells[k : k + 1], geodesic.move_chain(int(di[k]), int(dj[k])))[0]
            for k in range(len(cells))
        ]
    )
    assert np.array_equal(got, want)
    assert 0 < (got >= 0).mean() < 1  # some moves are blocked by the wall or the room's edge
    moves = [(1500, 1), (-3, 2), (0, 0), (7, 0), (0, -4)]  # 64-bit stepping past 1024 cells; no move
    far = geodesic.reach(finder.padded_links, cells[:5], *np.array(moves).T)
    assert far[0] == -1 and far[2] == cells[2]
    for k in (1, 3, 4):
        assert far[k] == geodesic.follow_chain(finder.padded_links, cells[k : k + 1], geodesic.move_chain(*moves[k]))[0]


def test_line_of_sight_samples_under_a_cell_apart_miss_nothing(wall_room, monkeypatch):
    stacked = build(quad(0, 0, 4, 4), box((0, 0, 2.9), (4, 4, 3.0)), quad(4, 0, 8, 4), name="stacked_and_flat")
    for mesh in (wall_room, stacked):
        finder = mesh._finder
        rng = np.random.default_rng(6)
        start = rng.integers(len(mesh.cell_z), size=1500)
        end = rng.integers(len(mesh.cell_z), size=1500)
        su = finder.cell_uv[start] + rng.uniform(-0.49, 0.49, (1500, 2))
        eu = finder.cell_uv[end] + rng.uniform(-0.49, 0.49, (1500, 2))
        eu[::3] = np.round(eu[::3] * 2) / 2 + 1e-12  # on grid lines and through corners
        eu[::3] = np.clip(eu[::3], finder.cell_uv[end[::3]] - 0.5, finder.cell_uv[end[::3]] + 0.4999)
        args = (finder.cell_index, finder.padded_links, finder.padded_z, su, start, eu, end)
        sparse = geodesic.line_of_sight(*args)
        monkeypatch.setattr(geodesic, "LOS_SAMPLES_PER_CELL", 8.0)
        dense = geodesic.line_of_sight(*args)
        monkeypatch.undo()
        assert np.array_equal(sparse, dense) and 0 < sparse.mean() < 1


def test_queries_are_deterministic_and_symmetric(pillar_room):
    again = build(quad(0, 0, 10, 10), box((4, 4, 0), (6, 6, 2.0)), name="pillar_room")
    rng = np.random.default_rng(8)
    for _ in range(4):
        a, b = pillar_room.sample_navigable(rng, 0), pillar_room.sample_navigable(rng, 0)
        path = pillar_room.shortest_path(a, b)
        assert np.array_equal(path, again.shortest_path(a, b))
        assert np.array_equal(path[::-1], pillar_room.shortest_path(b, a))
        assert (
            pillar_room.geodesic_distance(a, b) == pillar_room.geodesic_distance(b, a) == again.geodesic_distance(a, b)
        )
        assert np.array_equal(pillar_room.distance_field(b).values, again.distance_field(b).values)


def test_islands_the_coarse_graph_misses_fall_back_to_the_cell_stencil():
    mesh = build(quad(0, 0, 10, 10), box((5, 0, 0), (5.1, 7, 2.0)), name="wall_room")
    mesh._finder.coarse.island_ok[:] = False
    a, b = np.array([3.0, 3.0, 0.0]), np.array([7.0, 3.0, 0.0])
    left, right = np.array([5.0, 7.0]), np.array([5.1, 7.0])
    want = wrap(a, left + [0, R], left, R, outside=(-1, 1)) + 0.1 + wrap(right + [0, R], b, right, R, outside=(1, 1))
    for got in (mesh.geodesic_distance(a, b), mesh.distance_field(b).distance(a)):
        assert relative_error(got, want) < TOLERANCE
    assert_path_on_navmesh(mesh, mesh.shortest_path(a, b))
    assert mesh._finder._graph is not None  # the stencil graph was built for the fallback


def test_the_geodesic_over_a_corrugated_floor_follows_its_ups_and_downs():
    """A floor rippled every 2 cells (1 cm amplitude): the path's length is sampled at half a cell, so
    it climbs each ripple of the navmesh's floor; sampled every 2 cells it would look flat."""
    x = np.arange(0.0, 4.0001, 0.0125)
    z = 0.01 * np.sin(2 * np.pi * x / 0.1)
    n = len(x)
    vertices = np.concatenate([np.stack([x, np.zeros(n), z], 1), np.stack([x, np.full(n, 1.5), z], 1)])
    faces = np.array([f for k in range(n - 1) for f in ([k, k + 1, n + k + 1], [k, n + k + 1, n + k])])
    mesh = build((vertices, faces), name="corrugated")
    a, b = np.array([0.5, 0.75, 0.0]), np.array([3.5, 0.75, 0.0])
    ratio = mesh.geodesic_distance(a, b) / 3.0
    assert 1.01 < ratio < 1.1  # the mesh's own surface is ~9 % longer than flat


@pytest.mark.parametrize("cells", [1.0, 2.0, 3.5, 7.25])
def test_the_surface_length_of_a_short_segment_up_a_ramp_is_its_slope_length(cells):
    """On a plane the floor between cell centers is linear, so a segment's surface length is exact:
    its horizontal length times sqrt(1 + slope^2), however few samples a short segment gets."""
    rise = 1.0
    ramp = (np.array([[0, 0, 0], [3, 0, rise], [3, 2, rise], [0, 2, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]))
    mesh = build(ramp, name="ramp")
    finder = mesh._finder
    start = np.array([0.8, 1.0, 0.8 * rise / 3])
    end = start + [cells * mesh.cell_size, 0.0, cells * mesh.cell_size * rise / 3]
    uv = (np.array([start[:2], end[:2]]) - mesh.origin) / mesh.cell_size
    ends = np.array([mesh.locate(start), mesh.locate(end)])
    got = geodesic.surface_length(finder.cell_index, finder.padded_links, finder.padded_z, uv, ends, mesh.cell_size)
    assert got == pytest.approx(cells * mesh.cell_size * np.hypot(1.0, rise / 3), rel=1e-6)
