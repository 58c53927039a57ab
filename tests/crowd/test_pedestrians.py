"""crowd.Crowd: episode endpoints, determinism, ping-pong motion against a step-by-step reference."""

import math

import numpy as np
import pytest
import trimesh

from crowd import Crowd, CrowdError, CrowdSettings
from scenekit.navmesh import build_navmesh
from scenekit.render.actors import ActorSet
from scenekit.robot import LOCOBOT, RobotError, RobotSpec
from scenekit.scene import Scene

START = np.array([2.0, 2.0, 0.0])  # agent start in the 8 x 8 room, meters


def boxes(name, parts) -> Scene:
    """A scene of axis-aligned boxes ((extents), (center)); floors are thin slabs with top at z = 0."""
    meshes = [trimesh.creation.box(extents=e).apply_translation(c) for e, c in parts]
    mesh = trimesh.util.concatenate(meshes)
    return Scene.from_arrays(mesh.vertices, mesh.faces, name)


def floor(sx, sy, cx, cy):
    return (sx, sy, 0.1), (cx, cy, -0.05)


@pytest.fixture(scope="module")
def room():
    """8 x 8 m floor (corner at the origin) with a 0.2 x 5 m wall from y = 1 to 6 at x = 4."""
    return build_navmesh(boxes("room", [floor(8, 8, 4, 4), ((0.2, 5.0, 1.0), (4.0, 3.5, 0.5))]))


@pytest.fixture(scope="module")
def corridor():
    """A 10 x 1.2 m corridor floor."""
    return build_navmesh(boxes("corridor", [floor(10, 1.2, 5, 0.6)]))


@pytest.fixture(scope="module")
def tiny():
    """A 2 x 2 m room: no two points are 3 m apart."""
    return build_navmesh(boxes("tiny", [floor(2.0, 2.0, 1.0, 1.0)]))


@pytest.fixture(scope="module")
def two_islands():
    """Two separate floors: 6 x 6 m (island 0) and 4 x 4 m (island 1), 1 m apart."""
    return build_navmesh(boxes("two", [floor(6, 6, 3, 3), floor(4, 4, 9, 2)]))


def path_length(path):
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def distance_to_polyline(points, path):
    """(m,) 3-D distance from each point to the polyline ``path`` (k, 3)."""
    a, b = path[:-1], path[1:]
    ab = b - a
    t = np.einsum("mkj,kj->mk", points[:, None] - a[None], ab) / np.einsum("kj,kj->k", ab, ab)
    closest = a[None] + np.clip(t, 0, 1)[..., None] * ab[None]
    return np.linalg.norm(closest - points[:, None], axis=2).min(axis=1)


def wrap(angle):
    return (np.asarray(angle) + math.pi) % (2 * math.pi) - math.pi


def reference_walk(path, speed, omega, dt, steps):
    """Step-by-step ping-pong written plainly (turn in place, then walk, leftover time carried).

    Returns (steps, 3) positions and (steps,) headings after each step.
    """

    def heading_to(p, q):
        return math.atan2(q[1] - p[1], q[0] - p[0])

    pos, target, direction = path[0].copy(), 1, 1
    heading, turn = heading_to(path[0], path[1]), 0.0
    positions, headings = [], []
    for _ in range(steps):
        budget = dt
        while budget > 0:
            if turn != 0.0:
                need = abs(turn) / omega
                if budget >= need:
                    heading, turn, budget = heading + turn, 0.0, budget - need
                else:
                    rotated = math.copysign(omega * budget, turn)
                    heading, turn, budget = heading + rotated, turn - rotated, 0.0
                continue
            gap = path[target] - pos
            dist = float(np.linalg.norm(gap))
            if budget * speed >= dist:
                pos, budget = path[target].copy(), budget - dist / speed
                if not 0 <= target + direction < len(path):
                    direction = -direction
                target += direction
                turn = float(wrap(heading_to(pos, path[target]) - heading))
                if abs(abs(turn) - math.pi) < 1e-9:  # turning back: counterclockwise
                    turn = math.pi
            else:
                pos, budget = pos + gap / dist * speed * budget, 0.0
        positions.append(pos.copy())
        headings.append(float(wrap(heading)))
    return np.array(positions), np.array(headings)


def expected_period(path, speed, omega):
    """Seconds of one full back-and-forth cycle: walking both ways plus every turn."""
    seg = np.diff(path, axis=0)
    heads = np.arctan2(seg[:, 1], seg[:, 0])
    interior = np.abs(wrap(np.diff(heads))).sum()
    return 2 * path_length(path) / speed + (2 * interior + 2 * math.pi) / omega


# ------------------------------------------------------------------------------ settings


def test_settings_defaults_are_the_papers():
    s = CrowdSettings()
    assert (s.min_endpoint_distance, s.relax_factor, s.min_start_clearance) == (3.0, 0.95, 0.5)
    assert (s.speed_factor_min, s.speed_factor_max, s.max_tries) == (0.9, 1.0, 200)
    assert (s.human_height, s.human_radius, s.collision_distance) == (1.7, 0.25, 0.3)
    assert s.collision_distance - LOCOBOT.radius == 0.12  # the pedestrian body the rule implies
    assert CrowdSettings.from_dict(s.to_dict()) == s


@pytest.mark.parametrize(
    "values, message",
    [
        ({"relax_factor": 0.0}, "relax_factor"),
        ({"relax_factor": 1.5}, "relax_factor"),
        ({"min_endpoint_distance": -1.0}, "min_endpoint_distance"),
        ({"speed_factor_min": 1.0, "speed_factor_max": 0.9}, "speed_factor_min"),
        ({"max_tries": 0}, "max_tries"),
        ({"max_tries": 2.5}, "max_tries"),
        ({"human_height": float("nan")}, "human_height"),
        ({"collision_distance": True}, r"CrowdSettings.collision_distance: expected a number in \(0, 10\], got True"),
        ({"min_relaxed_distance": 4.0}, "min_relaxed_distance"),
        (
            {"start_position": "middle"},
            r"CrowdSettings.start_position: expected one of \['endpoint', 'along_path'\], got 'middle'",
        ),
        ({"actor_shape": "robot"}, r"CrowdSettings.actor_shape: expected one of \['human', 'cylinder'\], got 'robot'"),
    ],
)
def test_bad_settings_raise_naming_the_field(values, message):
    with pytest.raises(CrowdError, match=message):
        CrowdSettings(**values)


def test_from_dict_rejects_unknown_keys_listing_the_valid_ones(tmp_path):
    with pytest.raises(
        CrowdError,
        match=r"CrowdSettings: unknown key\(s\) \['min_endpoint_distanse'\]; "
        r"valid keys: .*'min_endpoint_distance'",
    ):
        CrowdSettings.from_dict({"min_endpoint_distanse": 3.0})
    with pytest.raises(CrowdError, match="CrowdSettings: expected a mapping of CrowdSettings fields, got list"):
        CrowdSettings.from_dict([("max_tries", 5)])
    path = tmp_path / "crowd.yaml"
    path.write_text("min_endpoint_distance: 2.5\nmax_tries: 50\n")
    assert CrowdSettings.from_yaml(path) == CrowdSettings(min_endpoint_distance=2.5, max_tries=50)


# ------------------------------------------------------------------------------ episodes


def test_endpoints_are_3m_apart_clear_of_the_start_and_paths_are_shortest(room):
    crowd = Crowd(room, 12)
    crowd.reset(np.random.default_rng(1), START)
    assert crowd.endpoints.shape == (12, 2, 3) and len(crowd.paths) == 12
    for path, (a, b) in zip(crowd.paths, crowd.endpoints):
        assert path_length(path) >= 3.0
        assert room.geodesic_distance(a, b) == pytest.approx(path_length(path), abs=1e-9)
        assert min(np.hypot(*(a - START)[:2]), np.hypot(*(b - START)[:2])) >= 0.5
        assert np.all(room.is_navigable(path))
    assert any(len(p) >= 3 for p in crowd.paths)  # some walk around the wall
    assert np.all(np.hypot(*(crowd.positions - START)[:, :2].T) >= 0.5)


def test_pedestrians_stay_on_the_agents_island(two_islands):
    start = np.array([9.0, 2.0, 0.0])
    assert two_islands.island_of(start) == 1
    crowd = Crowd(two_islands, 6)
    crowd.reset(np.random.default_rng(0), start)
    assert crowd.island == 1
    assert np.all(two_islands.island_of(np.concatenate(crowd.paths)) == 1)
    crowd.reset(np.random.default_rng(0), start, island=0)
    assert np.all(two_islands.island_of(np.concatenate(crowd.paths)) == 0)


def test_speed_factors_lie_in_range_and_differ(room):
    crowd = Crowd(room, 18)
    crowd.reset(np.random.default_rng(2), START)
    assert np.all((crowd.speed_factors >= 0.9) & (crowd.speed_factors <= 1.0))
    assert len(np.unique(crowd.speed_factors)) == 18


def test_same_seed_gives_bit_identical_trajectories_and_other_seeds_differ(room):
    runs = []
    for seed in (7, 7, 8):
        crowd = Crowd(room, 6)
        crowd.reset(np.random.default_rng(seed), START, record=True)
        for _ in range(200):
            crowd.step(0.1)
        runs.append((crowd.history, crowd.headings.copy()))
    assert runs[0][0].shape == (201, 6, 3)
    assert np.array_equal(runs[0][0], runs[1][0]) and np.array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][0], runs[2][0])


@pytest.mark.parametrize("count", [0, 18, 30])
def test_any_count_works(room, count):
    crowd = Crowd(room, count)
    crowd.reset(np.random.default_rng(3), START)
    for _ in range(5):
        crowd.step(0.1)
    assert crowd.positions.shape == (count, 3) and crowd.headings.shape == (count,)
    assert crowd.speed_factors.shape == (count,) and len(crowd.paths) == count
    assert len(crowd.actors()) == 3 * count
    checker = crowd.collision_checker()
    checker.update(START[:2], crowd.positions[:, :2])
    collided, nearest, distances = checker.check()
    assert distances.shape == (count,) and (nearest == math.inf) == (count == 0)


def test_pedestrians_move_at_the_robots_speeds_and_collide_with_its_body(room):
    slow, fast = Crowd(room, 4), Crowd(room, 4, RobotSpec(max_linear_speed=1.0, max_angular_speed=math.pi))
    assert slow.robot is LOCOBOT
    slow.reset(np.random.default_rng(5), START)
    fast.reset(np.random.default_rng(5), START)
    assert all(np.array_equal(a, b) for a, b in zip(slow.paths, fast.paths))
    np.testing.assert_array_equal(slow.speed_factors, fast.speed_factors)
    np.testing.assert_allclose(fast.cycle_periods, slow.cycle_periods / 2, rtol=1e-12)  # twice as fast
    checker = slow.collision_checker()
    assert (checker.agent_radius, checker.agent_height, checker.collision_distance) == (0.18, 0.8, 0.3)
    wide = Crowd(room, 2, RobotSpec(radius=0.2, height=1.0)).collision_checker(backend="fcl")
    assert (wide.agent_radius, wide.agent_height, wide.collision_distance, wide.count) == (0.2, 1.0, 0.3, 2)
    assert wide.pedestrian_radius == pytest.approx(0.1)


class CountingNavMesh:
    """A navmesh that counts its shortest_path calls (one per endpoint try that is planned)."""

    def __init__(self, navmesh):
        self._navmesh, self.plans = navmesh, 0

    def __getattr__(self, name):
        return getattr(self._navmesh, name)

    def shortest_path(self, a, b):
        self.plans += 1
        return self._navmesh.shortest_path(a, b)


def test_a_tiny_room_relaxes_the_distance_and_returns(tiny):
    start = np.array([1.0, 1.0, 0.0])
    counting = CountingNavMesh(tiny)
    crowd = Crowd(counting, 5)
    crowd.reset(np.random.default_rng(0), start)
    # 3 m * 0.95^k reaches the 1 m floor after 22 too-short tries: far fewer than 5 x 200
    assert counting.plans <= 5 * 40
    for path, (a, b) in zip(crowd.paths, crowd.endpoints):
        assert 1.0 <= path_length(path) < 3.0  # relaxed to the 1 m floor, never below
        assert min(np.hypot(*(a - start)[:2]), np.hypot(*(b - start)[:2])) >= 0.5


def test_when_nothing_is_clear_of_the_start_pedestrians_stand_still(tiny):
    settings = CrowdSettings(min_start_clearance=5.0, max_tries=20)
    crowd = Crowd(tiny, 3, settings=settings)
    crowd.reset(np.random.default_rng(0), np.array([1.0, 1.0, 0.0]))
    assert all(len(p) == 1 for p in crowd.paths)
    before = crowd.positions.copy()
    crowd.step(0.1)
    assert np.array_equal(crowd.positions, before)
    assert np.all(tiny.is_navigable(crowd.positions))


def test_with_no_long_path_the_longest_found_is_used(corridor):
    settings = CrowdSettings(min_endpoint_distance=50.0, min_relaxed_distance=50.0, max_tries=10)
    crowd = Crowd(corridor, 2, settings=settings)
    crowd.reset(np.random.default_rng(0), np.array([5.0, 0.6, 0.0]))
    assert all(0.0 < path_length(p) < 10.0 for p in crowd.paths)


def test_bad_inputs_raise_crowd_errors(room):
    crowd = Crowd(room, 2)
    with pytest.raises(CrowdError, match="reset"):
        crowd.step(0.1)
    with pytest.raises(CrowdError, match="Generator"):
        crowd.reset(np.random.RandomState(0), START)
    with pytest.raises(CrowdError, match="not navigable"):
        crowd.reset(np.random.default_rng(0), np.array([-5.0, -5.0, 0.0]))
    with pytest.raises(CrowdError, match="agent_start"):
        crowd.reset(np.random.default_rng(0), [1.0, 2.0])
    with pytest.raises(CrowdError, match="island"):
        crowd.reset(np.random.default_rng(0), START, island=3)
    crowd.reset(np.random.default_rng(0), START)
    for dt in (0.0, -0.1, float("nan"), "0.1"):
        with pytest.raises(CrowdError, match="dt"):
            crowd.step(dt)
    with pytest.raises(CrowdError, match="count"):
        Crowd(room, -1)
    with pytest.raises(CrowdError, match="Crowd robot must be a scenekit RobotSpec, got float"):
        Crowd(room, 1, robot=0.5)
    with pytest.raises(RobotError, match=r"RobotSpec.max_linear_speed: expected a number in \(0, 5\], got 0.0"):
        Crowd(room, 1, robot=RobotSpec(max_linear_speed=0.0))


# ------------------------------------------------------------------------------ motion


@pytest.fixture(scope="module")
def walked(room):
    """12 pedestrians walked for 600 steps of 0.1 s, with history."""
    crowd = Crowd(room, 12)
    crowd.reset(np.random.default_rng(4), START, record=True)
    headings = [crowd.headings.copy()]
    for _ in range(600):
        crowd.step(0.1)
        headings.append(crowd.headings.copy())
    return crowd, crowd.history, np.array(headings)


def test_motion_matches_a_step_by_step_reference(walked):
    crowd, history, headings = walked
    for i, path in enumerate(crowd.paths):
        speed, omega = 0.5 * crowd.speed_factors[i], math.pi / 2 * crowd.speed_factors[i]
        ref_pos, ref_head = reference_walk(path, speed, omega, 0.1, 600)
        np.testing.assert_allclose(history[1:, i], ref_pos, atol=1e-9)
        np.testing.assert_allclose(wrap(headings[1:, i] - ref_head), 0.0, atol=1e-9)


def test_leftover_time_carries_across_waypoints_with_long_steps(room):
    crowd = Crowd(room, 8)
    crowd.reset(np.random.default_rng(5), START)
    for _ in range(10):
        crowd.step(2.7)  # several waypoints and turns within one step
    for i, path in enumerate(crowd.paths):
        f = crowd.speed_factors[i]
        ref_pos, ref_head = reference_walk(path, 0.5 * f, math.pi / 2 * f, 2.7, 10)
        np.testing.assert_allclose(crowd.positions[i], ref_pos[-1], atol=1e-9)
        assert abs(wrap(crowd.headings[i] - ref_head[-1])) < 1e-9


def test_never_leaves_the_path_nor_exceeds_its_speed(walked):
    crowd, history, _ = walked
    step = np.linalg.norm(np.diff(history, axis=0), axis=2)  # (T, n) meters per step
    limit = 0.5 * crowd.speed_factors * 0.1
    assert np.all(step <= limit + 1e-12)
    assert np.all(np.isclose(step, limit, rtol=0, atol=1e-12).any(axis=0))  # walks at full speed
    for i, path in enumerate(crowd.paths):
        assert distance_to_polyline(history[:, i], path).max() < 1e-9


def test_turns_in_place_at_the_angular_limit_and_lands_on_waypoints(walked):
    crowd, history, headings = walked
    turn = np.abs(wrap(np.diff(headings, axis=0)))  # (T, n) radians per step
    step = np.linalg.norm(np.diff(history, axis=0), axis=2)
    limit = math.pi / 2 * crowd.speed_factors * 0.1
    assert np.all(turn <= limit + 1e-12)
    for i, path in enumerate(crowd.paths):
        in_place = (step[:, i] == 0.0) & np.isclose(turn[:, i], limit[i], rtol=0, atol=1e-12)
        assert in_place.sum() >= 10  # at least the turns back at the two ends (pi each)
        for t in np.flatnonzero(in_place):  # while turning it stands exactly on a waypoint
            assert (history[t + 1, i] == path).all(axis=1).any()


def test_returns_to_its_start_after_a_full_cycle(room):
    crowd = Crowd(room, 4)
    crowd.reset(np.random.default_rng(6), START, record=True)
    start, heads = crowd.positions.copy(), crowd.headings.copy()
    for i, path in enumerate(crowd.paths):
        f = crowd.speed_factors[i]
        assert crowd.cycle_periods[i] == pytest.approx(expected_period(path, 0.5 * f, math.pi / 2 * f), rel=1e-12)
    one = Crowd(room, 1)
    one.reset(np.random.default_rng(6), START)
    period = one.cycle_periods[0]
    half = None
    for k in range(400):
        one.step(period / 400)
        if k == 199:
            half = one.positions[0].copy()
    np.testing.assert_allclose(one.positions[0], start[0], atol=1e-9)
    assert abs(wrap(one.headings[0] - heads[0])) < 1e-9
    assert np.linalg.norm(half - start[0]) > 1.0  # it went somewhere meanwhile


def test_along_path_starts_lie_on_the_path_clear_of_the_agent(room):
    settings = CrowdSettings(start_position="along_path")
    crowd = Crowd(room, 18, settings=settings)
    crowd.reset(np.random.default_rng(9), START)
    starts = crowd.positions
    assert np.all(np.hypot(*(starts - START)[:, :2].T) >= 0.5)
    for i, path in enumerate(crowd.paths):
        assert distance_to_polyline(starts[i : i + 1], path)[0] < 1e-9
    assert not np.allclose(starts, crowd.endpoints[:, 0])  # not every one at its first endpoint
    again = Crowd(room, 18, settings=settings)
    again.reset(np.random.default_rng(9), START)
    assert np.array_equal(again.positions, starts)


# ------------------------------------------------------------------------------ actors


def test_actors_are_standing_humans_at_the_positions(room):
    crowd = Crowd(room, 4)
    crowd.reset(np.random.default_rng(0), START)
    actors = crowd.actors()
    assert isinstance(actors, ActorSet) and actors.cylinder_count == 12
    np.testing.assert_array_equal(actors.cylinder_xy[::3], crowd.positions[:, :2])
    np.testing.assert_allclose(actors.z_high.reshape(4, 3).max(axis=1), crowd.positions[:, 2] + 1.7)
    assert actors.cylinder_radius.max() == pytest.approx(0.25)
    simple = Crowd(room, 4, settings=CrowdSettings(actor_shape="cylinder"))
    simple.reset(np.random.default_rng(0), START)
    assert simple.actors().cylinder_count == 4


def test_the_depth_sensor_sees_a_pedestrian(room):
    from scenekit.render.depth import DepthSensor, DepthSensorSettings

    scene = boxes("room", [floor(8, 8, 4, 4), ((0.2, 5.0, 1.0), (4.0, 3.5, 0.5))])
    sensor = DepthSensor(scene, DepthSensorSettings(width=32, height=32, num_threads=1))
    crowd = Crowd(room, 1)
    crowd.reset(np.random.default_rng(0), START)
    agent = crowd.positions[0] - np.array([1.5, 0.0, 0.0])  # 1.5 m behind it, looking along +x
    empty = sensor.render_meters(agent, 0.0)
    seen = sensor.render_meters(agent, 0.0, actors=crowd.actors())
    assert np.all(seen <= empty)
    center = (slice(14, 18), slice(14, 18))
    assert seen[center].max() < 1.5 and np.all(seen[center] < empty[center])


def test_actors_match_scenekits_human_and_cylinder_builders(room):
    for shape, build in (("human", ActorSet.from_humans), ("cylinder", ActorSet.from_cylinders)):
        crowd = Crowd(room, 5, settings=CrowdSettings(actor_shape=shape, human_height=1.6, human_radius=0.2))
        crowd.reset(np.random.default_rng(1), START)
        crowd.step(0.7)
        mine, theirs = crowd.actors(), build(crowd.positions[:, :2], crowd.positions[:, 2], 1.6, 0.2)
        for field in ("cylinder_xy", "cylinder_base_z", "cylinder_height", "cylinder_radius"):
            np.testing.assert_allclose(getattr(mine, field), getattr(theirs, field), rtol=0, atol=1e-12)


def test_in_a_room_smaller_than_a_meter_the_fallback_stands_at_the_farthest_draw():
    """Nothing is clear of the start and no draw is even 1 m away: the fallback still stands each
    pedestrian at the farthest point drawn (a fallback that only knows gaps above 1 m has none)."""
    small = build_navmesh(boxes("small", [floor(1.5, 1.5, 0.75, 0.75)]))
    start = np.array([0.75, 0.75, 0.0])
    crowd = Crowd(small, 3, settings=CrowdSettings(min_start_clearance=5.0, max_tries=20))
    crowd.reset(np.random.default_rng(0), start)
    gaps = np.hypot(*(crowd.positions - start)[:, :2].T)
    assert all(len(p) == 1 for p in crowd.paths)
    assert np.all(gaps < 1.0) and np.all(gaps > 0.3)  # the farthest of 40 uniform draws, not the start
