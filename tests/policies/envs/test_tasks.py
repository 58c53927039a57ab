"""policies.envs.tasks: the paper's reward, success and episode ends, and the episode metrics, on scripted facts."""

from __future__ import annotations

import dataclasses
import math

import pytest

from policies.envs.tasks import (
    TASKS,
    NavTask,
    PointNavTask,
    SocialNavTask,
    StepFacts,
    TaskError,
    TaskSettings,
    make_task,
)
from scenekit.robot import LOCOBOT


def facts(
    geodesic,
    euclidean=None,
    stopped=False,
    backward=False,
    collided=False,
    travelled=0.05,
    pedestrian_collided=False,
    pedestrian_distance=math.inf,
):
    return StepFacts(
        stopped,
        backward,
        collided,
        geodesic,
        geodesic if euclidean is None else euclidean,
        travelled,
        pedestrian_collided,
        pedestrian_distance,
    )


def started(task_cls=PointNavTask, geodesic=3.0, pedestrians=0, settings=TaskSettings()):
    task = task_cls(settings)
    task.begin(geodesic, geodesic, pedestrians)
    return task


def test_moving_closer_earns_the_distance_minus_the_slack():
    task = started()
    outcome = task.step(facts(2.95))
    assert outcome.reward == pytest.approx(0.05 - 0.002)
    assert not outcome.terminated and not outcome.truncated and outcome.termination is None


def test_backward_and_collision_penalties_add_up():
    task = started()
    assert task.step(facts(3.05, backward=True)).reward == pytest.approx(-0.05 - 0.002 - 0.02)
    assert task.step(facts(3.05, collided=True, travelled=0.0)).reward == pytest.approx(-0.002 - 0.02)
    assert task.step(facts(3.05, backward=True, collided=True)).reward == pytest.approx(-0.002 - 0.04)


def test_stopping_within_the_radius_succeeds_with_the_bonus():
    task = started(geodesic=0.3)
    outcome = task.step(facts(0.19, euclidean=0.19))
    assert not outcome.terminated
    outcome = task.step(facts(0.19, euclidean=0.19, stopped=True, travelled=0.0))
    assert outcome.terminated and not outcome.truncated and outcome.success
    assert outcome.termination == "success"
    assert outcome.reward == pytest.approx(10.0 - 0.002)
    assert task.metrics()["success"] == 1.0


def test_stopping_farther_than_the_radius_fails_without_the_bonus():
    task = started(geodesic=0.5)
    outcome = task.step(facts(0.5, euclidean=0.2, stopped=True, travelled=0.0))  # exactly 0.2 is not within
    assert outcome.terminated and not outcome.success and outcome.termination == "stopped_far"
    assert outcome.reward == pytest.approx(-0.002)
    metrics = task.metrics()
    assert metrics["success"] == 0.0 and metrics["spl"] == 0.0 and metrics["stopped_far"] == 1.0


def test_the_step_limit_truncates_and_a_stop_on_the_last_step_terminates():
    settings = TaskSettings(max_steps=5)
    task = started(settings=settings)
    for _ in range(4):
        assert not task.step(facts(3.0, travelled=0.0)).truncated
    last = task.step(facts(3.0, travelled=0.0))
    assert last.truncated and not last.terminated and last.termination == "timeout"
    assert task.metrics()["timeout"] == 1.0 and task.metrics()["steps"] == 5.0
    task = started(settings=settings)
    for _ in range(4):
        task.step(facts(3.0, travelled=0.0))
    last = task.step(facts(0.1, euclidean=0.1, stopped=True, travelled=0.0))
    assert last.terminated and not last.truncated and last.success


def test_spl_is_success_times_shortest_over_the_longer_of_shortest_and_travelled():
    task = started(geodesic=1.0)
    for _ in range(30):  # a 1.5 m detour
        task.step(facts(0.5, travelled=0.05))
    task.step(facts(0.1, euclidean=0.1, stopped=True, travelled=0.0))
    metrics = task.metrics()
    assert metrics["path_length"] == pytest.approx(1.5)
    assert metrics["spl"] == pytest.approx(1.0 / 1.5)
    task = started(geodesic=1.0)  # a path shorter than the geodesic (stopped inside the radius early)
    for _ in range(16):
        task.step(facts(0.2, travelled=0.05))
    task.step(facts(0.15, euclidean=0.15, stopped=True, travelled=0.0))
    assert task.metrics()["spl"] == pytest.approx(1.0)


def test_spl_uses_the_episode_geodesic_when_given():
    task = PointNavTask()
    task.begin(2.0, 1.6, 0)
    for _ in range(40):
        task.step(facts(1.0, travelled=0.05))
    task.step(facts(0.1, euclidean=0.1, stopped=True, travelled=0.0))
    metrics = task.metrics()
    assert metrics["geodesic_distance"] == pytest.approx(1.6)
    assert metrics["spl"] == pytest.approx(1.6 / 2.0)


def test_collisions_are_counted_per_step():
    task = started()
    for collided in (True, False, True, True):
        task.step(facts(3.0, collided=collided, travelled=0.0))
    assert task.metrics()["collisions"] == 3.0


@pytest.mark.parametrize("task_cls", [PointNavTask, SocialNavTask])
def test_a_pedestrian_collision_ends_the_episode_as_a_failure(task_cls):
    task = started(task_cls, pedestrians=3)
    assert not task.step(facts(2.95, pedestrian_distance=0.8)).terminated
    outcome = task.step(facts(2.9, pedestrian_collided=True, pedestrian_distance=0.29))
    assert outcome.terminated and not outcome.success and outcome.termination == "pedestrian_collision"
    assert outcome.reward == pytest.approx(0.05 - 0.002)  # no extra penalty: the end is the penalty
    metrics = task.metrics()
    assert metrics["pedestrian_collisions"] == 1.0
    assert metrics["min_pedestrian_distance"] == pytest.approx(0.29)
    assert metrics["psc"] == pytest.approx(1.0 - 1 / 500)


def test_pedestrian_collisions_can_be_survived_when_configured():
    task = started(SocialNavTask, pedestrians=1, settings=TaskSettings(end_on_pedestrian_collision=False))
    outcome = task.step(facts(2.95, pedestrian_collided=True, pedestrian_distance=0.2))
    assert not outcome.terminated
    task.step(facts(2.9, pedestrian_collided=True, pedestrian_distance=0.25))
    task.step(facts(2.85, pedestrian_distance=0.6))
    task.step(facts(2.85, stopped=True, travelled=0.0, pedestrian_distance=0.45))
    metrics = task.metrics()
    assert metrics["pedestrian_collisions"] == 2.0
    assert metrics["psc"] == pytest.approx(1.0 - 3 / 500)  # 0.2, 0.25, 0.45 are within 0.5 m


def test_pedestrian_metrics_appear_only_with_pedestrians():
    task = started(pedestrians=0)
    task.step(facts(3.0, stopped=True, travelled=0.0))
    assert "psc" not in task.metrics()
    assert set(task.metrics()) == {
        "success",
        "spl",
        "distance_to_goal",
        "path_length",
        "geodesic_distance",
        "collisions",
        "steps",
        "timeout",
        "stopped_far",
    }


def test_a_step_after_the_end_is_refused():
    task = started()
    task.step(facts(3.0, stopped=True, travelled=0.0))
    with pytest.raises(TaskError, match="after the episode ended"):
        task.step(facts(3.0))


def test_tasks_by_name_and_their_pedestrian_defaults():
    assert set(TASKS) == {"pointnav", "socialnav", "interactivenav"}
    assert all(cls.name == name and issubclass(cls, NavTask) for name, cls in TASKS.items())
    assert make_task("pointnav").default_pedestrians == 0
    assert make_task("socialnav").default_pedestrians == 3
    assert make_task("interactivenav").default_pedestrians == 0
    assert [name for name, cls in TASKS.items() if cls.movable_objects] == ["interactivenav"]
    with pytest.raises(TaskError, match="valid: pointnav, socialnav, interactivenav"):
        make_task("objectnav")


def test_make_task_hands_its_settings_and_robot_to_the_task():
    settings, heavy = TaskSettings(max_steps=7), dataclasses.replace(LOCOBOT, mass=5.0)
    task = make_task("interactivenav", settings, heavy)
    assert task.settings is settings and task.robot is heavy
    task.begin(2.0, 2.0, 0, 1)
    task.step(StepFacts(True, False, False, 0.1, 0.1, 1.0, False, math.inf, 5.0, 0.0))
    assert task.metrics()["kinematic_disturbance"] == 0.5  # M p = 5 kg * 1 m = the objects' 5 kg m


def test_task_settings_are_checked():
    with pytest.raises(TaskError, match="success_radius"):
        TaskSettings(success_radius=0.0)
    with pytest.raises(TaskError, match="max_steps"):
        TaskSettings(max_steps=0)
    with pytest.raises(
        TaskError,
        match=r"TaskSettings: unknown key\(s\) \['succes_radius'\]; "
        r"valid keys: \['success_radius'",
    ):
        TaskSettings.from_dict({"succes_radius": 0.2})
    assert TaskSettings.from_dict({"max_steps": 10}).max_steps == 10


def test_zero_weights_are_valid_and_a_bad_weight_names_its_setting_and_interval():
    free = TaskSettings(slack_penalty=0, backward_penalty=0, collision_penalty=0, success_reward=0)
    assert (free.slack_penalty, free.backward_penalty, free.collision_penalty, free.success_reward) == (0.0,) * 4
    assert all(type(value) is float for value in (free.slack_penalty, free.success_reward))
    bad_penalty = r"^TaskSettings\.collision_penalty: expected a number in \[0, 1e\+06\], got -1$"
    with pytest.raises(TaskError, match=bad_penalty):
        TaskSettings(collision_penalty=-1)
    with pytest.raises(TaskError, match=r"^TaskSettings\.personal_space: expected a number in \(0, 10\], got 0$"):
        TaskSettings(personal_space=0)
