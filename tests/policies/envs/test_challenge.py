"""The iGibson 2021 challenge's SocialNav metrics: STL, PSC (0.5 m) and the score on hand-computed
episodes, SocialNavTask's use of the oracle, and NavEnv's SocialNav with ORCA pedestrians."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from policies.envs import NavEnv, NavEnvConfig
from policies.envs.challenge import ChallengeCamera, free_space_oracle_steps, psc, socialnav_score, stl
from policies.envs.tasks import SocialNavTask, StepFacts, TaskError
from scenekit.episodes import EpisodeSettings, PointNavEpisode
from scenekit.render.depth import DepthSensorSettings
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes


def step(geodesic, stopped=False, distance=math.inf):
    return StepFacts(stopped, False, False, geodesic, geodesic, 0.05, distance <= 0.3, distance)


def test_stl_weights_success_by_the_oracle_time():
    assert stl(1.0, 80, 100) == pytest.approx(0.8)  # the oracle took 80 steps, the robot 100
    assert stl(1.0, 120, 100) == 1.0  # faster than the oracle: clipped at 1
    assert stl(0.0, 80, 100) == 0.0  # a failure scores 0 whatever the time
    assert stl(1.0, 0, 1) == 0.0 and stl(1.0, 5, 0) == 0.0


def test_psc_counts_the_steps_inside_the_personal_space_over_the_step_limit():
    assert psc(0, 500) == 1.0
    assert psc(25, 500) == pytest.approx(0.95)  # 25 of the 500 allowed steps within 0.5 m


def test_the_socialnav_score_is_the_mean_of_stl_and_psc():
    assert socialnav_score(0.8, 0.95) == pytest.approx(0.875)
    assert socialnav_score(0.0, 1.0) == 0.5  # a failure that kept its distance


def test_the_free_space_oracle_walks_the_geodesic_at_the_pedestrian_speed():
    # 3.2 m at 0.05 m a step: within 0.2 m after 60 steps, i.e. in step index 59 (iGibson's count)
    assert free_space_oracle_steps(3.2, 0.2, 0.5, 0.1) == 59
    assert free_space_oracle_steps(3.21, 0.2, 0.5, 0.1) == 60
    assert free_space_oracle_steps(0.1, 0.2, 0.5, 0.1) == 0
    assert free_space_oracle_steps(0.2, 0.2, 0.5, 0.1) == 0  # starts on the success circle
    assert free_space_oracle_steps(0.25, 0.2, 0.5, 0.1) == 0  # one step gets there: index 0


def test_socialnav_task_reports_stl_psc_and_the_score_of_a_hand_computed_episode():
    task = SocialNavTask()
    task.begin(2.0, 2.0, 3)
    task.set_oracle_steps(30)
    distances = [1.0] * 10 + [0.45] * 5 + [0.6] * 24  # 5 steps inside the 0.5 m personal space
    for k, distance in enumerate(distances):
        task.step(step(2.0 - 0.05 * (k + 1), distance=distance))
    task.step(step(0.05, stopped=True, distance=2.0))  # step 40: stop within 0.2 m
    metrics = task.metrics()
    assert metrics["success"] == 1.0 and metrics["steps"] == 40.0
    assert metrics["psc"] == pytest.approx(1.0 - 5 / 500)
    assert metrics["stl"] == pytest.approx(30 / 40)
    assert metrics["socialnav_score"] == pytest.approx((0.75 + 0.99) / 2)


def test_socialnav_without_an_oracle_has_no_stl_and_bad_oracles_raise():
    task = SocialNavTask()
    task.begin(1.0, 1.0, 3)
    task.step(step(0.1, stopped=True, distance=2.0))
    assert "stl" not in task.metrics() and "psc" in task.metrics()
    with pytest.raises(TaskError, match="oracle steps"):
        task.set_oracle_steps(-1)


class _Ramps:
    """A fake depth source of 3 x 4 pixels: pixel (row r, column c) reads 10 r + c; records its calls."""

    settings = DepthSensorSettings(width=4, height=3, num_threads=1)

    def __init__(self):
        self.calls, self.closed = [], 0

    def render(self, position, yaw, actors=None):
        self.calls.append((tuple(position), yaw, actors))
        return (10.0 * np.arange(3)[:, None] + np.arange(4)[None, :]).astype(np.float32)

    def close(self):
        self.closed += 1


def test_the_challenge_camera_upsamples_bilinearly_and_holds_the_edge_pixels():
    camera = ChallengeCamera(_Ramps(), 8, 5)  # 4 -> 8 columns, 3 -> 5 rows
    image = camera.render(np.zeros(3), 0.0)
    assert image.shape == (5, 8) and image.dtype == np.float32
    # pixel centers aligned: output column k samples source column (k + 0.5) * 4 / 8 - 0.5, clamped to [0, 3]
    columns = np.clip((np.arange(8) + 0.5) * 0.5 - 0.5, 0.0, 3.0)
    rows = np.clip((np.arange(5) + 0.5) * 0.6 - 0.5, 0.0, 2.0)
    assert np.allclose(image, 10.0 * rows[:, None] + columns[None, :], atol=1e-5)
    assert image[0, 0] == 0.0 and image[-1, -1] == pytest.approx(23.0, abs=1e-5)


def test_the_challenge_camera_renders_each_frame_of_a_batch_with_its_own_pose_and_closes_its_source():
    source = _Ramps()
    camera = ChallengeCamera(source, 4, 3)
    frames = camera.render_batch([np.zeros(3), np.ones(3)], [0.5, 1.5], ["a", "b"])
    assert frames.shape == (2, 3, 4)
    assert source.calls == [((0.0, 0.0, 0.0), 0.5, "a"), ((1.0, 1.0, 1.0), 1.5, "b")]
    camera.render_batch([np.zeros(3)] * 2, [0.0, 0.0], actors="shared")
    assert [call[2] for call in source.calls[2:]] == ["shared", "shared"]
    camera.close()
    assert source.closed == 1
    ChallengeCamera(type("NoClose", (), {"settings": _Ramps.settings})(), 4, 3).close()  # nothing to close


# ------------------------------------------------------------------ in NavEnv
@pytest.fixture(scope="module")
def hall(tmp_path_factory):
    folder = tmp_path_factory.mktemp("socialnav")
    return folder, write_boxes(folder / "hall.ply", room(8.0, 6.0, inside=[(3.5, 2.5, 0.0, 4.5, 3.5, 0.8)]))


def env_config(hall, **changes) -> NavEnvConfig:
    folder, path = hall
    base = NavEnvConfig(
        scenes=(path,),
        navmesh_dir=str(folder / "navmeshes"),
        depth=DepthSensorSettings(width=16, height=16, num_threads=1),
        scene_up="z",
        episode_settings=EpisodeSettings(ratio_threshold=1.0),
        task="socialnav",
        pedestrians=4,
        pedestrian_model="orca",
    )
    return dataclasses.replace(base, **changes)


EPISODE = PointNavEpisode(
    "s", "hall.ply", np.array([1.0, 1.0, 0.0]), 0.0, np.array([7.0, 1.0, 0.0]), geodesic_distance=6.0
)


@pytest.mark.parametrize("sim", ["kinematic", "dynamic"])
def test_navenv_socialnav_with_orca_reports_the_challenge_metrics(hall, sim):
    env = NavEnv(env_config(hall, sim=sim))
    try:
        obs, info = env.reset(seed=4, options={"episode": EPISODE})
        first = info["pedestrian_positions"].copy()
        for _ in range(500):
            obs, _, terminated, truncated, info = env.step([1.0, 0.0])
            if terminated or truncated:
                break
        metrics = info["episode"]
        assert {"stl", "psc", "socialnav_score"} <= set(metrics)
        assert metrics["socialnav_score"] == pytest.approx(0.5 * (metrics["stl"] + metrics["psc"]))
        assert metrics["stl"] == 0.0  # driving ahead without stopping never succeeds
        assert not np.array_equal(first, info["pedestrian_positions"])  # they walk
        env.reset(seed=4, options={"episode": EPISODE})
        assert np.array_equal(first, env._crowd.positions)  # the same seed, the same pedestrians
    finally:
        env.close()


def test_navenv_socialnav_with_the_paper_walkers_uses_the_free_space_oracle(hall):
    env = NavEnv(env_config(hall, pedestrian_model="paper", pedestrians=0))
    try:
        env.reset(seed=0, options={"episode": EPISODE})
        assert env._oracle == free_space_oracle_steps(6.0, 0.2, 0.5, 0.1) == 115
        for _ in range(2):
            _, _, terminated, _, info = env.step([0.0, 0.0])
            break
        assert terminated and info["episode"]["stl"] == 0.0 and info["episode"]["socialnav_score"] == 0.5
    finally:
        env.close()
