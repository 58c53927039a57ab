"""InteractiveNav: the disturbance metrics on hand-computed cases, object placement along the shortest
path, drawing the objects, and pushing them through pybullet in tiny hand-built scenes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from policies.envs import NavEnv, NavEnvConfig
from policies.envs.interactive import (
    CATALOG,
    InteractiveError,
    InteractiveSettings,
    in_view,
    object_actors,
)
from policies.envs.placement import place_objects, points_along
from policies.envs.tasks import (
    InteractiveNavTask,
    StepFacts,
    TaskSettings,
    dynamic_disturbance,
    effort_efficiency,
    interactive_navigation_score,
    kinematic_disturbance,
)
from scenekit.episodes import EpisodeSettings, PointNavEpisode
from scenekit.render.depth import DepthSensorSettings
from scenekit.robot import LOCOBOT, RobotSpec
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes

DEPTH = DepthSensorSettings(width=32, height=32, num_threads=1)
G = 9.8


# ------------------------------------------------------------------ metrics as pure functions
def test_kinematic_disturbance_of_one_object_moved_a_known_distance():
    # the robot (2.4 kg) drives 5 m, a cracker box (0.411 kg) moves 0.5 m: 12 / (12 + 0.2055)
    assert kinematic_disturbance(2.4, 5.0, 0.411 * 0.5) == pytest.approx(12.0 / 12.2055, rel=1e-12)
    assert kinematic_disturbance(2.4, 5.0, 0.0) == 1.0
    assert kinematic_disturbance(2.4, 0.0, 0.3) == 0.0  # only the object moved
    assert kinematic_disturbance(2.4, 0.0, 0.0) == 1.0  # nothing moved at all


def test_dynamic_disturbance_of_a_hand_built_force_history():
    forces = [0.0, 0.0, 5.0, 5.0, 10.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # N, 10 steps
    weight = 10 * 2.4 * G  # 235.2 N
    assert dynamic_disturbance(2.4, 10, sum(forces)) == pytest.approx(weight / (weight + 20.0), rel=1e-12)
    assert dynamic_disturbance(2.4, 10, 0.0) == 1.0
    assert dynamic_disturbance(2.4, 1, 2.4 * G) == pytest.approx(0.5)  # a force of the robot's weight


def test_effort_efficiency_is_the_mean_and_ins_the_balance_with_spl():
    assert effort_efficiency(0.9, 0.7) == pytest.approx(0.8)
    assert interactive_navigation_score(0.6, 0.8) == pytest.approx(0.7)
    assert interactive_navigation_score(0.6, 0.8, balance=1.0) == pytest.approx(0.6)


def test_the_task_accumulates_displacements_and_forces_into_the_metrics():
    task = InteractiveNavTask(TaskSettings())
    assert task.robot is LOCOBOT and task.robot.mass == 2.4
    task.begin(1.0, 1.0, 0, objects=3)
    script = [(0.95, 0.05, 0.0, 0.0), (0.90, 0.05, 0.2055, 4.0), (0.85, 0.05, 0.1, 6.0), (0.15, 0.0, 0.0, 0.0)]
    for k, (geodesic, travelled, displacement, force) in enumerate(script):
        task.step(
            StepFacts(
                k == 3,
                False,
                False,
                geodesic,
                geodesic,
                travelled,
                object_displacement=displacement,
                contact_force=force,
            )
        )
    metrics = task.metrics()
    kinematic = 2.4 * 0.15 / (2.4 * 0.15 + 0.3055)
    dynamic = 4 * 2.4 * G / (4 * 2.4 * G + 10.0)
    assert metrics["success"] == 1.0 and metrics["spl"] == 1.0  # stopped 0.15 m from the goal, path 0.15 <= 1
    assert metrics["kinematic_disturbance"] == pytest.approx(kinematic)
    assert metrics["dynamic_disturbance"] == pytest.approx(dynamic)
    assert metrics["effort_efficiency"] == pytest.approx((kinematic + dynamic) / 2)
    assert metrics["ins"] == pytest.approx(0.5 + 0.25 * (kinematic + dynamic))
    assert metrics["objects"] == 3.0 and metrics["contact_steps"] == 2.0
    assert metrics["object_mass_displacement"] == pytest.approx(0.3055)
    assert metrics["contact_force_sum"] == pytest.approx(10.0)


def test_a_heavier_robot_is_disturbed_less_by_the_same_push():
    light, heavy = (
        InteractiveNavTask(TaskSettings(), RobotSpec(mass=1.0)),
        InteractiveNavTask(TaskSettings(), RobotSpec(mass=10.0)),
    )
    for task in (light, heavy):
        task.begin(1.0, 1.0, 0)
        task.step(StepFacts(True, False, False, 1.0, 1.0, 0.5, object_displacement=0.2, contact_force=5.0))
    assert light.metrics()["effort_efficiency"] < heavy.metrics()["effort_efficiency"] < 1.0


# ------------------------------------------------------------------ settings and placement
def test_settings_list_the_valid_objects_and_keys():
    with pytest.raises(InteractiveError, match="valid: master_chef_can, cracker_box"):
        InteractiveSettings(objects=("cracker_box", "teapot"))
    with pytest.raises(
        InteractiveError,
        match=r"InteractiveSettings: unknown key\(s\) \['spacng'\]; "
        r"valid keys: .*'spacing', 'jitter'",
    ):
        InteractiveSettings.from_dict({"spacng": 0.5})
    with pytest.raises(InteractiveError, match="substeps"):
        InteractiveSettings(substeps=0)
    assert InteractiveSettings.from_dict({"objects": ["mug"], "jitter": 0.2}).objects == ("mug",)
    assert CATALOG["cracker_box"].half_extents == pytest.approx((0.08, 0.03, 0.105))
    assert CATALOG["tomato_soup_can"].shape == "cylinder" and CATALOG["tomato_soup_can"].mass == 0.349


def test_points_along_a_polyline_at_given_arc_lengths():
    path = np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0], [3.0, 4.0, 0.0]])
    points = points_along(path, [0.0, 0.5, 3.0, 4.0, 7.0, 9.0])
    assert points == pytest.approx(np.array([[0, 0, 0], [0.5, 0, 0], [3, 0, 0], [3, 1, 0], [3, 4, 0], [3, 4, 0]]))


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("interactive")
    return {
        "corridor": write_boxes(folder / "corridor.ply", room(8.0, 1.2)),
        "hall": write_boxes(folder / "hall.ply", room(6.0, 4.0, inside=[(2.5, 1.6, 0.0, 3.5, 2.4, 0.7)])),
        "folder": folder,
    }


def config(scenes, name="corridor", **interactive) -> NavEnvConfig:
    return NavEnvConfig(
        scenes=(scenes[name],),
        navmesh_dir=str(scenes["folder"] / "navmeshes"),
        depth=DEPTH,
        scene_up="z",
        episode_settings=EpisodeSettings(ratio_threshold=1.0),
        task="interactivenav",
        interactive=InteractiveSettings(**interactive),
    )


def corridor_episode(start_x, goal_x, y=0.6) -> PointNavEpisode:
    return PointNavEpisode(
        "push",
        "corridor.ply",
        np.array([start_x, y, 0.0]),
        0.0,
        np.array([goal_x, y, 0.0]),
        geodesic_distance=abs(goal_x - start_x),
    )


@pytest.fixture(scope="module")
def hall_env(scenes):
    env = NavEnv(config(scenes, "hall"))
    yield env
    env.close()


def test_placement_counts_keeps_navigable_objects_within_the_jitter_and_replays(hall_env):
    env = hall_env
    env.reset(seed=0)
    navmesh, episode = env.assets.navmesh, env.episode
    island = navmesh.island_of(episode.start_position)
    settings = InteractiveSettings()
    start_xy = episode.start_position[:2]
    runs = [
        place_objects(
            navmesh,
            episode.start_position,
            episode.goal_position,
            island,
            7.3,
            np.random.default_rng(seed),
            settings,
            start_xy,
            0.18,
        )
        for seed in (5, 5, 6)
    ]
    placement = runs[0]
    assert placement.candidates == int(7.3 / 0.5) == 14
    assert placement.candidates == len(placement.kinds) + placement.off_navmesh + placement.overlapping
    assert len(placement.kinds) >= 3
    path = navmesh.shortest_path(episode.start_position, episode.goal_position)
    points = points_along(path, 0.5 * (placement.index + 1))
    offset = placement.xy - points[:, :2]
    assert (np.abs(offset) <= 0.5).all() and np.abs(offset).max() > 0.1  # uniform in [-0.5, 0.5] per axis
    assert (navmesh.island_of(np.column_stack([placement.xy, points[:, 2]])) == island).all()
    radii = np.array([kind.footprint for kind in placement.kinds])
    assert (np.hypot(*(placement.xy - start_xy).T) >= 0.18 + radii + 0.01 - 1e-12).all()
    gaps = np.hypot(*(placement.xy[:, None] - placement.xy[None]).transpose(2, 0, 1)) - radii[:, None] - radii[None]
    assert (gaps[~np.eye(len(radii), dtype=bool)] >= 0.01 - 1e-12).all()
    assert ((placement.yaw >= 0) & (placement.yaw < 2 * math.pi)).all()
    same, other = runs[1], runs[2]
    assert np.array_equal(same.xy, placement.xy) and np.array_equal(same.yaw, placement.yaw)
    assert [k.name for k in same.kinds] == [k.name for k in placement.kinds]
    assert not (len(other.xy) == len(placement.xy) and np.array_equal(other.xy, placement.xy))


def test_without_jitter_the_objects_sit_every_half_meter_on_the_path(scenes):
    env = NavEnv(config(scenes, jitter=0.0))
    _, info = env.reset(options={"episode": corridor_episode(1.0, 6.3)})
    placement = env.objects.placement
    assert placement.candidates == 10 and len(placement.kinds) == 10  # int(5.3 / 0.5)
    assert placement.xy == pytest.approx(np.column_stack([1.0 + 0.5 * np.arange(1, 11), np.full(10, 0.6)]))
    assert info["object_positions"].shape == (10, 3)
    assert info["object_positions"][:, 2] == pytest.approx([kind.half_extents[2] for kind in placement.kinds], abs=1e-9)
    env.close()


# ------------------------------------------------------------------ drawing
def test_an_upright_box_is_drawn_exactly_and_a_fallen_can_as_its_bounding_box():
    yaw = 0.4
    upright = [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]
    lying = [0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4)]  # 90 degrees about y: axis along x
    actors = object_actors(
        [False, True],
        [[0.08, 0.03, 0.105], [0.033, 0.033, 0.0505]],
        [[1.0, 2.0, 0.105], [3.0, 0.0, 0.033]],
        [upright, lying],
        [0.5, 0.0],
    )
    assert actors.cylinder_count == 0 and actors.box_count == 2
    assert actors.box_center[0] == pytest.approx([1.0, 2.0, 0.605])
    assert actors.box_half_extents[0] == pytest.approx([0.08, 0.03, 0.105])
    assert actors.box_yaw[0] == pytest.approx(yaw)
    assert actors.box_half_extents[1] == pytest.approx([0.0505, 0.033, 0.033])  # along x: the can's half length
    standing = object_actors([True], [[0.033, 0.033, 0.0505]], [[3.0, 0.0, 0.0505]], [[0, 0, 0, 1.0]], [0.2])
    assert standing.cylinder_count == 1 and standing.cylinder_radius[0] == pytest.approx(0.033)
    assert standing.cylinder_base_z[0] == pytest.approx(0.2) and standing.cylinder_height[0] == pytest.approx(0.101)


def test_culling_keeps_what_the_camera_can_see():
    camera = DepthSensorSettings(width=32, height=24, hfov_deg=90.0, pitch_deg=-20.0, num_threads=1)
    centers = np.array([[2.0, 0.0, 0.1], [-1.0, 0.0, 0.1], [2.0, 2.5, 0.1], [2.0, 1.9, 0.1], [12.0, 0.0, 0.1]])
    keep = in_view(centers, np.full(5, 0.1), np.zeros(3), 0.0, camera)
    assert keep.tolist() == [True, False, False, True, False]  # ahead; behind; outside 45 deg; at the edge; past 10 m


def test_objects_are_visible_to_the_depth_camera_and_culling_changes_no_pixel(scenes):
    low = dataclasses.replace(DEPTH, sensor_height=0.1)  # level at 10 cm: the middle row meets the boxes
    env = NavEnv(dataclasses.replace(config(scenes, jitter=0.0, objects=("cracker_box",)), depth=low))
    obs, info = env.reset(options={"episode": corridor_episode(1.0, 3.6)})
    static = env.assets.depth.render(info["position"], 0.0)
    box = CATALOG["cracker_box"]
    seen = obs["depth"][0, 16, 16] * 10.0
    assert static[16, 16] > 0.3 and (obs["depth"][0] <= static + 1e-6).all()  # the floor 3.2 m ahead
    assert 0.5 - box.footprint - 1e-3 <= seen <= 0.5 - 0.03 + 1e-3  # the first box's face, 0.5 m ahead
    rng = np.random.default_rng(3)
    for _ in range(30):
        obs, *_, info = env.step(rng.uniform(-1, 1, 2))
        full = env.assets.depth.render(info["position"], info["yaw"], env.objects.actors())
        assert np.array_equal(obs["depth"][0], full)
        if env._done:
            break
    env.close()


# ------------------------------------------------------------------ pushing
def test_driving_into_an_object_pushes_it_forward_upright_and_clear_of_the_walls(scenes):
    env = NavEnv(config(scenes, jitter=0.0))
    _, info = env.reset(options={"episode": corridor_episode(1.0, 2.1)})  # two objects, at x = 1.5 and 2.0
    before = info["object_positions"]
    forces, moved = [], []
    for _ in range(16):  # 0.8 m straight ahead
        _, _, _, _, info = env.step([1.0, 0.0])
        forces.append(info["object_contact_force"])
        moved.append(info["object_displacement"])
        agent = env.objects.agent
        _, quaternion = env.objects._client.getBasePositionAndOrientation(agent)
        assert quaternion[0] == quaternion[1] == 0.0  # upright (the pose is reset after each step)
        assert env.world.clearance(info["position"][:2]) > -1e-3 and env.proxy.on_island(*info["position"][:2])
    after = info["object_positions"]
    assert after[0, 0] > before[0, 0] + 0.2  # pushed ahead
    assert abs(after[0, 1] - 0.6) < 0.4  # still in the corridor
    assert max(forces) > 0.0 and sum(moved) > 0.0
    assert info["position"][0] > 1.5  # the agent got through the object's old place
    env.close()


def test_a_wall_stops_a_pushed_object(scenes):
    env = NavEnv(config(scenes, jitter=0.0, objects=("cracker_box",)))
    env.reset(options={"episode": corridor_episode(6.6, 7.2)})  # one box at x = 7.1, the end wall at x = 8
    for _ in range(40):
        _, _, _, _, info = env.step([1.0, 0.0])
    actors = env.objects.actors()
    (hx, hy, _), yaw = actors.box_half_extents[0], actors.box_yaw[0]
    front = actors.box_center[0, 0] + hx * abs(math.cos(yaw)) + hy * abs(math.sin(yaw))
    assert 8.0 - 0.05 < front <= 8.0 + 0.01  # pushed to the wall, not through it
    assert info["position"][0] <= 8.0 - 0.18 + 1e-3
    env.close()


def test_away_from_the_objects_the_physics_is_not_stepped(scenes):
    env = NavEnv(config(scenes, jitter=0.0))
    _, info = env.reset(options={"episode": corridor_episode(4.0, 6.1, y=0.6)})
    before = info["object_positions"]
    for _ in range(10):  # backwards, away from the objects ahead
        _, _, _, _, info = env.step([-1.0, 0.0])
        assert not env._push.simulated and info["object_contact_force"] == 0.0
    assert np.array_equal(info["object_positions"], before)
    env.close()


def test_episode_metrics_are_present_and_within_0_and_1(hall_env):
    rng = np.random.default_rng(0)
    keys = ("kinematic_disturbance", "dynamic_disturbance", "effort_efficiency", "ins")
    for seed in (1, 2):
        obs, info = hall_env.reset(seed=seed)
        for _ in range(500):  # towards the goal along the observed heading, with noise
            heading = math.atan2(obs["state"][2], obs["state"][1])
            action = [1.0, float(np.clip(2.0 * heading + rng.normal(0, 0.3), -1, 1))]
            obs, _, terminated, truncated, info = hall_env.step([0.0, 0.0] if obs["state"][0] < 0.15 else action)
            if terminated or truncated:
                break
        metrics = info["episode"]
        assert all(0.0 <= metrics[key] <= 1.0 for key in keys)
        assert metrics["ins"] == pytest.approx(0.5 * metrics["spl"] + 0.5 * metrics["effort_efficiency"])
        assert metrics["objects"] == len(hall_env.objects.placement.kinds)


def test_the_same_seed_replays_objects_and_physics_bit_for_bit(scenes):
    cfg = config(scenes, "hall")
    actions = np.random.default_rng(4).uniform(-0.2, 1.0, (60, 2))

    def run(env, seed):
        obs, info = env.reset(seed=seed)
        out = [(obs["depth"], info["object_positions"])]
        for a in actions:
            obs, _, terminated, truncated, info = env.step(a)
            out.append((obs["depth"], info["object_positions"]))
            if terminated or truncated:
                break
        return out

    fresh = run(NavEnv(cfg), 8)
    reused = NavEnv(cfg)
    run(reused, 9)
    again = run(reused, 8)
    assert len(fresh) == len(again) > 10
    assert all(np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1]) for a, b in zip(fresh, again))


def test_the_config_carries_the_interactive_section_and_pointnav_has_no_objects(scenes):
    cfg = dataclasses.replace(config(scenes, spacing=1.0, objects=("mug", "bowl")))
    assert NavEnvConfig.from_dict(cfg.to_dict()) == cfg
    assert NavEnvConfig.from_dict({"task": "interactivenav", "interactive": {"substeps": 4}}).interactive.substeps == 4
    env = NavEnv(dataclasses.replace(cfg, task="pointnav"))
    _, info = env.reset(options={"episode": corridor_episode(1.0, 6.0)})
    _, _, _, _, info = env.step([1.0, 0.0])
    assert env.objects is None and "object_positions" not in info
