"""The ``--sim dynamic`` robot: velocity tracking and turning in place on a flat floor, walls that stop
it (no passing through, no sliding), bit-identical replay, the challenge camera, and NavEnv's use of it."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from policies.envs import NavEnv, NavEnvConfig, NavEnvError
from policies.envs.challenge import CHALLENGE_CAMERA, ChallengeCamera
from policies.envs.dynamic_robot import DynamicRobotError, DynamicRobotSettings, wheel_targets
from policies.envs.dynamic_world import EMPTY_PLACEMENT, DynamicWorld
from policies.envs.proxy import build_collision_proxy
from scenekit.episodes import EpisodeSettings, PointNavEpisode
from scenekit.navmesh import build_navmesh
from scenekit.render.depth import DepthSensorSettings
from scenekit.scene import load_scene
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes

DEPTH = DepthSensorSettings(width=32, height=32, num_threads=1)
EASY = EpisodeSettings(ratio_threshold=1.0)
#: Tracking tolerance: the measured speed after the first second is within 2% of the command.
TRACKING = 0.02


@pytest.fixture(scope="module")
def hall(tmp_path_factory):
    """A 10 x 6 m empty room: its island, proxy and a DynamicWorld on it."""
    path = write_boxes(tmp_path_factory.mktemp("hall") / "hall.ply", room(10.0, 6.0))
    scene = load_scene(path, up="z")
    navmesh = build_navmesh(scene)
    proxy = build_collision_proxy(scene, navmesh, 0)
    world = DynamicWorld()
    world.use(proxy)
    yield proxy, world
    world.close()


def drive(world, start, yaw, linear, angular, steps):
    """(steps + 1, 3) poses (x, y, yaw): the robot reset at rest at ``start`` facing ``yaw``, then driven."""
    world.reset(EMPTY_PLACEMENT, start, yaw)
    poses = [(start[0], start[1], yaw)]
    for _ in range(steps):
        xy, yaw, _, _ = world.drive(linear, angular)
        poses.append((xy[0], xy[1], yaw))
    return np.array(poses)


def test_wheel_targets_follow_the_differential_drive_formula():
    s = DynamicRobotSettings()
    left, right = wheel_targets(0.5, 0.0, s)
    assert left == right == pytest.approx(-0.5 / 0.038)  # wheel frames' z points left: forward is negative
    left, right = wheel_targets(0.0, 1.0, s)
    assert left == pytest.approx(0.115 / 0.038) and right == pytest.approx(-0.115 / 0.038)


def test_settings_reject_bad_values_and_unknown_keys():
    with pytest.raises(DynamicRobotError, match="substeps"):
        DynamicRobotSettings(substeps=0)
    with pytest.raises(DynamicRobotError, match="max_wheel_torque"):
        DynamicRobotSettings(max_wheel_torque=-1.0)
    with pytest.raises(DynamicRobotError, match="wheel_radiu"):
        DynamicRobotSettings.from_dict({"wheel_radiu": 0.04})
    with pytest.raises(DynamicRobotError, match="no mass for the chassis"):
        DynamicRobotSettings(mass=0.5)


def test_on_a_flat_floor_it_tracks_a_commanded_velocity(hall):
    _, world = hall
    poses = drive(world, (2.0, 3.0), 0.0, 0.4, 0.0, 30)  # 3 s at 0.4 m/s along +x
    speeds = np.hypot(*np.diff(poses[:, :2], axis=0).T) / 0.1
    assert speeds[0] < 0.4 * 0.9  # it accelerates: the wheels' torque is limited
    assert np.abs(speeds[10:] - 0.4).max() <= TRACKING * 0.4
    assert np.abs(poses[:, 1] - 3.0).max() < 1e-3 and np.abs(poses[:, 2]).max() < 1e-3  # straight
    assert world.velocity[0] == pytest.approx(0.4, rel=TRACKING)


def test_it_tracks_a_curve_and_rotates_in_place(hall):
    _, world = hall
    poses = drive(world, (5.0, 3.0), 0.0, 0.0, math.pi / 2, 30)
    rates = np.remainder(np.diff(poses[:, 2]), 2 * math.pi) / 0.1
    assert np.abs(rates[10:] - math.pi / 2).max() <= TRACKING * math.pi / 2
    assert np.hypot(poses[:, 0] - 5.0, poses[:, 1] - 3.0).max() < 0.01  # turns on the spot
    poses = drive(world, (5.0, 1.5), 0.0, 0.3, 0.5, 40)  # an arc of radius 0.6 m
    tail = poses[15:]
    center = np.array([5.0, 1.5 + 0.6])  # starting at rest along +x, the arc bends left
    radii = np.hypot(tail[:, 0] - center[0], tail[:, 1] - center[1])
    assert np.abs(np.diff(tail[:, 2])).mean() / 0.1 == pytest.approx(0.5, rel=TRACKING)
    assert radii.std() < 0.01 and radii.mean() == pytest.approx(0.6, abs=0.05)


def test_a_wall_stops_it_without_passing_through_or_sliding(hall):
    proxy, world = hall
    # the wall at y = 6: the island's edge is near y = 6 - 0.18; drive at 45 degrees into it
    world.reset(EMPTY_PLACEMENT, (4.0, 5.0), math.pi / 4)
    contact = None
    poses = []
    for step in range(60):
        xy, yaw, collided, _ = world.drive(0.5, 0.0)
        poses.append((xy[0], xy[1], yaw))
        if collided and contact is None:
            contact = step
    poses = np.array(poses)
    assert contact is not None and contact < 40
    r = proxy.rectangles
    edge = r[(r[:, 1] > 5.0) & (r[:, 0] < 4.0) & (r[:, 2] > 6.0), 1].min()  # the wall's proxy box
    assert poses[:, 1].max() <= edge - 0.18 + 0.005  # the body never enters the wall (5 mm contact slop)
    after = poses[contact + 5 :]
    # pressed against the wall the kinematic agent slides along it at 0.5 cos 45 = 0.35 m/s (1.05 m in
    # these 3 s); this one stays put, turning towards the wall as its wheels push (a few cm of rolling
    # contact while it turns)
    assert np.ptp(after[:, 0]) < 0.06 and np.ptp(after[:, 1]) < 0.01
    assert after[-1, 2] > after[0, 2] + 0.2


def test_an_episode_replays_bit_for_bit_whatever_ran_before(hall):
    _, world = hall
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (40, 2)) * [0.5, math.pi / 2]

    def episode():
        world.reset(EMPTY_PLACEMENT, (3.0, 2.0), 0.3)
        return np.array([(*world.drive(v, w)[0], world.yaw) for v, w in actions])

    first = episode()
    world.reset(EMPTY_PLACEMENT, (8.0, 4.0), 2.0)
    for _ in range(25):
        world.drive(0.5, 0.7)  # something else in between
    assert np.array_equal(first, episode())


def test_the_challenge_camera_resizes_the_challenge_view():
    assert (CHALLENGE_CAMERA.width, CHALLENGE_CAMERA.height) == (160, 90)
    assert CHALLENGE_CAMERA.vfov_deg == pytest.approx(42.5, abs=1e-6)
    assert CHALLENGE_CAMERA.hfov_deg == pytest.approx(69.3, abs=0.1)  # Parameters.md: 69.4
    assert (CHALLENGE_CAMERA.pitch_deg, CHALLENGE_CAMERA.min_depth, CHALLENGE_CAMERA.max_depth) == (-20.0, 0.1, 10.0)

    class Ramp:  # a fake source: depth grows to the right
        settings = CHALLENGE_CAMERA

        def render(self, position, yaw, actors=None):
            return np.tile(np.linspace(0.0, 1.0, 160, dtype=np.float32), (90, 1))

    camera = ChallengeCamera(Ramp(), 32, 24)
    image = camera.render(np.zeros(3), 0.0)
    assert image.shape == (24, 32) and image.dtype == np.float32
    assert np.all(np.diff(image[0]) > 0) and np.ptp(image[:, 5]) == 0.0
    assert image[0, 0] == pytest.approx((2.5 - 0.5) / 159, abs=1e-6)  # column 0 of 32 samples source 2.0
    noisy = ChallengeCamera(Ramp(), 160, 90, noise_rate=0.5)
    noisy.rng = np.random.default_rng(1)
    dropped = (noisy.render(np.zeros(3), 0.0) == 0.0).mean()
    assert 0.45 < dropped < 0.55


# ------------------------------------------------------------------ in NavEnv
@pytest.fixture(scope="module")
def corridor(tmp_path_factory):
    folder = tmp_path_factory.mktemp("corridor")
    return folder, write_boxes(folder / "corridor.ply", room(8.0, 1.2))


def env_config(corridor, **changes) -> NavEnvConfig:
    folder, path = corridor
    base = NavEnvConfig(
        scenes=(path,),
        navmesh_dir=str(folder / "navmeshes"),
        depth=DEPTH,
        scene_up="z",
        episode_settings=EASY,
        sim="dynamic",
    )
    return dataclasses.replace(base, **changes)


EPISODE = PointNavEpisode(
    "e", "corridor.ply", np.array([1.0, 0.6, 0.0]), 0.0, np.array([6.0, 0.6, 0.0]), geodesic_distance=5.0
)


def test_navenv_drives_the_dynamic_robot_with_the_same_reward_and_observations(corridor):
    env = NavEnv(env_config(corridor))
    try:
        obs, _ = env.reset(options={"episode": EPISODE})
        assert obs["depth"].shape == (1, 32, 32)
        rewards = []
        for _ in range(30):
            obs, reward, terminated, truncated, info = env.step([1.0, 0.0])
            rewards.append(reward)
        x = info["position"][0]
        assert 2.3 < x < 2.5  # 3 s at 0.5 m/s less the acceleration (the kinematic agent: exactly 2.5)
        assert obs["state"][0] == pytest.approx(6.0 - x, abs=1e-4)  # egomotion is the actual motion
        assert sum(rewards) == pytest.approx((5.0 - (6.0 - x)) - 30 * 0.002, abs=1e-3)
        for _ in range(5):  # the stop box ends the episode as in the kinematic simulator
            obs, reward, terminated, truncated, info = env.step([0.0, 0.0])
            break
        assert terminated and info["termination"] == "stopped_far"
    finally:
        env.close()


def test_navenv_replays_a_seed_bit_for_bit_with_the_challenge_camera(corridor):
    config = env_config(corridor, camera="challenge", depth_noise=0.05)
    actions = np.random.default_rng(2).uniform(-1, 1, (25, 2))
    actions[:, 0] = np.abs(actions[:, 0]) + 0.2

    def rollout(env):
        obs, _ = env.reset(seed=11)
        frames, poses = [obs["depth"]], []
        for action in actions:
            obs, _, terminated, truncated, info = env.step(action)
            frames.append(obs["depth"])
            poses.append([*info["position"], info["yaw"]])
            if terminated or truncated:
                break
        return np.stack(frames), np.array(poses)

    one, two = NavEnv(config), NavEnv(config)
    try:
        first = rollout(one)
        one.reset(seed=5)
        for _ in range(10):
            one.step([1.0, 0.3])
        again = rollout(one)
        other = rollout(two)
    finally:
        one.close()
        two.close()
    for a, b in ((first, again), (first, other)):
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    assert (first[0] == 0.0).any()  # the depth noise drops pixels


def test_navenv_rejects_an_unknown_motion_model(corridor):
    with pytest.raises(NavEnvError, match="sim must be one of kinematic, dynamic"):
        env_config(corridor, sim="habitat")
    with pytest.raises(NavEnvError, match="camera must be one of config, challenge"):
        env_config(corridor, camera="d435")
    roundtrip = NavEnvConfig.from_dict(env_config(corridor, dynamic=DynamicRobotSettings(substeps=8)).to_dict())
    assert roundtrip.sim == "dynamic" and roundtrip.dynamic.substeps == 8


def test_nav_env_config_and_the_run_config_select_the_igibson_side(corridor):
    from policies.config import RunConfig, TrainConfig
    from policies.envs.interactive import CHALLENGE_OBJECTS, CLUTTER
    from policies.envs.scenes import SceneSet, nav_env_config
    from policies.errors import ConfigError

    folder, path = corridor
    scenes = SceneSet("corridor", "corridor", "train", ("corridor",), (path,), str(folder / "navmeshes"))
    kinematic = nav_env_config(scenes, "interactivenav", 64, 0)
    assert (kinematic.sim, kinematic.camera, kinematic.pedestrian_model) == ("kinematic", "config", "paper")
    assert kinematic.interactive.objects == CLUTTER and kinematic.interactive.placement == "filter"
    dynamic = nav_env_config(scenes, "interactivenav", 64, 0, sim="dynamic", pedestrian_model="orca")
    assert (dynamic.sim, dynamic.camera, dynamic.pedestrian_model) == ("dynamic", "challenge", "orca")
    assert dynamic.interactive.objects == CHALLENGE_OBJECTS and dynamic.interactive.placement == "retry"
    assert (dynamic.depth.width, dynamic.depth.height) == (64, 64)  # the policy's input size, unchanged
    train = TrainConfig().to_dict()
    run = RunConfig.from_dict(
        {"train": train, "preset": train["model"]["preset"], "sim": "dynamic", "pedestrian_model": "orca"}
    )
    assert (run.sim, run.pedestrian_model) == ("dynamic", "orca")
    with pytest.raises(ConfigError, match="unknown sim 'habitat'; valid: kinematic, dynamic"):
        RunConfig.from_dict({"train": train, "preset": train["model"]["preset"], "sim": "habitat"})


@pytest.mark.slow
def test_training_envs_step_the_dynamic_robot_and_orca_pedestrians_in_workers_as_in_process(corridor):
    import torch

    from policies.envs.factory import ShardedEnvFactory
    from policies.envs.vec_env import VecNavEnv

    config = env_config(corridor, task="socialnav", pedestrians=2, pedestrian_model="orca", camera="challenge")
    runs = []
    for workers in (2, 0):
        with VecNavEnv(ShardedEnvFactory(config, 0, 2), num_envs=2, num_workers=workers, seed=3) as env:
            steps = [env.step(torch.tensor([[1.0, 0.2], [0.6, -0.4]])) for _ in range(6)]
            obs, _, dones, extras = env.step(torch.zeros(2, 2))  # stop: both episodes end
            assert dones.tolist() == [True, True] and {"stl", "psc", "socialnav_score"} <= set(extras["log"])
            runs.append([*steps, (obs, None, dones, extras)])
    for (obs, _, dones, _), (obs0, _, dones0, _) in zip(*runs):
        assert torch.equal(obs["depth"], obs0["depth"]) and torch.equal(obs["state"], obs0["state"])
        assert torch.equal(dones, dones0)
