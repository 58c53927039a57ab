"""scenekit.robot (the one RobotSpec) and scenekit.seeding (every seed recipe, pinned)."""

import math

import numpy as np
import pytest

from scenekit import seeding
from scenekit.navmesh import NavMeshSettings
from scenekit.robot import LOCOBOT, RobotError, RobotSpec


def test_locobot_is_the_papers_robot():
    assert (LOCOBOT.radius, LOCOBOT.height) == (0.18, 0.8)
    assert LOCOBOT.max_linear_speed == 0.5 and LOCOBOT.max_angular_speed == pytest.approx(math.radians(90))
    assert LOCOBOT.mass == 2.4 and LOCOBOT.camera_height == 0.88


def test_robot_fields_are_range_checked_and_round_trip():
    with pytest.raises(RobotError, match=r"RobotSpec\.radius: expected a number in \(0, 5\], got -0.1"):
        RobotSpec(radius=-0.1)
    with pytest.raises(RobotError, match="camera_pitch_deg"):
        RobotSpec(camera_pitch_deg=120)
    with pytest.raises(RobotError, match=r"unknown key\(s\) \['radus'\]"):
        RobotSpec.from_dict({"radus": 0.2})
    robot = RobotSpec(radius=0.25, mass=5)
    assert RobotSpec.from_dict(robot.to_dict()) == robot and isinstance(robot.mass, float)


def test_the_navmesh_defaults_are_the_robots():
    assert NavMeshSettings().agent_radius == LOCOBOT.radius
    big = NavMeshSettings.for_robot(RobotSpec(radius=0.3, height=1.2))
    assert (big.agent_radius, big.agent_height) == (0.3, 1.2)


def test_seed_recipes_are_pinned():
    """Changing a recipe changes every seeded result: these values must never move."""
    ss = np.random.SeedSequence
    assert seeding.derive_seed(3, 1, 2) == int(ss([3, 1, 2]).generate_state(2, np.uint64)[0] >> np.uint64(1))
    assert seeding.environment_seed(5, 1) == seeding.derive_seed(5, seeding.ENVIRONMENT_STREAM, 1)
    assert seeding.training_episode_seed(7, 2, 9) == seeding.derive_seed(7, 2, 9)
    assert seeding.env_shard_seed(7, 2) == seeding.derive_seed(7, 2)
    assert seeding.procgen_scene_seed(0, 1) == int(ss([0, 1]).generate_state(1, np.uint64)[0])
    state = ss([4, 6]).generate_state(2, np.uint32)
    assert seeding.evaluation_episode_seed(4, 6) == ((int(state[0]) << 31) ^ int(state[1])) & (2**63 - 1)
    for value in (
        seeding.derive_seed(0),
        seeding.evaluation_episode_seed(0, 0),
        seeding.training_episode_seed(1, 2, 3),
    ):
        assert 0 <= value < 2**63


def test_episode_streams_are_independent_and_repeatable():
    draws = {
        stream: seeding.episode_stream_rng(1, "apt_000", 4, stream).random(3) for stream in seeding.EPISODE_STREAMS
    }
    again = seeding.episode_stream_rng(1, "apt_000", 4, "pedestrians").random(3)
    assert np.array_equal(draws["pedestrians"], again)
    assert len({tuple(v) for v in draws.values()}) == len(draws)
    other_scene = seeding.episode_stream_rng(1, "apt_001", 4, "episode").random(3)
    assert not np.array_equal(draws["episode"], other_scene)
    a, b = seeding.scene_schedule_rng(2, 0).permutation(10), seeding.scene_schedule_rng(2, 1).permutation(10)
    assert not np.array_equal(a, b) and np.array_equal(a, seeding.scene_schedule_rng(2, 0).permutation(10))


def test_the_augment_seed_defaults_to_rank_0_at_update_0():
    assert seeding.augment_seed(7) == seeding.augment_seed(7, 0, 0) != seeding.augment_seed(7, 0, 1)


def test_each_scene_gets_its_own_episode_generation_stream():
    draws = {name: seeding.episode_generation_rng(3, name).integers(2**62, size=4).tolist() for name in "ab"}
    assert draws["a"] == seeding.episode_generation_rng(3, "a").integers(2**62, size=4).tolist()
    assert draws["a"] != draws["b"]
    assert draws["a"] == np.random.default_rng(seeding.scene_sequence(3, "a")).integers(2**62, size=4).tolist()
