"""Laws of the navmesh's geodesics for arbitrary navigable points (hypothesis), on a small room whose
wall makes the geodesic and Euclidean distances differ: the geodesic is never shorter than the
straight line, is symmetric, is the length of the path it comes with (or shorter, never more), and
the distance field to a goal agrees with it; seeded sampling replays bit for bit."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from scenekit.navmesh import build_navmesh
from tests.meshes import walled_room as walled_room_scene

FAST = settings(max_examples=40)
#: A navigable point: a cell (an index into the navmesh's cells, wrapped) and an offset inside it.
POINTS = st.tuples(st.integers(0, 10**6), st.floats(0.0, 0.999), st.floats(0.0, 0.999))


@pytest.fixture(scope="module")
def walled_room():
    """The navmesh of tests.meshes.walled_room (6 x 4 m, a wall round whose end the halves connect)."""
    return build_navmesh(walled_room_scene())


def point(navmesh, drawn) -> np.ndarray:
    cell, dx, dy = drawn
    cell %= len(navmesh.cell_z)
    xy = navmesh.origin + (np.array([navmesh.cell_i[cell], navmesh.cell_j[cell]]) + [dx, dy]) * navmesh.cell_size
    return np.array([xy[0], xy[1], navmesh.cell_z[cell]])


def polyline_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def test_the_wall_makes_geodesic_and_euclidean_distances_differ(walled_room):
    a, b = np.array([2.0, 1.0, 0.0]), np.array([4.2, 1.0, 0.0])
    assert walled_room.geodesic_distance(a, b) > 2.0 * np.linalg.norm(b - a)  # round the wall's end at y = 3


@FAST
@given(a=POINTS, b=POINTS)
def test_the_geodesic_is_at_least_the_straight_line_symmetric_and_the_length_of_its_path(walled_room, a, b):
    a, b = point(walled_room, a), point(walled_room, b)
    euclidean = float(np.linalg.norm(b - a))
    geodesic = walled_room.geodesic_distance(a, b)
    assert np.isfinite(geodesic)
    assert geodesic >= euclidean * (1.0 - 1e-12)
    assert walled_room.geodesic_distance(b, a) == pytest.approx(geodesic, rel=1e-9, abs=1e-12)
    path = walled_room.shortest_path(a, b)
    assert np.array_equal(path[0], a) and np.array_equal(path[-1], b)
    assert euclidean * (1.0 - 1e-12) <= geodesic <= polyline_length(path) * (1.0 + 1e-9) + 1e-12


@FAST
@given(goal=POINTS, start=POINTS)
def test_the_distance_field_is_never_shorter_than_the_straight_line_and_near_the_geodesic(walled_room, goal, start):
    goal, start = point(walled_room, goal), point(walled_room, start)
    field = walled_room.distance_field(goal).distance(start)
    euclidean = float(np.linalg.norm(start - goal))
    cell = walled_room.cell_size
    assert field >= euclidean - cell  # the field is sampled per cell: within a cell of the straight line
    geodesic = walled_room.geodesic_distance(start, goal)
    assert abs(field - geodesic) <= 0.02 * geodesic + 2 * cell


@FAST
@given(seed=st.integers(0, 2**32 - 1))
def test_seeded_sampling_replays_and_lands_on_the_navmesh(walled_room, seed):
    first = [walled_room.sample_navigable(np.random.default_rng(seed)) for _ in range(2)]
    assert np.array_equal(first[0], first[1])
    rng = np.random.default_rng(seed)
    points = np.array([walled_room.sample_navigable(rng, 0) for _ in range(5)])
    assert walled_room.is_navigable(points).all()
    assert np.array_equal(walled_room.island_of(points), np.zeros(5, dtype=np.int64))
