"""scenekit.navmesh.pathfinder.PathFinder on its own: hand-built one-layer grids, no scene, no NavMesh.

Grids are boolean masks ``mask[j, i]`` (True = navigable cell), flat floors at z = 0; positions
are in grid units (cell (i, j) covers [i, i+1) x [j, j+1)), lengths in meters.
"""

import math

import numpy as np
import pytest

from scenekit.navmesh.heightfield import DIRECTIONS
from scenekit.navmesh.pathfinder import TREE_CACHE, PathFinder

CELL = 0.05  # meters per grid unit


def finder_of(mask: np.ndarray, islands: bool = False) -> tuple[PathFinder, np.ndarray]:
    """A PathFinder over the True cells of ``mask`` (4-links between navigable neighbours), and its
    (1, ny, nx) cell index. ``islands``: give the islands (else PathFinder labels them itself)."""
    ny, nx = mask.shape
    j, i = np.nonzero(mask)
    index = np.full((1, ny, nx), -1, dtype=np.int32)
    index[0, j, i] = np.arange(len(i))
    links = np.full((len(i), 4), -1, dtype=np.int64)
    for d, (dx, dy) in enumerate(DIRECTIONS):
        ni, nj = i + dx, j + dy
        inside = (ni >= 0) & (ni < nx) & (nj >= 0) & (nj < ny)
        ok = inside.copy()
        ok[inside] = mask[nj[inside], ni[inside]]
        links[ok, d] = index[0, nj[ok], ni[ok]]
    island = (i >= nx // 2).astype(np.int64) if islands else None
    return PathFinder(index, links, i + 0.5, j + 0.5, np.zeros(len(i)), CELL, island), index


def at(index: np.ndarray, uv) -> tuple[np.ndarray, int]:
    uv = np.asarray(uv, dtype=np.float64)
    cell = int(index[0, int(uv[1]), int(uv[0])])
    assert cell >= 0, f"{uv} is not on the grid's navigable cells"
    return uv, cell


@pytest.fixture(scope="module")
def open_grid():
    return finder_of(np.ones((40, 40), dtype=bool))


@pytest.fixture(scope="module")
def wall_grid():
    """60 x 40 cells with a wall 2 cells thick at i = 29, 30 from j = 0 up to j = 30 (a gap above)."""
    mask = np.ones((40, 60), dtype=bool)
    mask[:30, 29:31] = False
    return finder_of(mask)


A, B = (10.5, 5.5), (49.5, 5.5)  # either side of the wall, grid units
# the true shortest path round the wall's top corners (29, 30) and (31, 30), meters
WALL_SHORTEST = (math.dist(A, (29, 30)) + 2 + math.dist((31, 30), B)) * CELL


def test_path_starts_and_ends_at_the_query_points_and_reverses(wall_grid):
    finder, index = wall_grid
    (ua, ca), (ub, cb) = at(index, A), at(index, B)
    uv, cells = finder.path(ua, ca, ub, cb)
    np.testing.assert_array_equal(uv[0], ua)
    np.testing.assert_array_equal(uv[-1], ub)
    assert (cells[0], cells[-1]) == (ca, cb) and len(uv) == len(cells) >= 3
    back_uv, back_cells = finder.path(ub, cb, ua, ca)
    np.testing.assert_array_equal(back_uv, uv[::-1])
    np.testing.assert_array_equal(back_cells, cells[::-1])
    # every vertex lies on a navigable cell (bends sit on cell corners, none inside the wall)
    i, j = np.floor(uv).astype(int).T
    assert (index[0, j, i] >= 0).all()


@pytest.mark.parametrize("b", [(35.5, 20.5), (2.5, 37.5), (20.25, 3.75), (5.0, 5.0)])
def test_straight_line_in_open_space_is_the_euclidean_distance(open_grid, b):
    finder, index = open_grid
    (ua, ca), (ub, cb) = at(index, (4.5, 6.5)), at(index, b)
    uv, _ = finder.path(ua, ca, ub, cb)
    assert len(uv) == 2  # no bend
    euclid = math.dist((4.5, 6.5), b) * CELL
    assert finder.length(ua, ca, ub, cb) == pytest.approx(euclid, rel=1e-12)
    assert finder.length(ub, cb, ua, ca) == pytest.approx(euclid, rel=1e-12)


def test_detour_round_a_wall_is_longer_than_euclid_and_close_to_the_shortest(wall_grid):
    finder, index = wall_grid
    (ua, ca), (ub, cb) = at(index, A), at(index, B)
    length = finder.length(ua, ca, ub, cb)
    assert length > 1.5 * math.dist(A, B) * CELL  # it goes round, not through
    assert WALL_SHORTEST - 1e-9 <= length <= 1.02 * WALL_SHORTEST
    uv, _ = finder.path(ua, ca, ub, cb)
    assert uv[:, 1].max() >= 30 - 1e-9  # over the top of the wall
    polyline = np.hypot(*np.diff(uv, axis=0).T).sum() * CELL
    assert polyline == pytest.approx(length, rel=1e-9)  # flat floor: the path's own length


def test_distance_field_round_a_wall_is_within_a_few_percent(wall_grid):
    finder, index = wall_grid
    (ub, cb), (_, ca) = at(index, B), at(index, A)
    values = finder.field(ub, cb)
    assert values.shape == (int((index >= 0).sum()),) and np.isfinite(values).all()
    assert values[cb] == pytest.approx(0.0, abs=1e-12)
    # the coarse graph's lattice edges bend a little off the straight legs (2.0 % here)
    assert WALL_SHORTEST * 0.99 <= values[ca] <= WALL_SHORTEST * 1.03
    # cells in the open right half see the goal: their exact distance
    right = at(index, (45.5, 20.5))[1]
    assert values[right] == pytest.approx(math.dist((45.5, 20.5), B) * CELL, rel=0.02)


def test_no_path_across_islands():
    mask = np.ones((20, 40), dtype=bool)
    mask[:, 19:21] = False  # a wall from edge to edge: two islands
    finder, index = finder_of(mask)
    (_, ca), (ub, cb) = at(index, (5.5, 5.5)), at(index, (30.5, 5.5))
    assert finder.cell_island[ca] != finder.cell_island[cb]
    assert len(np.unique(finder.cell_island)) == 2
    values = finder.field(ub, cb)
    other = finder.cell_island != finder.cell_island[cb]
    assert np.isinf(values[other]).all() and np.isfinite(values[~other]).all()
    # islands given by the caller are used as they are
    given, _ = finder_of(mask, islands=True)
    np.testing.assert_array_equal(given.cell_island, (np.nonzero(mask)[1] >= 20).astype(np.int64))


def test_dijkstra_trees_are_cached_per_root_with_lru_eviction():
    mask = np.ones((40, 60), dtype=bool)
    mask[:30, 29:31] = False
    finder, index = finder_of(mask)  # a fresh finder: an empty cache
    calls = []
    coarse = finder.coarse
    dijkstra = coarse.dijkstra
    coarse.dijkstra = lambda *args, **kw: calls.append(1) or dijkstra(*args, **kw)
    (ua, ca), (ub, cb) = at(index, A), at(index, B)
    first = finder.length(ua, ca, ub, cb)
    assert len(calls) == 1
    # paths are pulled from the end with the larger cell and the tree is rooted at the smaller (A):
    ua2, ca2 = at(index, (45.5, 10.5))  # another point behind the wall, a larger cell than A's
    assert ca2 > ca and cb > ca
    finder.length(ua, ca, ua2, ca2)
    assert finder.length(ua, ca, ub, cb) == first
    assert len(calls) == 1  # no new tree
    goals = [at(index, (40.5 + k, 2.5))[1] for k in range(TREE_CACHE)]  # smaller cells than A's: new roots
    assert max(goals) < ca
    for g in goals:
        finder.length(ua, ca, finder.cell_uv[g], g)
    assert len(calls) == 1 + TREE_CACHE and len(finder._trees) == TREE_CACHE
    assert finder.length(ua, ca, ub, cb) == first  # evicted, rebuilt, same answer
    assert len(calls) == 2 + TREE_CACHE


def test_corner_tightening_bends_the_path_at_the_walls_corners_exactly(wall_grid):
    """String pulling bends at cell centers (~2 % longer here); tightening moves the bends to the
    wall's corners, so the length is the true shortest path up to the 1e-6-cell inset."""
    finder, index = wall_grid
    (ua, ca), (ub, cb) = at(index, A), at(index, B)
    assert finder.length(ua, ca, ub, cb) == pytest.approx(WALL_SHORTEST, rel=1e-6)


def test_islands_the_finder_labels_itself_cover_an_isolated_last_cell():
    mask = np.ones((5, 5), dtype=bool)
    mask[4, 3] = mask[3, 4] = False  # the last cell (i = j = 4) has no navigable neighbour
    finder, index = finder_of(mask)
    n = int(mask.sum())
    assert index[0, 4, 4] == n - 1
    assert len(finder.cell_island) == n
    assert len(set(finder.cell_island[:-1].tolist())) == 1 and finder.cell_island[-1] != finder.cell_island[0]


def test_coarse_nodes_the_goal_sees_within_the_seed_radius_get_their_exact_distance():
    """PathFinder.field seeds the coarse graph with the exact straight-line distance of every node
    within SEED_RADIUS cells that the goal sees (module docstring), on every side of the goal."""
    from scenekit.navmesh.pathfinder import SEED_RADIUS

    finder, index = finder_of(np.ones((64, 64), dtype=bool))
    goal_uv, goal_cell = at(index, (30.3, 32.7))  # a node column 23.2 cells to +i
    values = finder.field(goal_uv, goal_cell)
    nodes = np.flatnonzero(finder.coarse.node_at >= 0)
    flat = np.hypot(*(finder.cell_uv[nodes] - goal_uv).T)
    seeded = nodes[flat <= SEED_RADIUS]
    offsets = finder.cell_uv[seeded] - goal_uv
    assert (offsets[:, 0] > SEED_RADIUS - 1).any() and (offsets[:, 0] < 4 - SEED_RADIUS).any()  # both ends of i
    np.testing.assert_allclose(values[seeded], flat[flat <= SEED_RADIUS] * CELL, rtol=1e-12)


def test_every_segment_in_open_space_is_in_line_of_sight(open_grid):
    """Sampled under a cell apart, consecutive samples are the same or linked cells, whatever the
    segment's length and direction (a coarser sampling skips cells and reports walls that are not there)."""
    from scenekit.navmesh.geodesic import line_of_sight

    finder, index = open_grid
    rng = np.random.default_rng(0)
    a = rng.uniform(0.01, 39.99, size=(400, 2))
    b = a + rng.uniform(-3.0, 3.0, size=(400, 2))
    b = np.clip(b, 0.01, 39.99)
    cells_a = index[0, a[:, 1].astype(int), a[:, 0].astype(int)]
    cells_b = index[0, b[:, 1].astype(int), b[:, 0].astype(int)]
    visible = line_of_sight(finder.cell_index, finder.padded_links, finder.padded_z, a, cells_a, b, cells_b)
    assert visible.all()
