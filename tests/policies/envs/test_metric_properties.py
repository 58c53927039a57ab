"""Laws of the episode metrics that hold for every input (hypothesis): SPL, the disturbances, Effort
Efficiency, INS, STL, PSC and the SocialNav score stay in [0, 1] and follow their formulas."""

from __future__ import annotations

import math

from hypothesis import example, given, settings
from hypothesis import strategies as st

from policies.envs.challenge import psc, socialnav_score, stl
from policies.envs.tasks import (
    InteractiveNavTask,
    PointNavTask,
    StepFacts,
    TaskSettings,
    dynamic_disturbance,
    effort_efficiency,
    interactive_navigation_score,
    kinematic_disturbance,
)

FAST = settings(max_examples=60)
#: Non-negative finite magnitudes (meters, kilograms, newtons), from 0 and subnormals up to 1e6.
MAGNITUDE = st.floats(min_value=0.0, max_value=1e6, allow_nan=False, allow_infinity=False)
UNIT = st.floats(min_value=0.0, max_value=1.0, allow_nan=False)
STEP_LENGTHS = st.lists(st.floats(min_value=0.0, max_value=2.0, allow_nan=False), min_size=0, max_size=20)


def in_unit_interval(value: float) -> bool:
    return isinstance(value, float) and 0.0 <= value <= 1.0


def run_episode(task, shortest: float, steps: list[float], final_euclidean: float, objects=(), forces=()):
    """Walk ``steps`` (meters each), then stop ``final_euclidean`` m from the goal; the task's metrics."""
    task.begin(shortest, shortest, 0, len(objects))
    for k, travelled in enumerate(steps):
        displacement = objects[k] if k < len(objects) else 0.0
        force = forces[k] if k < len(forces) else 0.0
        task.step(StepFacts(False, False, False, shortest, shortest, travelled, False, math.inf, displacement, force))
    task.step(StepFacts(True, False, False, final_euclidean, final_euclidean, 0.0))
    return task.metrics()


@FAST
@given(shortest=MAGNITUDE, steps=STEP_LENGTHS, final_euclidean=st.floats(min_value=0.0, max_value=1.0))
def test_spl_lies_in_the_unit_interval_and_is_success_times_shortest_over_the_longer_path(
    shortest, steps, final_euclidean
):
    task = PointNavTask(TaskSettings(max_steps=1000))
    metrics = run_episode(task, shortest, steps, final_euclidean)
    success = final_euclidean < 0.2
    assert metrics["success"] == float(success)
    assert in_unit_interval(metrics["spl"])
    path = metrics["path_length"]
    assert path == sum(steps)
    if not success:
        assert metrics["spl"] == 0.0
    elif shortest > 0:
        assert metrics["spl"] == shortest / max(shortest, path)
        assert (metrics["spl"] == 1.0) == (path <= shortest)
    else:  # a zero-length episode: SPL is the success itself
        assert metrics["spl"] == 1.0


@FAST
@given(mass=MAGNITUDE, path=MAGNITUDE, displaced=MAGNITUDE, steps=st.integers(0, 10**6), force=MAGNITUDE)
def test_the_disturbances_and_effort_efficiency_lie_in_the_unit_interval(mass, path, displaced, steps, force):
    kinematic = kinematic_disturbance(mass, path, displaced)
    dynamic = dynamic_disturbance(mass, steps, force)
    efficiency = effort_efficiency(kinematic, dynamic)
    for value in (kinematic, dynamic, efficiency):
        assert in_unit_interval(value)
    assert efficiency == 0.5 * (kinematic + dynamic)
    # nothing pushed, no contact force (or nothing moved at all): 1; more of either: never more
    assert kinematic_disturbance(mass, path, 0.0) == 1.0
    assert dynamic_disturbance(mass, steps, 0.0) == 1.0
    assert kinematic_disturbance(mass, path, 2.0 * displaced + 1.0) <= kinematic
    assert dynamic_disturbance(mass, steps, 2.0 * force + 1.0) <= dynamic
    # the robot's own share equal to the objects' (or to the contact force): exactly one half
    if mass * path > 0:
        assert kinematic_disturbance(mass, path, mass * path) == 0.5
    if steps * mass > 0:
        assert dynamic_disturbance(mass, steps, steps * mass * 9.8) == 0.5


@FAST
@given(spl=UNIT, efficiency=UNIT, balance=UNIT)
def test_ins_is_a_weighted_mean_of_spl_and_effort_efficiency(spl, efficiency, balance):
    score = interactive_navigation_score(spl, efficiency, balance)
    assert min(spl, efficiency) - 1e-12 <= score <= max(spl, efficiency) + 1e-12
    assert interactive_navigation_score(spl, efficiency) == 0.5 * spl + 0.5 * efficiency


@FAST
@given(
    shortest=st.floats(min_value=0.0, max_value=50.0),
    steps=STEP_LENGTHS,
    objects=st.lists(MAGNITUDE, max_size=20),
    forces=st.lists(MAGNITUDE, max_size=20),
    final_euclidean=st.floats(min_value=0.0, max_value=1.0),
)
def test_an_interactive_episode_reports_its_metrics_in_the_unit_interval(
    shortest, steps, objects, forces, final_euclidean
):
    task = InteractiveNavTask(TaskSettings(max_steps=1000))
    metrics = run_episode(task, shortest, steps, final_euclidean, objects, forces)
    for name in ("spl", "kinematic_disturbance", "dynamic_disturbance", "effort_efficiency", "ins"):
        assert in_unit_interval(metrics[name]), (name, metrics[name])
    used = len(steps)
    assert metrics["object_mass_displacement"] == sum(objects[:used])
    assert metrics["contact_force_sum"] == sum(forces[:used])
    assert metrics["contact_steps"] == float(sum(force > 0 for force in forces[:used]))
    assert metrics["effort_efficiency"] == 0.5 * (metrics["kinematic_disturbance"] + metrics["dynamic_disturbance"])
    assert metrics["ins"] == 0.5 * metrics["spl"] + 0.5 * metrics["effort_efficiency"]


@FAST
@given(success=st.sampled_from([0.0, 1.0]), oracle=st.integers(0, 10**4), steps=st.integers(0, 10**4))
@example(success=1.0, oracle=1, steps=1)  # a one-step episode as fast as the oracle: 1
def test_stl_lies_in_the_unit_interval_and_is_zero_without_success(success, oracle, steps):
    value = stl(success, oracle, steps)
    assert in_unit_interval(value)
    if success == 0.0 or steps == 0:
        assert value == 0.0
    else:
        assert value == min(1.0, oracle / steps)


@FAST
@given(data=st.data(), max_steps=st.integers(1, 10**4))
def test_psc_and_the_socialnav_score_lie_in_the_unit_interval(data, max_steps):
    violations = data.draw(st.integers(0, max_steps))
    compliance = psc(violations, max_steps)
    assert in_unit_interval(compliance)
    assert (compliance == 1.0) == (violations == 0) and (compliance == 0.0) == (violations == max_steps)
    stl_value = data.draw(UNIT)
    score = socialnav_score(stl_value, compliance)
    assert in_unit_interval(score) and score == 0.5 * (stl_value + compliance)
