"""Every reward / episode-end setting reaches the reward on its own, and the reward follows the geodesic.

Several settings share a default (``backward_penalty`` and ``collision_penalty`` are both 0.02;
``NavEnvConfig.step_seconds`` and ``stop_threshold`` are both 0.1), so tests that use the defaults
cannot tell them apart: a swap of two such settings in the code passes them. Here every setting is
given a non-default value distinct from every other (:data:`CUSTOM`), and each reward term is checked
against its own weight, on scripted task facts and on a NavEnv in tiny hand-built scenes. The reward's
distance term is checked to be the change of the geodesic distance, in a room where a wall makes the
geodesic about twice the euclidean distance.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from policies.envs import NavEnv, NavEnvConfig
from policies.envs.tasks import TASKS, StepFacts, TaskSettings, make_task
from scenekit.episodes import EpisodeSettings, PointNavEpisode
from scenekit.render.depth import DepthSensorSettings
from tests.meshes import room_boxes as room
from tests.meshes import write_boxes

#: Every TaskSettings field off its default, and the reward weights pairwise distinct.
CUSTOM = TaskSettings(
    success_radius=0.27,
    max_steps=37,
    slack_penalty=0.003,
    backward_penalty=0.031,
    collision_penalty=0.047,
    success_reward=7.5,
    personal_space=0.6,
    end_on_pedestrian_collision=False,
)
STEP_SECONDS = 0.08  # NavEnvConfig default 0.1, the same as stop_threshold's
STOP_THRESHOLD = 0.13
STEP_LENGTH = 0.5 * STEP_SECONDS  # full forward speed (LoCoBot 0.5 m/s) for one step, m
REWARD_TASKS = ("pointnav", "socialnav")  # the tasks whose reward is tested (interactivenav inherits it)
EXACT = 1e-12  # the task's reward is plain float arithmetic on the facts

DEPTH = DepthSensorSettings(width=16, height=16, num_threads=1)
EASY = EpisodeSettings(ratio_threshold=1.0)


# ------------------------------------------------------------------ the settings themselves
def test_the_custom_settings_move_every_field_off_its_default_and_apart_from_each_other():
    """Guards the fixture: a field added to TaskSettings (or left at its default here) fails this test, so
    every setting stays covered by the tests below; equal weights could hide a swap of two of them."""
    default = TaskSettings()
    same = [f.name for f in dataclasses.fields(TaskSettings) if getattr(CUSTOM, f.name) == getattr(default, f.name)]
    assert same == []
    weights = [
        CUSTOM.slack_penalty,
        CUSTOM.backward_penalty,
        CUSTOM.collision_penalty,
        CUSTOM.success_reward,
        CUSTOM.success_radius,
        CUSTOM.personal_space,
    ]
    assert len(set(weights)) == len(weights)
    assert len({STEP_SECONDS, STOP_THRESHOLD, *weights}) == len(weights) + 2
    env_default = NavEnvConfig()
    assert (env_default.step_seconds, env_default.stop_threshold) == (0.1, 0.1)  # why they are set apart here


# ------------------------------------------------------------------ the task, on scripted facts
def facts(geodesic, euclidean, stopped=False, backward=False, collided=False, pedestrian_distance=math.inf, **more):
    return StepFacts(
        stopped, backward, collided, geodesic, euclidean, 0.04, pedestrian_distance=pedestrian_distance, **more
    )


def started(name, geodesic=3.0, episode_geodesic=None, pedestrians=0):
    task = make_task(name, CUSTOM)
    task.begin(geodesic, geodesic if episode_geodesic is None else episode_geodesic, pedestrians)
    return task


@pytest.mark.parametrize("name", REWARD_TASKS)
def test_each_penalty_is_paid_with_its_own_weight(name):
    """Catches: backward_penalty and collision_penalty swapped (or either replaced by the other, or by
    the 0.02 default), slack_penalty replaced by either, a term dropped or its indicator swapped."""
    s = CUSTOM
    task = started(name)
    assert task.step(facts(2.96, 2.5)).reward == pytest.approx(0.04 - s.slack_penalty, abs=EXACT)
    backward = task.step(facts(3.0, 2.5, backward=True)).reward
    assert backward == pytest.approx(-0.04 - s.slack_penalty - s.backward_penalty, abs=EXACT)
    collided = task.step(facts(3.0, 2.5, collided=True)).reward
    assert collided == pytest.approx(-s.slack_penalty - s.collision_penalty, abs=EXACT)
    both = task.step(facts(3.0, 2.5, backward=True, collided=True)).reward
    assert both == pytest.approx(-s.slack_penalty - s.backward_penalty - s.collision_penalty, abs=EXACT)


@pytest.mark.parametrize("name", REWARD_TASKS)
def test_success_pays_its_own_bonus_within_its_own_radius(name):
    """Catches: success_reward replaced by the 10.0 default or another weight, success_radius replaced by
    the 0.2 default (0.25 m is inside 0.27 but outside 0.2), success judged on the geodesic distance."""
    s = CUSTOM
    task = started(name, geodesic=0.5)
    outcome = task.step(facts(0.45, 0.25, stopped=True))  # geodesic 0.45 > radius: euclidean decides
    assert outcome.success and outcome.termination == "success"
    assert outcome.reward == pytest.approx(0.05 - s.slack_penalty + s.success_reward, abs=EXACT)
    task = started(name, geodesic=0.5)
    outcome = task.step(facts(0.1, 0.28, stopped=True))  # geodesic inside the radius, euclidean not
    assert not outcome.success and outcome.termination == "stopped_far"
    assert outcome.reward == pytest.approx(0.4 - s.slack_penalty, abs=EXACT)


@pytest.mark.parametrize("name", REWARD_TASKS)
def test_the_distance_term_is_the_change_of_the_geodesic_not_of_the_euclidean_distance(name):
    """Catches: the reward computed from ``facts.euclidean``, the first step's reference taken from the
    episode's shortest-path length (``episode_geodesic``) instead of the start geodesic, or the previous
    geodesic not updated after a step."""
    s = CUSTOM
    task = started(name, geodesic=3.0, episode_geodesic=2.2)
    assert task.step(facts(2.9, 1.5)).reward == pytest.approx(0.1 - s.slack_penalty, abs=EXACT)
    # closer in a straight line, farther along the navmesh: the reward follows the navmesh
    assert task.step(facts(2.95, 1.4)).reward == pytest.approx(-0.05 - s.slack_penalty, abs=EXACT)
    assert task.step(facts(2.95, 1.3)).reward == pytest.approx(-s.slack_penalty, abs=EXACT)


def test_the_step_limit_and_personal_space_are_the_configured_ones():
    """Catches: max_steps replaced by the 500 default (no time-out at 37, PSC over 500 steps),
    personal_space replaced by the 0.5 default (0.55 m counts only within 0.6 m), and
    end_on_pedestrian_collision ignored (a collision would end the episode at step 3)."""
    task = started("socialnav", pedestrians=1)
    close = 0
    for step in range(1, CUSTOM.max_steps):
        distance = (0.55, 0.65, 0.25)[step % 3]
        close += distance < CUSTOM.personal_space
        outcome = task.step(facts(3.0, 3.0, pedestrian_distance=distance, pedestrian_collided=distance < 0.3))
        assert not outcome.terminated and not outcome.truncated, step
    last = task.step(facts(3.0, 3.0, pedestrian_distance=0.65))
    assert last.truncated and last.termination == "timeout"
    metrics = task.metrics()
    assert metrics["steps"] == CUSTOM.max_steps and metrics["pedestrian_collisions"] == 12
    assert close == 24  # 12 at 0.55 m and 12 at 0.25 m
    assert metrics["psc"] == pytest.approx(1.0 - close / CUSTOM.max_steps, abs=EXACT)


def test_every_task_is_built_with_the_given_settings():
    """Catches: make_task / a task class dropping the settings it is given (falling back to the defaults)."""
    assert set(REWARD_TASKS) <= set(TASKS)
    for name in TASKS:
        assert make_task(name, CUSTOM).settings is CUSTOM


# ------------------------------------------------------------------ the environment, on tiny scenes
@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    folder = tmp_path_factory.mktemp("reward_scenes")
    return {
        "corridor": write_boxes(folder / "corridor.ply", room(8.0, 1.2)),
        # a wall from the near side up to y = 2.2 m between x = 1.9 and 2.1: from (1, 0.8) to (3, 0.8)
        # the euclidean distance is 2 m, the geodesic (around the wall's end) about 4 m
        "walled": write_boxes(folder / "walled.ply", room(4.0, 3.0, inside=[(1.9, 0.0, 0.0, 2.1, 2.2, 2.5)])),
        "folder": folder,
    }


def env_config(scenes, name, task="pointnav") -> NavEnvConfig:
    return NavEnvConfig(
        scenes=(scenes[name],),
        navmesh_dir=str(scenes["folder"] / "navmeshes"),
        depth=DEPTH,
        scene_up="z",
        episode_settings=EASY,
        task=task,
        pedestrians=0,  # socialnav's 3 pedestrians could end an episode early; the reward is under test
        task_settings=CUSTOM,
        step_seconds=STEP_SECONDS,
        stop_threshold=STOP_THRESHOLD,
    )


def corridor_episode(start_x, goal_x, yaw=0.0) -> PointNavEpisode:
    return PointNavEpisode(
        "scripted", "corridor.ply", np.array([start_x, 0.6, 0.0]), yaw, np.array([goal_x, 0.6, 0.0]), 0.2
    )


@pytest.fixture(scope="module", params=REWARD_TASKS)
def corridor_env(request, scenes):
    env = NavEnv(env_config(scenes, "corridor", task=request.param))
    yield env
    env.close()


def step_from(env, episode, action):
    """Reset to ``episode`` and take one step; (reward, the geodesic change, info)."""
    _, info = env.reset(options={"episode": episode})
    before = info["geodesic_distance"]
    _, reward, terminated, truncated, info = env.step(action)
    return reward, before - info["geodesic_distance"], terminated, truncated, info


def test_env_driving_forward_pays_the_slack_and_moves_one_step_of_its_own_length(corridor_env):
    """Catches: the env's task built without the config's task_settings (slack 0.002), step_seconds
    replaced by stop_threshold or by the 0.1 default (a 0.065 / 0.05 m step instead of 0.04 m)."""
    reward, progress, terminated, truncated, info = step_from(corridor_env, corridor_episode(3.0, 6.0), [1.0, 0.0])
    assert not (terminated or truncated or info["collided"] or info["backward"] or info["stopped"])
    assert info["position"][0] == pytest.approx(3.0 + STEP_LENGTH, abs=1e-9)
    assert progress == pytest.approx(STEP_LENGTH, abs=2e-3)
    assert reward == pytest.approx(progress - CUSTOM.slack_penalty, abs=1e-9)


def test_env_driving_backwards_pays_the_backward_weight(corridor_env):
    """Catches: the env's backward step paid with collision_penalty (0.047) or the 0.02 default."""
    reward, progress, _, _, info = step_from(corridor_env, corridor_episode(3.0, 6.0), [-1.0, 0.0])
    assert info["backward"] and not info["collided"]
    assert progress == pytest.approx(-STEP_LENGTH, abs=2e-3)
    assert reward == pytest.approx(progress - CUSTOM.slack_penalty - CUSTOM.backward_penalty, abs=1e-9)


def drive_until_collided(env, episode, action, steps=15):
    """Reset to ``episode`` and repeat ``action`` until a step collides; (reward, geodesic change, info)
    of the first colliding step (the navmesh keeps starts a little off the walls)."""
    _, info = env.reset(options={"episode": episode})
    for _ in range(steps):
        before = info["geodesic_distance"]
        _, reward, terminated, _, info = env.step(action)
        assert not terminated
        if info["collided"]:
            return reward, before - info["geodesic_distance"], info
    raise AssertionError(f"no collision in {steps} steps of {action}")


def test_env_hitting_a_wall_pays_the_collision_weight(corridor_env):
    """Catches: the env's collision paid with backward_penalty (0.031) or the 0.02 default."""
    reward, progress, info = drive_until_collided(corridor_env, corridor_episode(7.5, 3.0), [1.0, 0.0])
    assert not info["backward"] and info["position"][0] < 8.0 - 0.18
    assert reward == pytest.approx(progress - CUSTOM.slack_penalty - CUSTOM.collision_penalty, abs=1e-9)


def test_env_backing_into_a_wall_pays_both_weights(corridor_env):
    """Catches: one of the two indicators dropped or counted twice when both happen in one step."""
    reward, progress, info = drive_until_collided(corridor_env, corridor_episode(0.5, 6.0), [-1.0, 0.0])
    assert info["backward"] and info["position"][0] > 0.18
    expected = progress - CUSTOM.slack_penalty - CUSTOM.backward_penalty - CUSTOM.collision_penalty
    assert reward == pytest.approx(expected, abs=1e-9)


def test_env_stop_within_the_configured_threshold_and_radius_succeeds_with_the_configured_bonus(corridor_env):
    """Catches: stop_threshold replaced by step_seconds (0.08) or the 0.1 default (|0.12| would not be a
    stop), success_radius replaced by the 0.2 default (0.24 m away), success_reward by the 10.0 default."""
    reward, progress, terminated, truncated, info = step_from(corridor_env, corridor_episode(5.76, 6.0), [0.12, -0.12])
    assert info["stopped"] and terminated and not truncated
    assert info["termination"] == "success" and info["position"][0] == pytest.approx(5.76)
    assert progress == 0.0
    assert reward == pytest.approx(CUSTOM.success_reward - CUSTOM.slack_penalty, abs=1e-9)


def test_env_times_out_after_the_configured_steps(corridor_env):
    """Catches: the env's task using the 500-step default instead of the config's max_steps."""
    corridor_env.reset(options={"episode": corridor_episode(3.0, 6.0)})
    for step in range(1, CUSTOM.max_steps + 1):
        _, _, terminated, truncated, info = corridor_env.step([0.0, 1.0])  # turn in place: never a stop
        assert not terminated and truncated == (step == CUSTOM.max_steps), step
    assert info["termination"] == "timeout" and info["episode"]["steps"] == CUSTOM.max_steps


@pytest.fixture(scope="module")
def walled_env(scenes):
    env = NavEnv(env_config(scenes, "walled"))
    yield env
    env.close()


def test_env_reward_follows_the_geodesic_around_a_wall_not_the_straight_line(walled_env):
    """Catches: the env handing the task the euclidean distance as the geodesic (at reset or per step),
    the task rewarding the euclidean change, or the per-step lookup in another field than the goal's.

    Driving straight at the goal (through the wall's direction) shortens the straight line by a whole
    step (0.04 m) but the path around the wall by much less; the reward must be the latter.
    """
    start, goal = np.array([1.0, 0.8, 0.0]), np.array([3.0, 0.8, 0.0])
    episode = PointNavEpisode("walled", "walled.ply", start, 0.0, goal, 0.2)
    _, info = walled_env.reset(options={"episode": episode})
    navmesh = walled_env.assets.navmesh
    geodesic, euclidean = info["geodesic_distance"], 2.0
    assert geodesic > euclidean + 1.5  # the fixture separates the two
    assert geodesic == pytest.approx(navmesh.geodesic_distance(start, goal), rel=0.05)
    for _ in range(5):
        _, reward, terminated, _, info = walled_env.step([1.0, 0.0])
        assert not terminated and not info["collided"]
        x, y, _ = info["position"]
        now = math.hypot(goal[0] - x, goal[1] - y)
        assert info["geodesic_distance"] > now + 1.5
        assert info["geodesic_distance"] == pytest.approx(navmesh.geodesic_distance(info["position"], goal), rel=0.05)
        assert reward == pytest.approx(geodesic - info["geodesic_distance"] - CUSTOM.slack_penalty, abs=1e-9)
        straight_line = euclidean - now - CUSTOM.slack_penalty
        assert abs(reward - straight_line) > 0.015  # the euclidean reward: 0.037 a step; this one ~0.01
        geodesic, euclidean = info["geodesic_distance"], now
