"""crowd.orca: ORCA pedestrians (pyrvo) keep their clearance from each other, the walls and the robot over
long rollouts, walk to ever new goals, replay bit for bit, and give iGibson's STL oracle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from crowd import CrowdError
from crowd.orca import OrcaCrowd, OrcaSettings, rectangle_clearance
from scenekit.navmesh import build_navmesh
from scenekit.scene import load_scene
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes

FURNITURE = [(2.0, 1.5, 0.0, 2.8, 2.3, 0.7), (5.0, 3.0, 0.0, 5.6, 6.0, 1.0)]  # a table, a wall stub


@pytest.fixture(scope="module")
def apartment(tmp_path_factory):
    """An 8 x 6 m room with a table and a partition: navmesh and the static scene's rectangles (the
    footprints of its walls and furniture)."""
    boxes = room(8.0, 6.0, inside=FURNITURE)
    path = write_boxes(tmp_path_factory.mktemp("orca") / "room.ply", boxes)
    navmesh = build_navmesh(load_scene(path, up="z"))
    rectangles = np.array([(x0, y0, x1, y1) for x0, y0, z0, x1, y1, z1 in boxes[1:]])  # not the floor slab
    return navmesh, rectangles


def rollout(navmesh, rectangles, count, seed, steps, robot=None, settings=OrcaSettings()):
    crowd = OrcaCrowd(navmesh, count, orca=settings)
    start = navmesh.sample_navigable(np.random.default_rng(1000 + seed), 0) if robot is None else robot
    crowd.reset(np.random.default_rng(seed), start, 0, obstacles=rectangles)
    history = [crowd.positions.copy()]
    for _ in range(steps):
        crowd.step(0.1, start[:2], (0.0, 0.0))
        history.append(crowd.positions.copy())
    return crowd, start, np.stack(history)


def test_rectangle_clearance_is_the_distance_to_the_nearest_box():
    boxes = np.array([[0.0, 0.0, 1.0, 1.0], [3.0, 0.0, 4.0, 2.0]])
    points = np.array([[0.5, 0.5], [2.0, 0.5], [1.3, 1.4], [4.0, 3.0]])
    assert rectangle_clearance(points, boxes) == pytest.approx([0.0, 1.0, 0.5, 1.0])
    assert rectangle_clearance(points, np.zeros((0, 4))).tolist() == [math.inf] * 4


@pytest.mark.parametrize("count,seed", [(6, 0), (8, 2)])
def test_pedestrians_keep_their_clearance_over_a_long_rollout(apartment, count, seed):
    navmesh, rectangles = apartment
    s = OrcaSettings()
    crowd, robot, history = rollout(navmesh, rectangles, count, seed, 1000)  # 100 s
    xy = history[:, :, :2]
    pairs = np.hypot(*(xy[:, :, None] - xy[:, None]).transpose(3, 0, 1, 2))
    pairs[:, np.arange(count), np.arange(count)] = np.inf
    assert pairs.min() >= 0.97 * 2 * s.radius  # ORCA's spacing: 0.6 m between centres, within 3%
    walls = rectangle_clearance(xy.reshape(-1, 2), rectangles)
    assert walls.min() >= 0.99 * s.radius  # 0.3 m from every wall and piece of furniture
    robot_gap = np.hypot(*(xy - robot[:2]).transpose(2, 0, 1))
    assert robot_gap.min() >= 0.95 * (s.radius + 0.18)  # the (standing) robot is avoided
    assert (navmesh.island_of(history.reshape(-1, 3)) == 0).all()
    walked = np.hypot(*np.diff(xy, axis=0).transpose(2, 0, 1)).sum(axis=0)
    assert (walked > 15.0).all()  # 100 s at up to 0.5 m/s: everyone keeps walking to new goals


def test_pedestrians_walk_at_the_robot_speed_towards_their_waypoints(apartment):
    navmesh, rectangles = apartment
    crowd, _, history = rollout(navmesh, rectangles, 2, 5, 30)
    steps = np.hypot(*np.diff(history[:, :, :2], axis=0).transpose(2, 0, 1))
    assert steps.max() <= 0.5 * 0.1 + 1e-6  # never faster than max_speed
    assert np.median(steps) == pytest.approx(0.05, abs=1e-4)
    assert crowd.headings.shape == (2,) and np.isfinite(crowd.headings).all()


def test_the_same_rng_replays_bit_for_bit_and_another_does_not(apartment):
    navmesh, rectangles = apartment
    one = rollout(navmesh, rectangles, 4, 7, 200)[2]
    two = rollout(navmesh, rectangles, 4, 7, 200)[2]
    other = rollout(navmesh, rectangles, 4, 8, 200)[2]
    assert np.array_equal(one, two) and not np.array_equal(one, other)


def test_starts_keep_clear_of_the_robot_each_other_and_the_walls(apartment):
    navmesh, rectangles = apartment
    s = OrcaSettings()
    robot = np.array([1.0, 1.0, 0.0])
    for seed in range(5):
        crowd, _, history = rollout(navmesh, rectangles, 6, seed, 0, robot=robot)
        xy = history[0, :, :2]
        assert np.hypot(*(xy - robot[:2]).T).min() >= s.start_clearance
        assert rectangle_clearance(xy, rectangles).min() >= s.radius
        gaps = np.hypot(*(xy[:, None] - xy[None]).transpose(2, 0, 1)) + np.eye(6) * 9
        assert gaps.min() >= 2 * s.radius


def test_the_oracle_without_pedestrians_is_the_free_space_walk(apartment):
    navmesh, rectangles = apartment
    crowd = OrcaCrowd(navmesh, 0)
    start, goal = np.array([0.5, 0.5, 0.0]), np.array([6.5, 0.5, 0.0])  # a straight 6 m line along the wall
    crowd.reset(np.random.default_rng(0), start, 0, obstacles=rectangles)
    steps = crowd.oracle_steps(goal, 0.2, 500, 0.1)
    assert steps == 115  # (6 - 0.2) / 0.05 = 116 steps: index 115 (policies.envs.challenge.free_space_oracle_steps)
    assert crowd.oracle_steps(goal, 0.2, 50, 0.1) is None  # not there within 50 steps


def test_the_oracle_reruns_the_episode_without_touching_it(apartment):
    navmesh, rectangles = apartment
    crowd = OrcaCrowd(navmesh, 5)
    start, goal = np.array([0.5, 0.5, 0.0]), np.array([7.5, 5.5, 0.0])
    crowd.reset(np.random.default_rng(3), start, 0, obstacles=rectangles)
    alone = math.ceil((navmesh.geodesic_distance(start, goal) - 0.2) / 0.05) - 1  # walking alone
    steps = crowd.oracle_steps(goal, 0.2, 500, 0.1)
    assert steps is not None and steps >= alone - 10  # no faster than walking alone (corners cut: ~a few steps)
    assert crowd.oracle_steps(goal, 0.2, 500, 0.1) == steps  # deterministic
    after = []
    for _ in range(50):
        crowd.step(0.1, start[:2])
        after.append(crowd.positions.copy())
    fresh = OrcaCrowd(navmesh, 5)
    fresh.reset(np.random.default_rng(3), start, 0, obstacles=rectangles)
    for k in range(50):
        fresh.step(0.1, start[:2])
        assert np.array_equal(fresh.positions, after[k])


def test_bad_settings_and_calls_raise_crowd_errors(apartment):
    navmesh, rectangles = apartment
    with pytest.raises(CrowdError, match="radius"):
        OrcaSettings(radius=0.0)
    with pytest.raises(CrowdError, match="radiuss"):
        OrcaSettings.from_dict({"radiuss": 0.3})
    crowd = OrcaCrowd(navmesh, 2)
    with pytest.raises(CrowdError, match="reset"):
        crowd.step(0.1)
    with pytest.raises(CrowdError, match="Generator"):
        crowd.reset(0, np.zeros(3), 0, obstacles=rectangles)


def test_the_start_clearance_is_measured_from_the_robot_wherever_it_stands(apartment):
    """A robot far from the origin and a wide clearance: every start keeps it (a clearance measured
    from anywhere but the robot, e.g. a sign slip in one coordinate, lets starts crowd the robot)."""
    navmesh, rectangles = apartment
    settings = OrcaSettings(start_clearance=2.5)
    robot = np.array([6.5, 4.5, 0.0])
    for seed in range(3):
        xy = rollout(navmesh, rectangles, 6, seed, 0, robot=robot, settings=settings)[2][0, :, :2]
        assert np.hypot(*(xy - robot[:2]).T).min() >= 2.5


def test_each_pedestrian_walks_on_its_own_63_bit_seeded_stream(apartment):
    """reset draws one seed in [0, 2**63) per pedestrian: a narrower range would let streams repeat."""
    navmesh, rectangles = apartment
    for seed in range(3):
        crowd = rollout(navmesh, rectangles, 12, seed, 0)[0]
        seeds = [int(s) for s in crowd._seeds]
        assert len(set(seeds)) == 12 and max(seeds) >= 2**40 and min(seeds) >= 0


def test_a_one_point_path_is_redrawn_rather_than_leaving_a_pedestrian_without_waypoints(apartment, monkeypatch):
    """A goal drawn on the pedestrian's own spot gives a one-point path: the next goal is drawn."""
    navmesh, rectangles = apartment
    real, calls = navmesh.shortest_path, []

    def first_is_a_point(start, goal):
        calls.append(1)
        path = np.asarray(real(start, goal))
        return path[:1] if len(calls) == 1 else path

    monkeypatch.setattr(navmesh, "shortest_path", first_is_a_point)
    crowd = rollout(navmesh, rectangles, 1, 0, 0)[0]
    assert len(calls) >= 2 and len(crowd._run.waypoints[0]) >= 1


def test_stepping_before_reset_names_the_call_to_make():
    crowd = OrcaCrowd.__new__(OrcaCrowd)
    crowd._ready = False
    with pytest.raises(CrowdError, match=r"^OrcaCrowd\.step: call reset\(rng, agent_start\) first$"):
        crowd.step(0.1)


def test_orca_settings_check_and_keep_their_values():
    assert OrcaSettings(max_speed=1).max_speed == 1.0 and isinstance(OrcaSettings(max_speed=1).max_speed, float)
    with pytest.raises(CrowdError, match=r"OrcaSettings\.max_speed"):
        OrcaSettings(max_speed=0.0)
    with pytest.raises(CrowdError, match=r"OrcaSettings\.backoff_angle_deg"):
        OrcaSettings(backoff_angle_deg=0.0)  # a stop at any turn: refused (the range is open at 0)
    assert OrcaSettings(backoff_angle_deg=180.0).backoff_angle_deg == 180.0


def test_a_robot_start_off_the_navmesh_is_refused_naming_it(apartment):
    navmesh, rectangles = apartment
    with pytest.raises(
        CrowdError, match=r"^OrcaCrowd\.reset: agent_start \[50.0, 50.0, 0.0\] is not navigable; pass island=$"
    ):
        OrcaCrowd(navmesh, 2).reset(np.random.default_rng(0), np.array([50.0, 50.0, 0.0]), obstacles=rectangles)


def test_pedestrians_walking_a_ramp_stand_on_its_floor():
    """Heights follow the floor under each pedestrian (the nearest cell of its column), not a level."""
    from tests.meshes import scene_of

    rise = 1.0
    ramp = (np.array([[0, 0, 0], [6, 0, rise], [6, 4, rise], [0, 4, 0]], float), np.array([[0, 1, 2], [0, 2, 3]]))
    navmesh = build_navmesh(scene_of(ramp, name="ramp"))
    crowd = OrcaCrowd(navmesh, 3)
    crowd.reset(np.random.default_rng(0), np.array([1.0, 2.0, 1.0 / 6]), 0, obstacles=np.zeros((0, 4)))
    for _ in range(30):
        crowd.step(0.1, (1.0, 2.0))
        xyz = crowd.positions
        np.testing.assert_allclose(xyz[:, 2], xyz[:, 0] * rise / 6, atol=0.03)
