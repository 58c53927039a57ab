"""DynamicObstacles and its schedules: counts per step, training only, validation."""

import pytest

from augment import AugmentError, Constant, DynamicObstacles, Linear, ramp


def test_a_constant_count_goes_to_training_environments_only():
    dynamic = DynamicObstacles(count=6)
    assert [dynamic.pedestrians(step, training=True) for step in (0, 1, 10**9)] == [6, 6, 6]
    assert dynamic.pedestrians(0, training=False) == 0
    assert dynamic.pedestrians(10**9, training=False) == 0


def test_the_default_is_the_papers_six_pedestrians():
    assert DynamicObstacles() == DynamicObstacles(count=6) == DynamicObstacles(schedule=Constant(6))
    assert DynamicObstacles().peak == 6


def test_a_linear_schedule_holds_ramps_with_exact_integer_steps_and_holds_again():
    schedule = Linear(start=2, end=12, start_step=100, end_step=200)
    assert schedule.at(0) == 2 and schedule.at(100) == 2
    assert schedule.at(101) == 2  # 2 + 10 * 1 // 100, rounded down
    assert schedule.at(110) == 3 and schedule.at(150) == 7 and schedule.at(199) == 11
    assert schedule.at(200) == 12 and schedule.at(10**9) == 12
    assert schedule.peak == 12


def test_a_linear_schedule_may_lower_the_count():
    schedule = Linear(start=12, end=0, start_step=0, end_step=12)
    assert [schedule.at(step) for step in range(0, 13, 3)] == [12, 9, 6, 3, 0]
    assert schedule.peak == 12


def test_the_dyn_ramp_goes_from_a_to_b_over_the_first_half_of_training():
    total = 1_000_000
    dynamic = DynamicObstacles(schedule=ramp(0, 12, total))
    assert dynamic.schedule == Linear(0, 12, 0, total // 2)
    counts = [dynamic.pedestrians(step, training=True) for step in range(0, total + 1, 1000)]
    assert counts == sorted(counts)  # never decreases
    assert set(counts) == set(range(13))  # every count from 0 to 12 is used
    assert dynamic.pedestrians(total // 2 - 1, training=True) == 11
    assert dynamic.pedestrians(total // 2, training=True) == 12
    assert dynamic.pedestrians(total // 2, training=False) == 0
    assert ramp(0, 12, 1).end_step == 1  # a one-step run still has a valid ramp


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda: Constant(-1), r"Constant count: expected an integer >= 0 \(pedestrians\), got -1"),
        (lambda: Constant(2.5), r"got 2.5"),
        (lambda: Constant(True), r"got True"),
        (lambda: Linear(0, -3, 0, 10), r"Linear end: expected an integer >= 0"),
        (lambda: Linear(0, 3, 10, 10), r"expected start_step < end_step, got start_step=10, end_step=10"),
        (lambda: Linear(0, 3, -1, 10), r"Linear start_step: expected an integer >= 0 \(training steps\)"),
        (lambda: ramp(0, 12, 0), r"ramp total_steps: expected an integer >= 1"),
        (lambda: DynamicObstacles(count=-1), r"DynamicObstacles count: expected an integer >= 0"),
        (lambda: DynamicObstacles(count=3, schedule=Constant(3)), r"expected count or schedule, got both"),
        (lambda: DynamicObstacles(schedule=6), r"expected Constant or Linear, got int"),
        (lambda: DynamicObstacles(count=6).pedestrians(-5, training=True), r"expected an integer >= 0"),
    ],
)
def test_bad_counts_steps_and_schedules_are_rejected(make, message):
    with pytest.raises(AugmentError, match=message):
        make()


def test_equal_schedules_make_equal_augmentations():
    assert DynamicObstacles(schedule=Linear(0, 12, 0, 50)) == DynamicObstacles(schedule=Linear(0, 12, 0, 50))
    assert DynamicObstacles(schedule=Linear(0, 12, 0, 50)) != DynamicObstacles(schedule=Linear(0, 12, 0, 51))
    assert DynamicObstacles(count=3) != DynamicObstacles(count=4)
    assert repr(DynamicObstacles(count=3)) == "DynamicObstacles(count=3)"


@pytest.mark.parametrize("schedule", [Constant(3), Linear(0, 12, 0, 10)], ids=["Constant", "Linear"])
def test_a_bad_step_names_the_schedule_that_got_it(schedule):
    name = type(schedule).__name__
    with pytest.raises(AugmentError, match=rf"^{name}\.at step: expected an integer >= 0 \(training steps\), got -1$"):
        schedule.at(-1)


def test_a_bad_ramp_start_names_the_field():
    with pytest.raises(AugmentError, match=r"^Linear start: expected an integer >= 0 \(pedestrians\), got -2$"):
        Linear(-2, 3, 0, 10)
